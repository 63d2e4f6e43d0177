"""The signal, state and controller blocks of issue 13: mul, compare, switch, abs, minmax, delay, integrator,
pid and discrete_tf.

For each: its hardware equals its bit-true model on a few hundred random samples, its bit-true model stays
within the error bound its docstring states of the float model on dense inputs, and malformed parameters give
their exact located messages. A small design using most of them (tests/data/blocks_truck.yaml) runs bit-exactly
on fixed, amaranth and verilator.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from blockkit import fixed_sequence, hardware_sequence, make_block, random_raw
from test_spec import edit, errors

from ugvhdl.blocks.discrete_tf import expm, tustin, zoh
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.wordlength import SearchSpace

S16, U10, S8, S24 = (Format.parse(t) for t in ("s16.8", "u10.4", "s8.2", "s24.12"))
BIT = Format.parse("u1.0")
DESIGN = "tests/data/blocks_truck.yaml"

# (id, type, params, input formats): the configurations every face is tested with
CONFIGS = [
    ("mul", "mul", {}, {"a": S16, "b": U10}),
    ("mul-resized", "mul", {"format": "s24.6", "rounding": "round", "overflow": "saturate"}, {"a": S16, "b": U10}),
    ("compare-le", "compare", {"op": "le"}, {"a": S16, "b": U10}),
    ("compare-eq", "compare", {"op": "eq"}, {"a": S8, "b": S8}),
    ("switch-nonzero", "switch", {}, {"cond": BIT, "a": S16, "b": U10}),
    ("switch-above", "switch", {"criterion": "above", "threshold": 1.5}, {"cond": S8, "a": S16, "b": U10}),
    ("switch-at-least", "switch", {"criterion": "at_least", "threshold": -2.25}, {"cond": S8, "a": S8, "b": S16}),
    ("abs", "abs", {}, {"in": S16}),
    ("abs-resized", "abs", {"format": "u8.2", "rounding": "round", "overflow": "saturate"}, {"in": S16}),
    ("min", "minmax", {"function": "min"}, {"a": S16, "b": U10}),
    ("max", "minmax", {"function": "max"}, {"a": S8, "b": S16}),
    ("delay-3", "delay", {"samples": 3, "init": 1.25}, {"in": S16}),
    (
        "integrator-limits-reset",
        "integrator",
        {"format": "s16.8", "gain": 0.3, "lower": -20, "upper": 30, "init": 2.5},
        {"in": S16, "reset": BIT},
    ),
    (
        "integrator-forward",
        "integrator",
        {"format": "s16.8", "integration": "forward", "rounding": "round"},
        {"in": S8},
    ),
    (
        "pid-clamping",
        "pid",
        {"format": "s24.12", "kp": 0.5, "ki": 0.05, "kd": 2.0, "tf": 0.05, "lower": -10, "upper": 10}
        | {"anti_windup": "clamping"},
        {"in": S24},
    ),
    (
        "pid-back-calculation",
        "pid",
        {"format": "s24.12", "kp": 0.5, "ki": 0.05, "lower": -10, "upper": 10, "anti_windup": "back_calculation"}
        | {"kb": 0.3},
        {"in": S24},
    ),
    (
        "tf-s-tustin",
        "discrete_tf",
        {"format": "s24.12", "num": [1, 2], "den": [1, 1, 4], "domain": "s", "method": "tustin"}
        | {"state_format": "s32.20"},
        {"in": S24},
    ),
    ("tf-z", "discrete_tf", {"format": "s24.12", "num": [0.2, 0.1], "den": [1, -0.7]}, {"in": S24}),
    (
        "tf-s-zoh",
        "discrete_tf",
        {"format": "s24.12", "num": [1], "den": [1, 1, 1], "domain": "s", "method": "zoh", "rounding": "round"},
        {"in": S24},
    ),
    (
        "tf-s-zoh-4th-order",
        "discrete_tf",
        {"format": "s24.12", "num": [2, 1], "den": [1, 4, 6, 4, 1], "domain": "s", "method": "zoh"}
        | {"state_format": "s40.28", "coef_format": "s32.28"},  # (s24.20: 0.18 off, coefficient quantisation)
        {"in": S24},
    ),
    ("tf-z-df1", "discrete_tf", {"format": "s24.12", "num": [0.2, 0.1], "den": [1, -0.7], "form": "df1"}, {"in": S24}),
    (
        "tf-s-tustin-df1",
        "discrete_tf",
        {"format": "s24.12", "num": [1, 2], "den": [1, 1, 4], "domain": "s", "method": "tustin", "form": "df1"}
        | {"state_format": "s32.20", "rounding": "round"},
        {"in": S24},
    ),
    (
        "tf-s-zoh-4th-order-df1",
        "discrete_tf",
        {"format": "s24.12", "num": [2, 1], "den": [1, 4, 6, 4, 1], "domain": "s", "method": "zoh", "form": "df1"}
        | {"state_format": "s40.28", "coef_format": "s32.28"},
        {"in": S24},
    ),
]


def _inputs(fmts: dict[str, Format], n: int, seed: int) -> dict[str, np.ndarray]:
    """Random raw inputs over the whole range of each format (an eighth of it for the filters, which gain);
    a reset input is set on one sample in ten, a one-bit condition on half of them."""
    rng = np.random.default_rng(seed)
    out = {}
    for port, f in fmts.items():
        if port == "reset":
            out[port] = (rng.random(n) < 0.1).astype(np.int64)
        else:
            out[port] = random_raw(rng, f, n)
    return out


@pytest.mark.parametrize(("type_", "params", "fmts"), [c[1:] for c in CONFIGS], ids=[c[0] for c in CONFIGS])
def test_hardware_equals_the_bit_true_model(type_, params, fmts):
    block = make_block(type_, params, fmts)
    ins = _inputs(fmts, 200, seed=len(type_))
    if type_ in ("pid", "discrete_tf"):  # stay mostly inside the limits and the format
        ins = {p: v // 64 for p, v in ins.items()}
    model = fixed_sequence(block, ins)
    assert hardware_sequence(block, ins) == model
    # many distinct outputs (the pid with its derivative on white noise is often at a limit: fewer)
    assert len(set(model["out"])) > {"compare": 1, "pid": 20}.get(type_, 50)


# --- error bounds against the float model ------------------------------------------------------------------


def _float_sequence(block, ins: dict[str, np.ndarray]) -> np.ndarray:
    """The float model on the real values of the same raw inputs, one sample at a time."""
    state = block.float_state(1)
    out = []
    for k in range(len(next(iter(ins.values())))):
        real = {p: np.array([ins[p][k] * block.in_formats[p].resolution]) for p in ins}
        o, state = block.float_step(real, state)
        out.append(float(np.asarray(o["out"]).reshape(-1)[0]))
    return np.array(out)


def _errors(block, ins) -> np.ndarray:
    fixed = np.array(fixed_sequence(block, ins)["out"], dtype=float) * block.out_formats["out"].resolution
    return np.abs(fixed - _float_sequence(block, ins))


EXACT = [c for c in CONFIGS if c[1] in ("mul", "compare", "switch", "abs", "minmax", "delay") and "format" not in c[2]]


@pytest.mark.parametrize(("type_", "params", "fmts"), [c[1:] for c in EXACT], ids=[c[0] for c in EXACT])
def test_exact_blocks_equal_the_float_model(type_, params, fmts):
    """Bound 0: the comparisons, multiplexers, full-precision products and the delay line lose nothing
    (the delay's init 1.25 is exact in s16.8)."""
    block = make_block(type_, params, fmts)
    ins = _inputs(fmts, 2000, seed=3)
    assert _errors(block, ins).max() == 0.0


@pytest.mark.parametrize(
    ("type_", "params", "fmts", "bound"),
    [
        ("mul", {"format": "s24.6", "rounding": "round"}, {"a": S16, "b": U10}, 0.5 * 2**-6),
        ("mul", {"format": "s24.3"}, {"a": S16, "b": U10}, 2**-3),
        ("abs", {"format": "u16.4", "rounding": "round"}, {"in": S16}, 0.5 * 2**-4),
        ("minmax", {"function": "max", "format": "s12.1"}, {"a": S16, "b": U10}, 2**-1),
        ("switch", {"format": "s12.2", "rounding": "round"}, {"cond": BIT, "a": S16, "b": U10}, 0.5 * 2**-2),
    ],
)
def test_resized_outputs_are_within_their_lsb(type_, params, fmts, bound):
    block = make_block(type_, params, fmts)
    err = _errors(block, _inputs(fmts, 2000, seed=5))
    assert 0 < err.max() <= bound  # (truncation: below one LSB; rounding: at most half of one)
    if params.get("rounding") != "round":
        assert err.max() < bound


def test_the_integrator_stays_within_its_bound():
    fmts = {"in": S16, "reset": BIT}
    block = make_block("integrator", {"format": "s24.8", "gain": 0.3, "lower": -60.3, "upper": 50.1, "init": 2.3}, fmts)
    n = 2000
    ins = _inputs(fmts, n, seed=9)
    ins["in"] //= 4  # |in| <= 32: the limits are reached now and then
    ins["reset"] = (np.random.default_rng(2).random(n) < 0.005).astype(np.int64)
    err = _errors(block, ins)
    since = np.zeros(n, dtype=int)
    for k in range(n):
        since[k] = 0 if ins["reset"][k] else (since[k - 1] + 1 if k else 1)
    bound = np.array([block.error_bound(int(n), 32.0) for n in since])
    assert np.all(err <= bound)
    assert err.max() > 0.01  # the gain's and the truncation's errors accumulate, as the bound says
    fixed = np.array(fixed_sequence(block, ins)["out"]) * 2**-8
    assert fixed.max() == pytest.approx(50.1, abs=2**-9) and fixed.min() == pytest.approx(-60.3, abs=2**-9)


@pytest.mark.parametrize(
    ("rounding", "anti_windup"), [("truncate", {}), ("round", {}), ("truncate", {"anti_windup": "back_calculation"})]
)
def test_the_pid_stays_within_its_bound_while_no_limit_is_active(rounding, anti_windup):
    fmt = Format.parse("s32.16")
    params = {"format": "s32.16", "kp": 0.7, "ki": 0.013, "kd": 1.9, "tf": 0.03, "rounding": rounding}
    if anti_windup:  # limits far beyond the output: only the output's rounding is fed back
        params |= anti_windup | {"kb": 0.4, "lower": -30000.0, "upper": 30000.0}
    block = make_block("pid", params | {"acc_format": "s40.24"}, {"in": fmt})
    rng = np.random.default_rng(4)
    e = np.round(rng.uniform(-4.0, 4.0, 1500) * 2**16).astype(np.int64)
    err = _errors(block, {"in": e})
    bound = np.array([block.error_bound(k + 1, 4.0) for k in range(1500)])
    assert np.all(err <= bound)
    assert err.max() > 0


def test_the_pid_anti_windup_stops_the_integral():
    """With the output limited for a long time, the integral stays bounded (it grows without end when
    anti-windup is off), and the output recovers as soon as the error turns."""
    fmt = Format.parse("s32.16")
    base = {"format": "s32.16", "kp": 0.5, "ki": 0.05, "lower": -1.0, "upper": 1.0}
    e = np.array([2.0] * 300 + [-0.5] * 20)
    raw = np.round(e * 2**16).astype(np.int64)
    finals = {}
    for aw, extra in (("none", {}), ("clamping", {}), ("back_calculation", {"kb": 0.5})):
        block = make_block("pid", base | {"anti_windup": aw} | extra, {"in": fmt})
        seq = fixed_sequence(block, {"in": raw})
        acc = np.array(seq["state.acc"]) * 2**-16
        out = np.array(seq["out"]) * 2**-16
        assert out[:300].max() == 1.0
        finals[aw] = (acc[299], out[-1])
    assert finals["none"][0] == pytest.approx(300 * 0.1, rel=1e-3)  # wound up
    assert finals["none"][1] == 1.0  # still saturated 20 samples after the error turned
    assert finals["clamping"][0] < 1.0 and finals["clamping"][1] < 1.0
    assert finals["back_calculation"][0] < 1.5 and finals["back_calculation"][1] < 1.0


TF_BOUNDS = [c for c in CONFIGS if c[1] == "discrete_tf"]


@pytest.mark.parametrize(("type_", "params", "fmts"), [c[1:] for c in TF_BOUNDS], ids=[c[0] for c in TF_BOUNDS])
def test_the_transfer_function_stays_within_its_bound(type_, params, fmts):
    block = make_block(type_, params, fmts)
    rng = np.random.default_rng(8)
    x = np.round(rng.uniform(-50.0, 50.0, 1500) * 2**12).astype(np.int64)
    err = _errors(block, {"in": x})
    bound = block.error_bound(50.0)
    # measured: 0.0090 <= 0.031, 0.0016 <= 0.0029, 0.0078 <= 0.076, 4th order 0.0010 <= 0.0050; direct form I:
    # 0.0011 <= 0.0021, 0.0088 <= 0.031, 4th order 0.00094 <= 0.0049
    assert 0 < err.max() <= bound < 0.1


def test_the_two_forms_differ_by_at_most_their_two_bounds():
    """Direct form I and II transposed of one filter on the same inputs: not the same bits (df2t rounds at every
    state), but each within its bound of the float model, so within the sum of both of each other."""
    params = {"format": "s24.12", "num": [0.3], "den": [1, -0.7]}
    df1, df2t = (make_block("discrete_tf", params | {"form": f}, {"in": S24}) for f in ("df1", "df2t"))
    x = np.round(np.random.default_rng(11).uniform(-50.0, 50.0, 1500) * 2**12).astype(np.int64)
    y1, y2 = (np.array(fixed_sequence(b, {"in": x})["out"]) * 2**-12 for b in (df1, df2t))
    diff = np.abs(y1 - y2)
    assert 0 < diff.max() <= df1.error_bound(50.0) + df2t.error_bound(50.0)
    assert df1.error_bound(50.0) < df2t.error_bound(50.0)  # one rounding per sample instead of two
    assert sorted(df1.state_formats) == ["y1"] and sorted(df2t.state_formats) == ["s1"]  # no input line: b1 = 0


# --- discretisation ---------------------------------------------------------------------------------------


def _filter(num: np.ndarray, den: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A direct-form difference equation in float (den[0] = 1)."""
    y = np.zeros(len(x))
    for k in range(len(x)):
        acc = sum(num[i] * x[k - i] for i in range(len(num)) if k - i >= 0)
        acc -= sum(den[i] * y[k - i] for i in range(1, len(den)) if k - i >= 0)
        y[k] = acc
    return y


def test_zoh_of_first_order_is_the_known_formula():
    num, den = zoh(np.array([2.0]), np.array([1.0, 2.0]), 0.1)
    p = math.exp(-0.2)
    np.testing.assert_allclose(num, [0.0, 1 - p], atol=1e-15)
    np.testing.assert_allclose(den, [1.0, -p], atol=1e-15)


def test_zoh_step_response_is_the_sampled_continuous_one():
    """The defining property of ZOH: the step response at the sampling instants is exact. For
    1/(s² + s + 1): y(t) = 1 − e^(−t/2)(cos ωt + sin ωt/(2ω)), ω = √3/2; and 1/(s+1)^4 for the 4th order."""
    t = 0.1 * np.arange(200)
    num, den = zoh(np.array([1.0]), np.array([1.0, 1.0, 1.0]), 0.1)
    w = math.sqrt(3) / 2
    want = 1 - np.exp(-t / 2) * (np.cos(w * t) + np.sin(w * t) / (2 * w))
    np.testing.assert_allclose(_filter(num, den, np.ones(200)), want, atol=1e-12)
    num, den = zoh(np.array([1.0]), np.poly([-1.0] * 4), 0.1)
    want = 1 - np.exp(-t) * (1 + t + t**2 / 2 + t**3 / 6)
    np.testing.assert_allclose(_filter(num, den, np.ones(200)), want, atol=1e-12)


def test_tustin_maps_the_frequency_response_with_the_prewarped_frequency():
    """H_d(e^{jωT}) = H_c(j·(2/T)·tan(ωT/2)) for the second-order (s + 2)/(s² + s + 4) and a third order."""
    T = 0.1
    for nc, dc in (([1.0, 2.0], [1.0, 1.0, 4.0]), ([0.5, 0.0, 3.0], [2.0, 1.0, 5.0, 1.0])):
        nd, dd = tustin(np.array(nc), np.array(dc), T)
        for w in (0.3, 2.0, 12.0, 25.0):
            z = np.exp(1j * w * T)
            s = 1j * (2 / T) * math.tan(w * T / 2)
            assert np.polyval(nd, z) / np.polyval(dd, z) == pytest.approx(np.polyval(nc, s) / np.polyval(dc, s))


def test_the_matrix_exponential():
    a = np.array([[0.0, 1.0], [-4.0, 0.0]]) * 3.0  # a rotation: exp = [[cos 6, sin 6 / 2], [-2 sin 6, cos 6]]
    np.testing.assert_allclose(expm(a), [[math.cos(6), math.sin(6) / 2], [-2 * math.sin(6), math.cos(6)]], atol=1e-12)


# --- malformed parameters ----------------------------------------------------------------------------------

ANCHOR = "  - name: speed_error\n"


def _block(text: str) -> tuple[str, str]:
    return (ANCHOR, text + ANCHOR)


BAD = [
    (
        "switch-threshold-without-criterion",
        "  - name: sw\n    type: switch\n    inputs: {cond: heading_wrap, a: x, b: y}\n    threshold: §0.5\n",
        [
            "{0}: error: block 'sw' (switch): its threshold is used only with the criterion 'at_least' or 'above'; "
            "remove it or name one of those criteria."
        ],
    ),
    (
        "switch-criterion",
        "  - name: sw\n    type: switch\n    inputs: {cond: heading_wrap, a: x, b: y}\n    criterion: §abve\n",
        [
            "{0}: error: 'criterion' of block 'sw' must be 'nonzero', 'at_least' or 'above', not the text 'abve'; "
            "did you mean 'above'?"
        ],
    ),
    (
        "switch-threshold-outside",
        "  - name: sw\n    type: switch\n    inputs: {cond: x, a: x, b: y}\n    criterion: above\n"
        "    threshold: §5000\n",
        [
            "{0}: error: block 'sw' (switch): its threshold: Constant 5000.0 does not fit format s12.4: it quantises "
            "to raw 80000, outside -2048..2047 (reals -128.0 .. 127.9375)."
        ],
    ),
    (
        "compare-op",
        "  - name: cmp\n    type: compare\n    inputs: {a: x, b: y}\n    op: §'<'\n",
        ["{0}: error: 'op' of block 'cmp' must be 'lt', 'le', 'eq', 'ne', 'gt' or 'ge', not the text '<'."],
    ),
    (
        "compare-no-op",
        "  - §name: cmp\n    type: compare\n    inputs: {a: x, b: y}\n",
        ["{0}: error: block 'cmp' is missing the required parameter 'op'."],
    ),
    (
        "abs-overflow",
        "  - name: mag\n    type: abs\n    inputs: {in: x}\n    format: s8.2\n    overflow: §clip\n",
        ["{0}: error: 'overflow' of block 'mag' must be 'wrap' or 'saturate', not the text 'clip'."],
    ),
    (
        "abs-two-inputs",
        "  - name: mag\n    type: abs\n    inputs: {in: x, §b: y}\n",
        ["{0}: error: block 'mag' (abs) has no input 'b'; its inputs are 'in'."],
    ),
    (
        "minmax-function",
        "  - name: big\n    type: minmax\n    inputs: {a: x, b: y}\n    function: §maximum\n",
        ["{0}: error: 'function' of block 'big' must be 'min' or 'max', not the text 'maximum'; did you mean 'max'?"],
    ),
    (
        "minmax-unconnected",
        "  - name: big\n    type: minmax\n    §inputs: {a: x}\n    function: max\n",
        ["{0}: error: input 'b' of block 'big' (minmax) is not connected."],
    ),
    (
        "mul-port",
        "  - name: prod\n    type: mul\n    §inputs: {a: x, §c: y}\n",
        [
            "{0}: error: input 'b' of block 'prod' (mul) is not connected.",
            "{1}: error: block 'prod' (mul) has no input 'c'; its inputs are 'a' and 'b'.",
        ],
    ),
    (
        "mul-format",
        "  - name: prod\n    type: mul\n    inputs: {a: x, b: y}\n    format: §positon\n",
        ["{0}: error: 'format' of block 'prod' names the unknown format 'positon'; did you mean 'position'?"],
    ),
    (
        "delay-samples",
        "  - name: late\n    type: delay\n    inputs: {in: x}\n    samples: §0\n",
        ["{0}: error: 'samples' of block 'late' must be from 1 to 1024, not 0."],
    ),
    (
        "delay-init",
        "  - name: late\n    type: delay\n    inputs: {in: x}\n    init: §200\n",
        [
            "{0}: error: block 'late' (delay): its init: Constant 200.0 does not fit format s12.4: it quantises to "
            "raw 3200, outside -2048..2047 (reals -128.0 .. 127.9375)."
        ],
    ),
    (
        "integrator-limits",
        "  - name: acc\n    type: integrator\n    inputs: {in: x}\n    format: position\n    lower: §5\n    upper: 5\n",
        ["{0}: error: block 'acc' (integrator): its lower limit 5 must be below its upper limit 5."],
    ),
    (
        "integrator-init",
        "  - name: acc\n    type: integrator\n    inputs: {in: x}\n    format: position\n    upper: 5\n    init: §6\n",
        ["{0}: error: block 'acc' (integrator): its init 6 lies outside its upper limit 5."],
    ),
    (
        "integrator-gain-unit",
        "  - name: acc\n    type: integrator\n    inputs: {in: x}\n    format: position\n    gain: §0.5 /min\n",
        [
            "{0}: error: 'gain' of block 'acc' has the unknown unit '/min': a gain is per second ('/s') or, as a "
            "plain number, per sample."
        ],
    ),
    (
        "pid-anti-windup-without-limits",
        "  - name: ctl\n    type: pid\n    inputs: {in: velocity}\n    format: control\n    kp: 1\n"
        "    upper: 3\n    anti_windup: §clamping\n",
        ["{0}: error: block 'ctl' (pid): its anti-windup 'clamping' needs the output limits 'lower' and 'upper'."],
    ),
    (
        "pid-back-calculation-without-kb",
        "  - name: ctl\n    type: pid\n    inputs: {in: velocity}\n    format: control\n    ki: 0.1\n"
        "    lower: -3\n    upper: 3\n    anti_windup: §back_calculation\n",
        ["{0}: error: block 'ctl' (pid): its anti-windup 'back_calculation' needs the tracking gain 'kb'."],
    ),
    (
        "pid-kb-without-back-calculation",
        "  - name: ctl\n    type: pid\n    inputs: {in: velocity}\n    format: control\n    ki: 0.1\n    kb: §0.2\n",
        ["{0}: error: block 'ctl' (pid): its tracking gain kb is used only with anti_windup: back_calculation."],
    ),
    (
        "pid-no-gains",
        "  - name: ctl\n    type: pid\n    inputs: {in: velocity}\n    format: control\n    kp: §0\n",
        ["{0}: error: block 'ctl' (pid): its gains kp, ki and kd are all 0, so its output is always 0."],
    ),
    (
        "pid-kd-unit",
        "  - name: ctl\n    type: pid\n    inputs: {in: velocity}\n    format: control\n    kd: §0.5 /s\n",
        [
            "{0}: error: 'kd' of block 'ctl' has the unknown unit '/s': a derivative gain is in seconds ('s') or, "
            "as a plain number, per sample; did you mean '0.5 s'?"
        ],
    ),
    (
        "tf-no-method",
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: [1]\n"
        "    den: [0.2, 1]\n    domain: §s\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its continuous transfer function (domain: s) needs a method: "
            "tustin or zoh."
        ],
    ),
    (
        "tf-method-in-z",
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: [1]\n"
        "    den: [1, -0.5]\n    method: §zoh\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its method discretises a continuous transfer function; it needs "
            "domain: s."
        ],
    ),
    (
        "tf-order",
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: [1]\n"
        "    den: §[1, 0, 0, 0, 0, 0.5]\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its den has 6 coefficients; orders 1 to 4 are supported (2 to 5 "
            "coefficients)."
        ],
    ),
    (
        "tf-leading-zero",
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: [1]\n"
        "    den: §[0, 1]\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its den must not begin with 0: the leading coefficient is the one "
            "it is divided by."
        ],
    ),
    (
        "tf-improper",
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n"
        "    num: §[1, 2, 3]\n    den: [1, 0.5]\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its num has 3 coefficients, more than den's 2: the transfer "
            "function must be proper."
        ],
    ),
    (
        "tf-tustin-pole-at-2-over-t",  # s = 20 = 2/T at 0.1 s: the discretised den began with 0 (LinAlgError)
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: [1]\n"
        "    den: §[1.0, -20.0]\n    domain: s\n    method: tustin\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its continuous transfer function has a pole at s = 2/T = 20 (T "
            "the sample period of 0.1 s), which tustin maps to z = infinity; use method: zoh, or another sample "
            "period."
        ],
    ),
    (
        "tf-zoh-not-finite",  # exp(1e300 * 0.1): numpy's LinAlgError on the infinite matrix
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: [1]\n"
        "    den: §[1.0, -1.0e+300]\n    domain: s\n    method: zoh\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its continuous transfer function discretised by zoh with the "
            "sample period of 0.1 s gives coefficients that are not finite numbers: its poles are too far from 0 "
            "for that sample period."
        ],
    ),
    (
        "tf-coefficient-huge",  # den normalised by 1e-300: a 300-digit raw value was printed in full
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n    num: §[1]\n"
        "    den: [1.0e-300, 1.0]\n",
        [
            "{0}: error: block 'lp' (discrete_tf): its b0: Constant 9.999999999999999e+299 does not fit format "
            "s18.0: it quantises to raw 9.999e+299, outside -131072..131071 (reals -131072.0 .. 131071.0)."
        ],
    ),
    (
        "tf-coefficient",
        "  - name: lp\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n"
        "    num: [1, §one]\n    den: [1, 0.5]\n",
        ["{0}: error: 'num[1]' of block 'lp' must be a number, not the text 'one'."],
    ),
]


@pytest.mark.parametrize(("block", "expected"), [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_malformed_parameters(block, expected):
    text, locs = edit(_block(block))
    assert errors(text, graph=True) == [m.format(*locs) for m in expected]


# --- in a design -----------------------------------------------------------------------------------------


@functools.cache
def _graph():
    return build_graph(load_design(DESIGN), "star")


def _raw_rows(run) -> tuple[list[str], list[list[int]]]:
    keys = [k for k in run.rows[0] if k.startswith(("in_", "out_", "state_"))]
    return keys, [[r[k] for k in keys] for r in run.rows]


def test_the_design_uses_the_blocks():
    g = _graph()
    types = {b.TYPE for b in g.blocks.values()}
    assert {"delay", "abs", "compare", "switch", "integrator", "minmax", "discrete_tf", "pid"} <= types
    assert g.formats["turning.out"] == BIT
    assert g.blocks["speed_ctl"].state_formats == {s: Format.parse("s32.16") for s in ("acc", "prev", "d")}


def test_the_design_on_amaranth_equals_fixed():
    g = _graph()
    limit = 40 * g.design.sample_period
    hw, ref = run_mission(g, "amaranth", time_limit=limit), run_mission(g, "fixed", time_limit=limit)
    keys, rows = _raw_rows(ref)
    assert {"state_speed_ctl.acc", "state_ramp.y", "state_heading_ctl.d1", "state_velocity_filter.s1"} <= set(keys)
    assert hw.samples == ref.samples == 40
    assert _raw_rows(hw) == (keys, rows)
    assert hw.summary()["bit_true_check"] == {"samples": 40, "agree": True, "first_divergence": None}


@pytest.mark.slow(minutes=2)
def test_the_design_on_verilator_equals_fixed():
    g = _graph()
    limit = 300 * g.design.sample_period
    hw, ref = run_mission(g, "verilator", time_limit=limit), run_mission(g, "fixed", time_limit=limit)
    assert hw.samples == ref.samples == 300
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"]
    # the blocks really act: the set point ramps, the turn slows it, the integral moves
    sp = [r["state_ramp.y"] for r in ref.rows]
    assert sp[0] < sp[50] < sp[-1]
    assert len({r["state_speed_ctl.acc"] for r in ref.rows}) > 100


def test_a_connected_reset_runs_on_amaranth_as_on_fixed():
    """The integrator's optional reset input, connected (the ramp restarts while the truck turns)."""
    text = Path(DESIGN).read_text()
    old = "    inputs: {in: cruise}\n"
    assert text.count(old) == 1
    g = build_graph(parse_design_text(text.replace(old, "    inputs: {in: cruise, reset: turning}\n"), DESIGN), "star")
    assert g.blocks["ramp"].spec.inputs["reset"].source == "turning.out"
    limit = 30 * g.design.sample_period
    hw, ref = run_mission(g, "amaranth", time_limit=limit), run_mission(g, "fixed", time_limit=limit)
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.samples == 30


def test_the_check_reports_the_discretised_coefficients():
    notes = [str(r) for r in _graph().blocks["velocity_filter"].remarks]
    assert notes == [
        f"{DESIGN}:141:13: note: block 'velocity_filter' (discrete_tf): its continuous transfer function "
        "discretised by tustin with the sample period of 0.1 s is num [0.2, 0.2], den [1, -0.6] in powers of z."
    ]


def test_a_derivative_gain_in_seconds_is_divided_by_the_sample_period():
    block = _graph().blocks["speed_ctl"]
    assert block.p["kd"] == pytest.approx(0.05)
    assert block.constants["d_gain"][0] == pytest.approx(0.05 * 0.1 / (0.2 + 0.1))
    assert [str(r) for r in block.remarks] == [
        f"{DESIGN}:154:9: note: block 'speed_ctl' (pid): its kd 0.005 s is 0.05 per sample (divided by the sample "
        "period of 0.1 s); with the filter's a = tf/(tf + T) = 0.666667 its derivative gain (1 − a)·kd is "
        "0.0166667, quantised to 0.0166702 in s18.17."
    ]


def test_the_word_length_search_sees_the_new_blocks_formats():
    sp = SearchSpace(Path(DESIGN).read_text(), DESIGN, missions=("star",))
    labels = {u.label for u in sp.uses}
    assert {
        "ramp.format",
        "velocity_filter.format",
        "velocity_filter.state_format",
        "speed_ctl.format",
        "speed_ctl.acc_format",
        "speed_ctl.d_format",
    } <= labels
    knobs = {k.name: set(k.signals) for k in sp.format_knobs()}
    assert {"speed_ctl.acc"} in knobs.values()  # the integral gets a format of its own to search
    assert any({"heading_ctl.out", "heading_ctl.d1"} <= s for s in knobs.values())  # the delay line follows


def test_an_unstable_transfer_function_is_a_warning():
    text, (loc,) = edit(
        _block(
            "  - name: acc\n    type: discrete_tf\n    inputs: {in: velocity}\n    format: control\n"
            "    num: [1]\n    den: §[1, -1]\n"
        )
    )
    g = build_graph(parse_design_text(text, "rc.yaml"), "star")
    assert [str(r) for r in g.blocks["acc"].remarks] == [
        f"{loc}: warning: block 'acc' (discrete_tf): its poles lie on or outside the unit circle: the filter is "
        "not stable."
    ]


def test_anti_windup_without_an_integral_is_a_warning():
    text, (loc,) = edit(
        _block(
            "  - name: ctl\n    type: pid\n    inputs: {in: velocity}\n    format: control\n    kp: 1\n"
            "    lower: -3\n    upper: 3\n    anti_windup: §clamping\n"
        )
    )
    g = build_graph(parse_design_text(text, "rc.yaml"), "star")
    assert [str(r) for r in g.blocks["ctl"].remarks] == [
        f"{loc}: warning: block 'ctl' (pid): its anti-windup 'clamping' has no integral to act on: ki is 0."
    ]
