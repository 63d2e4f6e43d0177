"""Wrap an angle in radians into (-π, π] with one correction by 2π (inputs within (-3π, 3π]).

The heading error is a difference of two angles in (-π, π], so one correction always suffices. π is quantised
into the input format; the comparison and the correction are exact in that format.
"""

from __future__ import annotations

import math

import numpy as np

from ..fixed import Overflow, Rounding, add, compare, quantize_constant
from ..spec.schema import Choice, FormatRef
from ._base import Block, const_raw, register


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

    def float_step(self, ins, state):
        e = ins["in"]
        return {"out": np.where(e > np.pi, e - 2 * np.pi, np.where(e <= -np.pi, e + 2 * np.pi, e))}, state

    def fixed_step(self, ins, state, events):
        fin = self.in_formats["in"]
        e = np.asarray(ins["in"])
        hi = np.asarray(compare(">", e, fin, self.pi, fin))
        lo = np.asarray(compare("<=", e, fin, -self.pi, fin))
        corr = np.where(hi, -2 * self.pi, np.where(lo, 2 * self.pi, 0)).astype(np.int64)
        raw, f = add(e, fin, corr, self.two_pi_fmt)
        return {"out": self.resize_out(raw, f, events)}, state

    def elaborate(self, m, ins, valid):
        from ..fixed import select

        e = ins["in"]
        fin = self.in_formats["in"]
        pi, mpi = const_raw(fin, self.pi), const_raw(fin, -self.pi)
        two = self.two_pi_fmt
        corr = select(
            e > pi,
            const_raw(two, -2 * self.pi),
            select(e <= mpi, const_raw(two, 2 * self.pi), const_raw(two, 0)),
        )
        return {"out": register(m, self.hw_resize_out(e + corr), "out")}, {}
