"""designs/pure_pursuit.yaml: the path follower of issue 13 flies both thesis missions closer to the path than
the thesis controller, and the planner tells it where the current segment starts."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from blockkit import fixed_sequence, make_block

from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design


@functools.cache
def summary(name: str, mission: str, backend: str) -> dict:
    return run_mission(build_graph(load_design(f"designs/{name}.yaml"), mission), backend).summary()


@pytest.mark.parametrize("backend", ["float", "fixed"])
@pytest.mark.parametrize("mission", ["star", "double_loop"])
def test_pure_pursuit_stays_closer_to_the_path_than_the_thesis_controller(mission, backend):
    pursuit, thesis = summary("pure_pursuit", mission, backend), summary("rc_truck", mission, backend)
    assert pursuit["completed"] and thesis["completed"]
    ours, theirs = pursuit["cross_track_m"], thesis["cross_track_m"]
    assert ours["max"] < theirs["max"]
    assert ours["rms"] < 0.6 * theirs["rms"]  # measured: 0.10 against 0.53 m (star), 0.065 against 0.19 m


def test_the_planner_gives_the_segment_start():
    design = load_design("designs/rc_truck.yaml")
    fmt = Format.parse("s12.4")
    block = make_block("mission_planner", {"format": "s12.4", "threshold": 1.0}, {"x": fmt, "y": fmt})
    mission = design.missions["star"]
    wx = [round(v * 16) for v in mission.x]
    wy = [round(v * 16) for v in mission.y]
    # the truck jumps onto each waypoint in turn: the planner moves on every sample
    xs, ys = np.array(wx + wx[-1:], dtype=np.int64), np.array(wy + wy[-1:], dtype=np.int64)
    out = fixed_sequence(block, {"x": xs, "y": ys})
    start = [0]  # the plant's initial x (rc_truck starts at 0, 0)
    assert out["x_from"][: len(wx)] == start + wx[:-1]
    assert out["y_from"][: len(wy)] == start + wy[:-1]
    assert out["x_sp"][: len(wx)] == wx
