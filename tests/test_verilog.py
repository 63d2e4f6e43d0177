"""What goes to the FPGA behaves as what was simulated: lint, Verilator equivalence, free running."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

from ugvhdl.back.lint import lint_verilog
from ugvhdl.back.verilog import controller_verilog
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.sim.verilated import VerilatorBackend
from ugvhdl.spec import load_design

DESIGNS = sorted(Path("designs").glob("*.yaml"))
RC_TRUCK = Path("designs/rc_truck.yaml")
CASES = [(p, m) for p in DESIGNS for m in load_design(p).missions]


@functools.cache
def graph(path: Path, mission: str):
    return build_graph(load_design(path), mission)


@functools.cache
def fixed_run(path: Path, mission: str):
    return run_mission(graph(path, mission), "fixed")


def _raw(rows, keys):
    return [[r[k] for k in keys] for r in rows]


@pytest.mark.parametrize(("path", "mission"), CASES, ids=[f"{p.stem}-{m}" for p, m in CASES])
def test_generated_verilog_passes_verilator_lint(path, mission):
    g = graph(path, mission)
    assert lint_verilog(controller_verilog(g), g.design.name) == []


def test_lint_reports_what_is_not_waived():
    bad = "module t(input a, output b);\n  wire unused_but_fine;\n  assign b = a + 2'd1;\nendmodule\n"
    lines = lint_verilog(bad, "t", waivers=())
    assert any("WIDTHTRUNC" in ln or "WIDTH" in ln for ln in lines)


@pytest.mark.parametrize(("path", "mission"), CASES, ids=[f"{p.stem}-{m}" for p, m in CASES])
def test_verilator_equals_fixed_bit_for_bit_over_the_whole_mission(path, mission):
    g = graph(path, mission)
    hw = run_mission(g, "verilator")
    ref = fixed_run(path, mission)
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert list(hw.rows[0]) == list(ref.rows[0])  # the same columns: every state register, not only the planner's
    assert hw.samples == ref.samples
    assert _raw(hw.rows, keys) == _raw(ref.rows, keys)
    assert hw.summary()["completed"]
    # the same overflow events (counted by the bit-true model on what the hardware saw), and it agreed
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"] != {}
    assert hw.summary()["bit_true_check"] == {"samples": ref.samples, "agree": True, "first_divergence": None}


def test_free_running_clock_gives_the_same_outputs_as_single_step():
    """Every one of the 10^7 cycles per sample, for a few samples: skipping idle cycles changes nothing."""
    g = graph(RC_TRUCK, "star")
    samples = 4
    free = run_mission(g, VerilatorBackend(g, free_run=True), time_limit=samples * g.design.sample_period)
    step = run_mission(g, "verilator", time_limit=samples * g.design.sample_period)
    keys = [k for k in step.rows[0] if k.startswith(("in_", "out_"))]
    assert free.samples == samples
    assert free.cycles == samples * g.design.cycles_per_sample == samples * 10_000_000
    assert _raw(free.rows, keys) == _raw(step.rows, keys)


def test_a_broken_verilog_fails_the_equivalence_check():
    """Flip one operator in a copy of the Verilog (the PI controller's sum) and the outputs diverge."""
    g = graph(RC_TRUCK, "star")
    text = controller_verilog(g)
    start = text.index("module \\rc_truck.speed_ctl")
    body = text[start:]
    # The sum of the proportional term (shifted left: the integral's trapezoid halves the other) and the
    # integral term, whatever names the schedule's registers and wires give them.
    sums = re.findall(r"assign .* = \$signed\(\{ [^{}]+, 1'h0 \}\) \+ \$signed\([^;]+\);", body)
    assert sums, "the PI sum was not found in the generated Verilog"
    for line in set(sums):
        body = body.replace(line, line.replace(") + $signed(", ") - $signed("))
    broken = text[:start] + body
    assert broken != text
    t = 3.0
    bad = run_mission(g, VerilatorBackend(g, verilog=broken), time_limit=t)
    ref = run_mission(g, "fixed", time_limit=t)
    keys = ["out_motor_voltage"]
    assert _raw(bad.rows, keys) != _raw(ref.rows, keys)
    # ... and the bit-true model run beside it finds the first wrong sample by itself
    first = next(
        k
        for k, (a, b) in enumerate(zip(bad.rows, ref.rows, strict=True))
        if a["out_motor_voltage"] != b["out_motor_voltage"]
    )
    div = bad.summary()["bit_true_check"]["first_divergence"]
    assert (div["sample"], div["column"], div["model"]) == (
        first,
        "out_motor_voltage",
        ref.rows[first]["out_motor_voltage"],
    )
