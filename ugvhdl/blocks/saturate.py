"""Saturation to a symmetric limit, in the format of its input."""

from __future__ import annotations

import numpy as np

from ..fixed import FixedValue, Format, select
from ..spec.schema import Number
from ._base import Block, const_raw, register


def clamp_model(raw, limit_raw: int):
    """Clamp raw integers to ±limit_raw (works for int64 and object arrays)."""
    raw = np.asarray(raw)
    hi = raw > limit_raw
    lo = raw < -limit_raw
    out = np.where(hi, limit_raw, np.where(lo, -limit_raw, raw))
    return out.astype(raw.dtype), hi | lo


def clamp_hw(v: FixedValue, limit_raw: int) -> FixedValue:
    """Clamp to ±limit in the format of ``v`` (the limit is given raw in that format)."""
    lim, neg = const_raw(v.format, limit_raw), const_raw(v.format, -limit_raw)
    return select(v > lim, lim, select(v < neg, neg, v))


def limit_raw(block: Block, fmt: Format, param: str = "limit") -> int:
    raw = block.constant(param, block.p[param], fmt, param, zero_means="the output is always 0")
    if -raw < fmt.min_raw:  # a symmetric clamp needs -limit too
        raise block.error(f"the limit {block.p[param]:g} must fit its negative in {fmt} too.", param)
    return raw


class Saturate(Block):
    TYPE = "saturate"
    INPUTS = ("in",)
    PARAMS = {"limit": Number(positive=True, angle=True)}

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fmt = in_formats["in"]
        self.limit = limit_raw(self, fmt)
        self.out_formats = {"out": fmt}
        return self.out_formats

    def float_step(self, ins, state):
        lim = self.p["limit"]
        return {"out": np.clip(ins["in"], -lim, lim)}, state

    def fixed_step(self, ins, state, events):
        out, hit = clamp_model(ins["in"], self.limit)
        events.count(f"{self.name}.out", hit)
        return {"out": out}, state

    def elaborate(self, m, ins, valid):
        return {"out": register(m, clamp_hw(ins["in"], self.limit), "out")}, {}
