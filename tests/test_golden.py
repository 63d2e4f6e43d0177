"""The fixed backend against golden traces recorded before the block library's refactor (commit 2feefde).

Every column of every sample must be the same as recorded: the raw integers exactly, and the plant's floats to
the bit, because the plant is driven by the controller's outputs and any changed output shows there too. The
golden files must not be regenerated to make a refactor pass (see benchmarks/record_golden.py).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load_recorder():
    spec = importlib.util.spec_from_file_location("_record_golden", ROOT / "benchmarks" / "record_golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


rec = _load_recorder()


def _differs(kind: str, now: np.ndarray, golden: np.ndarray) -> np.ndarray:
    """Per sample, whether a column differs: floats to the bit (-0.0 against 0.0 is a change of arithmetic)."""
    if kind == "float":
        return now.view(np.int64) != golden.view(np.int64)
    return now != golden


def _first_difference(columns: list[str], kinds: dict[str, str], now: dict, golden: dict) -> str | None:
    """A sentence naming the earliest sample where any column differs, and the first column (in the trace's
    order) that differs there, or ``None`` if every column is the same."""
    for c in columns:
        if now[c].dtype != golden[c].dtype:
            return f"Column '{c}' is {now[c].dtype} now but {golden[c].dtype} in the golden trace."
    first: dict[str, np.ndarray] = {}
    for c in columns:
        d = _differs(kinds[c], now[c], golden[c])
        if d.any():
            first[c] = d
    if not first:
        return None
    k = min(int(np.argmax(d)) for d in first.values())
    c = next(c for c in columns if c in first and first[c][k])
    others = ", ".join(f"'{o}' ({int(first[o].sum())})" for o in first)
    return (
        f"Column '{c}' first differs at sample {k}: {now[c][k].item()!r} now, {golden[c][k].item()!r} in the "
        f"golden trace. The columns that differ anywhere, with their number of differing samples: {others}."
    )


@pytest.mark.parametrize(("design", "mission"), rec.CASES, ids=[f"{Path(d).stem}-{m}" for d, m in rec.CASES])
def test_fixed_backend_matches_golden_trace(design: str, mission: str) -> None:
    path = rec.golden_path(design, mission)
    golden, meta = rec.load_golden(path)
    now, now_meta = rec.capture(design, mission)

    assert now_meta["samples"] == meta["samples"], (
        f"The run has {now_meta['samples']} samples, the golden trace {meta['samples']}."
    )
    assert now_meta["columns"] == meta["columns"], (
        f"The trace's columns are {now_meta['columns']}, the golden trace's {meta['columns']}."
    )
    assert sorted(golden) == sorted(meta["columns"]), f"{path} holds other arrays than its columns; it is damaged."
    assert now_meta["kinds"] == meta["kinds"], (
        f"The columns' kinds are {now_meta['kinds']}, the golden trace's {meta['kinds']}."
    )
    for c in meta["columns"]:
        assert len(golden[c]) == meta["samples"], f"{path}: column '{c}' is not {meta['samples']} long; it is damaged."
    why = _first_difference(meta["columns"], meta["kinds"], now, golden)
    assert why is None, why
    assert now_meta["overflow_events"] == meta["overflow_events"], (
        f"The overflow events are {now_meta['overflow_events']}, the golden trace's {meta['overflow_events']}."
    )
    for key in ("completed", "waypoints_reached", "waypoints_total", "diverged_at_s"):
        assert now_meta[key] == meta[key], f"'{key}' is {now_meta[key]!r} now, {meta[key]!r} in the golden trace."


@pytest.mark.parametrize(("design", "mission"), rec.CASES, ids=[f"{Path(d).stem}-{m}" for d, m in rec.CASES])
def test_golden_file_is_a_fixed_run_from_before_the_refactor(design: str, mission: str) -> None:
    _, meta = rec.load_golden(rec.golden_path(design, mission))
    assert meta["backend"] == "fixed", f"The golden trace is of the '{meta['backend']}' backend, not 'fixed'."
    assert meta["recorded_from"] == "2feefde", f"The golden trace was recorded from {meta['recorded_from']}."
    assert (meta["design"], meta["mission"]) == (design, mission), "The golden file holds another design or mission."
    assert meta["samples"] > 0 and meta["completed"], "The golden run must be a completed mission."


_NO_RTL_SIM = """
import json, sys
sys.path.insert(0, sys.argv[1])
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design
run = run_mission(build_graph(load_design(sys.argv[2]), "star"), "fixed", time_limit=1.0)
loaded = sorted(m for m in sys.modules if m.startswith(("amaranth.sim", "ugvhdl.sim.amaranth", "ugvhdl.sim.verilat")))
print(json.dumps({"backend": run.backend, "check": run.model_check, "loaded": loaded}))
"""


def test_golden_check_needs_no_rtl_simulator() -> None:
    """The golden test is the fixed backend alone: it must not start Amaranth's simulator or Verilator, so it
    stays fast and checks the bit-true model itself, not a simulation checked against it."""
    out = subprocess.run(
        [sys.executable, "-c", _NO_RTL_SIM, str(ROOT), str(ROOT / "designs" / "rc_truck.yaml")],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["backend"] == "fixed", f"The run used the '{got['backend']}' backend, not 'fixed'."
    assert got["check"] is None, "A fixed run carries no bit-true check: it is the bit-true model itself."
    assert got["loaded"] == [], f"A fixed run loaded the RTL simulators' modules {got['loaded']}."
