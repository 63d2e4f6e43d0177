"""The quantisation error budget: how far the truck strays from the float path with only one format quantised.

Each entry of the budget is one format knob (a group of signals that share a format): the mission is flown in
float64 with just those signals rounded into their format — inputs as their gateways round, block outputs as
the block's resize rounds (``rounding`` parameter, truncate by default), constants and waypoints to nearest —
and its error is the largest distance from the float path over the samples both runs have. A block whose
internal word lengths were searched (the CORDIC's width and iterations) computes its output bit-true in that
entry, from its inputs at a fine resolution (their rounding belongs to the entries of their sources). The
entries are not additive (the closed loop is not linear), so the budget also states the error of the whole
fixed-point design; the share of an entry is its error over the sum of all entries.

All entries of a mission run as one batch of trucks (numpy over the truck axis): truck *i* quantises entry
*i*, truck 0 quantises nothing and must retrace the float reference exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..fixed import Format, Overflow, Rounding, quantize, to_real
from ..ir import Graph, Ref
from ..sim import FloatBackend, run_mission
from ..sim.backends import SampleResult, evaluate

__all__ = ["BudgetEntry", "BudgetPoint", "error_budget"]


@dataclass(frozen=True)
class BudgetPoint:
    """One entry to measure: the signals (and ``block.state`` registers) rounded, blocks run bit-true."""

    name: str
    signals: tuple[str, ...]
    bit_true_blocks: tuple[str, ...] = ()


@dataclass
class BudgetEntry:
    name: str
    signals: tuple[str, ...]
    error_m: dict[str, float] = field(default_factory=dict)  # per mission

    @property
    def worst_m(self) -> float:
        return max(self.error_m.values(), default=0.0)

    def to_json(self) -> dict[str, Any]:
        return {"signals": list(self.signals), "error_m": self.error_m, "worst_m": self.worst_m}


def _rounding_of(graph: Graph, signal: str) -> Rounding:
    d = graph.design
    if "." not in signal:
        return d.inputs[signal].rounding
    ref = Ref.parse(signal)
    block = graph.blocks[ref.block]
    if block.BUDGET_ROUNDING is not None:
        return block.BUDGET_ROUNDING  # the block type says so: constants and waypoints are quantised to nearest
    if ref.port in block.state_formats:
        return Rounding.TRUNCATE  # state registers take a truncating resize
    r = block.p.get("rounding")
    return Rounding(r) if r is not None else Rounding.TRUNCATE


def _fine_clone(block):
    """The block with fine inputs (same integer bits, 40 more fractional), so that its bit-true entry measures
    its own arithmetic and not the rounding of its inputs (that belongs to the entries of its sources). Blocks
    that require their input format keep it."""
    if block.INPUT_FORMAT_PARAM is not None:
        return block
    clone = type(block)(block.spec, block.design, block.mission)
    fine = {}
    for p, f in block.in_formats.items():
        width = min(62, f.int_bits + 40)
        fine[p] = Format(f.signed, width, width - f.int_bits)
    clone.infer(fine)
    return clone


class _QuantisedFloat(FloatBackend):
    """Float64 everywhere, except that truck *i* rounds the signals of point *i* (masks over the batch)."""

    def __init__(self, graph: Graph, points: Sequence[BudgetPoint]) -> None:
        n = len(points) + 1
        super().__init__(graph, n)
        self.masks: dict[str, np.ndarray] = {}
        self.bit_true: dict[str, np.ndarray] = {}
        known = set(graph.formats) | set(graph.state_formats())
        for i, p in enumerate(points, start=1):
            for s in p.signals:
                if s not in known:
                    raise ValueError(f"budget entry '{p.name}': the design has no signal '{s}'.")
                self.masks.setdefault(s, np.zeros(n, dtype=bool))[i] = True
            for b in p.bit_true_blocks:
                self.bit_true.setdefault(b, np.zeros(n, dtype=bool))[i] = True
        self.formats = {**graph.formats, **graph.state_formats()}
        self.clones = {b: _fine_clone(graph.blocks[b]) for b in self.bit_true}
        self.fixed_states = {b: self.clones[b].fixed_state(n) for b in self.bit_true}
        self.xy: list[np.ndarray] = []

    def _q(self, name: str, v: np.ndarray) -> np.ndarray:
        mask = self.masks.get(name)
        if mask is None:
            return v
        fmt: Format = self.formats[name]
        v = np.asarray(v, dtype=float)
        q = np.asarray(to_real(quantize(v, fmt, _rounding_of(self.graph, name), Overflow.SATURATE), fmt), dtype=float)
        return np.where(mask, q, v)

    def _step(self, block, ins, state):
        outs, new_state = block.float_step(ins, state)
        name = block.name
        if name in self.bit_true:
            clone = self.clones[name]
            raw_in = {
                p: quantize(np.asarray(v, dtype=float), clone.in_formats[p], Rounding.ROUND, Overflow.SATURATE)
                for p, v in ins.items()
            }
            raw_out, self.fixed_states[name] = clone.fixed_step(raw_in, self.fixed_states[name], self.events)
            mask = self.bit_true[name]
            for p, raw in raw_out.items():
                real = np.asarray(to_real(raw, block.out_formats[p]), dtype=float)
                outs[p] = np.where(mask, real, outs[p])
        outs = {p: self._q(f"{name}.{p}", v) for p, v in outs.items()}
        new_state = {k: (self._q(f"{name}.{k}", v) if not k.startswith("_") else v) for k, v in new_state.items()}
        return outs, new_state

    def compute(self, inputs: dict[str, np.ndarray]) -> SampleResult:
        g = self.graph
        ins = {k: self._q(k, np.asarray(inputs[k], dtype=float)) for k in g.design.inputs}
        self.xy.append(np.stack([np.asarray(inputs["x"], float), np.asarray(inputs["y"], float)], axis=1))
        signals, self.states = evaluate(g, ins, self.states, self._step, lambda v, f, e: v)
        outs = {n: np.asarray(signals[p.source.source], dtype=float) for n, p in g.design.outputs.items()}
        flat = {
            f"{b}.{k}": np.asarray(v) for b, st in self.states.items() for k, v in st.items() if not k.startswith("_")
        }
        return SampleResult(outs, state=flat, cycles=0)


def error_budget(
    graphs: dict[str, Graph], references: dict[str, np.ndarray], points: Sequence[BudgetPoint]
) -> list[BudgetEntry]:
    """Measure every point on every mission (one batched float run per mission)."""
    entries = [BudgetEntry(p.name, p.signals) for p in points]
    for mission, g in graphs.items():
        ref = references[mission]
        be = _QuantisedFloat(g, points)
        dt = g.design.sample_period
        run_mission(g, be, n=len(points) + 1, time_limit=len(ref) * dt, record=False)
        xy = np.stack(be.xy)  # (samples, trucks, 2)
        n = min(len(ref), xy.shape[0])
        dev = np.hypot(xy[:n, :, 0] - ref[:n, None, 0], xy[:n, :, 1] - ref[:n, None, 1])
        worst = dev.max(axis=0) if n else np.zeros(xy.shape[1])
        if not math.isclose(float(worst[0]), 0.0, abs_tol=1e-9):
            raise RuntimeError(f"the unquantised truck strayed {worst[0]:.3g} m from the float run ({mission}).")
        for i, e in enumerate(entries, start=1):
            e.error_m[mission] = float(worst[i])
    return entries
