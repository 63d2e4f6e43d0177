"""The mode logic (MANUAL, AUTO, HOLD and why) and the choice of each output's pulse, as
:func:`ugvhdl.vehicle.model.mode_step` and :func:`~ugvhdl.vehicle.model.select_pulse` define them."""

from __future__ import annotations

from amaranth.hdl import Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ...vehicle.model import AUTO, CAUSE_MISSION_END, CAUSE_NONE, CAUSE_RC_LOST, CAUSE_STALE, HOLD, MANUAL
from ...vehicle.spec import PulseOutput, Receiver

__all__ = ["ModeLogic", "PulseSelect"]


class ModeLogic(wiring.Component):
    """One step of the mode logic per clock cycle: ``mode_pulse`` counts in a cycle where ``mode_valid`` is high.

    A lost receiver holds; a receiver whose switch says MANUAL always wins; in AUTO, stale sensor readings or the
    mission's end hold; ``until`` ('manual' or 'recovered') says what ends a hold. Starts in HOLD (receiver lost).
    """

    def __init__(self, receiver: Receiver, until: str) -> None:
        if until not in ("manual", "recovered"):
            raise ValueError(f"A failsafe ends 'manual' or 'recovered', not {until!r}.")
        self.receiver, self.until = receiver, until
        super().__init__(
            {
                "mode_pulse": In(range(receiver.pulse_max + 1)),
                "mode_valid": In(1),
                "rc_lost": In(1),
                "stale": In(1),
                "mission_done": In(1),
                "mode": Out(2, init=HOLD),
                "cause": Out(2, init=CAUSE_RC_LOST),
                "switch": Out(1, init=MANUAL),
            }
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        rx = self.receiver
        switch = Signal()
        m.d.comb += switch.eq(self.switch)
        with m.If(self.mode_valid):
            with m.If(self.mode_pulse >= rx.auto_above):
                m.d.comb += switch.eq(AUTO)
            with m.Elif(self.mode_pulse <= rx.manual_below):
                m.d.comb += switch.eq(MANUAL)
        m.d.sync += self.switch.eq(switch)
        cause = Signal(2)
        m.d.comb += cause.eq(Mux(self.stale, CAUSE_STALE, Mux(self.mission_done, CAUSE_MISSION_END, CAUSE_NONE)))
        with m.If(self.rc_lost):
            m.d.sync += [self.mode.eq(HOLD), self.cause.eq(CAUSE_RC_LOST)]
        with m.Elif(switch == MANUAL):
            m.d.sync += [self.mode.eq(MANUAL), self.cause.eq(CAUSE_NONE)]
        with m.Elif(cause != CAUSE_NONE):
            m.d.sync += [self.mode.eq(HOLD), self.cause.eq(cause)]
        with m.Elif((self.mode == HOLD) & (self.until == "manual")):
            pass  # held, with its cause, until the switch says MANUAL
        with m.Else():
            m.d.sync += [self.mode.eq(AUTO), self.cause.eq(CAUSE_NONE)]
        return m


class PulseSelect(wiring.Component):
    """An output's pulse width by mode: the receiver's kept within ``low``..``high`` in MANUAL, the controller's
    in AUTO, ``centre`` in HOLD (combinational)."""

    def __init__(self, out: PulseOutput, rc_width: int) -> None:
        self.out = out
        super().__init__(
            {
                "mode": In(2),
                "rc": In(range(rc_width + 1)),
                "auto": In(range(out.high + 1)),
                "pulse": Out(range(out.high + 1)),
            }
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        o = self.out
        manual = Mux(self.rc < o.low, o.low, Mux(self.rc > o.high, o.high, self.rc))
        with m.Switch(self.mode):
            with m.Case(MANUAL):
                m.d.comb += self.pulse.eq(manual)
            with m.Case(AUTO):
                m.d.comb += self.pulse.eq(self.auto)
            with m.Default():
                m.d.comb += self.pulse.eq(o.centre)
        return m
