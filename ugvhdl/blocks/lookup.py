"""A function of one input, tabulated into a ROM on a uniform grid and interpolated linearly.

The table is given as ``points`` (``[[x0, y0], [x1, y1], ...]``, the x equally spaced and increasing), or as a
``formula`` of ``x`` (:mod:`ugvhdl.blocks._formula`: a restricted ``ast`` reading, never ``eval``) sampled at
``segments + 1`` points of ``range``, in float64 at check time. The float face is that table interpolated
(``numpy.interp``, held constant beyond its ends), so the block's reference is the table, not the formula.

The hardware and the bit-true model compute the table coordinate ``u = (x − x0) · s``, with ``s`` the number of
segments per unit of x quantised like a gain (a power of two is exact), clamp it to ``[0, segments]``, and
truncate it to ``fraction_bits`` fractional bits. Its integer part ``i`` addresses two ROMs, the entries
``T[i]`` in ``table_format`` (round to nearest) and their differences ``D[i] = T[i+1] − T[i]`` (exact, with a
last entry ``D[segments] = 0`` so that ``u = segments`` gives ``T[segments]``); the output is
``T[i] + D[i]·f`` for the fraction ``f``, resized into ``format`` with ``rounding`` (saturating).

Error bound (:meth:`Lookup.error_bound`, against the float face on the same input values):
half a step of ``table_format`` (the entries' rounding: an interpolation of rounded entries is off by at most as
much) plus ``max|ΔT|·Δu`` (the steepest segment times the error in ``u``: the quantisation of ``x0`` and of
``s`` over the range, and the truncation of ``u``) plus the output's rounding (half a step, or a step for
``truncate``). The interpolation error of the table against a formula is the design's choice of ``segments``
(at most ``h²/8·max|f''|`` for a segment width ``h``), not part of the bound.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from ..fixed import Format, Overflow, Rounding
from ..limits import MAX_TABLE_SEGMENTS
from ..ops import clamp
from ..spec._yaml import Node
from ..spec.schema import INVALID, Choice, Context, Field, FormatRef, Integer, ListOf, Number, item
from ._base import Block, auto_gain_format
from ._formula import FormulaField

__all__ = ["Lookup"]


class Points(Field):
    """A table ``[[x, y], ...]``: two to :data:`~ugvhdl.limits.MAX_TABLE_SEGMENTS` + 1 pairs of numbers, the x
    increasing in equal steps."""

    def check(self, node: Node, ctx: Context, what: str) -> object:
        if isinstance(node.value, list) and len(node.value) > MAX_TABLE_SEGMENTS + 1:  # before checking each
            return ctx.error(
                f"{what} has {len(node.value)} points; a table has at most {MAX_TABLE_SEGMENTS + 1} "
                f"({MAX_TABLE_SEGMENTS} segments).",
                node.loc,
            )
        pairs = ListOf(ListOf(Number())).check(node, ctx, what)
        if pairs is INVALID:
            return INVALID
        for i, p in enumerate(pairs):
            if len(p) != 2:
                return ctx.error(
                    f"{item(what, i)} must be a pair [x, y], not a list of {len(p)} numbers.", node.value[i].loc
                )
        if len(pairs) < 2:
            return ctx.error(f"{what} must have at least two points, not {len(pairs)}.", node.loc)
        xs = [p[0] for p in pairs]
        step = xs[1] - xs[0]
        if step <= 0:
            return ctx.error(
                f"{what} must have increasing x, but {item(what, 1)} has x {xs[1]:g} after {xs[0]:g}.",
                node.value[1].value[0].loc,
            )
        for i in range(2, len(xs)):
            if abs((xs[i] - xs[i - 1]) - step) > 1e-9 * max(abs(step), abs(xs[i])):
                return ctx.error(
                    f"{what} must have x in equal steps (the table is addressed by the input's bits), but "
                    f"{item(what, i)} is {xs[i] - xs[i - 1]:g} after the previous point, not {step:g}.",
                    node.value[i].value[0].loc,
                )
        return [(float(x), float(y)) for x, y in pairs]


class Lookup(Block):
    TYPE = "lookup"
    INPUTS = ("in",)
    PARAMS = {
        "format": FormatRef(),
        "points": Points(required=False, default=None),
        "formula": FormulaField(required=False, default=None),
        "range": ListOf(Number(), required=False, default=None),
        "segments": Integer(minimum=1, maximum=MAX_TABLE_SEGMENTS, default=32),
        "fraction_bits": Integer(minimum=1, maximum=32, default=12),
        "table_format": FormatRef(required=False, default=None),
        "scale_format": FormatRef(required=False, default=None),
        "rounding": Choice(*(r.value for r in Rounding), default="round"),
    }
    WORDLENGTH_PARAMS = ("fraction_bits",)
    IMPLICIT_FORMATS = {"table_format": "format"}
    GAIN_FORMATS = ("scale_format",)

    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        """The table's breakpoints and values in float64, from the points or the formula."""
        points, formula, rng = self.p["points"], self.p["formula"], self.p["range"]
        if (points is None) == (formula is None):
            both = "both 'points' and 'formula'" if points is not None else "neither 'points' nor 'formula'"
            raise self.error(f"has {both}; give the table as one of them.", "points" if points else None)
        if points is not None:
            if rng is not None:
                raise self.error("has 'points' and 'range'; the points' x give the range.", "range")
            if "segments" in self.spec.param_locs:
                raise self.error("has 'points' and 'segments'; the points give the segments.", "segments")
            xs, ys = (np.array(c, dtype=float) for c in zip(*points, strict=True))
            return xs, ys
        if rng is None:
            raise self.error("has a 'formula' but no 'range: [from, to]' to tabulate it over.", "formula")
        if len(rng) != 2 or not rng[0] < rng[1]:
            shown = ", ".join(f"{v:g}" for v in rng)
            raise self.error(f"its range must be [from, to] with from < to, not [{shown}].", "range")
        xs = np.linspace(rng[0], rng[1], self.p["segments"] + 1)
        ys = formula(xs)
        bad = ~np.isfinite(ys)
        if bad.any():
            raise self.error(
                f"its formula '{formula}' is not finite at x = {xs[np.argmax(bad)]:g}, a point of its table.",
                "formula",
            )
        return xs, ys

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fin = in_formats["in"]
        self.xs, self.ys = self._grid()
        n = len(self.xs) - 1
        self.segments = n
        out = self.p["format"]
        self.t_fmt = self.p["table_format"] or out
        traw = [self._entry(i, y) for i, y in enumerate(self.ys)]
        self.table = traw
        self.diffs = [b - a for a, b in itertools.pairwise(traw)] + [0]  # D[segments] = 0
        self.d_fmt = Format(True, self.t_fmt.width + 1, self.t_fmt.frac)
        lo, hi = float(self.xs[0]), float(self.xs[-1])
        # x0 in the input's format, one bit wider so that any grid start near the range's end fits
        self.x0_fmt = Format(True, fin.width + 2, fin.frac)
        if not self.x0_fmt.min_real <= lo <= self.x0_fmt.max_real:
            raise self.error(f"its table starts at x = {lo:g}, outside the input's format {fin}.", self._table_param)
        self.constant("x0", lo, self.x0_fmt, self._table_param)
        scale = n / (hi - lo)
        self.s_fmt = self.p["scale_format"] or auto_gain_format(scale, self.gain_width)
        self.constant("scale", scale, self.s_fmt, self._table_param, zero_means="every input reads the first entry")
        self.u_fmt = Format(False, max(1, n.bit_length()) + self.p["fraction_bits"], self.p["fraction_bits"])
        self.i_fmt = Format(False, max(1, n.bit_length()), 0)
        self.f_fmt = Format(False, self.p["fraction_bits"], self.p["fraction_bits"])
        self.out_formats = {"out": out}
        return self.out_formats

    @property
    def _table_param(self) -> str:
        return "points" if self.p["points"] is not None else "range"

    def _entry(self, i: int, y: float) -> int:
        raw = round(y * 2.0**self.t_fmt.frac)
        if not self.t_fmt.contains_raw(raw):
            where = self._table_param if self.p["points"] is not None else "formula"
            raise self.error(
                f"its table entry {i} (x = {self.xs[i]:g}) is {y:g}, outside its table format {self.t_fmt}.", where
            )
        return raw

    def error_bound(self) -> float:
        """Worst-case |error| against the float face (the table interpolated in float64), in output units."""
        out = self.p["format"]
        _l, x0q, _f = self.constants["x0"]
        _w, sq, _g = self.constants["scale"]
        lo, hi = float(self.xs[0]), float(self.xs[-1])
        du = abs(x0q - lo) * sq + (hi - lo) * abs(sq - self.segments / (hi - lo)) + 2.0 ** -self.p["fraction_bits"]
        steep = float(np.max(np.abs(np.diff(self.ys)))) + self.t_fmt.resolution
        rnd = out.resolution * (1.0 if self.p["rounding"] == "truncate" else 0.5)
        return 0.5 * self.t_fmt.resolution + steep * du + rnd

    def build(self, dp, ins):
        x = ins["in"]
        u = ((x - self.const(dp, "x0")).named("dx") * self.const(dp, "scale")).named("u_full")
        top = min(self.segments << u.format.frac, u.format.max_raw)
        zero, top = dp.const(0, u.format), dp.const(top, u.format)
        u, _ = clamp(u, zero, top)
        u = u.resize(self.u_fmt).named("u")
        i = u.resize(self.i_fmt).named("index")
        f = u.resize(self.f_fmt).named("frac")  # the low bits: the fraction within the segment
        reals = [float(v) for v in self.ys]
        t = dp.rom(self.table, reals, i, self.t_fmt, name="entry")
        slopes = [b - a for a, b in itertools.pairwise(reals)] + [0.0]
        d = dp.rom(self.diffs, slopes, i, self.d_fmt, name="slope")
        y = (t + (d * f).named("step")).named("sum")
        out = y.resize(self.p["format"], Rounding(self.p["rounding"]), Overflow.SATURATE)
        interp = functools.partial(np.interp, xp=self.xs, fp=self.ys)  # a function of the input alone
        dp.output("out", dp.ideal(interp, out, x).named("out"))
