"""One candidate, judged: its design text flown on the bit-true backend over every mission.

A candidate passes when, in every mission, the truck reaches every waypoint and its position stays within the
tolerance of the float run at every sample that both runs have (the runs start identically; the shorter one
sets the comparison, and both must complete). A run that leaves the tolerance is stopped there: the rest of
the mission cannot make it pass, and the sample where it failed still says how far it got.

:func:`evaluate_candidate` is what the worker processes (local or on a Dask cluster) run; it takes and returns
plain data only, so that it pickles cheaply.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import DesignError, DesignErrors
from ..ir import Graph, build_graph
from ..sim import get_backend, run_mission
from ..sim.backends import Arrays, SampleResult
from ..spec import parse_design_text

__all__ = ["MissionResult", "Verdict", "deviation", "evaluate_candidate", "fly", "within"]


@dataclass
class MissionResult:
    mission: str
    completed: bool
    waypoints_reached: int
    waypoints_total: int
    samples: int
    reference_samples: int
    max_deviation_m: float
    stopped_at: int | None = None  # the sample where the deviation first exceeded the tolerance
    overflow_events: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.completed and self.stopped_at is None and self.waypoints_reached == self.waypoints_total


@dataclass
class Verdict:
    """What the evaluation of one candidate found (``valid`` False: the design did not build)."""

    valid: bool
    ok: bool
    error: str | None = None
    missions: list[MissionResult] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def max_deviation_m(self) -> float:
        return max((m.max_deviation_m for m in self.missions), default=math.inf)

    @property
    def progress(self) -> float:
        """How far the worst mission got within the tolerance, as a share of its float run (1: all the way)."""
        if not self.valid or not self.missions:
            return 0.0
        shares = [1.0 if m.stopped_at is None else m.stopped_at / max(m.reference_samples, 1) for m in self.missions]
        return min(shares)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["max_deviation_m"] = self.max_deviation_m if self.valid else None
        d["progress"] = self.progress
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Verdict:
        ms = [MissionResult(**m) for m in d.get("missions", [])]
        return cls(d["valid"], d["ok"], d.get("error"), ms, d.get("wall_s", 0.0))


def within(deviation: float, tolerance: float) -> bool:
    """True if ``deviation`` is within ``tolerance``; false-safe: a NaN on either side is never within."""
    return deviation <= tolerance  # every comparison with NaN is false; never write this as not (d > tol)


def deviation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance between two paths sample by sample, over the samples both have."""
    n = min(len(a), len(b))
    return np.hypot(a[:n, 0] - b[:n, 0], a[:n, 1] - b[:n, 1])


class _Tracked:
    """Mixin for any backend: compare each sensed position with the reference, stop past the tolerance.

    It wraps the loop's ``sense`` and ``apply`` rather than the backend's own loop, so it works with the
    backends that drive the loop from a testbench (amaranth) as well.
    """

    def _track(self, ref: np.ndarray, tolerance: float, early_stop: bool, keep_outputs: bool) -> None:
        self.ref = ref
        self.tolerance = tolerance
        self.early_stop = early_stop
        self.max_dev = 0.0
        self.stopped_at: int | None = None
        self.xy: list[tuple[float, float]] = []
        self.keep_outputs = keep_outputs
        self.raw_outputs: list[tuple[int, ...]] = []

    def run(self, sense: Callable[[], Arrays | None], apply: Callable[[SampleResult], None]) -> None:
        def tracked_sense() -> Arrays | None:
            inputs = sense()
            if inputs is None:
                return None
            k = len(self.xy)
            x, y = float(inputs["x"][0]), float(inputs["y"][0])
            self.xy.append((x, y))
            if k < len(self.ref):
                d = math.hypot(x - self.ref[k, 0], y - self.ref[k, 1])
                if math.isnan(d):
                    d = math.inf  # a position lost to NaN is as far off as can be (and keeps the JSON valid)
                self.max_dev = max(self.max_dev, d)
                if not within(d, self.tolerance) and self.stopped_at is None:
                    self.stopped_at = k
                    if self.early_stop:
                        return None
            return inputs

        def tracked_apply(res: SampleResult) -> None:
            if self.keep_outputs and res.outputs_raw is not None:
                self.raw_outputs.append(tuple(int(v[0]) for v in res.outputs_raw.values()))
            apply(res)

        super().run(tracked_sense, tracked_apply)  # type: ignore[misc]


_TRACKED: dict[str, type] = {}


def fly(
    graph: Graph,
    backend: str,
    ref: np.ndarray,
    tolerance: float,
    *,
    early_stop: bool = True,
    keep_outputs: bool = False,
) -> tuple[MissionResult, Any]:
    """Fly one mission on a backend against the reference path; the result and the tracking backend (its
    ``xy`` path flown and, with ``keep_outputs``, the raw outputs of every sample)."""
    if backend not in _TRACKED:
        cls = get_backend(backend)
        _TRACKED[backend] = type(f"Tracked{cls.__name__}", (_Tracked, cls), {})
    be = _TRACKED[backend](graph, 1)
    be._track(ref, tolerance, early_stop, keep_outputs)
    run = run_mission(graph, be, record=False)
    reached = int(run.waypoints_reached[0]) if run.waypoints_reached is not None else 0
    res = MissionResult(
        graph.mission.name,
        bool(run.arrived[0]) if run.arrived is not None else False,
        reached,
        run.waypoints_total,
        run.samples,
        len(ref),
        float(be.max_dev),
        be.stopped_at,
        dict(sorted(run.events.items())),
    )
    return res, be


def evaluate_candidate(
    text: str,
    file: str,
    references: dict[str, np.ndarray],
    tolerance: float,
    early_stop: bool = True,
    backend: str = "fixed",
) -> dict[str, Any]:
    """Build the candidate's design and fly every mission of ``references`` (mission -> float path)."""
    t0 = time.perf_counter()
    try:
        design = parse_design_text(text, file)
        graphs = {m: build_graph(design, m) for m in references}
    except (DesignError, DesignErrors) as exc:
        return Verdict(False, False, str(exc), wall_s=time.perf_counter() - t0).to_json()
    results = []
    for m, g in graphs.items():
        res, _ = fly(g, backend, references[m], tolerance, early_stop=early_stop)
        results.append(res)
        if not res.ok and early_stop:
            break  # one failed mission fails the candidate
    ok = len(results) == len(graphs) and all(r.ok for r in results)
    return Verdict(True, ok, None, results, time.perf_counter() - t0).to_json()
