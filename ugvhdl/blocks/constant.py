"""A constant, quantised into its format (the set point of the velocity loop, for instance)."""

from __future__ import annotations

from ..fixed import Rounding
from ..spec.schema import FormatRef, Number
from ._base import Block


class Constant(Block):
    TYPE = "constant"
    PARAMS = {"value": Number(), "format": FormatRef()}
    BUDGET_ROUNDING = Rounding.ROUND

    def infer(self, in_formats):
        fmt = self.p["format"]
        self.raw = self.constant("value", self.p["value"], fmt, "value")
        self.out_formats = {"out": fmt}
        return self.out_formats

    def build(self, dp, ins):
        dp.output("out", self.const(dp, "value"))
