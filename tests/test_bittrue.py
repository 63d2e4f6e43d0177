"""Every design in designs/ on every mission computes what it computed at commit e5e9ca5, before issue 23's
shared datapath and issue 26: the fixed trace's integer columns, compared through their SHA-256 digests
(tests/data/golden/bittrue.json, written by benchmarks/record_bittrue.py). The fixed backend is the reference
that amaranth and verilator are compared with on every sample, so this pins all three.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load_recorder():
    spec = importlib.util.spec_from_file_location("_record_bittrue", ROOT / "benchmarks" / "record_bittrue.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


rec = _load_recorder()
RECORDED = json.loads(rec.FINGERPRINT.read_text())
CASES = rec.cases()


def test_fingerprint_covers_every_design_and_mission() -> None:
    """A design or mission added to designs/ must be recorded too, and nothing recorded may disappear."""
    assert sorted(RECORDED["runs"]) == sorted(rec.key(d, m) for d, m in CASES)
    assert RECORDED["recorded_from"] == "e5e9ca5", f"The fingerprint was recorded from {RECORDED['recorded_from']}."
    assert RECORDED["backend"] == "fixed"
    for name, run in RECORDED["runs"].items():
        assert run["samples"] > 0 and run["completed"], f"The recorded run {name} is not a completed mission."
        assert sorted(run["sha256"]) == sorted(run["columns"]), f"The recorded run {name} is damaged."


def test_digest_sees_one_changed_sample() -> None:
    a = np.arange(1000, dtype=np.int64) * 12345
    b = a.copy()
    b[517] += 1
    assert rec.column_digest(a) != rec.column_digest(b)
    assert rec.column_digest(a) == rec.column_digest(a.astype(">i8")), "The digest depends on the byte order."


@pytest.mark.slow
@pytest.mark.parametrize(("design", "mission"), CASES, ids=[rec.key(d, m) for d, m in CASES])
def test_fixed_integer_columns_unchanged(design: str, mission: str) -> None:
    old = RECORDED["runs"][rec.key(design, mission)]
    now = rec.fingerprint(design, mission)
    assert now["samples"] == old["samples"], f"The run has {now['samples']} samples, the record {old['samples']}."
    assert now["columns"] == old["columns"], f"The integer columns are {now['columns']}, recorded {old['columns']}."
    changed = [c for c in old["columns"] if now["sha256"][c] != old["sha256"][c]]
    assert changed == [], f"The integer columns {changed} differ from the record of e5e9ca5."
    assert now["overflow_events"] == old["overflow_events"]
    assert (now["completed"], now["waypoints_reached"]) == (old["completed"], old["waypoints_reached"])
