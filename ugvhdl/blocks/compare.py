"""Comparison of two signals: ``out = 1`` where ``a op b`` holds, else 0, as a one-bit value (``u1.0``).

The operator is ``lt``, ``le``, ``eq``, ``ne``, ``gt`` or ``ge`` (words: ``<`` and ``>`` begin special YAML
values). The inputs may have any formats: the comparison aligns their binary points and is exact.

Error bound vs the float model: 0 for the same input values. The float model's output is 1.0 or 0.0 (a
number, so that it may feed arithmetic as well as a switch). In a design the float model's signals are not
quantised, so ``eq`` and ``ne`` there hold only where two of them are equal exactly.
"""

from __future__ import annotations

import functools
import operator

import numpy as np

from ..ops import BIT
from ..spec.schema import Choice
from ._base import Block

OPERATORS = {
    "lt": operator.lt,
    "le": operator.le,
    "eq": operator.eq,
    "ne": operator.ne,
    "gt": operator.gt,
    "ge": operator.ge,
}


class Compare(Block):
    TYPE = "compare"
    INPUTS = ("a", "b")
    PARAMS = {"op": Choice(*OPERATORS)}

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        self.out_formats = {"out": BIT}
        return self.out_formats

    def build(self, dp, ins):
        fn = OPERATORS[self.p["op"]]
        bit = fn(ins["a"], ins["b"]).named("holds")
        ref = functools.partial(_float_compare, self.p["op"])
        dp.output("out", dp.ideal(ref, bit, ins["a"], ins["b"]).named("out"))


def _float_compare(op: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The float face: 1.0 where ``a op b`` holds, else 0.0 (a module function, so a datapath pickles)."""
    return np.asarray(OPERATORS[op](np.asarray(a, dtype=float), np.asarray(b, dtype=float)), dtype=np.float64)
