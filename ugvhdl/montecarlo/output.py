"""What a campaign writes: ``runs.csv`` (one row per run), ``summary.json`` and the plots.

They are read off the campaign's :class:`~.table.RunTable` a block or a column at a time, never as a list of
rows, so writing ten million runs takes no more memory than writing a thousand (but the one column a
percentile or a histogram is computed on: 8 bytes per run).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..ir import Graph
from .campaign import CampaignResult, RunRow
from .table import RunTable, records

__all__ = ["FIGURES", "runs_csv", "summary", "wilson", "write_campaign"]

#: The per-run error figures (runs.csv columns) that summary.json gives percentiles of.
FIGURES = ("max_dist_m", "rms_dist_m", "max_xtrack_m", "rms_xtrack_m")
PERCENTILES = (50, 90, 95, 99)
_META = {"Software": None}  # byte-identical PNGs


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % by default): sound also at 0 or n successes."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def _header(drawn: list[str]) -> list[str]:
    return ["run", *drawn, "completed", "diverged", "waypoints_reached", "samples", *FIGURES, "sat_inputs",
            "steer_at_limit"]  # fmt: skip


def runs_csv(rows: list[RunRow], drawn: list[str]) -> str:
    """runs.csv of a list of rows (in memory: a small campaign's; the command streams its table)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_header(drawn))
    _write_records(w, records(rows, drawn), drawn)
    return buf.getvalue()


def _write_csv(f: io.TextIOBase, table: RunTable, drawn: list[str]) -> None:
    """runs.csv, block by block: one line per stored run in run order."""
    w = csv.writer(f, lineterminator="\n")
    w.writerow(_header(drawn))
    for rec in table.blocks():
        _write_records(w, rec, drawn)


def _write_records(w: Any, rec: np.ndarray, drawn: list[str]) -> None:
    """One line per record, floats as ``repr`` writes them (every digit, so runs compare as text)."""
    cols = [
        rec["run"].tolist(),
        *(map(repr, rec[f"drawn_{k}"].tolist()) for k in drawn),
        rec["completed"].astype(int).tolist(),
        rec["diverged"].astype(int).tolist(),
        rec["waypoints_reached"].tolist(),
        rec["samples"].tolist(),
        *(map(repr, rec[f].tolist()) for f in FIGURES),
        rec["sat_inputs"].tolist(),
        rec["steer_at_limit"].tolist(),
    ]
    w.writerows(zip(*cols, strict=True))


def summary(res: CampaignResult, graph: Graph, backend: str, seed: int, vary: dict[str, str]) -> dict[str, Any]:
    table = res.table
    n = len(table)
    done = int(np.count_nonzero(table.column("completed")))
    samples = int(table.column("samples").sum())
    lo, hi = wilson(done, n)
    d = graph.design
    out: dict[str, Any] = {
        "design": d.name,
        "design_path": d.path,
        "mission": graph.mission.name,
        "backend": backend,
        "seed": seed,
        "runs": n,
        "runs_requested": res.runs_requested,
        "interrupted": res.interrupted,
        "completed": done,
        "diverged": int(np.count_nonzero(table.column("diverged"))),
        "success_rate": done / n if n else None,
        "success_rate_ci95": [lo, hi],
        "vary": vary,
        "sensors": {k: s.to_json() for k, s in d.sensors.items()},
        "percentiles": {},
        "wall_s": round(res.wall_s, 3),
        # the samples the runs needed (each up to its arrival), and those simulated (a batch drives on)
        "truck_samples": samples,
        "truck_samples_simulated": res.truck_samples,
        "truck_samples_per_s": round(samples / res.wall_s) if res.wall_s > 0 else None,
        "pool": res.pool,
    }
    if res.bit_true_check is not None:  # simulated hardware: the bit-true model checked every sample of every run
        out["bit_true_check"] = res.bit_true_check
    dt = d.sample_period
    for f in (*FIGURES, "mission_time_s"):
        v = table.column("samples") * dt if f == "mission_time_s" else table.column(f)  # one column at a time
        if len(v):
            out["percentiles"][f] = {
                **{f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES},
                "max": float(v.max()),
            }
    return out


def _plots(res: CampaignResult, graph: Graph, out: Path, drawn: list[str]) -> None:
    from matplotlib.figure import Figure

    table = res.table
    n = len(table)
    m = graph.mission
    fig = Figure(figsize=(7, 6))
    ax = fig.subplots()
    paths = [table.paths[r] for r in sorted(table.paths)]
    for completed, path in sorted(paths, key=lambda p: not p[0]):  # the failed runs on top
        if len(path):
            ax.plot(path[:, 0], path[:, 1], lw=0.5, alpha=0.35, color="tab:blue" if completed else "tab:red")
    ax.plot(m.x, m.y, "k--", lw=0.8, marker="o", ms=4, label="waypoints")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    drawn_paths = sum(1 for _, p in paths if len(p))
    shown = f"{n} runs" if drawn_paths == n else f"{drawn_paths} of {n} runs"
    ax.set_title(f"{shown} of '{m.name}' (red: not completed)")
    ax.legend(loc="best")
    fig.savefig(out / "paths.png", dpi=110, metadata=_META)

    fig = Figure(figsize=(9, 7))
    axes = fig.subplots(2, 2)
    for ax, f in zip(axes.flat, FIGURES, strict=True):
        ax.hist(table.column(f), bins=30, color="tab:blue")
        ax.set_xlabel(f.replace("_m", " (m)").replace("_", " "))
        ax.set_ylabel("runs")
    fig.tight_layout()
    fig.savefig(out / "histograms.png", dpi=110, metadata=_META)

    for name in drawn:
        v = table.column(f"drawn_{name}")
        ok = table.column("completed").astype(float)
        fig = Figure(figsize=(6, 4))
        ax = fig.subplots()
        ax.plot(v, ok, "|", color="tab:gray", ms=12, label="runs (1: completed)")
        edges = np.unique(np.quantile(v, np.linspace(0, 1, 11)))
        if len(edges) > 1:
            idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2)
            centres = [(edges[i] + edges[i + 1]) / 2 for i in range(len(edges) - 1)]
            rate = [ok[idx == i].mean() if np.any(idx == i) else np.nan for i in range(len(edges) - 1)]
            ax.plot(centres, rate, "o-", color="tab:blue", label="success rate (deciles)")
        ax.set_xlabel(name)
        ax.set_ylabel("success")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(loc="best")
        fig.tight_layout()
        fig.savefig(out / f"success_vs_{name}.png", dpi=110, metadata=_META)


def write_campaign(
    res: CampaignResult, graph: Graph, out: Path, backend: str, seed: int, vary: dict[str, str], plots: bool = True
) -> dict[str, Any]:
    """Write runs.csv, summary.json and (unless ``plots`` is false) the plots into ``out``; returns the summary."""
    drawn = res.table.drawn
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", encoding="utf-8", newline="") as f:
        _write_csv(f, res.table, drawn)
    s = summary(res, graph, backend, seed, vary)
    (out / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
    if plots and s["runs"]:
        _plots(res, graph, out, drawn)
    return s
