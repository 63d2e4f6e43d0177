"""atan2 by a CORDIC in vectoring mode, fully pipelined: one stage per iteration.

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
for the zero vector. The stage two before the last tests x there into a one-bit flag that travels with its
sample, and the last stage puts out 0 when the flag is set: a comparator and two flip-flops. (Not later: the
last stage uses only the sign of y, so the low bits of the last x registers are dead and synthesis removes
them; testing them would keep them. With fewer than three iterations the last stage tests x = y = 0.)
"The zero vector" is what the CORDIC sees: exactly x = y = 0 unless the inputs are shifted right into the
datapath (``width`` too small for them), in which case vectors shorter than one datapath LSB in the positive
quadrant count as zero too.

Worst-case angle error (:meth:`Atan2.error_bound`): the residual of the last micro-rotation, atan(2^-(n-1)),
plus the rounding of the n table entries and of the output, plus the truncation of the shifted x/y values,
which matters only for short vectors and is bounded by ``n·2/|v|`` radians for a scaled vector length |v|.
"""

from __future__ import annotations

import math

import numpy as np
from amaranth.hdl import Mux, Signal, signed

from ..fixed import FixedValue, Format, Overflow, Rounding, resize
from ..spec.schema import FormatRef, Integer
from ._base import Block, register


class Atan2(Block):
    TYPE = "atan2"
    INPUTS = ("y", "x")
    PARAMS = {
        "format": FormatRef(),
        "iterations": Integer(minimum=1, maximum=48, default=16),
        "width": Integer(minimum=8, maximum=64, default=24),
    }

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
    def latency(self) -> int:
        return self.p["iterations"] + 2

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

    # float ------------------------------------------------------------------------------------------------

    def float_step(self, ins, state):
        x, y = np.asarray(ins["x"], dtype=float), np.asarray(ins["y"], dtype=float)
        # atan2(0, 0) := 0 for either sign of zero (IEEE gives ±π for x = -0)
        return {"out": np.where((x == 0) & (y == 0), 0.0, np.arctan2(y, x))}, state

    # bit-true ---------------------------------------------------------------------------------------------

    @staticmethod
    def _shift(v, s: int):
        return v << s if s >= 0 else v >> -s

    def fixed_step(self, ins, state, events):
        x = self._shift(np.asarray(ins["x"]).astype(np.int64), self.shift_x)
        y = self._shift(np.asarray(ins["y"]).astype(np.int64), self.shift_y)
        neg = x < 0
        z = np.where(neg, np.where(y >= 0, self.pi, -self.pi), 0).astype(np.int64)
        x, y = np.where(neg, -x, x), np.where(neg, -y, y)
        last = len(self.table) - 1
        zero = None
        for i, a in enumerate(self.table):
            if i == self._zero_stage:  # atan2(0, 0) := 0 (see the module's docstring)
                zero = (x == 0) & (y == 0) if i == last else x == 0
            up = y >= 0
            x, y, z = (
                np.where(up, x + (y >> i), x - (y >> i)),
                np.where(up, y - (x >> i), y + (x >> i)),
                np.where(up, z + a, z - a),
            )
        z = np.where(zero, 0, z)
        out = resize(z, self.z_fmt, self.p["format"], Rounding.ROUND, Overflow.SATURATE)
        return {"out": out}, state

    # hardware ---------------------------------------------------------------------------------------------

    def elaborate(self, m, ins, valid):
        w = self.p["width"]
        zw = self.z_fmt.width

        def scaled(v: FixedValue, s: int):
            raw = v.as_value().as_signed() if v.format.signed else v.as_value().as_unsigned()
            return raw << s if s >= 0 else raw >> -s

        xs, ys = scaled(ins["x"], self.shift_x), scaled(ins["y"], self.shift_y)
        x = Signal(signed(w), name="x0")
        y = Signal(signed(w), name="y0")
        z = Signal(signed(zw), name="z0")
        neg = xs < 0
        m.d.sync += [
            x.eq(Mux(neg, -xs, xs)),
            y.eq(Mux(neg, -ys, ys)),
            z.eq(Mux(neg, Mux(ys >= 0, self.pi, -self.pi), 0)),
        ]
        last = len(self.table) - 1
        zero = None
        for i, a in enumerate(self.table):
            up = y >= 0
            zn = Signal(signed(zw), name=f"z{i + 1}")
            step = Mux(up, z + a, z - a)
            if i == self._zero_stage == last:  # fewer than three iterations: test x = y = 0 right here
                step = Mux(~(x.any() | y.any()), 0, step)
            elif i == self._zero_stage:  # atan2(0, 0) := 0 (see the module's docstring)
                zero = Signal(name=f"zero{i + 1}")
                m.d.sync += zero.eq(~x.any())  # not "x == 0": Verilator lints the "!x" it becomes
            elif i == last:
                step = Mux(zero, 0, step)
            elif zero is not None:  # the flag travels with its sample
                zero_next = Signal(name=f"zero{i + 1}")
                m.d.sync += zero_next.eq(zero)
                zero = zero_next
            m.d.sync += zn.eq(step)
            if i < last:  # the last stage only needs the angle
                xn, yn = Signal(signed(w), name=f"x{i + 1}"), Signal(signed(w), name=f"y{i + 1}")
                m.d.sync += [
                    xn.eq(Mux(up, x + (y >> i), x - (y >> i))),
                    yn.eq(Mux(up, y - (x >> i), y + (x >> i))),
                ]
                x, y = xn, yn
            z = zn
        angle = FixedValue(self.z_fmt, z).resize(self.p["format"], Rounding.ROUND, Overflow.SATURATE)
        return {"out": register(m, angle, "out")}, {}
