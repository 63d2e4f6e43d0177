"""Saturation to a symmetric limit, in the format of its input."""

from __future__ import annotations

from ..fixed import Format
from ..ops import Datapath, Val, clamp
from ..spec.schema import Number
from ._base import Block


def limit_raw(block: Block, fmt: Format, param: str = "limit") -> int:
    """The limit quantised into ``fmt``; a symmetric clamp needs its negative to fit too."""
    raw = block.constant(param, block.p[param], fmt, param, zero_means="the output is always 0")
    if -raw < fmt.min_raw:  # a symmetric clamp needs -limit too
        raise block.error(f"the limit {block.p[param]:g} must fit its negative in {fmt} too.", param)
    return raw


def symmetric_clamp(block: Block, dp: Datapath, v: Val, param: str = "limit") -> Val:
    """``v`` limited to ±the block's ``param`` (quantised in ``v``'s format); a limited sample is an overflow
    event of the block's output."""
    raw, fmt = block.limit, block.constants[param][2]
    hi = dp.const(raw, fmt, real=block.p[param], name="limit")
    lo = dp.const(-raw, fmt, real=-block.p[param], name="minus_limit")
    out, hit = clamp(v, lo, hi)
    dp.count(f"{block.name}.out", hit)
    return out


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

    def build(self, dp, ins):
        dp.output("out", symmetric_clamp(self, dp, ins["in"]))
