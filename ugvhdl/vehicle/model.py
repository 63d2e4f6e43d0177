"""Bit-true models of the truck's I/O: small integer functions of one sample, one pulse or one clock cycle.

The simulator flies the truck through these (a servo that reads the pulse width in ticks, an encoder that
counts from the wheel's angle), and the hardware of :mod:`ugvhdl.rtl.autopilot` is tested against them, so
"trace equals model" holds at the pins. Every function is exact on Python integers; none of them rounds
through a float except where the physical world does (the wheel's angle, the servo's angle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..blocks import HELD
from ..fixed import Format
from .spec import Encoder, HBridge, PulseOutput, Receiver

if TYPE_CHECKING:
    from ..ir import Graph

__all__ = [
    "AUTO",
    "CAUSE_MISSION_END",
    "CAUSE_NONE",
    "CAUSE_RC_LOST",
    "CAUSE_STALE",
    "ENCODER_INPUTS",
    "GUARD_BITS",
    "HOLD",
    "MANUAL",
    "CountScale",
    "DutyMap",
    "ModeState",
    "PulseMap",
    "count_scale",
    "counts_raw",
    "counts_raw_batch",
    "duty_map",
    "encoder_counts",
    "encoder_counts_batch",
    "encoder_phases",
    "encoder_position",
    "hbridge_duty",
    "hbridge_duty_batch",
    "hbridge_duty_real",
    "hbridge_value",
    "hbridge_value_batch",
    "manual_duty",
    "manual_duty_maps",
    "mode_step",
    "pulse_map",
    "pulse_ticks",
    "pulse_ticks_batch",
    "pulse_ticks_real",
    "pulse_value",
    "pulse_value_batch",
    "reenter",
    "select_duty",
    "select_pulse",
    "wheel_speed",
    "wrap_counts",
]

#: Fractional bits of the scale factors beyond the limit's own width: the ends of the range land on
#: ``low``/``high`` exactly (the factor's error over the whole range is below 2^-GUARD_BITS of a tick).
GUARD_BITS = 16


def _ratio(num: int, den: int) -> int:
    """``round(num / den)`` for positive integers, exactly (halves up)."""
    return (2 * num + den) // (2 * den)


def _limit_raw(limit: float, fmt: Format) -> int:
    """The limit as a raw value of ``fmt`` (rounded, within the format, at least 1)."""
    raw = round(limit * 2**fmt.frac)
    return max(1, min(raw, fmt.max_raw))


# --- servo and ESC pulses ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PulseMap:
    """A signed command onto pulse ticks: the command clamped to ±``limit`` (raw), then ``centre`` plus
    ``round(c·k / 2^shift)`` with ``k_pos`` above 0 and ``k_neg`` below, then clamped to ``low``..``high``."""

    low: int
    centre: int
    high: int
    limit: int
    k_pos: int
    k_neg: int
    shift: int
    reversed: bool

    @classmethod
    def make(cls, low: int, centre: int, high: int, limit: int, reversed: bool = False) -> PulseMap:
        if not (0 <= low < centre < high and limit >= 1):
            raise ValueError(f"A pulse map needs 0 <= low < centre < high and a limit of at least 1, not {locals()}.")
        shift = limit.bit_length() + GUARD_BITS
        k_pos = _ratio((high - centre) << shift, limit)
        k_neg = _ratio((centre - low) << shift, limit)
        return cls(low, centre, high, limit, k_pos, k_neg, shift, reversed)


def pulse_map(out: PulseOutput, fmt: Format) -> PulseMap:
    """The map of a controller output in ``fmt`` (the steering in rad, the motor voltage in V) onto ``out``."""
    return PulseMap.make(out.low, out.centre, out.high, _limit_raw(out.limit, fmt), out.reversed)


def pulse_ticks(raw: int, m: PulseMap) -> int:
    """The pulse width in ticks for the raw command ``raw``; always within ``m.low``..``m.high``."""
    c = max(-m.limit, min(m.limit, raw))
    if m.reversed:
        c = -c
    half = 1 << (m.shift - 1)
    p = m.centre + ((c * m.k_pos + half) >> m.shift) if c >= 0 else m.centre - ((-c * m.k_neg + half) >> m.shift)
    return max(m.low, min(m.high, p))


def pulse_ticks_batch(raw: np.ndarray, m: PulseMap) -> np.ndarray:
    """:func:`pulse_ticks` of every truck of a batch, in int64 where its products fit (else per truck)."""
    r = np.asarray(raw)
    if r.dtype.kind not in "iu" or m.limit * max(m.k_pos, m.k_neg) >= 2**62:
        return np.array([pulse_ticks(int(x), m) for x in r], dtype=np.int64)
    c = (np.minimum(r, m.limit) if r.dtype.kind == "u" else np.maximum(np.minimum(r, m.limit), -m.limit)).astype(
        np.int64
    )
    if m.reversed:
        c = -c
    half = 1 << (m.shift - 1)
    pos = m.centre + ((c * m.k_pos + half) >> m.shift)
    neg = m.centre - ((-c * m.k_neg + half) >> m.shift)
    return np.maximum(np.minimum(np.where(c >= 0, pos, neg), m.high), m.low)


def pulse_ticks_real(value: np.ndarray, out: PulseOutput) -> np.ndarray:
    """The pulse widths (ticks) of real commands, for the float reference: the line of :func:`pulse_ticks`
    through ``centre`` and ±``limit`` without its fixed-point factors, rounded half away from centre."""
    c = np.maximum(np.minimum(np.asarray(value, dtype=float), out.limit), -out.limit)
    if out.reversed:
        c = -c
    t = np.floor(np.abs(c) * np.where(c >= 0, out.high - out.centre, out.centre - out.low) / out.limit + 0.5)
    return np.maximum(np.minimum(out.centre + np.where(c >= 0, t, -t), out.high), out.low).astype(np.int64)


def pulse_value(ticks: int, out: PulseOutput) -> float:
    """What a servo or ESC makes of a pulse of ``ticks``: the angle (rad) or voltage (V), linear on either side
    of ``centre`` and saturated at ±``limit`` (the inverse of :func:`pulse_ticks` up to its rounding)."""
    t = max(out.low, min(out.high, ticks)) - out.centre
    value = out.limit * (t / (out.high - out.centre) if t >= 0 else t / (out.centre - out.low))
    return -value if out.reversed else value


def pulse_value_batch(ticks: np.ndarray, out: PulseOutput) -> np.ndarray:
    """:func:`pulse_value` of every truck of a batch (the same float operations, so the same values)."""
    t = np.maximum(np.minimum(np.asarray(ticks, dtype=np.int64), out.high), out.low) - out.centre
    value = out.limit * np.where(t >= 0, t / (out.high - out.centre), t / (out.centre - out.low))
    return -value if out.reversed else value


def select_pulse(mode: int, rc_ticks: int, auto_ticks: int, out: PulseOutput) -> int:
    """The pulse an output sends in ``mode``: the receiver's (kept within ``low``..``high``) in MANUAL, the
    controller's in AUTO, ``centre`` (the steering centred, the throttle neutral) in HOLD."""
    if mode == MANUAL:
        return max(out.low, min(out.high, rc_ticks))
    if mode == AUTO:
        return auto_ticks
    return out.centre


# --- an H-bridge ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DutyMap:
    """|command| clamped to ``limit`` onto 0..``steps`` duty steps (``round(|c|·k / 2^shift)``)."""

    steps: int
    limit: int
    k: int
    shift: int
    reversed: bool


def _duty(steps: int, limit: int, shift: int, reversed: bool) -> DutyMap:
    return DutyMap(steps, limit, _ratio(steps << shift, limit), shift, reversed)


def duty_map(out: HBridge, fmt: Format) -> DutyMap:
    """The map of the controller's ``motor_voltage`` in ``fmt`` onto the H-bridge's duty and direction."""
    limit = _limit_raw(out.limit, fmt)
    return _duty(out.steps, limit, limit.bit_length() + GUARD_BITS, out.reversed)


def manual_duty_maps(out: HBridge) -> tuple[DutyMap, DutyMap]:
    """The maps of the receiver's throttle pulse (ticks from ``neutral``) onto the duty in MANUAL: above
    ``neutral`` (``max`` is full forward) and below it (``min`` full reverse), with one shift for both."""
    low, neutral, high = out.manual
    shift = max(high - neutral, neutral - low).bit_length() + GUARD_BITS
    return _duty(out.steps, high - neutral, shift, out.reversed), _duty(out.steps, neutral - low, shift, out.reversed)


def manual_duty(ticks: int, out: HBridge) -> tuple[int, int]:
    """(duty steps, direction pin) the pilot's throttle pulse of ``ticks`` asks for in MANUAL."""
    above, below = manual_duty_maps(out)
    c = ticks - out.manual[1]
    return hbridge_duty(c, above if c >= 0 else below)


def select_duty(mode: int, rc: tuple[int, int], auto: tuple[int, int]) -> tuple[int, int]:
    """The H-bridge's (duty, pin) in ``mode``: the pilot's in MANUAL, the controller's in AUTO, stopped (0, 0)
    in HOLD."""
    return rc if mode == MANUAL else auto if mode == AUTO else (0, 0)


def hbridge_duty(raw: int, m: DutyMap) -> tuple[int, int]:
    """(duty steps, direction pin) for the raw command: the pin is 1 for a negative command unless reversed."""
    c = max(-m.limit, min(m.limit, raw))
    duty = min(m.steps, (abs(c) * m.k + (1 << (m.shift - 1))) >> m.shift)
    return duty, int((c < 0) != m.reversed)


def hbridge_duty_batch(raw: np.ndarray, m: DutyMap) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hbridge_duty` of every truck of a batch, in int64 where its products fit (else per truck)."""
    r = np.asarray(raw)
    if r.dtype.kind not in "iu" or m.limit * m.k >= 2**62:
        got = [hbridge_duty(int(x), m) for x in r]
        return np.array([d for d, _ in got], dtype=np.int64), np.array([p for _, p in got], dtype=np.int64)
    c = (np.minimum(r, m.limit) if r.dtype.kind == "u" else np.clip(r, -m.limit, m.limit)).astype(np.int64)
    duty = np.minimum(m.steps, (np.abs(c) * m.k + (1 << (m.shift - 1))) >> m.shift)
    return duty, ((c < 0) != m.reversed).astype(np.int64)


def hbridge_duty_real(value: np.ndarray, out: HBridge) -> tuple[np.ndarray, np.ndarray]:
    """(duty steps, direction pin) of real commands, for the float reference: |command|/``limit`` of the
    steps, rounded half up, and the pin as :func:`hbridge_duty` sets it."""
    c = np.maximum(np.minimum(np.asarray(value, dtype=float), out.limit), -out.limit)
    duty = np.minimum(out.steps, np.floor(np.abs(c) * out.steps / out.limit + 0.5)).astype(np.int64)
    return duty, ((c < 0) != out.reversed).astype(np.int64)


def hbridge_value(duty: int, pin: int, out: HBridge) -> float:
    """The motor voltage (V) an H-bridge applies at ``duty`` steps with its direction ``pin``: the wiring that
    ``reversed`` describes turns the pin's polarity back into the command's sign."""
    value = out.limit * duty / out.steps
    return -value if pin != out.reversed else value


def hbridge_value_batch(duty: np.ndarray, pin: np.ndarray, out: HBridge) -> np.ndarray:
    """:func:`hbridge_value` of every truck of a batch."""
    value = out.limit * np.asarray(duty, dtype=np.int64) / out.steps
    return np.where(np.asarray(pin) != out.reversed, -value, value)


# --- the wheel encoder ---------------------------------------------------------------------------------


def encoder_position(theta: float, counts_per_rev: int) -> int:
    """The decoder's count at the wheel angle ``theta`` (rad, from where it was 0): whole counts passed."""
    return math.floor(theta * counts_per_rev / (2 * math.pi))


#: The phases (A, B) at a quadrature position modulo 4: A leads B when the count rises.
_GRAY = ((0, 0), (1, 0), (1, 1), (0, 1))


def encoder_phases(position: int, quadrature: bool) -> tuple[int, int]:
    """The pins (A, B) at a count: Gray code for a quadrature encoder, A alone (toggling each count) else."""
    return _GRAY[position % 4] if quadrature else (position % 2, 0)


def wrap_counts(counts: Any, enc: Encoder) -> Any:
    """Counts (an int, or an int64 array) as the decoder's ``counter_bits`` hold them: signed (quadrature) or
    unsigned, wrapped as the hardware's counter wraps when the wheel is faster than ``max_wheel_speed``."""
    size = 1 << enc.counter_bits
    if enc.quadrature:
        return (counts + size // 2) % size - size // 2
    return counts % size


def encoder_counts(theta_before: float, theta_after: float, enc: Encoder) -> int:
    """Counts of one sample, from the wheel's angle at the two strobes: signed for a quadrature encoder,
    the number of edges for a single-channel one (which assumes the wheel does not turn back within a sample),
    wrapped into the counter (:func:`wrap_counts`)."""
    d = encoder_position(theta_after, enc.counts_per_rev) - encoder_position(theta_before, enc.counts_per_rev)
    return wrap_counts(d if enc.quadrature else abs(d), enc)


def encoder_counts_batch(theta_before: np.ndarray, theta_after: np.ndarray, enc: Encoder) -> np.ndarray:
    """:func:`encoder_counts` of every truck of a batch: the same float operations, in int64 where the
    positions are below 2^53 (else per truck)."""
    pb = np.floor(theta_before * enc.counts_per_rev / (2 * math.pi))
    pa = np.floor(theta_after * enc.counts_per_rev / (2 * math.pi))
    if not (np.abs(pb) < 2**53).all() or not (np.abs(pa) < 2**53).all():
        pairs = zip(theta_before, theta_after, strict=True)
        return np.array([encoder_counts(float(b), float(a), enc) for b, a in pairs], dtype=np.int64)
    d = pa.astype(np.int64) - pb.astype(np.int64)
    return wrap_counts(d if enc.quadrature else np.abs(d), enc)


def wheel_speed(counts: int, enc: Encoder, sample_period: float) -> float:
    """The wheel speed (rad/s) that ``counts`` in one sample period stand for."""
    return counts * 2 * math.pi / (enc.counts_per_rev * sample_period)


#: The inputs an encoder supplies, and what one count a sample period is of each (rad/s, m/s).
ENCODER_INPUTS = ("wheel_speed", "velocity")


@dataclass(frozen=True)
class CountScale:
    """Counts of a sample onto a raw input of ``fmt``: ``round(|counts|·k / 2^shift)``, signed, saturated."""

    k: int
    shift: int
    fmt: Format


def count_scale(name: str, enc: Encoder, sample_period: float, fmt: Format) -> CountScale:
    """The scale of the encoder's counts onto the input ``name`` (``wheel_speed`` or ``velocity``) in ``fmt``."""
    per_count = 2 * math.pi / (enc.counts_per_rev * sample_period) * (enc.radius if name == "velocity" else 1.0)
    raw = per_count * 2**fmt.frac
    shift = max(0, 40 - math.floor(math.log2(raw)))  # k has 40 significant bits: exact over a 32-bit counter
    return CountScale(round(raw * 2**shift), shift, fmt)


def counts_raw(counts: int, s: CountScale) -> int:
    """The raw input value of ``counts`` in one sample period (rounded half up in magnitude, saturated)."""
    half = (1 << (s.shift - 1)) if s.shift else 0
    r = (abs(counts) * s.k + half) >> s.shift
    r = -r if counts < 0 else r
    return max(s.fmt.min_raw, min(s.fmt.max_raw, r))


def counts_raw_batch(counts: np.ndarray, s: CountScale) -> np.ndarray:
    """:func:`counts_raw` of every truck of a batch, in int64 where the products fit (else per truck)."""
    c = np.asarray(counts, dtype=np.int64)
    if (int(np.abs(c).max(initial=0)) + 1) * s.k >= 2**62:
        return np.array([counts_raw(int(x), s) for x in c], dtype=object)
    half = (1 << (s.shift - 1)) if s.shift else 0
    r = (np.abs(c) * s.k + half) >> s.shift
    return np.clip(np.where(c < 0, -r, r), max(s.fmt.min_raw, -(2**63)), min(s.fmt.max_raw, 2**63 - 1))


# --- modes -----------------------------------------------------------------------------------------------

MANUAL, AUTO, HOLD = 0, 1, 2
#: Why the truck holds (telemetry's failsafe cause).
CAUSE_NONE, CAUSE_RC_LOST, CAUSE_STALE, CAUSE_MISSION_END = 0, 1, 2, 3


@dataclass(frozen=True)
class ModeState:
    """The mode, why it holds, and the mode switch's position (MANUAL or AUTO; kept inside the hysteresis band).

    At power-on the receiver has not been heard: HOLD for a lost receiver, the switch at MANUAL."""

    mode: int = HOLD
    cause: int = CAUSE_RC_LOST
    switch: int = MANUAL


def mode_step(
    s: ModeState,
    rx: Receiver,
    until: str,
    *,
    mode_pulse: int | None,
    rc_lost: bool,
    stale: bool,
    mission_done: bool,
) -> ModeState:
    """One step (a clock cycle of the hardware): ``mode_pulse`` is the mode channel's width in ticks in a step
    where a valid one was measured, else None. A lost receiver holds; a receiver that says MANUAL always wins;
    in AUTO, stale readings or the mission's end hold. ``until='manual'`` keeps a hold until the switch says
    MANUAL; ``'recovered'`` ends it with its cause."""
    switch = s.switch
    if mode_pulse is not None:
        if mode_pulse >= rx.auto_above:
            switch = AUTO
        elif mode_pulse <= rx.manual_below:
            switch = MANUAL
    if rc_lost:
        return ModeState(HOLD, CAUSE_RC_LOST, switch)
    if switch == MANUAL:
        return ModeState(MANUAL, CAUSE_NONE, switch)
    cause = CAUSE_STALE if stale else CAUSE_MISSION_END if mission_done else CAUSE_NONE
    if cause != CAUSE_NONE:
        return ModeState(HOLD, cause, switch)
    if s.mode == HOLD and until == "manual":
        return replace(s, switch=switch)
    return ModeState(AUTO, CAUSE_NONE, switch)


def reenter(graph: Graph, states: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The controller's state on entering AUTO, as the autopilot top's re-entry makes it: every block's state
    (the bit-true model's, ``FixedBackend.states``) back to its init values, but for what a block keeps
    (:attr:`~ugvhdl.blocks.Block.REENTER_KEEPS`: the planner's waypoint index and ``arrived``, and the outputs
    it holds at a lower rate). ``graph`` must be built to re-enter (:meth:`~ugvhdl.ir.Graph.reentrant`): its
    planner then starts the current segment at the truck's position in the next sample."""
    if not graph.reenter:
        raise ValueError("The graph is not built to re-enter AUTO; use graph.reentrant().")
    out = {}
    for name, block in graph.blocks.items():
        old = states[name]
        new = block.fixed_state(old["_n"])
        if block.REENTER_KEEPS:
            kept = [*block.REENTER_KEEPS, *(k for k in old if k.startswith(HELD))]
            new.update({k: old[k] for k in kept})
        out[name] = new
    return out
