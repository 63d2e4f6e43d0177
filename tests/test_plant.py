"""The RC truck (thesis eqs. 4.1–4.8): exact ZOH step against hand-derived solutions and against RK4."""

from __future__ import annotations

import hashlib
import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.plant import (
    PARAM_RANGE,
    REFERENCE_PARAMS,
    RCTruck,
    TruckModelError,
    TruckParams,
    TruckParamsError,
    TruckState,
    expm,
)
from ugvhdl.plant import truck as truck_module
from ugvhdl.plant.linalg import expm_minus_identity, squarings
from ugvhdl.plant.truck import _SINC_SERIES_BELOW, _accuracy_problem, _sinc, _stiff_safe, _system_matrix
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design, parse_design_text

DT = 0.1
FIELDS = ("i", "omega", "v", "x", "y", "psi", "dist")
# The default test parameters (the values the reference design uses, REFERENCE_PARAMS).
DEFAULTS = dict(
    R=0.5, L=0.001, Kt=1.5, Kv=2.0, B=3.0, J=0.05, N=1.0, r=0.05, M=1.2, wheelbase=0.33,
    steer_limit=0.5235987755982988,
)  # fmt: skip


@pytest.fixture(scope="module")
def params() -> TruckParams:
    return TruckParams.from_mapping(DEFAULTS)


@pytest.fixture(scope="module")
def truck(params: TruckParams) -> RCTruck:
    return RCTruck(params, DT)


def run(truck: RCTruck, state: TruckState, v_in, steer, samples: int) -> TruckState:
    for _ in range(samples):
        state = truck.step(state, v_in, steer)
    return state


def assert_states_close(a: TruckState, b: TruckState, rtol: float, atol: float) -> None:
    for f in FIELDS:
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=rtol, atol=atol, err_msg=f)


def motor_from_rest(p: TruckParams, volts: float, t: float, v0: float = 0.0) -> dict[str, float]:
    """Closed-form solution of eqs. 4.3/4.4 from i = ω = 0, and of v and D = ∫v by integrating it twice.

    i(t) = i_ss + a1·e^(λ1 t) + a2·e^(λ2 t) with λ the roots of the motor's characteristic polynomial,
    a1 + a2 = −i_ss (i(0) = 0) and λ1 a1 + λ2 a2 = V/L (di/dt(0) = V/L because ω(0) = 0).
    """
    tr = -p.R / p.L - p.B / p.J
    det = (p.R / p.L) * (p.B / p.J) + p.Kt / (p.J * p.Kv * p.L)
    disc = tr * tr / 4 - det
    assert disc > 0  # the default motor is overdamped: two real poles
    l1, l2 = tr / 2 + math.sqrt(disc), tr / 2 - math.sqrt(disc)
    i_ss = volts / (p.R + p.Kt / (p.B * p.Kv))
    w_ss = p.Kt * i_ss / p.B
    a1 = (volts / p.L + l2 * i_ss) / (l1 - l2)
    a2 = -i_ss - a1
    b1 = l2 * w_ss / (l1 - l2)  # ω(0) = 0 and dω/dt(0) = 0
    b2 = -w_ss - b1
    g = p.Kt / (p.N * p.r * p.M)
    e1, e2 = math.exp(l1 * t), math.exp(l2 * t)
    i = i_ss + a1 * e1 + a2 * e2
    w = w_ss + b1 * e1 + b2 * e2
    v = v0 + g * (i_ss * t + a1 * (e1 - 1) / l1 + a2 * (e2 - 1) / l2)
    d = v0 * t + g * (i_ss * t * t / 2 + a1 * ((e1 - 1) / l1 - t) / l1 + a2 * ((e2 - 1) / l2 - t) / l2)
    return {"i": i, "omega": w, "v": v, "dist": d}


# --- matrix exponential ---------------------------------------------------------------------------------


def taylor_expm(a: np.ndarray, squarings: int = 0, terms: int = 60) -> np.ndarray:
    """exp(a) by its power series (of a / 2**squarings, squared back): an independent reference."""
    a = np.asarray(a, dtype=float) / 2.0**squarings
    term = np.eye(len(a))
    total = term.copy()
    for k in range(1, terms):
        term = term @ a / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


@pytest.mark.parametrize("seed", range(6))
def test_expm_matches_taylor_series(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(5, 5)) * (0.2 + seed * 0.6)  # 1-norms from ~1 up to ~20 (scaling kicks in above 5.4)
    squarings = max(0, math.ceil(math.log2(np.abs(a).sum(axis=0).max())))  # keep the series well inside 1
    np.testing.assert_allclose(expm(a), taylor_expm(a, squarings), rtol=1e-12, atol=1e-12)


def test_expm_known_closed_forms() -> None:
    theta = 40.0  # rotation generator: exp = [[cos, −sin], [sin, cos]]; norm 40 needs three squarings
    rot = expm(np.array([[0.0, -theta], [theta, 0.0]]))
    np.testing.assert_allclose(
        rot, [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]], atol=1e-12
    )
    nil = 30.0 * np.eye(4, k=1)  # nilpotent: the series stops after N³/6
    np.testing.assert_allclose(expm(nil), np.eye(4) + nil + nil @ nil / 2 + nil @ nil @ nil / 6, rtol=1e-13)
    lam = np.array([-500.0, -100.0, -3.0, 0.5])  # stiff, like the motor; known eigenvectors
    vecs = np.array([[1.0, 0.2, 0.0, 0.1], [0.0, 1.0, 0.3, 0.0], [0.1, 0.0, 1.0, 0.2], [0.0, 0.1, 0.0, 1.0]])
    a = vecs @ np.diag(lam) @ np.linalg.inv(vecs)
    np.testing.assert_allclose(expm(a), vecs @ np.diag(np.exp(lam)) @ np.linalg.inv(vecs), atol=1e-12)
    np.testing.assert_allclose(expm(np.zeros((3, 3))), np.eye(3), rtol=0, atol=1e-15)
    b = np.random.default_rng(3).normal(size=(4, 4)) * 2.0  # exp(B)·exp(−B) = I
    np.testing.assert_allclose(expm(b) @ expm(-b), np.eye(4), atol=1e-12)


def test_expm_of_the_truck_matches_scaled_taylor(params: TruckParams) -> None:
    a = _system_matrix(params) * DT  # 1-norm ≈ 1000·0.1: stiff, needs real scaling
    np.testing.assert_allclose(expm(a), taylor_expm(a, squarings=12), rtol=1e-11, atol=1e-13)


def test_expm_rejects_bad_matrices() -> None:
    with pytest.raises(ValueError, match="square"):
        expm(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        expm(np.array([[np.nan]]))


# --- hand-computed cases ----------------------------------------------------------------------------------


def test_straight_line_at_constant_voltage(truck: RCTruck, params: TruckParams) -> None:
    psi0 = 0.7
    state = TruckState.initial(1, x=1.0, y=-2.0, psi=psi0)
    for k in range(1, 31):
        state = truck.step(state, 2.5, 0.0)
        ref = motor_from_rest(params, 2.5, k * DT)
        for f in ("i", "omega", "v", "dist"):
            assert getattr(state, f)[0] == pytest.approx(ref[f], rel=1e-11, abs=1e-12), (f, k)
        assert state.psi[0] == psi0  # α = 0: the heading never changes
        assert state.x[0] == pytest.approx(1.0 + ref["dist"] * math.cos(psi0), rel=1e-12)
        assert state.y[0] == pytest.approx(-2.0 + ref["dist"] * math.sin(psi0), rel=1e-12)


def test_straight_line_along_x_keeps_y_zero(truck: RCTruck) -> None:
    state = run(truck, TruckState.initial(1), 1.0, 0.0, 20)
    assert state.y[0] == 0.0 and state.psi[0] == 0.0
    assert state.x[0] == pytest.approx(state.dist[0], rel=1e-15) and state.x[0] > 0


def test_motor_steady_state_matches_dc_solution(truck: RCTruck) -> None:
    # 0 = −R i − ω/Kv + V and 0 = Kt i − B ω  ⇒  i = V / (R + Kt/(B Kv)) = 3 / 0.75 = 4 A,
    # ω = Kt i / B = 2 rad/s.
    state = run(truck, TruckState.initial(1), 3.0, 0.1, 20)  # 2 s ≫ the motor's 10 ms time constant
    assert state.i[0] == pytest.approx(4.0, rel=1e-12)
    assert state.omega[0] == pytest.approx(2.0, rel=1e-12)
    # Free-running model: from then on v ramps at Kt·i/(N·r·M) = 1.5·4/0.06 = 100 m/s² = settle gain · V.
    nxt = truck.step(state, 3.0, 0.1)
    assert (nxt.v[0] - state.v[0]) / DT == pytest.approx(100.0, rel=1e-12)
    assert truck.settle_gain() == pytest.approx(100.0 / 3.0, rel=1e-15)


def test_motor_time_constants(truck: RCTruck) -> None:
    # Poles of [[−500, −500], [30, −60]]: −280 ± √(280² − 45000) = −462.757 and −97.243 s⁻¹.
    fast, slow = truck.time_constants()
    assert fast == pytest.approx(1 / (280 + math.sqrt(33400)), rel=1e-14)
    assert slow == pytest.approx(1 / (280 - math.sqrt(33400)), rel=1e-14)


def test_constant_steer_circle(truck: RCTruck, params: TruckParams) -> None:
    alpha = 0.3
    radius = params.wheelbase / math.tan(alpha)
    x0, y0, psi0 = 2.0, -1.0, 0.4
    cx, cy = x0 - radius * math.sin(psi0), y0 + radius * math.cos(psi0)  # centre on the left of travel
    state = TruckState.initial(1, x=x0, y=y0, psi=psi0, v=1.5)
    for k in range(40):
        state = truck.step(state, 0.8 if k < 20 else -0.5, alpha)  # speed changes, the circle does not
        assert math.hypot(state.x[0] - cx, state.y[0] - cy) == pytest.approx(radius, rel=1e-13)
        assert state.psi[0] == pytest.approx(psi0 + state.dist[0] * math.sin(alpha) / params.wheelbase, 1e-14)


def test_quarter_and_full_circle(params: TruckParams) -> None:
    alpha, v0 = 0.25, 2.0
    arc = params.wheelbase / math.sin(alpha)  # distance per radian of heading
    radius = params.wheelbase / math.tan(alpha)
    quarter = RCTruck(params, (math.pi / 2) * arc / v0)  # one held sample, V = 0: constant speed
    s = quarter.step(TruckState.initial(1, v=v0), 0.0, alpha)
    assert (s.x[0], s.y[0], s.psi[0]) == pytest.approx((radius, radius, math.pi / 2), rel=1e-13)
    full = RCTruck(params, 2 * math.pi * arc / v0)
    s = full.step(TruckState.initial(1, x=3.0, y=4.0, v=v0), 0.0, alpha)
    assert (s.x[0], s.y[0], s.psi[0]) == pytest.approx((3.0, 4.0, 2 * math.pi), rel=1e-13, abs=1e-12)


def test_reverse_motion(truck: RCTruck, params: TruckParams) -> None:
    fwd = run(truck, TruckState.initial(1), 0.05, 0.3, 15)
    rev = run(truck, TruckState.initial(1), -0.05, 0.3, 15)  # about 1.9 m back: 1.7 rad of a 1.07 m circle
    assert rev.v[0] < 0 and rev.dist[0] < 0 and rev.x[0] < 0 and rev.y[0] > 0
    # Linear motor: everything flips sign; backing up with the wheels left turns the nose right (ψ < 0)
    # while the truck ends up on the same side (y > 0) of its start line.
    for f, sign in (("i", -1), ("omega", -1), ("v", -1), ("dist", -1), ("x", -1), ("y", 1), ("psi", -1)):
        assert getattr(rev, f)[0] == pytest.approx(sign * getattr(fwd, f)[0], rel=1e-14), f
    assert rev.psi[0] == pytest.approx(rev.dist[0] * math.sin(0.3) / params.wheelbase, rel=1e-14)
    ref = truck.step_rk4(run(truck, TruckState.initial(1), -0.05, 0.3, 14), -0.05, 0.3, substeps=500)
    assert_states_close(rev, ref, rtol=0, atol=1e-10)


def test_steering_is_clipped_to_30_degrees(truck: RCTruck, params: TruckParams) -> None:
    assert params.steer_limit == pytest.approx(math.radians(30))
    start = TruckState.initial(3, v=1.0)
    limit = params.steer_limit
    clipped = truck.step(start, 1.0, np.array([1.2, -7.0, 0.2]))
    exact = truck.step(start, 1.0, np.array([limit, -limit, 0.2]))
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(clipped, f), getattr(exact, f), err_msg=f)
    slow = truck.step_rk4(start, 1.0, np.array([1.2, -7.0, 0.2]), substeps=200)
    assert_states_close(slow, exact, rtol=0, atol=1e-10)
    # The tightest circle is wheelbase / tan 30° = 0.5716 m, whatever is asked for.
    s = run(truck, TruckState.initial(1, v=1.0), 0.0, 3.0, 25)
    assert math.hypot(s.x[0], s.y[0] - params.wheelbase / math.tan(limit)) == pytest.approx(
        params.wheelbase / math.tan(limit), rel=1e-13
    )


def test_small_steering_angles_approach_the_straight_line(truck: RCTruck, params: TruckParams) -> None:
    start = TruckState.initial(4, v=3.0)
    s = truck.step(start, 1.0, np.array([0.0, 1e-300, 1e-12, -1e-7]))
    assert np.isfinite([getattr(s, f) for f in FIELDS]).all()
    d = s.dist[0]
    assert s.y[0] == 0.0
    for k, alpha in ((1, 1e-300), (2, 1e-12), (3, -1e-7)):
        curv = math.sin(alpha) / params.wheelbase  # y ≈ κ D²/2 and x ≈ D for tiny curvature
        assert s.y[k] == pytest.approx(curv * d * d / 2, rel=1e-9)
        assert s.x[k] == pytest.approx(d, rel=1e-12)


def test_sinc_branches_agree_at_the_switch() -> None:
    xs = np.array([0.0, 1e-8, 1e-3, _SINC_SERIES_BELOW * (1 - 1e-12), _SINC_SERIES_BELOW, 0.5, -0.02])
    ref = np.array([1.0] + [math.sin(x) / x for x in xs[1:]])
    np.testing.assert_allclose(_sinc(xs), ref, rtol=2e-16, atol=0)


# --- exact step against RK4, batches ---------------------------------------------------------------------


def test_exact_step_matches_rk4_with_random_held_inputs(truck: RCTruck) -> None:
    rng = np.random.default_rng(2024)
    n, samples = 6, 50
    volts = rng.uniform(-3.0, 3.0, (samples, n))
    steer = rng.uniform(-0.8, 0.8, (samples, n))  # some beyond ±30°, so clipping is exercised too
    steer[:, 0], steer[:, 1], steer[:, 2] = 0.0, 1e-9, 1e-4  # straight and nearly straight
    exact = slow = TruckState.initial(
        n,
        x=rng.uniform(-5, 5, n),
        y=rng.uniform(-5, 5, n),
        psi=rng.uniform(-3, 3, n),
        v=rng.uniform(-2, 2, n),
    )
    for k in range(samples):
        exact = truck.step(exact, volts[k], steer[k])
        slow = truck.step_rk4(slow, volts[k], steer[k], substeps=500)
    assert np.abs(exact.x).max() > 1.0 and np.abs(exact.psi).max() > 1.0  # the trucks really went somewhere
    assert_states_close(exact, slow, rtol=0, atol=1e-10)  # measured ≈ 4e-12 (RK4 error at h = 0.2 ms)


def test_batch_equals_single_trucks(truck: RCTruck) -> None:
    rng = np.random.default_rng(7)
    n = 5
    volts = rng.uniform(-2, 2, (10, n))
    steer = rng.uniform(-0.6, 0.6, (10, n))
    x0, psi0 = rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)
    batch = TruckState.initial(n, x=x0, psi=psi0)
    singles = [TruckState.initial(1, x=x0[j], psi=psi0[j]) for j in range(n)]
    for k in range(10):
        batch = truck.step(batch, volts[k], steer[k])
        singles = [truck.step(s, volts[k, j], steer[k, j]) for j, s in enumerate(singles)]
    for j, s in enumerate(singles):
        for f in FIELDS:
            assert getattr(batch, f)[j] == pytest.approx(getattr(s, f)[0], rel=1e-15, abs=1e-300), (f, j)


@settings(max_examples=40, derandomize=True, deadline=None)
@given(
    dt=st.floats(0.01, 0.5),
    volts=st.floats(-5, 5),
    alpha=st.floats(-0.6, 0.6),
    v0=st.floats(-3, 3),
    psi0=st.floats(-4, 4),
)
def test_two_half_samples_equal_one_sample(dt, volts, alpha, v0, psi0) -> None:
    # With the inputs held, the exact flow has the semigroup property; an approximate integrator would not.
    params = TruckParams.from_mapping(DEFAULTS)
    start = TruckState.initial(1, x=0.5, y=-0.5, psi=psi0, v=v0)
    whole = RCTruck(params, dt).step(start, volts, alpha)
    half = RCTruck(params, dt / 2)
    halves = half.step(half.step(start, volts, alpha), volts, alpha)
    assert_states_close(whole, halves, rtol=1e-11, atol=1e-12)


# --- parameters, state, argument checks ------------------------------------------------------------------


def test_params_from_mapping_and_reference() -> None:
    p = TruckParams.from_mapping(DEFAULTS)
    assert p.wheelbase == 0.33 and p.B == 3.0 and isinstance(p.N, float)
    assert TruckParams.from_mapping(REFERENCE_PARAMS) == p
    assert TruckParams.from_mapping({**DEFAULTS, "N": 1}).N == 1.0  # ints from YAML are fine


def test_params_report_every_problem_at_once() -> None:
    bad = {k: v for k, v in DEFAULTS.items() if k not in ("B", "J")}
    bad.update(M=-2.5, r="0.05", Kx=1.0, steer_limit=2.0)
    with pytest.raises(TruckParamsError) as err:
        TruckParams.from_mapping(bad)
    assert isinstance(err.value, ValueError)
    names = sorted(name for name, _ in err.value.problems)
    assert names == ["B", "J", "Kx", "M", "r", "steer_limit"]
    text = str(err.value)
    assert "'B'" in text and "missing" in text and "'Kx'" in text and "unknown" in text and "-2.5" in text
    assert all(msg.endswith(".") and msg[0].isupper() for _, msg in err.value.problems)


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan, True, None])
def test_params_reject_non_positive_or_non_numbers(value) -> None:
    with pytest.raises(TruckParamsError, match="'L'"):
        TruckParams.from_mapping({**DEFAULTS, "L": value})
    with pytest.raises(TruckParamsError, match="'L'"):
        TruckParams(**{**DEFAULTS, "L": value})


def test_params_need_a_mapping() -> None:
    with pytest.raises(TypeError, match="mapping"):
        TruckParams.from_mapping([("R", 1.0)])


def test_state_initial_copy_row() -> None:
    s = TruckState.initial(3, x=[1.0, 2.0, 3.0], psi=0.5, v=2.0)
    assert len(s) == s.n == 3
    assert all(getattr(s, f).shape == (3,) for f in FIELDS)
    assert s.row(1) == {"i": 0.0, "omega": 0.0, "v": 2.0, "x": 2.0, "y": 0.0, "psi": 0.5, "dist": 0.0}
    c = s.copy()
    c.x[0] = 99.0
    assert s.x[0] == 1.0
    with pytest.raises(IndexError):
        s.row(3)
    with pytest.raises(ValueError, match="positive integer"):
        TruckState.initial(0)
    with pytest.raises(ValueError, match="3 entries"):
        TruckState.initial(3, x=[1.0, 2.0])
    with pytest.raises(ValueError, match="one entry per truck"):
        TruckState(*([np.zeros(2)] * 6), np.zeros(3))


def test_step_does_not_mutate_its_input(truck: RCTruck) -> None:
    s = TruckState.initial(2, v=1.0)
    before = s.copy()
    truck.step(s, 1.0, 0.2)
    truck.step_rk4(s, 1.0, 0.2, substeps=3)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(s, f), getattr(before, f))


def test_bad_arguments_are_explained(params: TruckParams, truck: RCTruck) -> None:
    s = TruckState.initial(2)
    with pytest.raises(ValueError, match="2 entries"):
        truck.step(s, np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="finite"):
        truck.step(s, 1.0, np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="sample period"):
        RCTruck(params, 0.0)
    with pytest.raises(TypeError, match="TruckParams"):
        RCTruck(DEFAULTS, DT)
    with pytest.raises(ValueError, match="substeps"):
        truck.step_rk4(s, 1.0, 0.0, substeps=0)
    with pytest.raises(TypeError, match="TruckState"):
        truck.step({"i": 0}, 1.0, 0.0)


def test_transition_matrix_is_cached_and_read_only(params: TruckParams, truck: RCTruck) -> None:
    again = RCTruck(params, DT)
    assert again.transition is truck.transition  # one expm per (params, dt)
    assert not truck.transition.flags.writeable


def test_single_truck_fast_path_equals_the_batch_path_bit_for_bit():
    """n = 1 takes a scalar path (for closed-loop speed); it must give the very same floats as a batch."""
    truck = RCTruck(TruckParams.from_mapping(REFERENCE_PARAMS), 0.1)
    rng = np.random.default_rng(11)
    one, many = TruckState.initial(1, psi=0.3), TruckState.initial(3, psi=0.3)
    for k in range(2000):
        v = rng.uniform(-4, 4)
        a = rng.uniform(-1, 1) if k % 3 else rng.uniform(-1e-4, 1e-4)  # both branches of sin(x)/x
        one = truck.step(one, v, a)
        many = truck.step(many, np.full(3, v), np.full(3, a))
        for name in ("i", "omega", "v", "x", "y", "psi", "dist"):
            assert getattr(one, name)[0] == getattr(many, name)[0], (k, name)


def test_reference_params_are_the_design_files() -> None:
    design = load_design(Path(__file__).parent.parent / "designs" / "rc_truck.yaml")
    assert TruckParams.from_mapping(design.plant.params) == TruckParams.from_mapping(REFERENCE_PARAMS)
    assert TruckParams.from_mapping(DEFAULTS) == TruckParams.from_mapping(REFERENCE_PARAMS)


# --- stiff parameters (issue 11 item 9) -------------------------------------------------------------------

# Each alone in the reference truck: before issue 11 every one of them ended in "lost accuracy; this is a bug".
STIFF = {"L": 1.0e-6, "R": 1000.0, "M": 1e-4, "J": 1e-6, "Kt": 1e6, "B": 1e6, "r": 1e-6}
STIFF_CASES = [("reference", None), *STIFF.items()]


def stiff_params(name: str, value: float | None) -> TruckParams:
    return TruckParams.from_mapping(REFERENCE_PARAMS if value is None else {**REFERENCE_PARAMS, name: value})


def precise_expm(a: np.ndarray, bits: int = 320) -> np.ndarray:
    """exp(a) of the float64 matrix ``a`` to about 2**-250: its Taylor series, scaled by 2**-s to a norm below
    2**-8 and squared back, on integers that hold 2**-bits fixed point (an independent algorithm: no Padé,
    no float rounding). The reference the float64 integrators are measured against."""
    n = a.shape[0]
    norm = float(np.abs(a).sum(axis=0).max())
    s = max(0, math.ceil(math.log2(norm)) + 8) if norm > 0 else 0
    one, half = 1 << bits, 1 << (bits - 1)

    def mul(x, y):
        return [[(sum(x[i][k] * y[k][j] for k in range(n)) + half) >> bits for j in range(n)] for i in range(n)]

    scaled = [[round(Fraction(float(a[i, j])) * one / 2**s) for j in range(n)] for i in range(n)]
    total = [[one * (i == j) for j in range(n)] for i in range(n)]
    term, k = [row[:] for row in total], 1
    while any(any(row) for row in term):
        term = [[round(Fraction(t, k)) for t in row] for row in mul(term, scaled)]
        total = [[t + u for t, u in zip(rt, ru, strict=True)] for rt, ru in zip(total, term, strict=True)]
        k += 1
    for _ in range(s):
        total = mul(total, total)
    return np.array([[float(Fraction(t, one)) for t in row] for row in total])


def test_the_precise_reference_meets_closed_forms(params: TruckParams) -> None:
    theta = 1000.0  # a 1000-radian rotation: 18 squarings
    rot = precise_expm(np.array([[0.0, -theta], [theta, 0.0]]))
    np.testing.assert_array_equal(rot, [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    ref = precise_expm(_system_matrix(params) * DT)  # from rest at 1 V: the hand-derived motor solution
    exact = motor_from_rest(params, 1.0, DT)
    for row, f in enumerate(("i", "omega", "v", "dist")):
        assert ref[row, 4] == pytest.approx(exact[f], rel=1e-13), f


def row_relative_error(phi: np.ndarray, ref: np.ndarray) -> float:
    """The largest error of each row of the transition relative to that row's largest entry."""
    return float((np.abs(phi - ref) / np.abs(ref).max(axis=1, keepdims=True)).max())


@pytest.mark.parametrize("dt", [0.1, 0.01, 1.0])
@pytest.mark.parametrize(("name", "value"), STIFF_CASES)
def test_stiff_transition_matches_the_precise_reference(name: str, value: float | None, dt: float) -> None:
    p = stiff_params(name, value)
    ref = precise_expm(_system_matrix(p) * dt)[:4][:, [0, 1, 4]]
    err = row_relative_error(RCTruck(p, dt).transition, ref)
    assert err < (5e-14 if value is None else 2e-11)  # measured ≤ 2.9e-14 for the reference truck, ≤ 7.7e-12 (Kt)


@pytest.mark.parametrize(("name", "value"), list(STIFF.items()))
def test_stiff_truck_halves_equal_one_sample(name: str, value: float) -> None:
    # The exact flow is a semigroup; dt and dt/2 may take different algorithms (fewer squarings for dt/2).
    p = stiff_params(name, value)
    start = TruckState.initial(1, x=0.5, psi=0.3, v=0.4)
    whole = RCTruck(p, DT).step(start, 1.5, 0.2)
    half = RCTruck(p, DT / 2)
    assert_states_close(whole, half.step(half.step(start, 1.5, 0.2), 1.5, 0.2), rtol=1e-11, atol=1e-12)


def test_stiff_motor_matches_fine_rk4() -> None:
    p = stiff_params("L", 1e-6)  # poles ≈ −5e5 and −9 /s; RK4 needs h ≪ 2.8/5e5
    truck, dt = RCTruck(p, 0.01), 0.01
    start = TruckState.initial(1, v=1.0)
    exact = truck.step(truck.step(start, 2.0, 0.2), -1.0, -0.1)
    slow = truck.step_rk4(truck.step_rk4(start, 2.0, 0.2, substeps=20000), -1.0, -0.1, substeps=20000)
    assert_states_close(exact, slow, rtol=0, atol=1e-11)
    assert dt * 5e5 > 1000  # stiff indeed


def test_the_guard_rejects_the_plain_algorithm_on_stiff_parameters() -> None:
    # What the old code did: 15 squarings of exp(A·dt) leave the integrators off by 2**15 rounding errors.
    p = stiff_params("L", 1e-6)
    a = _system_matrix(p) * DT
    assert squarings(a) == 15
    assert _accuracy_problem(p, expm(a), DT) == "the integrators of v and D drift"
    assert _accuracy_problem(p, _stiff_safe(p, DT), DT) is None
    # A badly scaled motor with few squarings: the plain result is off by 3e-5 in its steady state.
    wild = TruckParams(
        R=1e-6, L=1e6, Kt=1e6, Kv=1e6, B=1e-6, J=1e6, N=1e-6, r=1e6, M=1e6, wheelbase=0.33, steer_limit=0.5
    )
    a = _system_matrix(wild) * 10.0
    assert squarings(a) == 2
    assert _accuracy_problem(wild, expm(a), 10.0) == "the steady state is off by 2.9e-05 of its size"
    assert row_relative_error(RCTruck(wild, 10.0).transition, precise_expm(a)[:4][:, [0, 1, 4]]) < 1e-14


def test_the_guard_is_real(monkeypatch: pytest.MonkeyPatch) -> None:
    p = stiff_params("L", 1e-6)
    truck_module._transition.cache_clear()
    monkeypatch.setattr(truck_module, "expm_minus_identity", lambda a: expm_minus_identity(a) * (1 + 1e-8))
    with pytest.raises(
        TruckModelError, match=r"the integrators of v and D drift\): its motor poles are -5e\+05 and -90 /s;"
    ):
        RCTruck(p, DT)
    truck_module._transition.cache_clear()


def test_plain_path_keeps_the_reference_bits() -> None:
    """The golden traces of the whole project depend on these bits: the transition and 300 steps of the
    reference truck, recorded with the code before issue 11 (and again after it, identical)."""
    truck = RCTruck(TruckParams.from_mapping(REFERENCE_PARAMS), 0.1)
    assert [float(x).hex() for x in truck.transition.ravel()] == [
        "-0x1.98fa9cfb883e6p-18", "-0x1.572a22801bb6fp-14", "0x1.555970c3e5a81p+0", "0x1.4970211ed2ed0p-18",
        "0x1.146c748c88d55p-14", "0x1.554eb772d1a75p-1", "0x1.11145a3651535p-5", "-0x1.1c6c438a5960dp-2",
        "0x1.bcadee6a65bf7p+1", "0x1.c75a0aaa6417fp-9", "-0x1.8e7a85e632904p-6", "0x1.6d0daaefa21fap-3",
    ]  # fmt: skip
    at_1s = RCTruck(TruckParams.from_mapping(REFERENCE_PARAMS), 1.0)  # 8 squarings: the last plain case
    assert float(at_1s.transition[2, 2]).hex() == "0x1.0bcae75920343p+5"
    rng = np.random.default_rng(42)
    one = TruckState.initial(1, x=1.0, y=-2.0, psi=0.3)
    many = TruckState.initial(3, psi=0.3, v=np.array([0.0, 1.0, -1.0]))
    rows_one, rows_many = [], []
    for k in range(300):
        v = rng.uniform(-5, 5)
        a = rng.uniform(-1, 1) if k % 3 else rng.uniform(-1e-4, 1e-4)
        one = truck.step(one, v, a)
        many = truck.step(many, np.array([v, -v, 0.5 * v]), np.array([a, -a, 0.3 * a]))
        rows_one.append([float(getattr(one, f)[0]).hex() for f in FIELDS])
        rows_many.append([float(x).hex() for f in FIELDS for x in getattr(many, f)])
    digest = {k: hashlib.sha256(json.dumps(r).encode()).hexdigest() for k, r in (("1", rows_one), ("3", rows_many))}
    assert digest == {
        "1": "ad379ff574fe73fb9b6607181936d488705eb6118173a84c59d7da233c8e0988",
        "3": "f5598b4ac15a3c96a99b073d2934cd46c23f4c6c1fd0527b7341e9d4fa162022",
    }


def test_expm_minus_identity_matches_expm_and_keeps_small_modes() -> None:
    rng = np.random.default_rng(5)
    a = rng.normal(size=(4, 4)) * 3.0
    np.testing.assert_allclose(expm_minus_identity(a) + np.eye(4), expm(a), rtol=1e-12, atol=1e-12)
    # exp(diag(−1e6, 1e-9)) − I: the slow mode's 1e-9 survives 18 squarings to full relative accuracy.
    f = expm_minus_identity(np.diag([-1e6, 1e-9]))
    assert f[0, 0] == -1.0 and f[1, 1] == pytest.approx(math.expm1(1e-9), rel=1e-15)
    assert expm(np.diag([-1e6, 1e-9]))[1, 1] - 1 != pytest.approx(math.expm1(1e-9), rel=1e-9)
    assert squarings(np.zeros((2, 2))) == 0 and squarings(np.diag([-1e6, 0.0])) == 18


def test_params_outside_the_supported_range_are_refused() -> None:
    lo, hi = PARAM_RANGE
    assert (lo, hi) == (1e-12, 1e12)
    with pytest.raises(TruckParamsError) as err:
        TruckParams.from_mapping({**DEFAULTS, "L": 1e-15, "M": 1e13})
    assert [m for _, m in err.value.problems] == [
        "Truck parameter 'L' must be between 1e-12 and 1e+12 (H), got 1e-15.",
        "Truck parameter 'M' must be between 1e-12 and 1e+12 (kg), got 1e+13.",
    ]
    TruckParams.from_mapping({**DEFAULTS, "L": 1e-12, "M": 1e12})  # the bounds themselves are fine


def _design_text(**params: str) -> str:
    text = (Path(__file__).parent.parent / "designs" / "rc_truck.yaml").read_text()
    for name, value in params.items():
        start = text.index(f"\n    {name}: ") + len(f"\n    {name}: ")
        text = text[:start] + value + text[text.index(" ", start) :]
    return text


def test_check_locates_what_the_plant_cannot_integrate() -> None:
    with pytest.raises(DesignErrors) as err:
        parse_design_text(_design_text(L="1.0e-15"), "rc.yaml")
    assert [str(e) for e in err.value.errors] == [
        "rc.yaml:22:8: error: 'plant.params.L' must be at least 1e-12, not 1.0e-15."
    ]
    # Every value in range, but a motor resonance of 1e14 rad/s: no float64 integrator can hold its phase.
    with pytest.raises(DesignErrors) as err:
        parse_design_text(_design_text(Kt="1.0e+12", Kv="1.0e-12"), "rc.yaml")
    assert [str(e) for e in err.value.errors] == [
        "rc.yaml:20:3: error: the truck model cannot be integrated to working accuracy in float64 with these "
        "parameters at a sample period of 0.1 s (the steady state is off by 3.0e-05 of its size): its motor "
        "poles are -280 ± 1.41e+14j /s; make the motor less stiff or the sample period shorter."
    ]


@pytest.mark.parametrize(("name", "value"), [("L", "1.0e-6"), ("Kt", "1.0e+6")])
def test_stiff_design_flies(name: str, value: str) -> None:
    run = run_mission(build_graph(parse_design_text(_design_text(**{name: value})), "star"), "float", time_limit=5.0)
    assert run.samples == 50 and run.diverged_s is None and run.summary()["diverged_at_s"] is None
    assert 10.0 < math.hypot(run.rows[-1]["x"], run.rows[-1]["y"]) < 40.0  # on its way, as the reference truck


def test_an_unstable_loop_stops_where_it_leaves_float64() -> None:
    # 1e-4 kg: 12000 times the reference gain; the thesis' speed controller cannot hold that, v grows by ~6000×
    # a sample until it overflows. The run ends there, with a finite trace, instead of a traceback.
    run = run_mission(build_graph(parse_design_text(_design_text(M="1.0e-4")), "star"), "float", time_limit=50.0)
    assert run.summary()["diverged_at_s"] == run.diverged_s == 8.1 and run.samples == 81
    assert not run.summary()["completed"]
    assert all(math.isfinite(r[c]) for r in run.rows for c in ("x", "y", "psi", "v"))


def test_overflowing_state_steps_to_inf_without_raising(params: TruckParams) -> None:
    # A diverging loop: the turn angle overflows (math.cos(inf) would raise); numpy's inf/nan go back instead.
    tiny = RCTruck(TruckParams.from_mapping({**DEFAULTS, "wheelbase": 1e-12}), DT)
    s = tiny.step(TruckState.initial(1, v=1e300), 0.0, 0.3)
    assert math.isfinite(s.dist[0]) and math.isinf(s.psi[0]) and math.isnan(s.x[0])
