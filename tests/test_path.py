"""The path metrics: cross-track error to the mission's segments, and where the summaries report it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ugvhdl.ir import build_graph
from ugvhdl.sim.loop import run_mission
from ugvhdl.sim.path import cross_track, path_errors, waypoint_distance
from ugvhdl.spec import load_design

# A square mission: start (0, 0), waypoints (10, 0), (10, 10), (0, 10).
WX, WY = np.array([10.0, 10.0, 0.0]), np.array([0.0, 10.0, 10.0])


def test_cross_track_by_hand():
    # (1) waypoint 0: the segment from the start (0, 0) to (10, 0); (4, 3) is 3 m beside it.
    # (2) waypoint 1: segment (10, 0)-(10, 10); (13, 5) is 3 m to its right, (6, 4) 4 m to its left.
    # (3) beyond the end: waypoint 1, (10, 14) is 4 m past (10, 10); before the start: (10, -2) is 2 m from (10, 0).
    # (4) waypoint 2: segment (10, 10)-(0, 10); a point on it has 0; the 3-4-5 distance to the far end.
    # (5) an index past the last waypoint counts as the last.
    x = [4.0, 13.0, 6.0, 10.0, 10.0, 5.0, -3.0, -3.0]
    y = [3.0, 5.0, 4.0, 14.0, -2.0, 10.0, 14.0, 14.0]
    wp = [0, 1, 1, 1, 1, 2, 2, 3]
    got = cross_track(x, y, wp, WX, WY, 0.0, 0.0)
    assert got.tolist() == pytest.approx([3.0, 3.0, 4.0, 4.0, 2.0, 0.0, 5.0, 5.0], abs=1e-12)
    # the distance to the waypoint beside it: from (4, 3) to (10, 0) is sqrt(45)
    assert waypoint_distance(x, y, wp, WX, WY)[0] == pytest.approx(math.sqrt(45.0))
    # the first segment starts where the truck started, not at the origin
    # (segment (0, 6)-(10, 0): its normal is (3, 5)/sqrt(34), and 3·4 + 5·3 - 30 = -3)
    assert cross_track([4.0], [3.0], [0], WX, WY, 0.0, 6.0)[0] == pytest.approx(3.0 / math.sqrt(34.0))


def _point_segment(x: float, y: float, ax: float, ay: float, bx: float, by: float) -> float:
    t = max(0.0, min(1.0, ((x - ax) * (bx - ax) + (y - ay) * (by - ay)) / ((bx - ax) ** 2 + (by - ay) ** 2)))
    return math.hypot(ax + t * (bx - ax) - x, ay + t * (by - ay) - y)


def test_a_zero_length_segment_is_the_distance_to_its_point():
    # the double loop starts on its first waypoint: the first segment has length 0
    assert cross_track([3.0], [4.0], [0], WX, WY, 10.0, 0.0)[0] == pytest.approx(math.hypot(7.0, 4.0))


def test_path_errors_max_and_rms():
    e = path_errors([0.0, 4.0, 4.0], [0.0, 3.0, -4.0], [0, 0, 0], (list(WX), list(WY)))
    assert e["cross_track_m"] == pytest.approx({"max": 4.0, "rms": math.sqrt((0 + 9 + 16) / 3)})
    d = [10.0, math.hypot(6, 3), math.hypot(6, 4)]
    assert e["waypoint_distance_m"] == pytest.approx({"max": 10.0, "rms": math.sqrt(sum(v * v for v in d) / 3)})
    assert path_errors([], [], [], (list(WX), list(WY))) == {"cross_track_m": None, "waypoint_distance_m": None}


def test_summary_reports_the_path_errors_of_a_short_mission():
    design = load_design("designs/rc_truck.yaml")
    g = build_graph(design, "star")
    run = run_mission(g, "float", time_limit=10.0)
    s = run.summary()
    xt, d = s["cross_track_m"], s["waypoint_distance_m"]
    json.dumps(s, allow_nan=False)
    # the truck homes on its first waypoint from the start: it stays near that segment, far from its end
    assert 0.0 < xt["rms"] <= xt["max"] < 2.0
    assert math.hypot(70, 75) <= d["max"] < 104.0 and d["rms"] > xt["rms"]
    rows = run.rows
    want = max(_point_segment(r["x"], r["y"], 0.0, 0.0, -70.0, -75.0) if r["waypoint"] == 0 else -1.0 for r in rows)
    assert all(r["waypoint"] == 0 for r in rows)  # 10 s do not reach the first waypoint, 103 m away
    assert xt["max"] == pytest.approx(want, rel=1e-12)


def test_compare_reports_each_runs_path_errors_as_its_summary_does(tmp_path):
    from ugvhdl.sim.compare import compare_runs
    from ugvhdl.sim.output import write_run

    design = load_design("designs/rc_truck.yaml")
    g = build_graph(design, "double_loop")
    runs = {b: run_mission(g, b, time_limit=8.0) for b in ("float", "fixed")}
    for b, run in runs.items():
        write_run(run, tmp_path / b)
        assert (tmp_path / b / "path_error.png").is_file()
        s = json.loads((tmp_path / b / "summary.json").read_text())
        assert s["cross_track_m"] == run.summary()["cross_track_m"]
    m = design.missions["double_loop"]
    res = compare_runs(tmp_path / "float", tmp_path / "fixed", tmp_path / "cmp", (m.x, m.y))
    for side, b in (("a", "float"), ("b", "fixed")):
        assert res["cross_track_m"][side] == runs[b].summary()["cross_track_m"]
        assert res["waypoint_distance_m"][side] == runs[b].summary()["waypoint_distance_m"]
    assert (tmp_path / "cmp" / "cross_track.png").is_file()
    # the double loop starts on its first waypoint: the first segment is a point, then the path is flown
    assert 0.0 < res["cross_track_m"]["a"]["max"] < 5.0
