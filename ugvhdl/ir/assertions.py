"""The design file's assertions (``assert:``): each a one-bit expression over named signals of the graph.

An assertion is an ``expr`` block outside the graph: its signals are its inputs (in the formats the graph gives
them), its ``params`` its constants, and its expression the one assignment ``holds = EXPRESSION``, so the expr
block's reader and translation type it and locate its mistakes, and its datapath is what the bit-true model
(``simulate``, every sample) and the formal check (``prove``, at every ``done``) evaluate. Nothing of it is
hardware of the core.

A signal is what the core holds when a sample is done: a design input (the value latched at ``start``), an
output, a block's output (``block`` or ``block.port``) or a block's state register (``block.register``, its
value after the sample's update).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..blocks.expr import ExprBlock, ExprOutput
from ..errors import DesignError, DesignErrors, DesignWarning, Location
from ..fixed import Format, Overflow, Rounding
from ..ops import BIT, Datapath, FixedModel
from ..spec.design import AssertSpec, BlockSpec
from ..spec.schema import did_you_mean

if TYPE_CHECKING:
    from .graph import Graph

__all__ = ["Assertion", "AssertionFailure", "build_assertions", "check_assertions"]

#: The name of an assertion's one result in its datapath.
RESULT = "holds"


class _AssertionBlock(ExprBlock):
    """The expr block of one assertion; no ``TYPE``, so no design can name it as a block."""

    INPUT_NOUN = "signal"
    NAME_KINDS = "a signal or parameter"

    @property
    def label(self) -> str:
        return f"assertion '{self.name}'"

    @property
    def subject(self) -> str:
        return self.label

    def warn(self, message: str, param: str | None = None) -> None:
        self.remarks.append(DesignWarning(f"{self.label}: {message}", self.loc(param)))


@dataclass
class Assertion:
    """One checked assertion: its signals (its name -> the graph's signal and format) and its datapath."""

    name: str
    loc: Location
    #: name in the expression -> (the signal as the graph names it: ``x``, ``block.port``, ``block.register``;
    #: whether it is a state register; its format)
    signals: dict[str, tuple[str, bool, Format]]
    datapath: Datapath
    text: str
    #: name in the expression -> where its signal is named in the file
    locs: dict[str, Location]

    def __post_init__(self) -> None:
        self._model = FixedModel(self.datapath)

    def holds(self, signals: Mapping[str, Any], states: Mapping[str, Mapping[str, Any]], n: int) -> np.ndarray:
        """Per truck, whether the assertion holds on one sample's raw ``signals`` (every signal of
        ``ugvhdl.sim.evaluate``) and its new ``states`` (block -> register -> raw)."""
        ins = {}
        for local, (src, state, _) in self.signals.items():
            if state:
                block, _, reg = src.rpartition(".")
                ins[local] = states[block][reg]
            else:
                ins[local] = signals[src]
        outs, _, _ = self._model.run(ins, {}, n)
        return np.broadcast_to(np.asarray(outs[RESULT]).reshape(-1), (n,)) != 0


@dataclass(frozen=True)
class AssertionFailure:
    """The first sample on which an assertion did not hold."""

    name: str
    loc: Location
    sample: int
    time_s: float
    values: dict[str, float]  # the signals' real values on that sample

    def message(self) -> str:
        shown = ", ".join(f"{k} = {v:.6g}" for k, v in self.values.items())
        return (
            f"{self.loc}: assertion failed: '{self.name}' (line {self.loc.line}) does not hold on sample "
            f"{self.sample} (t = {self.time_s:g} s): {shown}."
        )

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "line": self.loc.line, "sample": self.sample, "values": self.values}


def _signals(graph: Graph) -> dict[str, tuple[str, bool, Format]]:
    """Every name an assertion may bind, as written (``x``, ``steering``, ``heading_ctl``, ``speed_ctl.acc``)."""
    out: dict[str, tuple[str, bool, Format]] = {}
    for name, fmt in graph.formats.items():
        out[name] = (name, False, fmt)
    for name, block in graph.blocks.items():
        if len(block.OUTPUTS) == 1:
            out[name] = (f"{name}.{block.OUTPUTS[0]}", False, graph.formats[f"{name}.{block.OUTPUTS[0]}"])
        for reg, fmt in block.state_formats.items():
            if not reg.startswith("_") and not reg.startswith("held_"):
                out.setdefault(f"{name}.{reg}", (f"{name}.{reg}", True, fmt))
    for name, p in graph.design.outputs.items():
        if p.source is not None and p.source.source in graph.formats:
            out.setdefault(name, (p.source.source, False, graph.formats[p.source.source]))
    return out


def build_assertions(graph: Graph) -> list[Assertion]:
    """The design's assertions, typed against the graph; every mistake of all of them at once."""
    specs: Mapping[str, AssertSpec] = graph.design.asserts
    if not specs:
        return []
    known = _signals(graph)
    errors: list[DesignError] = []
    out = []
    for name, a in specs.items():
        bound: dict[str, tuple[str, bool, Format]] = {}
        for local, conn in a.signals.items():
            if conn.source in known:
                bound[local] = known[conn.source]
            else:
                hint = did_you_mean(conn.source, sorted(known))
                errors.append(
                    DesignError(
                        f"signal '{local}' of assertion '{name}' names '{conn.source}', which is no input, output, "
                        f"block output or state register of the design{hint}",
                        conn.loc,
                    )
                )
        if len(bound) != len(a.signals):
            continue
        result = ExprOutput(RESULT, None, Rounding.TRUNCATE, Overflow.WRAP, a.loc)
        params = {"params": a.params, "state": {}, "outputs": {RESULT: result}, "do": a.expr, "expr": None}
        spec = BlockSpec(name, "expr", dict(a.signals), params, a.loc)
        gain = next(iter(graph.blocks.values())).gain_width if graph.blocks else None
        block = _AssertionBlock(spec, graph.design, graph.mission, gain, graph.family)
        try:
            formats = block.infer({local: fmt for local, (_, _, fmt) in bound.items()})
        except DesignErrors as exc:
            errors.extend(exc.errors)
            continue
        graph.remarks.extend(block.remarks)
        text = a.expr.source.strip()
        if formats[RESULT] != BIT:
            errors.append(
                DesignError(
                    f"assertion '{name}' must be a condition (a comparison, 'and', 'or' or 'not': one bit), but "
                    f"'{text}' is {formats[RESULT]}.",
                    a.expr.node.loc,
                )
            )
            continue
        dp = Datapath(name)
        block.build(dp, {p: dp.input(p, f) for p, f in block.in_formats.items()})
        out.append(Assertion(name, a.loc, bound, dp, text, {k: c.loc for k, c in a.signals.items()}))
    if errors:
        raise DesignErrors(errors)
    return out


def check_assertions(
    assertions: list[Assertion],
    failures: dict[str, AssertionFailure],
    first_sample: int,
    trucks: int,
    sample_period: float,
    signals: Mapping[str, Any],
    states: Mapping[str, Mapping[str, Any]],
) -> None:
    """Record in ``failures`` the first sample each assertion fails on. The values hold ``trucks`` entries per
    sample for one or more samples from ``first_sample`` on (sample-major, as ``BitTrueCheck`` batches them);
    on a failure, the values of the first truck that failed."""
    if not assertions:
        return
    n = max([np.size(v) for v in signals.values()] + [np.size(v) for st in states.values() for v in st.values()] + [1])
    for a in assertions:
        if a.name in failures:
            continue
        ok = a.holds(signals, states, n)
        if not ok.all():
            j = int(np.argmin(ok))
            values = {}
            for local, (src, state, fmt) in a.signals.items():
                block, _, reg = src.rpartition(".")
                raw = np.asarray(states[block][reg] if state else signals[src]).reshape(-1)
                values[local] = int(raw[j if raw.size > 1 else 0]) / 2**fmt.frac
            sample = first_sample + j // trucks
            failures[a.name] = AssertionFailure(a.name, a.loc, sample, round(sample * sample_period, 9), values)
