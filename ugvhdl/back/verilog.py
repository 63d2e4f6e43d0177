"""The controller core as Verilog: one file, stable port names from the design, no machine paths."""

from __future__ import annotations

from collections.abc import Mapping

from amaranth.back import verilog
from amaranth.hdl import Fragment, Signal, ValueCastable

from ..ir import Graph
from ..rtl.controller import ControllerTop, controller_signature, signature_ports

__all__ = ["controller_netlist", "controller_ports", "controller_signal_names", "controller_verilog"]


def controller_verilog(graph: Graph, name: str | None = None) -> str:
    """Verilog of the controller core; ``emit_src=False`` keeps build-machine paths out, so builds are
    byte-identical wherever the checkout lies."""
    return controller_netlist(graph, name)[0]


def controller_netlist(graph: Graph, name: str | None = None) -> tuple[str, dict[str, tuple[str, ...]]]:
    """:func:`controller_verilog` and where every state register is in it: ``"block.register"`` -> the
    hierarchical name (top module first), so a simulator can read the state of the very Verilog that is built."""
    text, names, top, _ = controller_signal_names(graph, name)
    where = {state: names[reg] for state, reg in top.registers().items()}
    return text, where


def controller_signal_names(
    graph: Graph, name: str | None = None
) -> tuple[str, Mapping[Signal, tuple[str, ...]], ControllerTop, Fragment]:
    """:func:`controller_verilog`, the hierarchical name of every signal in it, and the elaborated core (which
    Amaranth's simulator can run), so a check of the Verilog can name and predict its registers."""
    top = ControllerTop(graph, expose_state=False)
    fragment = Fragment.get(top, None)
    # The signature's members in its order; each signal is named after its member, as the port is.
    ports = [v.as_value() if isinstance(v, ValueCastable) else v for _, _, v in top.signature.flatten(top)]
    text, names = verilog.convert_fragment(fragment, ports, name or graph.design.name, emit_src=False)
    return text, names, top, fragment


def controller_ports(graph: Graph) -> list[tuple[str, int, str, bool]]:
    """(name, width, direction, signed) of every port besides ``clk`` and ``rst``: the core's signature."""
    return list(signature_ports(controller_signature(graph)))
