"""Controller backends: the same design evaluated as float reference, bit-true integers or simulated hardware.

Every backend turns the sensed plant values of one sample into controller outputs (real numbers for the plant)
and, for the bit-true backends, the raw integers of every input, output and state register — which is what the
equivalence tests compare.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from .._backends import BACKEND_NAMES, BACKENDS
from ..blocks import Events
from ..fixed import Format, overflows, quantize, quantize_float, raw_array, resize, to_real
from ..ir import Graph, Ref
from ..ir.assertions import AssertionFailure, check_assertions

__all__ = [
    "BACKENDS",
    "Backend",
    "BitTrueCheck",
    "FixedBackend",
    "FloatBackend",
    "SampleResult",
    "evaluate",
    "evaluate_fixed",
    "get_backend",
]

Arrays = dict[str, np.ndarray]


@dataclass
class SampleResult:
    """One sample's results; each value holds one entry per truck (a numpy array, or a tuple for one truck)."""

    outputs: Arrays  # real values for the plant
    inputs_raw: Arrays | None = None  # gateway-in integers (bit-true backends)
    outputs_raw: Arrays | None = None
    state: Arrays = field(default_factory=dict)  # "block.register" -> raw integers (or floats for 'float')
    cycles: int = 0  # clock cycles simulated for this sample


class Backend(ABC):
    name: ClassVar[str]
    bit_true: ClassVar[bool] = True
    #: Simulated hardware: the bit-true model runs beside it (:class:`BitTrueCheck`), counting the overflow
    #: events that the hardware does not report and checking every sample bit for bit.
    hardware: ClassVar[bool] = False

    def __init__(self, graph: Graph, n: int = 1, vcd: Path | None = None) -> None:
        self.graph = graph
        self.n = n
        self.events = Events()
        self.check: BitTrueCheck | None = BitTrueCheck(graph, self.events, n=n) if self.hardware else None
        #: The design's assertions that failed, with the first sample each failed on: checked on the bit-true
        #: values (the fixed backend's own, a hardware backend's through its bit-true check).
        self.assertion_failures: dict[str, AssertionFailure] = self.check.failures if self.check is not None else {}
        self._sample = 0
        if vcd is not None and not self.supports_vcd:
            raise ValueError(f"the '{self.name}' backend simulates no hardware, so it cannot write a VCD file.")
        self.vcd = vcd
        self._in_ports = [
            (name, p.format, p.rounding, p.overflow, p.format.min_real, p.format.max_real)
            for name, p in graph.design.inputs.items()
        ]
        self._out_ports = [(name, p.format) for name, p in graph.design.outputs.items()]

    supports_vcd: ClassVar[bool] = False

    def run(self, sense: Callable[[], Arrays | None], apply: Callable[[SampleResult], None]) -> None:
        """Drive the closed loop: ``sense`` gives the next sample's inputs (None: stop), ``apply`` takes results."""
        inputs = sense()
        while inputs is not None:
            res = self.compute(inputs)
            if self.check is not None:
                self.check.add(res)
            apply(res)
            inputs = sense()
        if self.check is not None:
            self.check.flush()

    @abstractmethod
    def compute(self, inputs: Arrays) -> SampleResult: ...

    # gateways shared by the bit-true backends ------------------------------------------------------------

    def gateway_in(self, inputs: Arrays) -> Arrays:
        """The sensed values quantised into the input formats, as raw integers (one array per input)."""
        if self.n == 1:
            return {name: np.array([q]) for name, q in self.gateway_in_one(inputs).items()}
        raw = {}
        for name, fmt, rnd, ovf, lo, hi in self._in_ports:
            x = np.asarray(inputs[name], dtype=float)
            raw[name] = np.asarray(quantize(x, fmt, rnd, ovf))
            self.events.count(f"in.{name}", (x < lo) | (x > hi))
        return raw

    def gateway_in_one(self, inputs: Arrays) -> dict[str, int]:
        """:meth:`gateway_in` for one truck, as plain ints: the scalar path of quantize is much faster per
        call, which matters to the backends that hand each sample to a fast simulator."""
        raw = {}
        for name, fmt, rnd, ovf, lo, hi in self._in_ports:
            v = float(inputs[name][0])
            raw[name] = quantize_float(v, fmt, rnd, ovf)
            if not lo <= v <= hi:
                self.events.count(f"in.{name}", True)
        return raw

    def gateway_out(self, raw: Arrays) -> Arrays:
        """Raw output integers converted back to real values for the plant."""
        if self.n == 1:
            return {
                n: np.array(v) for n, v in self.gateway_out_one({n: int(raw[n][0]) for n, _ in self._out_ports}).items()
            }
        return {n: np.asarray(to_real(raw[n], fmt), dtype=float) for n, fmt in self._out_ports}

    def gateway_out_one(self, raw: dict[str, int]) -> dict[str, tuple[float]]:
        """:meth:`gateway_out` for one truck (to_real's scalar path), one-element tuples."""
        return {n: (to_real(raw[n], fmt),) for n, fmt in self._out_ports}


def evaluate(graph: Graph, inputs: Arrays, states: dict[str, Arrays], step: Callable, resize_edge: Callable):
    """Evaluate the graph once (one sample) in the graph's order; returns all signals and the new states.

    The registered outputs (read straight from a state register) are known before any block steps, from the
    state before the sample: a block in a feedback loop reads one before its own block steps (and updates);
    at a lower rate, on the samples its block skips, it is the held output (:meth:`Block.registered_value`).
    """
    signals: Arrays = dict(inputs)
    for text in graph.registered:
        ref = Ref.parse(text)
        signals[text] = graph.blocks[ref.block].registered_value(ref.port, states[ref.block])
    new_states: dict[str, Arrays] = {}
    for name, block in graph.blocks.items():
        ins = {}
        for e in graph.inputs_of(name):
            v = signals[e.src]
            if e.conn.resize is not None:
                v = resize_edge(v, graph.formats[e.src], e)
            ins[e.dst.port] = v
        outs, new_states[name] = step(block, ins, states[name])
        for port, v in outs.items():
            signals[f"{name}.{port}"] = v
    return signals, new_states


def evaluate_fixed(graph: Graph, raw_in: Arrays, states: dict[str, Arrays], events: Events):
    """:func:`evaluate` with the bit-true faces: every signal and the new states; overflow events to ``events``."""

    def resize_edge(v, src_fmt, e):
        r = e.conn.resize
        flags = overflows(v, src_fmt, r.format, r.rounding)
        if e.dst.block is not None:  # a block at a lower rate uses its input only on its own samples
            flags = np.logical_and(flags, graph.blocks[e.dst.block].computes(states[e.dst.block]))
        events.count(str(e.dst), flags)
        return resize(v, src_fmt, r.format, r.rounding, r.overflow)

    return evaluate(graph, raw_in, states, lambda b, i, s: b.fixed_step(i, s, events), resize_edge)


def _flat_state(states: dict[str, Arrays]) -> Arrays:
    return {f"{b}.{k}": np.asarray(v) for b, s in states.items() for k, v in s.items() if not k.startswith("_")}


class FloatBackend(Backend):
    """The float64 reference: the Simulink level of the thesis (no quantisation anywhere)."""

    name = "float"
    bit_true = False

    def __init__(self, graph: Graph, n: int = 1, vcd: Path | None = None) -> None:
        super().__init__(graph, n, vcd)
        self.states = {name: b.float_state(n) for name, b in graph.blocks.items()}
        self.ranges: dict[str, tuple[float, float]] = {}

    def compute(self, inputs: Arrays) -> SampleResult:
        ins = {k: np.asarray(inputs[k], dtype=float) for k in self.graph.design.inputs}
        signals, self.states = evaluate(
            self.graph, ins, self.states, lambda b, i, s: b.float_step(i, s), lambda v, f, e: v
        )
        state = _flat_state(self.states)
        self.observe(signals, state)
        outs = {n: np.asarray(signals[p.source.source], dtype=float) for n, p in self.graph.design.outputs.items()}
        return SampleResult(outs, state=state, cycles=0)

    def observe(self, signals: Arrays, state: Arrays) -> None:
        """Called once per sample with every signal and the new state: keeps their min and max (the ranges
        that word-length selection starts from; subclasses record more)."""
        for name, v in (*signals.items(), *state.items()):
            lo, hi = float(np.min(v)), float(np.max(v))
            old = self.ranges.get(name)
            self.ranges[name] = (lo, hi) if old is None else (min(lo, old[0]), max(hi, old[1]))


class FixedBackend(Backend):
    """The bit-true integer model: what the hardware computes, one sample at a time, without clock cycles."""

    name = "fixed"

    def __init__(self, graph: Graph, n: int = 1, vcd: Path | None = None) -> None:
        super().__init__(graph, n, vcd)
        self.states = {name: b.fixed_state(n) for name, b in graph.blocks.items()}

    def compute(self, inputs: Arrays) -> SampleResult:
        raw_in = self.gateway_in(inputs)
        signals, self.states = evaluate_fixed(self.graph, raw_in, self.states, self.events)
        g = self.graph
        check_assertions(
            g.assertions, self.assertion_failures, self._sample, self.n, g.design.sample_period, signals, self.states
        )
        self._sample += 1
        raw_out = {n: np.asarray(signals[p.source.source]) for n, p in self.graph.design.outputs.items()}
        return SampleResult(
            self.gateway_out(raw_out), raw_in, raw_out, _flat_state(self.states), self.graph.cycles_to_done
        )


class BitTrueCheck:
    """The bit-true model beside simulated hardware: the overflow events, and a bit-for-bit check of each sample.

    Hardware reports no overflow events, so a backend's events would depend on whether it models or simulates.
    Instead the hardware backends count them with the model, on exactly what the hardware saw: for sample k
    the gateway inputs and the state before it (the hardware's state after sample k-1, the reset state before
    sample 0). Then the model's outputs and new state must equal the hardware's, which is checked too.

    Given the hardware's state, the samples are independent, so they are evaluated a chunk at a time as one
    batch (the fixed backend's vectorised path, tested equal to single runs): about 10 µs per sample instead
    of the millisecond of one scalar evaluation, which would cut the Verilator backend's speed tenfold. A
    hardware backend that reports only part of the state (the board's status, a campaign's Verilator batch) is
    checked sample by sample, the rest of the state carried by the model. With ``n`` trucks (a campaign's
    batch) each sample holds one value per truck, and the first divergence also names its ``truck``.
    """

    def __init__(self, graph: Graph, events: Events, chunk: int = 512, n: int = 1) -> None:
        self.graph = graph
        self.events = events
        self.n = n
        self.samples = 0
        #: The first sample on which hardware and model differ: sample, column, hardware and model value (and
        #: with several trucks, the truck).
        self.divergence: dict[str, int | str] | None = None
        reset = {b: blk.fixed_state(n) for b, blk in graph.blocks.items()}
        self._keys = {b: [k for k in st if not k.startswith("_")] for b, st in reset.items()}
        self._formats = {b: graph.blocks[b].state_formats for b in self._keys}
        # the state before the next pending sample; first the reset state, which the registers' inits are
        self._state = {
            b: {k: _trucks(reset[b][k], n, self._formats[b][k]) for k in keys} for b, keys in self._keys.items()
        }
        self._chunk = chunk
        self._pending: list[SampleResult] = []
        #: The design's assertions that failed on the model's values (``ugvhdl.ir.assertions``).
        self.failures: dict[str, AssertionFailure] = {}

    def add(self, res: SampleResult) -> None:
        """One sample of the hardware (raw inputs, outputs and state); evaluated when the chunk is full."""
        self._pending.append(res)
        if len(self._pending) >= self._chunk or not self._complete(res):
            self.flush()

    def _complete(self, res: SampleResult) -> bool:
        return all(f"{b}.{k}" in res.state for b, keys in self._keys.items() for k in keys)

    def flush(self) -> None:
        """Evaluate the pending samples with the model, count their events and compare them."""
        pending, self._pending = self._pending, []
        if not pending:
            return
        g, m, n = self.graph, len(pending), self.n
        # sample-major: entry s*n + j is truck j in pending sample s
        raw_in = {name: np.concatenate([_trucks(r.inputs_raw[name], n) for r in pending]) for name in g.design.inputs}
        states = {}
        for b, blk in g.blocks.items():
            st = blk.fixed_state(m * n)
            if "_sample" in st:  # a block at a lower rate: which samples of the run it computes on
                st["_sample"] = np.repeat(np.arange(self.samples, self.samples + m, dtype=np.int64), n)
            fmts = self._formats[b]
            for k in self._keys[b]:
                before = [self._state[b][k]] + [_trucks(r.state[f"{b}.{k}"], n, fmts[k]) for r in pending[:-1]]
                st[k] = np.concatenate(before)
            states[b] = st
        signals, new = evaluate_fixed(g, raw_in, states, self.events)
        check_assertions(g.assertions, self.failures, self.samples, n, g.design.sample_period, signals, new)
        columns = [
            (f"out_{name}", signals[p.source.source], [r.outputs_raw[name] for r in pending], p.format)
            for name, p in g.design.outputs.items()
        ]
        for b, keys in self._keys.items():
            fmts = g.blocks[b].state_formats
            for k in keys:
                hw = [r.state.get(f"{b}.{k}") for r in pending]
                if hw[0] is not None:
                    columns.append((f"state_{b}.{k}", new[b][k], hw, fmts[k]))
        if self.divergence is None:
            first = None
            for col, model, hw, fmt in columns:
                hw_raw = np.stack([_trucks(v, n, fmt) for v in hw])
                model_raw = np.broadcast_to(_trucks(model, 1, fmt, any_size=True), (m * n,)).reshape(m, n)
                bad = np.argwhere(model_raw != hw_raw)  # row-major: the earliest sample, then the lowest truck
                if len(bad) and (first is None or (bad[0][0], bad[0][1]) < first[:2]):
                    s, j = int(bad[0][0]), int(bad[0][1])
                    first = (s, j, col, int(hw_raw[s, j]), int(model_raw[s, j]))
            if first is not None:
                s, j, col, hw_v, model_v = first
                self.divergence = {"sample": self.samples + s, "column": col, "hardware": hw_v, "model": model_v}
                if n > 1:
                    self.divergence["truck"] = j
        last = pending[-1]
        for b, keys in self._keys.items():
            for k in keys:
                v = last.state.get(f"{b}.{k}")
                last_v = v if v is not None else np.asarray(new[b][k]).reshape(-1)[-n:]
                self._state[b][k] = _trucks(last_v, n, self._formats[b][k])
        self.samples += m

    def report(self) -> dict[str, object]:
        """For the summary: how many samples were checked, whether all agreed, and the first that did not."""
        return {"samples": self.samples, "agree": self.divergence is None, "first_divergence": self.divergence}


def _trucks(v, n: int, fmt: Format | None = None, any_size: bool = False) -> np.ndarray:
    """One sample's value of ``n`` trucks (an array, a tuple, or one value for all) as raw integers stored by
    the dtype rule of ``fmt`` (int64, or Python ints for a format wider than 64 bits; int64 without one)."""
    a = np.asarray(v).reshape(-1)
    if a.dtype == object or a.dtype == np.uint64:
        a = np.array([int(x) for x in a], dtype=object)
    a = raw_array(a, fmt) if fmt is not None else a.astype(np.int64, copy=False)
    if any_size:
        return a
    return np.broadcast_to(a, (n,)) if a.size == 1 else a.reshape(n)


_LOADED: dict[str, type[Backend]] = {}


def get_backend(name: str) -> type[Backend]:
    """The backend class of that name, from the one registry (:data:`ugvhdl._backends.BACKENDS`); a simulator
    backend's module is imported only when it is first asked for."""
    if name not in _LOADED:
        entry = BACKENDS.get(name)
        if entry is None:
            choices = ", ".join(BACKEND_NAMES[:-1]) + f" or {BACKEND_NAMES[-1]}"
            raise ValueError(f"There is no backend '{name}'; choose {choices}.")
        cls = getattr(importlib.import_module(entry.module), entry.attribute)
        if cls.name != name:
            raise TypeError(f"The backend registered as '{name}' calls itself '{cls.name}'.")
        _LOADED[name] = cls
    return _LOADED[name]
