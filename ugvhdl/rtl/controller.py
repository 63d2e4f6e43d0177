"""The controller top: a ``start`` strobe latches the inputs; registered outputs and ``done`` follow.

Timing of one sample (cycle 0 is the cycle in which ``start`` is high)::

    cycle 0        start = 1; the input registers take the gateway values at the clock edge
    cycle 1        valid[0]: the inputs are in their registers; blocks scheduled at 0 see them
    cycle 1 + t    valid[t]: blocks scheduled at t see their (balanced) inputs
    cycle 1 + L    valid[L]: the output registers take the results at the edge
    cycle 2 + L    done = 1 for one cycle; outputs hold until the next sample's results

so a sample takes ``L + 2`` cycles from ``start`` to ``done`` (:attr:`ControllerTop.cycles_to_done`). Each block is
its own submodule named after the design block, so its signals keep the block's name in the Verilog, in VCD
files and in timing paths.
"""

from __future__ import annotations

from amaranth.hdl import Elaboratable, Module, Signal, Value

from ..blocks import Block
from ..fixed import Fixed, FixedValue, Format
from ..ir import Graph

__all__ = ["BlockHardware", "ControllerTop"]


def _port_signal(fmt: Format, name: str, *, reset_less: bool = False) -> FixedValue:
    return Signal(Fixed(fmt), name=name, reset_less=reset_less)


class BlockHardware(Elaboratable):
    """One design block as a module: its (balanced) inputs, its outputs and its state registers."""

    def __init__(
        self, block: Block, delays: dict[str, int], in_formats: dict[str, Format], expose_state: bool = True
    ) -> None:
        self.block = block
        self.delays = delays
        self.valid = Signal(name="valid")
        self.ins = {p: _port_signal(f, f"in_{p}") for p, f in in_formats.items()}
        self.outs = {p: _port_signal(f, p) for p, f in block.out_formats.items()}
        #: The state registers as ports of the block (so that the top can read them before elaboration).
        self.state = {k: Signal(Fixed(f), name=f"state_{k}") for k, f in block.state_formats.items()}
        self.expose_state = expose_state
        #: The block's own state registers, known once elaborated (exposed or not): the signals that a
        #: simulation of the unchanged Verilog reads by their hierarchical names (see ``back.verilog``).
        self.registers: dict[str, Signal] = {}

    def elaborate(self, platform: object) -> Module:
        m = Module()
        ins: dict[str, FixedValue] = {}
        for port, sig in self.ins.items():
            v = sig
            for k in range(self.delays.get(port, 0)):
                # Balancing registers need no reset (each sample refills them before use), so synthesis
                # can pack a chain of them into SRL16 shift registers.
                d = _port_signal(v.format, f"in_{port}_balance{k + 1}", reset_less=True)
                m.d.sync += d.eq(v)
                v = d
            ins[port] = v
        outs, state = self.block.elaborate(m, ins, self.valid)
        for k, v in state.items():
            reg = v.as_value() if isinstance(v, FixedValue) else v
            if not isinstance(reg, Signal):
                raise TypeError(f"block '{self.block.name}' returned state '{k}' as an expression, not a register.")
            self.registers[k] = reg
        for port, v in outs.items():
            m.d.comb += self.outs[port].eq(v)
        for k, v in state.items() if self.expose_state else ():
            m.d.comb += self.state[k].as_value().eq(v.as_value() if isinstance(v, FixedValue) else v)
        return m


def block_delays(graph: Graph, name: str) -> dict[str, int]:
    """The balancing registers in front of each input port of block ``name``."""
    return {e.dst.port: e.delay for e in graph.inputs_of(name)}


def block_hardware(graph: Graph, name: str, expose_state: bool) -> BlockHardware:
    """The hardware of block ``name`` with its balancing registers, as the controller instantiates it."""
    edges = {e.dst.port: e for e in graph.inputs_of(name)}
    return BlockHardware(
        graph.blocks[name],
        block_delays(graph, name),
        {p: graph.edge_format(e) for p, e in edges.items()},
        expose_state=expose_state,
    )


class ControllerTop(Elaboratable):
    """The controller core of a design (for one mission's waypoint ROM)."""

    def __init__(self, graph: Graph, *, expose_state: bool = True) -> None:
        """``expose_state=False`` leaves out the state ports that only simulation reads (for Verilog)."""
        self.graph = graph
        d = graph.design
        self.start = Signal(name="start")
        self.done = Signal(name="done")
        self.inputs = {n: _port_signal(p.format, n) for n, p in d.inputs.items()}
        self.outputs = {n: _port_signal(p.format, n) for n, p in d.outputs.items()}
        #: Mission status for the loop and the board's LEDs: the planner's index and arrived registers.
        self.status: dict[str, Value] = {}
        planner = graph.planner
        if planner is not None:
            b = graph.blocks[planner]
            self.status = {
                "waypoint": Signal(b.state_formats["index"].width, name="waypoint"),
                "arrived": Signal(name="arrived"),
            }
        self.hw: dict[str, BlockHardware] = {
            name: block_hardware(graph, name, expose_state or name == graph.planner) for name in graph.blocks
        }

    @property
    def cycles_to_done(self) -> int:
        """Clock cycles from ``start`` to ``done``: the graph's."""
        return self.graph.cycles_to_done

    def ports(self) -> list[Value]:
        return [
            self.start,
            *(v.as_value() for v in self.inputs.values()),
            *(v.as_value() for v in self.outputs.values()),
            self.done,
            *self.status.values(),
        ]

    def state_signals(self) -> dict[str, Value]:
        """``block.state`` -> the raw value of that state register."""
        return {f"{n}.{k}": v.as_value() for n, hw in self.hw.items() for k, v in hw.state.items()}

    def elaborate(self, platform: object) -> Module:
        m = Module()
        g = self.graph
        latched: dict[str, FixedValue] = {}
        for name, port in self.inputs.items():
            reg = _port_signal(port.format, f"{name}_reg")
            with m.If(self.start):
                m.d.sync += reg.eq(port)
            latched[name] = reg
        valid = [Signal(name=f"valid{t}") for t in range(g.latency + 1)]
        m.d.sync += valid[0].eq(self.start)
        for t in range(1, g.latency + 1):
            m.d.sync += valid[t].eq(valid[t - 1])
        m.d.sync += self.done.eq(valid[g.latency])

        signals: dict[str, FixedValue] = dict(latched)
        for name, hw in self.hw.items():
            m.submodules[name] = hw
            for port, out in hw.outs.items():
                signals[f"{name}.{port}"] = out
        for name, hw in self.hw.items():
            if hw.block.state_formats:  # only blocks with state act on valid
                m.d.comb += hw.valid.eq(valid[g.start[name]])
            for e in g.inputs_of(name):
                port = e.dst.port
                src = signals[e.src]
                if e.conn.resize is not None:
                    r = e.conn.resize
                    src = src.resize(r.format, r.rounding, r.overflow)
                m.d.comb += hw.ins[port].eq(src)
        if self.status:
            state = self.hw[g.planner].state
            m.d.comb += [
                self.status["waypoint"].eq(state["index"].as_value()),
                self.status["arrived"].eq(state["arrived"].as_value()),
            ]
        for name, e in g.output_edges().items():
            v = signals[e.src]
            for k in range(e.delay):
                d = _port_signal(v.format, f"{name}_balance{k + 1}", reset_less=True)
                m.d.sync += d.eq(v)
                v = d
            with m.If(valid[g.latency]):
                m.d.sync += self.outputs[name].eq(v)
        return m
