"""The ``verilator`` backend: the generated controller Verilog, compiled with Verilator, in the closed loop.

The same Verilog that ``ugvhdl build`` writes is compiled (cached by its hash, see :mod:`.verilator`) and
driven sample by sample exactly like the ``amaranth`` backend: inputs set, ``start`` pulsed, clocked until
``done`` in C++, outputs read. ``free_run`` instead clocks every cycle of the sample period, for the check
that skipping idle cycles changes nothing.

The state registers are read through a simulation-only wrapper module compiled beside the core: it
instantiates the core unchanged and brings every state register out as a port by its hierarchical name
(``assign state_speed_ctl_acc = core.speed_ctl.acc;``). So the trace has every ``state_<block>.<reg>``
column that the other backends write, while the core's Verilog stays byte-identical to the build's (no port
added, no ``verilator public`` marks) and Verilator still optimises it as a whole.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from ..back.verilog import controller_netlist, controller_ports
from ..ir import Graph
from .backends import Arrays, Backend, SampleResult
from .verilator import Port, compile_model

__all__ = ["VerilatorBackend", "simulation_wrapper"]

_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _ident(name: str) -> str:
    return name if _PLAIN.match(name) else f"\\{name} "  # an escaped identifier ends at white space


def _decl(direction: str, width: int, signed: bool, name: str) -> str:
    kind = {"in": "input", "out": "output"}[direction]
    return f"  {kind} {'signed ' if signed else ''}{f'[{width - 1}:0] ' if width > 1 else ''}{name};"


def simulation_wrapper(
    graph: Graph, core: str, where: dict[str, tuple[str, ...]]
) -> tuple[str, str, list[Port], dict[str, str]]:
    """A module around the core ``core`` with its ports plus one output per state register.

    ``where`` gives each register's hierarchical name (:func:`controller_netlist`). Returns the wrapper's
    name, its Verilog, its ports (without clk and rst) and ``"block.register"`` -> the port that shows it.
    """
    core_ports = [Port(n, w, d, s) for n, w, d, s in controller_ports(graph)]
    ports = list(core_ports)
    state_ports: dict[str, str] = {}
    formats = {}
    taken = {p.name for p in ports} | {"clk", "rst"}
    for b, block in graph.blocks.items():
        for k, fmt in block.state_formats.items():
            port = f"state_{b}_{k}"
            # Verilator mangles "__" in the names of its C++ members; a block of a subsystem has dots in its name
            if port in taken or "__" in port or not _PLAIN.match(port):
                port = f"ugv_state{len(state_ports)}"
            taken.add(port)
            state_ports[f"{b}.{k}"] = port
            formats[f"{b}.{k}"] = fmt
            ports.append(Port(port, fmt.width, "out", fmt.signed))
    name = f"{core}_sim"
    lines = [f"module {name}(clk, rst, {', '.join(p.name for p in ports)});", "  input clk;", "  input rst;"]
    lines += [_decl(p.direction, p.width, p.signed, p.name) for p in ports]
    conns = ", ".join(f".{p}({p})" for p in ["clk", "rst", *(p.name for p in core_ports)])
    lines.append(f"  {core} core ({conns});")
    for state, port in state_ports.items():
        path = ".".join(_ident(part) for part in where[state][1:])
        lines.append(f"  assign {port} = core.{path};  // {state}, {formats[state]}")
    lines.append("endmodule")
    return name, "\n".join(lines) + "\n", ports, state_ports


class VerilatorBackend(Backend):
    name = "verilator"
    supports_vcd = True
    hardware = True

    def __init__(
        self,
        graph: Graph,
        n: int = 1,
        vcd: Path | None = None,
        *,
        verilog: str | None = None,
        free_run: bool = False,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        """``verilog`` replaces the core's Verilog (a module of the same name, ports and state registers)."""
        if n != 1:
            raise ValueError("the 'verilator' backend simulates one truck at a time; use 'fixed' for batches.")
        super().__init__(graph, n, vcd)
        top = graph.design.name
        core, where = controller_netlist(graph, top)
        self.verilog = verilog if verilog is not None else core
        wrapper, text, ports, self._state_ports = simulation_wrapper(graph, top, where)
        if re.search(rf"^module {re.escape(wrapper)}\b", self.verilog, re.M):
            raise ValueError(f"the core's Verilog already has a module named {wrapper!r}.")
        self.model = compile_model(self.verilog + "\n" + text, wrapper, ports, trace=vcd is not None, progress=progress)
        self.free_run = free_run
        # How long to wait for done before the model counts as hung: two cycles of slack past the expected.
        self._limit = graph.cycles_to_done + 2
        self.model.reset()
        if vcd is not None:
            self.model.open_vcd(Path(vcd))

    def compute(self, inputs: Arrays) -> SampleResult:
        m = self.model
        raw_in = self.gateway_in_one(inputs)
        for name, v in raw_in.items():
            m.set(name, v)
        m.set("start", 1)
        m.tick()
        m.set("start", 0)
        cycles = 1 + m.run_until("done", 1, self._limit)
        if self.free_run:
            rest = self.graph.cycles_per_sample - cycles
            m.tick(rest)
            cycles += rest
        raw_out = {n: m.get(n) for n, _ in self._out_ports}
        state = {name: (m.get(port),) for name, port in self._state_ports.items()}
        outputs = self.gateway_out_one(raw_out)
        return SampleResult(
            outputs, {k: (v,) for k, v in raw_in.items()}, {k: (v,) for k, v in raw_out.items()}, state, cycles
        )

    def run(self, sense, apply) -> None:
        try:
            super().run(sense, apply)
        finally:
            if self.vcd is not None:
                self.model.close_vcd()
