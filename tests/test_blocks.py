"""Every block: its bit-true model and its Amaranth hardware agree on random inputs, sample by sample."""

from __future__ import annotations

import math

import numpy as np
import pytest
from blockkit import fixed_sequence, hardware_sequence, make_block, random_raw

from ugvhdl.blocks import Events
from ugvhdl.errors import Location
from ugvhdl.fixed import Format, quantize, to_real
from ugvhdl.spec import MissionSpec

S12_4 = Format.parse("s12.4")
S13_4 = Format.parse("s13.4")
S32_16 = Format.parse("s32.16")
S33_16 = Format.parse("s33.16")


def _agree(block, vectors, spacing=None):
    want = fixed_sequence(block, vectors)
    got = hardware_sequence(block, vectors, spacing)
    assert got == want
    return want


CASES = [
    ("sub", {}, {"a": S12_4, "b": S12_4}),
    ("add", {"format": "s8.2", "rounding": "round", "overflow": "saturate"}, {"a": S12_4, "b": S32_16}),
    ("sub", {"format": "control", "overflow": "saturate"}, {"a": S32_16, "b": S32_16}),
    ("gain", {"gain": -0.7071, "format": "s16.8", "rounding": "convergent", "overflow": "wrap"}, {"in": S32_16}),
    ("saturate", {"limit": "30 deg"}, {"in": S32_16}),
    ("wrap_angle", {"format": "angle"}, {"in": S33_16}),
    ("p_controller", {"format": "angle", "kp": 1.0, "limit": "30 deg"}, {"in": S32_16}),
    (
        "p_controller",
        {"format": "s16.12", "kp": -2.5, "limit": 1.5, "rounding": "round"},
        {"in": Format.parse("s16.12")},
    ),
    ("atan2", {"format": "angle", "iterations": 12, "width": 20}, {"y": S13_4, "x": S13_4}),
    ("atan2", {"format": "s18.15", "iterations": 16, "width": 24}, {"y": Format.parse("u8.3"), "x": S12_4}),
]


@pytest.mark.parametrize(("type_", "params", "fmts"), CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_stateless_block_hardware_equals_model(type_, params, fmts):
    rng = np.random.default_rng(7)
    block = make_block(type_, params, fmts)
    vectors = {p: random_raw(rng, f, 120) for p, f in fmts.items()}
    if type_ == "atan2" and fmts["y"].signed:  # the axes and the origin, where quadrant handling matters
        vectors["y"][:9] = [0, 1, -1, 0, 0, 1, -1, 1, -1]
        vectors["x"][:9] = [0, 0, 0, 1, -1, 1, -1, -1, 1]
    _agree(block, vectors)


def test_wrap_angle_wraps_into_half_open_interval():
    block = make_block("wrap_angle", {"format": "angle"}, {"in": S33_16})
    e = np.array([math.pi, -math.pi, 1.5 * math.pi, -1.5 * math.pi, 0.25, -0.25, 1.999 * math.pi])
    raw = quantize(e, S33_16)
    out = fixed_sequence(block, {"in": raw})["out"]
    got = to_real(np.array(out), S32_16)
    pi_q = round(math.pi * 2**16) / 2**16
    assert got[0] == pytest.approx(pi_q)  # +π stays (the interval is (-π, π])
    assert got[1] == pytest.approx(pi_q)  # -π becomes +π
    np.testing.assert_allclose(got[2:], [-0.5 * math.pi, 0.5 * math.pi, 0.25, -0.25, -0.001 * math.pi], atol=1e-4)


def test_pi_controller_hardware_equals_model_over_a_sequence():
    rng = np.random.default_rng(3)
    for integration in ("trapezoidal", "backward"):
        block = make_block(
            "pi_controller", {"format": "control", "kp": 0.15, "ki": 0.002, "integration": integration}, {"in": S32_16}
        )
        e = quantize(rng.uniform(-20, 20, 80), S32_16)
        e[40:] = quantize(rng.uniform(-30000, 30000, 40), S32_16)  # drive the accumulator into saturation
        out = _agree(block, {"in": e})
        assert len(set(out["state.acc"])) > 10


def test_pi_controller_float_matches_equation_6_2():
    block = make_block("pi_controller", {"format": "control", "kp": 0.5, "ki": 0.1}, {"in": S32_16})
    state = block.float_state(1)
    errors = [1.0, 2.0, -1.0, 0.5]
    outs = []
    for e in errors:
        o, state = block.float_step({"in": np.array([e])}, state)
        outs.append(float(o["out"][0]))
    # trapezoidal: I_k = I_{k-1} + (e_k + e_{k-1}) / 2
    integral, prev, want = 0.0, 0.0, []
    for e in errors:
        integral += (e + prev) / 2
        prev = e
        want.append(0.5 * e + 0.1 * integral)
    assert outs == pytest.approx(want)


def test_mission_planner_hardware_equals_model_and_steps_through_waypoints():
    mission = MissionSpec("square", [0, 10, 10, 0], [0, 0, 10, 10], Location("t", 1, 1))
    block = make_block("mission_planner", {"format": "position", "threshold": 1.0}, {"x": S12_4, "y": S12_4}, mission)
    # A path that visits every waypoint (some samples near, most far), then lingers at the last one.
    pts = [(5, 5), (0.2, -0.3), (4, 0), (9.5, 0.5), (10, 10.9), (3, 3), (0, 9.2), (0.5, 10.5), (0, 10), (2, 2)]
    x = quantize(np.array([p[0] for p in pts], float), S12_4)
    y = quantize(np.array([p[1] for p in pts], float), S12_4)
    out = _agree(block, {"x": x, "y": y})
    assert out["index"] == [0, 0, 1, 1, 2, 3, 3, 3, 3, 3]  # the waypoint steered to in each sample
    assert out["state.index"] == [0, 1, 1, 2, 3, 3, 3, 3, 3, 3]  # after the sample
    assert out["state.arrived"] == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1]
    assert to_real(np.array(out["x_sp"]), S12_4).tolist() == [0, 0, 10, 10, 10, 0, 0, 0, 0, 0]


def test_mission_planner_compares_squared_distance_strictly():
    mission = MissionSpec("two", [0, 5], [0, 0], Location("t", 1, 1))
    block = make_block("mission_planner", {"format": "position", "threshold": 1.0}, {"x": S12_4, "y": S12_4}, mission)
    # exactly 1 m away is not "closer than 1 m"; one LSB closer is
    x = quantize(np.array([1.0, 1.0 - 1 / 16]), S12_4)
    out = fixed_sequence(block, {"x": x, "y": np.zeros(2, dtype=np.int64)})
    assert out["state.index"] == [0, 1]


@pytest.mark.parametrize("iterations", [8, 12, 16])
def test_cordic_error_bound_holds_densely(iterations):
    block = make_block("atan2", {"format": "angle", "iterations": iterations, "width": 24}, {"y": S13_4, "x": S13_4})
    rng = np.random.default_rng(iterations)
    # dense grid near the origin (short vectors, where truncation matters) plus random vectors over the range
    g = np.arange(-40, 41)
    gx, gy = np.meshgrid(g, g)
    x = np.concatenate([gx.ravel(), random_raw(rng, S13_4, 20000)])
    y = np.concatenate([gy.ravel(), random_raw(rng, S13_4, 20000)])
    keep = (x != 0) | (y != 0)
    x, y = x[keep], y[keep]
    out, _ = block.fixed_step({"x": x, "y": y}, {}, Events())
    got = to_real(np.asarray(out["out"]), S32_16)
    want = np.arctan2(to_real(y, S13_4), to_real(x, S13_4))
    err = np.abs(np.angle(np.exp(1j * (got - want))))
    bound = block.error_bound(np.hypot(to_real(x, S13_4), to_real(y, S13_4)))
    assert np.all(err <= bound), float(np.max(err / bound))
    # ... and it is not vacuous: some input comes within a factor of 2 of it, and it is below 0.6° beyond 1 m
    assert float(np.max(err / bound)) > 0.5
    long = np.hypot(to_real(x, S13_4), to_real(y, S13_4)) > 1
    assert float(np.max(bound[long])) < math.radians(0.6)


def test_constant_hardware_equals_model_and_reports_its_quantisation():
    from amaranth.sim import Simulator

    from ugvhdl.rtl.controller import BlockHardware

    block = make_block("constant", {"value": -0.3, "format": "s8.4"}, {})
    assert block.latency == 0
    out, _ = block.fixed_step({}, block.fixed_state(3), Events())
    assert out["out"].tolist() == [-5, -5, -5]  # -0.3 * 16 = -4.8 rounds to -5
    assert block.constants["value"] == (-0.3, -0.3125, Format.parse("s8.4"))
    hw = BlockHardware(block, {})
    got = []

    async def bench(ctx):
        got.append(ctx.get(hw.outs["out"].as_value()))

    sim = Simulator(hw)
    sim.add_testbench(bench)
    sim.run()
    assert got == [-5]


@pytest.mark.parametrize("iterations", [1, 2, 3, 4, 16])
def test_atan2_of_the_zero_vector_is_zero_on_every_face(iterations):
    """A truck on its waypoint: atan2(0, 0) is 0 in float, bit-true and hardware (the CORDIC alone gave +1.74);
    the zero test sits in a different stage for short pipelines."""
    params = {"format": "angle", "iterations": iterations, "width": 24}
    block = make_block("atan2", params, {"y": S13_4, "x": S13_4})
    outs, _ = block.float_step({"x": np.array([0.0, -0.0, -0.0, 1.0]), "y": np.array([0.0, 0.0, -0.0, 0.0])}, {})
    assert outs["out"].tolist() == [0.0, 0.0, 0.0, 0.0]
    # the origin between its neighbours, so the pipeline carries the rule for one sample only
    vectors = {"x": np.array([1, 0, 0, -1, 0, 0]), "y": np.array([1, 0, 1, 0, 0, -1])}
    got = to_real(np.array(_agree(block, vectors)["out"]), S32_16)
    assert got[1] == got[4] == 0.0
    want = [math.pi / 4, math.pi / 2, math.pi, -math.pi / 2]
    np.testing.assert_allclose(got[[0, 2, 3, 5]], want, atol=block.error_bound(1 / 16) + 1e-9)
