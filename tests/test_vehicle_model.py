"""The bit-true I/O models: pulses in ticks, the H-bridge's duty, encoder counts from the wheel's angle, the modes."""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import replace

import numpy as np
import pytest

from ugvhdl.fixed import Format
from ugvhdl.spec import load_design
from ugvhdl.vehicle import Encoder, HBridge
from ugvhdl.vehicle.model import (
    AUTO,
    CAUSE_MISSION_END,
    CAUSE_NONE,
    CAUSE_RC_LOST,
    CAUSE_STALE,
    HOLD,
    MANUAL,
    ModeState,
    duty_map,
    encoder_counts,
    encoder_phases,
    encoder_position,
    hbridge_duty,
    mode_step,
    pulse_map,
    pulse_ticks,
    pulse_value,
    select_pulse,
    wheel_speed,
)

DESIGN = load_design("examples/rc_truck_autopilot.yaml")
VEHICLE = DESIGN.vehicle
STEERING_FORMAT = DESIGN.outputs["steering"].format  # s32.16, as the controller drives it


def _check_whole_range(raws, m, out):
    """Every raw command gives a pulse within [low, high], monotone, within half a tick of the exact line."""
    last = None
    for raw in raws:
        p = pulse_ticks(raw, m)
        assert out.low <= p <= out.high, raw
        c = max(-m.limit, min(m.limit, raw)) * (-1 if out.reversed else 1)
        span = (out.high - out.centre) if c >= 0 else (out.centre - out.low)
        assert abs(p - (out.centre + c * span / m.limit)) <= 0.5 + 2**-16, raw
        if last is not None:
            assert (p >= last) if not out.reversed else (p <= last), raw
        last = p


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_servo_pulse_never_leaves_min_max_for_any_output_of_a_16_bit_format(reversed_):
    out = replace(VEHICLE.steering, reversed=reversed_)
    fmt = Format.user(True, 16, 13)  # every one of its 65536 raw values, the limit 0.5236 rad = 4289 raw
    m = pulse_map(out, fmt)
    assert m.limit == 4289
    _check_whole_range(range(fmt.min_raw, fmt.max_raw + 1), m, out)
    lo, hi = (out.high, out.low) if reversed_ else (out.low, out.high)
    assert (pulse_ticks(-m.limit, m), pulse_ticks(0, m), pulse_ticks(m.limit, m)) == (lo, out.centre, hi)


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_servo_pulse_never_leaves_min_max_for_any_output_of_the_design(reversed_):
    """s32.16: every raw within the limit and 4096 beyond it exhaustively (the map is the clamp outside), the
    format's extremes and 20 000 raws drawn over the whole 32-bit range."""
    out = replace(VEHICLE.steering, reversed=reversed_)
    fmt = STEERING_FORMAT
    m = pulse_map(out, fmt)
    assert m.limit == round(math.radians(30) * 2**16) == 34315
    _check_whole_range(range(-m.limit - 4096, m.limit + 4097), m, out)
    rng = random.Random(24)
    drawn = sorted(
        [fmt.min_raw, fmt.max_raw, fmt.min_raw + 1, fmt.max_raw - 1]
        + [rng.randint(fmt.min_raw, fmt.max_raw) for _ in range(20_000)]
    )
    _check_whole_range(drawn, m, out)


def test_the_esc_maps_the_motor_voltage_onto_its_pulse():
    out = VEHICLE.throttle
    m = pulse_map(out, DESIGN.outputs["motor_voltage"].format)
    assert m.limit == 2**16  # 1.0 V in s32.16
    assert [pulse_ticks(r, m) for r in (-(2**31), -(2**16), -1, 0, 1, 2**15, 2**16, 2**31 - 1)] == [
        1000,
        1000,
        1500,
        1500,
        1500,
        1750,
        2000,
        2000,
    ]
    # the cruise command of designs/rc_truck.yaml, 0.755 V, is 75.5 % of the forward range
    assert pulse_ticks(round(0.755 * 2**16), m) == 1878


def test_a_servo_reads_back_the_angle_within_half_a_tick():
    out = VEHICLE.steering
    m = pulse_map(out, STEERING_FORMAT)
    per_tick = out.limit / (out.high - out.centre)
    for raw in range(-m.limit, m.limit + 1, 7):
        assert (
            abs(pulse_value(pulse_ticks(raw, m), out) - raw / 2**16) <= per_tick / 2 + 2**-16
        )  # half a tick and the limit's quantisation
    assert pulse_value(5000, out) == out.limit and pulse_value(0, out) == -out.limit
    assert pulse_value(1000, replace(out, reversed=True)) == out.limit


def test_manual_passes_the_receiver_within_the_range_auto_the_controller_hold_the_centre():
    out = VEHICLE.steering
    assert [select_pulse(MANUAL, t, 1234, out) for t in (800, 1000, 1600, 2000, 2200)] == [1000, 1000, 1600, 2000, 2000]
    assert select_pulse(AUTO, 1600, 1234, out) == 1234
    assert select_pulse(HOLD, 1600, 1234, out) == 1500


def test_the_h_bridge_duty_and_direction():
    hb = HBridge(20_000.0, 256, 20, False, 1.0)
    fmt = Format.user(True, 16, 12)
    m = duty_map(hb, fmt)
    assert m.limit == 4096
    duties = [hbridge_duty(r, m) for r in range(fmt.min_raw, fmt.max_raw + 1)]
    assert all(0 <= d <= 256 for d, _ in duties)
    assert (
        hbridge_duty(4096, m) == (256, 0) and hbridge_duty(-4096, m) == (256, 1) and hbridge_duty(2048, m) == (128, 0)
    )
    assert hbridge_duty(-2048, duty_map(replace(hb, reversed=True), fmt)) == (128, 0)
    assert hbridge_duty(0, m) == (0, 0) and hbridge_duty(7, m) == (0, 0) and hbridge_duty(8, m) == (1, 0)


ENC = Encoder(64, True, 400.0, 16, 0.05)


def test_the_encoder_counts_whole_counts_of_the_wheel_angle():
    rev = 2 * math.pi
    assert encoder_position(0.0, 64) == 0 and encoder_position(rev, 64) == 64 and encoder_position(-1e-9, 64) == -1
    assert encoder_counts(0.0, rev, ENC) == 64 and encoder_counts(rev, 0.0, ENC) == -64
    single = replace(ENC, quadrature=False)
    assert encoder_counts(rev, 0.0, single) == 64
    # a truck at 5 m/s on a 5 cm tyre for 3 s of 0.1 s samples: every count once, none lost or doubled
    theta = [5.0 * 0.1 * n / 0.05 for n in range(31)]
    counts = [encoder_counts(a, b, ENC) for a, b in itertools.pairwise(theta)]
    assert set(counts) == {101, 102} and sum(counts) == encoder_position(theta[-1], 64)
    speeds = [wheel_speed(c, ENC, 0.1) for c in counts]
    assert all(abs(s - 100.0) < 2 * math.pi / (64 * 0.1) for s in speeds)


def test_the_encoder_pins_are_gray_code_with_a_leading():
    seq = [encoder_phases(p, True) for p in range(-4, 9)]
    assert seq[4:8] == [(0, 0), (1, 0), (1, 1), (0, 1)]
    assert all(sum(x != y for x, y in zip(a, b, strict=True)) == 1 for a, b in itertools.pairwise(seq))
    assert [encoder_phases(p, False) for p in range(4)] == [(0, 0), (1, 0), (0, 0), (1, 0)]


RX = VEHICLE.receiver


def _run(steps, until="manual", state=None):
    """Feed (mode pulse or None, rc_lost, stale, mission_done) steps; the (mode, cause) after each."""
    s = state or ModeState()
    out = []
    for pulse, lost, stale, done in steps:
        s = mode_step(s, RX, until, mode_pulse=pulse, rc_lost=lost, stale=stale, mission_done=done)
        out.append((s.mode, s.cause))
    return out


def test_power_on_holds_until_the_receiver_is_heard_and_manual_always_wins():
    assert ModeState() == ModeState(HOLD, CAUSE_RC_LOST, MANUAL)
    assert _run([(None, True, False, False), (1000, False, True, True), (None, False, True, True)]) == [
        (HOLD, CAUSE_RC_LOST),
        (MANUAL, CAUSE_NONE),  # stale readings and the mission's end do not stop a human
        (MANUAL, CAUSE_NONE),
    ]


def test_the_switch_has_hysteresis():
    steps = [
        (1000, False, False, False),
        (1500, False, False, False),
        (1700, False, False, False),
        (1500, False, False, False),
        (1300, False, False, False),
        (1699, False, False, False),
    ]
    assert [m for m, _ in _run(steps)] == [MANUAL, MANUAL, AUTO, AUTO, MANUAL, MANUAL]


def test_a_failsafe_holds_until_manual():
    auto = (2000, False, False, False)
    steps = [
        (1000, False, False, False),
        auto,
        (None, False, True, False),
        auto,
        (None, True, False, False),
        auto,
        (1000, False, False, False),
        auto,
        (None, False, False, True),
    ]
    assert _run(steps) == [
        (MANUAL, CAUSE_NONE),
        (AUTO, CAUSE_NONE),
        (HOLD, CAUSE_STALE),
        (HOLD, CAUSE_STALE),  # the readings are fresh again, but the pilot has not switched to MANUAL
        (HOLD, CAUSE_RC_LOST),
        (HOLD, CAUSE_RC_LOST),  # the receiver is back and says AUTO: still held
        (MANUAL, CAUSE_NONE),
        (AUTO, CAUSE_NONE),
        (HOLD, CAUSE_MISSION_END),
    ]


def test_a_failsafe_that_ends_when_recovered():
    auto = (2000, False, False, False)
    steps = [
        (1000, False, False, False),
        auto,
        (None, False, True, False),
        (None, False, False, False),
        (None, True, False, False),
        (None, False, False, False),
        (None, False, False, True),
    ]
    assert _run(steps, until="recovered") == [
        (MANUAL, CAUSE_NONE),
        (AUTO, CAUSE_NONE),
        (HOLD, CAUSE_STALE),
        (AUTO, CAUSE_NONE),
        (HOLD, CAUSE_RC_LOST),
        (AUTO, CAUSE_NONE),  # the switch kept its AUTO position while the receiver was silent
        (HOLD, CAUSE_MISSION_END),
    ]


def test_counts_become_the_speed_inputs_in_their_formats():
    from ugvhdl.vehicle.model import count_scale, counts_raw

    fmt = DESIGN.inputs["velocity"].format  # s32.16
    enc = VEHICLE.encoder
    s = count_scale("velocity", enc, 0.1, fmt)
    per_count = 2 * math.pi * enc.radius / (enc.counts_per_rev * 0.1)  # 0.049 m/s
    for counts in (-407, -102, -1, 0, 1, 101, 102, 407, 32767):
        assert abs(counts_raw(counts, s) - counts * per_count * 2**16) <= 0.5 + 1e-6 * abs(counts), counts
    assert counts_raw(-5, s) == -counts_raw(5, s)
    w = count_scale("wheel_speed", enc, 0.1, Format.user(True, 12, 4))
    assert counts_raw(102, w) == round(102 * 2 * math.pi / 6.4 * 16) == 1602
    assert counts_raw(10_000, w) == 2047 and counts_raw(-10_000, w) == -2048  # saturated in s12.4


def test_the_counter_wraps_counts_as_the_hardware_does():
    from ugvhdl.vehicle.model import wrap_counts

    assert [wrap_counts(c, ENC) for c in (32767, 32768, -32768, -32769, 65536 + 5)] == [32767, -32768, -32768, 32767, 5]
    single = replace(ENC, quadrature=False, counter_bits=8)
    assert [wrap_counts(c, single) for c in (255, 256, 300)] == [255, 0, 44]
    # a wheel too fast for the counter: 40000 counts in a sample read as 40000 - 65536
    assert encoder_counts(0.0, 40000 * 2 * math.pi / 64, ENC) == 40000 - 65536


# --- the batch forms equal the scalar ones truck by truck ----------------------------------------------------


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_batch_pulses_and_values_equal_the_scalar_ones(reversed_):
    from ugvhdl.vehicle.model import pulse_ticks_batch, pulse_value_batch

    out = replace(VEHICLE.steering, reversed=reversed_)
    rng = random.Random(7)
    m = pulse_map(out, STEERING_FORMAT)
    raws = [rng.randint(-(2**31), 2**31 - 1) for _ in range(500)] + [rng.randint(-m.limit, m.limit) for _ in range(500)]
    raws += [-m.limit - 1, -m.limit, -1, 0, 1, m.limit, m.limit + 1]
    ticks = pulse_ticks_batch(np.array(raws, dtype=np.int64), m)
    assert ticks.tolist() == [pulse_ticks(r, m) for r in raws]
    assert pulse_ticks_batch(np.array(raws, dtype=object), m).tolist() == ticks.tolist()  # a wide format's raws
    unsigned = [r for r in raws if r >= 0]
    assert pulse_ticks_batch(np.array(unsigned, dtype=np.uint64), m).tolist() == [pulse_ticks(r, m) for r in unsigned]
    all_ticks = list(range(out.low - 5, out.high + 6))
    assert pulse_value_batch(np.array(all_ticks), out).tolist() == [pulse_value(t, out) for t in all_ticks]
    # a limit whose products leave int64 takes the exact per-truck path
    wide = pulse_map(out, Format.user(True, 64, 50))
    big = [rng.randint(-(2**63), 2**63 - 1) for _ in range(50)] + [0, wide.limit, -wide.limit]
    assert pulse_ticks_batch(np.array(big, dtype=object), wide).tolist() == [pulse_ticks(r, wide) for r in big]


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_batch_h_bridge_equals_the_scalar_one(reversed_):
    from ugvhdl.vehicle.model import hbridge_duty_batch, hbridge_value, hbridge_value_batch

    hb = HBridge(20_000.0, 256, 20, reversed_, 1.0)
    fmt = Format.user(True, 16, 12)
    m = duty_map(hb, fmt)
    raws = list(range(fmt.min_raw, fmt.max_raw + 1, 7))
    duty, pin = hbridge_duty_batch(np.array(raws), m)
    assert list(zip(duty.tolist(), pin.tolist(), strict=True)) == [hbridge_duty(r, m) for r in raws]
    assert hbridge_value_batch(duty, pin, hb).tolist() == [
        hbridge_value(d, p, hb) for d, p in zip(duty.tolist(), pin.tolist(), strict=True)
    ]
    assert hbridge_value(128, 1, hb) == (0.5 if reversed_ else -0.5)


@pytest.mark.parametrize("quadrature", [True, False])
def test_the_batch_encoder_and_scaling_equal_the_scalar_ones(quadrature):
    from ugvhdl.vehicle.model import count_scale, counts_raw, counts_raw_batch, encoder_counts_batch

    enc = replace(ENC, quadrature=quadrature, counter_bits=10)  # small: the counts wrap now and then
    rng = random.Random(3)
    before = np.array([rng.uniform(-500.0, 500.0) for _ in range(400)])
    after = before + np.array([rng.uniform(-150.0, 150.0) for _ in range(400)])
    counts = encoder_counts_batch(before, after, enc)
    assert counts.tolist() == [encoder_counts(float(b), float(a), enc) for b, a in zip(before, after, strict=True)]
    assert len(set(counts.tolist())) > 100
    huge = np.array([1e300, -1e300, 0.0])  # beyond 2^53 counts: the exact per-truck path
    assert encoder_counts_batch(huge, huge[::-1], enc).tolist() == [
        encoder_counts(float(b), float(a), enc) for b, a in zip(huge, huge[::-1], strict=True)
    ]
    for name, fmt in (("velocity", DESIGN.inputs["velocity"].format), ("wheel_speed", Format.user(True, 12, 4))):
        s = count_scale(name, enc, 0.1, fmt)
        small = [rng.randint(-5000, 5000) for _ in range(200)] + [-1, 0, 1]  # int64
        large = [rng.randint(-(2**31), 2**31) for _ in range(200)]  # products beyond int64: per truck
        for cs in (small, large):
            assert counts_raw_batch(np.array(cs), s).tolist() == [counts_raw(c, s) for c in cs]


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_real_pulse_map_is_the_integer_one_without_its_factors(reversed_):
    """The float reference's map of real commands: within [min, max] for any command, and the integer map's
    tick for the same value but next to a tick's rounding boundary: the integer map reaches its ends at the
    limit's raw value (34315, 6e-6 rad beyond 30 deg), so its boundaries lie up to 0.006 of a tick away."""
    from ugvhdl.vehicle.model import pulse_ticks_real

    out = replace(VEHICLE.steering, reversed=reversed_)
    m = pulse_map(out, STEERING_FORMAT)
    raws = np.arange(-m.limit - 300, m.limit + 301)
    real = pulse_ticks_real(raws / 2**16, out)
    exact = [pulse_ticks(int(r), m) for r in raws]
    assert (np.abs(real - np.array(exact)) <= 1).all() and np.mean(real == np.array(exact)) > 0.99
    assert pulse_ticks_real(np.array([-np.inf, -1e300, 0.0, 1e300, np.inf]), out).tolist() == (
        [2000, 2000, 1500, 1000, 1000] if reversed_ else [1000, 1000, 1500, 2000, 2000]
    )
    assert pulse_ticks_real(np.array([out.limit / 500 * 0.5, -out.limit / 500 * 0.5]), out).tolist() == (
        [1499, 1501] if reversed_ else [1501, 1499]
    )  # half a tick rounds away from the centre


def test_the_real_h_bridge_duty():
    from ugvhdl.vehicle.model import hbridge_duty_real, hbridge_value

    hb = HBridge(20_000.0, 256, 20, False, 1.0)
    duty, pin = hbridge_duty_real(np.array([-2.0, -0.5, -1 / 512, 0.0, 1 / 512 - 1e-12, 0.25, 1.0]), hb)
    assert duty.tolist() == [256, 128, 1, 0, 0, 64, 256] and pin.tolist() == [1, 1, 1, 0, 0, 0, 0]
    assert [hbridge_value(d, p, hb) for d, p in zip(duty.tolist(), pin.tolist(), strict=True)][:2] == [-1.0, -0.5]
    assert hbridge_duty_real(np.array([-0.5]), replace(hb, reversed=True))[1].tolist() == [0]
