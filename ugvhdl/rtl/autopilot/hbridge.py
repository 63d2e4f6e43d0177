"""An H-bridge throttle in hardware: a PWM of whole clock cycles a step and a direction pin, the map of a signed
command onto (duty, direction), and the choice by mode; bit for bit :func:`~ugvhdl.vehicle.model.hbridge_duty`,
:func:`~ugvhdl.vehicle.model.manual_duty` and :func:`~ugvhdl.vehicle.model.select_duty`."""

from __future__ import annotations

from amaranth.hdl import Module, Mux, Signal, signed
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ...fixed import Format
from ...vehicle.model import AUTO, MANUAL, DutyMap, duty_map, manual_duty_maps
from ...vehicle.spec import HBridge
from ._shift_add import clamped_magnitude, shift_add

__all__ = ["DutyMapper", "HBridgeOutput", "HBridgePwm"]


class HBridgePwm(wiring.Component):
    """A PWM of ``steps`` steps of ``cycles_per_step`` clock cycles on ``pwm``: high for ``duty`` steps from the
    start of each period (always, for ``duty`` = ``steps``), and the direction on ``dir``.

    Both are latched in the cycle ``frame`` is high (the last of a period), so neither changes within a period:
    the bridge never reverses while its output is on. From power-on the duty is 0.
    """

    def __init__(self, steps: int, cycles_per_step: int) -> None:
        if steps < 2 or cycles_per_step < 1:
            raise ValueError(f"A PWM needs at least 2 steps of at least one cycle, not {steps} of {cycles_per_step}.")
        self.steps, self.cycles_per_step = steps, cycles_per_step
        super().__init__(
            {"duty": In(range(steps + 1)), "direction": In(1), "pwm": Out(1), "dir": Out(1), "frame": Out(1)}
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        n = self.cycles_per_step
        pre = Signal(range(n), init=n - 1)
        step = Signal()
        m.d.comb += step.eq(pre == 0)
        if n > 1:
            m.d.sync += pre.eq(Mux(step, n - 1, pre - 1))
        pos = Signal(range(self.steps))
        duty = Signal.like(self.duty)
        m.d.comb += [self.frame.eq(step & (pos == self.steps - 1)), self.pwm.eq(pos < duty)]
        with m.If(self.frame):
            m.d.sync += [pos.eq(0), duty.eq(self.duty), self.dir.eq(self.direction)]
        with m.Elif(step):
            m.d.sync += pos.eq(pos + 1)
        return m


class DutyMapper(wiring.Component):
    """A signed ``raw`` onto (``duty``, ``dir``) by shift and add from a ``start`` strobe, as the pulse mapper:
    ``above`` maps commands from 0 up, ``below`` those under 0 (the same map twice for the controller's command;
    the receiver's two sides of ``neutral`` in MANUAL). ``duty`` holds the last result (0 from power-on)."""

    def __init__(self, above: DutyMap, below: DutyMap, raw_width: int) -> None:
        if (above.shift, above.steps, above.reversed) != (below.shift, below.steps, below.reversed):
            raise ValueError("The two sides of a duty map need one shift, one number of steps and one direction.")
        self.above, self.below = above, below
        super().__init__(
            {"raw": In(signed(raw_width)), "start": In(1), "duty": Out(range(above.steps + 1)), "dir": Out(1)}
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        up, down = self.above, self.below
        lim_bits = max(up.limit, down.limit).bit_length() + 1
        mag = clamped_magnitude(self.raw, down.limit, up.limit, lim_bits)
        negative = self.raw < 0
        k_bits = max(up.k, down.k).bit_length()
        k = Mux(negative, down.k, up.k)
        mul = shift_add(m, self.start, mag, negative, k, 1 << (up.shift - 1), lim_bits, k_bits)
        with m.If(mul.finished):
            step = mul.acc >> up.shift
            m.d.sync += [
                self.duty.eq(Mux(step > up.steps, up.steps, step)),
                self.dir.eq(mul.negative ^ int(up.reversed)),
            ]
        return m


class HBridgeOutput(wiring.Component):
    """The throttle through an H-bridge: the controller's ``raw`` (mapped after each ``start``, its ``done``) in
    AUTO, the receiver's throttle pulse ``rc`` (mapped after each ``rc_valid``) in MANUAL, stopped in HOLD,
    onto the PWM of ``cycles_per_step`` cycles a step (the core's clock; the design's is in ``out``)."""

    def __init__(self, out: HBridge, fmt: Format, rc_max: int, cycles_per_step: int) -> None:
        self.out, self.fmt, self.cycles_per_step = out, fmt, cycles_per_step
        self.raw_width = fmt.width + (0 if fmt.signed else 1)  # an unsigned command gets a sign bit of 0
        super().__init__(
            {
                "raw": In(signed(self.raw_width)),
                "start": In(1),
                "mode": In(2),
                "rc": In(range(rc_max + 1)),
                "rc_valid": In(1),
                "pwm": Out(1),
                "dir": Out(1),
            }
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        o = self.out
        auto_map = duty_map(o, self.fmt)
        m.submodules.auto = auto = DutyMapper(auto_map, auto_map, self.raw_width)
        m.d.comb += [auto.raw.eq(self.raw), auto.start.eq(self.start)]
        above, below = manual_duty_maps(o)
        m.submodules.manual = manual = DutyMapper(above, below, len(self.rc) + 2)
        m.d.comb += [manual.raw.eq(self.rc - o.manual[1]), manual.start.eq(self.rc_valid)]
        m.submodules.pwm = pwm = HBridgePwm(o.steps, self.cycles_per_step)
        with m.Switch(self.mode):
            with m.Case(MANUAL):
                m.d.comb += [pwm.duty.eq(manual.duty), pwm.direction.eq(manual.dir)]
            with m.Case(AUTO):
                m.d.comb += [pwm.duty.eq(auto.duty), pwm.direction.eq(auto.dir)]
            with m.Default():
                m.d.comb += [pwm.duty.eq(0), pwm.direction.eq(0)]
        m.d.comb += [self.pwm.eq(pwm.pwm), self.dir.eq(pwm.dir)]
        return m
