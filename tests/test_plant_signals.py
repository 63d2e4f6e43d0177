"""Plant signals by name: the plant declares what it senses and what drives it; a design reads only its own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ugvhdl.errors import DesignErrors
from ugvhdl.fixed import quantize_float
from ugvhdl.ir import build_graph
from ugvhdl.plant import REFERENCE_PARAMS, TruckParams
from ugvhdl.plant.model import PLANT_MODELS, Plant, PlantSignal, RCTruckPlant, wrap_pi
from ugvhdl.sim.loop import run_mission
from ugvhdl.spec import load_design, parse_design_text

YAW = "tests/data/yaw_damper.yaml"


def test_the_rc_truck_declares_its_signals():
    assert PLANT_MODELS["rc_truck"] is RCTruckPlant
    assert RCTruckPlant.sensed_names() == ("x", "y", "heading", "velocity", "wheel_speed", "yaw_rate")
    assert RCTruckPlant.driven_names() == ("steering", "motor_voltage")
    assert [s.trace for s in RCTruckPlant.DRIVEN] == ["steering_rad", "motor_voltage_v"]


def test_sensed_values():
    p = TruckParams.from_mapping(REFERENCE_PARAMS)
    plant = RCTruckPlant(p, 0.1)
    state = plant.initial(2, {"x": 1.0, "y": 2.0, "heading": 3 * math.pi / 2, "velocity": np.array([1.0, 2.0])})
    names = RCTruckPlant.sensed_names()
    s = plant.sense(state, names)
    assert list(s) == list(names)
    assert s["heading"].tolist() == pytest.approx([-math.pi / 2] * 2)  # wrapped as a compass gives it
    assert s["wheel_speed"].tolist() == pytest.approx([1.0 / p.r, 2.0 / p.r])
    assert s["yaw_rate"].tolist() == [0.0, 0.0]  # no steering held yet
    steer = np.array([0.1, 2.0])  # the second beyond the limit: the truck turns at the limit
    after = plant.step(state, {"steering": steer, "motor_voltage": np.array([1.0, 1.0])})
    want = after.v * np.sin([0.1, p.steer_limit]) / p.wheelbase
    assert plant.sense(after, ["yaw_rate"])["yaw_rate"].tolist() == pytest.approx(want.tolist(), rel=1e-15)
    # the yaw rate is the derivative of the heading the plant integrates, at the end of a sample
    dt = 1e-4
    fine = RCTruckPlant(p, dt)
    st = fine.initial(1, {"x": 0.0, "y": 0.0, "heading": 0.0, "velocity": 3.0})
    st = fine.step(st, {"steering": np.array([0.2]), "motor_voltage": np.array([0.0])})
    nxt = fine.step(st, {"steering": np.array([0.2]), "motor_voltage": np.array([0.0])})
    rate = fine.sense(st, ["yaw_rate"])["yaw_rate"][0]
    assert (nxt.psi[0] - st.psi[0]) / dt == pytest.approx(rate, rel=1e-4)
    with pytest.raises(KeyError, match="senses no signal 'compass'"):
        plant.sense(state, ["compass"])


def test_a_design_reads_only_the_signals_it_declares():
    design = load_design(YAW)
    assert list(design.inputs) == ["velocity", "yaw_rate"]
    g = build_graph(design)
    for backend in ("float", "fixed"):
        run = run_mission(g, backend)
        assert run.samples == 30
        row = run.rows[0]
        assert "in_yaw_rate" in row and "in_velocity" in row
        assert not any(c in row for c in ("in_x", "in_y", "in_heading", "in_wheel_speed"))
    # the fixed run's gyro reading is v·sin(α)/wheelbase with the steering held over the sample before
    p = TruckParams.from_mapping(design.plant.params)
    fmt = design.inputs["yaw_rate"]
    prev = 0.0
    for r in run.rows:
        true = r["v"] * math.sin(min(max(prev, -p.steer_limit), p.steer_limit)) / p.wheelbase
        assert r["in_yaw_rate"] == quantize_float(true, fmt.format, fmt.rounding, fmt.overflow)
        prev = r["steering_rad"]
    assert any(r["in_yaw_rate"] != 0 for r in run.rows)


def test_sensors_apply_to_the_new_signals():
    text = open(YAW).read() + "sensors:\n  yaw_rate: {noise: 0.01, bias: 0.5}\n"
    design = parse_design_text(text, "yaw.yaml")
    run = run_mission(build_graph(design), "float", time_limit=0.5)
    assert run.rows[0]["in_yaw_rate"] == pytest.approx(0.5, abs=0.05)  # no steering yet: only bias and noise


class _Unicycle(Plant):
    """A second plant, only in this test: a kinematic unicycle driven by its speed and turn rate."""

    MODEL = "test_unicycle"
    SENSED = (PlantSignal("x", "m", "east"), PlantSignal("y", "m", "north"), PlantSignal("psi", "rad", "", True))
    DRIVEN = (PlantSignal("speed", "m/s", "", trace="speed_mps"), PlantSignal("turn", "rad/s", "", trace="turn_rps"))
    TRACE = ("x", "y", "psi")

    def __init__(self, dt: float) -> None:
        self.dt = dt

    @classmethod
    def param_fields(cls):
        return {}

    @classmethod
    def initial_fields(cls):
        from ugvhdl.spec.schema import Number

        return {"x": Number(default=0.0), "y": Number(default=0.0), "psi": Number(angle=True, default=0.0)}

    @classmethod
    def create(cls, params, dt):
        return cls(dt)

    def initial(self, n, pose):
        return {k: np.full(n, float(pose[k])) for k in self.TRACE}

    def sense(self, state, names):
        return {n: wrap_pi(state[n]) if n == "psi" else state[n] for n in names}

    def step(self, state, driven):
        v, w = driven["speed"], driven["turn"]
        psi = state["psi"] + w * self.dt
        return {"x": state["x"] + v * self.dt * np.cos(psi), "y": state["y"] + v * self.dt * np.sin(psi), "psi": psi}

    def trace(self, state, j=0):
        return {k: float(state[k][j]) for k in self.TRACE}

    def finite(self, state):
        return np.logical_and.reduce([np.isfinite(state[k]) for k in self.TRACE])

    def freeze(self, frozen, before, after):
        return {k: np.where(frozen, before[k], after[k]) for k in self.TRACE}


UNICYCLE = """
ugvhdl: 1
name: unicycle_homing
clock_hz: 1_000_000
sample_period: 0.1
time_limit: 60.0
plant: {model: test_unicycle, params: {}}
missions:
  square: {x: [10, 10, 0], y: [0, 10, 10]}
formats: {position: s12.4, angle: s32.16}
inputs:
  x: {format: position}
  y: {format: position}
  psi: {format: angle}
outputs:
  speed: {from: cruise, format: angle}
  turn: {from: turn_ctl, format: angle}
blocks:
  - {name: planner, type: mission_planner, inputs: {x: x, y: y}, format: position, threshold: 0.5}
  - {name: dx, type: sub, inputs: {a: planner.x_sp, b: x}}
  - {name: dy, type: sub, inputs: {a: planner.y_sp, b: y}}
  - {name: bearing, type: atan2, inputs: {y: dy, x: dx}, format: angle, iterations: 16, width: 24}
  - {name: err, type: sub, inputs: {a: bearing, b: psi}}
  - {name: wrapped, type: wrap_angle, inputs: {in: err}, format: angle}
  - {name: turn_ctl, type: p_controller, inputs: {in: wrapped}, format: angle, kp: 2.0, limit: 90 deg}
  - {name: cruise, type: constant, format: angle, value: 2.0}
"""


def test_a_second_plant_model_flies_without_touching_the_loop(monkeypatch):
    monkeypatch.setitem(PLANT_MODELS, _Unicycle.MODEL, _Unicycle)
    design = parse_design_text(UNICYCLE, "unicycle.yaml")
    assert list(design.inputs) == ["x", "y", "psi"] and list(design.outputs) == ["speed", "turn"]
    g = build_graph(design)
    runs = [run_mission(g, backend) for backend in ("float", "fixed")]
    for run in runs:
        assert run.summary()["completed"] and run.summary()["waypoints_reached"] == 3
        assert list(run.rows[0])[:5] == ["sample", "time", "x", "y", "psi"]
        assert {"speed_mps", "turn_rps", "in_psi", "out_turn"} <= set(run.rows[0])
        assert run.summary()["cross_track_m"]["max"] < 2.0
    # the rc_truck's signals are not this plant's: a located error names the ones it has
    bad = UNICYCLE.replace("  psi: {format: angle}", "  heading: {format: angle}")
    with pytest.raises(DesignErrors) as exc:
        parse_design_text(bad, "unicycle.yaml")
    assert str(exc.value.errors[0]) == (
        "unicycle.yaml:14:3: error: 'inputs' names 'heading', which the plant 'test_unicycle' does not sense; it "
        "senses 'x', 'y' and 'psi'."
    )
