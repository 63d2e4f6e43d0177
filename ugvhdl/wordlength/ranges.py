"""Range logging: the minimum and maximum of every signal over the chosen missions, from the float reference.

The float backend (the thesis' Simulink level) runs every mission once; a recording variant of it keeps, for
every signal and state register of the design, the smallest and largest value and the sample where each
occurred, and the first sample where the value left the format the design gives it — an overflow risk: the
fixed-point design would wrap or saturate there. The same runs give the reference path that the word-length
search compares against (the truck's x, y at every sample).

Integer bits follow from a range with a stated safety margin: the format must hold ``margin`` times the
largest magnitude seen (1.25 by default: 25 % headroom beyond what the missions needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..fixed import Format
from ..ir import Graph
from ..sim import FloatBackend, run_mission

__all__ = [
    "DEFAULT_MARGIN",
    "MissionReference",
    "OverflowRisk",
    "RangeLog",
    "SignalRange",
    "int_bits_for",
    "record_ranges",
]

DEFAULT_MARGIN = 1.25


@dataclass
class SignalRange:
    """The range of one signal over the missions, and where its extremes were."""

    signal: str
    format: Format | None
    lo: float = math.inf
    hi: float = -math.inf
    lo_at: tuple[str, int] = ("", -1)  # (mission, sample)
    hi_at: tuple[str, int] = ("", -1)

    @property
    def magnitude(self) -> float:
        return max(abs(self.lo), abs(self.hi))

    def to_json(self) -> dict[str, Any]:
        return {
            "format": str(self.format) if self.format is not None else None,
            "min": self.lo,
            "max": self.hi,
            "min_at": {"mission": self.lo_at[0], "sample": self.lo_at[1]},
            "max_at": {"mission": self.hi_at[0], "sample": self.hi_at[1]},
        }


@dataclass
class OverflowRisk:
    """A signal whose float value left its format's range: the first time, and how often."""

    signal: str
    format: Format
    mission: str
    sample: int
    time: float
    value: float
    samples: int = 1  # how many samples were outside

    def message(self) -> str:
        return (
            f"{self.signal} ({self.format}, {self.format.min_real:g} to {self.format.max_real:g}) reached "
            f"{self.value:.6g} in mission '{self.mission}' at sample {self.sample} (t = {self.time:.1f} s); "
            f"outside its format in {self.samples} sample{'s' if self.samples != 1 else ''}"
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "signal": self.signal,
            "format": str(self.format),
            "format_range": [self.format.min_real, self.format.max_real],
            "mission": self.mission,
            "sample": self.sample,
            "time_s": self.time,
            "value": self.value,
            "samples_outside": self.samples,
        }


@dataclass
class MissionReference:
    """The float run of one mission: the path to compare with, and whether it reached every waypoint."""

    mission: str
    xy: np.ndarray  # (samples, 2): the truck's position at the start of every sample
    completed: bool
    waypoints_reached: int
    waypoints_total: int

    @property
    def samples(self) -> int:
        return int(self.xy.shape[0])


@dataclass
class RangeLog:
    ranges: dict[str, SignalRange] = field(default_factory=dict)
    overflows: dict[str, OverflowRisk] = field(default_factory=dict)
    references: dict[str, MissionReference] = field(default_factory=dict)

    def range_of(self, signals: tuple[str, ...]) -> tuple[float, float] | None:
        seen = [self.ranges[s] for s in signals if s in self.ranges and self.ranges[s].lo <= self.ranges[s].hi]
        if not seen:
            return None
        return min(r.lo for r in seen), max(r.hi for r in seen)

    def to_json(self) -> dict[str, Any]:
        return {
            "signals": {k: self.ranges[k].to_json() for k in sorted(self.ranges)},
            "overflow_risks": [self.overflows[k].to_json() for k in sorted(self.overflows)],
        }


class _RecordingFloat(FloatBackend):
    """The float backend, keeping min/max with their samples and the first excursion out of each format."""

    def __init__(self, graph: Graph, log: RangeLog, n: int = 1) -> None:
        super().__init__(graph, n)
        self.log = log
        self.k = 0
        self.xy: list[tuple[float, float]] = []
        self.formats: dict[str, Format] = dict(graph.formats)
        self.formats.update(graph.state_formats())
        # A connection that resizes is a format of its own: checked at the destination port.
        self.resized = {e.dst: (e.src, e.conn.resize.format) for e in graph.edges if e.conn.resize is not None}

    def _observe(self, name: str, value: np.ndarray, fmt: Format | None) -> None:
        v = np.asarray(value, dtype=float)
        lo, hi = float(np.min(v)), float(np.max(v))
        r = self.log.ranges.get(name)
        if r is None:
            r = self.log.ranges[name] = SignalRange(name, fmt)
        m = self.graph.mission.name
        if lo < r.lo:
            r.lo, r.lo_at = lo, (m, self.k)
        if hi > r.hi:
            r.hi, r.hi_at = hi, (m, self.k)
        if fmt is None:
            return
        out = (v < fmt.min_real) | (v > fmt.max_real)
        if np.any(out):
            o = self.log.overflows.get(name)
            if o is None:
                worst = float(v[np.argmax(np.abs(v) * out)])
                t = self.k * self.graph.design.sample_period
                self.log.overflows[name] = OverflowRisk(name, fmt, m, self.k, t, worst, 0)
                o = self.log.overflows[name]
            o.samples += 1

    def observe(self, signals: dict[str, np.ndarray], state: dict[str, np.ndarray]) -> None:
        self.xy.append((float(signals["x"][0]), float(signals["y"][0])))
        for name, v in signals.items():
            self._observe(name, v, self.formats.get(name))
        for dst, (src, fmt) in self.resized.items():
            self._observe(f"{dst} (resize)", signals[src], fmt)
        for name, v in state.items():
            self._observe(name, v, self.formats.get(name))
        self.k += 1


def record_ranges(graphs: dict[str, Graph], log: RangeLog | None = None) -> RangeLog:
    """Fly every mission on the recording float backend; ranges, overflow risks and reference paths."""
    log = log or RangeLog()
    for mission, g in graphs.items():
        be = _RecordingFloat(g, log)
        run = run_mission(g, be, record=False)
        reached = int(run.waypoints_reached[0]) if run.waypoints_reached is not None else 0
        log.references[mission] = MissionReference(
            mission,
            np.asarray(be.xy, dtype=float).reshape(-1, 2),
            bool(run.arrived[0]) if run.arrived is not None else False,
            reached,
            run.waypoints_total,
        )
    return log


def int_bits_for(lo: float, hi: float, signed: bool, margin: float = DEFAULT_MARGIN) -> int:
    """The fewest integer bits (sign included) whose format holds ``margin`` times the range [lo, hi].

    With ``frac`` fractional bits the format's largest value is ``2**(int-1) - 2**-frac``; the margin leaves
    room above the range, so that bound is ignored here (it only matters within one LSB of a power of two).
    """
    if not (1 <= margin < math.inf):  # NaN fails too
        raise ValueError(f"the safety margin must be at least 1 (no headroom), not {margin}.")
    mag = max(abs(lo), abs(hi)) * margin
    if not signed and lo < 0:
        raise ValueError(f"an unsigned format cannot hold the negative value {lo}.")
    if mag <= 0:
        return 1
    bits = max(0, math.floor(math.log2(mag)) + 1)  # 2**bits > mag
    return bits + 1 if signed else max(1, bits)
