"""Proportional controller with output saturation (the heading controller, equation 4.10)."""

from __future__ import annotations

import numpy as np

from ..fixed import Overflow, Rounding, mul, overflows, resize
from ..spec.schema import Choice, FormatRef, Number
from ._base import Block, auto_gain_format, const_raw, register
from .saturate import clamp_hw, clamp_model, limit_raw


class PController(Block):
    TYPE = "p_controller"
    INPUTS = ("in",)
    PARAMS = {
        "format": FormatRef(),
        "kp": Number(),
        "limit": Number(positive=True, angle=True),
        "gain_format": FormatRef(required=False, default=None),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
    }
    INPUT_FORMAT_PARAM = "format"

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fmt = self.p["format"]
        self.kfmt = self.p["gain_format"] or auto_gain_format(self.p["kp"], self.gain_width)
        self.kp = self.constant("kp", self.p["kp"], self.kfmt)
        self.limit = limit_raw(self, fmt)
        self.product_format = fmt.mul_result(self.kfmt)
        self.out_formats = {"out": fmt}
        return self.out_formats

    @property
    def latency(self) -> int:
        return 2

    def float_step(self, ins, state):
        lim = self.p["limit"]
        return {"out": np.clip(self.p["kp"] * ins["in"], -lim, lim)}, state

    def fixed_step(self, ins, state, events):
        fmt = self.out_formats["out"]
        prod, pf = mul(ins["in"], fmt, self.kp, self.kfmt)
        rnd = Rounding(self.p["rounding"])
        wrapped = overflows(prod, pf, fmt, rnd)
        out, hit = clamp_model(resize(prod, pf, fmt, rnd, Overflow.SATURATE), self.limit)
        events.count(f"{self.name}.out", np.asarray(wrapped) | hit)
        return {"out": out}, state

    def elaborate(self, m, ins, valid):
        fmt = self.out_formats["out"]
        product = register(m, ins["in"] * const_raw(self.kfmt, self.kp), "product")
        scaled = product.resize(fmt, Rounding(self.p["rounding"]), Overflow.SATURATE)
        return {"out": register(m, clamp_hw(scaled, self.limit), "out")}, {}
