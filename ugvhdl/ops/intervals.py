"""Static interval analysis of a datapath: a bound on every value for all inputs in their formats.

Unlike the word-length ranges (``ugvhdl/wordlength/ranges.py``, observed in simulation), these are bounds:
each rule is sound, and an op without a rule of its own is bounded by its format (which holds any value it can
take), so the analysis can only be loose, never wrong. Values are exact rationals in real units (raw / 2^frac).
A ``select`` on a comparison with a constant (a clamp: ``select(v > hi, hi, select(v < lo, lo, v))``) bounds
each branch with the comparison's outcome, which is what makes a clamp's result its limits.
"""

from __future__ import annotations

from fractions import Fraction

from ..fixed import Format
from .graph import Datapath, Op

__all__ = ["Interval", "format_interval", "output_intervals"]

Interval = tuple[Fraction, Fraction]


def format_interval(fmt: Format) -> Interval:
    """Every value ``fmt`` can hold."""
    step = Fraction(1, 2**fmt.frac) if fmt.frac >= 0 else Fraction(2**-fmt.frac)
    return fmt.min_raw * step, fmt.max_raw * step


def output_intervals(dp: Datapath, inputs: dict[str, Interval] | None = None) -> dict[str, Interval]:
    """A bound on each output of ``dp`` when each input lies in ``inputs[name]`` (default: its format)."""
    given = inputs or {}
    memo: dict[tuple[int, tuple], Interval] = {}

    def bound(o: Op, env: tuple[tuple[int, Interval], ...]) -> Interval:
        key = (id(o), env)
        if key not in memo:
            memo[key] = _meet(_rule(o, env), format_interval(o.fmt))
        return memo[key]

    def _rule(o: Op, env: tuple[tuple[int, Interval], ...]) -> Interval:
        refined = [r for op_id, r in env if op_id == id(o)]
        if refined:  # the innermost comparison's, which already holds the outer ones
            return refined[-1]
        k, a = o.kind, o.args
        if k == "input":
            return given.get(o.attrs["port"], format_interval(o.fmt))
        if k == "const":
            v = Fraction(o.attrs["raw"]) / Fraction(2) ** o.fmt.frac
            return v, v
        if k in ("add", "sub"):
            (x0, x1), (y0, y1) = bound(a[0], env), bound(a[1], env)
            return (x0 + y0, x1 + y1) if k == "add" else (x0 - y1, x1 - y0)
        if k == "neg":
            x0, x1 = bound(a[0], env)
            return -x1, -x0
        if k == "mul":
            (x0, x1), (y0, y1) = bound(a[0], env), bound(a[1], env)
            p = [x0 * y0, x0 * y1, x1 * y0, x1 * y1]
            return min(p), max(p)
        if k == "resize":
            x0, x1 = bound(a[0], env)
            lsb = Fraction(1, 2**o.fmt.frac) if o.fmt.frac >= 0 else Fraction(2**-o.fmt.frac)
            lo, hi = format_interval(o.fmt)
            x0, x1 = x0 - lsb, x1 + lsb  # any rounding moves a value by less than one LSB of the result
            if str(o.attrs["overflow"]) in ("saturate", "Overflow.SATURATE"):
                return max(x0, lo), min(x1, hi)
            return (x0, x1) if lo <= x0 and x1 <= hi else (lo, hi)
        if k == "select":
            cond, yes, no = a
            branches = [bound(v, e) for v, e in zip((yes, no), _refine(cond, env, bound), strict=True) if e is not None]
            return _join(*branches) if branches else format_interval(o.fmt)
        return format_interval(o.fmt)

    return {port: bound(o, ()) for port, o in dp.outputs.items()}


def _refine(cond: Op, env, bound) -> tuple[tuple | None, tuple | None]:
    """The environments in which ``cond`` is true and false (None: it cannot be): a comparison of a value with
    a constant narrows that value; anything else narrows nothing."""
    if cond.kind != "compare":
        return env, env
    x, y = cond.args
    op = cond.attrs["op"]
    if y.kind != "const" and x.kind == "const":
        x, y, op = y, x, {"<": ">", ">": "<", "<=": ">=", ">=": "<=", "==": "==", "!=": "!="}[op]
    if y.kind != "const" or op not in ("<", ">", "<=", ">="):
        return env, env
    k = bound(y, env)[0]
    x0, x1 = bound(x, env)
    # strict or not, the bound k itself is kept (sound, one LSB loose at most); an outcome that no value in
    # [x0, x1] gives is None: its branch cannot be taken
    below = (x0, min(x1, k)) if (x0 < k if op in ("<", ">=") else x0 <= k) else None
    above = (max(x0, k), x1) if (x1 > k if op in (">", "<=") else x1 >= k) else None
    true, false = (below, above) if op in ("<", "<=") else (above, below)
    return tuple(None if r is None else (*env, (id(x), r)) for r in (true, false))


def _meet(a: Interval, b: Interval) -> Interval:
    lo, hi = max(a[0], b[0]), min(a[1], b[1])
    return (lo, hi) if lo <= hi else a  # an empty meet means an unreachable branch: keep the looser bound


def _join(*bounds: Interval) -> Interval:
    return min(b[0] for b in bounds), max(b[1] for b in bounds)
