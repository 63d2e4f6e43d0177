"""Comparing two runs (``ugvhdl compare``): bit-exactness, path deviation, and the thesis' error plots.

The thesis (figures 31-40) plots the distance from the truck to its current waypoint against X and against Y,
and the same errors sorted in descending order; we draw those for both runs, and add the deviation between the
two paths sample by sample.

Two runs are compared only when they fly the same mission of the same design (the design fingerprint in
``summary.json``), and bit for bit on the raw columns both traces have; the answer does not depend on the order
in which the runs are given, except that "a" and "b" swap.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .output import Run, RunError, RunErrors, design_fingerprint, load_run
from .path import cross_track, path_errors

__all__ = ["CompareError", "check_comparable", "check_design", "compare_runs", "load_run", "load_runs"]

_META = {"Software": None}


class CompareError(Exception):
    """Two runs (or a run and a design) that cannot be compared; the message says why, in a full sentence."""


def load_runs(*folders: Path | str) -> list[Run]:
    """Load and check every run folder, reporting the damage of all of them at once (a folder given twice,
    as in ``compare A A``, is read and reported once)."""
    loaded: dict[Path, Run] = {}
    failed: set[Path] = set()
    errors: list[RunError] = []
    for folder in folders:
        key = Path(folder).resolve()
        if key in loaded or key in failed:
            continue
        try:
            loaded[key] = load_run(folder)
        except RunErrors as exc:
            errors.extend(exc.errors)
            failed.add(key)
    if errors:
        raise RunErrors(errors)
    return [loaded[Path(f).resolve()] for f in folders]


def _fp(fp: str | None) -> str:
    return fp[:12] if fp else "none"


def check_comparable(a: Run, b: Run) -> None:
    """Refuse two runs whose traces cannot be set side by side: another mission, design or sample period."""
    if a.mission != b.mission:
        raise CompareError(
            f"{a.folder} flies the mission '{a.mission}' and {b.folder} the mission '{b.mission}'; "
            "only runs of the same mission can be compared."
        )
    if a.design != b.design:
        raise CompareError(
            f"{a.folder} is a run of the design '{a.design}' and {b.folder} of the design '{b.design}'; "
            "only runs of the same design can be compared."
        )
    if a.design_fingerprint and b.design_fingerprint and a.design_fingerprint != b.design_fingerprint:
        raise CompareError(
            f"{a.folder} and {b.folder} are runs of two different designs named '{a.design}' (design "
            f"fingerprints {_fp(a.design_fingerprint)} and {_fp(b.design_fingerprint)}); only runs of the same "
            "design can be compared."
        )
    if a.sample_period is not None and b.sample_period is not None and a.sample_period != b.sample_period:
        raise CompareError(
            f"{a.folder} samples every {a.sample_period:g} s and {b.folder} every {b.sample_period:g} s; "
            "only runs with the same sample period can be compared."
        )
    if a.waypoints_total != b.waypoints_total:
        raise CompareError(
            f"{a.folder} has {a.waypoints_total} waypoints in the mission '{a.mission}' and {b.folder} has "
            f"{b.waypoints_total}; only runs of the same mission can be compared."
        )


def check_design(runs: list[Run], design: Any, given: bool) -> tuple[list[float], list[float]]:
    """The waypoints of the runs' mission in ``design``, after checking that it is the design of the runs.

    ``given``: the user named the design (``--design``), rather than the runs' ``design_path``.
    """
    where = "the design given with --design" if given else "the design file the runs were made from"
    path = design.path
    for r in runs:
        if design.name != r.design:
            raise CompareError(
                f"{path} ({where}) is the design '{design.name}', but {r.folder} is a run of '{r.design}'."
            )
    fp = design_fingerprint(design)
    for r in runs:
        if r.design_fingerprint is not None and r.design_fingerprint != fp:
            hint = (
                "give the design they were made from"
                if given
                else "it has changed since; give the design they were made from with --design"
            )
            raise CompareError(
                f"{path} ({where}) is not the design of the run {r.folder} (design fingerprint {_fp(fp)}, the run "
                f"records {_fp(r.design_fingerprint)}); {hint}."
            )
    m = design.missions.get(runs[0].mission)
    if m is None:
        raise CompareError(f"{path} ({where}) has no mission '{runs[0].mission}'.")
    if len(m.x) != runs[0].waypoints_total:
        raise CompareError(
            f"the mission '{m.name}' of {path} ({where}) has {len(m.x)} waypoints, but the runs record "
            f"{runs[0].waypoints_total}; it is not the design of the runs."
        )
    return list(m.x), list(m.y)


def _waypoint_error(run: Run, mission: tuple[list[float], list[float]]) -> list[float]:
    xs, ys = mission
    d = run.data
    return [math.hypot(x - xs[k], y - ys[k]) for x, y, k in zip(d["x"], d["y"], d["waypoint"], strict=True)]


def _first_divergence(a: Run, b: Run, columns: list[str]) -> int | None:
    """The first sample at which a compared column differs, or where the shorter run ends."""
    n = min(a.samples, b.samples)
    first = None
    for c in columns:
        va, vb = a.data[c], b.data[c]
        for i in range(n if first is None else first):
            if va[i] != vb[i]:
                first = i
                break
    if first is None and a.samples != b.samples:
        first = n
    return first


def compare_runs(
    a: Path | Run, b: Path | Run, out: Path | None, mission: tuple[list[float], list[float]]
) -> dict[str, Any]:
    """Compare run folders ``a`` and ``b``; write ``compare.json`` and plots into ``out`` if given."""
    ra, rb = (r if isinstance(r, Run) else load_run(r) for r in (a, b))
    check_comparable(ra, rb)
    if len(mission[0]) != ra.waypoints_total:
        raise CompareError(
            f"the mission given has {len(mission[0])} waypoints, but the runs record {ra.waypoints_total}."
        )
    in_b = set(rb.columns)
    in_a = set(ra.columns)
    both_bit_true = ra.bit_true and rb.bit_true
    # sorted: the answer must not depend on the order of the runs, nor on the order of a backend's columns
    compared = sorted(c for c in ra.raw_columns if c in in_b) if both_bit_true else []
    first_div = _first_divergence(ra, rb, compared) if compared else None
    n = min(ra.samples, rb.samples)
    xa, ya, xb, yb = ra.data["x"], ra.data["y"], rb.data["x"], rb.data["y"]
    dev = [math.hypot(xa[i] - xb[i], ya[i] - yb[i]) for i in range(n)]
    ea, eb = _waypoint_error(ra, mission), _waypoint_error(rb, mission)
    pa, pb = (path_errors(r.data["x"], r.data["y"], r.data["waypoint"], mission) for r in (ra, rb))
    result: dict[str, Any] = {
        "a": _side(ra),
        "b": _side(rb),
        "mission": ra.mission,
        "design": ra.design,
        "design_fingerprint": ra.design_fingerprint or rb.design_fingerprint,
        "design_check": (
            "fingerprint"
            if ra.design_fingerprint and rb.design_fingerprint
            else "name only: a run written by an older ugvhdl records no design fingerprint"
        ),
        "bit_exact": bool(compared) and first_div is None,
        "first_divergent_sample": first_div,
        "columns_compared": compared,
        "columns_only_in_a": sorted(in_a - in_b),
        "columns_only_in_b": sorted(in_b - in_a),
        "samples_compared": n,
        "deviation_m": {
            "max": max(dev),
            "mean": sum(dev) / n,
            "rms": math.sqrt(sum(d * d for d in dev) / n),
            "final": dev[-1],
        },
        "cross_track_m": {"a": pa["cross_track_m"], "b": pb["cross_track_m"]},
        "waypoint_distance_m": {"a": pa["waypoint_distance_m"], "b": pb["waypoint_distance_m"]},
        "waypoint_error_before_switch_m": {
            "a": _before_switch(ra, ea),
            "b": _before_switch(rb, eb),
        },
        "overflow_events": {"a": ra.overflow_events, "b": rb.overflow_events},
    }
    if not both_bit_true:
        result["bit_exact_note"] = "a float run has no raw integers; only the paths are compared."
    elif not compared:
        result["bit_exact_note"] = "the runs have no raw column in common; only the paths are compared."
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "compare.json").write_text(json.dumps(result, indent=2) + "\n")
        _plots(out, ra.backend, rb.backend, ra, rb, ea, eb, dev)
        _cross_track_plot(out, ra, rb, mission)
    return result


def _side(r: Run) -> dict[str, Any]:
    return {
        "backend": r.backend,
        "folder": str(r.folder),
        "samples": r.samples,
        "completed": r.completed,
        "sample_period_s": r.sample_period,
    }


def _before_switch(run: Run, err: list[float]) -> float:
    """The largest distance to a waypoint in the last sample before the planner moved on from it."""
    wp = run.data["waypoint"]
    worst = 0.0
    for i in range(1, len(wp)):
        if wp[i] != wp[i - 1]:
            worst = max(worst, err[i - 1])
    return worst


def _plots(out: Path, na: str, nb: str, ra: Run, rb: Run, ea, eb, dev) -> None:
    fig = Figure(figsize=(9, 6.5))
    axes = fig.subplots(2, 2)
    for col, (name, run, err) in enumerate(((na, ra, ea), (nb, rb, eb))):
        axes[0][col].plot(run.data["x"], err, ".", ms=1.5)
        axes[0][col].set_xlabel("X (m)")
        axes[0][col].set_ylabel("error to waypoint (m)")
        axes[0][col].set_title(f"{name}: X vs error")
        axes[1][col].plot(run.data["y"], err, ".", ms=1.5)
        axes[1][col].set_xlabel("Y (m)")
        axes[1][col].set_ylabel("error to waypoint (m)")
        axes[1][col].set_title(f"{name}: Y vs error")
    for ax in axes.flat:
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(out / "error_xy.png", dpi=100, metadata=_META)

    fig = Figure(figsize=(9, 3.6))
    a1, a2 = fig.subplots(1, 2)
    a1.plot(sorted(ea, reverse=True), lw=1.0, label=na)
    a1.plot(sorted(eb, reverse=True), lw=1.0, ls="--", label=nb)
    a1.set_xlabel("sample (sorted)")
    a1.set_ylabel("error to waypoint (m)")
    a1.set_title("errors in descending order")
    a1.legend(fontsize=8)
    a2.plot(dev, lw=0.8)
    a2.set_xlabel("sample")
    a2.set_ylabel("deviation between paths (m)")
    a2.set_title(f"{nb} against {na}")
    for ax in (a1, a2):
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(out / "error_sorted.png", dpi=100, metadata=_META)


def _cross_track_plot(out: Path, ra: Run, rb: Run, mission: tuple[list[float], list[float]]) -> None:
    """Both runs' cross-track error to the mission path, sample by sample (``cross_track.png``)."""
    wx, wy = (np.asarray(v, dtype=float) for v in mission)
    fig = Figure(figsize=(9, 3.6))
    ax = fig.subplots()
    for run, ls in ((ra, "-"), (rb, "--")):
        d = run.data
        xt = cross_track(d["x"], d["y"], d["waypoint"], wx, wy, d["x"][0], d["y"][0])
        ax.plot(d["time"], xt, lw=0.8, ls=ls, label=run.backend)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("cross-track error (m)")
    ax.set_title("distance to the mission path (the segment to the current waypoint)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "cross_track.png", dpi=100, metadata=_META)
