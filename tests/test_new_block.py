"""Adding a block type is one class and nothing else.

The class below lives only in this test: it is written to a temporary module and imported, which registers it
into ``BLOCK_TYPES``. From its ``build()`` alone come the float model, the bit-true model and the hardware
(Amaranth, and the Verilog Verilator runs), and the word-length search sees its format. The design is the
thesis' rc_truck with the filter put on the sensed velocity, before the speed error.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from blockkit import fixed_sequence, hardware_sequence, make_block, random_raw

from ugvhdl.blocks import BLOCK_TYPES
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design
from ugvhdl.wordlength import SearchSpace

TYPE = "test_lowpass"

#: The whole new block type: one module with one class (no other file of ugvhdl is touched).
BLOCK_SOURCE = textwrap.dedent(
    f'''
    """First-order low-pass filter ``y += k·(x − y)``.

    The state ``y`` is held in the block's format, and the input must arrive in it too. The output is the
    *new* value of ``y`` (the sample's own input already counts, as in ``y[n] = y[n-1] + k·(x[n] − y[n-1])``),
    so the filter adds no sample of delay. ``k`` is a per-sample constant quantised like every gain (one hard
    multiplier input by default); the sum is resized into the format with the block's ``rounding`` and
    ``overflow``.
    """

    from ugvhdl.blocks._base import Block, auto_gain_format, output_resize_params
    from ugvhdl.spec.schema import FormatRef, Number


    class LowPass(Block):
        TYPE = "{TYPE}"
        INPUTS = ("in",)
        PARAMS = {{
            **output_resize_params(default_overflow="saturate"),
            "format": FormatRef(),  # required here: it is the state's format and the input's
            "k": Number(positive=True, maximum=1.0),
            "gain_format": FormatRef(required=False, default=None),
        }}
        INPUT_FORMAT_PARAM = "format"
        GAIN_FORMATS = ("gain_format",)

        def infer(self, in_formats):
            self.in_formats = dict(in_formats)
            fmt = self.p["format"]
            self.kfmt = self.p["gain_format"] or auto_gain_format(self.p["k"], self.gain_width)
            self.constant("k", self.p["k"], self.kfmt, zero_means="the filter's output never moves")
            self.out_formats = {{"out": fmt}}
            return self.out_formats

        def build(self, dp, ins):
            y = dp.state("y", self.p["format"])
            step = ((ins["in"] - y).named("diff") * self.const(dp, "k")).named("step")
            y_next = self.resize_out(dp, (y + step).named("sum"))
            dp.update("y", y_next)
            dp.output("out", y_next)
    '''
)

K = 0.3  # per sample: a time constant of about 0.28 s at the design's 0.1 s sample period
FILTER = f"""  - name: velocity_filter      # the new block type: the sensed velocity, low-pass filtered
    type: {TYPE}
    inputs: {{in: velocity}}
    format: control
    k: {K}
"""


@pytest.fixture(scope="module")
def lowpass(tmp_path_factory):
    """The block class, imported from a module written for this test; unregistered again afterwards."""
    assert TYPE not in BLOCK_TYPES
    path = tmp_path_factory.mktemp("newblock") / "test_lowpass_block.py"
    path.write_text(BLOCK_SOURCE)
    spec = importlib.util.spec_from_file_location("test_lowpass_block", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        assert BLOCK_TYPES[TYPE] is module.LowPass
        yield module.LowPass
    finally:
        BLOCK_TYPES.pop(TYPE, None)
        sys.modules.pop(spec.name, None)
        _graph.cache_clear()
        _fixed_run.cache_clear()


def design_text() -> str:
    """rc_truck with the filter between the velocity sensor and the speed error."""
    text = Path("designs/rc_truck.yaml").read_text()
    anchor = "  - name: speed_error\n"
    old = "inputs: {a: speed_setpoint, b: velocity}"
    assert text.count(anchor) == 1 and text.count(old) == 1
    text = text.replace(anchor, FILTER + anchor)
    return text.replace(old, "inputs: {a: speed_setpoint, b: velocity_filter}")


@pytest.fixture(scope="module")
def design_path(lowpass, tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("newblock_design") / "rc_truck_filtered.yaml"
    p.write_text(design_text())
    return p


@functools.cache
def _graph(path: Path, mission: str):
    return build_graph(load_design(path), mission)


@functools.cache
def _fixed_run(path: Path, mission: str):
    return run_mission(_graph(path, mission), "fixed")


def _raw_columns(run) -> list[str]:
    return [k for k in run.rows[0] if k.startswith(("in_", "out_", "state_"))]


def _raw(rows, keys) -> list[list[int]]:
    return [[r[k] for k in keys] for r in rows]


def test_a_second_class_of_the_same_type_is_refused(lowpass):
    """Why the fixture unregisters the type: the registry takes each ``TYPE`` once."""
    with pytest.raises(TypeError, match=f"Two block classes have the type '{TYPE}'"):
        type("Again", (lowpass,), {"TYPE": TYPE})
    assert BLOCK_TYPES[TYPE] is lowpass


# --- the block alone ------------------------------------------------------------------------------------------


def _oracle(block, x: np.ndarray) -> list[int]:
    """The filter on Python integers, written from the formula (truncate, saturate), not from the datapath."""
    fmt, kfmt = block.p["format"], block.kfmt
    kraw = round(K * 2**kfmt.frac)
    y, out = 0, []
    for xi in x.tolist():
        acc = (y << kfmt.frac) + kraw * (xi - y)  # at fmt.frac + kfmt.frac fractional bits
        y = min(max(acc >> kfmt.frac, fmt.min_raw), fmt.max_raw)  # floor = truncate, then saturate
        out.append(y)
    return out


@pytest.mark.parametrize("fmt", ["s16.8", "s32.16"])
def test_block_hardware_equals_bit_true_model_on_random_inputs(lowpass, fmt):
    f = Format.parse(fmt)
    block = make_block(TYPE, {"format": fmt, "k": K}, {"in": f})
    assert block.kfmt == Format(True, 18, 17)  # auto_gain_format: one 18-bit multiplier input
    rng = np.random.default_rng(7)
    # full-scale random samples (big steps of |x - y|, the widest products), then a slow ramp the filter follows
    x = np.concatenate([random_raw(rng, f, 60), np.linspace(f.min_raw // 4, f.max_raw // 4, 40).astype(np.int64)])
    model = fixed_sequence(block, {"in": x})
    assert model["out"] == model["state.y"] == _oracle(block, x)  # the output is the new state
    hw = hardware_sequence(block, {"in": x})
    assert hw == model
    assert len(set(model["out"])) > 50


def test_block_float_model_is_within_the_quantisation_error_of_the_bit_true_one(lowpass):
    fmt = Format.parse("s32.20")
    block = make_block(TYPE, {"format": str(fmt), "k": K, "gain_format": "s24.22"}, {"in": fmt})
    rng = np.random.default_rng(11)
    xr = rng.uniform(-100.0, 100.0, 400)
    x = np.round(xr * 2**fmt.frac).astype(np.int64)
    fixed = np.array(fixed_sequence(block, {"in": x})["out"]) * fmt.resolution
    state = block.float_state(1)
    ref = []
    for xi in x * fmt.resolution:  # the float model sees the same (quantised) input values
        outs, state = block.float_step({"in": np.array([xi])}, state)
        ref.append(float(outs["out"][0]))
    ref = np.array(ref)
    # The error obeys e[n] = (1-k) e[n-1] + d[n], with |d| below one step of the format (truncation) plus the
    # quantisation of k times |x - y| (at most 200 here): so |e| <= max|d| / k.
    _wanted, kq, _f = block.constants["k"]
    bound = (fmt.resolution + abs(kq - K) * 200.0) / K
    err = np.abs(fixed - ref)
    assert err.max() <= bound
    assert err.max() > 0  # the bit-true model really is quantised
    assert bound < 1e-4


# --- a design using it ----------------------------------------------------------------------------------------


def test_the_design_builds_with_the_filter_in_the_velocity_path(design_path):
    g = _graph(design_path, "star")
    b = g.blocks["velocity_filter"]
    assert b.TYPE == TYPE
    assert b.state_formats == {"y": Format.parse("s32.16")}
    assert g.formats["velocity_filter.out"] == Format.parse("s32.16")
    assert g.blocks["speed_error"].spec.inputs["b"].source == "velocity_filter.out"
    assert b.constants["k"][0] == K


def test_float_and_fixed_complete_the_star_mission_and_agree(design_path):
    g = _graph(design_path, "star")
    ref = run_mission(g, "float")
    fixed = _fixed_run(design_path, "star")
    for run in (ref, fixed):
        s = run.summary()
        assert s["completed"], s
        assert s["waypoints_reached"] == s["waypoints_total"] == len(g.mission.x)
    # The filter is really in the loop: its state is the formula applied to the sensed speed, sample by sample,
    # and lags it while the truck accelerates.
    y = [r["state_velocity_filter.y"] for r in fixed.rows]
    v = np.array([r["in_velocity"] for r in fixed.rows])
    assert y == _oracle(g.blocks["velocity_filter"], v)
    assert all(0 < a < b for a, b in zip(y[1:5], v[1:5], strict=True))
    # Float and fixed fly the same mission: within 10 samples of each other in length (1634 both, measured),
    # and over the first 30 s within 0.1 m in the path (0.048 m measured: 1/16 m position quantisation) and
    # 0.01 m/s in speed (0.0003 measured).
    assert abs(ref.samples - fixed.samples) <= 10
    n = 300
    dx = [np.hypot(a["x"] - b["x"], a["y"] - b["y"]) for a, b in zip(ref.rows[:n], fixed.rows[:n], strict=True)]
    assert max(dx) < 0.1
    dv = [abs(a["v"] - b["v"]) for a, b in zip(ref.rows[:n], fixed.rows[:n], strict=True)]
    assert max(dv) < 0.01


def test_amaranth_equals_fixed_bit_for_bit_on_the_first_300_samples(design_path):
    g = _graph(design_path, "star")
    limit = 300 * g.design.sample_period
    hw = run_mission(g, "amaranth", time_limit=limit)
    ref = run_mission(g, "fixed", time_limit=limit)
    keys = _raw_columns(ref)
    assert "state_velocity_filter.y" in keys
    assert list(hw.rows[0]) == list(ref.rows[0])
    assert hw.samples == ref.samples == 300
    assert _raw(hw.rows, keys) == _raw(ref.rows, keys)
    assert all(isinstance(r[k], int) for r in hw.rows for k in keys)
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"]
    assert hw.summary()["bit_true_check"] == {"samples": 300, "agree": True, "first_divergence": None}


def test_verilator_equals_fixed_bit_for_bit_over_the_whole_star_mission(design_path):
    g = _graph(design_path, "star")
    hw = run_mission(g, "verilator")
    ref = _fixed_run(design_path, "star")
    keys = _raw_columns(ref)
    assert "state_velocity_filter.y" in keys
    assert list(hw.rows[0]) == list(ref.rows[0])  # every state register, the filter's too
    assert hw.samples == ref.samples
    assert _raw(hw.rows, keys) == _raw(ref.rows, keys)
    assert all(isinstance(r[k], int) for r in hw.rows for k in keys)
    assert hw.summary()["completed"]
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"]
    assert hw.summary()["bit_true_check"] == {"samples": ref.samples, "agree": True, "first_divergence": None}


# --- the word-length search -----------------------------------------------------------------------------------


def test_the_word_length_search_sees_the_filters_format(design_path):
    sp = SearchSpace(design_path.read_text(), str(design_path), missions=("star",))
    labels = [u.label for u in sp.uses]
    assert "velocity_filter.format" in labels
    comps = {tuple(u.label for u in c) for c in sp.components()}
    # The filter needs its input in its own format: the velocity gateway joins its component.
    assert ("input velocity", "velocity_filter.format") in comps
    knobs = sp.format_knobs()
    (knob,) = [k for k in knobs if "velocity_filter.format" in [u.label for u in k.uses]]
    assert knob.kind == "format" and knob.original == Format.parse("s32.16")
    # Its signals follow the knob: the gateway, the filter's output and its state register.
    assert {"velocity", "velocity_filter.out", "velocity_filter.y"} <= set(knob.signals)
    # The gain format is not searched (the 18-bit default fills one multiplier input).
    assert not any(u.label == "velocity_filter.gain_format" for u in sp.uses)
    # A block's WORDLENGTH_PARAMS (integer word-length parameters) become parameter knobs; that is being moved
    # from a table in knobs.py to the class attribute right now, so only the format knob is asserted here. The
    # filter declares none, so no parameter knob is its own:
    assert not [k for k in sp.param_knobs() if k.block == "velocity_filter"]
