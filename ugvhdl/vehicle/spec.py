"""The design's ``vehicle:`` section: the truck's actuators, receiver, encoder, link and failsafe.

Every time, frequency, voltage and speed takes a unit (``1.5 ms``, ``50 Hz``, ``7.4 V``, ``300 rad/s``) or is a
plain number in the SI unit. Pulse widths are whole ticks of one counter (``tick``, 1 µs by default), which the
checks below and the bit-true I/O models (:mod:`ugvhdl.vehicle.model`) count in. design.py only calls
:func:`check_vehicle`; docs/design-format.md, *Vehicle*, is the user's reference.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from typing import Any

from ..errors import Location
from ..limits import MAX_BAUD, MIN_BAUD
from ..spec._yaml import Node
from ..spec.schema import (
    INVALID,
    Choice,
    Context,
    Field,
    Integer,
    Record,
    _number_hint,
    closest,
    describe,
    one_of,
    short,
)

__all__ = [
    "DECODER_CYCLES_PER_COUNT",
    "MAX_PULSE_TICKS",
    "PWM_TOLERANCE",
    "RC_CHANNELS",
    "Encoder",
    "Failsafe",
    "HBridge",
    "Link",
    "PulseOutput",
    "Quantity",
    "Receiver",
    "Vehicle",
    "check_vehicle",
    "pwm_cycles_per_step",
]

#: The longest pulse period, in ticks: the pulse counters have at most 20 bits (1.05 s at 1 µs).
MAX_PULSE_TICKS = 2**20
#: The quadrature decoder needs this many clock cycles between two counts: two synchroniser stages and one
#: cycle to compare, and a margin for the phases' skew.
DECODER_CYCLES_PER_COUNT = 4
#: The receiver inputs of the autopilot top, numbered from 1.
RC_CHANNELS = 8
#: How far an H-bridge's PWM frequency may be from the one asked for, once a step is whole clock cycles: a
#: motor driver cares little about 5 %, but 20 kHz made as 23 kHz or 16 kHz (audible) is not what was meant.
PWM_TOLERANCE = 0.05

# --- values with units ----------------------------------------------------------------------------------

#: Per kind of value: its SI unit (what a plain number is in) first, then the other units and their factors.
_KINDS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6},
    "frequency": {"Hz": 1.0, "kHz": 1e3, "MHz": 1e6},
    "voltage": {"V": 1.0, "mV": 1e-3},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "angular speed": {"rad/s": 1.0, "rpm": 2 * math.pi / 60, "deg/s": math.pi / 180},
    "baud rate": {"baud": 1.0, "Bd": 1.0, "kbaud": 1e3},
}
_BASE_WORD = {"time": "seconds", "frequency": "Hz", "voltage": "volts", "length": "metres"}
_QUANTITY = re.compile(r"\s*([-+]?(?:\d[\d_]*\.?[\d_]*|\.\d[\d_]*)(?:[eE][-+]?\d+)?)\s*([A-Za-zµ/]+)\s*", re.ASCII)


def show(value: float, kind: str) -> str:
    """A value in the unit a person would write it in: ``1.5 ms``, ``20 kHz``, ``7.4 V``."""
    if kind == "time":
        for unit, f, above in (("s", 1.0, 1.0), ("ms", 1e-3, 1e-4)):
            if abs(value) >= above:
                return f"{value / f:g} {unit}"
        return f"{value / 1e-6:g} us"
    if kind == "frequency":
        for unit, f in (("MHz", 1e6), ("kHz", 1e3)):
            if abs(value) >= f:
                return f"{value / f:g} {unit}"
        return f"{value:g} Hz"
    return f"{value:g} {next(iter(_KINDS[kind]))}"


class Quantity(Field):
    """A physical value of one ``kind`` (a key of ``_KINDS``): a plain number in its SI unit, or a number with
    a unit of that kind; returned in the SI unit. ``positive``, ``minimum`` and ``maximum`` bound it (in SI)."""

    def __init__(
        self,
        kind: str,
        *,
        positive: bool = True,
        minimum: float | None = None,
        maximum: float | None = None,
        **kw: Any,
    ) -> None:
        super().__init__(**kw)
        self.kind, self.positive, self.minimum, self.maximum = kind, positive, minimum, maximum

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        v = node.value
        units = _KINDS[self.kind]
        m = _QUANTITY.fullmatch(v) if isinstance(v, str) else None
        if m is not None:
            number, unit = m.groups()
            if unit not in units:
                guess = closest(unit, list(units))
                hint = f"; did you mean '{number} {guess}'?" if guess is not None else "."
                base = _BASE_WORD.get(self.kind, next(iter(units)))
                return ctx.error(
                    f"{what} has the unknown unit '{unit}': a {self.kind} is in {one_of(list(units))} "
                    f"(a plain number is in {base}){hint}",
                    node.loc,
                )
            v = float(number.replace("_", "")) * units[unit]
        elif isinstance(v, bool) or not isinstance(v, int | float):
            example = {"time": "1.5 ms", "frequency": "50 Hz", "voltage": "7.4 V", "length": "5 cm"}
            sample = example.get(self.kind, f"1 {next(iter(units))}")
            return ctx.error(
                f"{what} must be a {self.kind} such as '{sample}', not {describe(node)}{_number_hint(node)}.", node.loc
            )
        try:
            v = float(v)
        except OverflowError:
            v = math.inf
        shown = short(node.text) if node.text is not None else f"{v:g}"
        if not math.isfinite(v):
            return ctx.error(f"{what} must be finite, not {shown}.", node.loc)
        if self.positive and v <= 0:
            return ctx.error(f"{what} must be positive, not {shown}.", node.loc)
        if self.minimum is not None and v < self.minimum:
            return ctx.error(f"{what} must be at least {show(self.minimum, self.kind)}, not {shown}.", node.loc)
        if self.maximum is not None and v > self.maximum:
            return ctx.error(f"{what} must be at most {show(self.maximum, self.kind)}, not {shown}.", node.loc)
        return v


class _Flag(Field):
    """``true`` or ``false``."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, bool):
            return ctx.error(f"{what} must be true or false, not {describe(node)}.", node.loc)
        return node.value


# --- the checked section ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class PulseOutput:
    """A servo or ESC output: a pulse of ``low``..``high`` ticks every ``period`` ticks, ``centre`` at rest.

    ``-limit`` (a steering angle in rad, a motor voltage in V) drives ``low``, ``+limit`` ``high``; ``reversed``
    swaps the ends. The times in seconds are those of the file; the ticks are what the hardware counts.
    """

    period: int
    low: int
    centre: int
    high: int
    reversed: bool
    limit: float
    loc: Location | None = None


@dataclass(frozen=True)
class HBridge:
    """An H-bridge: a PWM of ``steps`` steps at ``frequency`` (each step ``cycles_per_step`` clock cycles), the
    duty |V|/``limit`` and a direction pin (1 for a negative voltage, unless ``reversed``).

    ``manual`` is the receiver's throttle pulse (ticks) for full reverse, stop and full forward: in MANUAL the
    pilot's stick drives the duty and the pin through it, as the controller's voltage does in AUTO."""

    frequency: float
    steps: int
    cycles_per_step: int
    reversed: bool
    limit: float
    loc: Location | None = None
    manual: tuple[int, int, int] = (1000, 1500, 2000)


def pwm_cycles_per_step(clock_hz: float, frequency: float, steps: int) -> int:
    """The clock cycles of one PWM step: ``clock_hz / (frequency · steps)`` rounded; ValueError where that is
    under one cycle, or makes a frequency more than :data:`PWM_TOLERANCE` off ``frequency``."""
    exact = clock_hz / (frequency * steps)
    f, clk = show(frequency, "frequency"), show(clock_hz, "frequency")
    if exact < 1:
        raise ValueError(
            f"{steps} steps a period need {show(frequency * steps, 'frequency')}, faster than the clock of {clk}."
        )
    n = round(exact)
    made = clock_hz / (n * steps)
    if abs(made / frequency - 1) > PWM_TOLERANCE:
        raise ValueError(
            f"{steps} steps of {n} cycle{'s' if n != 1 else ''} of the {clk} clock make {show(made, 'frequency')}, "
            f"{100 * abs(made / frequency - 1):.1f} % off {f} (at most {100 * PWM_TOLERANCE:g} %; a step would need "
            f"{exact:.3g} cycles): give fewer 'steps' or another 'frequency'."
        )
    return n


@dataclass(frozen=True)
class Receiver:
    """The RC receiver: the channel (from 1) of each function, the valid pulse range and the mode switch's
    band in ticks (MANUAL at or below ``manual_below``, AUTO at or above ``auto_above``, between them the
    switch keeps its position), and how many ticks without a valid pulse count as a lost receiver."""

    steering: int
    throttle: int
    mode: int
    pulse_min: int
    pulse_max: int
    manual_below: int
    auto_above: int
    lost_after: int
    loc: Location | None = None


@dataclass(frozen=True)
class Encoder:
    """The wheel encoder: counts per wheel revolution as the decoder counts them (every edge of both phases for
    a quadrature encoder, every edge of its one phase for a single-channel one), the fastest wheel the counter
    must hold, the per-sample counter's width and the tyre radius for ``velocity``."""

    counts_per_rev: int
    quadrature: bool
    max_wheel_speed: float
    counter_bits: int
    radius: float
    loc: Location | None = None


@dataclass(frozen=True)
class Link:
    """The companion computer's serial link: its baud rate, and the age after which its readings are stale."""

    baud: float
    stale_after: float


@dataclass(frozen=True)
class Failsafe:
    """What a failsafe does (``hold``: throttle neutral, steering centred) and what ends it: ``manual`` (the pilot
    switches to MANUAL) or ``recovered`` (its cause is gone)."""

    action: str
    until: str


@dataclass(frozen=True)
class Vehicle:
    """The checked ``vehicle:`` section; ``tick`` in seconds, ``cycles_per_tick`` at the design's clock."""

    tick: float
    cycles_per_tick: int
    steering: PulseOutput
    throttle: PulseOutput | HBridge
    receiver: Receiver
    encoder: Encoder | None
    link: Link
    failsafe: Failsafe
    loc: Location | None = None

    def summary(self) -> list[str]:
        """What ``ugvhdl check`` says of the section: every width as the ticks the hardware counts."""
        tick = show(self.tick, "time")
        s, t, r = self.steering, self.throttle, self.receiver
        lim = f"{math.degrees(s.limit):g} deg"
        lines = [
            f"vehicle: tick {tick} ({self.cycles_per_tick} cycles); steering {s.low}/{s.centre}/{s.high} ticks for "
            f"-{lim}/0/+{lim}, a frame of {s.period}" + (" (reversed)" if s.reversed else ""),
        ]
        if isinstance(t, HBridge):
            lines.append(
                f"  throttle: H-bridge {show(t.frequency, 'frequency')}, {t.steps} steps of {t.cycles_per_step} cycles "
                f"for 0..{t.limit:g} V; MANUAL {'/'.join(map(str, t.manual))} ticks"
                + (" (reversed)" if t.reversed else "")
            )
        else:
            lines.append(
                f"  throttle: ESC {t.low}/{t.centre}/{t.high} ticks for -{t.limit:g}/0/+{t.limit:g} V, "
                f"a frame of {t.period}" + (" (reversed)" if t.reversed else "")
            )
        lines.append(
            f"  receiver: steering {r.steering}, throttle {r.throttle}, mode {r.mode}; MANUAL <= {r.manual_below}, "
            f"AUTO >= {r.auto_above} ticks; lost after {r.lost_after} ticks"
        )
        e = self.encoder
        if e is not None:
            kind = "quadrature" if e.quadrature else "single-channel"
            lines.append(f"  encoder: {e.counts_per_rev} counts/rev, {kind}, {e.counter_bits}-bit counts a sample")
        lines.append(
            f"  link: {self.link.baud:g} baud, stale after {show(self.link.stale_after, 'time')}; failsafe: "
            f"{self.failsafe.action} until {self.failsafe.until}"
        )
        return lines

    def to_json(self) -> dict[str, Any]:
        """The resolved section, widths in ticks (for ``design.json``)."""

        def plain(x: Any) -> Any:
            if x is None:
                return None
            out = {k: v for k, v in asdict(x).items() if k != "loc"}
            return {"type": "h_bridge" if isinstance(x, HBridge) else "pulse", **out} if x is self.throttle else out

        return {
            "tick": self.tick,
            "cycles_per_tick": self.cycles_per_tick,
            "steering": plain(self.steering),
            "throttle": plain(self.throttle),
            "receiver": plain(self.receiver),
            "encoder": plain(self.encoder),
            "link": plain(self.link),
            "failsafe": plain(self.failsafe),
        }


def _pulse_fields(centre: str, period: bool = True) -> dict[str, Field]:
    fields: dict[str, Field] = {
        "min": Quantity("time", default=1.0e-3),
        centre: Quantity("time", default=1.5e-3),
        "max": Quantity("time", default=2.0e-3),
        "reversed": _Flag(default=False),
    }
    return ({"period": Quantity("time", default=20e-3)} if period else {}) | fields


_STEERING = _pulse_fields("centre")
_ESC = {"type": Choice("esc", "h_bridge", default="esc"), **_pulse_fields("neutral"), "full_scale": Quantity("voltage")}
_H_BRIDGE = {
    "type": Choice("esc", "h_bridge", default="esc"),
    "frequency": Quantity("frequency"),
    "steps": Integer(minimum=2, maximum=65536, default=256),
    "full_scale": Quantity("voltage"),
    "reversed": _Flag(default=False),
    **{k: f for k, f in _pulse_fields("neutral", period=False).items() if k != "reversed"},
}
_RECEIVER = {
    "steering": Integer(minimum=1, maximum=RC_CHANNELS, default=1),
    "throttle": Integer(minimum=1, maximum=RC_CHANNELS, default=2),
    "mode": Integer(minimum=1, maximum=RC_CHANNELS, default=3),
    "pulse_min": Quantity("time", default=0.8e-3),
    "pulse_max": Quantity("time", default=2.2e-3),
    "manual_below": Quantity("time", default=1.3e-3),
    "auto_above": Quantity("time", default=1.7e-3),
    "lost_after": Quantity("time", maximum=10.0, default=0.1),
}
_ENCODER = {
    "counts_per_rev": Integer(minimum=1, maximum=2**20),
    "type": Choice("quadrature", "single", default="quadrature"),
    "max_wheel_speed": Quantity("angular speed"),
    "counter_bits": Integer(minimum=2, maximum=32, default=16),
    "radius": Quantity("length", default=None),
}
_LINK = {
    "baud": Quantity("baud rate", minimum=MIN_BAUD, maximum=MAX_BAUD, default=115_200.0),
    "stale_after": Quantity("time", maximum=60.0, default=0.5),
}
_FAILSAFE = {"action": Choice("hold", default="hold"), "until": Choice("manual", "recovered", default="manual")}


class _Node(Field):
    """A sub-section checked by hand."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        return node


_SECTIONS: dict[str, Field] = {
    "tick": Quantity("time", maximum=1e-3, default=1e-6),
    "steering": _Node(default=None),
    "throttle": _Node(),
    "receiver": _Node(default=None),
    "encoder": _Node(default=None),
    "link": _Node(default=None),
    "failsafe": _Node(default=None),
}


class _Checker:
    """Checks one ``vehicle:`` section against the design's clock, sample period and plant."""

    def __init__(self, node: Node, ctx: Context, clock_hz: Any, sample_period: Any, plant: Any) -> None:
        self.node, self.ctx = node, ctx
        self.clock = clock_hz if isinstance(clock_hz, float) else None
        self.period = sample_period if isinstance(sample_period, float) else None
        self.plant = plant
        self.plant_params = getattr(plant, "params", None) or {}
        self.tick: float | None = None

    def record(self, node: Node | None, fields: dict[str, Field], what: str) -> tuple[dict[str, Any], Node, bool]:
        """The checked entries of a sub-section (defaults where it is absent), its node, whether all are valid."""
        if node is None:
            node = Node({}, self.node.loc)
        if not isinstance(node.value, dict):
            keys = one_of(list(fields), word="and")
            self.ctx.error(f"{what} must be a mapping of {keys}, not {describe(node)}.", node.loc)
            return {}, node, False
        out, bad = Record(fields).check_entries(node, self.ctx, what, fields)
        return out, node, not bad

    def loc(self, node: Node, key: str) -> Location:
        """Where ``key`` is written, else where its section (or the section's key) is."""
        v = node.value.get(key) if isinstance(node.value, dict) else None
        return v.loc if isinstance(v, Node) else node.where

    def text(self, node: Node, key: str, value: float, kind: str = "time") -> str:
        v = node.value.get(key) if isinstance(node.value, dict) else None
        return short(v.text) if isinstance(v, Node) and v.text is not None else show(value, kind)

    def ticks(self, seconds: float) -> int:
        assert self.tick is not None
        return round(seconds / self.tick)

    def check_tick(self, tick: Any, node: Node) -> None:
        if tick is INVALID:
            return
        if self.clock is not None:
            cycles = self.clock * tick
            if abs(cycles - round(cycles)) > 1e-9 * cycles or round(cycles) < 1:
                self.ctx.error(
                    f"'vehicle.tick' must be a whole number of clock cycles, but {self.text(node, 'tick', tick)} at "
                    f"{show(self.clock, 'frequency')} is {cycles:.6g} cycles.",
                    self.loc(node, "tick"),
                )
                return
        self.tick = tick

    def pulses(self, v: dict[str, Any], node: Node, what: str, centre: str, limit: float) -> PulseOutput | None:
        """Check ``min < centre < max < period``, all in whole ticks of the counter."""
        if self.tick is None:
            return None
        names = ("min", centre, "max")
        period = v["period"]
        if self.ticks(period) > MAX_PULSE_TICKS:
            self.ctx.error(
                f"'{what}.period' is {self.text(node, 'period', period)}, {self.ticks(period)} ticks of "
                f"{show(self.tick, 'time')}; a pulse counter holds at most {MAX_PULSE_TICKS} ticks.",
                self.loc(node, "period"),
            )
            return None
        ok = True
        for name in names:
            if v[name] >= period:
                self.ctx.error(
                    f"'{what}.{name}' is {self.text(node, name, v[name])}, which does not fit in the pulse period "
                    f"of {self.text(node, 'period', period)}: a pulse must end within its period.",
                    self.loc(node, name),
                )
                ok = False
        if not ok:
            return None
        t = self.ordered(v, node, what, names)
        if t is None:
            return None
        return PulseOutput(self.ticks(period), t[0], t[1], t[2], v["reversed"], limit, node.where)

    def ordered(self, v: dict[str, Any], node: Node, what: str, names: tuple[str, ...]) -> list[int] | None:
        """The widths of ``names`` in ticks, or None after an error where they are not rising (also in ticks)."""
        assert self.tick is not None
        t = [self.ticks(v[n]) for n in names]
        for i in range(len(names) - 1):
            (a, ta), (b, tb) = (names[i], t[i]), (names[i + 1], t[i + 1])
            if ta >= tb:
                if v[a] >= v[b]:
                    why = f"{self.text(node, a, v[a])} is not below {self.text(node, b, v[b])}"
                else:
                    why = f"both are {ta} ticks of {show(self.tick, 'time')}"
                self.ctx.error(f"'{what}.{a}' must be shorter than '{what}.{b}', but {why}.", self.loc(node, a))
                return None
        return t

    def steering(self, node: Node | None) -> PulseOutput | None:
        v, node, ok = self.record(node, _STEERING, "'vehicle.steering'")
        limit = self.plant_params.get("steer_limit")
        if limit is None and self.plant is not None:
            self.ctx.error(
                f"'vehicle.steering' maps the plant's steering limit onto its pulses, but the plant "
                f"'{self.plant.model}' has no 'steer_limit'.",
                node.where,
            )
        if not ok or limit is None:
            return None
        return self.pulses(v, node, "vehicle.steering", "centre", limit)

    def throttle(self, node: Node) -> PulseOutput | HBridge | None:
        kind = node.value.get("type") if isinstance(node.value, dict) else None
        fields = _H_BRIDGE if isinstance(kind, Node) and kind.value == "h_bridge" else _ESC
        v, node, ok = self.record(node, fields, "'vehicle.throttle'")
        if not ok:
            return None
        if v["type"] == "esc":
            return self.pulses(v, node, "vehicle.throttle", "neutral", v["full_scale"])
        if self.clock is None or self.tick is None:
            return None
        manual = self.ordered(v, node, "vehicle.throttle", ("min", "neutral", "max"))
        try:
            cycles = pwm_cycles_per_step(self.clock, v["frequency"], v["steps"])
        except ValueError as exc:
            said = self.text(node, "frequency", v["frequency"], "frequency")
            self.ctx.error(f"'vehicle.throttle.frequency' is {said}, but {exc}", self.loc(node, "frequency"))
            return None
        if manual is None:
            return None
        return HBridge(
            v["frequency"],
            v["steps"],
            cycles,
            v["reversed"],
            v["full_scale"],
            node.where,
            (manual[0], manual[1], manual[2]),
        )

    def receiver(self, node: Node | None) -> Receiver | None:
        v, node, ok = self.record(node, _RECEIVER, "'vehicle.receiver'")
        if not ok or self.tick is None:
            return None
        seen: dict[int, str] = {}
        for role in ("steering", "throttle", "mode"):
            ch = v[role]
            if ch in seen:
                self.ctx.error(
                    f"'vehicle.receiver.{role}' is channel {ch}, which already carries {seen[ch]}; each function "
                    "needs its own channel.",
                    self.loc(node, role),
                )
                ok = False
            seen.setdefault(ch, role)
        lo, hi = v["pulse_min"], v["pulse_max"]
        if lo >= hi:
            self.ctx.error(
                f"'vehicle.receiver.pulse_min' must be shorter than 'vehicle.receiver.pulse_max', but "
                f"{self.text(node, 'pulse_min', lo)} is not below {self.text(node, 'pulse_max', hi)}.",
                self.loc(node, "pulse_max"),
            )
            return None
        if self.ticks(hi) > MAX_PULSE_TICKS:
            self.ctx.error(
                f"'vehicle.receiver.pulse_max' is {self.text(node, 'pulse_max', hi)}, {self.ticks(hi)} ticks; the "
                f"pulse capture holds at most {MAX_PULSE_TICKS} ticks.",
                self.loc(node, "pulse_max"),
            )
            return None
        rng = f"{self.text(node, 'pulse_min', lo)} to {self.text(node, 'pulse_max', hi)}"
        for name in ("manual_below", "auto_above"):
            if not lo <= v[name] <= hi:
                self.ctx.error(
                    f"'vehicle.receiver.{name}' is {self.text(node, name, v[name])}, outside the receiver's pulse "
                    f"range of {rng} ('pulse_min' to 'pulse_max'): the mode switch could never reach it.",
                    self.loc(node, name),
                )
                ok = False
        lo_mode, hi_mode = v["manual_below"], v["auto_above"]
        if ok and self.ticks(lo_mode) >= self.ticks(hi_mode):
            if lo_mode >= hi_mode:
                why = (
                    f"{self.text(node, 'manual_below', lo_mode)} is not below {self.text(node, 'auto_above', hi_mode)}"
                )
            else:
                why = f"both are {self.ticks(lo_mode)} ticks of {show(self.tick, 'time')}"
            self.ctx.error(
                f"'vehicle.receiver.manual_below' must be shorter than 'vehicle.receiver.auto_above' (the band between "
                f"them is the mode switch's hysteresis), but {why}.",
                self.loc(node, "auto_above"),
            )
            ok = False
        if not ok:
            return None
        return Receiver(
            v["steering"],
            v["throttle"],
            v["mode"],
            self.ticks(lo),
            self.ticks(hi),
            self.ticks(v["manual_below"]),
            self.ticks(v["auto_above"]),
            max(1, self.ticks(v["lost_after"])),
            node.where,
        )

    def encoder(self, node: Node) -> Encoder | None:
        v, node, ok = self.record(node, _ENCODER, "'vehicle.encoder'")
        radius = v.get("radius") if ok else None
        if radius is None:
            radius = self.plant_params.get("r")
        if not ok or radius is None:
            return None
        quadrature = v["type"] == "quadrature"
        cpr, speed, bits = v["counts_per_rev"], v["max_wheel_speed"], v["counter_bits"]
        rate = speed * cpr / (2 * math.pi)
        said = f"{self.text(node, 'max_wheel_speed', speed, 'angular speed')} with {cpr} counts per revolution"
        if self.clock is not None and self.clock / rate < DECODER_CYCLES_PER_COUNT:
            self.ctx.error(
                f"'vehicle.encoder.max_wheel_speed' is {said}, {rate:.0f} counts/s: one every "
                f"{self.clock / rate:.3g} clock cycles at {show(self.clock, 'frequency')}, but the decoder needs "
                f"at least {DECODER_CYCLES_PER_COUNT} cycles between counts.",
                self.loc(node, "max_wheel_speed"),
            )
            return None
        most = 2 ** (bits - 1) - 1 if quadrature else 2**bits - 1
        if self.period is not None and rate * self.period > most:
            kind = "signed" if quadrature else "unsigned"
            self.ctx.error(
                f"'vehicle.encoder.max_wheel_speed' is {said}, {math.ceil(rate * self.period)} counts in a sample "
                f"period of {show(self.period, 'time')}, but the {bits}-bit {kind} counter ('counter_bits') holds "
                f"at most {most}.",
                self.loc(node, "max_wheel_speed"),
            )
            return None
        return Encoder(cpr, quadrature, speed, bits, radius, node.where)

    def link(self, node: Node | None) -> Link | None:
        from ..rtl.uart import baud_divisor

        v, node, ok = self.record(node, _LINK, "'vehicle.link'")
        if not ok:
            return None
        if self.clock is not None:
            try:
                baud_divisor(self.clock, v["baud"])
            except ValueError as exc:
                msg = str(exc)
                self.ctx.error(f"'vehicle.link.baud': {msg[0].lower()}{msg[1:]}", self.loc(node, "baud"))
                ok = False
        if self.period is not None and v["stale_after"] < self.period:
            self.ctx.error(
                f"'vehicle.link.stale_after' is {self.text(node, 'stale_after', v['stale_after'])}, shorter than the "
                f"sample period of {show(self.period, 'time')}: a reading would be stale before the next sample "
                "could use it.",
                self.loc(node, "stale_after"),
            )
            ok = False
        return Link(v["baud"], v["stale_after"]) if ok else None


def check_vehicle(node: Node, ctx: Context, clock_hz: Any, sample_period: Any, plant: Any) -> Vehicle | None:
    """The checked ``vehicle:`` section, or None after recording every mistake in ``ctx``; ``clock_hz`` and
    ``sample_period`` are the design's checked values (INVALID or None when wrong), ``plant`` its PlantSpec."""
    what = "'vehicle'"
    if not isinstance(node.value, dict):
        ctx.error(f"{what} must be a mapping of {one_of(list(_SECTIONS), word='and')}, not {describe(node)}.", node.loc)
        return None
    c = _Checker(node, ctx, clock_hz, sample_period, plant)
    top, bad = Record(_SECTIONS).check_entries(node, ctx, what, _SECTIONS)
    if top.get("tick") is not None:
        c.check_tick(top["tick"], node)
    steering = c.steering(top.get("steering"))
    throttle = c.throttle(top["throttle"]) if isinstance(top.get("throttle"), Node) else None
    receiver = c.receiver(top.get("receiver"))
    encoder = c.encoder(top["encoder"]) if isinstance(top.get("encoder"), Node) else None
    link = c.link(top.get("link"))
    fs, _, fs_ok = c.record(top.get("failsafe"), _FAILSAFE, "'vehicle.failsafe'")
    wanted_encoder = isinstance(top.get("encoder"), Node)
    if bad or not fs_ok or c.tick is None or None in (steering, throttle, receiver, link):
        return None
    if wanted_encoder and encoder is None:
        return None
    assert steering is not None and throttle is not None and receiver is not None and link is not None
    return Vehicle(
        c.tick,
        round(c.clock * c.tick) if c.clock is not None else 0,
        steering,
        throttle,
        receiver,
        encoder,
        link,
        Failsafe(fs["action"], fs["until"]),
        node.where,
    )
