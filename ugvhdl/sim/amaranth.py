"""The ``amaranth`` backend: the controller RTL in Amaranth's Python simulator, every cycle of each sample.

The closed loop runs inside one testbench: per sample it sets the gateway inputs, pulses ``start`` and clocks
until ``done``, then hands the registered outputs to the plant. The idle cycles between two samples (10^7 at
100 MHz and 0.1 s) are not simulated: nothing changes in them, because every stateful block only acts on its
``valid`` strobe and the outputs are held in registers (System Generator's single-step co-simulation; the
free-running check in the tests runs them for real on the Verilog).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from amaranth.hdl import Elaboratable, Module, Signal
from amaranth.sim import Simulator

from ..fixed import Fixed, Format, Overflow, Rounding, quantize_float
from ..ir import Graph
from ..rtl.controller import ControllerTop
from .backends import Arrays, Backend, FloatBackend, SampleResult

__all__ = ["AmaranthBackend"]

_PLANT_FMT = Format(True, 32, 16)  # analog traces of the plant state in the VCD (view as analog in GTKWave)
_TRACE = (_PLANT_FMT, Rounding.ROUND, Overflow.SATURATE)


class _Bench(Elaboratable):
    """The controller plus signals that carry the plant state, and what the float reference controller
    answers to the same sensed values, into the waveform (as s32.16 numbers: view them as analog)."""

    def __init__(self, graph: Graph) -> None:
        self.core = ControllerTop(graph)
        self.plant = {n: Signal(Fixed(_PLANT_FMT), name=f"plant_{n}") for n in graph.design.inputs}
        self.reference = {n: Signal(Fixed(_PLANT_FMT), name=f"float_{n}") for n in graph.design.outputs}

    def elaborate(self, platform: object) -> Module:
        m = Module()
        m.submodules.controller = self.core
        return m


class AmaranthBackend(Backend):
    name = "amaranth"
    supports_vcd = True
    hardware = True

    def __init__(self, graph: Graph, n: int = 1, vcd: Path | None = None) -> None:
        if n != 1:
            raise ValueError("the 'amaranth' backend simulates one truck at a time; use 'fixed' for batches.")
        super().__init__(graph, n, vcd)
        self.bench = _Bench(graph)
        self.sim = Simulator(self.bench)
        self.sim.add_clock(1.0 / graph.clock_hz)
        self.cycles = 0

    def compute(self, inputs: Arrays) -> SampleResult:  # pragma: no cover - run() drives the simulator
        raise TypeError("the amaranth backend runs the whole loop in its testbench; call run().")

    def run(self, sense: Callable[[], Arrays | None], apply: Callable[[SampleResult], None]) -> None:
        core = self.bench.core
        limit = core.cycles_to_done + 4

        # Only for the waveform: the float reference fed with the same sensed values as the hardware.
        reference = FloatBackend(self.graph) if self.vcd is not None else None

        async def testbench(ctx):
            states = core.state_signals()
            inputs = sense()
            while inputs is not None:
                raw_in = self.gateway_in(inputs)
                for name, sig in core.inputs.items():
                    ctx.set(sig.as_value(), int(raw_in[name][0]))
                if reference is not None:
                    for name, value in inputs.items():
                        ctx.set(self.bench.plant[name].as_value(), quantize_float(float(value[0]), *_TRACE))
                    for name, value in reference.compute(inputs).outputs.items():
                        ctx.set(self.bench.reference[name].as_value(), quantize_float(float(value[0]), *_TRACE))
                ctx.set(core.start, 1)
                await ctx.tick()
                ctx.set(core.start, 0)
                cycles = 1
                while not ctx.get(core.done):
                    await ctx.tick()
                    cycles += 1
                    if cycles > limit:
                        raise RuntimeError("the controller did not raise 'done' within its static latency.")
                self.cycles += cycles
                raw_out = {n: np.array([ctx.get(sig.as_value())]) for n, sig in core.outputs.items()}
                state = {n: np.array([ctx.get(v)]) for n, v in states.items()}
                res = SampleResult(self.gateway_out(raw_out), raw_in, raw_out, state, cycles)
                self.check.add(res)
                apply(res)
                inputs = sense()
            self.check.flush()

        self.sim.add_testbench(testbench)
        if self.vcd is not None:
            traces = [*self.bench.plant.values(), *self.bench.reference.values(), core.start, core.done]
            with self.sim.write_vcd(
                str(self.vcd), traces=[t.as_value() if hasattr(t, "as_value") else t for t in traces]
            ):
                self.sim.run()
        else:
            self.sim.run()
