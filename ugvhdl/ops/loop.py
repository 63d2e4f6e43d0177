"""The hardware of a serial loop: one body, reused in every iteration, under a small counter.

A :class:`~ugvhdl.ops.graph.Loop` kept whole becomes carried registers (named after the carried values), an
iteration counter ``i`` (the body's index input), a ``busy`` flag and, where one iteration takes ``k > 1``
cycles, a ``phase`` counter:

* in the cycle the schedule starts the loop (``LoopTiming.start``), the block's ``valid`` strobe (delayed to
  that cycle) loads the carried registers with their start values, clears ``i`` and sets ``busy``;
* while ``busy``, the carried registers load the body's results at the end of every ``k``-th cycle and ``i``
  counts up; after the ``n``-th iteration ``busy`` falls and the registers hold the final values (the loop's
  results, from ``LoopTiming.done`` on) until the next sample starts the loop again.

A shift of a carried value by the index (``x >> i``, the CORDIC's) is not a barrel shifter: a shift register
``x_shifted`` copies ``x`` in the first cycle of an iteration and then shifts right by one bit per cycle while a
second counter ``to_shift`` counts the ``i`` shifts down, and only then does the body run (``i + 1`` more cycles
in iteration ``i``). It costs one LUT and one flip-flop per bit where a barrel shifter mapped by yosys/ABC9 costs
several LUTs per bit, and the cycles are free: a sample has millions of them.

The body is built from its own schedule. The carried registers, ``i``, the shift registers (which stop shifting
once ``to_shift`` reaches 0) and the registers of the copy cycle do not change within an iteration, so the body reads
them directly in any of its cycles (its schedule takes them as inputs: arrival 0); only a value the body computes
and reads in a later cycle passes through a free-running register.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from amaranth.hdl import Const, Mux, Signal, unsigned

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
    # A shift register per carried value that the body shifts by the index: loaded with the carried value, then
    # shifted by one bit per cycle while the count ``to_shift`` of shifts still to do falls to 0.
    shifters = {
        c: Signal(Fixed(init[c].format), name=f"{lp.names[c]}_shifted", attrs=em.owner("loop", lp.names[c]))
        for c in lp.shifted
    }
    ins = {"i": FixedValue(lp.index, i), **{f"c{j}": r for j, r in enumerate(regs)}}
    # The first cycle of an iteration copies the carried values into the shift registers (from registers: the
    # adders' paths end at the carried registers, not at the shift registers) and computes what depends on the
    # index alone into registers (the angle table's entry).
    copy = Signal(name="copy", attrs=em.owner("loop", "copy")) if shifters else None
    shifted = {id(v): shifters[c] for c, ops in lp.shifted.items() for v in ops}
    nxt = _body(em, lp, t.body, ins, t.k, shifted, copy)
    phase = Signal(range(t.k), name="phase", attrs=em.owner("loop", "phase")) if t.k > 1 else None
    # The shifts still to do before the body runs (``i`` of them in iteration ``i``, after the copy cycle).
    left = Signal(unsigned(lp.index.width), name="to_shift", attrs=em.owner("loop", "to_shift")) if shifters else None
    # The strobes are registers, loaded with what they are in the next cycle: ``step`` (the end of an
    # iteration: the body's results are ready) and ``shift`` (the shift registers shift, the copy cycle
    # included). Computed in the cycle they are used, they were a comparison of two counters and three LUTs
    # away from the enables of every carried and shift register, through nets of a fan-out of 20 to 75: the
    # slowest path of the controller (11.0 ns at XC3S1400AN-4). Their next values compare one counter with a
    # constant (``i`` with 0 and n - 1, ``to_shift`` with 1, ``phase`` with k - 2): a LUT or two.
    step = Signal(name="step", attrs=em.owner("loop", "step"))
    shift = Signal(name="shift", attrs=em.owner("loop", "shift")) if shifters else None
    moves = start | step | (shift if shift is not None else Const(0))
    busy_next = start | (busy & ~(step & (i == lp.n - 1)))
    if shift is not None and copy is not None and left is not None:
        shifting_next = start | step | (shift & Mux(copy, i != 0, left != 1))
    else:
        shifting_next = Const(0)
    last_next = Const(1) if phase is None else (~moves & busy & (phase == t.k - 2))
    m.d.sync += step.eq(busy_next & ~shifting_next & last_next)
    if shift is not None:
        m.d.sync += shift.eq(busy_next & shifting_next)
    for c, (r, v, w) in enumerate(zip(regs, init, nxt, strict=True)):
        with m.If(start):
            m.d.sync += r.eq(v)
        with m.Elif(step):
            m.d.sync += r.eq(w)
        if c in shifters:
            sh = shifters[c]
            with m.If(copy):
                m.d.sync += sh.eq(r)
            with m.Elif(shift):
                m.d.sync += sh.as_value().eq(sh.as_value() >> 1)  # arithmetic for a signed value: floor
    # High in the cycle the results are there (``LoopTiming.done``): where the block's strobes go on from.
    m.d.sync += em.loop_finished[lp].eq(step & (i == lp.n - 1))
    with m.If(start):
        m.d.sync += [i.eq(0), busy.eq(1)]
        if phase is not None:
            m.d.sync += phase.eq(0)
        if copy is not None:
            m.d.sync += copy.eq(1)
    with m.Elif(shift if shift is not None else Const(0)):
        if copy is not None and left is not None:
            m.d.sync += copy.eq(0)
            with m.If(copy):
                m.d.sync += left.eq(i)
            with m.Else():
                m.d.sync += left.eq(left - 1)
    with m.Elif(step):
        m.d.sync += i.eq(i + 1)
        if copy is not None:
            m.d.sync += copy.eq(1)
        if phase is not None:
            m.d.sync += phase.eq(0)
        with m.If(i == lp.n - 1):
            m.d.sync += busy.eq(0)
    with m.Elif(busy):
        if phase is not None:
            m.d.sync += phase.eq(phase + 1)
    return regs


def _body(
    em: _Emitter,
    lp: Loop,
    sched,
    ins: dict[str, FixedValue],
    k: int,
    shifted: dict[int, FixedValue],
    copy: Signal | None,
) -> list[FixedValue]:
    """The body's results in the last cycle of an iteration, from the registers ``ins`` (and the shift
    registers ``shifted``, by the id of the shift op they stand for; with them, the values that depend on the
    index alone are registered in the ``copy`` cycle)."""
    from .emit import _WIRES, _const, _Emitter

    body = lp.body
    # Only for its expressions (``apply``); the registers between the body's cycles are made here.
    ex = _Emitter(em.m, body, sched, ins, Const(0))
    cyc = sched.cycle
    now: dict[int, FixedValue] = {}
    chains: dict[int, list[FixedValue]] = {}

    indexed = {id(o) for o in lp.indexed} if copy is not None else set()
    # Registers that hold for the whole iteration (the carried values, the index, the shift registers, the
    # index table's register): read directly in every cycle of the body, as its schedule assumes.
    held = {o.index for o in body.live() if o.kind == "input" or id(o) in shifted or id(o) in indexed}

    def at(a: Op, c: int) -> FixedValue:
        if a.kind == "const" or a.index in held:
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

    ex.at = at  # type: ignore[method-assign]  # the operands of a fused select (emit's ``_one_chain``)
    live = body.live()
    same: dict[int, int] = {}
    for o in live:
        for a in o.args:
            if cyc[a.index] == cyc[o.index]:
                same[a.index] = same.get(a.index, 0) + 1
    for o in live:
        if o.kind == "input":
            v = ins[o.attrs["port"]]
        elif id(o) in shifted:
            v = shifted[id(o)]
        elif o.kind == "const":
            v = _const(o.fmt, o.attrs["raw"])
        else:
            v = ex.apply(o, [at(a, cyc[o.index]) for a in o.args])
            if id(o) in indexed:
                reg = Signal(Fixed(o.fmt), name=f"{o.name}_reg", attrs=em.owner("loop", o.name))
                with em.m.If(copy):
                    em.m.d.sync += reg.eq(v)
                v = reg
            elif o.kind not in _WIRES and same.get(o.index, 0) > 1:  # built once (see emit's run)
                w = Signal(Fixed(o.fmt), name=o.name)
                em.m.d.comb += w.eq(v)
                v = w
        now[o.index] = v
    return [at(o, k - 1) for o in body.outputs.values()]
