"""The issue-13 designs on the cycle-accurate RTL: Amaranth's simulator equals the bit-true model.

Their whole missions are checked against Verilator in tests/test_verilog.py (every design in designs/); on
Amaranth, which is slower by two orders of magnitude, the run covers the first leg of the star and the switch
to the second waypoint (sample 207 on both designs), with GPS fixes, saturating steering and the look-ahead
point reaching the segment's end on the way.
"""

from __future__ import annotations

import pytest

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
