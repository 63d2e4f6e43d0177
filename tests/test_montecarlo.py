"""Sensors, uncertain trucks and Monte Carlo campaigns: the format, the statistics, and that every backend and
every way of splitting a campaign gives the same run for the same seed."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.montecarlo import parse_vary, run_campaign, runs_csv, simulate_runs, wilson
from ugvhdl.montecarlo.table import RunTable
from ugvhdl.plant import RCTruck, TruckParams, TruckState
from ugvhdl.plant.uncertainty import parse_distribution, sample_trucks
from ugvhdl.sim import run_mission
from ugvhdl.sim.sensors import SensorBank
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.spec.sensing import SensorSpec

RC_TRUCK = Path("designs/rc_truck.yaml")
BASE = RC_TRUCK.read_text(encoding="utf-8")
SENSED = """sensors:
  x: {noise: 0.5, resolution: 0.1, rate: 1.0, dropout: 0.05}
  y: {noise: 0.5, resolution: 0.1, rate: 1.0, dropout: 0.05}
  heading: {noise: 2 deg, bias: 1 deg, dropout: 0.02}
  velocity: {noise: 0.1, dropout: 0.02}
uncertainty:
  M: ±20%
  x0: N(0, 1)
  heading0: ±5 deg

plant:"""


def _design(extra: str, file: str = "mc.yaml"):
    assert BASE.count("\nplant:") == 1
    return parse_design_text(BASE.replace("\nplant:", "\n" + extra, 1), file)


def _errors(extra: str) -> list[str]:
    with pytest.raises(DesignErrors) as e:
        _design(extra)
    return [str(x) for x in e.value.errors]


def _line(extra: str, text: str) -> int:
    """The line of ``text`` in the edited design (so the tests survive comment lines added to rc_truck.yaml)."""
    full = BASE.replace("\nplant:", "\n" + extra, 1)
    return full.splitlines().index(text) + 1


# --- the design format --------------------------------------------------------------------------------------


def test_sensors_and_uncertainty_parse():
    d = _design(SENSED)
    assert d.sensors["x"] == SensorSpec("x", 0.5, 0.0, 0.1, 10, 0.05, 1.0, d.sensors["x"].loc)
    assert d.sensors["heading"].noise == pytest.approx(math.radians(2))
    assert d.sensors["heading"].bias == pytest.approx(math.radians(1))
    assert [d.uncertainty[k].text for k in d.uncertainty] == ["±20%", "N(0, 1)", "±5 deg"]
    assert d.uncertainty["heading0"].a == pytest.approx(math.radians(5))
    assert d.to_json()["uncertainty"] == {"M": "±20%", "x0": "N(0, 1)", "heading0": "±5 deg"}
    assert "sensors" not in load_design(RC_TRUCK).to_json()  # designs without them keep their design.json


def test_sensor_mistakes_located_word_for_word():
    extra = """sensors:
  gps: {noise: 0.5}
  x: {noise: -1, rate: 3.0}
  heading: {dropout: 1.0, nosie: 1}
  y: {rate: 3.0}
uncertainty:
  M: ±120%
  R: N(0.5, 0.1)
  m: ±1%
  x0: banana
  wheelbase: U(0.2, 0.1)

plant:"""
    ln = lambda t: _line(extra, t)  # noqa: E731
    assert _errors(extra) == [
        f"mc.yaml:{ln('  gps: {noise: 0.5}')}:3: error: 'sensors' names 'gps', which is not an input; the inputs "
        "are 'x', 'y', 'heading' and 'velocity'.",
        f"mc.yaml:{ln('  x: {noise: -1, rate: 3.0}')}:14: error: 'sensors.x.noise' must be at least 0, not -1.",
        f"mc.yaml:{ln('  heading: {dropout: 1.0, nosie: 1}')}:22: error: 'sensors.heading.dropout' must be below 1, "
        "not 1.0.",
        f"mc.yaml:{ln('  heading: {dropout: 1.0, nosie: 1}')}:27: error: unknown key 'nosie' in 'sensors.heading'; "
        "did you mean 'noise'?",
        f"mc.yaml:{ln('  y: {rate: 3.0}')}:13: error: 'sensors.y.rate' must give an update every whole number of "
        "samples, but 3 Hz at a sample period of 0.1 s is one every 3.33333 samples.",
        f"mc.yaml:{ln('  M: ±120%')}:6: error: 'uncertainty.M': '±120%' for 'M' must be below ±100% (the value "
        "would reach zero).",
        f"mc.yaml:{ln('  R: N(0.5, 0.1)')}:6: error: 'uncertainty.R': 'N(0.5, 0.1)' lets truck parameter 'R' reach "
        "-0.1 (within 6 standard deviations); it must stay positive.",
        f"mc.yaml:{ln('  m: ±1%')}:3: error: 'uncertainty' names 'm', which is neither a truck parameter nor "
        "an initial-pose name; did you mean 'M'?",
        f"mc.yaml:{ln('  x0: banana')}:7: error: 'uncertainty.x0': 'banana' for 'x0' is not a distribution; write "
        "'±20%', '±0.5', 'U(a, b)' or 'N(mu, sigma)'.",
        f"mc.yaml:{ln('  wheelbase: U(0.2, 0.1)')}:14: error: 'uncertainty.wheelbase': U(a, b) for 'wheelbase' "
        "needs a <= b, not 'U(0.2, 0.1)'.",
    ]


def test_distributions():
    assert parse_distribution("M", "+-20%").bounds(2.0) == pytest.approx((1.6, 2.4))
    assert parse_distribution("x0", "±0.5").bounds(1.0) == (0.5, 1.5)
    assert parse_distribution("heading0", "N(0, 90 deg)").b == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match=re.escape("'M' is not an angle, so its values take no unit 'deg'.")):
        parse_distribution("M", "±5 deg")
    d = load_design(RC_TRUCK)
    with pytest.raises(ValueError) as e:
        parse_vary(["M", "Q=±1%", "steer_limit=U(1.0, 2.0)"], d)
    assert str(e.value) == (
        "'M' must be NAME=DISTRIBUTION, such as M=±20% or x0=N(0,1). 'Q' in 'Q=±1%' is neither a truck parameter "
        "nor an initial-pose name; the names are 'R', 'L', 'Kt', 'Kv', 'B', 'J', 'N', 'r', 'M', 'wheelbase', "
        "'steer_limit', 'x0', 'y0', 'heading0' and 'velocity0'. 'U(1.0, 2.0)' lets 'steer_limit' reach 114.592 "
        "deg; it must stay below 90 deg."
    )


# --- statistics ---------------------------------------------------------------------------------------------


def test_noise_bias_and_dropouts_have_their_statistics():
    """200 000 readings: σ within 2 % (its standard error is 0.16 %), the dropout rate within 0.004 of 0.1
    (standard error 0.0007); both would fail 10 % off."""
    specs = {
        "x": SensorSpec("x", noise=0.5, bias=0.25, dropout=0.1),
        "velocity": SensorSpec("velocity", noise=0.2),
    }
    n, samples = 10, 20_000
    bank = SensorBank(specs, seed=7, runs=range(n))
    true = {"x": np.full(n, 3.0), "y": np.zeros(n), "heading": np.zeros(n), "velocity": np.full(n, 1.0)}
    xs = np.array([bank.apply(k, true)["x"] for k in range(samples)])  # (samples, n)
    vs = np.array([bank.apply(samples + k, true)["velocity"] for k in range(samples)])
    repeat = xs[1:] == xs[:-1]  # a lost reading shows the last one again (a fresh one never equals it)
    assert abs(repeat.mean() - 0.1) < 0.004
    fresh = xs[1:][~repeat] - 3.0
    assert abs(fresh.mean() - 0.25) < 0.01
    assert abs(fresh.std() / 0.5 - 1) < 0.02
    assert abs((vs - 1.0).std() / 0.2 - 1) < 0.02
    assert not np.any(vs[1:] == vs[:-1])  # no dropouts asked for, none seen


def test_rate_and_resolution():
    specs = {"y": SensorSpec("y", noise=1.0, resolution=0.25, every=10)}
    bank = SensorBank(specs, seed=1, runs=[0, 1])
    ys = np.array([bank.apply(k, {"y": np.array([0.1 * k, -0.1 * k])})["y"] for k in range(100)])
    assert np.all(ys / 0.25 == np.round(ys / 0.25))
    for k in range(100):
        if k % 10:
            assert np.array_equal(ys[k], ys[k - 1])
        else:
            assert k == 0 or not np.array_equal(ys[k], ys[k - 1])


def test_truck_sees_the_same_readings_alone_or_in_a_batch():
    specs = {"heading": SensorSpec("heading", noise=0.3, dropout=0.2)}
    alone = SensorBank(specs, seed=3, runs=[5])
    batch = SensorBank(specs, seed=3, runs=[2, 5, 9])
    for k in range(150):  # crosses two draw blocks
        t = {"heading": np.array([3.1, 3.1, 3.1])}
        a = alone.apply(k, {"heading": t["heading"][:1]})["heading"]
        b = batch.apply(k, t)["heading"]
        assert a[0] == b[1]
        assert -math.pi < b.min() and b.max() <= math.pi  # wrapped


def test_wilson_interval():
    assert wilson(0, 10)[0] == 0.0
    lo, hi = wilson(95, 100)
    assert lo == pytest.approx(0.8882, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)


# --- per-truck plant parameters -----------------------------------------------------------------------------


def test_batch_of_different_trucks_drives_each_as_alone():
    p = load_design(RC_TRUCK).plant.params
    ps = [TruckParams.from_mapping({**p, "M": m, "wheelbase": wb}) for m, wb in ((1.0, 0.3), (1.5, 0.4), (1.2, 0.33))]
    batch = RCTruck(ps, 0.1)
    alone = [RCTruck(q, 0.1) for q in ps]
    rng = np.random.default_rng(0)
    sb = TruckState.initial(3, x=[0.0, 1.0, 2.0])
    sa = [TruckState.initial(1, x=x) for x in (0.0, 1.0, 2.0)]
    for _ in range(200):
        v, a = rng.uniform(-2, 8, 3), rng.uniform(-0.8, 0.8, 3)
        sb = batch.step(sb, v, a)
        sa = [t.step(s, v[j], a[j]) for j, (t, s) in enumerate(zip(alone, sa, strict=True))]
    for j in range(3):
        assert sb.row(j) == sa[j].row(0)  # bit for bit
    assert sb.x[0] != sb.x[1]


def test_trucks_depend_on_seed_and_run_only():
    d = load_design(RC_TRUCK)
    vary = parse_vary(["M=±20%", "x0=N(0,1)"], d)
    all8 = sample_trucks(d.plant.params, d.plant.initial, vary, 4, range(8))
    some = sample_trucks(d.plant.params, d.plant.initial, vary, 4, [6, 2])
    assert some.drawn["M"].tolist() == [all8.drawn["M"][6], all8.drawn["M"][2]]
    assert some.initial["x"].tolist() == [all8.initial["x"][6], all8.initial["x"][2]]
    assert all8.params[3].M == all8.drawn["M"][3] and 0.96 <= all8.params[3].M <= 1.44


# --- campaigns ----------------------------------------------------------------------------------------------


def test_fixed_and_verilator_give_identical_rows():
    """8 runs of 25 s with noisy, dropping sensors and uncertain trucks: every row equal on fixed, on the
    Verilator batch and on one Verilator closed loop per truck."""
    g = build_graph(_design(SENSED), "star")
    vary = g.design.uncertainty
    fixed = simulate_runs(g, "fixed", 11, range(8), vary, time_limit=25.0)
    veri = simulate_runs(g, "verilator", 11, range(8), vary, time_limit=25.0)  # a batch inside the harness
    single = simulate_runs(g, "verilator", 11, range(8), vary, time_limit=25.0, one_by_one=True)
    a, b, c = (runs_csv(r.rows, list(vary)) for r in (fixed, veri, single))
    assert len(a.splitlines()) == 9
    for ra, rb, rc in zip(a.splitlines(), b.splitlines(), c.splitlines(), strict=True):
        assert ra == rb == rc
    assert len({r.max_xtrack_m for r in fixed.rows}) == 8  # the runs differ from each other
    assert sum(r.waypoints_reached for r in fixed.rows) > 0
    flt = simulate_runs(g, "float", 11, range(8), vary, time_limit=25.0)
    assert runs_csv(flt.rows, list(vary)) != a  # the float reference is not bit-true


def test_split_campaign_gives_the_same_rows(monkeypatch):
    import ugvhdl.montecarlo.campaign as campaign

    g = build_graph(_design(SENSED), "double_loop")
    vary = g.design.uncertainty
    whole = run_campaign(g, "fixed", 6, 2, vary, time_limit=12.0)
    monkeypatch.setattr(campaign, "BATCH", 4)  # batches of runs 0-3 and 4-5
    batched = run_campaign(g, "fixed", 6, 2, vary, time_limit=12.0)
    assert runs_csv(batched.rows, list(vary)) == runs_csv(whole.rows, list(vary))
    part = simulate_runs(g, "fixed", 2, [4, 1], vary, time_limit=12.0)
    rows = {r.run: r for r in whole.rows}
    assert [r.run for r in whole.rows] == list(range(6))
    assert runs_csv(part.rows, list(vary)) == runs_csv([rows[4], rows[1]], list(vary))


def test_no_sensors_no_change():
    """Without 'sensors:' and 'uncertainty:' a batch truck follows exactly the design's single truck."""
    g = build_graph(load_design(RC_TRUCK), "star")
    one = run_mission(g, "fixed", time_limit=20.0)
    d = g.design
    trucks = sample_trucks(d.plant.params, d.plant.initial, {}, 0, range(3))
    seen = []
    run_mission(g, "fixed", trucks=trucks, time_limit=20.0, record=False, monitor=lambda k, s, *_: seen.append(s.x))
    assert [r["x"] for r in one.rows] == [float(x[2]) for x in seen]


def test_one_diverging_truck_stops_alone():
    """Truck 1 of the batch has 1e-4 kg (its speed loop runs out of float64 at 8.1 s, as a single truck does
    in test_plant): it stops there, not completed and diverged, while trucks 0 and 2 fly on to the end."""
    from ugvhdl.montecarlo.campaign import Metrics

    g = build_graph(load_design(RC_TRUCK), "star")
    d = g.design
    trucks = sample_trucks(d.plant.params, d.plant.initial, {}, 0, range(3))
    trucks.params[1] = TruckParams.from_mapping({**d.plant.params, "M": 1.0e-4})
    metrics = Metrics(g, trucks)
    seen = []

    def monitor(k, state, *rest):
        seen.append(state.x.copy())
        metrics(k, state, *rest)

    run = run_mission(g, "float", trucks=trucks, time_limit=200.0, record=False, monitor=monitor)
    metrics.finish(run)
    assert np.isnan(run.diverged[0]) and run.diverged[1] == 8.1 and np.isnan(run.diverged[2])
    assert run.arrived.tolist() == [True, False, True] and run.samples > 1000
    s = run.summary()
    assert (s["diverged_at_s"], s["batch_diverged"], s["batch_completed"], s["completed"]) == (None, 1, 2, True)
    alone = run_mission(g, "float", time_limit=200.0)
    assert [r["x"] for r in alone.rows] == [float(x[0]) for x in seen][: len(alone.rows)]  # truck 0 as alone
    assert all(np.isfinite(x).all() for x in seen) and len({float(x[1]) for x in seen[81:]}) == 1  # frozen
    rows = metrics.rows(range(3), trucks.drawn)
    assert [(r.completed, r.diverged, r.samples) for r in rows] == [
        (True, False, alone.samples),
        (False, True, 81),
        (True, False, alone.samples),
    ]
    csv_rows = list(csv.DictReader(io.StringIO(runs_csv(rows, []))))
    assert [(r["completed"], r["diverged"]) for r in csv_rows] == [("1", "0"), ("0", "1"), ("1", "0")]


def test_montecarlo_command(tmp_path):
    design = tmp_path / "mc.yaml"
    design.write_text(BASE.replace("\nplant:", "\n" + SENSED, 1))
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        ["montecarlo", str(design), "-m", "star", "--runs", "5", "--seed", "1", "--time-limit", "10",
         "--vary", "M=U(1.0, 1.4)", "-o", str(out)],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "montecarlo star [fixed]: 0/5 runs completed, success rate 0.000 (95 % interval 0.000-0.434)" in r.output
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [row["run"] for row in rows] == ["0", "1", "2", "3", "4"]
    assert all(1.0 <= float(row["M"]) <= 1.4 for row in rows)
    assert list(rows[0])[:4] == ["run", "M", "x0", "heading0"]
    s = json.loads((out / "summary.json").read_text())
    assert (s["runs"], s["completed"], s["success_rate"], s["vary"]["M"]) == (5, 0, 0.0, "U(1.0, 1.4)")
    assert set(s["percentiles"]["max_xtrack_m"]) == {"p50", "p90", "p95", "p99", "max"}
    assert sorted(p.name for p in out.glob("*.png")) == [
        "histograms.png",
        "paths.png",
        "success_vs_M.png",
        "success_vs_heading0.png",
        "success_vs_x0.png",
    ]


def test_montecarlo_a_diverging_run_ends_alone(tmp_path):
    """Seed 5 draws 0.025 kg for run 5: its float loop leaves float64 at sample 224, the 11 others fly on."""
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        ["montecarlo", str(RC_TRUCK), "-b", "float", "--runs", "12", "--seed", "5", "--time-limit", "30",
         "--vary", "M=U(0.0001, 1.2)", "--no-plots", "-o", str(out)],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [(row["run"], row["completed"], row["samples"]) for row in rows if row["diverged"] == "1"] == [
        ("5", "0", "224")
    ]
    assert all(row["samples"] == "300" for row in rows if row["run"] != "5")
    assert json.loads((out / "summary.json").read_text())["diverged"] == 1


def test_montecarlo_bad_vary_is_a_usage_error(tmp_path):
    r = CliRunner().invoke(cli, ["montecarlo", str(RC_TRUCK), "--vary", "M=±200%", "-o", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "Invalid value for --vary: '±200%' for 'M' must be below ±100% (the value would reach zero)." in r.output
    assert not (tmp_path / "o").exists()


def test_workers_give_the_same_rows():
    g = build_graph(_design(SENSED), "star")
    vary = g.design.uncertainty
    serial = run_campaign(g, "fixed", 5, 9, vary, time_limit=8.0)
    pooled = run_campaign(g, "fixed", 5, 9, vary, time_limit=8.0, workers=2)
    assert pooled.pool == "2 local worker processes"
    assert runs_csv(pooled.rows, list(vary)) == runs_csv(serial.rows, list(vary))


def test_ctrl_c_keeps_the_finished_runs():
    g = build_graph(_design(SENSED), "star")
    seen = []

    def on_run(row):
        seen.append(row.run)
        if len(seen) == 3:
            raise KeyboardInterrupt

    res = simulate_runs(
        g, "verilator", 0, range(6), g.design.uncertainty, time_limit=3.0, on_run=on_run, one_by_one=True
    )
    assert res.interrupted and [r.run for r in res.rows] == [0, 1, 2]


def test_montecarlo_command_interrupted(tmp_path, monkeypatch):
    import ugvhdl.montecarlo as mc

    g = build_graph(_design(SENSED), "star")
    part = simulate_runs(g, "fixed", 0, [0, 1], g.design.uncertainty, time_limit=2.0)
    design = tmp_path / "mc.yaml"
    design.write_text(BASE.replace("\nplant:", "\n" + SENSED, 1))

    def interrupted(*a, **k):
        return mc.CampaignResult(RunTable.of(part.rows, 10), 10, 1.0, 40, True, "this process")

    monkeypatch.setattr(mc, "run_campaign", interrupted)
    r = CliRunner().invoke(cli, ["montecarlo", str(design), "--runs", "10", "-o", str(tmp_path / "o"), "--no-plots"])
    assert r.exit_code == 130
    assert "montecarlo: interrupted; 2 of 10 runs written." in r.output
    assert len((tmp_path / "o" / "runs.csv").read_text().splitlines()) == 3
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["interrupted"] is True

    def at_once(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(mc, "run_campaign", at_once)
    r = CliRunner().invoke(cli, ["montecarlo", str(design), "-o", str(tmp_path / "p")])
    assert r.exit_code == 130
    assert "montecarlo: interrupted before any run finished; nothing written." in r.output
    assert not (tmp_path / "p").exists()


def test_field_example_is_the_thesis_design_plus_sensors():
    """examples/rc_truck_field.yaml (the README's campaign) must not drift from the thesis design."""
    lines = Path("examples/rc_truck_field.yaml").read_text(encoding="utf-8").splitlines()
    start = lines.index(
        "# Sensors and uncertainty for Monte Carlo campaigns (`ugvhdl montecarlo`); see docs/design-format.md."
    )
    end = lines.index("plant:")
    assert lines[1:start] + lines[end:] == BASE.splitlines()
    d = load_design("examples/rc_truck_field.yaml")
    assert set(d.sensors) == {"x", "y", "heading", "velocity"} and d.sensors["x"].every == 10


def test_unknown_top_level_key_still_lists_the_keys():
    assert _errors("zzz: 1\n\nplant:") == [
        f"mc.yaml:{_line('zzz: 1' + chr(10) + chr(10) + 'plant:', 'zzz: 1')}:1: error: unknown top-level key 'zzz'; "
        "the keys are 'ugvhdl', 'name', 'description', 'clock_hz', 'sample_period', 'time_limit', 'architecture', "
        "'max_waypoints', 'plant', 'missions', 'formats', 'inputs', 'outputs', 'blocks', 'sensors', 'uncertainty', "
        "'vehicle' and 'assert'."
    ]


def test_dask_scheduler_gives_the_same_rows():
    from distributed import LocalCluster

    g = build_graph(_design(SENSED), "star")
    vary = g.design.uncertainty
    serial = run_campaign(g, "fixed", 4, 5, vary, time_limit=5.0)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        pooled = run_campaign(g, "fixed", 4, 5, vary, time_limit=5.0, scheduler=cluster.scheduler_address)
    assert pooled.pool.startswith("Dask scheduler ")
    assert runs_csv(pooled.rows, list(vary)) == runs_csv(serial.rows, list(vary))


# --- validity flags -----------------------------------------------------------------------------------------

VALID = """sensors:
  x: {noise: 0.3, rate: 2.0, dropout: 0.1}
  velocity: {noise: 0.05, dropout: 0.2}
uncertainty:
  M: ±20%

plant:"""


def _valid_design():
    """rc_truck reading velocity_valid and x_valid: the speed loop takes the set point as the speed (no error)
    in a sample whose velocity reading was lost, through a switch."""
    text = BASE.replace("\nplant:", "\n" + VALID, 1)
    text = text.replace(
        "  velocity: {format: control}\n",
        "  velocity: {format: control}\n  velocity_valid: {format: u1.0}\n  x_valid: {format: u1.0}\n",
    )
    text = text.replace(
        "    inputs: {a: speed_setpoint, b: velocity}\n",
        "    inputs: {a: speed_setpoint, b: seen_velocity}\n",
    )
    text = text.replace(
        "  - name: speed_error\n",
        "  - name: seen_velocity\n    type: switch\n"
        "    inputs: {cond: velocity_valid, a: velocity, b: speed_setpoint}\n  - name: speed_error\n",
    )
    return parse_design_text(text, "valid.yaml")


def test_validity_flags_have_their_statistics():
    """The flag of x (2 Hz at 10 Hz sampling, 10 % dropouts) is 1 in 90 % of the update samples and 0 between
    them; that of velocity (every sample, 20 % dropouts) 1 in 80 % (200 000 flags: standard error 0.0009)."""
    d = _valid_design()
    assert list(d.inputs) == ["x", "y", "heading", "velocity", "x_valid", "velocity_valid"]
    n, samples = 20, 10_000
    bank = SensorBank(d.sensors, seed=3, runs=range(n))
    true = {"x": np.full(n, 3.0), "y": np.zeros(n), "heading": np.zeros(n), "velocity": np.full(n, 1.0)}
    fx, fv, xs = [], [], []
    for k in range(samples):
        xs.append(bank.apply(k, true)["x"])
        fx.append(bank.fresh["x"].copy())
        fv.append(bank.fresh["velocity"].copy())
    fx, fv, xs = np.array(fx), np.array(fv), np.array(xs)
    assert fx[0].all() and fv[0].all()  # the first reading is never lost
    assert not fx[np.arange(samples) % 5 != 0].any()  # between updates: not fresh
    assert abs(fx[5::5].mean() - 0.9) < 0.006
    assert abs(fv[1:].mean() - 0.8) < 0.004
    # a fresh reading is a new value, a stale one the last again
    assert np.array_equal(~fx[1:], xs[1:] == xs[:-1])


def test_validity_flags_reach_the_controller_identically():
    """A small campaign of the design that reads velocity_valid through a switch: fixed and the Verilator batch
    give the same rows, and the controller sees both values of the flags."""
    d = _valid_design()
    g = build_graph(d, "star")
    vary = g.design.uncertainty
    fixed = simulate_runs(g, "fixed", 5, range(4), vary, time_limit=8.0)
    veri = simulate_runs(g, "verilator", 5, range(4), vary, time_limit=8.0)
    a, b = (runs_csv(r.rows, list(vary)) for r in (fixed, veri))
    assert a == b
    run = run_mission(g, "fixed", time_limit=3.0)
    flags = [r["in_velocity_valid"] for r in run.rows]
    assert set(flags) == {0, 1}
    xflags = [r["in_x_valid"] for r in run.rows]
    assert xflags[:6] == [1, 0, 0, 0, 0, xflags[5]]


def test_validity_flag_spelling_is_checked():
    """A sensor of the flag itself is refused (the flag follows its signal's sensor); a flag of a signal the plant
    does not sense is an unknown input."""
    (msg,) = _errors("sensors:\n  x_valid: {dropout: 0.1}\nplant:")
    assert "the validity flag of 'x'" in msg
    text = BASE.replace(
        "  velocity: {format: control}\n", "  velocity: {format: control}\n  speed_valid: {format: u1.0}\n"
    )
    with pytest.raises(DesignErrors) as e:
        parse_design_text(text, "bad.yaml")
    assert any(
        "'inputs' names 'speed_valid'" in str(x) and "validity flags (such as 'x_valid')" in str(x)
        for x in e.value.errors
    )


def test_verilator_threads_and_architectures_give_the_rows_of_fixed():
    """--workers 2 on verilator (two threads, two batches) and the parallel CORDIC give fixed's rows."""
    d = _design(SENSED)
    vary = d.uncertainty
    want = runs_csv(run_campaign(build_graph(d, "star"), "fixed", 4, 3, vary, time_limit=5.0).rows, list(vary))
    for arch in (None, "parallel"):
        g = build_graph(d, "star", architecture=arch)
        res = run_campaign(g, "verilator", 4, 3, vary, time_limit=5.0, workers=2, architecture=arch)
        assert res.pool == "2 threads of this process"
        assert runs_csv(res.rows, list(vary)) == want


def _planted_fault(monkeypatch, truck: int, sample: int) -> list[int]:
    """Flip the low bit of the Verilator batch's steering for one truck in one sample (a fault planted in the
    hardware's result, as a wrong register would give); returns [the value it had] once it happened."""
    from ugvhdl.sim.verilated_batch import VerilatorBatchBackend

    compute = VerilatorBatchBackend.compute
    seen: list[int] = []

    def faulty(self, inputs):
        res = compute(self, inputs)
        self._planted = getattr(self, "_planted", -1) + 1
        if self._planted == sample and self.n > truck:
            seen.append(int(res.outputs_raw["steering"][truck]))
            res.outputs_raw["steering"][truck] ^= 1
        return res

    monkeypatch.setattr(VerilatorBatchBackend, "compute", faulty)
    return seen


def test_montecarlo_on_verilator_stops_where_the_hardware_disagrees_with_the_model(tmp_path, monkeypatch):
    """A campaign on verilator runs the bit-true model beside the hardware on every sample of every run: a bit
    flipped in run 2's steering at sample 7 stops it with the run, the sample and the column (exit 4), and
    what it writes are the runs that finished before, with the check in summary.json."""
    seen = _planted_fault(monkeypatch, truck=2, sample=7)
    out = tmp_path / "o"
    r = CliRunner().invoke(
        cli,
        ["montecarlo", str(RC_TRUCK), "-b", "verilator", "--runs", "4", "--seed", "1", "--vary", "M=±20%",
         "--time-limit", "2", "--no-plots", "-o", str(out)],
    )  # fmt: skip
    assert r.exit_code == 4, r.output
    (hw,) = seen
    assert r.stderr == (
        f"error: the verilator hardware and the bit-true model disagree in run 2 from sample 7 on: out_steering is "
        f"{hw ^ 1} in the hardware and {hw} in the model; the campaign stopped there with 0 of 4 runs written; this "
        "is a bug in ugvhdl (summary.json records it).\n"
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["bit_true_check"] == {
        "truck_samples": 4 * 8,  # samples 0-7 of the four runs
        "agree": False,
        "first_divergence": {"run": 2, "sample": 7, "column": "out_steering", "hardware": hw ^ 1, "model": hw},
    }
    assert (out / "runs.csv").read_text().count("\n") == 1  # no run had finished before sample 7


def test_montecarlo_threads_stop_at_a_disagreement_too(tmp_path, monkeypatch):
    """Two threads (runs 0 and 2 in one batch, 1 and 3 in the other), the fault in the second truck of each:
    the campaign stops at run 2's or run 3's sample 7, whichever thread finds it first, and says which."""
    seen = _planted_fault(monkeypatch, truck=1, sample=7)
    r = CliRunner().invoke(
        cli,
        ["montecarlo", str(RC_TRUCK), "-b", "verilator", "--runs", "4", "--seed", "1", "--vary", "M=±20%",
         "--time-limit", "2", "--workers", "2", "--no-plots", "-o", str(tmp_path / "o")],
    )  # fmt: skip
    assert r.exit_code == 4, r.output
    m = re.fullmatch(
        r"error: the verilator hardware and the bit-true model disagree in run ([23]) from sample 7 on: out_steering "
        r"is (-?\d+) in the hardware and (-?\d+) in the model; the campaign stopped there with 0 of 4 runs "
        r"written; this is a bug in ugvhdl \(summary.json records it\).\n",
        r.stderr,
    )
    assert m is not None, r.stderr
    assert int(m.group(2)) == int(m.group(3)) ^ 1 and int(m.group(3)) in seen


def test_montecarlo_on_verilator_checks_every_sample_of_every_run(tmp_path):
    out = tmp_path / "o"
    r = CliRunner().invoke(
        cli,
        ["montecarlo", str(RC_TRUCK), "-b", "verilator", "--runs", "3", "--seed", "1", "--time-limit", "2",
         "--no-plots", "-o", str(out)],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["bit_true_check"] == {"truck_samples": 3 * 20, "agree": True, "first_divergence": None}
    assert "bit_true_check" not in json.loads(
        (tmp_path / "f" / "summary.json").read_text()
        if CliRunner().invoke(cli, ["montecarlo", str(RC_TRUCK), "--runs", "3", "--time-limit", "2", "--no-plots",
                                    "-o", str(tmp_path / "f")]).exit_code == 0
        else "{}"
    )  # fmt: skip


HUGE = """sensors:
  heading: {noise: 1.0e+308}
  x: {bias: -1.0e+308, resolution: 300}

plant:"""


def test_a_sensor_error_larger_than_its_inputs_format_is_refused_at_its_value():
    """noise 1e308 passed check, then simulate failed with 'Cannot quantise nan' and montecarlo printed Usage."""
    ln = _line(HUGE, "  heading: {noise: 1.0e+308}"), _line(HUGE, "  x: {bias: -1.0e+308, resolution: 300}")
    assert _errors(HUGE) == [
        f"mc.yaml:{ln[0]}:20: error: 'sensors.heading.noise' must be at most 65536 rad, the full range of the "
        "input's format 'angle' (s32.16) (a reading off by more cannot fit it), not 1e+308 rad.",
        f"mc.yaml:{ln[1]}:13: error: 'sensors.x.bias' must be within ±255.938, the full range of the input's format "
        "'position' (s12.4) (a reading off by more cannot fit it), not -1e+308.",
        f"mc.yaml:{ln[1]}:36: error: 'sensors.x.resolution' must be at most 255.938, the full range of the input's "
        "format 'position' (s12.4) (a reading off by more cannot fit it), not 300.",
    ]
    # at the bound itself: a reading can still be far off, but it is a number the gateway saturates
    _design("sensors:\n  x: {noise: 255.9375, bias: -255.9375, resolution: 255.9375}\n\nplant:")


@pytest.mark.parametrize("command", ["simulate", "montecarlo", "check"])
def test_a_sensor_error_of_1e308_stops_every_command_at_its_line(tmp_path, command):
    design = tmp_path / "mc.yaml"
    design.write_text(BASE.replace("\nplant:", "\n" + HUGE, 1))
    args = [command, str(design)] + ([] if command == "check" else ["-b", "fixed", "-o", str(tmp_path / "o")])
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 1, r.output
    assert "Usage:" not in r.output and (r.exception is None or isinstance(r.exception, SystemExit))
    assert r.stderr.splitlines()[0].startswith(f"{design}:{_line(HUGE, '  heading: {noise: 1.0e+308}')}:20: error:")
    assert r.stderr.splitlines()[-1] == "3 errors found."
    assert not (tmp_path / "o").exists()


def test_a_reading_out_of_float64_ends_its_run_as_diverged_not_with_a_traceback():
    """A library user can still hand the loop a sensor the checker refuses: a reading that is no finite number
    (noise 1e308 draws inf once |z| > 1.8, the wrapped heading NaN) ends that truck's run as diverged in that
    sample, and the others fly on."""
    import dataclasses

    huge = {"heading": SensorSpec("heading", noise=1e308)}
    g = build_graph(dataclasses.replace(load_design(RC_TRUCK), sensors=huge), "star")

    def first_lost(run: int) -> int | None:
        bank = SensorBank(huge, 2, [run])
        with np.errstate(over="ignore", invalid="ignore"):
            lost = [not np.isfinite(bank.apply(k, {"heading": np.zeros(1)})["heading"][0]) for k in range(10)]
        return lost.index(True) if any(lost) else None

    want = [first_lost(r) for r in range(8)]
    assert want[0] is not None and None in want  # some runs lose a reading within the 10 samples, some do not
    run = run_mission(g, "fixed", time_limit=1.0, seed=2)
    assert (run.diverged_s, run.samples, run.summary()["completed"]) == (round(want[0] * 0.1, 9), want[0], False)
    rows = simulate_runs(g, "fixed", 2, range(8), {}, time_limit=1.0).rows
    assert [(r.diverged, r.samples) for r in rows] == [(k is not None, 10 if k is None else k + 1) for k in want]


_PEAK_RSS = """
import resource, sys
from ugvhdl.cli import cli
try:
    cli(["montecarlo", "designs/rc_truck.yaml", "--runs", sys.argv[1], "--time-limit", "0.1", "--no-plots",
         "-o", sys.argv[2]], standalone_mode=False)
finally:
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _peak_rss_mb(runs: int, out: Path) -> float:
    """The peak resident memory (MB) of ``montecarlo --runs RUNS`` of one-sample runs, in a process of its own."""
    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": str(root)}
    r = subprocess.run(
        [sys.executable, "-c", _PEAK_RSS, str(runs), str(out)], cwd=root, env=env, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    return int(r.stdout.split()[-1]) / 1024  # ru_maxrss is in kB on Linux


@pytest.mark.slow(minutes=1)  # measured: 10 s of CPU for both runs
def test_montecarlo_memory_stays_flat_for_any_run_count(tmp_path):
    """The rows stream to disk and the summary is read back a column at a time: the peak memory grows by less
    than 50 MB per 10^6 runs from 10^4 to 3 * 10^5 runs (each run took 0.7 kB more: 930 MB after 482 000 runs;
    now, with the columns read back, 10^6 runs measured 22 MB above 10^4 and 2 * 10^5 runs 4 MB), and every row
    is written. The bound per run is the one 10^6 runs were held to with 50 MB (10 s of CPU here, not 26)."""
    runs = 300_000
    small = _peak_rss_mb(10_000, tmp_path / "small")
    large = _peak_rss_mb(runs, tmp_path / "large")
    assert abs(large - small) < 50 * (runs - 10_000) / 1e6, (small, large)
    with (tmp_path / "large" / "runs.csv").open() as f:
        assert sum(1 for _ in f) == runs + 1
    assert json.loads((tmp_path / "large" / "summary.json").read_text())["runs"] == runs


def test_run_table_keeps_each_run_once_in_run_order_and_leaves_no_file(tmp_path):
    """Rows come back in any order (threads deal runs round-robin) and a batch's may come twice (Ctrl-C while
    they were reported): the table stores each run once at its place, in a file without a name."""
    g = build_graph(_design(SENSED), "star")
    vary = g.design.uncertainty
    rows = simulate_runs(g, "fixed", 4, range(6), vary, time_limit=2.0).rows
    table = RunTable(7, list(vary), tmp_path)
    table.add([rows[5], rows[1], rows[3]])
    table.add([rows[0], rows[1], rows[4], rows[2]])
    assert list(tmp_path.iterdir()) == []
    assert len(table) == 6
    assert runs_csv(table.rows(), list(vary)) == runs_csv(rows, list(vary))
    assert table.column("drawn_M").tolist() == [r.drawn["M"] for r in rows]
    assert [r.path.tolist() for r in table.rows()] == [r.path.tolist() for r in rows]
    table.close()
