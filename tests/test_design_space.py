"""The design-space report of ``ugvhdl build``: every architecture tried, its figures, the one chosen and why.

Built into tmp_path from a small design (``tests/data/bearing_only.yaml``: one short CORDIC, one target) and
checked on the files, as LiteX tests its builds; the choices of mixed designs are checked without synthesis.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.back import design_space as ds
from ugvhdl.cli import cli
from ugvhdl.ir import build_graph
from ugvhdl.spec import load_design

DATA = Path(__file__).parent / "data"
SMALL = DATA / "bearing_only.yaml"
TARGET = "xc2vp30-7"


def auto_reason(cycles: int, blocks: str = "'bearing'") -> str:
    """What the report says when auto took the serial CORDIC, the word for word sentence (its cycles and their
    share of the 10^7 cycles of a 0.1 s sample at 100 MHz are the schedule's, so they come from the report)."""
    return (
        f"With 'architecture: auto', {blocks} gets its smallest form (serial): the controller then takes {cycles} "
        f"cycles from start to done, {ds._pct(cycles / 10**7)} of the sample period, within the 1 % (100000 "
        "cycles) that auto allows."
    )


OVERRIDE_REASON = (
    "--architecture parallel asks for the parallel form of every block that has a choice ('bearing'), over what "
    "the design asks for."
)


#: What each build printed, by its output folder.
STDOUT: dict[Path, str] = {}


def _build(out: Path, design: Path = SMALL, *extra: str) -> dict:
    res = CliRunner().invoke(cli, ["build", str(design), "-t", TARGET, "--out", str(out), *extra])
    assert res.exit_code == 0, res.output
    STDOUT[out] = res.output
    return json.loads((out / TARGET / "report.json").read_text())


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    base = tmp_path_factory.mktemp("space")
    return {
        "auto": _build(base / "auto"),
        "parallel": _build(base / "parallel", SMALL, "--architecture", "parallel"),
        "base": base,
    }


def _reason(text: str, label: str) -> str:
    """The reason paragraph of a report.txt (its wrapped lines joined)."""
    lines = text.split(f"  Why {label}: ")[1].splitlines()
    para = [lines[0]]
    for line in lines[1:]:
        if not line.startswith("    "):
            break
        para.append(line)
    return " ".join(" ".join(para).split())


def _rows(report: dict) -> dict[str, dict]:
    return {r["architecture"]: r for r in report["design_space"]}


def _main(report: dict) -> dict:
    """The report's main figures in the design_space fields."""
    res, t = report["resources"], report["timing"]
    return {
        "luts": res["luts"],
        "ffs": res["ffs"],
        "mults": res["mults"],
        "slices_est": res["slices_est"],
        "fmax_mhz": t["fmax_mhz"],
        "worst_slack_ns": t["worst_slack_ns"],
        "meets_clock": t["meets_clock"],
        "cycles_to_done": report["latency_cycles"],
    }


def _pick(row: dict) -> dict:
    return {k: row[k] for k in _main({"resources": row, "timing": row, "latency_cycles": row["cycles_to_done"]})}


def test_table_lists_both_candidates_consistent_with_their_own_builds(builds):
    auto, par = _rows(builds["auto"]), _rows(builds["parallel"])
    assert list(auto) == ["parallel", "serial", "shared"] == list(par)
    # each row is what that architecture's own build reports as its main figures
    assert _pick(auto["serial"]) == _main(builds["auto"])
    assert _pick(auto["parallel"]) == _main(builds["parallel"])
    assert _pick(par["serial"]) == _main(builds["auto"])
    # and the two are really different controllers
    assert auto["parallel"]["cycles_to_done"] < auto["serial"]["cycles_to_done"]
    assert auto["parallel"]["luts"] != auto["serial"]["luts"]
    # shared: the whole controller one datapath on one multiplier, its CORDIC serial
    assert auto["shared"]["mults"] <= 1 and auto["shared"]["cycles_to_done"] >= auto["parallel"]["cycles_to_done"]
    for r in auto.values():
        assert r["blocks"] == {"bearing": "serial" if r["architecture"] == "shared" else r["architecture"]}
        assert r["sample_share"] == r["cycles_to_done"] / r["cycles_per_sample"]
        assert r["mult_unit"] == "MULT18X18" and r["packed_unit"] == "slices" and r["error"] is None


def test_chosen_row_and_reason(builds):
    auto, par = _rows(builds["auto"]), _rows(builds["parallel"])
    assert [a for a, r in auto.items() if r["chosen"]] == ["serial"]
    assert [a for a, r in par.items() if r["chosen"]] == ["parallel"]
    auto_text = auto_reason(builds["auto"]["latency_cycles"])
    assert builds["auto"]["design_space_reason"] == auto_text
    assert builds["parallel"]["design_space_reason"] == OVERRIDE_REASON
    text = (builds["base"] / "auto" / TARGET / "report.txt").read_text()
    r = auto["serial"]
    row = next(line for line in text.splitlines() if line.startswith("  * serial"))
    assert row.split()[2:10] == [
        str(r["luts"]),
        str(r["ffs"]),
        str(r["mults"]),
        str(r["slices_est"]),
        f"{r['fmax_mhz']:.1f}",
        f"{r['worst_slack_ns']:+.3f}",
        str(r["cycles_to_done"]),
        ds._pct(r["sample_share"]).split()[0],
    ]
    assert row.split()[-1] == str(r["area"])
    assert "    parallel " in text
    assert _reason(text, "serial") == auto_text
    ptext = (builds["base"] / "parallel" / TARGET / "report.txt").read_text()
    assert _reason(ptext, "parallel") == OVERRIDE_REASON
    # the parallel build says what the table shows: serial is the smaller one
    serial = _rows(builds["parallel"])["serial"]
    assert serial["area"] == serial["luts"] + serial["ffs"] + 324 * serial["mults"]  # no block RAM
    assert f"  On this target, serial is smaller (area {serial['area']} against {par['parallel']['area']})" in ptext
    # the summary line names the alternative briefly
    p, sh = auto["parallel"], auto["shared"]
    line = next(x for x in STDOUT[builds["base"] / "auto"].splitlines() if x.startswith(f"  {TARGET}:"))
    assert line.endswith(
        f" [serial; parallel: {p['luts']} LUTs, {p['cycles_to_done']} cycles, {p['fmax_mhz']:.1f} MHz"
        f"; shared: {sh['luts']} LUTs, {sh['cycles_to_done']} cycles, {sh['fmax_mhz']:.1f} MHz]"
    )
    # only the chosen design's Verilog is written
    files = sorted(p.name for p in (builds["base"] / "auto").iterdir())
    assert files == [".ugvhdl-output.json", "bearing_only.v", "design.json", TARGET]


def test_build_is_deterministic(builds, tmp_path, uncached_synthesis):
    _build(tmp_path / "again")
    for name in ("report.json", "report.txt", "timing_histogram.png"):
        assert (tmp_path / "again" / TARGET / name).read_bytes() == (
            builds["base"] / "auto" / TARGET / name
        ).read_bytes()
    assert (tmp_path / "again" / "bearing_only.v").read_bytes() == (
        builds["base"] / "auto" / "bearing_only.v"
    ).read_bytes()


def test_design_without_choices_has_one_row(tmp_path):
    # the bearing design with a P controller on x instead of its CORDIC: no block has a choice
    text = SMALL.read_text().replace(
        "    type: atan2\n    inputs: {y: y, x: x}\n    format: angle\n    iterations: 6\n    width: 14\n",
        "    type: p_controller\n"
        "    inputs: {in: {from: x, format: angle, rounding: truncate, overflow: saturate}}\n"
        "    format: angle\n    kp: 0.25\n    limit: 30 deg\n",
    )
    assert "atan2" not in text
    report = _build(tmp_path / "one", _design(tmp_path, text))
    (row,) = report["design_space"]
    assert row["architecture"] == "single" and row["chosen"] and row["blocks"] == {}
    assert _pick(row) == _main(report)
    assert report["design_space_reason"] == (
        "No block of the design has a choice of hardware form, so there is one candidate."
    )
    assert report["design_space_explored"]


def _design(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "d.yaml"
    path.write_text(text)
    return path


SECOND = """  - name: again
    type: atan2
    inputs: {y: x, x: y}
    format: angle
    iterations: 6
    width: 14
    architecture: parallel
"""


def test_mixed_choice_is_a_third_candidate(tmp_path):
    text = SMALL.read_text() + SECOND
    g = build_graph(load_design(_design(tmp_path, text)), targets=(TARGET,))
    cands = ds.candidates(g)
    assert [c.label for c in cands] == ["parallel", "serial", "shared", "mixed"]
    assert [c.chosen for c in cands] == [False, False, False, True]
    assert cands[3].forms == {"bearing": "serial", "again": "parallel"}
    assert cands[2].forms == {"bearing": "serial", "again": "serial"} and cands[2].graph.shared is not None
    assert all(c.graph is not None for c in cands)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "architecture: parallel" in t)
    auto = auto_reason(g.cycles_to_done)
    assert ds.choice_reason(g, None, cands) == (
        f"Block 'again' asks for parallel itself ('architecture: parallel', line {line}); {auto[0].lower()}{auto[1:]}"
    )
    assert [c.label for c in ds.candidates(g, explore=False)] == ["mixed"]
    # the override makes every block parallel: the parallel candidate is the chosen one, and no third
    gp = build_graph(load_design(_design(tmp_path, text)), targets=(TARGET,), architecture="parallel")
    assert [(c.label, c.chosen) for c in ds.candidates(gp)] == [
        ("parallel", True),
        ("serial", False),
        ("shared", False),
    ]


def test_design_key_and_fastest_form_reasons(tmp_path):
    text = SMALL.read_text().replace("sample_period: 0.1", "sample_period: 0.1\narchitecture: parallel")
    g = build_graph(load_design(_design(tmp_path, text)))
    assert ds.choice_reason(g, None, ds.candidates(g)) == (
        "The design asks for parallel ('architecture: parallel', line 7) for 'bearing'."
    )
    # a clock so slow that the serial CORDIC takes more than 1 % of the sample: auto takes the parallel one
    slow = SMALL.read_text().replace("clock_hz: 100_000_000", "clock_hz: 2_000")
    g = build_graph(load_design(_design(tmp_path, slow)))
    cands = ds.candidates(g)
    assert [(c.label, c.chosen) for c in cands] == [("parallel", True), ("serial", False), ("shared", False)]
    assert ds.choice_reason(g, None, cands) == (
        "With 'architecture: auto', 'bearing' gets its fastest form (parallel): its smallest would make the "
        "controller take more than the 1 % (2 cycles) of the sample period that auto allows "
        f"({cands[1].graph.cycles_to_done} cycles with every block serial); it now takes {g.cycles_to_done} cycles."
    )
    assert cands[1].graph.cycles_to_done > 2


def test_no_explore_builds_the_chosen_one_only(builds, tmp_path):
    report = _build(tmp_path / "one", SMALL, "--no-explore")
    (row,) = report["design_space"]
    assert row["architecture"] == "serial" and row["chosen"] and not report["design_space_explored"]
    assert row == _rows(builds["auto"])["serial"]
    assert {k: v for k, v in report.items() if not k.startswith("design_space")} == {
        k: v for k, v in builds["auto"].items() if not k.startswith("design_space")
    }
    text = (tmp_path / "one" / TARGET / "report.txt").read_text()
    assert "Design space: only the one built (--no-explore)" in text and "    parallel " not in text


def test_a_candidate_that_does_not_fit_the_sample_is_listed_with_its_error(tmp_path):
    # 10 cycles per sample: the serial CORDIC does not fit, auto takes the parallel one (3 cycles at 1 kHz)
    text = SMALL.read_text().replace("clock_hz: 100_000_000", "clock_hz: 1_000")
    g = build_graph(load_design(_design(tmp_path, text.replace("sample_period: 0.1", "sample_period: 0.01"))))
    par, ser, shared = ds.candidates(g)
    assert par.chosen and par.graph is g and ser.graph is None and shared.graph is None
    need = ser_cycles(text, tmp_path)
    assert need > 10
    assert ser.error == (
        f"the controller needs {need} clock cycles from start to done, but a sample period of 0.01 s at 1000 Hz "
        "has only 10."
    )
    row = ds.row_json(ser, TARGET)
    assert row["architecture"] == "serial" and row["luts"] is None and row["cycles_to_done"] is None
    assert f"    serial       not built: {ser.error}" in ds.table_lines([par, ser], TARGET, "MULT18X18", "slices")
    assert "more than the 1 % (0.1 cycles) of the sample period" in ds.choice_reason(g, None, [par, ser])


def ser_cycles(text: str, tmp_path: Path) -> int:
    """The serial CORDIC's cycles at the design's clock (its 0.1 s sample is long enough for them)."""
    return build_graph(load_design(_design(tmp_path, text)), architecture="serial").cycles_to_done


def test_area_is_one_figure_with_fixed_weights():
    """Luts and flip-flops one each, a hard multiplier 324, a block RAM 1152, in every family's names; the
    weights in docs/timing-model.md are the code's."""
    assert ds.AREA_WEIGHTS == {"luts": 1, "ffs": 1, "mults": 324, "brams": 1152}
    assert ds.area({"luts": 100, "ffs": 40, "mults": 2, "brams": 1}) == 100 + 40 + 648 + 1152
    assert ds.area({"luts": 100, "ffs": 40, "dsps": 3, "ebrs": 2}) == 100 + 40 + 972 + 2304  # iCE40, ECP5
    doc = (Path(__file__).parent.parent / "docs" / "timing-model.md").read_text()
    for key, weight in ds.AREA_WEIGHTS.items():
        assert f"| `{key}` | {weight} |" in doc, f"docs/timing-model.md does not give '{key}' the weight {weight}."


PURE_PURSUIT = Path(__file__).parent.parent / "designs" / "pure_pursuit.yaml"
CORDICS = ("segment_angle", "segment_dir", "bearing", "alpha_dir", "steer_angle")


def test_auto_takes_the_smallest_form_that_meets_the_clock_by_the_schedules_model():
    """At 100 MHz every serial CORDIC of pure_pursuit meets the clock at the three default targets by the model,
    so auto keeps them serial; at 130 MHz the serial loop's control misses 7.69 ns at XC3S1400AN-4, so auto gives
    each its parallel form and says why, without synthesis (check, simulate and hil build this graph too)."""
    d = load_design(PURE_PURSUIT)
    g = build_graph(d)
    assert ds.forms_of(g) == dict.fromkeys(CORDICS, "serial") and g.clock_misses == {}
    assert all(not b.schedule.clock_misses(b.datapath) for b in g.blocks.values())
    fast = build_graph(d, clock_hz=130e6)
    assert ds.forms_of(fast) == dict.fromkeys(CORDICS, "parallel")
    serial = build_graph(d, clock_hz=130e6, architecture="serial")
    for name in CORDICS:
        b = serial.blocks[name]
        misses = {(path, corner) for path, corner, t, period in b.schedule.clock_misses(b.datapath)}
        assert ("the serial loop's control", "xc3sa-4") in misses
        form, path, corner, delay, period = fast.clock_misses[name]
        assert (form, corner, round(period, 3)) == ("serial", "xc3sa-4", 7.692) and delay > period
    reason = ds.choice_reason(fast, None, ds.candidates(fast, explore=False))
    form, path, corner, delay, period = fast.clock_misses["bearing"]
    assert (
        "with 'architecture: auto', 'bearing' gets its parallel form: its serial form misses the clock by the "
        f"schedule's timing model ({path} takes {delay:.2f} ns of a 7.69 ns period at xc3sa-4)"
    ) in reason
    # the override is obeyed even where its form misses the clock (the build's table then shows it)
    assert ds.forms_of(serial) == dict.fromkeys(CORDICS, "serial") and serial.clock_misses == {}


def test_a_build_where_no_architecture_meets_the_clock_keeps_its_reports_and_exits_1(tmp_path):
    # 1 ns: a flip-flop, one LUT and their nets take more (at 500 MHz the pipelined parallel CORDIC meets it)
    text = SMALL.read_text().replace("clock_hz: 100_000_000", "clock_hz: 1_000_000_000")
    out = tmp_path / "fast"
    res = CliRunner().invoke(cli, ["build", str(_design(tmp_path, text)), "-t", TARGET, "--out", str(out)])
    assert res.exit_code == 1, res.output
    report = json.loads((out / TARGET / "report.json").read_text())
    assert not any(r["meets_clock"] for r in report["design_space"])
    p, t = report["timing"]["paths"][0], report["timing"]
    where = "block 'bearing'" if p["block"] == "bearing" else p["block"]  # or a gateway: 'input x'
    assert (
        f"error: no architecture of the design meets the 1000 MHz clock on {TARGET} by the estimate; the one "
        f"built reaches {t['fmax_mhz']:.1f} MHz. {report['guidance']['summary'].rstrip('.')}; the path ends in "
        f"{where} (line {p['line']}). The reports are in {out / TARGET}."
    ) in " ".join(res.output.split())
    assert p["start"] in res.output and p["end"] in res.output


DESIGNS = sorted((Path(__file__).parent.parent / "designs").glob("*.yaml"))


@pytest.mark.slow(minutes=4)
@pytest.mark.parametrize("design", DESIGNS, ids=[p.stem for p in DESIGNS])
def test_the_schedules_model_is_never_more_optimistic_than_the_estimate(design):
    """Every candidate of every design in designs/ on every default target: where the schedule's model says
    it meets 100 MHz, the netlist estimate says so too. And the default (auto) meets the clock on all three,
    and is the smallest by the area figure of the candidates that do."""
    from ugvhdl.back.build import DEFAULT_TARGETS, TARGETS
    from ugvhdl.back.devices import device
    from ugvhdl.back.synth import resources, synthesize
    from ugvhdl.back.timing import analyze
    from ugvhdl.back.verilog import controller_verilog

    g = build_graph(load_design(design))
    areas, meets = {}, {}
    for c in ds.candidates(g):
        assert c.graph is not None, c.error
        misses = {m[1] for m in c.graph.schedule_misses()}
        verilog = controller_verilog(c.graph, g.design.name)
        nets = {}
        for name in DEFAULT_TARGETS:
            t = TARGETS[name]
            if t.family not in nets:
                nets[t.family] = synthesize(verilog, g.design.name, t.family)
            rep = analyze(nets[t.family], t.family, t.speed, 10.0, 3, sample_interval=c.graph.min_interval)
            ok = rep.worst_slack_ns is not None and rep.worst_slack_ns >= 0
            corner = f"{t.family}{t.speed}"
            if corner not in misses:
                worst = rep.paths[0]
                assert ok, (
                    f"{design.name} {c.label} on {name}: the model meets the clock, the estimate does not "
                    f"({worst.start} -> {worst.end}, {worst.delay_ns:.3f} ns)."
                )
            meets[(c.label, name)] = ok
            areas[c.label] = ds.area(resources(nets[t.family], device(t.device)))
    chosen = next(c.label for c in ds.candidates(g, explore=False))
    assert all(meets[(chosen, name)] for name in DEFAULT_TARGETS)
    # auto chooses among the blocks' forms; shared is a row of the table, not (yet) auto's choice
    good = [label for label in areas if label != "shared" and all(meets[(label, n)] for n in DEFAULT_TARGETS)]
    assert areas[chosen] == min(areas[label] for label in good), areas
