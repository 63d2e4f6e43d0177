"""`architecture:`: which hardware form a block with several gets, and that the choice changes no result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.ir.graph import AUTO_CYCLE_SHARE
from ugvhdl.spec import parse_design_text

TEXT = Path("designs/rc_truck.yaml").read_text()


def _design(top: str = "", bearing: str = "", text: str = TEXT):
    if top:
        text = text.replace("clock_hz: 100_000_000", f"clock_hz: 100_000_000\n{top}", 1)
    if bearing:
        text = text.replace("    width: 24 ", f"    width: 24\n    architecture: {bearing} ", 1)
    return parse_design_text(text, "rc.yaml")


def test_auto_is_the_serial_cordic_of_the_thesis_design():
    g = build_graph(_design())
    assert g.blocks["bearing"].architecture == "serial"
    assert g.blocks["bearing"].schedule.loops  # one body reused
    assert g.cycles_to_done <= AUTO_CYCLE_SHARE * g.cycles_per_sample
    assert g.summary()["blocks"]["bearing"]["architecture"] == "serial"
    assert "architecture" not in g.summary()["blocks"]["planner"]  # a block with one form has no choice


@pytest.mark.parametrize(
    ("top", "bearing", "override", "want"),
    [
        ("architecture: parallel", "", None, "parallel"),
        ("architecture: parallel", "serial", None, "serial"),  # the block's own wins over the design's
        ("", "parallel", None, "parallel"),
        ("", "parallel", "serial", "serial"),  # build --architecture wins over both
        ("architecture: serial", "", "auto", "serial"),
    ],
)
def test_the_block_the_design_and_the_override_choose_in_that_order(top, bearing, override, want):
    g = build_graph(_design(top, bearing), architecture=override)
    assert g.blocks["bearing"].architecture == want
    assert bool(g.blocks["bearing"].schedule.loops) == (want == "serial")


def test_auto_takes_the_fast_form_when_the_small_one_needs_too_many_cycles():
    """At 10 000 cycles per sample, 1 % is 100 cycles: the serial CORDIC (about 180) does not fit, the parallel
    one does; an explicit serial is built anyway (it still fits the sample)."""
    text = TEXT.replace("sample_period: 0.1 ", "sample_period: 0.0001 ", 1)
    auto = build_graph(_design(text=text))
    assert auto.blocks["bearing"].architecture == "parallel"
    assert auto.cycles_to_done <= AUTO_CYCLE_SHARE * auto.cycles_per_sample
    forced = build_graph(_design(bearing="serial", text=text))
    assert forced.blocks["bearing"].architecture == "serial"
    assert forced.cycles_to_done > AUTO_CYCLE_SHARE * forced.cycles_per_sample


def test_the_architectures_give_the_same_integers_sample_by_sample():
    """The bit-true model of the serial and the parallel CORDIC inside the whole controller: equal outputs."""
    from ugvhdl.sim.loop import run_mission

    runs = {a: run_mission(build_graph(_design(), "star", architecture=a), "fixed") for a in ("serial", "parallel")}
    keys = [k for k in runs["serial"].rows[0] if k.startswith(("in_", "out_", "state_"))]
    a, b = ([[r[k] for k in keys] for r in runs[x].rows] for x in ("serial", "parallel"))
    assert runs["serial"].summary()["completed"] and len(a) > 1000
    assert np.array_equal(np.array(a), np.array(b))


def test_a_wrong_architecture_is_located():
    text = TEXT.replace("clock_hz: 100_000_000", "clock_hz: 100_000_000\narchitecture: fast", 1)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("architecture: fast"))
    with pytest.raises(DesignErrors) as exc:
        parse_design_text(text, "rc.yaml")
    assert [str(e) for e in exc.value.errors] == [
        f"rc.yaml:{line}:15: error: 'architecture' must be 'auto', 'parallel', 'serial' or 'shared', not the text "
        "'fast'."
    ]
