"""Delay by ``samples`` samples, ``out[n] = in[n − samples]`` (z⁻ⁿ), in the input's format.

A chain of ``samples`` state registers, each as wide as the input, shifted once per sample; until the chain
has filled, the output is ``init`` (quantised into the input's format). In the hardware the output is a
register read: the block adds no logic and no cycle to a sample.

Error bound vs the float model: 0 for the same input values, except for the quantisation of ``init`` in the
first ``samples`` outputs (at most half an LSB of the input's format).
"""

from __future__ import annotations

from ..spec.schema import Integer, Number
from ._base import Block


class Delay(Block):
    TYPE = "delay"
    INPUTS = ("in",)
    PARAMS = {
        "samples": Integer(minimum=1, maximum=1024, default=1),
        "init": Number(default=0.0),
    }

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        self.init_raw = self.constant("init", self.p["init"], in_formats["in"])
        self.out_formats = {"out": in_formats["in"]}
        return self.out_formats

    def build(self, dp, ins):
        fmt, n = self.in_formats["in"], self.p["samples"]
        regs = [dp.state(f"d{k + 1}", fmt, self.init_raw) for k in range(n)]
        dp.update("d1", ins["in"])
        for k in range(1, n):
            dp.update(f"d{k + 1}", regs[k - 1])
        dp.output("out", regs[-1])
