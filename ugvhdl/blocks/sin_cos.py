"""Sine and cosine of an angle by a CORDIC in rotation mode: unrolled and pipelined, or word-serial.

The float face is ``numpy.sin``/``numpy.cos`` of the input; the bit-true and hardware faces run the same integer
iterations:

1. the angle, truncated into the accumulator format (``format``'s fractional bits plus ⌈log2 iterations⌉ + 2
   guard bits), is brought into (−π, π] by one correction of 2π, then into [−π/2, π/2] by a rotation by ±π,
   which negates both results. One correction suffices for inputs in (−3π, 3π], such as the difference of two
   angles in (−π, π] (as for ``wrap_angle``); a larger angle must be wrapped first;
2. the vector starts at (1/K, 0), with K = ∏ √(1 + 2^-2i) the CORDIC gain of the ``iterations`` rotations,
   in ``width`` bits with two integer bits (sign included);
3. ``iterations`` micro-rotations by ±atan(2^-i) toward z = 0, arithmetic shifts (toward −∞), the angles
   rounded to nearest in the accumulator;
4. x is the cosine and y the sine, negated after a rotation by π, rounded to nearest into ``format``
   (saturating: a result just above 1 is clipped where ``format`` has no room for it).

The micro-rotations are one :meth:`~ugvhdl.ops.Datapath.loop`, as in ``atan2``: ``parallel`` unrolls it,
``serial`` reuses one micro-rotation under a counter; both give the same integers.

Worst-case error of either output (:meth:`SinCos.error_bound`): the angle left after the last micro-rotation,
atan(2^-(n-1)), plus the angle's quantisation (the input's truncation, half a step for each of the n table
entries and for π and 2π), plus the truncations in the x/y datapath, at most √2 steps per iteration grown by at
most K < 1.65 in the rotations after it, plus the initial 1/K's rounding and the output's (half a step).
"""

from __future__ import annotations

import math

import numpy as np

from ..fixed import Format, Overflow, Rounding
from ..limits import ARCHITECTURES
from ..ops import Val, select
from ..spec.schema import Choice, FormatRef, Integer
from ._base import Block

__all__ = ["SinCos"]


class SinCos(Block):
    TYPE = "sin_cos"
    INPUTS = ("in",)
    OUTPUTS = ("sin", "cos")
    PARAMS = {
        "format": FormatRef(),
        "iterations": Integer(minimum=1, maximum=48, default=16),
        "width": Integer(minimum=8, maximum=64, default=24),
        "architecture": Choice(*ARCHITECTURES, default=None),
    }
    WORDLENGTH_PARAMS = ("iterations", "width")
    ARCHITECTURES = ("serial", "parallel")
    BUDGET_ROUNDING = Rounding.ROUND  # both outputs are rounded to nearest

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fin = in_formats["in"]
        out = self.p["format"]
        n = self.p["iterations"]
        if out.int_bits < (2 if out.signed else 1):
            raise self.error(
                f"its format {out} cannot hold 1 and -1 (sine and cosine); it needs two integer bits with the sign.",
                "format",
            )
        if not out.signed:
            raise self.error(f"its format {out} is unsigned, but sine and cosine are negative too.", "format")
        self.guard = math.ceil(math.log2(n)) + 2 if n > 1 else 2
        zfrac = out.frac + self.guard
        self.z_fmt = Format(True, zfrac + 4, zfrac)  # ±8 rad: the angle after the 2π correction, with room
        self.zin_fmt = Format(True, max(fin.int_bits + (0 if fin.signed else 1), 4) + zfrac, zfrac)
        self.in_trunc = fin.frac > zfrac
        scale = 2.0**zfrac
        self.table = [round(math.atan(2.0**-i) * scale) for i in range(n)]
        useful = sum(1 for v in self.table if v != 0)
        if useful < n:
            self.warn(
                f"its {n} iterations rotate by atan(2^-i), which quantises to 0 in the angle accumulator "
                f"({self.z_fmt}) from i = {useful} on, so the last {n - useful} add latency and no precision.",
                "iterations",
            )
        self.pi, self.two_pi, self.half_pi = (round(v * scale) for v in (math.pi, 2 * math.pi, math.pi / 2))
        self.xy_fmt = Format(True, self.p["width"], self.p["width"] - 2)
        gain = math.prod(math.sqrt(1 + 2.0 ** (-2 * i)) for i in range(n))
        self.gain = gain
        self.x0 = round(2.0**self.xy_fmt.frac / gain)
        self.out_formats = {"sin": out, "cos": out}
        return self.out_formats

    def error_bound(self) -> float:
        """Worst-case |error| of either output against numpy's sine and cosine of the same input value."""
        n = self.p["iterations"]
        zres, xyres = self.z_fmt.resolution, self.xy_fmt.resolution
        angle = math.atan(2.0 ** -(n - 1)) + (n / 2 + 1 + (1 if self.in_trunc else 0)) * zres
        datapath = (n * math.sqrt(2) + 0.5) * self.gain * xyres
        return angle + datapath + 0.5 * self.p["format"].resolution

    def build(self, dp, ins):
        zf, w = self.z_fmt, self.xy_fmt
        a = ins["in"]
        z = a.resize(self.zin_fmt).named("angle")
        pi, two_pi = dp.const(self.pi, zf), dp.const(self.two_pi, zf)
        # one correction by 2π into (-π, π], then a rotation by π into [-π/2, π/2]
        over, under = (z > pi).named("over"), (z < -pi).named("under")
        z = select(over, (z - two_pi).resize(self.zin_fmt), select(under, (z + two_pi).resize(self.zin_fmt), z))
        z = z.resize(zf).named("wrapped")
        half = dp.const(self.half_pi, zf)
        left, right = (z > half).named("left"), (z < -half).named("right")
        flip = (left | right).named("flip")
        z = select(left, (z - pi).resize(zf), select(right, (z + pi).resize(zf), z)).named("z0")
        x, y = dp.const(self.x0, w), dp.const(0, w)
        zero = dp.const(0, zf)
        reals = [v * 2.0**-zf.frac for v in self.table]

        def rotate(i: Val, carried: tuple[Val, ...]) -> tuple[Val, ...]:
            """One micro-rotation by ±atan(2^-i) toward z = 0."""
            x, y, z = carried
            up = (z >= zero).named("up{i}")
            xs, ys = x >> i, y >> i
            angle = dp.rom(self.table, reals, i, zf)
            return (
                select(up, x - ys, x + ys).resize(w).named("x{next}"),
                select(up, y + xs, y - xs).resize(w).named("y{next}"),
                select(up, z - angle, z + angle).resize(zf).named("z{next}"),
            )

        x, y, _z = dp.loop(
            len(self.table), (x, y, z), rotate, names=("x", "y", "z"), serial=self.architecture == "serial"
        )
        out = self.p["format"]

        def result(v, name):
            v = select(flip, -v, v.resize(Format(True, w.width + 1, w.frac)))
            # Rounded first into a format with room for the rounding's carry (exact), then saturated: the same
            # integers as one resize, as two ops that the schedule may put a register between.
            src = v.format
            wide = Format(True, src.width - src.frac + out.frac + 1, out.frac)
            v = v.resize(wide, Rounding.ROUND, Overflow.WRAP).named(f"{name}_rounded")
            return v.resize(out, Rounding.TRUNCATE, Overflow.SATURATE).named(name)

        dp.output("sin", dp.ideal(np.sin, result(y, "sin_q"), a).named("sin"))
        dp.output("cos", dp.ideal(np.cos, result(x, "cos_q"), a).named("cos"))
