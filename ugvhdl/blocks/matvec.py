"""A constant matrix times a vector, ``out = M · in``: state-space models and fixed-gain estimators.

The block has one input per column of ``matrix`` (``in0``, ``in1``, ...) and one output per row (``out0``,
``out1``, ...). Every entry is a gain, quantised to nearest into ``gain_format`` (by default, like every gain,
the signed format of one hard-multiplier operand with the most fractional bits that holds the largest
magnitude, so that one format serves the whole matrix); an entry that quantises to 0 costs no multiplier, and
one that is lost or moved by more than 10 % is warned about at the matrix. Each row's products are summed
exactly in a balanced tree, then resized into ``format`` (if given) with ``rounding`` and ``overflow``.

Error bound of output j (:meth:`MatVec.error_bound`), against the float face (the entries as written) on the
same input values: ``Σ_k |M_jk − Q(M_jk)| · max|in_k|`` over the input formats' ranges, plus the output's
rounding (half a step for ``round``/``convergent``, a step for ``truncate``; 0 without ``format``), as long
as the sum stays inside ``format``.
"""

from __future__ import annotations

from typing import Any

from ..fixed import Format
from ..ops import Datapath, Val
from ..spec._yaml import Node
from ..spec.schema import INVALID, Context, Field, FormatRef, ListOf, Number, item
from ._base import Block, auto_gain_format, output_resize_params

__all__ = ["MatVec"]

MAX_SIZE = 16


class Matrix(Field):
    """A list of rows of numbers, all rows of one length, at most 16 by 16."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        rows = ListOf(ListOf(Number(), min_length=1), min_length=1).check(node, ctx, what)
        if rows is INVALID:
            return INVALID
        if len(rows) > MAX_SIZE:
            return ctx.error(f"{what} has {len(rows)} rows; a matvec block has at most {MAX_SIZE}.", node.loc)
        for i, r in enumerate(rows):
            if len(r) != len(rows[0]):
                return ctx.error(
                    f"{item(what, i)} has {len(r)} entries, but the first row has {len(rows[0])}; every row of a "
                    "matrix has one entry per input.",
                    node.value[i].loc,
                )
        if len(rows[0]) > MAX_SIZE:
            return ctx.error(f"{what} has {len(rows[0])} columns; a matvec block has at most {MAX_SIZE}.", node.loc)
        return [[float(v) for v in r] for r in rows]


class MatVec(Block):
    TYPE = "matvec"
    PARAMS = {
        "matrix": Matrix(),
        "gain_format": FormatRef(required=False, default=None),
        **output_resize_params(),
    }
    GAIN_FORMATS = ("gain_format",)

    VARIABLE_PORTS = True

    @classmethod
    def ports(cls, node, params):
        if params is INVALID:
            return None
        m = params["matrix"]
        return tuple(f"in{k}" for k in range(len(m[0]))), tuple(f"out{j}" for j in range(len(m)))

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        m = self.p["matrix"]
        biggest = max(abs(v) for r in m for v in r)
        self.g_fmt = self.p["gain_format"] or auto_gain_format(biggest, self.gain_width)
        self.raws = [
            [self.constant(f"matrix[{j}][{k}]", v, self.g_fmt, "matrix") for k, v in enumerate(r)]
            for j, r in enumerate(m)
        ]
        scratch = Datapath(self.name)
        sums = self._sums(scratch, {p: scratch.input(p, f) for p, f in self.in_formats.items()})
        self.sum_formats = [s.format if s is not None else Format(True, 2, 0) for s in sums]
        out = self.p["format"]
        self.out_formats = {p: out or f for p, f in zip(self.OUTPUTS, self.sum_formats, strict=True)}
        return self.out_formats

    def error_bound(self) -> list[float]:
        """Worst-case |error| of each output against the float face, over the input formats' full ranges."""
        bounds = []
        for j, row in enumerate(self.p["matrix"]):
            e = 0.0
            for k, _v in enumerate(row):
                wanted, q, _f = self.constants[f"matrix[{j}][{k}]"]
                f = self.in_formats[f"in{k}"]
                e += abs(wanted - q) * max(abs(f.min_real), abs(f.max_real))
            out = self.out_formats[f"out{j}"]
            if out != self.sum_formats[j]:
                e += out.resolution * (1.0 if self.p["rounding"] == "truncate" else 0.5)
            bounds.append(e)
        return bounds

    def _sums(self, dp: Datapath, ins: dict[str, Val]) -> list[Val | None]:
        sums: list[Val | None] = []
        for j, row in enumerate(self.raws):
            terms = [
                (ins[f"in{k}"] * self.const(dp, f"matrix[{j}][{k}]")).named(f"p{j}_{k}")
                for k, raw in enumerate(row)
                if raw != 0
            ]
            while len(terms) > 1:  # a balanced adder tree: log2(columns) adders deep
                terms = [a + b for a, b in zip(terms[::2], terms[1::2], strict=False)] + terms[len(terms) & ~1 :]
            sums.append(terms[0].named(f"sum{j}") if terms else None)
        return sums

    def build(self, dp, ins):
        for j, s in enumerate(self._sums(dp, ins)):
            port = f"out{j}"
            if s is None:
                dp.output(port, dp.const(0, self.out_formats[port]).named(port))
            else:
                dp.output(port, self.resize_out(dp, s, port))
