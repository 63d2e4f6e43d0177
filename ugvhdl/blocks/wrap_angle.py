"""Wrap an angle in radians into (-π, π] with one correction by 2π (inputs within (-3π, 3π]).

The heading error is a difference of two angles in (-π, π], so one correction always suffices. π is quantised
into the input format; the comparison and the correction are exact in that format.
"""

from __future__ import annotations

import math

from ..fixed import Overflow, Rounding, quantize_constant
from ..ops import select
from ..spec.schema import Choice, FormatRef
from ._base import Block


class WrapAngle(Block):
    TYPE = "wrap_angle"
    INPUTS = ("in",)
    PARAMS = {
        "format": FormatRef(),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
        "overflow": Choice(*(o.value for o in Overflow), default="saturate"),
    }

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fin = in_formats["in"]
        if fin.max_real < math.pi:
            raise self.error(f"its input format {fin} cannot hold π; an angle in radians needs 3 integer bits.")
        self.pi = quantize_constant(math.pi, fin)[0]
        self.two_pi_fmt = fin.add_result(fin)
        self.constants["π"] = (math.pi, self.pi * 2.0**-fin.frac, fin)
        self.out_formats = {"out": self.p["format"]}
        return self.out_formats

    def build(self, dp, ins):
        e, fin, two = ins["in"], self.in_formats["in"], self.two_pi_fmt
        pi = dp.const(self.pi, fin, real=math.pi, name="pi")
        minus_pi = dp.const(-self.pi, fin, real=-math.pi, name="minus_pi")
        down = dp.const(-2 * self.pi, two, real=-2 * math.pi)
        up = dp.const(2 * self.pi, two, real=2 * math.pi)
        corr = select(e > pi, down, select(e <= minus_pi, up, dp.const(0, two))).named("correction")
        dp.output("out", self.resize_out(dp, (e + corr).named("wrapped")))
