"""The whole controller as one op graph: the blocks' datapaths joined into one :class:`Datapath`.

Until now what lies between blocks (a connection's resize, a lower rate's enable, the outputs a slower block
holds, the registered outputs read before their block steps) was written by hand in ``rtl/controller.py`` and
``blocks/_base.py``. Here it becomes ops, so that one schedule sees the controller whole:

* the design's gateway inputs are the inputs, its outputs the outputs;
* a connection's resize is a ``resize`` op (and its overflow flag an event named after the input it feeds);
* every state register is one state op named ``block.register``; all are read before any block's ops, so a
  block earlier in the order reads a later one's registered output from the state, as the models do;
* a block at rate 1/k reads the sample counter ``_sample_mod<k>`` (a state, n mod k in sample n): its state,
  its held outputs ``block.held_<port>`` and its overflow events change only where it computes.

Every op keeps its block (``attrs["block"]``) and design location (``attrs["loc"]``), for dumps and reports.
The bit-true model of the joined graph (``FixedModel(joined.dp)``) equals the block-by-block model on every
sample (``tests/test_join.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..fixed import Format, Overflow, Rounding
from .graph import Datapath, Op, Val, select
from .interpret import FixedModel

if TYPE_CHECKING:
    from ..ir import Graph

__all__ = ["CONTROLLER", "Joined", "dump", "join"]

#: The block attribute of the ops that belong to no block: the sample counters of the lower rates.
CONTROLLER = "_controller"


@dataclass
class Joined:
    """The joined datapath of a graph; its state names are the trace's (``block.register``) and, for lower
    rates, the sample counters ``_sample_mod<k>``."""

    graph: Graph
    dp: Datapath

    def fixed_state(self, n: int) -> dict[str, Any]:
        """The reset state of ``n`` trucks, raw integers per state register."""
        return {
            s.name: np.full(n, s.init, dtype=np.int64 if s.fmt.width <= 62 else object) for s in self.dp.states.values()
        }

    def model(self) -> FixedModel:
        return FixedModel(self.dp)


def _tag(v: Val, block: str, loc: Any) -> Val:
    v.op.attrs.setdefault("block", block)
    v.op.attrs.setdefault("loc", loc)
    return v


def join(graph: Graph) -> Joined:
    """Join the blocks of ``graph`` into one datapath (see the module's text)."""
    dp = Datapath(CONTROLLER)
    signals: dict[str, Val] = {}
    for name, p in graph.design.inputs.items():
        signals[name] = _tag(dp.input(name, p.format), CONTROLLER, p.loc)

    # The sample counters and each slower block's "computes in this sample" flag.
    computes: dict[str, Val] = {}
    counters: dict[int, Val] = {}
    for bname, b in graph.blocks.items():
        k = b.rate.every
        if k == 1:
            continue
        if k not in counters:
            fmt = Format(False, max(1, (k - 1).bit_length()), 0)
            c = _tag(dp.state(f"_sample_mod{k}", fmt, 0, discrete=True), CONTROLLER, b.rate.loc)
            last = _tag(c == _tag(dp.const(k - 1, fmt), CONTROLLER, b.rate.loc), CONTROLLER, b.rate.loc)
            inc = _tag((c + _tag(dp.const(1, fmt), CONTROLLER, b.rate.loc)).resize(fmt), CONTROLLER, b.rate.loc)
            zero = _tag(dp.const(0, fmt), CONTROLLER, b.rate.loc)
            dp.update(c.op.attrs["state"], _tag(select(last, zero, inc), CONTROLLER, b.rate.loc))
            counters[k] = c
        c = counters[k]
        computes[bname] = _tag(c == _tag(dp.const(b.rate.phase, c.format), bname, b.rate.loc), bname, b.rate.loc)

    # Every state register first: state reads are sources, and a registered output is read from them.
    reads: dict[str, dict[str, Val]] = {}
    held: dict[str, dict[str, Val]] = {}
    for bname, b in graph.blocks.items():
        loc = b.spec.loc
        reads[bname] = {
            s.name: _tag(dp.state(f"{bname}.{s.name}", s.fmt, s.init, discrete=s.discrete), bname, loc)
            for s in b.datapath.states.values()
        }
        held[bname] = {
            p: _tag(dp.state(f"{bname}.held_{p}", b.datapath.outputs[p].fmt, 0), bname, loc) for p in b.held_ports
        }
    for text in sorted(graph.registered):
        bname, _, port = text.rpartition(".")
        b = graph.blocks[bname]
        v = reads[bname][b.registered_outputs[port]]
        if bname in computes:
            v = _tag(select(computes[bname], v, held[bname][port]), bname, b.spec.loc)
        signals[text] = v

    for bname, b in graph.blocks.items():
        loc = b.spec.loc
        on = computes.get(bname)
        ins: dict[str, Val] = {}
        for e in graph.inputs_of(bname):
            v = signals[str(e.src)]
            r = e.conn.resize
            if r is not None and r.format != v.format:
                flag = _tag(v.overflows(r.format, Rounding.cast(r.rounding)), bname, e.conn.loc)
                dp.count(str(e.dst), _tag(flag & on, bname, e.conn.loc) if on is not None else flag)
                v = _tag(v.resize(r.format, Rounding.cast(r.rounding), Overflow.cast(r.overflow)), bname, e.conn.loc)
                v.op.name = f"{e.dst.port}_resized"
            ins[e.dst.port] = v
        outs = _copy(dp, b.datapath, ins, reads[bname], bname, loc)
        for signal, flags in b.datapath.events.items():
            for f in flags:
                flag = outs[f.index]
                dp.count(signal, _tag(flag & on, bname, loc) if on is not None else flag)
        for s in b.datapath.states.values():
            if s.next is None:
                continue
            nxt = outs[s.next.index]
            if on is not None:
                nxt = _tag(select(on, nxt, reads[bname][s.name]), bname, loc)
            dp.update(f"{bname}.{s.name}", nxt)
        for port, o in b.datapath.outputs.items():
            text = f"{bname}.{port}"
            if text in signals:  # a registered output, read from the state before any block
                v = signals[text]
            else:
                v = outs[o.index]
                if port in held[bname]:
                    v = _tag(select(on, v, held[bname][port]), bname, loc)
                signals[text] = v
            if port in held[bname]:
                dp.update(f"{bname}.held_{port}", v)
    for name, e in graph.output_edges().items():
        dp.output(name, signals[str(e.src)])
    return Joined(graph, dp)


def _copy(dp: Datapath, src: Datapath, ins: dict[str, Val], states: dict[str, Val], block: str, loc: Any) -> dict:
    """The ops of one block's datapath appended to ``dp``: its index -> the value in ``dp``."""
    out: dict[int, Val] = {}
    for o in src.ops:
        if o.kind == "input":
            out[o.index] = ins[o.attrs["port"]]
        elif o.kind == "state":
            out[o.index] = states[o.attrs["state"]]
        else:
            v = dp.op(o.kind, o.fmt, [out[a.index] for a in o.args], **o.attrs)
            v.op.name = o.name
            out[o.index] = _tag(v, block, loc)
    return out


def _where(o: Op) -> str:
    block = o.attrs.get("block", "")
    loc = o.attrs.get("loc")
    return f"{block} @ {loc}" if loc is not None else block


def dump(dp: Datapath, cycles: dict[int, int] | None = None, units: dict[int, str] | None = None) -> str:
    """The datapath as text, one op a line (``%index name = kind format (args)  [block @ file:line:col]``),
    with its cycle and unit where a schedule gives them; then the state updates and the outputs."""
    lines = []
    for o in dp.ops:
        args = ", ".join(f"%{a.index}" for a in o.args)
        extra = []
        for key in ("op", "n", "state", "port"):
            if key in o.attrs:
                extra.append(f"{key}={o.attrs[key]}")
        if o.kind == "const":
            extra.append(f"raw={o.attrs['raw']}")
        if o.kind == "resize":
            extra.append(f"{o.attrs['rounding'].value}/{o.attrs['overflow'].value}")
        when = ""
        if cycles is not None and o.index in cycles:
            when = f"  @{cycles[o.index]}"
            if units is not None and o.index in units:
                when += f" {units[o.index]}"
        attrs = f" {' '.join(extra)}" if extra else ""
        lines.append(f"%{o.index} {o.name} = {o.kind} {o.fmt} ({args}){attrs}{when}  [{_where(o)}]")
    for s in dp.states.values():
        nxt = f"%{s.next.index}" if s.next is not None else "itself"
        lines.append(f"state {s.name} {s.fmt} init {s.init} <- {nxt}")
    for port, o in dp.outputs.items():
        lines.append(f"output {port} <- %{o.index}")
    return "\n".join(lines) + "\n"
