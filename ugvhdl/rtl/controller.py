"""The controller top: a ``start`` strobe latches the inputs; registered outputs and ``done`` follow.

Timing of one sample (cycle 0 is the cycle in which ``start`` is high)::

    cycle 0        start = 1; the input registers take the gateway values at the clock edge
    cycle 1        valid[0]: the inputs are in their registers; blocks scheduled at 0 see them
    cycle 1 + t    valid[t]: blocks scheduled at t start; their inputs are ready
    cycle 1 + L    valid[L]: the output registers take the results at the edge
    cycle 2 + L    done = 1 for one cycle; outputs hold until the next sample's results

Cycle N here is the "sample cycle" of the netlist's ``ugvhdl_cycle`` attributes (the load cycle of a held
register, for the multicycle timing): the input registers load at the end of cycle 0, a block that starts at
``t`` has its own cycle c in sample cycle ``1 + t + c``, the output registers load at the end of ``1 + L``;

so a sample takes ``L + 2`` cycles from ``start`` to ``done`` (:attr:`ControllerTop.cycles_to_done`). One sample
is in flight at a time, and every register holds its value from the cycle it is loaded in until the next
sample's (see :mod:`ugvhdl.ops.emit`): a block that starts later than one of its inputs is ready reads that
input's held register, so no path needs balancing registers. A block at a lower rate (``rate: 1/k``) gets an
``enable`` from the sample counters (:func:`sample_counters`): its state and output registers load only in its
own samples, and hold in the others. A block's registered outputs (read straight from a state register: a
delay's, a forward integrator's) are latched from that state in cycle 0, with the inputs, and are valid from
``valid[0]`` on: a feedback loop through one reads the previous sample's state, and the state's update later in
the sample does not disturb it. At a lower rate they are latched only in the block's own samples, so on the
others they hold what it output last, like its other outputs, not the state it has stored since. Each block
is its own submodule named after the design block, so its signals keep the block's name in the Verilog, in VCD
files and in timing paths.

A graph built to re-enter AUTO (:meth:`~ugvhdl.ir.Graph.reentrant`, the autopilot top's) adds the ``reenter``
port: high for a cycle between samples, it puts every state register back to its init value but a block's
``REENTER_KEEPS`` (the planner's index and ``arrived``), as :func:`ugvhdl.vehicle.model.reenter` does.

The core's ports are one :class:`~amaranth.lib.wiring.Signature` (:func:`controller_signature`): the Verilog
ports, the Verilator ports and the board's wiring are all read from it, in its order.
"""

from __future__ import annotations

from collections.abc import Iterator

from amaranth.hdl import Elaboratable, Module, Mux, ResetInserter, Shape, Signal, Value
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ..blocks import HELD, Block
from ..blocks.mission_planner import RAM as PLANNER_RAM
from ..fixed import Fixed, FixedValue, Format
from ..ir import Graph
from ..ops.emit import CYCLE_ATTR, RamPort, emit, ram_columns
from ..spec.design import CORE_PORTS

__all__ = [
    "BlockHardware",
    "ControllerTop",
    "block_hardware",
    "controller_signature",
    "sample_counters",
    "signature_ports",
]


def _port_signal(fmt: Format, name: str) -> FixedValue:
    return Signal(Fixed(fmt), name=name)


class BlockHardware(Elaboratable):
    """One design block as a module: its inputs, its outputs and its state registers."""

    def __init__(
        self,
        block: Block,
        in_formats: dict[str, Format],
        expose_state: bool = True,
        begin: bool = False,
        origin: int | None = None,
        clear: bool = False,
    ) -> None:
        self.block = block
        #: The controller's sample cycle of the block's cycle 0 (None: a block on its own, no sample cycles).
        self.origin = origin
        #: High in the cycle in which the block's inputs belong to a new sample: its registers load from it on.
        self.valid = Signal(name="valid")
        #: With ``begin``: high in the cycle before a sample's first (the controller's ``start``); the block's
        #: registered outputs (:attr:`Block.registered_outputs`) load from their state then.
        self.begin = Signal(name="begin") if begin and block.registered_outputs else None
        #: High in the cycle the block's outputs are there (its ``latency`` cycles after ``valid``).
        self.ready = Signal(name="ready")
        #: A block at a lower rate: high in the samples it computes in (its state and output registers load).
        self.enable = Signal(name="enable") if block.rate.multirate else None
        #: With ``clear``: high in a cycle where the state but the block's ``REENTER_KEEPS`` goes back to its init.
        self.clear = Signal(name="clear") if clear else None
        self.ins = {p: _port_signal(f, f"in_{p}") for p, f in in_formats.items()}
        self.outs = {p: _port_signal(f, p) for p, f in block.out_formats.items()}
        #: The state registers as ports of the block (so that the top can read them before elaboration).
        self.state = {k: Signal(Fixed(f), name=f"state_{k}") for k, f in block.state_formats.items()}
        self.expose_state = expose_state
        #: The block's own state registers, known once elaborated (exposed or not): the signals that a
        #: simulation of the unchanged Verilog reads by their hierarchical names (see ``back.verilog``).
        self.registers: dict[str, Signal] = {}
        #: The outside ports of the block's RAMs (the planner's waypoints in a design with ``vehicle:``), by name.
        self.rams: dict[str, RamPort] = {
            name: RamPort([o.fmt for o in cols], cols[0].args[0].fmt.width, name=f"{block.name}_{name}")
            for name, cols in ram_columns(block.datapath).items()
        }

    def elaborate(self, platform: object) -> Module:
        m = Module()
        outs, state = self.block.elaborate(
            m, dict(self.ins), self.valid, self.ready, self.enable, self.begin, self.origin, self.clear, self.rams
        )
        # A block at a lower rate holds its outputs in their registers between its samples: state to report.
        state = {**state, **{f"{HELD}{p}": outs[p] for p in self.block.held_ports}}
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


def block_hardware(graph: Graph, name: str, expose_state: bool, begin: bool = False) -> BlockHardware:
    """The hardware of block ``name``, as the controller instantiates it (``begin``: with the strobe that
    latches its registered outputs, which the controller drives; in a graph that re-enters, a block that keeps
    some state gets the ``clear`` strobe)."""
    edges = {e.dst.port: e for e in graph.inputs_of(name)}
    return BlockHardware(
        graph.blocks[name],
        {p: graph.edge_format(e) for p, e in edges.items()},
        expose_state=expose_state,
        begin=begin,
        origin=graph.start[name] + 1,
        clear=graph.reenter and bool(graph.blocks[name].REENTER_KEEPS),
    )


def sample_counters(
    m: Module, graph: Graph, start: Value, restart: Value | None = None
) -> tuple[dict[str, Value], dict[str, Value]]:
    """Per block at a lower rate, high in the samples it computes in: for one at rate 1/k, phase p, the
    sample counter of k (``sample_mod<k>``, n mod k in sample n: it counts every ``start``,
    from k-1 at reset, so that it is 0 in the first sample) equals p. One counter per k and one comparator per
    block: a single counter would need the least common multiple of every k, and a modulo per block.

    Second, per block, high in the ``start`` cycle of a sample it computes in, where the counter still holds
    the sample before's count (p − 1 mod k): its registered outputs load from their state only then, and hold
    on the samples it skips."""
    counters: dict[int, Signal] = {}
    computes: dict[str, Value] = {}
    starts: dict[str, Value] = {}
    for name, b in graph.blocks.items():
        k = b.rate.every
        if k == 1:
            continue
        if k not in counters:
            c = counters[k] = Signal(range(k), name=f"sample_mod{k}", init=k - 1)
            with m.If(start):
                m.d.sync += c.eq(Mux(c == k - 1, 0, c + 1))
            if restart is not None:  # a re-entry: the block's phase as from reset
                with m.If(restart):
                    m.d.sync += c.eq(k - 1)
        computes[name] = counters[k] == b.rate.phase
        starts[name] = counters[k] == (b.rate.phase - 1) % k
    return computes, starts


def controller_signature(graph: Graph) -> wiring.Signature:
    """The ports of the controller core, in the order of the Verilog module's ports (after ``clk``, ``rst``):
    ``start``, the gateway inputs, the gateway outputs, ``done``, and the planner's ``waypoint`` and ``arrived``
    if the design has a planner; last, for a graph built to re-enter (:meth:`Graph.reentrant`), ``reenter``."""
    d = graph.design
    gateways = [*d.inputs, *d.outputs]
    clash = sorted(
        {n for n in gateways if n in CORE_PORTS or n.startswith("_")} | {n for n in gateways if gateways.count(n) > 1}
    )
    if clash:
        raise ValueError(
            f"The gateway names {', '.join(map(repr, clash))} cannot be ports of the controller core: gateway names "
            f"must be distinct, must not start with '_' and must not be one of {', '.join(CORE_PORTS)}."
        )
    members: dict[str, wiring.Member] = {"start": In(1)}
    members |= {n: In(Fixed(p.format)) for n, p in d.inputs.items()}
    members |= {n: Out(Fixed(p.format)) for n, p in d.outputs.items()}
    members["done"] = Out(1)
    if graph.planner is not None:
        members["waypoint"] = Out(graph.blocks[graph.planner].state_formats["index"].width)
        members["arrived"] = Out(1)
    if graph.reenter:
        members["reenter"] = In(1)
    return wiring.Signature(members)


def signature_ports(signature: wiring.Signature) -> Iterator[tuple[str, int, str, bool]]:
    """(name, width, ``"in"``/``"out"``, signed) of every member of a flat signature of ports, in its order."""
    for name, member in signature.members.items():
        shape = Shape.cast(member.shape)
        yield name, shape.width, "in" if member.flow is In else "out", shape.signed


class ControllerTop(wiring.Component):
    """The controller core of a design (for one mission's waypoint ROM), with the ports of
    :func:`controller_signature` as attributes (``top.start``, ``top.x``, ``top.done``, ...).

    A component sets an attribute per port, so its own attributes have leading-underscore names (which no
    port has); ``inputs``, ``outputs`` and ``status`` are views of the ports by kind. Amaranth refuses a
    port named like one of the few public methods and properties, a case the fixed gateway names of the
    design format never meet (tests/test_spec.py checks them against this class).
    """

    def __init__(self, graph: Graph, *, expose_state: bool = True) -> None:
        """``expose_state=False`` leaves out the state ports that only simulation reads (for Verilog)."""
        self._graph = graph
        super().__init__(controller_signature(graph))
        self._hw: dict[str, BlockHardware] = (
            {}
            if graph.shared is not None
            else {
                name: block_hardware(graph, name, expose_state or name == graph.planner, begin=True)
                for name in graph.blocks
            }
        )
        #: ``architecture: shared``: the state as wires of the joined datapath's registers, and the registers.
        self._shared_state = {
            f"{n}.{k}": Signal(Fixed(f), name=f"state_{n}.{k}")
            for n, b in graph.blocks.items()
            for k, f in b.state_formats.items()
        }
        self._shared_registers: dict[str, Signal] = {}
        #: ``architecture: shared``: the outside ports of the joined datapath's RAMs (the planner's waypoints).
        self._shared_rams: dict[str, RamPort] = (
            {
                name: RamPort([o.fmt for o in cols], cols[0].args[0].fmt.width, name=f"shared_{name}")
                for name, cols in ram_columns(graph.shared.joined.dp).items()
            }
            if graph.shared is not None
            else {}
        )

    def _members(self, flow: wiring.Flow, exclude: tuple[str, ...]) -> dict[str, Value]:
        """The signature's members of one flow but ``exclude``, by name, in the signature's order."""
        return {n: getattr(self, n) for n, m in self.signature.members.items() if m.flow is flow and n not in exclude}

    @property
    def inputs(self) -> dict[str, FixedValue]:
        """The gateway input ports: every input of the signature but ``start`` (and ``reenter``)."""
        return self._members(In, ("start", "reenter"))

    @property
    def outputs(self) -> dict[str, FixedValue]:
        """The gateway output ports: every output of the signature but ``done`` and the planner status."""
        return self._members(Out, CORE_PORTS)

    @property
    def status(self) -> dict[str, Value]:
        """Mission status for the loop and the board's LEDs: the planner's ``waypoint`` index and ``arrived``
        (empty without a planner)."""
        return {n: getattr(self, n) for n in CORE_PORTS[2:] if n in self.signature.members}

    @property
    def cycles_to_done(self) -> int:
        """Clock cycles from ``start`` to ``done``: the graph's."""
        return self._graph.cycles_to_done

    @property
    def mission_ram(self) -> RamPort | None:
        """The planner's waypoint RAM (:data:`~ugvhdl.blocks.mission_planner.RAM`), for the link's mission
        loader (``rtl.mission``); None where the planner reads a ROM. Not a port of the core's Verilog: a core
        built alone keeps its power-on mission."""
        if self._graph.planner is None:
            return None
        if self._graph.shared is not None:
            return self._shared_rams.get(PLANNER_RAM)
        return self._hw[self._graph.planner].rams.get(PLANNER_RAM)

    #: The name of the planner's RAM among its block's RAMs.
    mission_ram_name = PLANNER_RAM

    def state_signals(self) -> dict[str, Value]:
        """``block.state`` -> the raw value of that state register."""
        if self._graph.shared is not None:
            return {k: v.as_value() for k, v in self._shared_state.items()}
        return {f"{n}.{k}": v.as_value() for n, hw in self._hw.items() for k, v in hw.state.items()}

    def registers(self) -> dict[str, Signal]:
        """``block.state`` -> the block's own state register, once elaborated (exposed as a port or not)."""
        if self._graph.shared is not None:
            return dict(self._shared_registers)
        return {f"{n}.{k}": reg for n, hw in self._hw.items() for k, reg in hw.registers.items()}

    def elaborate(self, platform: object) -> Module:
        m = Module()
        g = self._graph
        latched: dict[str, FixedValue] = {}
        for name, port in self.inputs.items():
            reg = Signal(Fixed(port.format), name=f"{name}_reg", attrs={CYCLE_ATTR: "0"})
            with m.If(self.start):
                m.d.sync += reg.eq(port)
            latched[name] = reg
        if g.shared is not None:
            self._elaborate_shared(m, latched)
            return m
        # The strobe of each cycle of the sample: the latched start in cycle 0, and each block's ``ready`` in
        # the cycle its outputs are there (where the blocks behind it start); registers only between those.
        valid: dict[int, Value] = {0: Signal(name="valid0")}
        m.d.sync += valid[0].eq(self.start)
        for name, hw in self._hw.items():
            if hw.block.latency > 0:
                valid.setdefault(g.start[name] + hw.block.latency, hw.ready)
        reenter = self.reenter if g.reenter else None
        computes, starts = sample_counters(m, g, self.start, reenter)

        def valid_at(t: int) -> Value:
            if t not in valid:
                base = max(k for k in valid if k < t)
                v = valid[base]
                for n in range(base + 1, t + 1):
                    reg = Signal(name=f"valid{n}")
                    m.d.sync += reg.eq(v)
                    valid[n] = v = reg
            return valid[t]

        m.d.sync += self.done.eq(valid_at(g.latency))

        signals: dict[str, FixedValue] = dict(latched)
        for name, hw in self._hw.items():
            if reenter is not None and hw.clear is None:  # all its state back to init, as the model's
                m.submodules[name] = ResetInserter({"sync": reenter})(hw)
            else:
                m.submodules[name] = hw
            if hw.clear is not None:
                m.d.comb += hw.clear.eq(reenter)
            for port, out in hw.outs.items():
                signals[f"{name}.{port}"] = out
        for name, hw in self._hw.items():
            m.d.comb += hw.valid.eq(valid_at(g.start[name]))
            if hw.enable is not None:
                m.d.comb += hw.enable.eq(computes[name])
            if hw.begin is not None:  # registered outputs: from the state, before valid[0] (see Graph.ready)
                m.d.comb += hw.begin.eq(self.start if hw.enable is None else self.start & starts[name])
            for e in g.inputs_of(name):
                port = e.dst.port
                src = signals[e.src]
                if e.conn.resize is not None:
                    r = e.conn.resize
                    src = src.resize(r.format, r.rounding, r.overflow)
                m.d.comb += hw.ins[port].eq(src)
        if g.planner is not None:
            state = self._hw[g.planner].state
            m.d.comb += [self.waypoint.eq(state["index"].as_value()), self.arrived.eq(state["arrived"].as_value())]
        for name, e in g.output_edges().items():
            # The output registers load at the end of sample cycle 1 + L (valid[L] is high then) and hold.
            self.outputs[name].as_value().attrs[CYCLE_ATTR] = str(1 + g.latency)
            with m.If(valid_at(g.latency)):
                m.d.sync += self.outputs[name].eq(signals[e.src])
        return m

    def _elaborate_shared(self, m: Module, latched: dict[str, FixedValue]) -> None:
        """``architecture: shared``: the joined datapath in one module (``shared``), scheduled on shared units;
        the outputs load from its output registers at ``valid[L]`` and ``done`` follows, as for the blocks."""
        g = self._graph
        plan = g.shared
        dp = plan.joined.dp
        core = Module()
        valid0 = Signal(name="valid0")
        m.d.sync += valid0.eq(self.start)
        keep = frozenset(f"{n}.{k}" for n, b in g.blocks.items() for k in b.REENTER_KEEPS)
        reenter = self.reenter if g.reenter else None
        done_at = Signal(name=f"valid{g.latency}")
        outs, states = emit(
            core, dp, plan.schedule, latched, valid0, done_at, None, self.start, 1, reenter, keep, self._shared_rams
        )
        m.submodules.shared = core
        m.d.sync += self.done.eq(done_at)
        for k, sig in self._shared_state.items():
            reg = states[k]
            self._shared_registers[k] = reg
            m.d.comb += sig.as_value().eq(reg)
        if g.planner is not None:
            m.d.comb += [
                self.waypoint.eq(states[f"{g.planner}.index"]),
                self.arrived.eq(states[f"{g.planner}.arrived"]),
            ]
        for name, v in outs.items():
            self.outputs[name].as_value().attrs[CYCLE_ATTR] = str(1 + g.latency)
            with m.If(done_at):
                m.d.sync += self.outputs[name].eq(v)
