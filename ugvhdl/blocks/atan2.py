"""atan2 by a CORDIC in vectoring mode: one micro-rotation per iteration, unrolled and pipelined or word-serial.

The float face is ``numpy.arctan2``; the bit-true and hardware faces run the same integer iterations:

1. align both inputs to one binary point and scale them into ``width`` bits, leaving two guard bits for the
   CORDIC gain (1.647) and the diagonal (√2);
2. quadrant handling: for ``x < 0`` rotate by π (negate both) and start the angle at ±π (+π when ``y >= 0``),
   so the result lies in (-π, π] up to the CORDIC residual;
3. ``iterations`` micro-rotations by ±atan(2^-i), arithmetic shifts (toward −∞), the angle table rounded to
   nearest in the accumulator format (``guard`` extra fractional bits);
4. the accumulated angle rounded into ``format``.

atan2(0, 0) is defined as 0, on all three faces (and so on every backend). A truck that stands on its waypoint
has no bearing to steer by; 0 is what ``numpy.arctan2`` and C's ``atan2`` give for (+0, +0), so the float
reference keeps its meaning, and it needs no state (the other candidate, the previous bearing, would add a
register and a ``valid`` strobe to a stateless block). Without the rule, the micro-rotations of the zero
vector all turn the same way and accumulate about +1.74 rad.

The zero test is cheap: after the quadrant handling x >= 0, and each micro-rotation adds |y >> i| to x (at
least 1 when y < 0), so x never decreases and x_1 = x_0 + |y_0|. For i >= 1, x_i = 0 therefore holds exactly
for the zero vector. The iteration two before the last tests x there into a one-bit flag that travels with
its sample, and the last iteration puts out 0 when the flag is set: a comparator and two flip-flops. (Not later: the
last iteration uses only the sign of y, so the low bits of the last x registers are dead and synthesis removes
them; testing them would keep them. With fewer than three iterations the last one tests x = y = 0.)
"The zero vector" is what the CORDIC sees: exactly x = y = 0 unless the inputs are shifted right into the
datapath (``width`` too small for them), in which case vectors shorter than one datapath LSB in the positive
quadrant count as zero too.

The micro-rotations are one :meth:`~ugvhdl.ops.Datapath.loop` over the iteration index ``i`` (the shifts are
``x >> i``, the angle a ROM read at ``i``, the zero test a flag carried from iteration ``_zero_stage`` on), so
``architecture`` picks the hardware without touching the arithmetic: ``parallel`` unrolls the loop (the index
folded away: the ops of a Python loop over the stages, pipelined by the schedule), ``serial`` builds one
micro-rotation and reuses it ``iterations`` times under a counter, its shifts by ``i`` shift registers (see
``ugvhdl.ops.loop``). Both give the same integers.

Worst-case angle error (:meth:`Atan2.error_bound`): the residual of the last micro-rotation, atan(2^-(n-1)),
plus the rounding of the n table entries and of the output, plus the truncation of the shifted x/y values,
which matters only for short vectors and is bounded by ``n·2/|v|`` radians for a scaled vector length |v|.
"""

from __future__ import annotations

import math

import numpy as np

from ..fixed import Format, Overflow, Rounding
from ..limits import ARCHITECTURES
from ..ops import BIT, Val, select
from ..spec.schema import Choice, FormatRef, Integer
from ._base import Block


class Atan2(Block):
    TYPE = "atan2"
    INPUTS = ("y", "x")
    PARAMS = {
        "format": FormatRef(),
        "iterations": Integer(minimum=1, maximum=48, default=16),
        "width": Integer(minimum=8, maximum=64, default=24),
        "architecture": Choice(*ARCHITECTURES, default=None),
    }
    WORDLENGTH_PARAMS = ("iterations", "width")
    ARCHITECTURES = ("serial", "parallel")

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        fx, fy = in_formats["x"], in_formats["y"]
        n, w = self.p["iterations"], self.p["width"]
        self.frac = max(fx.frac, fy.frac)
        bits = max(f.int_bits + self.frac + (0 if f.signed else 1) for f in (fx, fy))
        self.scale = w - 2 - bits  # left shift into the datapath (negative: right shift, precision lost)
        self.shift_x = self.frac - fx.frac + self.scale
        self.shift_y = self.frac - fy.frac + self.scale
        out = self.p["format"]
        self.guard = math.ceil(math.log2(n)) + 2
        self.z_fmt = Format(True, out.frac + self.guard + 4, out.frac + self.guard)
        zscale = 2.0**self.z_fmt.frac
        self.table = [round(math.atan(2.0**-i) * zscale) for i in range(n)]
        useful = sum(1 for v in self.table if v != 0)
        if useful < n:  # micro-rotations by an angle of 0: the angle is final after the last useful one
            self.warn(
                f"its {n} iterations rotate by atan(2^-i), which quantises to 0 in the angle accumulator "
                f"({self.z_fmt}) from i = {useful} on, so the last {n - useful} add latency and no precision.",
                "iterations",
            )
        self.pi = round(math.pi * zscale)
        self.out_formats = {"out": out}
        return self.out_formats

    @property
    def _zero_stage(self) -> int:
        """The stage that tests for the zero vector: i >= 1, and early enough that all of its x register is
        live (the last stage uses only the sign of y, so the low bits of the x registers before it are dead)."""
        last = self.p["iterations"] - 1
        return last if last < 2 else max(1, last - 2)

    def error_bound(self, vector_length: float | np.ndarray) -> float | np.ndarray:
        """Worst-case |error| in radians for input vectors of the given length (in real units)."""
        n = self.p["iterations"]
        out = self.p["format"]
        residual = math.atan(2.0 ** -(n - 1))
        table = n * 0.5 * 2.0**-self.z_fmt.frac + 0.5 * 2.0**-out.frac
        scaled = np.asarray(vector_length) * 2.0 ** (self.frac + self.scale)
        with np.errstate(divide="ignore"):
            trunc = np.where(scaled > 0, (n + 2) * 2.0 / np.maximum(scaled, 1e-300), np.pi)
        return residual + table + trunc

    def build(self, dp, ins):
        w, zf = Format(True, self.p["width"], 0), self.z_fmt

        def scaled(v: Val, s: int) -> Val:  # the raw times 2**s, as an integer of the datapath
            return v.shift(v.format.frac + s).resize(w)

        zero = dp.const(0, w)
        xs, ys = scaled(ins["x"], self.shift_x).named("xs"), scaled(ins["y"], self.shift_y).named("ys")
        left = (xs < zero).named("left")  # x < 0: rotate by π
        x = select(left, (-xs).resize(w), xs).named("x0")
        y = select(left, (-ys).resize(w), ys).named("y0")
        pi, minus_pi, z0 = dp.const(self.pi, zf), dp.const(-self.pi, zf), dp.const(0, zf)
        z = select(left, select(ys >= zero, pi, minus_pi), z0).named("z0")
        zs, n = self._zero_stage, len(self.table)
        reals = [v * 2.0**-zf.frac for v in self.table]

        def rotate(i: Val, carried: tuple[Val, ...]) -> tuple[Val, ...]:
            """One micro-rotation by ±atan(2^-i); in iteration ``_zero_stage`` it also tests for the zero
            vector (see the module's docstring), a flag carried to the end."""
            x, y, z, is_zero = carried
            test = (x == zero) & (y == zero) if zs == n - 1 else x == zero
            is_zero = select(i == dp.literal(zs, i.format), test.named("zero{next}"), is_zero)
            up = (y >= zero).named("up{i}")
            x_shifted, y_shifted = x >> i, y >> i
            angle = dp.rom(self.table, reals, i, zf)
            return (
                select(up, x + y_shifted, x - y_shifted).resize(w).named("x{next}"),
                select(up, y - x_shifted, y + x_shifted).resize(w).named("y{next}"),
                select(up, z + angle, z - angle).resize(zf).named("z{next}"),
                is_zero,
            )

        serial = self.architecture == "serial"
        _x, _y, z, is_zero = dp.loop(
            n, (x, y, z, dp.literal(0, BIT)), rotate, names=("x", "y", "z", "zero"), serial=serial
        )
        z = select(is_zero, z0, z).named("angle")
        angle = z.resize(self.p["format"], Rounding.ROUND, Overflow.SATURATE)
        dp.output("out", dp.ideal(_atan2, angle, ins["y"], ins["x"]).named("out"))


def _atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The float reference: ``numpy.arctan2``, with atan2(0, 0) := 0 for either sign of zero (IEEE gives ±π
    for x = -0)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return np.where((x == 0) & (y == 0), 0.0, np.arctan2(y, x))
