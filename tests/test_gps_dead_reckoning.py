"""designs/gps_dead_reckoning.yaml: 1 Hz GPS fused with 10 Hz dead reckoning by a fixed-gain Kalman filter whose
gain is computed from the stated noise levels when the design is checked."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from ugvhdl.blocks._kalman import steady_state_gain
from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design, parse_design_text

PATH = "designs/gps_dead_reckoning.yaml"


def iterated_gain(q: float, r: float, every: int, cycles: int = 2000) -> float:
    """The gain at a fix of the time-varying Kalman filter, after its transient: the recursion itself."""
    p, k = 1e3, 0.0
    for _ in range(cycles):
        for _ in range(every):
            p += q
        k = p / (p + r)
        p *= 1 - k
    return k


@pytest.mark.parametrize(("process", "measurement", "every"), [(0.015, 0.5, 10), (0.1, 0.3, 1), (1.0, 0.01, 4)])
def test_the_steady_state_gain_is_where_the_kalman_recursion_settles(process, measurement, every):
    k = steady_state_gain(process, measurement, every)
    assert k == pytest.approx(iterated_gain(process**2, measurement**2, every), rel=1e-12)


def test_check_reports_the_gain_and_its_quantised_value():
    graph = build_graph(load_design(PATH), "star")
    line = next(i for i, t in enumerate(open(PATH).read().splitlines()) if "kalman:" in t) + 1
    assert [str(r) for r in graph.remarks] == [
        f"{PATH}:{line}:19: note: block 'estimator' (expr): its k is the steady-state Kalman gain 0.090475 for a "
        "random walk of 0.015 per sample measured with 0.5 every 10 samples, quantised to 0.090477 in s18.17."
    ]


@pytest.mark.parametrize(
    ("old", "new", "messages"),
    [
        (
            "process: 0.015, measurement: 0.5, every: 10",
            "process: 0.015, every: 10",
            ["{line}:11: error: the Kalman filter of parameter 'k' is missing the required key 'measurement'."],
        ),
        (
            "process: 0.015, measurement: 0.5, every: 10",
            "process: -1, measurement: 0.5, every: 0",
            [
                "{line}:29: error: 'process' of the Kalman filter of parameter 'k' must be at least 0, not -1.",
                "{line}:58: error: 'every' of the Kalman filter of parameter 'k' must be from 1 to 1000000, not 0.",
            ],
        ),
        (
            "every: 10}, format: s18.17}",
            "every: 10}, value: 3}",
            [
                "{line}:66: error: unknown key 'value' in parameter 'k'; with 'kalman' its keys are 'kalman' and "
                "'format'."
            ],
        ),
        (
            "k: {kalman:",
            "k: {kalmann:",
            ["{line}:11: error: unknown key 'kalmann' in parameter 'k'; did you mean 'kalman'?"],
        ),
        (
            "measurement: 0.5",
            "measurment: 0.5",
            [
                "{line}:36: error: unknown key 'measurment' in the Kalman filter of parameter 'k'; did you mean "
                "'measurement'?"
            ],
        ),
    ],
)
def test_a_malformed_kalman_parameter_is_located(old, new, messages):
    text = open(PATH).read()
    assert old in text
    line = next(i for i, t in enumerate(text.splitlines()) if "kalman:" in t) + 1
    with pytest.raises(DesignErrors) as exc:
        parse_design_text(text.replace(old, new), "gps.yaml")
    assert [str(e) for e in exc.value.errors] == [m.format(line=f"gps.yaml:{line}") for m in messages]


@functools.cache
def flight(mission: str, backend: str):
    return run_mission(build_graph(load_design(PATH), mission), backend)


@pytest.mark.parametrize("backend", ["float", "fixed"])
@pytest.mark.parametrize("mission", ["star", "double_loop"])
def test_both_missions_complete_on_the_estimate(mission, backend):
    run = flight(mission, backend)
    assert run.summary()["completed"]
    scale = 2.0**-12 if backend == "fixed" else 1.0  # the estimate's format, est: s20.12
    rows = run.rows[1:]
    err = np.array(
        [math.hypot(r["state_estimator.xh"] * scale - r["x"], r["state_estimator.yh"] * scale - r["y"]) for r in rows]
    )
    rms = math.sqrt(float(np.mean(err * err)))
    # measured 0.27 m (star) and 0.23 m (double loop): better than one fix (0.5 m per axis, 0.71 m radially)
    assert rms < 0.4
    assert err.max() < 1.0
