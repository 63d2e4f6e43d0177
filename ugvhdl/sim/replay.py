"""Replay files: the core's input values per sample, played open loop (no truck) by ``simulate --replay``.

``prove`` writes one for a counterexample from reset (the values the core latched at each ``start``), so the
bit-true model and the simulated hardware show what the formal check found. The format (version 1) is CSV::

    # ugvhdl replay 1
    sample,x,y,heading,velocity
    format,s12.4,s12.4,s32.16,s32.16
    0,-1120,1200,0,0

the first line names the format and its version, the second the design's inputs (every one, in any order),
the third their formats (which must be the design's: raw integers mean nothing in another format), then one
row per sample from 0: raw integers in those formats. A mistake is reported at its line and column.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DesignError, DesignErrors, Location
from ..ir import Graph
from .backends import Backend, SampleResult, get_backend
from .loop import MissionRun

__all__ = ["REPLAY_VERSION", "format_replay", "read_replay", "replay_summary", "run_replay"]

REPLAY_VERSION = 1
_HEAD = f"# ugvhdl replay {REPLAY_VERSION}"
#: Mistakes reported from one file before the rest is not read.
_MAX_ERRORS = 20


def format_replay(graph: Graph, samples: Sequence[dict[str, int]]) -> str:
    """The replay file of ``samples`` (input name -> raw integer, one dict per sample)."""
    names = list(graph.design.inputs)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    buf.write(_HEAD + "\n")
    w.writerow(["sample", *names])
    w.writerow(["format", *(str(graph.design.inputs[n].format) for n in names)])
    for k, s in enumerate(samples):
        w.writerow([k, *(s[n] for n in names)])
    return buf.getvalue()


def _cells(line: str) -> list[tuple[str, int]]:
    """The comma-separated cells of a line and the column (from 1) where each starts."""
    out, col = [], 1
    for cell in line.split(","):
        out.append((cell, col))
        col += len(cell) + 1
    return out


def read_replay(path: Path | str, graph: Graph) -> list[dict[str, int]]:
    """The samples of a replay file for ``graph``'s design, or every mistake (up to 20) at its line and column."""
    from .._read import InputFileError, read_input_file

    f = str(path)
    try:
        data = read_input_file(path, "replay file")
    except InputFileError as exc:
        raise DesignErrors([DesignError(str(exc), None)]) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise DesignErrors([DesignError("the replay file is not UTF-8 text.", Location(f, line, 1))]) from None
    lines = text.splitlines()
    inputs = graph.design.inputs
    errors: list[DesignError] = []

    def err(message: str, line: int, col: int = 1) -> None:
        errors.append(DesignError(message, Location(f, line, col)))

    if not lines or lines[0].strip() != _HEAD:
        got = repr(lines[0][:40]) if lines else "nothing"
        err(f"a replay file starts with the line '{_HEAD}' (the format and its version), not {got}.", 1)
        raise DesignErrors(errors)
    if len(lines) < 3:
        err("a replay file has a line of column names and a line of formats after its first line.", len(lines))
        raise DesignErrors(errors)
    header = _cells(lines[1])
    if header[0][0] != "sample":
        err(f"the first column of a replay file is 'sample', not '{header[0][0]}'.", 2, header[0][1])
    names = [c for c, _ in header[1:]]
    for name, col in header[1:]:
        if name not in inputs:
            err(
                f"the column '{name}' is no input of the design '{graph.design.name}'; its inputs are "
                f"{', '.join(inputs)}.",
                2,
                col,
            )
        elif names.count(name) > 1:
            err(f"the column '{name}' is given twice.", 2, col)
    missing = [n for n in inputs if n not in names]
    if missing:
        err(f"the replay file has no column for the input{'s' if len(missing) > 1 else ''} {', '.join(missing)}.", 2)
    formats = _cells(lines[2])
    if formats[0][0] != "format" or len(formats) != len(header):
        err("the third line of a replay file gives each column's format: 'format' and one per input.", 3)
    else:
        for (name, _), (text_fmt, col) in zip(header[1:], formats[1:], strict=True):
            if name in inputs and text_fmt != str(inputs[name].format):
                err(
                    f"the input '{name}' is {inputs[name].format} in the design, not {text_fmt}; raw integers "
                    "mean nothing in another format.",
                    3,
                    col,
                )
    if errors:
        raise DesignErrors(errors)
    samples: list[dict[str, int]] = []
    for i, line in enumerate(lines[3:], start=4):
        if not line.strip():
            continue
        cells = _cells(line)
        if len(cells) != len(header):
            err(f"the row has {len(cells)} values, but the file has {len(header)} columns.", i)
        else:
            row: dict[str, int] = {}
            for (name, _), (cell, col) in zip(header, cells, strict=True):
                try:
                    v = int(cell.strip())
                except ValueError:
                    err(f"'{cell.strip()[:40]}' in column '{name}' is not a whole number.", i, col)
                    continue
                if name == "sample":
                    if v != len(samples):
                        err(
                            f"the samples are numbered from 0 in order; this row is sample {len(samples)}, not {v}.",
                            i,
                            col,
                        )
                    continue
                fmt = inputs[name].format
                if not fmt.min_raw <= v <= fmt.max_raw:
                    err(f"{v} in column '{name}' is outside its format {fmt} ({fmt.min_raw} to {fmt.max_raw}).", i, col)
                row[name] = v
            samples.append(row)
        if len(errors) >= _MAX_ERRORS:
            break
    if not samples and not errors:
        err("the replay file has no samples.", len(lines))
    if errors:
        raise DesignErrors(errors)
    return samples


def run_replay(
    graph: Graph, backend: str | Backend, samples: list[dict[str, int]], vcd: Path | None = None
) -> MissionRun:
    """Play ``samples`` open loop on one backend: each sample's inputs from the file, no truck. Every backend
    gets each input's real value (raw / 2**frac), which a bit-true one quantises back to the very integer."""
    ctrl = get_backend(backend)(graph, vcd=vcd) if isinstance(backend, str) else backend
    design = graph.design
    run = MissionRun(ctrl.name, "replay", graph)
    k = 0
    planner = graph.planner
    t0 = time.perf_counter()
    sensed: dict[str, np.ndarray] = {}

    def sense() -> dict[str, np.ndarray] | None:
        nonlocal sensed
        if k >= len(samples):
            return None
        sensed = {n: np.array([samples[k][n] / 2**p.format.frac]) for n, p in design.inputs.items()}
        return sensed

    def apply(res: SampleResult) -> None:
        nonlocal k
        cast: Any = int if ctrl.bit_true else float
        ins = res.inputs_raw if res.inputs_raw is not None else sensed
        outs = res.outputs_raw if res.outputs_raw is not None else res.outputs
        row: dict[str, Any] = {"sample": k, "time": round(k * design.sample_period, 9)}
        row.update({f"in_{n}": cast(ins[n][0]) for n in design.inputs})
        row.update({f"out_{n}": cast(outs[n][0]) for n in design.outputs})
        row.update({f"state_{n}": cast(v[0]) for n, v in res.state.items()})
        if planner is not None:
            row["waypoint"] = int(np.asarray(res.state[f"{planner}.index"]).reshape(-1)[0])
        run.rows.append(row)
        run.cycles += res.cycles
        k += 1

    with np.errstate(over="ignore", invalid="ignore"):
        ctrl.run(sense, apply)
    run.wall_s = time.perf_counter() - t0
    run.samples = k
    run.events = dict(ctrl.events.counts)
    run.model_check = ctrl.check.report() if ctrl.check is not None else None
    failed = ctrl.assertion_failures
    run.assertion_failures = [failed[a.name] for a in graph.assertions if a.name in failed]
    return run


def replay_summary(run: MissionRun, replay: str) -> dict[str, Any]:
    """``summary.json`` of a replay: what was played, on which backend, and what it showed."""
    g = run.graph
    return {
        "backend": run.backend,
        "replay": replay,
        "design": g.design.name,
        "design_path": g.design.path,
        "samples": run.samples,
        "cycles": run.cycles,
        "cycles_per_sample": g.cycles_to_done,
        "overflow_events": dict(sorted(run.events.items())),
        **({"bit_true_check": run.model_check} if run.model_check is not None else {}),
        **({"assertions_failed": [f.to_json() for f in run.assertion_failures]} if g.assertions else {}),
        "wall_s": round(run.wall_s, 3),
    }
