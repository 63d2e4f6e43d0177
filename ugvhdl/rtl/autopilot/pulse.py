"""Servo/ESC pulses in hardware: the counter tick, the pulse generator, the receiver's pulse capture, and the map
of a controller output onto a pulse width. Each counts whole ticks, as :mod:`ugvhdl.vehicle.model` does."""

from __future__ import annotations

from amaranth.hdl import Module, Mux, Signal, signed
from amaranth.lib import wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

from ...vehicle.model import PulseMap
from ._shift_add import clamped_magnitude, offset_saturated, shift_add

__all__ = ["PulseCapture", "PulseGenerator", "PulseMapper", "TickGenerator"]


class TickGenerator(wiring.Component):
    """``tick`` is high one cycle in every ``cycles_per_tick`` (always, for 1): the pulse counters' time base."""

    def __init__(self, cycles_per_tick: int) -> None:
        if cycles_per_tick < 1:
            raise ValueError(f"A tick needs at least one clock cycle, not {cycles_per_tick}.")
        self.cycles_per_tick = cycles_per_tick
        super().__init__({"tick": Out(1)})

    def elaborate(self, platform) -> Module:
        m = Module()
        n = self.cycles_per_tick
        if n == 1:
            m.d.comb += self.tick.eq(1)
            return m
        count = Signal(range(n), init=n - 1)
        m.d.comb += self.tick.eq(count == 0)
        m.d.sync += count.eq(Mux(count == 0, n - 1, count - 1))
        return m


class PulseGenerator(wiring.Component):
    """A pulse of ``width`` ticks at the start of every period of ``period`` ticks on ``pin``.

    ``width`` is latched in the cycle ``frame`` is high (the tick that starts a period), so a pulse is never cut
    or stretched by a change in the middle; until the first latch the width is ``init`` (the centre, so a servo
    is centred at power-on). A width of ``period`` or more keeps the pin high.
    """

    def __init__(self, period: int, width_bits: int, init: int = 0) -> None:
        if period < 2:
            raise ValueError(f"A pulse period needs at least 2 ticks, not {period}.")
        self.period, self.init = period, init
        super().__init__({"tick": In(1), "width": In(width_bits), "pin": Out(1), "frame": Out(1)})

    def elaborate(self, platform) -> Module:
        m = Module()
        pos = Signal(range(self.period))
        latched = Signal(self.width.shape(), init=self.init)
        m.d.comb += [self.frame.eq(self.tick & (pos == self.period - 1)), self.pin.eq(pos < latched)]
        with m.If(self.frame):
            m.d.sync += [pos.eq(0), latched.eq(self.width)]
        with m.Elif(self.tick):
            m.d.sync += pos.eq(pos + 1)
        return m


class PulseCapture(wiring.Component):
    """The width of each pulse on ``pin`` in ticks, and whether the receiver is lost.

    The pin is synchronised (two flip-flops). While it is high the ticks are counted; at its falling edge a
    count within ``pulse_min``..``pulse_max`` becomes ``width`` with a one-cycle ``valid`` (others are glitches
    and ignored). ``lost`` is high from power-on, and again once ``lost_after`` ticks have passed without a
    valid pulse. A pulse of exactly w ticks from a :class:`PulseGenerator` on the same tick reads as w.
    """

    def __init__(self, pulse_min: int, pulse_max: int, lost_after: int) -> None:
        if not 1 <= pulse_min < pulse_max or lost_after < 1:
            raise ValueError(f"A capture needs 1 <= pulse_min < pulse_max and lost_after >= 1, not {locals()}.")
        self.pulse_min, self.pulse_max, self.lost_after = pulse_min, pulse_max, lost_after
        super().__init__(
            {"tick": In(1), "pin": In(1), "width": Out(range(pulse_max + 1)), "valid": Out(1), "lost": Out(1)}
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        level, before = Signal(), Signal()
        m.submodules.sync_pin = FFSynchronizer(self.pin, level)
        m.d.sync += before.eq(level)
        count = Signal(range(self.pulse_max + 2))
        silence = Signal(range(self.lost_after + 1), init=self.lost_after)
        with m.If(~level):
            m.d.sync += count.eq(0)
        with m.Elif(self.tick & (count <= self.pulse_max)):
            m.d.sync += count.eq(count + 1)
        fell = before & ~level
        good = (count >= self.pulse_min) & (count <= self.pulse_max)
        m.d.comb += [self.valid.eq(fell & good), self.lost.eq(silence == self.lost_after)]
        with m.If(self.valid):
            m.d.sync += [self.width.eq(count), silence.eq(0)]
        with m.Elif(self.tick & (silence != self.lost_after)):
            m.d.sync += silence.eq(silence + 1)
        return m


class PulseMapper(wiring.Component):
    """A controller output (``raw``, signed, in its format) onto a pulse width in ticks: the
    :class:`~ugvhdl.vehicle.model.PulseMap` of :func:`~ugvhdl.vehicle.model.pulse_ticks`, bit for bit.

    The product is made by shift and add, one bit of the command a cycle, from a ``start`` strobe (the
    controller's ``done``): at most the limit's width plus one cycles, against a sample period of millions,
    and no multiplier block (the iCE40UP5K's eight are the controller's). ``ticks`` holds the last result
    (``centre`` from power-on, which is the map of 0); ``ready`` is high while no product is being made.
    """

    def __init__(self, pulse: PulseMap, raw_width: int) -> None:
        self.map = pulse
        super().__init__(
            {
                "raw": In(signed(raw_width)),
                "start": In(1),
                "ticks": Out(range(pulse.high + 1), init=pulse.centre),
                "ready": Out(1),
            }
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        p = self.map
        lim_bits = p.limit.bit_length() + 1
        raw = self.raw
        mag = clamped_magnitude(raw, p.limit, p.limit, lim_bits)
        negative = (raw > 0) if p.reversed else (raw < 0)  # the sign of the clamped command, reversed or not
        k_bits = max(p.k_pos, p.k_neg).bit_length()
        k = Mux(negative, p.k_neg, p.k_pos)
        mul = shift_add(m, self.start, mag, negative, k, 1 << (p.shift - 1), lim_bits, k_bits)  # half rounds
        m.d.comb += self.ready.eq(~mul.busy)
        with m.If(mul.finished):
            step = mul.acc >> p.shift
            m.d.sync += self.ticks.eq(offset_saturated(p.centre, step, mul.negative, p.low, p.high, len(self.ticks)))
        return m
