"""Square root by the restoring digit recurrence, one result bit per iteration, unrolled into the op graph.

The input's raw value, scaled by ``2^(2F − f)`` for the output's F fractional bits and the input's f (shifted
left exactly, or truncated when ``2F < f``), is an integer radicand R; the root Q = ⌊√R⌋ has P = ⌈bits(R)/2⌉
bits, found from the top. The iteration for bit p subtracts the trial ``(2·q + 2^p)·2^p`` (the growth of the
square when bit p is set) from the remainder; where the difference is not negative, it becomes the remainder
and the bit is set. The next iteration's trial is formed for both outcomes beside the subtraction and then
selected, so that one iteration is a subtractor and two multiplexers deep (one per clock cycle at 100 MHz).
``iterations`` computes the top bits only (at most P); the bits below stay 0. A negative input gives 0. The
output is Q with F fractional bits, resized into ``format`` (saturating, when ``format`` cannot hold the
largest root).

Error bound (:meth:`Sqrt.error_bound`), against ``numpy.sqrt`` of the same input value (of 0 for a negative
one), for roots inside ``format``: the root is truncated, by less than one step of the last bit computed,
``2^(P − iterations − F)``. A truncated radicand adds nothing: ⌊√⌊y⌋⌋ = ⌊√y⌋ for every y ≥ 0 (for
n = ⌊√y⌋, n² is an integer ≤ y, so n² ≤ ⌊y⌋).
"""

from __future__ import annotations

import numpy as np

from ..fixed import Format, Overflow, Rounding
from ..ops import select
from ..spec.schema import FormatRef, Integer
from ._base import Block

__all__ = ["Sqrt"]


class Sqrt(Block):
    TYPE = "sqrt"
    INPUTS = ("in",)
    PARAMS = {
        "format": FormatRef(),
        "iterations": Integer(minimum=1, maximum=64),
    }
    WORDLENGTH_PARAMS = ("iterations",)

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fin, out = in_formats["in"], self.p["format"]
        self.shift = 2 * out.frac - fin.frac  # the radicand is raw · 2^shift
        mag = fin.width - (1 if fin.signed else 0)  # bits of a non-negative input's raw
        self.r_fmt = Format(False, max(1, mag + self.shift), 0)  # a right shift drops bits: fewer
        self.bits = (self.r_fmt.width + 1) // 2
        n = self.p["iterations"]
        if n > self.bits:
            raise self.error(
                f"its iterations are {n}, but the root of its {fin} input in {out} has only {self.bits} bits, one "
                f"per iteration; at most {self.bits}.",
                "iterations",
            )
        self.out_formats = {"out": out}
        return self.out_formats

    def error_bound(self) -> float:
        """Worst-case |error| against the float face, for roots that ``format`` holds."""
        frac = self.p["format"].frac
        skipped = self.bits - self.p["iterations"]
        return 2.0 ** (skipped - frac)

    def build(self, dp, ins):
        x = ins["in"]
        rf = self.r_fmt
        r = x.shift(x.format.frac + self.shift).resize(Format(x.format.signed, rf.width + 1, 0))
        if x.format.signed:
            r = select(r < dp.const(0, r.format), dp.const(0, r.format), r)
        rem = r.resize(rf).named("radicand")
        qf = Format(False, self.bits, 0)
        q = dp.const(0, qf)
        top = self.bits - 1
        last = top - self.p["iterations"] + 1
        # The trial of bit p is (q + 2^p)^2 - q^2 = q·2^(p+1) + 2^2p, q holding the bits above p. The next
        # trial is computed for both outcomes of this bit while its subtraction runs, and then selected: the
        # loop from one bit to the next is a subtractor and a multiplexer, the adders are beside it.
        trial = dp.const(1 << (2 * top), Format(False, 2 * top + 1, 0)).named(f"trial{top}")
        for p in range(top, last - 1, -1):
            diff = (rem - trial).named(f"diff{p}")  # one subtractor: its sign is the comparison
            take = (diff >= dp.const(0, diff.format)).named(f"take{p}")
            if p > last:  # the trial of bit p-1: q'·2^p + 2^(2p-2), q' = q or q + 2^p
                base = q.shift(p)
                t0 = base + dp.const(1 << (2 * p - 2), Format(False, 2 * p - 1, 0))
                t1 = base + dp.const((1 << (2 * p)) + (1 << (2 * p - 2)), Format(False, 2 * p + 1, 0))
                tf = Format(False, max(t0.format.width, t1.format.width), 0)
                next_trial = select(take, t1.resize(tf), t0.resize(tf)).named(f"trial{p - 1}")
            rem = select(take, diff.resize(rf), rem).named(f"rem{p}")
            q = select(take, (q + dp.const(1 << p, qf)).resize(qf), q).named(f"q{p}")
            if p > last:
                trial = next_trial
        root = q.shift(-self.p["format"].frac)
        out = root.resize(self.p["format"], Rounding.TRUNCATE, Overflow.SATURATE)
        dp.output("out", dp.ideal(_sqrt, out, x).named("out"))


def _sqrt(x: np.ndarray) -> np.ndarray:
    """The float reference: ``numpy.sqrt``, 0 for a negative input (as the hardware gives)."""
    return np.sqrt(np.maximum(np.asarray(x, dtype=float), 0.0))
