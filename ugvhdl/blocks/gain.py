"""Multiplication by a constant gain, quantised into its own format (18 bits by default: one hard multiplier)."""

from __future__ import annotations

from ..spec.schema import FormatRef, Number
from ._base import Block, auto_gain_format, output_resize_params


class Gain(Block):
    TYPE = "gain"
    INPUTS = ("in",)
    PARAMS = {
        "gain": Number(),
        "gain_format": FormatRef(required=False, default=None),
        **output_resize_params(),
    }
    GAIN_FORMATS = ("gain_format",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        self.kfmt = self.p["gain_format"] or auto_gain_format(self.p["gain"], self.gain_width)
        self.k = self.constant("gain", self.p["gain"], self.kfmt, "gain")
        self.product_format = in_formats["in"].mul_result(self.kfmt)
        self.out_formats = {"out": self.p["format"] or self.product_format}
        return self.out_formats

    def build(self, dp, ins):
        product = (ins["in"] * self.const(dp, "gain")).named("product")
        dp.output("out", self.resize_out(dp, product))
