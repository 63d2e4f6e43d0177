"""The smaller (``function: min``) or the larger (``function: max``) of two signals.

Both inputs are brought to the smallest format that holds both exactly, so the output is one of them
unchanged unless the block resizes it.

Error bound vs the float model: 0 for the same input values; with an output resize, less than one LSB of
``format`` (``truncate``) or half of one (``round``) when nothing overflows.
"""

from __future__ import annotations

from ..ops import select
from ..spec.schema import Choice
from ._base import Block, output_resize_params


class MinMax(Block):
    TYPE = "minmax"
    INPUTS = ("a", "b")
    PARAMS = {"function": Choice("min", "max"), **output_resize_params()}

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        self.data_format = in_formats["a"].union(in_formats["b"])
        self.out_formats = {"out": self.p["format"] or self.data_format}
        return self.out_formats

    def build(self, dp, ins):
        a, b = ins["a"].resize(self.data_format), ins["b"].resize(self.data_format)
        a_first = (a < b if self.p["function"] == "min" else a > b).named("a_first")
        dp.output("out", self.resize_out(dp, select(a_first, a, b).named("chosen")))
