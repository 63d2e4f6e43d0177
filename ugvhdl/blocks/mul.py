"""Product of two signals, ``out = a · b``, exact: the output has the sum of the widths and of the fractional
bits (signed if either input is), unless the block resizes it (one hard multiplier when both inputs fit its
operands, 18 bits on the thesis' family; wider products take several).

Error bound vs the float model: 0 for the same input values at full precision; with an output resize, less
than one LSB of ``format`` (``truncate``) or half of one (``round``, ``convergent``) when nothing overflows.
"""

from __future__ import annotations

from ._base import Block, output_resize_params


class Mul(Block):
    TYPE = "mul"
    INPUTS = ("a", "b")
    PARAMS = output_resize_params()

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        self.product_format = in_formats["a"].mul_result(in_formats["b"])
        self.out_formats = {"out": self.p["format"] or self.product_format}
        return self.out_formats

    def build(self, dp, ins):
        dp.output("out", self.resize_out(dp, (ins["a"] * ins["b"]).named("product")))
