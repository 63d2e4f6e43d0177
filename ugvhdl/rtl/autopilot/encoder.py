"""The wheel encoder's decoder: counts of one sample, as :func:`ugvhdl.vehicle.model.encoder_counts` gives them."""

from __future__ import annotations

from amaranth.hdl import Cat, Module, Mux, Signal, signed, unsigned
from amaranth.lib import wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

from ...vehicle.model import CountScale
from ._shift_add import clamped_magnitude, offset_saturated, shift_add

__all__ = ["PIN_LATENCY", "CountScaler", "EncoderDecoder"]

#: Clock cycles from a pin to the count: a change of the pins in cycle t counts in a ``sample`` strobe of
#: cycle t + PIN_LATENCY or later (the two synchroniser stages).
PIN_LATENCY = 2


class EncoderDecoder(wiring.Component):
    """Counts since the previous ``sample`` strobe, latched into ``count`` at the strobe (readable a cycle later).

    Quadrature: A and B in Gray code, +1 when A leads, −1 when B leads, signed counts; a change of both pins at
    once (the wheel too fast for the clock) counts nothing and sets the sticky ``skipped``. Single channel: every
    edge of A counts +1, unsigned. The counts wrap at ``counter_bits``; the design checker keeps a sample's
    counts at the highest wheel speed within them.
    """

    def __init__(self, counter_bits: int, quadrature: bool = True) -> None:
        self.quadrature = quadrature
        shape = signed(counter_bits) if quadrature else unsigned(counter_bits)
        super().__init__({"a": In(1), "b": In(1), "sample": In(1), "count": Out(shape), "skipped": Out(1)})

    def elaborate(self, platform) -> Module:
        m = Module()
        a, b, pa, pb = Signal(), Signal(), Signal(), Signal()
        m.submodules.sync_a = FFSynchronizer(self.a, a)
        m.submodules.sync_b = FFSynchronizer(self.b, b)
        m.d.sync += [pa.eq(a), pb.eq(b)]
        step = Signal(signed(2))
        if self.quadrature:
            # the position modulo 4 of the pins (A, B): 00 -> 0, 10 -> 1, 11 -> 2, 01 -> 3
            def gray(x, y):
                return Cat(x ^ y, y)

            diff = Signal(2)
            m.d.comb += diff.eq(gray(a, b) - gray(pa, pb))
            m.d.comb += step.eq(Mux(diff == 1, 1, Mux(diff == 3, -1, 0)))
            with m.If(diff == 2):
                m.d.sync += self.skipped.eq(1)
        else:
            m.d.comb += step.eq(a != pa)
        acc = Signal(self.count.shape())
        with m.If(self.sample):
            m.d.sync += [self.count.eq(acc + step), acc.eq(0)]
        with m.Else():
            m.d.sync += acc.eq(acc + step)
        return m


class CountScaler(wiring.Component):
    """A sample's counts onto a raw speed input: :func:`ugvhdl.vehicle.model.counts_raw`, bit for bit.

    By shift and add from a ``start`` strobe, one bit of the counts a cycle: at most :meth:`latency` cycles
    until ``ready`` is high again and ``raw`` holds the result (0 from power-on).
    """

    def __init__(self, scale: CountScale, counter_bits: int, signed_counts: bool) -> None:
        self.scale, self.counter_bits = scale, counter_bits
        shape = signed(counter_bits) if signed_counts else unsigned(counter_bits)
        super().__init__({"counts": In(shape), "start": In(1), "raw": Out(signed(scale.fmt.width)), "ready": Out(1)})

    def latency(self) -> int:
        """Cycles from ``start`` until ``raw`` holds the result, at most."""
        return self.counter_bits + 2

    def elaborate(self, platform) -> Module:
        m = Module()
        s, fmt = self.scale, self.scale.fmt
        n = self.counter_bits
        counts = self.counts
        negative = counts < 0 if counts.shape().signed else 0
        mag = clamped_magnitude(counts, None, None, n) if counts.shape().signed else counts
        mul = shift_add(m, self.start, mag, negative, s.k, (1 << (s.shift - 1)) if s.shift else 0, n, s.k.bit_length())
        m.d.comb += self.ready.eq(~mul.busy)
        with m.If(mul.finished):
            r = mul.acc >> s.shift
            m.d.sync += self.raw.eq(offset_saturated(0, r, mul.negative, fmt.min_raw, fmt.max_raw, fmt.width))
        return m
