"""One candidate, judged: its design text flown on the bit-true backend, by one of two criteria.

*Tolerance* (:func:`evaluate_candidate`, the default): a candidate passes when, in every mission, the truck
reaches every waypoint and its position stays within the tolerance of the float run at every sample that both
runs have (the runs start identically; the shorter one sets the comparison, and both must complete). A run
that leaves the tolerance is stopped there: the rest of the mission cannot make it pass, and the sample where
it failed still says how far it got.

*Monte Carlo* (:func:`evaluate_campaign`, with a :class:`CampaignCriterion`): the same rule, per run of a
campaign. The candidate flies ``runs`` missions per mission on the bit-true backend, with the design's
``sensors:`` and ``uncertainty:`` and the criterion's seed, so every candidate flies the same trucks with the
same sensor readings as the float campaign flown once before the search. Run *r* *succeeds* when it completes
within the design's time limit and stays within the tolerance of float run *r* (its twin: the same truck, the
same noise, the same dropouts) at every sample both have; the candidate passes when, in every mission, at least
``ceil(min_success * runs)`` runs succeed. An infinite tolerance judges completion alone.

Both are what the worker processes (local or on a Dask cluster) run; they take and return plain data only, so
that they pickle cheaply.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import DesignError, DesignErrors
from ..ir import Graph, build_graph
from ..sim import get_backend, run_mission
from ..sim.backends import Arrays, SampleResult
from ..spec import parse_design_text

__all__ = [
    "CampaignCriterion",
    "CampaignOutcome",
    "MissionResult",
    "Verdict",
    "deviation",
    "evaluate_campaign",
    "evaluate_candidate",
    "fly",
    "fly_campaign",
    "within",
]


@dataclass(frozen=True)
class CampaignCriterion:
    """The Monte Carlo criterion: ``runs`` sampled missions per mission, at least ``min_success`` of them
    completed, every candidate on the trucks and sensor readings of ``seed``."""

    runs: int
    min_success: float
    seed: int = 0

    def __post_init__(self) -> None:
        why = []
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            why.append(f"The number of Monte Carlo runs must be a whole number of at least 1, not {self.runs!r}.")
        ms = self.min_success
        if isinstance(ms, bool) or not isinstance(ms, int | float) or not (0 < ms <= 1):  # NaN fails too
            why.append(f"The least success rate must be a number above 0 and at most 1, not {ms!r}.")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            why.append(f"The seed must be a whole number of at least 0, not {self.seed!r}.")
        if why:
            raise ValueError(" ".join(why))

    @property
    def required(self) -> int:
        """The completed runs a mission's campaign needs (the tiny slack absorbs 0.99 * 100 = 98.99999…)."""
        return max(1, math.ceil(self.min_success * self.runs - 1e-9))

    def to_json(self) -> dict[str, Any]:
        return {"runs": self.runs, "min_success": self.min_success, "seed": self.seed, "required": self.required}


@dataclass
class CampaignOutcome:
    """One mission's campaign: how many of its runs completed (and diverged), and how far off they were."""

    mission: str
    runs: int
    completed: int
    succeeded: int  # completed and within the tolerance of the float twin
    required: int
    diverged: int = 0
    max_deviation_m: float | None = None  # the largest distance of a run from its float twin (None: no twin)
    max_xtrack_p95_m: float = 0.0
    truck_samples: int = 0
    stopped_at: int | None = None  # the sample where too many runs had failed for it to pass (early stop)
    failed: int = 0  # runs that strayed beyond the tolerance or diverged (by ``stopped_at``, if it stopped)

    @property
    def ok(self) -> bool:
        return self.succeeded >= self.required and self.stopped_at is None

    @property
    def success_rate(self) -> float:
        return self.succeeded / self.runs if self.runs else 0.0

    def describe(self) -> str:
        if self.stopped_at is not None:
            return (
                f"{self.mission}: by sample {self.stopped_at}, {self.failed} of {self.runs} runs had strayed beyond "
                f"the tolerance or diverged, more than the {self.runs - self.required} allowed"
            )
        return (
            f"{self.mission}: {self.succeeded} of {self.runs} runs completed within the tolerance "
            f"({self.completed} completed), {self.required} needed"
        )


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
    campaigns: list[CampaignOutcome] = field(default_factory=list)  # the Monte Carlo criterion's instead

    @property
    def max_deviation_m(self) -> float:
        devs = [m.max_deviation_m for m in self.missions] + [c.max_deviation_m or 0.0 for c in self.campaigns]
        return max(devs, default=math.inf)

    @property
    def progress(self) -> float:
        """How far the worst mission got within the tolerance, as a share of its float run (1: all the way);
        under the Monte Carlo criterion, the worst mission's completed runs as a share of those it needs."""
        if self.valid and self.campaigns:
            return min(min(c.succeeded / c.required, 1.0) for c in self.campaigns)
        if not self.valid or not self.missions:
            return 0.0
        shares = [1.0 if m.stopped_at is None else m.stopped_at / max(m.reference_samples, 1) for m in self.missions]
        return min(shares)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["max_deviation_m"] = self.max_deviation_m if self.valid and (self.missions or self.campaigns) else None
        d["progress"] = self.progress
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Verdict:
        ms = [MissionResult(**m) for m in d.get("missions", [])]
        cs = [CampaignOutcome(**c) for c in d.get("campaigns", [])]
        return cls(d["valid"], d["ok"], d.get("error"), ms, d.get("wall_s", 0.0), cs)

    def why_not(self) -> str:
        """Why it failed, in a few words (for the search's messages)."""
        if self.error:
            return self.error
        if self.campaigns:
            return "; ".join(c.describe() for c in self.campaigns if not c.ok) or "every campaign passed"
        return f"largest deviation {self.max_deviation_m:.3f} m"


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


def _candidate_graphs(text: str, file: str, missions: Mapping[str, Any]) -> dict[str, Graph] | str:
    """The candidate design's graph of each mission, or why it does not build."""
    try:
        design = parse_design_text(text, file)
        return {m: build_graph(design, m) for m in missions}
    except (DesignError, DesignErrors) as exc:
        return str(exc)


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
    graphs = _candidate_graphs(text, file, references)
    if isinstance(graphs, str):  # the candidate's design does not build
        return Verdict(False, False, graphs, wall_s=time.perf_counter() - t0).to_json()
    results = []
    for m, g in graphs.items():
        res, _ = fly(g, backend, references[m], tolerance, early_stop=early_stop)
        results.append(res)
        if not res.ok and early_stop:
            break  # one failed mission fails the candidate
    ok = len(results) == len(graphs) and all(r.ok for r in results)
    return Verdict(True, ok, None, results, time.perf_counter() - t0).to_json()


def fly_campaign(
    graph: Graph,
    backend: str,
    criterion: CampaignCriterion,
    tolerance: float = math.inf,
    reference: np.ndarray | None = None,
    keep_xy: bool = False,
    early_stop: bool = False,
) -> tuple[CampaignOutcome, np.ndarray | None]:
    """One mission's Monte Carlo campaign on a backend (one numpy batch; the design's sensors and uncertainty):
    its outcome against the float twins ``reference`` (every run's path, see ``simulate_runs``) and, with
    ``keep_xy``, its own paths (to be the reference). With ``early_stop`` the batch ends at the first sample
    at which more runs have strayed beyond the tolerance or diverged than the criterion allows: the campaign
    cannot pass any more, and its counts are those of that sample."""
    from ..montecarlo import simulate_runs

    allowed = criterion.runs - criterion.required

    def hopeless(m: Any) -> bool:
        return int(np.count_nonzero(m.strayed | m.diverged)) > allowed

    res = simulate_runs(
        graph,
        backend,
        criterion.seed,
        range(criterion.runs),
        graph.design.uncertainty,
        keep_xy=keep_xy,
        reference=reference,
        tolerance=tolerance,
        stop_when=hopeless if early_stop else None,
    )
    if res.interrupted:  # simulate_runs keeps a campaign's finished runs; a candidate is judged whole or not
        raise KeyboardInterrupt
    rows = res.rows
    within = [r.completed and (reference is None or r.max_deviation_m <= tolerance) for r in rows]
    outcome = CampaignOutcome(
        graph.mission.name,
        len(rows),
        sum(r.completed for r in rows),
        sum(within),
        criterion.required,
        sum(r.diverged for r in rows),
        round(max(r.max_deviation_m for r in rows), 6) if reference is not None and rows else None,
        round(float(np.percentile([r.max_xtrack_m for r in rows], 95)), 6) if rows else 0.0,
        sum(r.samples for r in rows),
        res.stopped_at,
        sum(r.diverged or (reference is not None and r.max_deviation_m > tolerance) for r in rows),
    )
    return outcome, res.xy


def evaluate_campaign(
    text: str,
    file: str,
    references: dict[str, np.ndarray],
    tolerance: float,
    criterion: CampaignCriterion,
    early_stop: bool = True,
    backend: str = "fixed",
) -> dict[str, Any]:
    """Build the candidate's design and fly its Monte Carlo campaign on every mission of ``references``
    (mission -> the float campaign's paths): the alternative to :func:`evaluate_candidate`."""
    t0 = time.perf_counter()
    graphs = _candidate_graphs(text, file, references)
    if isinstance(graphs, str):  # the candidate's design does not build
        return Verdict(False, False, graphs, wall_s=time.perf_counter() - t0).to_json()
    outcomes = []
    for m, g in graphs.items():
        c, _ = fly_campaign(g, backend, criterion, tolerance, references[m], early_stop=early_stop)
        outcomes.append(c)
        if not c.ok and early_stop:
            break  # one failed mission fails the candidate
    ok = len(outcomes) == len(graphs) and all(c.ok for c in outcomes)
    return Verdict(True, ok, None, [], time.perf_counter() - t0, outcomes).to_json()
