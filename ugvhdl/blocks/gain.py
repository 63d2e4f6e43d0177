"""Multiplication by a constant gain, quantised into its own format (18 bits by default: one hard multiplier)."""

from __future__ import annotations

from ..fixed import mul
from ..spec.schema import FormatRef, Number
from ._base import Block, auto_gain_format, const_raw, output_resize_params, register


class Gain(Block):
    TYPE = "gain"
    INPUTS = ("in",)
    PARAMS = {
        "gain": Number(),
        "gain_format": FormatRef(required=False, default=None),
        **output_resize_params(),
    }

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        self.kfmt = self.p["gain_format"] or auto_gain_format(self.p["gain"], self.gain_width)
        self.k = self.constant("gain", self.p["gain"], self.kfmt, "gain")
        self.product_format = in_formats["in"].mul_result(self.kfmt)
        self.out_formats = {"out": self.p["format"] or self.product_format}
        return self.out_formats

    @property
    def latency(self) -> int:
        return 2

    def float_step(self, ins, state):
        return {"out": ins["in"] * self.p["gain"]}, state

    def fixed_step(self, ins, state, events):
        raw, fmt = mul(ins["in"], self.in_formats["in"], self.k, self.kfmt)
        return {"out": self.resize_out(raw, fmt, events)}, state

    def elaborate(self, m, ins, valid):
        product = register(m, ins["in"] * const_raw(self.kfmt, self.k), "product")
        return {"out": register(m, self.hw_resize_out(product), "out")}, {}
