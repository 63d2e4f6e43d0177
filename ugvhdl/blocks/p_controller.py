"""Proportional controller with output saturation (the heading controller, equation 4.10)."""

from __future__ import annotations

from ..fixed import Overflow, Rounding
from ..spec.schema import Choice, FormatRef, Number
from ._base import Block, auto_gain_format
from .saturate import limit_raw, symmetric_clamp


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
    GAIN_FORMATS = ("gain_format",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fmt = self.p["format"]
        self.kfmt = self.p["gain_format"] or auto_gain_format(self.p["kp"], self.gain_width)
        self.kp = self.constant("kp", self.p["kp"], self.kfmt)
        self.limit = limit_raw(self, fmt)
        self.product_format = fmt.mul_result(self.kfmt)
        self.out_formats = {"out": fmt}
        return self.out_formats

    def build(self, dp, ins):
        fmt, rnd = self.out_formats["out"], Rounding(self.p["rounding"])
        product = (ins["in"] * self.const(dp, "kp")).named("product")
        dp.count(f"{self.name}.out", product.overflows(fmt, rnd))
        scaled = product.resize(fmt, rnd, Overflow.SATURATE).named("scaled")
        dp.output("out", symmetric_clamp(self, dp, scaled))
