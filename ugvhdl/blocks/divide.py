"""Division ``a / b`` by the restoring digit recurrence on magnitudes, one quotient bit per iteration.

Both inputs become magnitudes and integers scaled to one binary point: the quotient with the output's F
fractional bits is ``Q = ⌊|A|·2^k / |B|⌋`` for raws A, B and ``k = F + f_b − f_a`` (the side that needs it is
shifted left, exactly). Q has the magnitude bits of ``format`` (its width, less the sign of a signed format),
found from the top: the iteration for bit p compares the remainder with ``|B|·2^p`` and, where it is not
smaller, subtracts it and sets the bit (a subtractor and a multiplexer). ``iterations`` computes the top bits
only; the bits below stay 0. A quotient too large for ``format`` sets every bit: the largest magnitude, so
the recurrence saturates by itself. The sign is that of ``a·b``, and the result is rounded toward 0.
Division by 0 gives the end of ``format``'s range on the side of ``a``'s sign (the largest value for a = 0),
on every face.

Error bound (:meth:`Divide.error_bound`), against ``a / b`` in float64 on the same input values, for quotients
inside ``format``: the truncation toward 0, less than one step of the last bit computed,
``2^(bits − iterations − F)``.
"""

from __future__ import annotations

import functools

import numpy as np

from ..fixed import Format, Overflow
from ..ops import select
from ..spec.schema import FormatRef, Integer
from ._base import Block

__all__ = ["Divide"]


class Divide(Block):
    TYPE = "divide"
    INPUTS = ("a", "b")
    PARAMS = {
        "format": FormatRef(),
        "iterations": Integer(minimum=1, maximum=64),
    }
    WORDLENGTH_PARAMS = ("iterations",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fa, fb, out = in_formats["a"], in_formats["b"], self.p["format"]
        self.k = out.frac + fb.frac - fa.frac
        self.bits = out.width - (1 if out.signed else 0)
        n = self.p["iterations"]
        if n > self.bits:
            raise self.error(
                f"its iterations are {n}, but its format {out} holds a quotient of {self.bits} bits, one per "
                f"iteration; at most {self.bits}.",
                "iterations",
            )
        if not out.signed and (fa.signed or fb.signed):
            self.warn(f"its format {out} is unsigned, but its inputs are signed: a negative quotient gives 0.")
        self.out_formats = {"out": out}
        return self.out_formats

    def error_bound(self) -> float:
        """Worst-case |error| against the float face, for quotients that ``format`` holds."""
        return 2.0 ** (self.bits - self.p["iterations"] - self.p["format"].frac)

    def build(self, dp, ins):
        a, b = ins["a"], ins["b"]
        out = self.p["format"]

        def magnitude(v, scale):  # |raw| · 2^scale as an unsigned integer, and "v < 0" (None: never)
            f = v.format
            raw = v.shift(f.frac + scale)  # the raw's bits, moved by the scale: an integer, no hardware
            mf = Format(False, f.width - (1 if f.signed else 0) + 1 + scale, 0)
            if not f.signed:
                return raw.resize(mf), None
            neg = (v < dp.const(0, f)).named(f"{v.op.name}_neg")
            return select(neg, (-raw).resize(mf), raw.resize(mf)), neg

        num, a_neg = magnitude(a, max(self.k, 0))
        den, b_neg = magnitude(b, max(-self.k, 0))
        num, den = num.named("num"), den.named("den")
        rem = num
        qf = Format(False, self.bits, 0)
        q = dp.const(0, qf)
        for p in range(self.bits - 1, self.bits - 1 - self.p["iterations"], -1):
            trial = den.shift(p).named(f"trial{p}")
            diff = (rem - trial).named(f"diff{p}")  # one subtractor: its sign is the comparison
            take = (diff >= dp.const(0, diff.format)).named(f"take{p}")
            rem = select(take, diff.resize(num.format), rem).named(f"rem{p}")
            q = select(take, (q + dp.const(1 << p, qf)).resize(qf), q).named(f"q{p}")
        mag = q.shift(-out.frac)
        if a_neg is not None and b_neg is not None:
            negative = select(a_neg, ~b_neg, b_neg).named("negative")
        else:
            negative = a_neg if a_neg is not None else b_neg
        if negative is None:
            result = mag.resize(out, overflow=Overflow.SATURATE)
        elif out.signed:
            wide = Format(True, self.bits + 1, out.frac)
            result = select(negative, -mag, mag.resize(wide)).resize(out, overflow=Overflow.SATURATE)
        else:  # a negative quotient is below an unsigned format: 0
            result = select(negative, dp.const(0, out), mag.resize(out, overflow=Overflow.SATURATE))
        top, bottom = dp.const(out.max_raw, out), dp.const(out.min_raw, out)
        end = top if a_neg is None else select(a_neg, bottom, top)
        zero_b = (b == dp.const(0, b.format)).named("by_zero")
        result = select(zero_b, end, result.named("quotient"))
        reference = functools.partial(_divide, lo=out.min_real, hi=out.max_real)
        dp.output("out", dp.ideal(reference, result, a, b).named("out"))


def _divide(a: np.ndarray, b: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The float reference: ``a / b``; for ``b = 0`` the end of the output's range on the side of ``a``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = a / np.where(b == 0, 1.0, b)
    return np.where(b == 0, np.where(a < 0, lo, hi), q)
