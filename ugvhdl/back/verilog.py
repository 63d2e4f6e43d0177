"""The controller core as Verilog: one file, stable port names from the design, no machine paths."""

from __future__ import annotations

from amaranth.back import verilog
from amaranth.hdl import Fragment

from ..ir import Graph
from ..rtl.controller import ControllerTop

__all__ = ["controller_netlist", "controller_ports", "controller_verilog"]


def controller_verilog(graph: Graph, name: str | None = None) -> str:
    """Verilog of the controller core; ``emit_src=False`` keeps build-machine paths out, so builds are
    byte-identical wherever the checkout lies."""
    return controller_netlist(graph, name)[0]


def controller_netlist(graph: Graph, name: str | None = None) -> tuple[str, dict[str, tuple[str, ...]]]:
    """:func:`controller_verilog` and where every state register is in it: ``"block.register"`` -> the
    hierarchical name (top module first), so a simulator can read the state of the very Verilog that is built."""
    top = ControllerTop(graph, expose_state=False)
    fragment = Fragment.get(top, None)
    text, names = verilog.convert_fragment(fragment, top.ports(), name or graph.design.name, emit_src=False)
    where = {f"{b}.{k}": names[reg] for b, hw in top.hw.items() for k, reg in hw.registers.items()}
    return text, where


def controller_ports(graph: Graph) -> list[tuple[str, int, str, bool]]:
    """(name, width, direction, signed) of every port besides ``clk`` and ``rst``."""
    d = graph.design
    ports = [("start", 1, "in", False)]
    ports += [(n, p.format.width, "in", p.format.signed) for n, p in d.inputs.items()]
    ports += [(n, p.format.width, "out", p.format.signed) for n, p in d.outputs.items()]
    ports.append(("done", 1, "out", False))
    if graph.planner is not None:
        index = graph.blocks[graph.planner].state_formats["index"]
        ports += [("waypoint", index.width, "out", False), ("arrived", 1, "out", False)]
    return ports
