"""The closed loop: the numpy truck and one controller backend, sample by sample.

Each sample the plant senses the signals the design reads (by name, :mod:`ugvhdl.plant.model`: for the rc_truck
the heading is wrapped to (-π, π], as a compass gives it), the design's sensors act on them, the controller
computes, and its outputs are held over the sample period while the plant advances exactly (zero-order hold).
With a ``vehicle:`` section the outputs reach the plant as pulses in whole ticks, and the speed inputs come from
the wheel encoder's counts (:mod:`.vehicle_io`), on every backend.
The loop stops when every truck has reached its last waypoint or diverged, or when the time limit has passed.
A truck *diverges* when an unstable loop runs its state or its controller's outputs out of float64, or a sensed
reading is no finite number (a sensor error near float64's limit, which the design checker refuses): that truck
stops there (its state, waypoint and arrival are frozen, and it has not arrived unless it had before), and the
other trucks of the batch drive on, so one absurd sampled truck does not end a Monte Carlo batch. A single truck
thus ends its run where it diverged (``diverged_at_s``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..ir import Graph
from ..plant.model import plant_model, wrap_pi
from ..plant.uncertainty import TruckSample
from ..spec.sensing import validity_of
from .backends import Arrays, Backend, SampleResult, get_backend
from .path import path_errors
from .sensors import SensorBank
from .vehicle_io import VehicleIO

__all__ = ["MissionRun", "run_mission", "wrap_pi"]


def _native(x: Any) -> Any:
    """A numpy scalar as the Python number it holds (ints stay ints in the float backend's trace)."""
    return x.item() if hasattr(x, "item") else x


@dataclass
class MissionRun:
    """Everything one closed-loop run produced (truck 0 of the batch is the one traced)."""

    backend: str
    mission: str
    graph: Graph
    rows: list[dict[str, Any]] = field(default_factory=list)
    samples: int = 0
    cycles: int = 0
    wall_s: float = 0.0
    waypoints_reached: np.ndarray | None = None
    arrived: np.ndarray | None = None
    events: dict[str, int] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    diverged_s: float | None = None  # when truck 0's loop overflowed float64 (and it stopped), if it did
    diverged: np.ndarray | None = None  # per truck: when it diverged (s), NaN if it did not
    #: Simulated hardware only: the bit-true model's check of every sample (:class:`.backends.BitTrueCheck`).
    model_check: dict[str, Any] | None = None
    #: The design's assertions that failed (``ugvhdl.ir.assertions.AssertionFailure``), in the design's order.
    assertion_failures: list[Any] = field(default_factory=list)

    @property
    def waypoints_total(self) -> int:
        return len(self.graph.mission.x)

    def path_errors(self) -> dict[str, Any]:
        """Truck 0's cross-track error to the mission path and its distance to the current waypoint over the
        traced samples (:mod:`.path`), max and rms; None without a trace."""
        rows = self.rows
        m = self.graph.mission
        return path_errors([r["x"] for r in rows], [r["y"] for r in rows], [r["waypoint"] for r in rows], (m.x, m.y))

    def summary(self) -> dict[str, Any]:
        reached = self.waypoints_reached if self.waypoints_reached is not None else np.zeros(1, dtype=int)
        arrived = self.arrived if self.arrived is not None else np.zeros(1, dtype=bool)
        last = self.rows[-1] if self.rows else {}
        g = self.graph
        return {
            "backend": self.backend,
            "mission": self.mission,
            "design": g.design.name,
            "design_path": g.design.path,
            "samples": self.samples,
            "cycles": self.cycles,
            "cycles_per_sample": g.cycles_to_done,
            "waypoints_total": self.waypoints_total,
            "waypoints_reached": int(reached[0]),
            "completed": bool(arrived[0]),
            "sim_time_s": round(self.samples * g.design.sample_period, 9),
            "final_position": [last.get("x"), last.get("y")],
            **self.path_errors(),
            "batch": int(reached.shape[0]),
            "batch_completed": int(np.count_nonzero(arrived)),
            "batch_diverged": int(np.count_nonzero(~np.isnan(self.diverged))) if self.diverged is not None else 0,
            "overflow_events": dict(sorted(self.events.items())),
            "diverged_at_s": self.diverged_s,
            **({"bit_true_check": self.model_check} if self.model_check is not None else {}),
            **({"assertions_failed": [f.to_json() for f in self.assertion_failures]} if g.assertions else {}),
            "wall_s": round(self.wall_s, 3),
        }


def _lost_readings(sensed: Arrays, names: tuple[str, ...], n: int) -> np.ndarray | None:
    """Which trucks have a reading that is not a finite number, or None if all are (the common case, tested
    with scalars for one truck: the loop around a fast simulator must stay cheap)."""
    if n == 1 and all(math.isfinite(float(sensed[s][0])) for s in names):
        return None
    lost = ~np.logical_and.reduce([np.isfinite(np.asarray(sensed[s], dtype=float)) for s in names])
    return lost if lost.any() else None


def run_mission(
    graph: Graph,
    backend: str | Backend,
    *,
    n: int = 1,
    time_limit: float | None = None,
    vcd: Path | None = None,
    record: bool = True,
    progress: Callable[[int, int, float], None] | None = None,
    trucks: TruckSample | None = None,
    seed: int = 0,
    runs: Sequence[int] | None = None,
    monitor: Callable[..., None] | None = None,
) -> MissionRun:
    """Run one mission in closed loop; ``progress(waypoint, total, sim_time)`` is called now and then.

    ``trucks`` gives each truck of the batch its own parameters and initial pose (else the design's). The
    design's sensors draw from ``seed`` and the trucks' run numbers ``runs`` (default 0..n-1).
    ``monitor(k, state, sensed, result, waypoint, arrived, diverged)`` sees every sample: the plant state and
    the waypoint index the sample started with, the sensed values, the controller's result, who has arrived and
    who has diverged (a truck is seen in the sample it diverged in, with the last state it had in range).
    """
    design = graph.design
    dt = design.sample_period
    limit = design.time_limit if time_limit is None else time_limit
    max_samples = math.ceil(limit / dt - 1e-9)
    if trucks is not None:
        n = trucks.n
    ctrl = get_backend(backend)(graph, n=n, vcd=vcd) if isinstance(backend, str) else backend
    model = plant_model(design.plant.model)
    plant = model.create(design.plant.params if trucks is None else trucks.params, dt)
    state = plant.initial(n, design.plant.initial if trucks is None else trucks.initial)
    # The design reads these signals of the plant, and the loop senses no other; an input '<signal>_valid' is
    # the loop's flag of a fresh reading of <signal> (always 1 without a sensor that drops or holds readings).
    flags = {n: s for n in design.inputs if (s := validity_of(n, model.sensed_names())) is not None}
    sensed_names = tuple(n for n in design.inputs if n not in flags)
    driven = model.DRIVEN
    plant.use(sensed_names)
    angles = [s.name for s in model.SENSED if s.angle]
    sensors = SensorBank(design.sensors, seed, range(n) if runs is None else runs, angles) if design.sensors else None
    # the truck's I/O (a design with 'vehicle:'): pulses in ticks out, the encoder's counts in
    # (bit_true is a ClassVar: read from the class, which a subclass's instance attribute cannot shadow)
    vio = VehicleIO(design, plant, type(ctrl).bit_true) if design.vehicle is not None else None
    planner = graph.planner
    run = MissionRun(ctrl.name, graph.mission.name, graph)
    waypoint = np.zeros(n, dtype=np.int64)
    arrived = np.zeros(n, dtype=bool)
    dead = np.zeros(n, dtype=bool)  # the trucks that have diverged: frozen from then on
    diverged = np.full(n, np.nan)
    k = 0
    t0 = time.perf_counter()
    last_report = [t0]

    sensed: Arrays = {}

    def sense() -> Arrays | None:
        nonlocal sensed
        if k >= max_samples or (arrived | dead).all():
            return None
        sensed = plant.sense(state, sensed_names)
        if sensors is not None:
            sensed = sensors.apply(k, sensed)
        if vio is not None:
            vio.sense(state, sensed)
        lost = _lost_readings(sensed, sensed_names, n)
        if lost is not None:  # a reading out of float64 (a sensor error near 1e308): no gateway can take it
            diverge(lost, k * dt)
            sensed = {s: np.where(lost, 0.0, np.asarray(sensed[s], dtype=float)) for s in sensed_names}
            if (arrived | dead).all():
                return None
        for flag, signal in flags.items():
            fresh = sensors.fresh.get(signal) if sensors is not None else None
            sensed[flag] = fresh.astype(float) if fresh is not None else np.ones(n)
        return sensed

    def diverge(bad: np.ndarray, at: float) -> None:
        diverged[bad & ~dead] = round(at, 9)
        dead[:] |= bad

    def apply(res: SampleResult) -> None:
        nonlocal state, k, waypoint, arrived
        held = {s.name: res.outputs[s.name] for s in driven}
        was_dead = dead.copy() if dead.any() else None
        if not all(np.isfinite(v).all() for v in held.values()):
            # the controller overflowed: there is nothing to hold for these trucks
            diverge(~np.logical_and.reduce([np.isfinite(v) for v in held.values()]), k * dt)
            if dead.all():
                return
        if vio is not None:  # the servo's and the ESC's reading of the pulses (a frozen truck's are replaced)
            held = vio.drive(res)
        if dead.any():  # the frozen trucks are stepped with zero outputs, then put back where they were
            held = {name: np.where(dead, 0.0, v) for name, v in held.items()}
        if record and not dead[0]:
            row: dict[str, Any] = {"sample": k, "time": round(k * dt, 9)}
            row.update(plant.trace(state))
            # raw integers where the backend is bit-true, real values for the float reference
            ins = res.inputs_raw if res.inputs_raw is not None else sensed
            outs = res.outputs_raw if res.outputs_raw is not None else res.outputs
            cast = int if ctrl.bit_true else _native
            for name in design.inputs:
                row[f"in_{name}"] = cast(ins[name][0])
            for name in design.outputs:
                row[f"out_{name}"] = cast(outs[name][0])
            for name, v in res.state.items():
                row[f"state_{name}"] = cast(v[0])
            row["waypoint"] = int(waypoint[0])
            if vio is not None:
                row.update(vio.trace())
            for s in driven:
                row[s.trace] = float(held[s.name][0])
            run.rows.append(row)
        before, at = state, waypoint
        state = plant.step(state, held)
        finite = plant.finite(state)
        if not finite.all():  # an unstable loop ran these trucks' state out of float64
            diverge(~finite, (k + 1) * dt)
        if dead.any():
            state = plant.freeze(dead, before, state)
        run.cycles += res.cycles
        if planner is not None:
            new_wp = np.asarray(res.state[f"{planner}.index"]).astype(np.int64)
            new_arr = np.asarray(res.state[f"{planner}.arrived"]).astype(bool)
            if was_dead is not None:  # a frozen truck keeps the status it had (from inputs still in range)
                new_wp, new_arr = np.where(was_dead, waypoint, new_wp), np.where(was_dead, arrived, new_arr)
            waypoint, arrived = new_wp, new_arr
        if monitor is not None:
            monitor(k, before, sensed, res, at, arrived, dead)
        k += 1
        now = time.perf_counter()
        if progress is not None and now - last_report[0] > 0.25:
            last_report[0] = now
            progress(int(waypoint[0]) + int(arrived[0]), run.waypoints_total, k * dt)

    with np.errstate(over="ignore", invalid="ignore"):  # a diverging truck is detected and stopped, not warned of
        ctrl.run(sense, apply)
    run.wall_s = time.perf_counter() - t0
    run.samples = k
    run.waypoints_reached = waypoint + arrived.astype(np.int64)
    run.arrived = arrived
    run.diverged = diverged
    run.diverged_s = None if math.isnan(diverged[0]) else float(diverged[0])
    run.events = dict(ctrl.events.counts)
    run.model_check = ctrl.check.report() if ctrl.check is not None else None
    run.ranges = dict(getattr(ctrl, "ranges", {}))
    failed = ctrl.assertion_failures
    run.assertion_failures = [failed[a.name] for a in graph.assertions if a.name in failed]
    if progress is not None:
        progress(int(run.waypoints_reached[0]), run.waypoints_total, k * dt)
    return run
