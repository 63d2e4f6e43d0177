"""Add and subtract at full precision, with an optional explicit resize of the result."""

from __future__ import annotations

from ._base import Block, output_resize_params


class _AddSub(Block):
    INPUTS = ("a", "b")
    PARAMS = output_resize_params()

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fa, fb = in_formats["a"], in_formats["b"]
        full = fa.add_result(fb) if self.TYPE == "add" else fa.sub_result(fb)
        self.out_formats = {"out": self.p["format"] or full}
        return self.out_formats

    def build(self, dp, ins):
        a, b = ins["a"], ins["b"]
        dp.output("out", self.resize_out(dp, (a + b if self.TYPE == "add" else a - b).named("sum")))


class Add(_AddSub):
    TYPE = "add"


class Sub(_AddSub):
    TYPE = "sub"
