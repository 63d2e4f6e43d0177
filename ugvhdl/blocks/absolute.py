"""Absolute value ``|in|``, exact: a signed ``sW.F`` input gives an unsigned ``uW.F`` output (which holds
``|min|`` too), an unsigned input passes through.

Error bound vs the float model: 0 unless the output is resized; then less than one LSB of ``format``
(``truncate``) or half of one (``round``) when nothing overflows.
"""

from __future__ import annotations

from ..fixed import Format
from ..ops import select
from ._base import Block, output_resize_params


class Abs(Block):
    TYPE = "abs"
    INPUTS = ("in",)
    PARAMS = output_resize_params()

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        f = in_formats["in"]
        self.full = Format(False, f.width, f.frac)
        self.out_formats = {"out": self.p["format"] or self.full}
        return self.out_formats

    def build(self, dp, ins):
        x = ins["in"]
        if x.format.signed:
            neg = (x < dp.const(0, x.format)).named("negative")
            x = select(neg, (-x).resize(self.full), x.resize(self.full)).named("magnitude")
        dp.output("out", self.resize_out(dp, x))
