"""Add and subtract at full precision, with an optional explicit resize of the result."""

from __future__ import annotations

from ..fixed import add, sub
from ._base import Block, output_resize_params, register


class _AddSub(Block):
    INPUTS = ("a", "b")
    PARAMS = output_resize_params()
    _model = staticmethod(add)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        full = self._full()
        self.out_formats = {"out": self.p["format"] or full}
        return self.out_formats

    def _full(self):
        fa, fb = self.in_formats["a"], self.in_formats["b"]
        return fa.add_result(fb) if self.TYPE == "add" else fa.sub_result(fb)

    def float_step(self, ins, state):
        a, b = ins["a"], ins["b"]
        return {"out": a + b if self.TYPE == "add" else a - b}, state

    def fixed_step(self, ins, state, events):
        raw, fmt = self._model(ins["a"], self.in_formats["a"], ins["b"], self.in_formats["b"])
        return {"out": self.resize_out(raw, fmt, events)}, state

    def elaborate(self, m, ins, valid):
        v = ins["a"] + ins["b"] if self.TYPE == "add" else ins["a"] - ins["b"]
        return {"out": register(m, self.hw_resize_out(v), "out")}, {}


class Add(_AddSub):
    TYPE = "add"


class Sub(_AddSub):
    TYPE = "sub"
    _model = staticmethod(sub)
