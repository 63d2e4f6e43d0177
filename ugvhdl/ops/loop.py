"""The hardware of a serial loop: one body, reused in every iteration, under a small counter.

A :class:`~ugvhdl.ops.graph.Loop` kept whole becomes carried registers (named after the carried values), an
iteration counter ``i`` (the body's index input), a ``busy`` flag and, where one iteration takes ``k > 1``
cycles, a ``phase`` counter:

* in the cycle the schedule starts the loop (``LoopTiming.start``), the block's ``valid`` strobe (delayed to
  that cycle) loads the carried registers with their start values, clears ``i`` and sets ``busy``;
* while ``busy``, the carried registers load the body's results at the end of every ``k``-th cycle and ``i``
  counts up; after the ``n``-th iteration ``busy`` falls and the registers hold the final values (the loop's
  results, from ``LoopTiming.done`` on) until the next sample starts the loop again.

The body is built from its own schedule: a value it reads in a later cycle of the iteration passes through
free-running registers, which hold the right value because the carried registers and ``i`` do not change within
an iteration.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from amaranth.hdl import Const, Signal, unsigned

from ..fixed import Fixed, FixedValue
from .graph import Loop, Op

if TYPE_CHECKING:
    from .emit import _Emitter

__all__ = ["loop_value"]


def loop_value(em: _Emitter, o: Op) -> FixedValue:
    """The register of the loop result ``o`` (built with its loop the first time one of its results is read)."""
    lp: Loop = o.attrs["loop"]
    built: dict[Loop, list[FixedValue]] = em.__dict__.setdefault("_loop_registers", {})
    if lp not in built:
        built[lp] = _build(em, o, lp)
    return built[lp][o.attrs["j"]]


def _build(em: _Emitter, o: Op, lp: Loop) -> list[FixedValue]:
    m, t = em.m, em.sched.loops[lp]
    start = em.valid_at(t.start)
    init = [em.at(a, t.start) for a in o.args]
    regs = [
        Signal(Fixed(v.format), name=name, attrs=em.owner("loop", name)) for v, name in zip(init, lp.names, strict=True)
    ]
    i = Signal(unsigned(lp.index.width), name="i", attrs=em.owner("loop", "i"))
    busy = Signal(name="busy", attrs=em.owner("loop", "busy"))
    ins = {"i": FixedValue(lp.index, i), **{f"c{j}": r for j, r in enumerate(regs)}}
    nxt = _body(em, lp, t.body, ins, t.k)
    phase = Signal(range(t.k), name="phase", attrs=em.owner("loop", "phase")) if t.k > 1 else None
    with m.If(start):
        m.d.sync += [r.eq(v) for r, v in zip(regs, init, strict=True)]
        m.d.sync += [i.eq(0), busy.eq(1)]
        if phase is not None:
            m.d.sync += phase.eq(0)
    with m.Elif(busy):
        if phase is None:
            _step(m, lp, regs, nxt, i, busy)
        else:
            with m.If(phase == t.k - 1):
                m.d.sync += phase.eq(0)
                _step(m, lp, regs, nxt, i, busy)
            with m.Else():
                m.d.sync += phase.eq(phase + 1)
    return regs


def _step(m, lp: Loop, regs: list, nxt: list[FixedValue], i: Signal, busy: Signal) -> None:
    """The end of one iteration: the body's results into the carried registers, the next index."""
    m.d.sync += [r.eq(v) for r, v in zip(regs, nxt, strict=True)]
    m.d.sync += i.eq(i + 1)
    with m.If(i == lp.n - 1):
        m.d.sync += busy.eq(0)


def _body(em: _Emitter, lp: Loop, sched, ins: dict[str, FixedValue], k: int) -> list[FixedValue]:
    """The body's results in the last cycle of an iteration, from the registers ``ins``."""
    from .emit import _WIRES, _const, _Emitter

    body = lp.body
    # Only for its expressions (``apply``); the registers between the body's cycles are made here.
    ex = _Emitter(em.m, body, sched, ins, Const(0))
    cyc = sched.cycle
    now: dict[int, FixedValue] = {}
    chains: dict[int, list[FixedValue]] = {}

    def at(a: Op, c: int) -> FixedValue:
        if a.kind == "const":
            return now[a.index]
        d = c - cyc[a.index]
        if d > 0 and a.is_wiring:  # bits of another value: from that value's registers
            return ex.apply(a, [at(x, c) for x in a.args[: 2 if a.kind == "compare" else 1]])
        chain = chains.setdefault(a.index, [now[a.index]])
        while len(chain) <= d:
            n = len(chain)
            reg = Signal(
                Fixed(a.fmt),
                name=a.name if n == 1 else f"{a.name}_d{n}",
                reset_less=True,
                attrs=em.owner("loop", a.name),
            )
            em.m.d.sync += reg.eq(chain[-1])
            chain.append(reg)
        return chain[d]

    live = body.live()
    same: dict[int, int] = {}
    for o in live:
        for a in o.args:
            if cyc[a.index] == cyc[o.index]:
                same[a.index] = same.get(a.index, 0) + 1
    for o in live:
        if o.kind == "input":
            v = ins[o.attrs["port"]]
        elif o.kind == "const":
            v = _const(o.fmt, o.attrs["raw"])
        else:
            v = ex.apply(o, [at(a, cyc[o.index]) for a in o.args])
            if o.kind not in _WIRES and same.get(o.index, 0) > 1:  # built once (see emit's run)
                w = Signal(Fixed(o.fmt), name=o.name)
                em.m.d.comb += w.eq(v)
                v = w
        now[o.index] = v
    return [at(o, k - 1) for o in body.outputs.values()]
