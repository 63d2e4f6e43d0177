"""Monte Carlo campaigns: N missions with sampled trucks and sensors, on one backend.

Run *r* of a campaign is defined by the seed and *r* alone: its truck (:func:`sample_trucks`) and its sensor
readings (:class:`ugvhdl.sim.sensors.SensorBank`) come from generators keyed by (seed, r). So the runs can be
simulated as one numpy batch (``float``, ``fixed``), one Verilator model per truck, or split over worker
processes, and each gives the same row for run *r*; ``fixed`` and ``verilator`` give identical rows.

A run's figures stop at the sample in which its truck reached the last waypoint, also in a batch whose other
trucks drive on, or at the sample in which it diverged (its loop left float64's range: it has not completed,
and the batch's other trucks drive on).
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..ir import Graph
from ..plant.uncertainty import Distribution, TruckSample, sample_trucks, varied_names
from ..sim.loop import MissionRun, run_mission
from ..sim.path import cross_track, waypoint_distance
from .table import RunTable

__all__ = ["CampaignResult", "Metrics", "RunRow", "run_campaign", "simulate_runs"]

#: Every how many samples a path point is kept for the plot of all paths, and for how many runs (0..N-1).
PATH_STRIDE = 5
PATH_RUNS = 1000
#: Trucks per batch: bounds the memory (a Verilated model per truck, the paths) of a large campaign.
BATCH = 1000


@dataclass
class RunRow:
    """The figures of one run (one row of runs.csv)."""

    run: int
    drawn: dict[str, float]
    completed: bool
    diverged: bool
    waypoints_reached: int
    samples: int
    max_dist_m: float
    rms_dist_m: float
    max_xtrack_m: float
    rms_xtrack_m: float
    sat_inputs: int
    steer_at_limit: int
    path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    max_deviation_m: float = math.nan  # from its reference path, where the batch was given references


class Metrics:
    """The loop's monitor for a batch: per-truck figures, each truck's up to the sample it arrived in."""

    def __init__(self, graph: Graph, trucks: TruckSample) -> None:
        n = trucks.n
        m = graph.mission
        self.wx, self.wy = np.asarray(m.x, dtype=float), np.asarray(m.y, dtype=float)
        self.x0, self.y0 = trucks.initial["x"].copy(), trucks.initial["y"].copy()
        self.lim = np.array([p.steer_limit for p in trucks.params])
        self.ports = [(name, p.format.min_real, p.format.max_real) for name, p in graph.design.inputs.items()]
        self.planner = graph.planner
        self.total = len(m.x)
        self.done = np.zeros(n, dtype=bool)
        self.diverged = np.zeros(n, dtype=bool)
        self.samples = np.zeros(n, dtype=np.int64)
        self.reached = np.zeros(n, dtype=np.int64)
        self.max_d = np.zeros(n)
        self.sum_d2 = np.zeros(n)
        self.max_x = np.zeros(n)
        self.sum_x2 = np.zeros(n)
        self.sat_in = np.zeros(n, dtype=np.int64)
        self.sat_steer = np.zeros(n, dtype=np.int64)
        self.paths: list[np.ndarray] = []  # (n, 2) points every PATH_STRIDE samples, NaN once a truck is done
        self.k = 0
        self.xy: list[np.ndarray] | None = None  # with keep_xy(): (n, 2) every sample, NaN once a truck is done
        self.ref: np.ndarray | None = None  # with compare_with(): (n, K, 2) reference paths, NaN after their end
        self.dev = np.zeros(n)
        self.tolerance = math.inf
        self.strayed = np.zeros(n, dtype=bool)  # went farther than the tolerance from the reference

    def keep_xy(self) -> None:
        """Keep every sample's position (the reference paths of a word-length campaign)."""
        self.xy = []

    def compare_with(self, ref: np.ndarray, tolerance: float = math.inf) -> None:
        """Track each truck's largest distance from its reference path ``ref[j]`` (n, K, 2, NaN after its end),
        over the samples both have, and which trucks went beyond ``tolerance``."""
        self.ref = ref
        self.tolerance = tolerance

    def xy_array(self) -> np.ndarray:
        """The kept positions as (n, samples, 2), NaN where a truck was done."""
        n = len(self.done)
        return np.stack(self.xy, axis=1) if self.xy else np.zeros((n, 0, 2))

    def __call__(
        self, k: int, state, sensed, res, waypoint: np.ndarray, arrived: np.ndarray, diverged: np.ndarray
    ) -> None:
        active = ~self.done
        x, y = state.x, state.y
        d = waypoint_distance(x, y, waypoint, self.wx, self.wy)
        xt = cross_track(x, y, waypoint, self.wx, self.wy, self.x0, self.y0)
        self.max_d = np.where(active, np.maximum(self.max_d, d), self.max_d)
        self.sum_d2 += np.where(active, d * d, 0.0)
        self.max_x = np.where(active, np.maximum(self.max_x, xt), self.max_x)
        self.sum_x2 += np.where(active, xt * xt, 0.0)
        out_of_range = np.zeros(len(active), dtype=bool)
        for name, lo, hi in self.ports:
            v = np.asarray(sensed[name], dtype=float)
            out_of_range |= (v < lo) | (v > hi)
        self.sat_in += active & out_of_range
        steer = np.asarray(res.outputs["steering"], dtype=float)
        self.sat_steer += active & (np.abs(steer) >= self.lim)
        self.samples += active
        if self.planner is not None:
            index = np.asarray(res.state[f"{self.planner}.index"]).astype(np.int64)
            self.reached = np.where(active, index + arrived, self.reached)
        if k % PATH_STRIDE == 0:
            self.paths.append(np.where(active[:, None], np.stack([x, y], axis=1), np.nan))
        if self.xy is not None:
            self.xy.append(np.where(active[:, None], np.stack([x, y], axis=1), np.nan))
        if self.ref is not None and k < self.ref.shape[1]:
            dd = np.hypot(x - self.ref[:, k, 0], y - self.ref[:, k, 1])
            self.dev = np.where(active & ~np.isnan(dd), np.maximum(self.dev, dd), self.dev)
            self.strayed |= self.dev > self.tolerance
        self.diverged |= diverged & ~self.done & ~arrived
        self.done |= arrived | diverged
        self.k = k + 1

    def finish(self, run: MissionRun) -> None:
        """Take the divergences the monitor did not see: those of a last sample with nothing to hold."""
        late = ~self.done & ~np.isnan(run.diverged) if run.diverged is not None else np.zeros_like(self.done)
        self.diverged |= late
        self.done |= late

    def rows(self, runs: Sequence[int], drawn: Mapping[str, np.ndarray], only_done: bool = False) -> list[RunRow]:
        """One row per truck (with ``only_done``: the trucks that have finished, for an interrupted batch)."""
        path = np.stack(self.paths, axis=1) if self.paths else np.zeros((len(runs), 0, 2))
        out = []
        for j, r in enumerate(runs):
            if only_done and not self.done[j]:
                continue
            n = max(int(self.samples[j]), 1)
            p = path[j] if r < PATH_RUNS else path[j, :0]
            out.append(
                RunRow(
                    int(r),
                    {k: float(v[j]) for k, v in drawn.items()},
                    bool(self.done[j] and not self.diverged[j]),
                    bool(self.diverged[j]),
                    int(self.reached[j]),
                    int(self.samples[j]),
                    float(self.max_d[j]),
                    math.sqrt(float(self.sum_d2[j]) / n),
                    float(self.max_x[j]),
                    math.sqrt(float(self.sum_x2[j]) / n),
                    int(self.sat_in[j]),
                    int(self.sat_steer[j]),
                    p[~np.isnan(p[:, 0])],
                    float(self.dev[j]) if self.ref is not None else math.nan,
                )
            )
        return out


@dataclass
class ChunkResult:
    rows: list[RunRow]
    interrupted: bool = False
    truck_samples: int = 0  # samples simulated, summed over trucks (those of a batch after arrival too)
    xy: np.ndarray | None = None  # with keep_xy: every truck's position per sample (n, samples, 2)
    stopped_at: int | None = None  # the sample at which ``stop_when`` ended the batch
    #: On simulated hardware: the first sample (of the lowest run) on which it and the bit-true model run
    #: beside it disagreed; the batch stopped there and ``rows`` are the runs finished before it.
    mismatch: dict[str, Any] | None = None
    checked: int = 0  # truck-samples the bit-true model checked on simulated hardware


class _Mismatch(Exception):
    """Raised by the monitor once the bit-true model beside the hardware disagreed: ``divergence`` says where."""

    def __init__(self, divergence: dict[str, Any]) -> None:
        super().__init__(divergence)
        self.divergence = divergence


def _in_runs(divergence: dict[str, Any], runs: Sequence[int]) -> dict[str, Any]:
    """A backend's divergence (its truck in the batch) as the campaign's: the run it was."""
    d = dict(divergence)
    return {"run": int(runs[d.pop("truck", 0)]), **d}


class _StopBatch(Exception):
    """Raised by the monitor when ``stop_when`` says the batch need not fly on."""


def simulate_runs(
    graph: Graph,
    backend: str,
    seed: int,
    runs: Sequence[int],
    vary: Mapping[str, Distribution],
    *,
    time_limit: float | None = None,
    on_run: Callable[[RunRow], None] | None = None,
    on_sample: Callable[[Metrics], None] | None = None,
    one_by_one: bool = False,
    verilog: str | None = None,
    keep_xy: bool = False,
    reference: np.ndarray | None = None,
    tolerance: float = math.inf,
    stop_when: Callable[[Metrics], bool] | None = None,
    cancel: threading.Event | None = None,
) -> ChunkResult:
    """Simulate the runs ``runs`` as one batch: numpy arrays on ``float``/``fixed``, a batch of Verilated
    models inside the C++ harness on ``verilator`` (``one_by_one``: one closed loop per truck instead).

    ``keep_xy`` keeps every run's path sample by sample; ``reference`` (such paths, one per run) gives each row
    its largest distance from its reference (and ``Metrics.strayed`` beyond ``tolerance``). ``stop_when(metrics)``
    is asked after every sample: true ends the batch there (its unfinished runs are rows not completed, and
    ``stopped_at`` says where). A Ctrl-C returns the runs finished so far, marked ``interrupted``; so does
    ``cancel`` once it is set (a Ctrl-C that reached another thread).
    """
    p = graph.design.plant
    if backend == "verilator" and one_by_one:
        return _one_by_one(graph, seed, runs, vary, time_limit, on_run)
    trucks = sample_trucks(p.params, p.initial, vary, seed, runs)
    ctrl: Any = backend
    if backend == "verilator":
        from ..sim.verilated_batch import VerilatorBatchBackend

        ctrl = VerilatorBatchBackend(graph, trucks.n, verilog=verilog)
    metrics = Metrics(graph, trucks)
    if keep_xy:
        metrics.keep_xy()
    if reference is not None:
        metrics.compare_with(reference, tolerance)
    last = [time.perf_counter()]

    check = getattr(ctrl, "check", None)  # simulated hardware: the bit-true model beside it, every sample

    def checked() -> int:
        return check.samples * trucks.n if check is not None else 0

    def monitor(*args: Any) -> None:
        if check is not None and check.divergence is not None:  # before this sample counts for any run
            raise _Mismatch(check.divergence)
        metrics(*args)
        if cancel is not None and cancel.is_set():
            raise KeyboardInterrupt
        if stop_when is not None and not metrics.done.all() and stop_when(metrics):
            raise _StopBatch
        now = time.perf_counter()
        if on_sample is not None and now - last[0] > 0.25:
            last[0] = now
            on_sample(metrics)

    stopped_at = None
    try:
        run = run_mission(
            graph, ctrl, trucks=trucks, seed=seed, runs=runs, record=False, time_limit=time_limit, monitor=monitor
        )
    except KeyboardInterrupt:
        return ChunkResult(metrics.rows(runs, trucks.drawn, only_done=True), True, metrics.k * trucks.n)
    except _StopBatch:
        stopped_at = metrics.k
    except _Mismatch as exc:  # keep the runs finished before it: every sample of theirs agreed
        rows = metrics.rows(runs, trucks.drawn, only_done=True)
        return ChunkResult(
            rows, False, metrics.k * trucks.n, mismatch=_in_runs(exc.divergence, runs), checked=checked()
        )
    else:
        metrics.finish(run)
    rows = metrics.rows(runs, trucks.drawn)
    mismatch = None
    if check is not None and check.divergence is not None:  # found after the last sample the monitor saw
        rows = [r for r in rows if r.samples <= check.divergence["sample"]]  # the runs over before it
        mismatch = _in_runs(check.divergence, runs)
    try:
        for row in rows:
            if on_run is not None:
                on_run(row)
    except KeyboardInterrupt:  # every run of the batch has finished: keep them all
        return ChunkResult(rows, True, metrics.k * trucks.n)
    xy = metrics.xy_array() if keep_xy else None
    return ChunkResult(rows, False, metrics.k * trucks.n, xy, stopped_at, mismatch, checked())


def _one_by_one(graph, seed, runs, vary, time_limit, on_run) -> ChunkResult:
    from ..back.verilog import controller_verilog
    from ..sim.verilated import VerilatorBackend

    p = graph.design.plant
    verilog = controller_verilog(graph, graph.design.name)
    rows: list[RunRow] = []
    samples = checked = 0
    try:
        for r in runs:
            trucks = sample_trucks(p.params, p.initial, vary, seed, [r])
            metrics = Metrics(graph, trucks)
            ctrl = VerilatorBackend(graph, verilog=verilog)
            run = run_mission(
                graph, ctrl, trucks=trucks, seed=seed, runs=[r], record=False, time_limit=time_limit, monitor=metrics
            )
            ctrl.model.close()
            metrics.finish(run)
            samples += metrics.k
            check = ctrl.check
            checked += check.samples
            if check.divergence is not None:  # this run does not stand; the ones before it were checked whole
                return ChunkResult(rows, False, samples, mismatch=_in_runs(check.divergence, [r]), checked=checked)
            (row,) = metrics.rows([r], trucks.drawn)
            rows.append(row)
            if on_run is not None:
                on_run(row)
    except KeyboardInterrupt:
        return ChunkResult(rows, True, samples, checked=checked)
    return ChunkResult(rows, False, samples, checked=checked)


_WORKER_CACHE: dict[tuple, tuple[Graph, str | None]] = {}


def _chunk_job(
    root,
    path: str,
    mission: str | None,
    backend: str,
    seed: int,
    runs,
    vary_texts,
    time_limit,
    architecture=None,
    verilog=None,
):
    """One worker's share (a top-level function, so that worker processes can run it); the design comes as
    its parsed YAML (``root``), so that a worker needs no file, ``architecture`` as the caller's override and
    ``verilog`` as the caller's Verilog (so that no worker has to generate it again)."""
    from ..back.verilog import controller_verilog
    from ..ir import build_graph
    from ..plant.uncertainty import parse_distribution
    from ..spec import parse_design

    key = (path, mission, backend, architecture, json.dumps(root.plain(), sort_keys=True, default=str))
    if key not in _WORKER_CACHE:  # a worker keeps the graph and the Verilog for its next share
        _WORKER_CACHE.clear()
        graph = build_graph(parse_design(root, path), mission, architecture=architecture)
        text = None
        if backend == "verilator":
            text = verilog if verilog is not None else controller_verilog(graph, graph.design.name)
        _WORKER_CACHE[key] = (graph, text)
    graph, text = _WORKER_CACHE[key]
    vary = {k: parse_distribution(k, t) for k, t in vary_texts.items()}
    res = simulate_runs(graph, backend, seed, runs, vary, time_limit=time_limit, verilog=text)
    for row in res.rows:  # the workers' paths come back thinned: the plot needs no more
        row.path = row.path[::4]
    return res


def _threads(
    graph: Graph,
    seed: int,
    numbers: Sequence[int],
    vary: Mapping[str, Distribution],
    time_limit: float | None,
    workers: int,
    verilog: str | None,
    on_run: Callable[[RunRow], None],
    on_progress: Callable[[int, float], None],
    check: _Check,
) -> tuple[str, int, bool]:
    """The verilator batches of a campaign on ``workers`` threads of this process (see :func:`run_campaign`):
    the runs dealt out round-robin, at most :data:`BATCH` trucks per batch. ``on_progress(done, fraction)``
    hears the runs finished in the batches under way and the share of the campaign flown. Returns the pool's
    description, the truck-samples simulated and whether a Ctrl-C interrupted it (the finished runs are kept:
    the threads are told to stop and hand back theirs). A batch whose hardware disagrees with the bit-true
    model stops the others too (``check`` hears of it)."""
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    parts = max(workers, math.ceil(len(numbers) / BATCH))
    chunks = [numbers[i::parts] for i in range(parts) if numbers[i::parts]]
    design = graph.design
    limit = design.time_limit if time_limit is None else time_limit
    max_samples = math.ceil(limit / design.sample_period - 1e-9)
    cancel = threading.Event()
    lock = threading.Lock()
    under_way: dict[int, tuple[int, float]] = {}  # chunk -> (runs done, share of its samples flown)
    finished = [0.0]
    last = [time.perf_counter()]

    def job(c: int) -> ChunkResult:
        def on_sample(m: Metrics) -> None:
            with lock:
                under_way[c] = (int(m.done.sum()), m.k / max_samples)
                now = time.perf_counter()
                if now - last[0] > 0.25:
                    last[0] = now
                    done = sum(d for d, _ in under_way.values())
                    on_progress(done, (finished[0] + sum(f for _, f in under_way.values())) / len(chunks))

        return simulate_runs(
            graph, "verilator", seed, chunks[c], vary, time_limit=time_limit, verilog=verilog, on_sample=on_sample,
            cancel=cancel,
        )  # fmt: skip

    samples = 0
    interrupted = False
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="ugv-montecarlo") as ex:
        pending = {ex.submit(job, c): c for c in range(len(chunks))}
        while pending:
            try:
                done, _ = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            except KeyboardInterrupt:  # reaches this (the main) thread: tell the others, then take their runs
                interrupted = True
                cancel.set()
                continue
            for fut in done:
                c = pending.pop(fut)
                if fut.cancelled():
                    continue
                res = fut.result()
                interrupted |= res.interrupted and not check.failed
                if check.add(res):
                    cancel.set()
                with lock:
                    under_way.pop(c, None)
                    finished[0] += 1
                    samples += res.truck_samples
                    for row in res.rows:
                        on_run(row)
            if cancel.is_set():
                for fut in pending:
                    fut.cancel()  # those not started yet
    return f"{workers} thread{'s' if workers != 1 else ''} of this process", samples, interrupted


class _Check:
    """The campaign's bit-true check on simulated hardware, summed over its batches: the truck-samples checked
    and the first divergence (of the lowest run, where batches side by side found several)."""

    def __init__(self) -> None:
        self.checked = 0
        self.divergence: dict[str, Any] | None = None

    @property
    def failed(self) -> bool:
        return self.divergence is not None

    def add(self, res: ChunkResult) -> bool:
        """Take a batch's check; true if it found a divergence."""
        self.checked += res.checked
        d = res.mismatch
        if d is not None and (
            self.divergence is None or (d["run"], d["sample"]) < (self.divergence["run"], self.divergence["sample"])
        ):
            self.divergence = d
        return d is not None

    def report(self) -> dict[str, Any]:
        return {"truck_samples": self.checked, "agree": self.divergence is None, "first_divergence": self.divergence}


@dataclass
class CampaignResult:
    table: RunTable  # the finished runs, on disk
    runs_requested: int
    wall_s: float
    truck_samples: int
    interrupted: bool
    pool: str
    #: On simulated hardware (verilator): the bit-true model's check of every sample of every run, as
    #: ``simulate``'s ``bit_true_check`` with the run of the first divergence; the campaign stopped there.
    bit_true_check: dict[str, Any] | None = None

    @property
    def rows(self) -> list[RunRow]:
        """Every finished run in run order, read back into memory (a library caller's small campaign; the
        command line streams ``table`` instead)."""
        return self.table.rows()


def run_campaign(
    graph: Graph,
    backend: str,
    runs: int,
    seed: int,
    vary: Mapping[str, Distribution],
    *,
    time_limit: float | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int, int, float], None] | None = None,
    architecture: str | None = None,
    verilog: str | None = None,
    spool: Path | None = None,
) -> CampaignResult:
    """Run ``runs`` missions; ``progress(done, total, failed, eta_s)`` is called now and then.

    The rows go to a :class:`RunTable` on disk as they finish (an unnamed file in ``spool``, else the system's
    temporary folder), so memory does not grow with ``runs``.

    ``architecture`` is the override ``graph`` was built with (``build_graph(..., architecture=)``), if any:
    worker processes rebuild the graph from the design and need it to build the same hardware. ``verilog`` is
    the controller's Verilog for ``verilator`` if the caller has it already (else it is generated once here).

    On ``verilator``, ``workers`` > 1 are threads of this process, not processes: the Verilated batches step in
    C++ without Python's lock, so one thread's models clock while another's trucks move, and no process has
    to start, import and build the design first (seconds, on a campaign of seconds). Elsewhere they are
    processes (``scheduler``: a Dask cluster's).
    """
    from ..wordlength.pool import make_pool

    t0 = time.perf_counter()
    numbers = range(runs)  # not a list: ten million ints are 300 MB
    table = RunTable(runs, [n for n in varied_names() if n in vary], spool)
    finished = [0]  # rows reported (a row of an interrupted batch may come twice; the table keeps one)
    failed = [0]
    interrupted = False
    samples = 0
    check = _Check()
    design = graph.design
    limit = design.time_limit if time_limit is None else time_limit
    max_samples = math.ceil(limit / design.sample_period - 1e-9)

    def eta(done_fraction: float) -> float:
        el = time.perf_counter() - t0
        return el * (1 - done_fraction) / done_fraction if done_fraction > 0 else math.nan

    def on_run(row: RunRow) -> None:
        table.add((row,))
        finished[0] += 1
        failed[0] += not row.completed
        if progress is not None:
            progress(finished[0], runs, failed[0], eta(finished[0] / runs))

    text = verilog
    if backend == "verilator" and text is None:  # one Verilog text for every batch and every worker
        from ..back.verilog import controller_verilog

        text = controller_verilog(graph, design.name)
    if workers <= 1 and scheduler is None:
        pool_name = "this process"
        chunks = [numbers[i : i + BATCH] for i in range(0, runs, BATCH)]
        for c, chunk in enumerate(chunks):
            before = finished[0]

            def on_sample(m: Metrics, c: int = c, before: int = before) -> None:
                if progress is not None:
                    done = before + int(m.done.sum())
                    progress(done, runs, failed[0], eta((c + m.k / max_samples) / len(chunks)))

            res = simulate_runs(
                graph,
                backend,
                seed,
                chunk,
                vary,
                time_limit=time_limit,
                on_run=on_run,
                on_sample=on_sample,
                verilog=text,
            )
            samples += res.truck_samples
            mismatch = check.add(res)
            if res.interrupted or mismatch:  # keep this chunk's finished runs (some may have been reported)
                table.add(res.rows)
                interrupted = res.interrupted
                break
    elif backend == "verilator" and scheduler is None:

        def on_progress(under_way: int, fraction: float) -> None:
            if progress is not None:
                progress(finished[0] + under_way, runs, failed[0], eta(fraction))

        pool_name, samples, interrupted = _threads(
            graph, seed, numbers, vary, time_limit, workers, text, on_run, on_progress, check
        )
    else:
        pool = make_pool(workers, scheduler)
        pool_name = pool.describe()
        parts = max(pool.workers, math.ceil(runs / BATCH))
        chunks = [numbers[i::parts] for i in range(parts) if numbers[i::parts]]
        texts = {k: d.text for k, d in vary.items()}
        try:
            with pool:
                mission = graph.mission.name
                calls = [
                    (design.root, design.path, mission, backend, seed, c, texts, time_limit, architecture, text)
                    for c in chunks
                ]
                try:
                    for _, res in pool.map_unordered(_chunk_job, calls):
                        samples += res.truck_samples
                        for row in res.rows:
                            on_run(row)
                        if check.add(res):
                            pool.cancel()
                            break
                except KeyboardInterrupt:
                    pool.cancel()
                    interrupted = True
        except KeyboardInterrupt:
            interrupted = True
    hardware = backend == "verilator"
    return CampaignResult(
        table, runs, time.perf_counter() - t0, samples, interrupted, pool_name, check.report() if hardware else None
    )
