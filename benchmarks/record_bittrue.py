"""Record the bit-true fingerprint of every design in ``designs/`` on every one of its missions, which
``tests/test_bittrue.py`` recomputes and compares.

The fingerprint is what issue 23 (item 5) and issue 26 must keep: the ``fixed`` trace's integer columns (the
raw inputs, outputs and states, the sample and the waypoint), each as the SHA-256 of its little-endian int64
array, with the number of samples, the column order and the overflow events. It was recorded from commit
e5e9ca5, before any change of those issues: do NOT regenerate it to make a change pass; regenerate it only
for a change that is meant to alter what a controller computes, and say so in that commit.

The runs are those of ``ugvhdl simulate DESIGN -m MISSION -b fixed`` (the design's time limit, its sensors
with their default seed), captured by ``benchmarks/record_golden.py``.

Usage: ``.venv/bin/python benchmarks/record_bittrue.py [--out tests/data/golden/bittrue.json]``
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FINGERPRINT = ROOT / "tests" / "data" / "golden" / "bittrue.json"
RECORDED_FROM = "e5e9ca5"
COMMAND = "python benchmarks/record_bittrue.py"


def _recorder() -> Any:
    spec = importlib.util.spec_from_file_location("_record_golden", ROOT / "benchmarks" / "record_golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def cases() -> list[tuple[str, str]]:
    """Every design in ``designs/`` with every one of its missions, in a fixed order."""
    from ugvhdl.spec import load_design

    out = []
    for path in sorted((ROOT / "designs").glob("*.yaml")):
        design = f"designs/{path.name}"
        out.extend((design, m) for m in load_design(str(path)).missions)
    return out


def column_digest(values: np.ndarray) -> str:
    """The SHA-256 of one integer column as little-endian int64, independent of the machine's byte order."""
    return hashlib.sha256(np.ascontiguousarray(values, dtype="<i8").tobytes()).hexdigest()


def fingerprint(design: str, mission: str) -> dict[str, Any]:
    """The fixed run of one design and mission, reduced to its integer columns' digests and its counts."""
    arrays, meta = _recorder().capture(design, mission)
    ints = [c for c in meta["columns"] if meta["kinds"][c] == "int"]
    return {
        "samples": meta["samples"],
        "columns": ints,
        "sha256": {c: column_digest(arrays[c]) for c in ints},
        "overflow_events": meta["overflow_events"],
        "completed": meta["completed"],
        "waypoints_reached": meta["waypoints_reached"],
    }


def key(design: str, mission: str) -> str:
    return f"{Path(design).stem}/{mission}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=FINGERPRINT, help="The JSON file to write.")
    args = ap.parse_args()
    runs = {}
    for design, mission in cases():
        runs[key(design, mission)] = fingerprint(design, mission)
        print(f"{key(design, mission)}: {runs[key(design, mission)]['samples']} samples", flush=True)
    doc = {"recorded_from": RECORDED_FROM, "command": COMMAND, "backend": "fixed", "runs": runs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"{args.out}: {args.out.stat().st_size} bytes")


if __name__ == "__main__":
    main()
