"""The ``verilator`` backend for a batch of trucks: one Verilated model per truck, all inside the C++ harness.

Python makes one ctypes call per sample for the whole batch: the raw inputs of every truck go in as one int64
array, and for each model the harness sets them, pulses ``start``, clocks until ``done`` and reads the outputs
and the planner's status ports back into one int64 array. After the reset, the harness calls the model's root
eval function directly (where this Verilator names it so), skipping ``eval_step``'s per-call bookkeeping. These
entry points are ``harness/batch.cpp`` (package data), appended to the single-model harness. The
gateways and the plant work on the batch's arrays as they do for ``fixed``, so a truck here follows bit for bit
the path it follows in the bit-true model and in a single-truck Verilator run.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..back.verilog import controller_ports, controller_verilog
from ..ir import Graph
from .backends import Arrays, Backend, SampleResult
from .verilator import Port, VerilatorError, compile_model, harness_template

__all__ = ["VerilatorBatchBackend"]

#: The batch model runs for minutes: -O2 costs a few seconds more to compile than -O1 and clocks the
#: rc_truck controller about 30 % faster (per CPU second, serial and parallel CORDIC alike).
_OPTIMIZE = "-O2"


class VerilatorBatchBackend(Backend):
    """The generated Verilog of the controller, one Verilated instance per truck, stepped from C++."""

    name = "verilator"
    #: It reports the outputs and the planner's status only: the model beside it carries the rest of the state.
    hardware = True

    def __init__(
        self,
        graph: Graph,
        n: int = 1,
        vcd: Path | None = None,
        *,
        verilog: str | None = None,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        super().__init__(graph, n, vcd)
        top = graph.design.name
        text = verilog if verilog is not None else controller_verilog(graph, top)
        ports = [Port(nm, w, d, s) for nm, w, d, s in controller_ports(graph)]
        if any(p.width > 64 for p in ports):
            raise VerilatorError("the batch Verilator backend needs ports of at most 64 bits.")
        model = compile_model(
            text, top, ports, progress=progress, extra_cpp=harness_template("batch.cpp"), optimize=_OPTIMIZE
        )
        self._model = model  # keeps the library loaded
        lib = model._lib
        vp, i32, i64, u64 = ctypes.c_void_p, ctypes.c_int, ctypes.c_int64, ctypes.c_uint64
        pint, pi64 = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int64)
        lib.ugv_batch_create.restype, lib.ugv_batch_create.argtypes = vp, [i32]
        lib.ugv_batch_destroy.restype, lib.ugv_batch_destroy.argtypes = None, [vp]
        lib.ugv_batch_reset.restype, lib.ugv_batch_reset.argtypes = i32, [vp, i32]
        lib.ugv_batch_step.restype = i64
        lib.ugv_batch_step.argtypes = [vp, i32, pint, pint, pi64, i32, pint, pint, pint, pi64, i32, i32, u64]
        self._lib = lib
        index = {p.name: i for i, p in enumerate(model.ports)}
        width = {p.name: p.width for p in model.ports}
        signed = {p.name: p.signed for p in model.ports}
        # The core's ports beside start and done, in the order of its signature: gateways and planner status.
        self._ins = [p.name for p in ports if p.direction == "in" and p.name != "start"]
        self._outs = [p.name for p in ports if p.direction == "out" and p.name != "done"]
        self._col = {name: o for o, name in enumerate(self._outs)}
        planner = graph.planner
        self._status = {f"{planner}.index": "waypoint", f"{planner}.arrived": "arrived"} if planner is not None else {}

        def arr(values: list[int]) -> ctypes.Array:
            return (ctypes.c_int * len(values))(*values)

        self._in_idx, self._in_w = arr([index[p] for p in self._ins]), arr([width[p] for p in self._ins])
        self._out_idx = arr([index[p] for p in self._outs])
        self._out_w = arr([width[p] for p in self._outs])
        self._out_s = arr([int(signed[p]) for p in self._outs])
        self._start, self._done = index["start"], index["done"]
        # How long to wait for done before the model counts as hung: two cycles of slack past the expected.
        self._limit = graph.cycles_to_done + 2
        self._in = np.zeros((n, len(self._ins)), dtype=np.int64)
        self._out = np.zeros((n, len(self._outs)), dtype=np.int64)
        handle = lib.ugv_batch_create(n)
        if not handle:
            raise VerilatorError(f"Creating {n} model instances failed: {lib.ugv_error().decode(errors='replace')}")
        self._h = handle
        self._check(lib.ugv_batch_reset(handle, index["rst"]), "reset")

    def _check(self, status: int, what: str) -> int:
        if status == -2:
            raise VerilatorError(f"the controller did not raise 'done' within {self._limit} cycles during {what}.")
        if status < 0:
            msg = self._lib.ugv_error().decode(errors="replace")
            raise VerilatorError(f"The Verilated model stopped with a fatal error during {what}: {msg}")
        return status

    def compute(self, inputs: Arrays) -> SampleResult:
        raw_in = self.gateway_in(inputs)
        for i, name in enumerate(self._ins):
            self._in[:, i] = raw_in[name]
        i64 = ctypes.POINTER(ctypes.c_int64)
        first = self._lib.ugv_batch_step(
            self._h,
            len(self._ins),
            self._in_idx,
            self._in_w,
            self._in.ctypes.data_as(i64),
            len(self._outs),
            self._out_idx,
            self._out_w,
            self._out_s,
            self._out.ctypes.data_as(i64),
            self._start,
            self._done,
            self._limit,
        )
        cycles = self._check(first, "a sample") * self.n
        raw_out = {name: self._out[:, self._col[name]].copy() for name, _ in self._out_ports}
        state = {name: self._out[:, self._col[port]].copy() for name, port in self._status.items()}
        return SampleResult(self.gateway_out(raw_out), raw_in, raw_out, state, cycles)

    def close(self) -> None:
        """Destroy the model instances (the shared library stays loaded)."""
        if getattr(self, "_h", None) is not None:
            self._lib.ugv_batch_destroy(self._h)
            self._h = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
