"""The closed loop through the truck's I/O: pulses in ticks to the servo and ESC, encoder counts for the speed."""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ugvhdl.ir import build_graph
from ugvhdl.plant.params import TruckParams
from ugvhdl.plant.uncertainty import TruckSample
from ugvhdl.sim import run_mission, write_run
from ugvhdl.sim.compare import compare_runs
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.vehicle.model import (
    count_scale,
    counts_raw,
    encoder_position,
    pulse_map,
    pulse_ticks,
    pulse_ticks_real,
    pulse_value,
)

EXAMPLE = Path("examples/rc_truck_autopilot.yaml")
IO = ("io_encoder_counts", "io_steering_ticks", "io_throttle_ticks")


@functools.cache
def graph(text: str | None = None):
    design = load_design(EXAMPLE) if text is None else parse_design_text(text, "rc.yaml")
    return build_graph(design, "star")


@functools.cache
def fixed_run(time_limit: float | None = None):
    return run_mission(graph(), "fixed", time_limit=time_limit)


def _raw(rows, keys):
    return [[r[k] for k in keys] for r in rows]


def test_the_mission_completes_through_the_pulses_and_the_encoder():
    run = fixed_run()
    s = run.summary()
    assert s["completed"] and s["waypoints_reached"] == 6
    assert set(IO) <= set(run.rows[0])
    # the first sample has no period behind it: no counts, a truck at rest reads 0
    assert run.rows[0]["io_encoder_counts"] == 0 == run.rows[0]["in_velocity"]


def test_the_velocity_input_is_whole_counts_of_the_wheel_angle():
    d = graph().design
    enc, fmt = d.vehicle.encoder, d.inputs["velocity"].format
    scale = count_scale("velocity", enc, d.sample_period, fmt)
    per_count = 2 * math.pi * enc.radius / (enc.counts_per_rev * d.sample_period)  # 0.049 m/s
    rows = fixed_run().rows
    r = d.plant.params["r"]
    for prev, row in itertools.pairwise(rows):
        counts = encoder_position(row["dist"] / r, enc.counts_per_rev) - encoder_position(
            prev["dist"] / r, enc.counts_per_rev
        )
        assert row["io_encoder_counts"] == counts, row["sample"]
        assert row["in_velocity"] == counts_raw(counts, scale)
    # only multiples of one count a sample reach the controller, not the truck's speed
    speeds = {row["in_velocity"] / 2**fmt.frac for row in rows}
    assert all(abs(v - round(v / per_count) * per_count) <= 2 ** -(fmt.frac + 1) for v in speeds)  # half an LSB
    cruise = [row for row in rows if row["time"] > 10]
    assert {row["io_encoder_counts"] for row in cruise} <= {100, 101, 102, 103, 104}
    assert max(abs(row["in_velocity"] / 2**fmt.frac - row["v"]) for row in cruise) > per_count / 4


def test_the_truck_is_driven_by_what_the_servo_and_the_esc_read_from_the_ticks():
    d = graph().design
    v = d.vehicle
    steer = pulse_map(v.steering, d.outputs["steering"].format)
    esc = pulse_map(v.throttle, d.outputs["motor_voltage"].format)
    for row in fixed_run().rows:
        assert row["io_steering_ticks"] == pulse_ticks(row["out_steering"], steer)
        assert row["io_throttle_ticks"] == pulse_ticks(row["out_motor_voltage"], esc)
        assert row["steering_rad"] == pulse_value(row["io_steering_ticks"], v.steering)
        assert row["motor_voltage_v"] == pulse_value(row["io_throttle_ticks"], v.throttle)
    # a tick of the ESC is 1/500 V: the motor sees only whole ticks of the controller's voltage
    volts = {round(row["motor_voltage_v"] * 500, 9) for row in fixed_run().rows}
    assert all(x == int(x) for x in volts) and len(volts) > 10


def test_the_float_reference_flies_through_the_same_ticks_and_counts():
    d = graph().design
    v, enc = d.vehicle, d.vehicle.encoder
    per_count = 2 * math.pi * enc.radius / (enc.counts_per_rev * d.sample_period)
    run = run_mission(graph(), "float", time_limit=20.0)
    ref = fixed_run(20.0)
    assert list(run.rows[0]) == list(ref.rows[0])  # the same columns, real values
    for row in run.rows:
        assert row["in_velocity"] == row["io_encoder_counts"] * per_count  # counts, not the truck's speed
        assert row["io_steering_ticks"] == pulse_ticks_real(np.array([row["out_steering"]]), v.steering)[0]
        assert row["steering_rad"] == pulse_value(row["io_steering_ticks"], v.steering)
        assert row["motor_voltage_v"] == pulse_value(row["io_throttle_ticks"], v.throttle)
    assert [r["io_encoder_counts"] for r in run.rows[:3]] == [0, 27, 72]


def test_the_float_twin_differs_from_fixed_by_the_formats_alone():
    """Through the same ticks and counts the float and fixed paths stay close (within wordlength's default
    0.5 m tolerance); a float run with ideal I/O strays 1.36 m from the fixed one on this mission."""
    fl = run_mission(graph(), "float")
    fx = fixed_run()
    assert fl.summary()["completed"] and fl.samples == fx.samples
    dev = max(math.hypot(a["x"] - b["x"], a["y"] - b["y"]) for a, b in zip(fl.rows, fx.rows, strict=True))
    assert dev < 0.2


def test_an_h_bridge_drives_the_motor_with_its_duty_and_direction():
    text = EXAMPLE.read_text()
    start, end = text.index("  throttle:                    # a car ESC"), text.index("  receiver:")
    bridge = "  throttle: {type: h_bridge, frequency: 20 kHz, steps: 256, full_scale: 1.0 V}\n"
    run = run_mission(graph(text[:start] + bridge + text[end:]), "fixed", time_limit=30.0)
    rows = run.rows
    assert "io_throttle_ticks" not in rows[0]
    for row in rows:
        sign = -1 if row["io_throttle_dir"] else 1
        assert row["motor_voltage_v"] == sign * row["io_throttle_duty"] / 256
        assert (row["out_motor_voltage"] < 0) == bool(row["io_throttle_dir"]) or row["io_throttle_duty"] == 0
    assert {r["io_throttle_dir"] for r in rows} == {0, 1}  # the PI controller brakes now and then
    assert run.rows[-1]["v"] > 4.5


def test_a_batch_gives_each_truck_its_single_run_through_the_io():
    one = fixed_run(20.0)
    batch = run_mission(graph(), "fixed", n=3, time_limit=20.0)
    assert batch.rows == one.rows
    assert batch.waypoints_reached.tolist() == [one.waypoints_reached[0]] * 3


def test_compare_checks_the_io_columns_bit_for_bit(tmp_path):
    run = fixed_run(20.0)
    write_run(run, tmp_path / "a", plots=False)
    write_run(run, tmp_path / "b", plots=False)
    m = graph().mission
    same = compare_runs(tmp_path / "a", tmp_path / "b", None, (m.x, m.y))
    assert same["bit_exact"] and set(IO) <= set(same["columns_compared"])
    trace = tmp_path / "b" / "trace.csv"
    lines = trace.read_text().splitlines(keepends=True)
    header = lines[0].strip().split(",")
    col = header.index("io_steering_ticks")
    fields = lines[51].split(",")
    fields[col] = str(int(fields[col]) + 1)
    lines[51] = ",".join(fields)
    trace.write_text("".join(lines))
    diff = compare_runs(tmp_path / "a", tmp_path / "b", None, (m.x, m.y))
    assert not diff["bit_exact"] and diff["first_divergent_sample"] == 50


@pytest.mark.parametrize(("backend", "seconds"), [("amaranth", 10.0), ("verilator", 40.0)])
def test_the_hardware_backends_equal_fixed_through_the_io_on_every_sample(backend, seconds):
    ref = fixed_run(seconds)
    hw = run_mission(graph(), backend, time_limit=seconds)
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_", "io_"))]
    assert set(IO) <= set(keys)
    assert list(hw.rows[0]) == list(ref.rows[0])
    assert hw.samples == ref.samples == round(seconds / 0.1)
    assert _raw(hw.rows, keys) == _raw(ref.rows, keys)
    assert [(r["x"], r["y"], r["v"]) for r in hw.rows] == [(r["x"], r["y"], r["v"]) for r in ref.rows]
    assert hw.summary()["bit_true_check"]["agree"]


def test_each_truck_of_a_batch_counts_its_own_wheel():
    """The encoder counts the true wheel (its truck's tyre radius), scaled with the radius the design gives."""
    d = graph().design
    enc, fmt = d.vehicle.encoder, d.inputs["velocity"].format
    scale = count_scale("velocity", enc, d.sample_period, fmt)
    nominal = TruckParams.from_mapping(d.plant.params)
    radii = [0.05, 0.045, 0.055]
    pose = {k: np.full(3, float(v)) for k, v in d.plant.initial.items()}
    trucks = TruckSample([replace(nominal, r=r) for r in radii], pose, {})
    seen = []

    def monitor(k, state, sensed, res, waypoint, arrived, dead):
        seen.append((state.dist.copy(), np.asarray(sensed["velocity"]).copy()))

    run_mission(graph(), "fixed", trucks=trucks, time_limit=10.0, record=False, monitor=monitor)
    for (dist0, _), (dist1, v1) in itertools.pairwise(seen):
        for j, r in enumerate(radii):
            c = encoder_position(dist1[j] / r, 64) - encoder_position(dist0[j] / r, 64)
            assert v1[j] * 2**fmt.frac == counts_raw(c, scale)
    # a smaller tyre turns faster: more counts for the same set point, so the truck runs slower
    assert seen[-1][0][1] < seen[-1][0][0] < seen[-1][0][2]


def test_the_error_budget_measures_a_vehicle_design_through_its_io():
    """wordlength's budget flies float trucks in a batch (its backend keeps a dict named bit_true): the truck
    that quantises nothing retraces the float reference through the same ticks and counts."""
    from ugvhdl.wordlength.budget import BudgetPoint, error_budget

    ref = run_mission(graph(), "float", time_limit=20.0)
    xy = np.array([(r["x"], r["y"]) for r in ref.rows])
    points = [BudgetPoint("velocity", ("velocity",)), BudgetPoint("control", ("speed_error.out", "speed_ctl.out"))]
    e = {x.name: x.error_m["star"] for x in error_budget({"star": graph()}, {"star": xy}, points)}
    assert 0.0 <= e["velocity"] < 0.05 and 0.0 < e["control"] < 0.5
