"""Scheduling: in which clock cycle each operation of a datapath is computed, and so where the registers go.

The pass chains operations into a cycle as long as their estimated delays fit the budget of one clock period
(as soon as possible, in op order), and starts a new cycle where the next one would not fit: a pipeline
register goes on every value that a later cycle reads. The delays come from the target family's delay table
(the one the netlist timing estimate walks, ``Family.op_delays``), so the cut points follow the clock, not the
block. Constants are wires and never registered; a state register is read in cycle 0 and written at the end
of the cycle in which its next value is ready (one sample in flight at a time: the controller starts the next
sample only after ``done``).

A ``loop`` op (a serial :class:`~ugvhdl.ops.graph.Loop`) has its body scheduled on its own, with the same
budget, into ``k`` cycles per iteration; the loop loads its carried registers at the end of its start cycle (the
cycle its carried values are ready in, behind a load multiplexer: the op's delay), runs ``n·k`` cycles (plus
the cycles of its shift registers, :attr:`LoopTiming.cycles`), and its results are registers from the cycle
after that on. A shift of a carried value by the index is a shift register's output there: no delay.

The result is a :class:`Schedule`. It maps every op to a cycle and to a functional unit; the default binds
every op to its own unit (fully parallel hardware). Resource sharing (several ops on one unit in different
cycles) is a schedule with a coarser binding, for the same emitter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from .graph import SOURCES, Datapath, Loop, Op

__all__ = ["LoopTiming", "Schedule", "is_addsub", "schedule"]

#: The delay of an op in ns: one figure from every argument to the result, or one per (timed) argument.
Delay = Callable[[Op], "float | tuple[float, ...]"]


@dataclass
class LoopTiming:
    """Where a serial loop runs: it loads its carried registers at the end of cycle ``start``, then takes ``k``
    cycles per iteration (its body's schedule), plus ``i + 1`` cycles before iteration ``i`` where the body
    shifts a carried value by the index (``shifting``: a shift register that copies the value, then shifts it by
    one bit per cycle), so its results are there from ``start + cycles + 1`` on."""

    start: int
    k: int
    body: Schedule
    n: int
    shifting: bool = False

    @property
    def cycles(self) -> int:
        """Cycles from the load to the last iteration's result: ``n·k``, plus, with shift registers, a copy and
        ``i`` shifts before iteration ``i``."""
        return self.n * self.k + (self.n * (self.n + 1) // 2 if self.shifting else 0)

    @property
    def done(self) -> int:
        """The first cycle in which the carried registers hold the final values."""
        return self.start + self.cycles + 1


@dataclass
class Schedule:
    """Cycle of every live op (relative to the block's inputs), the block's latency and its state updates."""

    cycle: dict[int, int]
    #: Arrival time of each op's result within its cycle, in ns (for reports and for tuning the budget).
    arrival: dict[int, float]
    #: Cycles from the block's (registered) inputs to its (registered) outputs; 0 for a block of constants.
    latency: int
    #: State register -> the cycle whose end loads its next value.
    update: dict[str, int]
    #: Op -> functional unit (an op's own index when nothing is shared).
    unit: dict[int, int] = field(default_factory=dict)
    budget_ns: float = 0.0
    #: The serial loops: where each starts and how long an iteration takes.
    loops: dict[Loop, LoopTiming] = field(default_factory=dict)

    def read_cycle(self, o: Op) -> int:
        """The cycle in which ``o`` reads its arguments: a loop reads its carried values' start when it starts."""
        return self.loops[o.attrs["loop"]].start if o.kind == "loop" else self.cycle[o.index]

    @property
    def update_delay(self) -> int:
        """Cycles from the block's start until every state register holds its new value."""
        return max((c + 1 for c in self.update.values()), default=1)


def _index_cone(lp: Loop) -> list[Op]:
    """The body's ops behind :attr:`Loop.indexed`: they depend on the index alone."""
    cone: dict[int, Op] = {}
    stack = list(lp.indexed)
    while stack:
        o = stack.pop()
        if o.index not in cone and o.kind not in SOURCES:
            cone[o.index] = o
            stack.extend(o.args)
    return list(cone.values())


def _timed_args(o: Op) -> tuple[Op, ...]:
    """The arguments whose values the op's hardware uses (an ``ideal`` op only passes on its first)."""
    return o.args[:1] if o.kind == "ideal" else o.args


def _arg_delays(o: Op, delay: Delay) -> list[float]:
    """The delay from each timed argument to the op's result (one figure for all, or one per argument)."""
    d = delay(o)
    n = len(_timed_args(o))
    return list(d) if isinstance(d, (tuple, list)) else [float(d)] * n


def is_addsub(o: Op) -> bool:
    """``select(c, a + b, a - b)``: synthesis builds one adder-subtractor whose mode is ``c`` (the CORDIC's
    micro-rotation), so the sum and the difference belong in the cycle of the select."""
    if o.kind != "select":
        return False
    x, y = o.args[1], o.args[2]
    return {x.kind, y.kind} <= {"add", "sub"} and {id(a) for a in x.args} == {id(a) for a in y.args}


def schedule(dp: Datapath, delay: Delay, budget_ns: float) -> Schedule:
    """As-soon-as-possible chaining of ``dp``'s live ops into cycles of ``budget_ns`` each."""
    live = dp.live()
    uses: dict[int, int] = {}
    for o in live:
        for a in _timed_args(o):
            uses[a.index] = uses.get(a.index, 0) + 1
    cycle: dict[int, int] = {}
    arrival: dict[int, float] = {}
    loops: dict[Loop, LoopTiming] = {}

    def reach(o: Op, c: int) -> float:
        """When ``o``'s result is ready if it is computed in cycle ``c`` (arguments of earlier cycles are
        registered: they are there at the start)."""
        ds = _arg_delays(o, delay)
        args = _timed_args(o)
        return max(
            ((arrival[a.index] if cycle[a.index] == c else 0.0) + d for a, d in zip(args, ds, strict=True)
             if a.kind != "const"),
            default=max(ds, default=0.0),
        )  # fmt: skip

    for o in live:
        if o.kind in ("input", "state", "const"):
            cycle[o.index], arrival[o.index] = 0, 0.0
            continue
        timed = [a for a in _timed_args(o) if a.kind != "const"]
        c = max((cycle[a.index] for a in timed), default=0)
        if o.kind == "loop":
            lp = o.attrs["loop"]
            if lp not in loops:
                if reach(o, c) > budget_ns and any(arrival[a.index] > 0 for a in timed if cycle[a.index] == c):
                    c += 1  # the carried values and the load multiplexer do not fit one cycle: register them
                # A shift register's output, and what the copy cycle computes from the index, are registers.
                shifts = {id(v) for ops in lp.shifted.values() for v in ops}
                if shifts:
                    shifts |= {id(v) for v in _index_cone(lp)}
                body = schedule(lp.body, lambda v, s=shifts: 0.0 if id(v) in s else delay(v), budget_ns)
                loops[lp] = LoopTiming(c, max(1, body.latency), body, lp.n, bool(shifts))
            cycle[o.index], arrival[o.index] = loops[lp].done, 0.0
            continue
        t = reach(o, c)
        late = any(arrival[a.index] > 0 for a in timed if cycle[a.index] == c)
        if t > budget_ns and late and max(_arg_delays(o, delay), default=0.0) > 0:
            # It does not fit behind its inputs: register them and start the next cycle; an adder-subtractor
            # moves whole (its sum and difference with it, when nothing else uses them).
            c += 1
            if is_addsub(o):
                for a in o.args[1:]:
                    if uses.get(a.index) == 1 and cycle[a.index] == c - 1:
                        cycle[a.index] = c
                        arrival[a.index] = reach(a, c)
            t = reach(o, c)
        cycle[o.index], arrival[o.index] = c, t
    timed_outputs = [o for o in dp.outputs.values() if o.kind != "const"]
    latency = max((cycle[o.index] + 1 for o in timed_outputs), default=0)
    starts = {o.index: loops[o.attrs["loop"]].start for o in live if o.kind == "loop"}
    _sink(dp, live, cycle, arrival, latency, lambda o: reach(o, cycle[o.index]), starts)
    _wiring_to_readers(dp, live, cycle, arrival, latency, starts)
    update = {s.name: cycle[s.next.index] for s in dp.states.values() if s.next is not None}
    return Schedule(cycle, arrival, latency, update, {o.index: o.index for o in live}, budget_ns, loops)


def _sink(
    dp: Datapath,
    live: list[Op],
    cycle: dict[int, int],
    arrival: dict[int, float],
    latency: int,
    reach: Callable[[Op], float],
    starts: dict[int, int],
) -> None:
    """Move ops off the critical path to a later cycle where that needs fewer register bits.

    A value computed in cycle ``c`` and last read in cycle ``u`` costs its width times ``u - c`` register bits.
    Computing an op later costs its arguments' registers and saves its own: a product that waits three cycles
    for its sum (the PI's proportional term) is cheaper as a delayed operand. An op only moves to a cycle
    before its first reader, so the readers' timing does not change, and its arguments are then all registered
    (it fits, as it did behind them). State updates stay where they are (the update cycle sets the latency).
    """
    readers: dict[int, list[int]] = {o.index: [] for o in live}
    for o in live:
        for a in _timed_args(o):
            readers[a.index].append(o.index)
    pinned = {s.next.index for s in dp.states.values() if s.next is not None} | set(starts)
    for o in dp.outputs.values():
        if o.kind != "const":
            readers[o.index].append(-1)  # read by the output register in the block's last cycle

    def read_at(r: int) -> int:
        return latency - 1 if r == -1 else starts.get(r, cycle[r])

    for o in reversed(live):
        i = o.index
        if o.kind in SOURCES or i in pinned or not readers[i]:
            continue
        first = min(read_at(r) for r in readers[i])
        last = max(read_at(r) for r in readers[i])
        target = first - 1
        if target <= cycle[i]:
            continue
        args = [a for a in _timed_args(o) if a.kind != "const"]
        saved = o.fmt.width * (min(target, last) - cycle[i])
        cost = 0
        for a in args:
            a_last = (
                max(read_at(r) for r in readers[a.index] if r != i) if len(readers[a.index]) > 1 else cycle[a.index]
            )
            cost += a.fmt.width * max(0, target - max(a_last, cycle[i]))
        if saved > cost:
            cycle[i] = target
            arrival[i] = reach(o)


def _wiring_to_readers(
    dp: Datapath, live: list[Op], cycle: dict[int, int], arrival: dict[int, float], latency: int, starts: dict[int, int]
) -> None:
    """A wiring op (bits of its argument) goes to the cycle of its first reader, taking its argument from the
    argument's registers; its readers' timing only improves (a registered argument is there at the start)."""
    pinned = {s.next.index for s in dp.states.values() if s.next is not None}
    moved = True
    while moved:  # a chain of wiring ops (a slice of a shift) moves step by step
        first: dict[int, int] = {}
        for o in live:
            read = starts.get(o.index, cycle[o.index])
            for a in _timed_args(o):
                first[a.index] = min(first.get(a.index, read), read)
        for o in dp.outputs.values():
            first[o.index] = min(first.get(o.index, latency - 1), latency - 1)
        moved = False
        for o in live:
            if o.is_wiring and o.index not in pinned and first.get(o.index, -1) > cycle[o.index]:
                cycle[o.index], arrival[o.index] = first[o.index], 0.0
                moved = True
