"""Plots of a run: the path with its waypoints, the speed against its set point (figures 14-17), and the
cross-track error to the mission path beside the distance to the current waypoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .loop import MissionRun
from .path import cross_track, waypoint_distance

__all__ = ["plot_run", "speed_setpoint"]

_META = {"Software": None}  # no matplotlib version or date in the PNG: byte-identical plots


def speed_setpoint(run: MissionRun) -> float | None:
    """The constant that the velocity is compared with, if the design has one (for the plot only).

    A constant is any block output that is a constant op of its datapath, whatever the block's type; its value
    is the one the design asked for, before quantisation.
    """
    g = run.graph
    for spec in g.design.blocks:
        srcs = {c.source for c in spec.inputs.values()}
        if "velocity" in srcs:
            for s in sorted(srcs - {"velocity"}):
                name, _, port = s.rpartition(".")  # a block of a subsystem has dots in its name
                b = g.blocks.get(name)
                if b is None:
                    continue
                op = b.datapath.outputs.get(port or b.OUTPUTS[0])
                if op is not None and op.kind == "const":
                    return float(op.attrs["real"])
    return None


def plot_run(run: MissionRun, out: Path) -> None:
    rows = run.rows
    t = [r["time"] for r in rows]
    m = run.graph.mission
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.subplots()
    ax.plot([r["x"] for r in rows], [r["y"] for r in rows], lw=1.2, label="truck")
    ax.plot(m.x, m.y, "o--", ms=5, lw=0.6, color="tab:red", label="waypoints")
    for i, (x, y) in enumerate(zip(m.x, m.y, strict=True)):
        ax.annotate(str(i), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{run.graph.design.name}: mission '{m.name}', backend {run.backend}")
    fig.tight_layout()
    fig.savefig(out / "trajectory.png", dpi=110, metadata=_META)

    fig = Figure(figsize=(6.4, 5.0))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(t, [r["v"] for r in rows], lw=1.0, label="velocity")
    sp = speed_setpoint(run)
    if sp is not None:
        a1.axhline(sp, color="tab:red", lw=0.8, ls="--", label=f"set point {sp:g} m/s")
    a1.set_ylabel("m/s")
    a1.grid(True, lw=0.3)
    a1.legend(loc="best", fontsize=8)
    a2.plot(t, [r["motor_voltage_v"] for r in rows], lw=0.8, label="motor voltage (V)")
    a2.plot(t, [r["steering_rad"] for r in rows], lw=0.8, label="steering (rad)")
    a2.set_xlabel("time (s)")
    a2.grid(True, lw=0.3)
    a2.legend(loc="best", fontsize=8)
    fig.suptitle(f"mission '{m.name}', backend {run.backend}")
    fig.tight_layout()
    fig.savefig(out / "velocity.png", dpi=110, metadata=_META)

    if rows:
        _path_error_plot(run, out)


def _path_error_plot(run: MissionRun, out: Path) -> None:
    """``path_error.png``: truck 0's cross-track error and its distance to the current waypoint over time."""
    rows, m = run.rows, run.graph.mission
    t = [r["time"] for r in rows]
    x, y, wp = ([r[c] for r in rows] for c in ("x", "y", "waypoint"))
    wx, wy = np.asarray(m.x, dtype=float), np.asarray(m.y, dtype=float)
    fig = Figure(figsize=(6.4, 5.0))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(t, cross_track(x, y, wp, wx, wy, x[0], y[0]), lw=1.0)
    a1.set_ylabel("cross-track error (m)")
    a2.plot(t, waypoint_distance(x, y, wp, wx, wy), lw=0.8, color="tab:gray")
    a2.set_ylabel("distance to waypoint (m)")
    a2.set_xlabel("time (s)")
    for ax in (a1, a2):
        ax.grid(True, lw=0.3)
    fig.suptitle(f"mission '{m.name}', backend {run.backend}: to the path and to the waypoint")
    fig.tight_layout()
    fig.savefig(out / "path_error.png", dpi=110, metadata=_META)
