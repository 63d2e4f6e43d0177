"""Record the golden bit-true traces of the ``fixed`` backend that ``tests/test_golden.py`` checks against.

The golden files in ``tests/data/golden/`` were recorded from commit 2feefde, the state of the block library
before its refactor. They are the reference the refactor must reproduce bit for bit: do NOT regenerate them to
make a refactor pass. Regenerate them only for a change that is meant to alter what the controller computes,
and say so in that commit.

Each ``DESIGN-MISSION.npz`` holds one array per trace column, exactly as ``ugvhdl simulate DESIGN -m MISSION
-b fixed`` writes them to trace.csv (int64 for the raw integers, the sample and the waypoint; float64 for the
plant, the time and the real-valued outputs), and ``__meta__``, a JSON string with the column order, each
column's kind, the number of samples, the overflow events per signal and the rest of the summary.

Usage: ``.venv/bin/python benchmarks/record_golden.py [--out tests/data/golden]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
GOLDEN_DIR = ROOT / "tests" / "data" / "golden"
DESIGNS = ("designs/rc_truck.yaml", "designs/rc_truck_proposed.yaml")
MISSIONS = ("star", "double_loop")
CASES = tuple((d, m) for d in DESIGNS for m in MISSIONS)
RECORDED_FROM = "2feefde"
META = "__meta__"


def golden_path(design: str, mission: str, folder: Path = GOLDEN_DIR) -> Path:
    """Where the golden trace of one design and mission lives."""
    return folder / f"{Path(design).stem}-{mission}.npz"


def capture(design: str, mission: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Fly the mission on the fixed backend as ``ugvhdl simulate -b fixed`` does (the design's time limit,
    no sensor options) and return the trace as typed column arrays, and the metadata to compare."""
    from ugvhdl.ir import build_graph
    from ugvhdl.sim import run_mission
    from ugvhdl.spec import load_design

    graph = build_graph(load_design(str(ROOT / design)), mission)
    run = run_mission(graph, "fixed")
    if not run.rows:
        raise RuntimeError(f"The fixed run of {design} on '{mission}' recorded no samples; there is nothing to keep.")
    columns = list(run.rows[0])
    kinds: dict[str, str] = {}
    arrays: dict[str, np.ndarray] = {}
    for c in columns:
        values = [r[c] for r in run.rows]
        if all(type(v) is int for v in values):
            kinds[c] = "int"
            arrays[c] = np.array(values, dtype=np.int64)  # raises OverflowError rather than wrap a wide register
        elif all(type(v) is float for v in values):
            kinds[c] = "float"
            arrays[c] = np.array(values, dtype=np.float64)
        else:
            found = sorted({type(v).__name__ for v in values})
            raise TypeError(f"Column '{c}' of {design} on '{mission}' mixes the types {found}; it cannot be kept.")
    s = run.summary()
    meta = {
        "design": design,
        "mission": mission,
        "backend": s["backend"],
        "recorded_from": RECORDED_FROM,
        "columns": columns,
        "kinds": kinds,
        "samples": s["samples"],
        "overflow_events": s["overflow_events"],
        "cycles": s["cycles"],
        "completed": s["completed"],
        "waypoints_reached": s["waypoints_reached"],
        "waypoints_total": s["waypoints_total"],
        "diverged_at_s": s["diverged_at_s"],
    }
    return arrays, meta


def write_golden(design: str, mission: str, folder: Path = GOLDEN_DIR) -> Path:
    """Record one design and mission into its compressed ``.npz``."""
    arrays, meta = capture(design, mission)
    path = golden_path(design, mission, folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays, **{META: np.array(json.dumps(meta, sort_keys=True))})
    return path


def load_golden(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The column arrays and the metadata of one golden file (no pickles: plain arrays and a JSON string)."""
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f[META]))
        arrays = {c: f[c] for c in f.files if c != META}
    return arrays, meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=GOLDEN_DIR, help="Folder for the golden files.")
    args = ap.parse_args()
    for design, mission in CASES:
        path = write_golden(design, mission, args.out)
        print(f"{path}: {path.stat().st_size} bytes")


if __name__ == "__main__":
    main()
