"""Every design in designs/ builds and meets its clock; the issue-13 designs on the cycle-accurate RTL.

Amaranth's simulator equals the bit-true model on the two new designs.

Their whole missions are checked against Verilator in tests/test_verilog.py (every design in designs/); on
Amaranth, which is slower by two orders of magnitude, the run covers the first leg of the star and the switch
to the second waypoint (sample 207 on both designs), with GPS fixes, saturating steering and the look-ahead
point reaching the segment's end on the way.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design

LIMIT_S = 21.5  # 215 samples: past the first waypoint switch


@pytest.mark.slow(minutes=1)
@pytest.mark.parametrize("name", ["pure_pursuit", "gps_dead_reckoning"])
def test_amaranth_equals_fixed_through_the_first_waypoint_switch(name):
    g = build_graph(load_design(f"designs/{name}.yaml"), "star")
    hw, ref = run_mission(g, "amaranth", time_limit=LIMIT_S), run_mission(g, "fixed", time_limit=LIMIT_S)
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert hw.samples == ref.samples == 215
    for a, b in zip(hw.rows, ref.rows, strict=True):
        assert [a[k] for k in keys] == [b[k] for k in keys], f"sample {a['sample']}"
    assert ref.rows[-1]["waypoint"] == 1  # the first waypoint was reached on the way
    assert hw.summary()["bit_true_check"] == {"samples": 215, "agree": True, "first_divergence": None}


@pytest.mark.slow(minutes=1)
@pytest.mark.parametrize("path", sorted(Path("designs").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_design_builds_and_meets_its_clock_on_every_target(path, tmp_path):
    out = tmp_path / "build"
    result = CliRunner().invoke(cli, ["build", str(path), "--no-explore", "--out", str(out)])
    assert result.exit_code == 0, result.output
    reports = sorted(out.glob("*/report.json"))
    assert [r.parent.name for r in reports] == ["xc2vp30-7", "xc3s1400an-4", "xc3s1400an-5"]
    for r in reports:
        rep = json.loads(r.read_text())
        # every design meets 100 MHz by default on the three targets (issue 23: the serial loops' strobes are
        # registers; before, pure_pursuit and gps_dead_reckoning missed it at XC3S1400AN-4 by about 1 ns)
        assert rep["timing"]["meets_clock"] and rep["timing"]["worst_slack_ns"] >= 0, (r.parent.name, rep["timing"])
        res = rep["resources"]
        assert 0 < res["luts"] <= res["capacity"]["luts"] and res["mults"] <= res["capacity"]["mults"]
