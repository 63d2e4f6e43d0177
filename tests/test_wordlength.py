"""ugvhdl.wordlength: range log, format knobs, candidate evaluation, error budget, search, pools and the CLI.

The fast tests use a short variant of the thesis design (two little missions, 30 s time limit) so that a sweep
takes seconds; the whole rc_truck proposal with real synthesis is the slow test at the end.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.wordlength import (
    BudgetPoint,
    CampaignCriterion,
    DaskPool,
    LocalPool,
    SearchConfig,
    SearchSpace,
    SerialPool,
    Verdict,
    WordlengthSearch,
    YamlEditor,
    calibrate,
    default_model,
    error_budget,
    evaluate_campaign,
    evaluate_candidate,
    fly_campaign,
    int_bits_for,
    record_ranges,
    rtl_features,
)
from ugvhdl.wordlength.cost import FEATURES, _nnls, _text_features

RC_TRUCK = Path("designs/rc_truck.yaml")
TINY_MISSIONS = """missions:
  hook:
    x: [10, 10]
    y: [0, 8]
  back:
    x: [-6, -6]
    y: [2, -6]

formats:"""


def tiny_text() -> str:
    """rc_truck with two short missions and a 30 s time limit."""
    t = RC_TRUCK.read_text()
    t = re.sub(r"missions:.*?\n\nformats:", TINY_MISSIONS, t, flags=re.S)
    return re.sub(r"^time_limit: [\d.]+", "time_limit: 30.0", t, flags=re.M)


def replaced(text: str, *pairs: tuple[str, str]) -> str:
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("wl") / "tiny.yaml"
    p.write_text(tiny_text())
    return p


SMALL = SearchConfig(missions=("hook",), split=False, params=False, max_frac=8)


# --- editing the design text ----------------------------------------------------------------------------------


def test_editor_keeps_comments_and_columns_and_adds_keys():
    text = "# top\nformats:                # named\n  a: s12.4     # the a\n  b: s8.0\nports: {x: {format: a}}\n"
    ed = YamlEditor(text)
    ed.replace(("formats", "a"), "s14.10")
    ed.comment(("formats", "a"), "wordlength: s12.4 -> s14.10")
    ed.add_key(("formats",), "c", "s4.2", "new one")
    ed.replace(("ports", "x", "format"), "c")
    ed.add_key(("ports", "x"), "rounding", "round")
    ed.header(["proposed"])
    out = ed.result()
    assert out.splitlines() == [
        "# proposed",
        "# top",
        "formats:                # named",
        "  # wordlength: s12.4 -> s14.10",
        "  a: s14.10    # the a",  # the comment stays in its column
        "  b: s8.0",
        "  c: s4.2  # new one",
        "ports: {x: {format: c, rounding: round}}",
    ]
    assert yaml.safe_load(out) == {
        "formats": {"a": "s14.10", "b": "s8.0", "c": "s4.2"},
        "ports": {"x": {"format": "c", "rounding": "round"}},
    }


def test_editor_adds_a_key_to_the_last_block_of_a_list():
    text = "blocks:\n  - name: p\n    kp: 1.0\n  - name: q\n    ki: 2   # per sample\n"
    ed = YamlEditor(text)
    i = ed.block_index("q")
    ed.add_key(("blocks", i), "acc_format", "s8.4")
    out = ed.result()
    assert yaml.safe_load(out)["blocks"][1] == {"name": "q", "ki": 2, "acc_format": "s8.4"}
    assert "ki: 2   # per sample\n    acc_format: s8.4\n" in out


# --- uses and knobs -------------------------------------------------------------------------------------------


def test_coupled_uses_are_found_by_probing_the_design():
    sp = SearchSpace(RC_TRUCK.read_text(), str(RC_TRUCK))
    comps = {tuple(u.label for u in c) for c in sp.components()}
    # The planner needs x and y in its format; the heading controller needs the wrapped error in its format and
    # the steering output follows it; the PI controller likewise with its input and the motor voltage.
    assert ("input x", "input y", "planner.format") in comps
    assert ("output steering", "heading_wrap.format", "heading_ctl.format") in comps
    assert ("output motor_voltage", "speed_error.format", "speed_ctl.format") in comps
    # Free to change alone: the heading and velocity gateways, the bearing, the set point, the accumulator.
    for single in ("input heading", "input velocity", "bearing.format", "speed_setpoint.format"):
        assert (single,) in comps
    assert ("speed_ctl.acc_format",) in comps  # not written in the design: it follows 'control' until split
    knobs = {k.name: k for k in sp.format_knobs()}
    assert knobs["control_speed_ctl_acc"].signals == ("speed_ctl.acc",)
    # the planner's outputs in its format: the waypoint and the start of its segment
    assert set(knobs["position"].signals) == {
        "x",
        "y",
        "planner.x_sp",
        "planner.y_sp",
        "planner.x_from",
        "planner.y_from",
    }
    assert [k.name for k in sp.format_knobs(split=False)] == ["position", "angle", "control"]
    assert {k.name: k.levels for k in sp.param_knobs()} == {
        "bearing.iterations": tuple(range(1, 17)),
        "bearing.width": tuple(range(8, 25)),
    }


def test_candidate_text_keeps_the_design_and_splits_under_new_names():
    text = RC_TRUCK.read_text()
    sp = SearchSpace(text, str(RC_TRUCK))
    knobs = sp.format_knobs() + sp.param_knobs()
    a = {k.name: k.original_level for k in knobs}
    assert sp.text_for(knobs, a) == text  # nothing changed: not one byte
    a.update({"angle_heading": 10, "control_speed_ctl_acc": 8, "bearing.width": 18})
    new = sp.text_for(knobs, a)
    comments = [line[line.index("#") :] for line in text.splitlines() if "#" in line]
    assert all(c in new for c in comments)  # every comment of the user survives
    g = build_graph(parse_design_text(new, "x.yaml"), "star")
    assert g.formats["heading"] == Format(True, 26, 10)  # its int bits were kept: 16
    assert g.blocks["speed_ctl"].state_formats["acc"] == Format(True, 24, 8)
    assert g.blocks["bearing"].p["width"] == 18
    assert g.formats["bearing.out"] == Format(True, 32, 16)  # untouched knobs stay


# --- ranges and overflow risks --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lo", "hi", "signed", "margin", "bits"),
    [
        (-75.6, 75.0, True, 1.25, 8),  # 94.5 needs 7 magnitude bits and a sign: the thesis' 12.4 has 8 as well
        (-3.11, 3.03, True, 1.25, 3),  # 3.89 < 4
        (0.0, 5.12, True, 1.25, 4),  # 6.4 < 8
        (0.0, 18.9, True, 1.25, 6),  # 23.6 < 32
        (0.0, 4.0, True, 1.0, 4),  # exactly 4 needs 8 > 4 (4 itself would be outside s3.f)
        (0.0, 0.9, True, 1.0, 1),
        (0.0, 5.0, False, 1.0, 3),
    ],
)
def test_integer_bits_from_a_range(lo, hi, signed, margin, bits):
    assert int_bits_for(lo, hi, signed, margin) == bits
    f = Format(signed, bits + 4, 4)
    assert f.max_real >= hi * margin - f.resolution and f.min_real <= lo * margin


def test_a_format_that_overflows_in_simulation_is_reported_with_signal_and_sample(tmp_path):
    text = replaced(tiny_text(), ("velocity: {format: control}", "velocity: {format: s5.2}"))
    d = parse_design_text(text, "narrow.yaml")
    graphs = {m: build_graph(d, m) for m in d.missions}
    log = record_ranges(graphs)
    assert list(log.overflows) == ["velocity"]
    o = log.overflows["velocity"]
    # The first sample where the float speed is above s5.2's largest value, 3.75 m/s:
    rows = run_mission(graphs["hook"], "float").rows
    first = next(r["sample"] for r in rows if r["v"] > 3.75)
    assert (o.mission, o.sample, o.format) == ("hook", first, Format(True, 5, 2))
    assert o.value > 3.75 and o.samples > 1
    assert "velocity (s5.2, -4 to 3.75)" in o.message() and f"sample {first}" in o.message()
    # ... and the command says so, and proposes a format that holds it.
    path = tmp_path / "narrow.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        [
            "wordlength",
            str(path),
            "-m",
            "hook",
            "--out",
            str(out),
            "--no-synth",
            "--no-amaranth",
            "--workers",
            "1",
            "--no-split",
            "--no-params",
            "--max-frac",
            "4",
        ],
    )
    assert r.exit_code == 0, r.output
    assert f"overflow risk in {path}: velocity" in r.output and f"at sample {first}" in r.output
    j = json.loads((out / "wordlength.json").read_text())
    (risk,) = j["overflow_risks"]["original"]
    assert (risk["signal"], risk["sample"], risk["mission"]) == ("velocity", first, "hook")
    assert j["overflow_risks"]["proposal"] == []
    knob = next(k for k in j["knobs"] if k["name"] == "fmt_s5_2_velocity")
    assert knob["int_bits"] == 4  # 5.12 m/s x 1.25 needs +-8


# --- evaluating one candidate ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_refs(tiny):
    d = parse_design_text(tiny.read_text(), str(tiny))
    log = record_ranges({m: build_graph(d, m) for m in d.missions})
    return {m: r.xy for m, r in log.references.items()}


def test_candidate_verdicts(tiny, tiny_refs):
    text = tiny.read_text()
    good = evaluate_candidate(text, str(tiny), tiny_refs, 0.5)
    assert good["valid"] and good["ok"] and good["progress"] == 1.0
    assert all(m["completed"] and m["waypoints_reached"] == 2 for m in good["missions"])
    coarse = replaced(text, ("angle: s32.16", "angle: s4.1"))  # steering in steps of 0.5 rad cannot follow
    bad = evaluate_candidate(coarse, str(tiny), tiny_refs, 0.5)
    assert bad["valid"] and not bad["ok"]
    m = bad["missions"][0]
    assert m["stopped_at"] is not None and m["max_deviation_m"] > 0.5  # stopped where it left the tolerance
    assert 0 < bad["progress"] < 1
    broken = replaced(text, ("position: s12.4", "position: s6.2"))  # the waypoint 10 m does not fit +-8
    inv = evaluate_candidate(broken, str(tiny), tiny_refs, 0.5)
    assert not inv["valid"] and "does not fit the planner's format" in inv["error"]


# --- the Monte Carlo criterion --------------------------------------------------------------------------------

MC_SENSED = """sensors:
  x: {noise: 0.3}
  y: {noise: 0.3}
  heading: {noise: 2 deg}
uncertainty:
  M: ±20%
  x0: N(0, 0.5)

formats:"""
MC = CampaignCriterion(6, 0.8, 3)  # 5 of 6 runs needed


@pytest.fixture(scope="module")
def mc_tiny(tmp_path_factory) -> Path:
    """The tiny design with noisy sensors, uncertain trucks and a 6 s time limit (its runs take 3.2-4.1 s)."""
    t = tiny_text().replace("\n\nformats:", "\n\n" + MC_SENSED, 1)
    p = tmp_path_factory.mktemp("wlmc") / "mc_tiny.yaml"
    p.write_text(re.sub(r"^time_limit: [\d.]+", "time_limit: 6.0", t, flags=re.M))
    return p


def test_campaign_criterion_decides(mc_tiny):
    text = mc_tiny.read_text()
    d = parse_design_text(text, str(mc_tiny))
    twins = {m: fly_campaign(build_graph(d, m), "float", MC, keep_xy=True) for m in d.missions}
    assert [(c.completed, xy.shape) for c, xy in twins.values()] == [(6, (6, 41, 2)), (6, (6, 37, 2))]
    refs = {m: xy for m, (_, xy) in twins.items()}

    def judge(txt: str, tolerance: float) -> list[tuple]:
        v = evaluate_campaign(txt, str(mc_tiny), refs, tolerance, MC, early_stop=False)
        return [v["ok"], v["progress"], *((c["completed"], c["succeeded"]) for c in v["campaigns"])]

    assert judge(text, 0.5) == [True, 1.0, (6, 6), (6, 6)]
    # 4 fractional bits of control: every truck still gets there, but most stray from their float twins.
    c4 = replaced(text, ("control: s32.16", "control: s32.4"))
    assert judge(c4, 0.5) == [False, 0.4, (6, 2), (6, 3)]
    assert judge(c4, math.inf) == [True, 1.0, (6, 6), (6, 6)]  # an infinite tolerance judges completion alone
    early = evaluate_campaign(c4, str(mc_tiny), refs, 0.5, MC)  # 2 runs strayed by sample 23: it cannot pass
    (c,) = early["campaigns"]
    assert (c["stopped_at"], c["failed"], c["completed"]) == (23, 2, 0)
    assert Verdict.from_json(early).why_not() == (
        "hook: by sample 23, 2 of 6 runs had strayed beyond the tolerance or diverged, more than the 1 allowed"
    )
    # None: whole volts drive the truck at half speed, and no run arrives within the 6 s.
    c0 = replaced(text, ("control: s32.16", "control: s32.0"))
    assert judge(c0, math.inf) == [False, 0.0, (0, 0), (0, 0)]
    v = evaluate_campaign(c0, str(mc_tiny), refs, math.inf, MC)
    assert len(v["campaigns"]) == 1 and v["max_deviation_m"] > 1  # the first failed mission ends the evaluation
    assert v == {**evaluate_campaign(c0, str(mc_tiny), refs, math.inf, MC), "wall_s": v["wall_s"]}  # same trucks


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((0, 0.9, 0), "The number of Monte Carlo runs must be a whole number of at least 1, not 0."),
        ((5, math.nan, 0), "The least success rate must be a number above 0 and at most 1, not nan."),
        ((5, 0.0, 0), "The least success rate must be a number above 0 and at most 1, not 0.0."),
        ((5, 1.5, -1), "The least success rate must be a number above 0 and at most 1, not 1.5. "
         "The seed must be a whole number of at least 0, not -1."),
    ],
)  # fmt: skip
def test_campaign_criterion_is_checked(args, message):
    with pytest.raises(ValueError) as e:
        CampaignCriterion(*args)
    assert str(e.value) == message
    assert (CampaignCriterion(100, 0.99).required, CampaignCriterion(7, 0.5).required) == (99, 4)
    assert CampaignCriterion(3, 1).required == 3


# --- the error budget -----------------------------------------------------------------------------------------


def test_error_budget_entries_known_by_hand():
    # Heading gain 0: the truck drives straight along x (heading 0, y 0 at every sample) toward a waypoint it
    # never reaches. Then the path does not depend on x, y or the heading: quantising them changes nothing.
    # The speed loop and the motor are linear and start at rest, so every state is proportional to the set point:
    # the set point 5.3 rounded into s4.0 (to 5) scales x(t) by 5/5.3, and the error is 0.3/5.3 of the distance.
    text = replaced(
        tiny_text(),
        ("    kp: 1.0\n", "    kp: 0.0\n"),
        ("    format: control\n    value: 5.0", "    format: s4.0\n    value: 5.3"),
        ("time_limit: 30.0", "time_limit: 10.0"),
    )
    text = re.sub(r"missions:.*?\n\nformats:", "missions:\n  far: {x: [100], y: [0]}\n\nformats:", text, flags=re.S)
    d = parse_design_text(text, "hand.yaml")
    graphs = {"far": build_graph(d, "far")}
    log = record_ranges(graphs)
    ref = log.references["far"].xy
    assert np.all(ref[:, 1] == 0.0) and ref[-1, 0] > 40
    points = [
        BudgetPoint("position", ("x", "y", "planner.x_sp", "planner.y_sp")),
        BudgetPoint("heading", ("heading",)),
        BudgetPoint("set point", ("speed_setpoint.out",)),
        BudgetPoint("control", ("speed_error.out", "speed_ctl.out")),
    ]
    e = {x.name: x.error_m["far"] for x in error_budget(graphs, {"far": ref}, points)}
    assert e["position"] == 0.0
    assert e["heading"] == 0.0
    assert e["set point"] == pytest.approx(0.3 / 5.3 * ref[-1, 0], rel=1e-9)
    assert e["control"] > 0.0


# --- cost model -----------------------------------------------------------------------------------------------


def test_cost_features_count_multipliers_like_yosys_and_the_fit_recovers_a_linear_law():
    g = build_graph(parse_design_text(RC_TRUCK.read_text(), str(RC_TRUCK)), "star")
    f = rtl_features(g)
    # 32x16 and 32x10 bit products in the PI controller take two MULT18X18 each, the planner's 13-bit squares one
    # each, and the heading gain 1.0 is a shift: 6, as synth_xilinx maps them.
    assert f["mults"] == 6
    rng = np.random.default_rng(3)
    truth = {k: float(v) for k, v in zip(FEATURES, rng.uniform(0.1, 2.0, len(FEATURES)), strict=True)}
    samples = []
    for _ in range(14):
        feats = {k: float(rng.uniform(100, 3000)) for k in FEATURES}
        samples.append((feats, sum(truth[k] * feats[k] for k in FEATURES) + 40.0))
    m = calibrate(samples)
    assert m.calibration["leave_one_out_max_rel_error"] < 1e-6
    assert all(m.coef[k] == pytest.approx(truth[k], rel=1e-6) for k in FEATURES)
    assert m.const == pytest.approx(40.0, rel=1e-4)
    x = _nnls(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([2.0, -3.0]))
    assert x.tolist() == [2.0, 0.0]  # never negative
    est = default_model().estimate(g)
    assert est.mults == 6 and est.luts > 0


def _rtlil(cells: str, connects: str = "") -> str:
    return f"module \\block\n{cells}{connects}end\n"


def _cell(kind: str, name: str, width: int, **conn: str) -> str:
    lines = [f"  cell {kind} {name}", f"    parameter \\Y_WIDTH {width}", f"    parameter \\WIDTH {width}"]
    lines += [f"    connect \\{k} {v}" for k, v in conn.items()]
    return "\n".join([*lines, "  end", ""])


def test_cost_features_see_an_adder_subtractor_through_the_named_wires_of_its_ops():
    """Each op's value has a named wire (``connect \\name $n``): the idiom is found through such aliases, and
    only when the sum and the difference are of the same operands."""
    add = _cell("$add", "$1", 9, A="\\x [7:0]", B="\\y [7:0]", Y="$10")
    sub = _cell("$sub", "$2", 9, A="\\x [7:0]", B="\\y [7:0]", Y="$11")
    mux = _cell("$mux", "$3", 9, S="\\up [0]", A="\\diff [8:0]", B="\\sum [8:0]", Y="\\out")
    aliases = "connect \\sum $10\nconnect \\diff $11 [8:0]\n"
    f = _text_features(_rtlil(add + sub + mux, aliases))
    assert (f["addsub"], f["add"], f["sub"], f["mux"]) == (9, 0, 0, 0)
    other = _cell("$sub", "$2", 9, A="\\x [7:0]", B="\\z [7:0]", Y="$11")  # x + y against x - z: no idiom
    f = _text_features(_rtlil(add + other + mux, aliases))
    assert (f["addsub"], f["add"], f["sub"], f["mux"]) == (0, 9, 9, 9)


def test_cost_features_count_each_cordic_stage_as_adder_subtractors():
    """Every multiplexer of the CORDIC block that chooses between an adder and a subtractor is one add/sub."""
    from amaranth.back import rtlil

    from ugvhdl.ops.schedule import is_addsub, negated_arm
    from ugvhdl.rtl.controller import block_hardware
    from ugvhdl.wordlength.cost import _CELL, _CONNECT, _PARAM, _wires

    g = build_graph(parse_design_text(RC_TRUCK.read_text(), str(RC_TRUCK)), "star", architecture="parallel")
    hw = block_hardware(g, "bearing", False)
    ports = [hw.valid, *(s.as_value() for s in hw.ins.values()), *(s.as_value() for s in hw.outs.values())]
    text = rtlil.convert(hw, name="block", ports=ports, emit_src=False)
    cells = [
        (m.group(1), dict(_PARAM.findall(m.group(2))), dict(_CONNECT.findall(m.group(2)))) for m in _CELL.finditer(text)
    ]
    kind_of = {w: k for k, _, c in cells for w in _wires(c.get("Y", ""))}
    pairs = [
        int(p["WIDTH"])
        for k, p, c in cells
        if k == "$mux" and {kind_of.get(w) for w in _wires(c["A"]) | _wires(c["B"])} == {"$add", "$sub"}
    ]
    # The emitter builds a sum-or-difference (and a value-or-its-negation) in one cycle as one carry chain
    # (an $add of an operand XOR the mode bit): counted as the same add/sub.
    b = g.blocks["bearing"]
    cyc = b.schedule.cycle
    fused = [
        o.fmt.width
        for o in b.datapath.live()
        if (is_addsub(o) and all(cyc[a.index] == cyc[o.index] for a in o.args[1:]))
        or (negated_arm(o) is not None and cyc[o.args[negated_arm(o)].index] == cyc[o.index])
    ]
    assert len(pairs) + len(fused) >= 3 * 10  # x, y and z of each of the (at least ten) stages
    assert _text_features(text)["addsub"] == sum(pairs) + sum(fused)


# --- the search -----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def serial_search(tiny):
    s = WordlengthSearch(tiny.read_text(), str(tiny), SearchConfig(**vars(SMALL)), default_model(), SerialPool())
    return s, s.run()


def test_search_finds_a_cheaper_passing_proposal_that_no_single_bit_less_passes(serial_search):
    s, r = serial_search
    assert r.feasible and not r.interrupted and r.best.verdict.ok
    assert r.best.verdict.max_deviation_m <= 0.5
    original = {k.name: k.original_level for k in r.knobs}
    assert r.best.cost.cost < s.cost(original).cost
    # The proposal is the cheapest passing candidate evaluated, and the descent ended there: every one-bit-smaller
    # neighbour was evaluated and fails or is not cheaper (the cost model need not be monotone in word length).
    passing = [e for e in r.evaluations if e.verdict.ok]
    assert r.best.cost.cost == min(e.cost.cost for e in passing)
    for k in r.knobs:
        i = k.levels.index(r.best.assignment[k.name])
        if i > 0:
            down = {**r.best.assignment, k.name: k.levels[i - 1]}
            ev = s._cache[tuple(sorted(down.items()))]
            assert not ev.verdict.ok or ev.cost.cost >= r.best.cost.cost
    # Integer bits came from the float ranges: the tiny missions stay within +-12 m.
    assert next(k for k in r.knobs if k.name == "position").int_bits == 5


def test_ctrl_c_in_a_campaign_stops_the_search(mc_tiny, monkeypatch):
    """A Ctrl-C inside a candidate's campaign ends the search (the campaign does not pass it off as a result)."""
    import ugvhdl.montecarlo.campaign as campaign

    calls = []
    fly = campaign.run_mission

    def interrupted_third(*args, **kw):
        calls.append(1)
        if len(calls) == 3:  # the float campaign, the high-precision start, then the first floor candidate
            raise KeyboardInterrupt
        return fly(*args, **kw)

    monkeypatch.setattr(campaign, "run_mission", interrupted_third)
    config = SearchConfig(**{**vars(SMALL), "campaign": MC})
    r = WordlengthSearch(mc_tiny.read_text(), str(mc_tiny), config, default_model(), SerialPool()).run()
    assert r.interrupted and len(calls) == 3
    assert [e.phase for e in r.evaluations] == ["high"] and r.best.verdict.ok


def test_ctrl_c_keeps_the_results_so_far(tiny):
    seen = []

    def stop_after_five(e):
        if e.get("evaluations", 0) >= 5:
            raise KeyboardInterrupt
        seen.append(e)

    s = WordlengthSearch(
        tiny.read_text(), str(tiny), SearchConfig(**vars(SMALL)), default_model(), SerialPool(), stop_after_five
    )
    r = s.run()
    assert r.interrupted and "interrupted" in r.message
    assert len(r.evaluations) == 5
    assert r.feasible and r.best.verdict.ok  # at least the high-precision start passed


@pytest.mark.parametrize("kind", ["local", "dask"])
def test_sweeps_in_worker_processes_and_on_a_dask_cluster_give_the_serial_answer(kind, tiny, serial_search):
    _, expected = serial_search
    if kind == "local":
        pool = LocalPool(2)
        cluster = None
    else:
        from distributed import LocalCluster

        cluster = LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
        pool = DaskPool(cluster.scheduler_address)
    try:
        s = WordlengthSearch(tiny.read_text(), str(tiny), SearchConfig(**vars(SMALL)), default_model(), pool)
        r = s.run()
        if kind == "dask":
            assert pool.workers == 2
            assert "127.0.0.1" in pool.describe()
    finally:
        pool.close()
        if cluster is not None:
            cluster.close()
    assert r.best.assignment == expected.best.assignment
    assert len(r.evaluations) == len(expected.evaluations)


# --- the command ----------------------------------------------------------------------------------------------


def test_cli_writes_proposal_json_and_report(tiny, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        [
            "wordlength",
            str(tiny),
            "--mission",
            "hook",
            "--tolerance",
            "0.5",
            "--out",
            str(out),
            "--no-synth",
            "--workers",
            "1",
            "--no-split",
            "--no-params",
            "--max-frac",
            "8",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "wordlength: proposal passes" in r.output
    proposed = (out / "proposed.yaml").read_text()
    assert proposed.startswith("# wordlength: formats proposed by 'ugvhdl wordlength' for the missions hook")
    d = parse_design_text(proposed, "proposed.yaml")
    j = json.loads((out / "wordlength.json").read_text())
    for k in j["knobs"]:
        assert str(d.formats[k["name"]]) == k["new"]
        if k["new"] != k["old"]:
            assert f"# wordlength: {k['old']} -> {k['new']}" in proposed
    assert j["feasible"] and j["ok"] and not j["interrupted"]
    assert j["deviation"]["amaranth_equals_fixed"] == {"hook": True}
    v = j["deviation"]["proposal"]
    assert v["fixed"]["hook"]["ok"] and v["amaranth"]["hook"]["ok"]
    assert v["amaranth"]["hook"]["max_deviation_m"] == v["fixed"]["hook"]["max_deviation_m"] <= 0.5
    entries = j["error_budget"]["entries"]
    assert {e["knob"] for e in entries} == {"position", "angle", "control"}
    assert sum(e["share"] for e in entries) == pytest.approx(1.0, abs=1e-3)
    report = (out / "report.md").read_text()
    assert "## Before and after" in report and "## Quantisation error budget" in report


def test_cli_user_mistakes(tiny, tmp_path):
    run = CliRunner().invoke
    r = run(cli, ["wordlength", str(tiny), "-m", "nowhere", "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "the design has no mission 'nowhere'; it has hook, back." in r.output
    r = run(cli, ["wordlength", str(tiny), "--tolerance", "0", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "--tolerance" in r.output
    assert not (tmp_path / "o").exists()


def test_cli_searches_by_the_monte_carlo_criterion(mc_tiny, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        ["wordlength", str(mc_tiny), "-m", "hook", "--runs", "6", "--min-success", "0.8", "--seed", "3",
         "--out", str(out), "--no-synth", "--no-amaranth", "--workers", "1", "--no-split", "--no-params",
         "--max-frac", "8"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert (
        "Monte Carlo runs completed within 0.5 m of their float twins: hook 5/6 (float 6 completed) (at least 5 "
        "needed)" in r.output
    )
    j = json.loads((out / "wordlength.json").read_text())
    assert j["config"]["criterion"] == "montecarlo"
    assert j["config"]["montecarlo"] == {"runs": 6, "min_success": 0.8, "seed": 3, "required": 5}
    assert {k["name"]: k["new"] for k in j["knobs"]} == {"position": "s9.4", "angle": "s6.3", "control": "s11.5"}
    mc = j["montecarlo"]
    assert (mc["float"]["hook"]["completed"], mc["proposal"]["hook"]["succeeded"]) == (6, 5)
    assert mc["original"]["hook"]["ok"] and j["ok"]
    # The criterion decided the search: each one-bit-smaller neighbour of the proposal was flown and failed it, or
    # passed it but is not cheaper (the cost model need not be monotone in word length).
    seen = {tuple(sorted(e["formats"].items())): e for e in j["evaluations"]}
    best = {k["name"]: k["new"] for k in j["knobs"]}
    here = seen[tuple(sorted(best.items()))]
    failed = 0
    for name, fmt in best.items():
        width, frac = map(int, re.fullmatch(r"s(\d+)\.(\d+)", fmt).groups())
        if frac == 0:
            continue
        down = seen[tuple(sorted({**best, name: f"s{width - 1}.{frac - 1}"}.items()))]
        if down["ok"]:
            assert down["cost"]["cost"] >= here["cost"]["cost"]
        else:
            failed += 1
            assert down["succeeded"]["hook"] < 5 and down["stopped_at"]["hook"] is not None
    assert failed >= 1  # at least one bit less is refused by the criterion itself
    assert here["succeeded"] == {"hook": 5}
    proposed = (out / "proposed.yaml").read_text()
    assert proposed.startswith(
        "# wordlength: formats proposed by 'ugvhdl wordlength' for the missions hook, each completing at least 5 "
        "of 6 Monte Carlo runs (seed 3)\n# within 0.5 m of their float twins"
    )
    report = (out / "report.md").read_text()
    assert "Monte Carlo criterion: at least 5 of 6 runs per mission (seed 3) completed and within 0.5 m" in report
    assert "| Monte Carlo runs completed within the tolerance (fixed) (float: hook 6/6) |" in report


def test_cli_campaign_that_cannot_pass_at_high_precision(mc_tiny, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        ["wordlength", str(mc_tiny), "-m", "hook", "--runs", "6", "--min-success", "0.8", "--seed", "3",
         "--tolerance", "1e-9", "--out", str(out), "--no-synth", "--no-amaranth", "--workers", "1"],
    )  # fmt: skip
    assert r.exit_code == 3, r.output
    assert (
        "wordlength: no proposal: even at high precision the design does not pass (hook: by sample 2, 6 of 6 runs "
        "had strayed beyond the tolerance or diverged, more than the 1 allowed); no word length can: check the "
        "tolerance (noisy sensors can take a run far from its float twin; a large --tolerance, up to 1000 m, judges "
        "little but completion), "
        f"the least success rate, the missions and the blocks' own precision (gains, CORDIC); wrote {out}"
    ) in r.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--runs", "5", "--min-success", "nan"],
         "Invalid value for '--min-success': nan is not a finite number in the range 0<x<=1."),
        (["--runs", "5", "--min-success", "0"],
         "Invalid value for '--min-success': 0.0 is not in the range 0<x<=1."),
        (["--runs", "5", "--min-success", "1.01"],
         "Invalid value for '--min-success': 1.01 is not in the range 0<x<=1."),
        (["--runs", "0"], "Invalid value for '--runs': 0 is not in the range 1<=x<=10000."),
        (["--min-success", "0.9"], "--min-success and --seed need --runs (the Monte Carlo criterion's runs per "
         "mission)."),
        (["--runs", "5", "--seed", "-1"], "Invalid value for '--seed': -1 is not in the range x>=0."),
    ],
)  # fmt: skip
def test_cli_monte_carlo_criterion_mistakes(mc_tiny, tmp_path, args, message):
    r = CliRunner().invoke(cli, ["wordlength", str(mc_tiny), "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2
    assert message in " ".join(r.output.split()), r.output
    assert not (tmp_path / "o").exists()


def test_sigint_stops_the_command_cleanly_and_keeps_the_best_so_far(tiny, tmp_path):
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "ugvhdl.cli",
        "wordlength",
        str(tiny),
        "--out",
        str(out),
        "--no-synth",
        "--no-amaranth",
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:
        if "fewest bits per format" in line:  # the high-precision start has passed
            break
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    j = json.loads((out / "wordlength.json").read_text())
    assert j["interrupted"] and j["feasible"]
    assert "proposal" in stdout and (out / "proposed.yaml").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    assert os.path.isdir(out)


# --- the thesis design, the whole way (slow: ~3 min) -----------------------------------------------------------


@pytest.mark.slow(minutes=6)
def test_rc_truck_proposal_meets_the_issue(tmp_path):
    from ugvhdl.wordlength import propose, write_outputs

    p = propose(RC_TRUCK, SearchConfig(tolerance=0.5), workers=2)
    write_outputs(p, tmp_path)
    assert p.ok and not p.interrupted
    for backend in ("fixed", "amaranth"):
        for m in ("star", "double_loop"):
            r = p.verification[backend][m]
            assert r.completed and r.waypoints_reached == r.waypoints_total
            assert r.max_deviation_m <= 0.5
    assert p.bit_exact == {"star": True, "double_loop": True}
    for target in ("xc3s1400an-4", "xc2vp30-7"):
        assert p.synthesis["after"][target]["luts"] < p.synthesis["before"][target]["luts"]
    assert math.isfinite(sum(e.worst_m for e in p.budget))


# --- issue 22, item 12: a proposal loads where it is written ---------------------------------------------------

#: designs/lib/bearing.yaml one `use:` deeper: lib/bearing.yaml reads lib/deep/bearing.yaml.
BEARING_WRAP = """\
ugvhdl: 1
subsystem: bearing_wrap
params: {fmt: , iterations: 16, width: 24}
inputs: [xs, ys, x, y]
outputs: {out: inner}
blocks:
  - name: inner
    use: deep/bearing.yaml
    inputs: {xs: xs, ys: ys, x: x, y: y}
    params: {fmt: $fmt, iterations: $iterations, width: $width}
"""


def _expr_project(root: Path, use: str = "lib/bearing.yaml") -> Path:
    """rc_truck_expr with the tiny missions as root/proj/design.yaml; its bearing two files deep at ``use``."""
    t = Path("designs/rc_truck_expr.yaml").read_text()
    t = re.sub(r"missions:.*?\n\nformats:", TINY_MISSIONS, t, flags=re.S)
    t = replaced(
        re.sub(r"^time_limit: [\d.]+", "time_limit: 30.0", t, flags=re.M), ("use: lib/bearing.yaml", f"use: {use}")
    )
    design = root / "proj" / "design.yaml"
    lib = design.parent / Path(use).parent
    (lib / "deep").mkdir(parents=True)
    design.write_text(t)
    (design.parent / use).write_text(BEARING_WRAP)
    (lib / "deep" / "bearing.yaml").write_text(Path("designs/lib/bearing.yaml").read_text())
    return design


def _raw_rows(g) -> list[list[int]]:
    """Every sample's raw inputs, outputs and state registers on the fixed backend."""
    run = run_mission(g, "fixed")
    keys = [k for k in run.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert keys
    return [[r[k] for k in keys] for r in run.rows]


def test_cli_proposal_of_a_design_with_subsystem_files_loads_where_it_is_written(tmp_path):
    design = _expr_project(tmp_path)
    out = tmp_path / "W"
    args = ["--mission", "hook", "--no-synth", "--no-amaranth", "--workers", "1", "--no-split", "--no-params"]
    r = CliRunner().invoke(cli, ["wordlength", str(design), "--out", str(out), "--max-frac", "8", *args])
    assert r.exit_code == 0, r.output
    proposed = (out / "proposed.yaml").read_text()
    assert "    use: lib/bearing.yaml\n" in proposed  # as the user wrote it: it may be copied back over the design
    for rel in ("lib/bearing.yaml", "lib/deep/bearing.yaml"):
        assert (out / rel).read_bytes() == (design.parent / rel).read_bytes()
    assert sorted(json.loads((out / ".ugvhdl-output.json").read_text())["files"]) == [
        "lib/bearing.yaml", "lib/deep/bearing.yaml", "proposed.yaml", "report.md", "wordlength.json",
    ]  # fmt: skip
    c = CliRunner().invoke(cli, ["check", str(out / "proposed.yaml")])
    assert c.exit_code == 0, c.output
    # the fixed trace where it is written is the one the search verified (the proposal read beside the design)
    here = build_graph(load_design(out / "proposed.yaml"), "hook")
    verified = build_graph(parse_design_text(proposed, str(design)), "hook")
    rows = _raw_rows(here)
    assert rows == _raw_rows(verified)
    j = json.loads((out / "wordlength.json").read_text())
    assert j["deviation"]["proposal"]["fixed"]["hook"]["samples"] == len(rows)


def test_a_proposal_whose_subsystem_file_lies_outside_the_design_folder_gets_its_uses_rewritten(tmp_path):
    from types import SimpleNamespace

    from ugvhdl.wordlength.report import relocated

    design = _expr_project(tmp_path, use="../shared/bearing.yaml")
    d = load_design(design)
    p = SimpleNamespace(path=str(design), text=design.read_text(), files={f: Path(f).read_bytes() for f in d.files})
    text, copies = relocated(p)
    assert sorted(copies) == ["subsystems/shared/bearing.yaml", "subsystems/shared/deep/bearing.yaml"]
    assert text == p.text.replace("use: ../shared/bearing.yaml", "use: subsystems/shared/bearing.yaml")
    out = tmp_path / "W"
    for rel, data in copies.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)
    (out / "proposed.yaml").write_text(text)
    assert _raw_rows(build_graph(load_design(out / "proposed.yaml"), "hook")) == _raw_rows(build_graph(d, "hook"))
