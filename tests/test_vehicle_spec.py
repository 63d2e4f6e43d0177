"""The ``vehicle:`` section: values with units, widths in counter ticks, and every mistake once, word for word.

Each malformed design is examples/rc_truck_autopilot.yaml with one change (a few make several); ``§`` marks
where an error must point, as in tests/test_spec.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_spec import edit as spec_edit

from ugvhdl.cli import cli
from ugvhdl.errors import DesignErrors
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.vehicle import HBridge, PulseOutput

EXAMPLE = Path("examples/rc_truck_autopilot.yaml")
BASE = EXAMPLE.read_text(encoding="utf-8")
FILE = "truck.yaml"
#: The pulse keys of the example's ESC, comments and all.
ESC = BASE[BASE.index("    type: esc\n") : BASE.index("    # The plant's motor voltage")]


def edit(*changes: tuple[str, str]) -> tuple[str, list[str]]:
    return spec_edit(*changes, base=BASE, file=FILE)


def errors(text: str) -> list[str]:
    try:
        parse_design_text(text, FILE)
    except DesignErrors as exc:
        return [str(e) for e in exc.errors]
    pytest.fail("the design was accepted")


CASES = [
    (
        "pulse-beyond-period",
        [("    max: 2.0 ms\n    reversed: false", "    max: §25 ms\n    reversed: false")],
        [
            "{0}: error: 'vehicle.steering.max' is 25 ms, which does not fit in the pulse period of 20 ms: a pulse "
            "must end within its period."
        ],
    ),
    (
        "esc-neutral-beyond-max",
        [("    neutral: 1.5 ms", "    neutral: §2.5 ms")],
        [
            "{0}: error: 'vehicle.throttle.neutral' must be shorter than 'vehicle.throttle.max', but 2.5 ms is not "
            "below 2.0 ms."
        ],
    ),
    (
        "widths-equal-in-ticks",
        [
            ("  tick: 1 us ", "  tick: 0.5 ms "),
            ("    min: 1.0 ms                # the RC", "    min: §1.0 ms                # the RC"),
            ("    centre: 1.5 ms", "    centre: 1.2 ms"),
            ("    auto_above: 1.7 ms", "    auto_above: §1.7 ms"),
        ],
        [
            "{0}: error: 'vehicle.steering.min' must be shorter than 'vehicle.steering.centre', but both are 2 ticks "
            "of 0.5 ms.",
            "{1}: error: 'vehicle.receiver.manual_below' must be shorter than 'vehicle.receiver.auto_above' (the band "
            "between them is the mode switch's hysteresis), but both are 3 ticks of 0.5 ms.",
        ],
    ),
    (
        "a-sensor-of-what-the-encoder-supplies",
        [("\nplant:\n  model: rc_truck", "\nsensors:\n  §velocity: {noise: 0.05}\n\nplant:\n  model: rc_truck")],
        [
            "{0}: error: 'sensors.velocity' describes a sensor of 'velocity', but the wheel encoder "
            "('vehicle.encoder') supplies 'velocity' from its counts; remove one of them."
        ],
    ),
    (
        "mode-threshold-outside-pulse-range",
        [("    auto_above: 1.7 ms", "    auto_above: §2.5 ms")],
        [
            "{0}: error: 'vehicle.receiver.auto_above' is 2.5 ms, outside the receiver's pulse range of 0.8 ms to "
            "2.2 ms ('pulse_min' to 'pulse_max'): the mode switch could never reach it."
        ],
    ),
    (
        "mode-thresholds-crossed",
        [
            ("    manual_below: 1.3 ms", "    manual_below: 1.8 ms"),
            ("    auto_above: 1.7 ms", "    auto_above: §1.7 ms"),
        ],
        [
            "{0}: error: 'vehicle.receiver.manual_below' must be shorter than 'vehicle.receiver.auto_above' (the band "
            "between them is the mode switch's hysteresis), but 1.8 ms is not below 1.7 ms."
        ],
    ),
    (
        "channel-used-twice",
        [("    mode: 3 ", "    mode: §1 ")],
        [
            "{0}: error: 'vehicle.receiver.mode' is channel 1, which already carries steering; each function needs "
            "its own channel."
        ],
    ),
    (
        "encoder-counter-overflows",
        [
            ("    counts_per_rev: 64 ", "    counts_per_rev: 6400 "),
            ("max_wheel_speed: 400 rad/s", "max_wheel_speed: §400 rad/s"),
        ],
        [
            "{0}: error: 'vehicle.encoder.max_wheel_speed' is 400 rad/s with 6400 counts per revolution, 40744 "
            "counts in "
            "a sample period of 100 ms, but the 16-bit signed counter ('counter_bits') holds at most 32767."
        ],
    ),
    (
        "encoder-faster-than-the-clock",
        [
            ("clock_hz: 100_000_000", "clock_hz: 4_000_000"),
            ("    counts_per_rev: 64 ", "    counts_per_rev: 16000 "),
            ("max_wheel_speed: 400 rad/s", "max_wheel_speed: §400 rad/s"),
        ],
        [
            "{0}: error: 'vehicle.encoder.max_wheel_speed' is 400 rad/s with 16000 counts per revolution, 1018592 "
            "counts/s: "
            "one every 3.93 clock cycles at 4 MHz, but the decoder needs at least 4 cycles between counts."
        ],
    ),
    (
        "single-channel-counter-is-unsigned",
        [
            ("    counts_per_rev: 64 ", "    counts_per_rev: 1000 "),
            ("    type: quadrature", "    type: single"),
            ("    counter_bits: 16 ", "    counter_bits: 12 "),
            ("max_wheel_speed: 400 rad/s", "max_wheel_speed: §400 rad/s"),
        ],
        [
            "{0}: error: 'vehicle.encoder.max_wheel_speed' is 400 rad/s with 1000 counts per revolution, 6367 "
            "counts in "
            "a sample period of 100 ms, but the 12-bit unsigned counter ('counter_bits') holds at most 4095."
        ],
    ),
    (
        "unknown-unit",
        [("    centre: 1.5 ms", "    centre: §1.5 msec")],
        [
            "{0}: error: 'vehicle.steering.centre' has the unknown unit 'msec': a time is in 's', 'ms', 'us' or "
            "'µs' (a plain number is in seconds); did you mean '1.5 ms'?"
        ],
    ),
    (
        "a-unit-of-another-kind",
        [("    full_scale: 1.0 V", "    full_scale: §1.0 ms")],
        [
            "{0}: error: 'vehicle.throttle.full_scale' has the unknown unit 'ms': a voltage is in 'V' or 'mV' (a "
            "plain number is in volts)."
        ],
    ),
    (
        "quoted-number",
        [("    full_scale: 1.0 V", "    full_scale: §'1.0'")],
        [
            "{0}: error: 'vehicle.throttle.full_scale' must be a voltage such as '7.4 V', not the text '1.0'; "
            "remove the quotes to make it a number."
        ],
    ),
    (
        "tick-not-whole-cycles",
        [("  tick: 1 us ", "  tick: §15 ns ")],
        [
            "{0}: error: 'vehicle.tick' has the unknown unit 'ns': a time is in 's', 'ms', 'us' or 'µs' (a plain "
            "number is in seconds); did you mean '15 s'?"
        ],
    ),
    (
        "tick-fraction-of-a-cycle",
        [("  tick: 1 us ", "  tick: §0.015 us ")],
        ["{0}: error: 'vehicle.tick' must be a whole number of clock cycles, but 0.015 us at 100 MHz is 1.5 cycles."],
    ),
    (
        "stale-before-the-next-sample",
        [("    stale_after: 0.3 s", "    stale_after: §50 ms")],
        [
            "{0}: error: 'vehicle.link.stale_after' is 50 ms, shorter than the sample period of 100 ms: a reading "
            "would be stale before the next sample could use it."
        ],
    ),
    (
        "baud-the-clock-cannot-make",
        [("clock_hz: 100_000_000", "clock_hz: 1_000_000"), ("    baud: 115200 baud", "    baud: §921600 baud")],
        [
            "{0}: error: 'vehicle.link.baud': a 1e+06 Hz clock is too slow for 921600 baud: the UART needs at least 4 "
            "clock cycles per bit (at most 250000 baud)."
        ],
    ),
    (
        "h-bridge-faster-than-the-clock",
        [(ESC, "    type: h_bridge\n    frequency: §1 MHz\n")],
        [
            "{0}: error: 'vehicle.throttle.frequency' is 1 MHz, but 256 steps a period need 256 MHz, faster than the "
            "clock of 100 MHz."
        ],
    ),
    (
        "an-esc-key-in-an-h-bridge",
        [(ESC, "    type: h_bridge\n    frequency: 20 kHz\n    §period: 20 ms\n")],
        [
            "{0}: error: unknown key 'period' in 'vehicle.throttle'; the keys are 'type', 'frequency', 'steps', "
            "'full_scale', 'reversed', 'min', 'neutral' and 'max'."
        ],
    ),
    (
        "receiver-loss-beyond-10-s",
        [("    lost_after: 100 ms ", "    lost_after: §1e9 s ")],
        ["{0}: error: 'vehicle.receiver.lost_after' must be at most 10 s, not 1e9 s."],
    ),
    (
        "reversed-not-a-flag",
        [("    reversed: false ", "    reversed: §1 ")],
        ["{0}: error: 'vehicle.steering.reversed' must be true or false, not 1."],
    ),
    (
        "every-mistake-at-once",
        [
            ("    max: 2.0 ms\n    reversed: false", "    max: §25 ms\n    reversed: false"),
            ("    auto_above: 1.7 ms", "    auto_above: §2.5 ms"),
            ("    stale_after: 0.3 s", "    stale_after: §3 sec"),
            ("  failsafe:\n    action: hold ", "  failsafe:\n    action: §stop "),
        ],
        [
            "{0}: error: 'vehicle.steering.max' is 25 ms, which does not fit in the pulse period of 20 ms: a pulse "
            "must end within its period.",
            "{1}: error: 'vehicle.receiver.auto_above' is 2.5 ms, outside the receiver's pulse range of 0.8 ms to "
            "2.2 ms ('pulse_min' to 'pulse_max'): the mode switch could never reach it.",
            "{2}: error: 'vehicle.link.stale_after' has the unknown unit 'sec': a time is in 's', 'ms', 'us' or 'µs' "
            "(a plain number is in seconds).",
            "{3}: error: 'vehicle.failsafe.action' must be 'hold', not the text 'stop'.",
        ],
    ),
]


@pytest.mark.parametrize("name,changes,expected", CASES, ids=[c[0] for c in CASES])
def test_each_mistake_is_reported_once_where_it_was_made(name, changes, expected):
    text, locs = edit(*changes)
    assert errors(text) == [e.format(*locs) for e in expected]


def test_the_example_checks_and_its_widths_are_ticks():
    d = load_design(EXAMPLE)
    v = d.vehicle
    assert v.tick == 1e-6 and v.cycles_per_tick == 100
    assert v.steering == PulseOutput(20000, 1000, 1500, 2000, False, math.radians(30), v.steering.loc)
    assert (v.throttle.low, v.throttle.centre, v.throttle.high, v.throttle.limit) == (1000, 1500, 2000, 1.0)
    r = v.receiver
    assert (r.steering, r.throttle, r.mode) == (1, 2, 3)
    assert (r.pulse_min, r.manual_below, r.auto_above, r.pulse_max, r.lost_after) == (800, 1300, 1700, 2200, 100000)
    assert v.encoder.counts_per_rev == 64 and v.encoder.quadrature and v.encoder.radius == 0.05
    assert (v.link.baud, v.link.stale_after) == (115200.0, 0.3)
    assert (v.failsafe.action, v.failsafe.until) == ("hold", "manual")
    assert d.to_json()["vehicle"]["steering"]["high"] == 2000


def test_widths_round_to_the_nearest_tick_and_plain_numbers_are_si():
    text, _ = edit(
        ("  tick: 1 us ", "  tick: 0.00001 "),  # 10 us, as a plain number of seconds
        ("    centre: 1.5 ms", "    centre: 1504 µs"),
        ("    full_scale: 1.0 V", "    full_scale: 7.4"),
    )
    v = parse_design_text(text, FILE).vehicle
    assert v.tick == pytest.approx(1e-5) and v.cycles_per_tick == 1000
    assert (v.steering.low, v.steering.centre, v.steering.high, v.steering.period) == (100, 150, 200, 2000)
    assert v.throttle.limit == 7.4


def test_an_h_bridge_counts_its_steps_in_clock_cycles():
    text, _ = edit(
        (ESC, "    type: h_bridge\n    frequency: 20 kHz\n    reversed: true\n"),
    )
    t = parse_design_text(text, FILE).vehicle.throttle
    assert t == HBridge(20000.0, 256, 20, True, 1.0, t.loc)  # 100 MHz / (20 kHz x 256) = 19.5 -> 20
    assert parse_design_text(text, FILE).vehicle.summary()[1] == (
        "  throttle: H-bridge 20 kHz, 256 steps of 20 cycles for 0..1 V; MANUAL 1000/1500/2000 ticks (reversed)"
    )


def test_the_sub_sections_but_throttle_have_defaults():
    start = BASE.index("vehicle:")
    end = BASE.index("\nmissions:")
    text = BASE[:start] + "vehicle:\n  throttle: {full_scale: 1 V}\n" + BASE[end:]
    v = parse_design_text(text, FILE).vehicle
    assert (v.steering.low, v.steering.centre, v.steering.high) == (1000, 1500, 2000)
    assert v.encoder is None and v.link.baud == 115200.0 and v.failsafe.until == "manual"
    missing = BASE[:start] + "vehicle:\n  tick: 1 us\n" + BASE[end:]
    line = missing.splitlines().index("vehicle:") + 1
    assert errors(missing) == [f"{FILE}:{line}:1: error: 'vehicle' is missing the required key 'throttle'."]


def test_a_vehicle_that_is_not_a_mapping():
    start = BASE.index("vehicle:")
    end = BASE.index("\nmissions:")
    text = BASE[:start] + "vehicle: 3\n" + BASE[end:]
    line = text.splitlines().index("vehicle: 3") + 1
    assert errors(text) == [
        f"{FILE}:{line}:10: error: 'vehicle' must be a mapping of 'tick', 'steering', 'throttle', 'receiver', "
        "'encoder', 'link' and 'failsafe', not 3."
    ]


def test_the_example_is_the_thesis_design_plus_its_vehicle():
    """Without ``vehicle:`` a design is what it was: the example's resolved design is rc_truck's but for it."""
    plain = load_design("designs/rc_truck.yaml")
    assert plain.vehicle is None and "vehicle" not in plain.to_json()
    example = load_design(EXAMPLE).to_json()
    assert example.pop("vehicle")
    assert example.pop("max_waypoints") == 64  # the planner's RAM, which only a design with vehicle: has
    assert example.pop("name") == "rc_truck_autopilot"
    reference = plain.to_json()
    reference.pop("name")
    assert example == reference


def test_check_prints_every_vehicle_error_and_exits_1(tmp_path):
    text, _ = edit(
        ("    max: 2.0 ms\n    reversed: false", "    max: 25 ms\n    reversed: false"),
        ("    auto_above: 1.7 ms", "    auto_above: 2.5 ms"),
    )
    path = tmp_path / "truck.yaml"
    path.write_text(text, encoding="utf-8")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    assert "'vehicle.steering.max' is 25 ms" in result.output
    assert "'vehicle.receiver.auto_above' is 2.5 ms" in result.output
    assert "2 errors found." in result.output


def test_check_passes_on_the_example_and_says_the_ticks():
    result = CliRunner().invoke(cli, ["check", str(EXAMPLE)])
    assert result.exit_code == 0, result.output
    assert result.output.startswith(f"{EXAMPLE}: ok: 10 blocks")
    assert result.output.splitlines()[3:] == [
        "  vehicle: tick 1 us (100 cycles); steering 1000/1500/2000 ticks for -30 deg/0/+30 deg, a frame of 20000",
        "    throttle: ESC 1000/1500/2000 ticks for -1/0/+1 V, a frame of 20000",
        "    receiver: steering 1, throttle 2, mode 3; MANUAL <= 1300, AUTO >= 1700 ticks; lost after 100000 ticks",
        "    encoder: 64 counts/rev, quadrature, 16-bit counts a sample",
        "    link: 115200 baud, stale after 300 ms; failsafe: hold until manual",
    ]
