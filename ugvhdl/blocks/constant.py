"""A constant, quantised into its format (the set point of the velocity loop, for instance)."""

from __future__ import annotations

import numpy as np

from ..spec.schema import FormatRef, Number
from ._base import Block, const_raw


class Constant(Block):
    TYPE = "constant"
    PARAMS = {"value": Number(), "format": FormatRef()}

    def infer(self, in_formats):
        fmt = self.p["format"]
        self.raw = self.constant("value", self.p["value"], fmt, "value")
        self.out_formats = {"out": fmt}
        return self.out_formats

    @property
    def latency(self) -> int:
        return 0

    def float_step(self, ins, state):
        n = state["_n"]
        return {"out": np.full(n, self.p["value"])}, state

    def float_state(self, n):
        return {"_n": n}

    def fixed_state(self, n):
        return {"_n": n}

    def fixed_step(self, ins, state, events):
        return {"out": np.full(state["_n"], self.raw, dtype=np.int64)}, state

    def elaborate(self, m, ins, valid):
        return {"out": const_raw(self.out_formats["out"], self.raw)}, {}
