"""How far a truck is from its mission: the distance to the current waypoint and the cross-track error.

The mission's *path* is the polyline through its waypoints. The segment a truck is on is the one the planner is
working on: from the previous waypoint (for the first waypoint: the truck's start position) to the current
waypoint. The cross-track error is the distance from the truck to that segment (to its nearer end beyond
either end), so a truck that homes straight onto each waypoint has 0, and one that cuts a corner or swings
wide is measured by how far it strays. One definition serves ``simulate``'s summary, ``compare`` and the
Monte Carlo rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["cross_track", "path_errors", "waypoint_distance"]


def cross_track(x: Any, y: Any, waypoint: Any, wx: np.ndarray, wy: np.ndarray, x0: Any, y0: Any) -> np.ndarray:
    """Distance from (x, y) to the segment from waypoint ``waypoint - 1`` (the start (x0, y0) for waypoint 0)
    to waypoint ``waypoint``, elementwise; an index past the last waypoint counts as the last."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    wp = np.minimum(np.asarray(waypoint, dtype=np.int64), len(wx) - 1)
    ex, ey = wx[wp], wy[wp]
    px = np.where(wp == 0, x0, wx[wp - 1])
    py = np.where(wp == 0, y0, wy[wp - 1])
    sx, sy = ex - px, ey - py
    seg2 = sx * sx + sy * sy
    t = np.clip(((x - px) * sx + (y - py) * sy) / np.where(seg2 > 0, seg2, 1.0), 0.0, 1.0)
    return np.hypot(px + t * sx - x, py + t * sy - y)


def waypoint_distance(x: Any, y: Any, waypoint: Any, wx: np.ndarray, wy: np.ndarray) -> np.ndarray:
    """Distance from (x, y) to waypoint ``waypoint`` (the last one for an index past it), elementwise."""
    wp = np.minimum(np.asarray(waypoint, dtype=np.int64), len(wx) - 1)
    return np.hypot(wx[wp] - np.asarray(x, dtype=float), wy[wp] - np.asarray(y, dtype=float))


def path_errors(
    x: Sequence[float], y: Sequence[float], waypoint: Sequence[int], mission: tuple[Sequence[float], Sequence[float]]
) -> dict[str, dict[str, float] | None]:
    """The summary figures of one run's trace (one entry per sample, the first at the start position):
    ``cross_track_m`` and ``waypoint_distance_m``, each ``{"max", "rms"}`` (None for an empty trace)."""
    if len(x) == 0:
        return {"cross_track_m": None, "waypoint_distance_m": None}
    wx, wy = np.asarray(mission[0], dtype=float), np.asarray(mission[1], dtype=float)
    xt = cross_track(x, y, waypoint, wx, wy, float(x[0]), float(y[0]))
    d = waypoint_distance(x, y, waypoint, wx, wy)

    def figures(e: np.ndarray) -> dict[str, float]:
        return {"max": float(e.max()), "rms": math.sqrt(float(np.mean(e * e)))}

    return {"cross_track_m": figures(xt), "waypoint_distance_m": figures(d)}
