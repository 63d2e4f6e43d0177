"""Whole missions in closed loop: every waypoint reached, and the bit-true backends equal bit for bit."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design

MISSIONS = ("star", "double_loop")


@functools.cache
def graph(mission: str):
    return build_graph(load_design("designs/rc_truck.yaml"), mission)


@functools.cache
def fixed_run(mission: str):
    return run_mission(graph(mission), "fixed")


@pytest.mark.parametrize("mission", MISSIONS)
@pytest.mark.parametrize("backend", ["float", "fixed"])
def test_mission_reaches_every_waypoint_in_order(mission, backend):
    run = fixed_run(mission) if backend == "fixed" else run_mission(graph(mission), backend)
    s = run.summary()
    assert s["completed"]
    assert s["waypoints_reached"] == s["waypoints_total"] == len(graph(mission).mission.x)
    seq = [r["waypoint"] for r in run.rows]
    assert seq == sorted(seq)  # in order, never skipping back
    assert set(seq) == set(range(s["waypoints_total"]))  # and never skipping one
    # the truck was really within the 1 m threshold when the planner moved on
    m = graph(mission).mission
    for prev, row in zip(run.rows, run.rows[1:], strict=False):
        if row["waypoint"] != prev["waypoint"]:
            k = prev["waypoint"]
            assert np.hypot(prev["x"] - m.x[k], prev["y"] - m.y[k]) < 1.0 + 0.1


def test_speed_settles_to_its_set_point_within_a_few_seconds():
    run = fixed_run("star")
    v = np.array([r["v"] for r in run.rows])
    t = np.array([r["time"] for r in run.rows])
    settled = np.abs(v - 5.0) < 0.1
    first = int(np.argmax(settled & np.flip(np.cumprod(np.flip(settled)) > 0)))
    assert t[first] < 5.0


def test_batch_of_trucks_equals_single_runs():
    g = graph("star")
    batch = run_mission(g, "fixed", n=3, time_limit=20.0, record=False)
    single = run_mission(g, "fixed", time_limit=20.0)
    assert batch.samples == single.samples
    assert batch.waypoints_reached.tolist() == [single.waypoints_reached[0]] * 3


def test_trace_has_raw_integers_for_bit_true_backends():
    row = fixed_run("star").rows[10]
    for key in ("in_x", "in_y", "in_heading", "in_velocity", "out_steering", "out_motor_voltage"):
        assert isinstance(row[key], int)
    assert isinstance(row["state_speed_ctl.acc"], int)
    assert {"time", "x", "y", "psi", "v", "waypoint"} <= set(row)
    assert "wall" not in " ".join(row)


@pytest.mark.slow(minutes=2)  # the serial CORDIC: about 180 clock cycles per sample in Amaranth's simulator
@pytest.mark.parametrize("mission", MISSIONS)
def test_amaranth_equals_fixed_bit_for_bit_over_the_whole_mission(mission):
    hw = run_mission(graph(mission), "amaranth")
    ref = fixed_run(mission)
    assert hw.samples == ref.samples
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert len(keys) >= 10
    for a, b in zip(hw.rows, ref.rows, strict=True):
        assert [a[k] for k in keys] == [b[k] for k in keys], f"sample {a['sample']}"
    assert hw.summary()["completed"]
    assert hw.cycles == hw.samples * graph(mission).cycles_to_done
    # the same overflow events (counted by the bit-true model on what the hardware saw), and it agreed
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"] != {}
    assert hw.summary()["bit_true_check"] == {"samples": ref.samples, "agree": True, "first_divergence": None}


def test_amaranth_equals_fixed_on_the_first_samples():
    """The quick version of the whole-mission test above, for the fast test run."""
    hw = run_mission(graph("double_loop"), "amaranth", time_limit=3.0)
    ref = run_mission(graph("double_loop"), "fixed", time_limit=3.0)
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert [[r[k] for k in keys] for r in hw.rows] == [[r[k] for k in keys] for r in ref.rows]
    # the heading controller saturates in samples 1 to 3: the same events on the hardware as on the model
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"] == {"heading_ctl.out": 3}
    assert hw.summary()["bit_true_check"] == {"samples": 30, "agree": True, "first_divergence": None}


def test_single_truck_heading_wrap_equals_the_batch_wrap():
    from ugvhdl.sim import wrap_pi

    a = np.random.default_rng(5).uniform(-40, 40, 5000)
    batch = wrap_pi(a)
    assert np.all((batch > -np.pi) & (batch <= np.pi))
    assert [wrap_pi(np.array([v]))[0] for v in a] == batch.tolist()


def test_standing_on_the_first_waypoint_steers_like_the_float_reference():
    """double_loop starts on its first waypoint: the bearing is atan2(0, 0), which is 0 at every level, so the
    bit-true controller steers as the float one does (it steered +30° there, and the paths drifted 0.5 m apart)."""
    g = graph("double_loop")
    assert (g.mission.x[0], g.mission.y[0]) == (0, 0) == tuple(g.design.plant.initial[k] for k in ("x", "y"))
    fixed, ref = (run_mission(g, b, time_limit=2.0) for b in ("fixed", "float"))
    steer = np.array([[r["steering_rad"] for r in run.rows] for run in (fixed, ref)])
    assert steer[1, 0] == 0.0
    np.testing.assert_allclose(steer[0], steer[1], atol=0.01)  # position quantisation: 1/16 m


def _hardware_like(run, keep_state=None):
    """The SampleResults of a fixed run as a hardware backend hands them over (optionally part of the state)."""
    from ugvhdl.sim import SampleResult

    for r in run.rows:
        state = {k[6:]: (v,) for k, v in r.items() if k.startswith("state_")}
        if keep_state is not None:
            state = {k: v for k, v in state.items() if k in keep_state}
        ins = {k[3:]: (v,) for k, v in r.items() if k.startswith("in_")}
        outs = {k[4:]: (v,) for k, v in r.items() if k.startswith("out_")}
        yield SampleResult({}, ins, outs, state)


@pytest.mark.parametrize("partial", [False, True], ids=["full-state", "planner-state-only"])
def test_bit_true_check_counts_the_fixed_backends_events_and_finds_a_wrong_sample(partial):
    """The model beside the hardware: chunked on the hardware's state, or sample by sample when the hardware
    shows only the planner (a board); either way the fixed backend's events, and a flipped bit is found."""
    from ugvhdl.blocks import Events
    from ugvhdl.sim.backends import BitTrueCheck

    g, ref = graph("star"), fixed_run("star")
    keep = {f"{g.planner}.index", f"{g.planner}.arrived"} if partial else None
    check = BitTrueCheck(g, Events(), chunk=100)
    results = list(_hardware_like(ref, keep))
    for res in results:
        check.add(res)
    check.flush()
    assert dict(check.events.counts) == ref.events == {"heading_ctl.out": 20}
    assert check.report() == {"samples": ref.samples, "agree": True, "first_divergence": None}

    check = BitTrueCheck(g, Events(), chunk=100)
    results[250].outputs_raw["steering"] = (results[250].outputs_raw["steering"][0] ^ 1,)
    for res in results:
        check.add(res)
    check.flush()
    want = ref.rows[250]["out_steering"]
    assert check.divergence == {"sample": 250, "column": "out_steering", "hardware": want ^ 1, "model": want}
