"""Scheduling: in which clock cycle each operation of a datapath is computed, and so where the registers go.

The pass chains operations into a cycle as long as their estimated delays fit the budget of one clock period
(as soon as possible, in op order), and starts a new cycle where the next one would not fit: a pipeline
register goes on every value that a later cycle reads. The delays come from the target families' delay tables
(the ones the netlist timing estimate walks, ``Family.op_delays``), one :class:`Corner` per family and speed
grade of the build: one Verilog serves every target, so an op shares a cycle only where it fits at each of
them, and the cut points follow the clock of the slowest, not the block. An op's arrival counts the net from
its argument by the argument's fanout on the graph (a select's condition drives every bit of the select), as
the estimate does. Constants are wires and never registered; a state register is read in cycle 0 and written at the end
of the cycle in which its next value is ready (one sample in flight at a time: the controller starts the next
sample only after ``done``).

A ``loop`` op (a serial :class:`~ugvhdl.ops.graph.Loop`) has its body scheduled on its own, with the same
corners, into ``k`` cycles per iteration; the loop loads its carried registers at the end of its start cycle
(the cycle its carried values are ready in, behind a load multiplexer: the op's delay), runs ``n·k`` cycles
(plus the cycles of its shift registers, :attr:`LoopTiming.cycles`), and its results are registers from the
cycle after that on. A shift of a carried value by the index is a shift register's output there, and the values
of the index alone are registers of the shift registers' copy cycle: like the carried values and the index,
registers that hold for the whole iteration, read in any cycle of the body at arrival 0 (``held``).

Multicycle mode (every corner ``multicycle``: the families whose timing sign-off takes multicycle paths) keeps
absolute time from the block's start instead of a register per crossing; see :func:`_multicycle`.

The result is a :class:`Schedule`. It maps every op to a cycle and to a functional unit; the default binds
every op to its own unit (fully parallel hardware). Resource sharing (several ops on one unit in different
cycles) is a schedule with a coarser binding, for the same emitter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

from .graph import SOURCES, Datapath, Loop, Op
from .lower import is_shift_product

__all__ = [
    "Corner",
    "LoopTiming",
    "Schedule",
    "arrivals",
    "fanout",
    "in_register",
    "is_addsub",
    "is_bits",
    "negated_arm",
    "schedule",
]

#: The delay of an op in ns: one figure from every argument to the result, or one per (timed) argument. It is
#: the op's logic only; the net its result drives is the corner's ``net`` of the op's fanout.
Delay = Callable[[Op], "float | tuple[float, ...]"]


@dataclass(frozen=True)
class Corner:
    """One timing corner (a family at a speed grade): the logic delay of every op, the delay of the net an op's
    result drives as a function of its fanout (loads of one bit), and the logic budget of one clock period."""

    delay: Delay
    budget_ns: float
    net: Callable[[int], float] | None = None
    name: str = ""
    #: The share of one clock period a path crossing cycle boundaries may use per cycle (``fill · period``).
    cycle_ns: float = 0.0
    #: The corner's timing sign-off takes multicycle paths between held registers (``Family.multicycle``): the
    #: schedule may then let a value cross cycle boundaries without a register (see :func:`schedule`).
    multicycle: bool = False
    #: The whole clock period and the registers' clock to out and setup: whether a path meets the clock by the
    #: model (:meth:`Schedule.clock_misses`) is judged against ``period_ns - overhead_ns``, not the budget.
    period_ns: float = 0.0
    overhead_ns: float = 0.0
    #: The control's paths, clock to setup: from a strobe register through one LUT to the enables of ``n``
    #: flip-flops (a loop's ``step``, a block's ``valid``), and from a counter of ``w`` bits with ``f`` loads,
    #: compared with constants, through two LUTs into a strobe register (a loop's next ``step`` and ``shift``).
    enable: Callable[[int], float] | None = None
    count: Callable[[int, int], float] | None = None

    @property
    def limit_ns(self) -> float:
        """The logic and nets one clock period holds after the register overheads (the budget without fill)."""
        return self.period_ns - self.overhead_ns if self.period_ns > 0 else self.budget_ns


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
    #: Per corner, the slowest path of the loop's control by the model (clock to setup, ns; 0: not modelled).
    control: tuple[float, ...] = ()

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
    #: Arrival time of each op's result within its cycle, in ns, at the tightest corner (least budget).
    arrival: dict[int, float]
    #: Cycles from the block's (registered) inputs to its (registered) outputs; 0 for a block of constants.
    latency: int
    #: State register -> the cycle whose end loads its next value.
    update: dict[str, int]
    #: Op -> functional unit (an op's own index when nothing is shared).
    unit: dict[int, int] = field(default_factory=dict)
    budget_ns: float = 0.0
    #: Arrival of every op per corner (same order as ``corners``), and the corners' names and budgets.
    arrivals: tuple[dict[int, float], ...] = ()
    corners: tuple[str, ...] = ()
    budgets: tuple[float, ...] = ()
    #: The serial loops: where each starts and how long an iteration takes.
    loops: dict[Loop, LoopTiming] = field(default_factory=dict)
    #: Multicycle mode: a value read in a later cycle is read combinationally (its sources hold), except the
    #: ops in ``held``, which get a held register loaded in their cycle (see :func:`schedule`). Without it every
    #: value read in a later cycle is registered.
    multicycle: bool = False
    held: frozenset[int] = frozenset()
    #: Per corner (as ``corners``): the clock period, and the logic and nets it holds after the overheads.
    periods: tuple[float, ...] = ()
    limits: tuple[float, ...] = ()
    #: Per corner: the block's ``valid`` strobe to the enables of its held registers, clock to setup (0: none).
    strobes: tuple[float, ...] = ()
    #: Ops bound to a shared unit (``architecture: shared``): op -> (unit kind, unit number). The unit's operand
    #: registers load in the cycle before the op's (from registers: see :func:`schedule`'s ``units``).
    shared: dict[int, tuple[str, int]] = field(default_factory=dict)
    #: Held registers bound by lifetime (``ops.share.bind``): op -> the op whose register it shares (one that
    #: the other values of the register never overlap). An op not here has a register of its own.
    registers: dict[int, int] = field(default_factory=dict)

    def clock_misses(self, dp: Datapath) -> list[tuple[str, str, float, float]]:
        """(path, corner, delay, period) of every path the model says misses one clock period, clock to setup:
        an op's arrival (of its loop body too, by the op's name), a loop's control and the block's ``valid``
        strobe. Empty: the block meets the clock at every corner by the model."""
        if not self.periods:
            return []
        out = []
        by_index = {o.index: o for o in dp.live()}
        for k, (name, period, limit) in enumerate(zip(self.corners, self.periods, self.limits, strict=True)):
            overhead = period - limit
            for i, t in self.arrivals[k].items():
                o = by_index.get(i)
                if o is not None and t > limit + 1e-9 and not is_bits(o):
                    out.append((o.name, name, t + overhead, period))
            for lp, lt in self.loops.items():
                out += [(p, c, t, per) for p, c, t, per in lt.body.clock_misses(lp.body) if c == name]
                if lt.control and lt.control[k] > period + 1e-9:
                    out.append(("the serial loop's control", name, lt.control[k], period))
            if self.strobes and self.strobes[k] > period + 1e-9:
                out.append(("the valid strobe", name, self.strobes[k], period))
        return out

    def registered(self, o: Op) -> bool:
        """True if a read of ``o`` in a later cycle than its own comes from a register."""
        return not self.multicycle or o.index in self.held

    def over_budget(self, dp: Datapath) -> list[tuple[str, str, float, float]]:
        """(op name, corner, arrival, budget) of the ops that end later than the budget of their cycle: each
        exceeds it on its own (a register in front of it would not shorten it), for the report."""
        out = []
        by_index = {o.index: o for o in dp.live()}
        for name, budget, arr in zip(self.corners, self.budgets, self.arrivals, strict=True):
            for i, t in arr.items():
                o = by_index.get(i)
                if o is not None and t > budget + 1e-9 and not is_bits(o):
                    out.append((o.name, name, t, budget))
        return out

    def read_cycle(self, o: Op) -> int:
        """The cycle in which ``o`` reads its arguments: a loop reads its carried values' start when it starts, an
        op on a shared unit in the cycle before its own (into the unit's operand registers)."""
        if o.kind == "loop":
            return self.loops[o.attrs["loop"]].start
        return self.cycle[o.index] - (o.index in self.shared)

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


def _loads_in_time(lp: Loop, body: Schedule, o: Op, corners: tuple[Corner, ...], k: int) -> bool:
    """Whether the body's results of its last cycle (``k - 1``) reach the carried registers through their load
    multiplexer (the loop op's delay, behind a net of one load) within the budget at every corner."""
    for arr, corner in zip(body.arrivals, corners, strict=True):
        mux = max(_arg_delays(o, corner.delay), default=0.0) + (corner.net(1) if corner.net else 0.0)
        for r in lp.body.outputs.values():
            if r.kind != "const" and body.cycle[r.index] == k - 1 and arr[r.index] + mux > corner.budget_ns + 1e-9:
                return False
    return True


def _control(lp: Loop, corners: tuple[Corner, ...]) -> tuple[float, ...]:
    """Per corner, the slowest path of a serial loop's control (``ops.loop``): its ``step`` strobe to the
    enables of every carried and shift register bit, and its counter ``i`` (its loads in the body, and four of
    the control's) or its start strobe (which selects every carried register's start value) to the next
    ``step`` and ``shift``."""
    bits = sum(o.fmt.width for o in lp.body.outputs.values())
    bits += sum(lp.body.outputs[f"c{c}"].fmt.width for c in lp.shifted)
    index = next(o for o in lp.body.inputs.values() if o.attrs["port"] == "i")
    loads = max(fanout(lp.body).get(index.index, 1) + 4, bits + 4)  # the index's, or the start strobe's
    return tuple(max(k.enable(bits), k.count(lp.index.width, loads)) if k.enable and k.count else 0.0 for k in corners)


def _strobes(dp: Datapath, loops: dict[Loop, LoopTiming], corners: tuple[Corner, ...]) -> tuple[float, ...]:
    """Per corner, the block's ``valid`` strobe to the load enables of all its held registers at once (its
    outputs, its states and its loops' start values): more loads than any one strobe of the chain has."""
    bits = sum(o.fmt.width for o in dp.outputs.values() if o.kind != "const")
    bits += sum(st.fmt.width for st in dp.states.values())
    bits += sum(o.fmt.width for lp in loops for o in lp.body.outputs.values())
    return tuple(k.enable(max(1, bits)) if k.enable else 0.0 for k in corners)


def _clock(corners: tuple[Corner, ...]) -> dict[str, tuple[float, ...]]:
    """The Schedule fields that say what one clock period holds at each corner."""
    return {"periods": tuple(k.period_ns for k in corners), "limits": tuple(k.limit_ns for k in corners)}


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
    return sorted((x.kind, y.kind)) == ["add", "sub"] and {id(a) for a in x.args} == {id(a) for a in y.args}


def negated_arm(o: Op) -> int | None:
    """Which arm (1 or 2) of ``select(c, -a, a)`` or ``select(c, a, -a)`` is the negation (``-a`` wrapped back
    into ``a``'s format), None for any other op: synthesis builds it as one conditional negation, ``(a XOR c) +
    c``, so the negation belongs in the cycle of the select (the CORDIC's quadrant handling)."""
    if o.kind != "select":
        return None
    for arm, other in ((1, 2), (2, 1)):
        n, a = o.args[arm], o.args[other]
        if n.kind == "resize" and is_bits(n) and n.fmt == a.fmt:
            n = n.args[0]
        if n.kind == "neg" and n.args[0] is a and n.fmt.frac == a.fmt.frac:
            return arm
    return None


def is_ram(o: Op) -> bool:
    """True for a table read from a block RAM (``Datapath.rom(ram=...)``): its word comes a cycle late."""
    return o.kind == "rom" and "ram" in o.attrs


def is_bits(o: Op) -> bool:
    """The op's result is bits of its first argument (a shift, a slice, a sign extension, a wrapping
    truncation, a sign test): the same wires, no logic and no net of their own."""
    if o.is_wiring:
        return True
    return (
        o.kind == "resize"
        and o.attrs["overflow"] == "wrap"
        and (o.attrs["rounding"] == "truncate" or o.args[0].fmt.frac <= o.fmt.frac)
    )


def _loads(reader: Op, arg: Op) -> int:
    """Loads one bit of ``arg`` has in the mapped ``reader``: a select's condition drives one LUT per result
    bit, a carry chain takes an operand bit into its LUT and its carry mux, anything else reads it once."""
    k = reader.kind
    if k == "select":
        return reader.fmt.width if reader.args[0] is arg else 1
    if k in ("add", "sub", "neg", "compare"):
        return 2
    if k == "rom":
        return reader.fmt.width
    if k == "resize" and reader.attrs["overflow"] == "saturate":
        return reader.fmt.width  # the top bits of the argument decide the overflow of every result bit
    return 1


def fanout(dp: Datapath, live: list[Op] | None = None) -> dict[int, int]:
    """Loads of one bit of each op's result (the worst bit): the sum over its readers, through the readers
    that are only bits of it (a shift passes its readers' loads on), at least 1."""
    live = dp.live() if live is None else live
    direct: dict[int, int] = {o.index: 0 for o in live}
    readers: dict[int, list[Op]] = {o.index: [] for o in live}
    for o in live:
        for a in _timed_args(o):
            readers[a.index].append(o)
    ends = [*dp.outputs.values(), *(s.next for s in dp.states.values() if s.next is not None)]
    for o in ends:
        if o.index in direct:
            direct[o.index] += 1  # the output or state register
    out: dict[int, int] = {}
    for o in reversed(live):
        n = direct[o.index]
        for r in readers[o.index]:
            n += out[r.index] if is_bits(r) else _loads(r, o)
        out[o.index] = max(1, n)
    return out


def _reach(
    o: Op, c: int, cycle: dict[int, int], arrival: dict[int, float], launch: dict[int, float], d: list[float]
) -> float:
    """The arrival of ``o`` computed in cycle ``c`` at one corner (see ``schedule``)."""
    bits = is_bits(o)
    return max(
        ((arrival[a.index] if cycle[a.index] == c else 0.0) + (0.0 if bits else launch[a.index]) + dk
         for a, dk in zip(_timed_args(o), d, strict=True) if a.kind != "const"),
        default=max(d, default=0.0),
    )  # fmt: skip


def _launch(live: list[Op], fo: dict[int, int], corner: Corner) -> dict[int, float]:
    """The delay from an op's register to its loads: the net of its fanout (bits of another value are that
    value's wires, so they have its net)."""
    out: dict[int, float] = {}
    for o in live:
        if is_bits(o) and o.args and o.args[0].index in out:
            out[o.index] = out[o.args[0].index]
        else:
            out[o.index] = corner.net(fo[o.index]) if corner.net else 0.0
    return out


def schedule(
    dp: Datapath,
    delay: Delay | list[Corner] | tuple[Corner, ...],
    budget_ns: float = 0.0,
    *,
    held: frozenset[int] = frozenset(),
    strobe: bool = True,
    units: Mapping[str, int] | None = None,
) -> Schedule:
    """As-soon-as-possible chaining of ``dp``'s live ops into cycles: an op joins the cycle of its inputs where
    its arrival fits the budget at every corner (``delay`` and ``budget_ns`` are one corner without nets). The
    ops ``held`` (by index) are registers that hold for the whole schedule, like the inputs: read in any cycle,
    at arrival 0 (a serial loop body's shift registers and index table). ``strobe``: the datapath is a block's,
    loaded by its ``valid`` strobe (not a loop body's), whose path to its enables the schedule models.

    ``units`` (``{"mult": n}``) is a budget of shared units: list scheduling in op order binds every hard
    product (not a product by a power of two) to one of ``n`` multipliers, at most one product per unit and
    cycle. The unit's operand registers load from a multiplexer in the cycle before the product's, so its
    arguments must be in registers by then; a unit's result changes from cycle to cycle, so whatever a later
    cycle reads of it comes from a register (in multicycle mode: it is valid in the product's cycle only)."""
    corners = tuple(delay) if isinstance(delay, (list, tuple)) else (Corner(delay, budget_ns),)
    if not corners:
        raise ValueError("A schedule needs at least one timing corner.")
    if all(k.multicycle and k.cycle_ns > 0 for k in corners) and not any(is_ram(o) for o in dp.live()):
        found = _multicycle(dp, corners, (units or {}).get("mult", 0))
        if found is not None:
            return replace(found, strobes=_strobes(dp, found.loops, corners) if strobe else ())
    live = dp.live()
    fo = fanout(dp, live)
    uses: dict[int, int] = {}
    for o in live:
        for a in _timed_args(o):
            uses[a.index] = uses.get(a.index, 0) + 1
    cycle: dict[int, int] = {}
    arrival: list[dict[int, float]] = [{} for _ in corners]
    ds = [{o.index: _arg_delays(o, k.delay) for o in live} for k in corners]
    launch = [_launch(live, fo, k) for k in corners]
    loops: dict[Loop, LoopTiming] = {}
    mults = (units or {}).get("mult", 0)
    shared: dict[int, tuple[str, int]] = {}
    busy: dict[int, int] = {}  # cycle -> products on the shared multipliers in it

    def reach(o: Op, c: int) -> list[float]:
        """When ``o``'s result is ready at each corner if it is computed in cycle ``c``: its latest argument
        (one of an earlier cycle is in its register at the start), the net from it, the op's logic. Bits of a
        value are its wires: they add no net, their reader does."""
        return [_reach(o, c, cycle, arrival[k], launch[k], ds[k][o.index]) for k in range(len(corners))]

    def put(o: Op, c: int, t: list[float] | None = None) -> None:
        cycle[o.index] = c
        for k, tk in enumerate(reach(o, c) if t is None else t):
            arrival[k][o.index] = tk

    def over(t: list[float]) -> float:
        """How far the worst corner is over its budget (negative: all fit)."""
        return max(tk - k.budget_ns for tk, k in zip(t, corners, strict=True))

    def fits(t: list[float]) -> bool:
        return over(t) <= 1e-9

    for o in live:
        if o.kind in SOURCES or o.index in held:
            cycle[o.index] = 0
            for k in range(len(corners)):
                arrival[k][o.index] = 0.0
            continue
        timed = [a for a in _timed_args(o) if a.kind != "const"]
        c = max((cycle[a.index] for a in timed), default=0)
        if o.kind == "loop":
            lp = o.attrs["loop"]
            if lp not in loops:
                if not fits(reach(o, c)) and any(
                    arr[a.index] > 0 for arr in arrival for a in timed if cycle[a.index] == c
                ):
                    c += 1  # the carried values and the load multiplexer do not fit one cycle: register them
                # A shift register's output, and what the copy cycle computes from the index, are registers that
                # hold for the whole iteration, like the carried registers and the index: the body reads them in
                # any of its cycles, from the register (``ops.loop``).
                shifts = {id(v) for ops in lp.shifted.values() for v in ops}
                held = {v.index for ops in lp.shifted.values() for v in ops}
                if shifts:
                    shifts |= {id(v) for v in _index_cone(lp)}
                    held |= {v.index for v in lp.indexed}
                body_corners = [
                    replace(k, delay=lambda v, s=shifts, d=k.delay: 0.0 if id(v) in s else d(v), multicycle=False)
                    for k in corners
                ]
                body = schedule(lp.body, body_corners, held=frozenset(held), strobe=False)
                k = max(1, body.latency)
                if not _loads_in_time(lp, body, o, corners, k):
                    k += 1  # the results and the carried registers' load multiplexer: a register in between
                loops[lp] = LoopTiming(c, k, body, lp.n, bool(shifts), _control(lp, corners))
            put(o, loops[lp].done, [0.0] * len(corners))
            continue
        if mults and o.kind == "mul" and not is_shift_product(o):
            # The operand registers load in cycle c - 1 from registers; the first cycle with a free unit.
            c = max(1, *(in_register(a, cycle, held) + 1 for a in timed))
            while busy.get(c, 0) >= mults:
                c += 1
            shared[o.index] = ("mult", busy.get(c, 0))
            busy[c] = busy.get(c, 0) + 1
            put(o, c)
            continue
        if is_ram(o):  # a block RAM's synchronous read: the address in one cycle, the word in the next
            put(o, c + 1, [0.0] * len(corners))
            continue
        t = reach(o, c)
        late = any(arrival[k][a.index] > 0 for a in timed if cycle[a.index] == c for k in range(len(corners)))
        if not fits(t) and late and max(max(d[o.index], default=0.0) for d in ds) > 0:
            # It does not fit behind its inputs: register them and start the next cycle; an adder-subtractor
            # moves whole (its sum and difference with it, when nothing else uses them). Only where that
            # shortens the path: an op that exceeds the budget on its own stays behind its inputs.
            moved = [a for a in o.args[1:] if uses.get(a.index) == 1 and cycle[a.index] == c] if is_addsub(o) else []
            saved = [(a, cycle[a.index], [arr[a.index] for arr in arrival]) for a in moved]
            for a in moved:
                put(a, c + 1)
            t2 = reach(o, c + 1)
            if over(t2) < over(t) - 1e-9:
                c, t = c + 1, t2
            else:
                for a, ca, ta in saved:
                    put(a, ca, ta)
        put(o, c, t)
    timed_outputs = [o for o in dp.outputs.values() if o.kind != "const"]
    latency = max((cycle[o.index] + 1 for o in timed_outputs), default=0)
    starts = {o.index: loops[o.attrs["loop"]].start for o in live if o.kind == "loop"}
    starts |= {i: cycle[i] - 1 for i in shared}
    _wiring_to_readers(dp, live, cycle, latency, lambda o: put(o, cycle[o.index]), starts)
    update = {s.name: cycle[s.next.index] for s in dp.states.values() if s.next is not None}
    tight = min(range(len(corners)), key=lambda k: corners[k].budget_ns)
    return Schedule(
        cycle,
        arrival[tight],
        latency,
        update,
        {o.index: o.index for o in live},
        corners[tight].budget_ns,
        tuple(arrival),
        tuple(k.name for k in corners),
        tuple(k.budget_ns for k in corners),
        loops,
        **_clock(corners),
        strobes=_strobes(dp, loops, corners) if strobe else (),
        shared=shared,
    )


def in_register(a: Op, cycle: Mapping[int, int], held: frozenset[int] = frozenset()) -> int:
    """The first cycle in which ``a``'s value can be read from a register: 0 for a source (and a ``held``
    op), the cycle after its own for a computed value; bits of a value (an ``ideal`` op: of its first
    argument) are that value's wires, in its register as soon as it is."""
    if a.kind in SOURCES or a.index in held:
        return 0
    if a.is_wiring:
        args = a.args[: 2 if a.kind == "compare" else 1]
        return max((in_register(x, cycle, held) for x in args if x.kind != "const"), default=0)
    return cycle[a.index] + 1


def arrivals(dp: Datapath, cycle: dict[int, int], corner: Corner, sched: Schedule | None = None) -> dict[int, float]:
    """The arrival of every live op in its cycle under ``corner``, for a given placement ``cycle`` (to check a
    schedule against a corner it was not made for, or against each of its own). For a multicycle ``sched``:
    its held registers and loops too; the arrival of an op is then its absolute arrival less the start of its
    cycle (``cycle · corner.cycle_ns``), or, behind a serial loop's registers, the arrival from them."""
    live = dp.live()
    fo = fanout(dp, live)
    launch = _launch(live, fo, corner)
    if sched is not None and sched.multicycle:
        return _multicycle_arrivals(live, cycle, sched, corner, launch)
    arr: dict[int, float] = {}
    for o in live:
        arr[o.index] = (
            0.0
            if o.kind in SOURCES or o.kind == "loop"
            else _reach(o, cycle[o.index], cycle, arr, launch, _arg_delays(o, corner.delay))
        )
    return arr


def _wiring_to_readers(
    dp: Datapath,
    live: list[Op],
    cycle: dict[int, int],
    latency: int,
    place: Callable[[Op], None],
    starts: dict[int, int],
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
                cycle[o.index] = first[o.index]
                place(o)
                moved = True


# ---------------------------------------------------------------------------------------------------------
# Multicycle mode
# ---------------------------------------------------------------------------------------------------------

_NEVER = 1 << 30  # a value whose sources never change within the sample
_PASSES = 12


def _multicycle(dp: Datapath, corners: tuple[Corner, ...], mults: int = 0) -> Schedule | None:
    """The schedule of multicycle mode: absolute time instead of per-cycle registers (None: it did not settle).

    Every register a block has is loaded once per sample and then holds, so a value computed from held sources
    (the block's inputs, held registers, a state register before its update) stays valid, and a path from a
    held register loaded at the end of cycle a to one loaded at the end of cycle b may take b - a periods (the
    timing estimate and the UCF time it so). An op's result is therefore given an absolute arrival from the
    block's start, ``t = max(arguments' arrivals + net) + logic`` (an argument in a held register arrives when
    its cycle ends, ``(a + 1) · P`` with ``P = fill · period``), and it belongs to the first cycle c in which it
    has settled at every corner: ``t <= c · P + budget``. A later cycle reads it combinationally. Registers
    remain only where that is not sound or not timed so:

    - a value read after the update of a state it depends on (its held copy is loaded before: the state's
      old value in cycle 0, or the value itself);
    - a serial loop's carried registers change every cycle and have no load cycle: a path into a loop's load
      and a path from its results to the next register must each fit one cycle (``fresh``), else the values
      at the boundary are registered, as in the pipelined schedule;
    - a state's next value is the state register; outputs are registers.

    The update cycles of the states decide the first point; they are found by repeating the pass until the
    cycles it assumed are the ones it found.
    """
    assumed: dict[str, int] = {}
    for _ in range(_PASSES):
        found = _multicycle_pass(dp, corners, assumed, mults)
        if found.update == assumed:
            return found
        assumed = found.update
    return None


def _multicycle_pass(dp: Datapath, corners: tuple[Corner, ...], update: dict[str, int], mults: int = 0) -> Schedule:
    live = dp.live()
    fo = fanout(dp, live)
    n = range(len(corners))
    ds = [{o.index: _arg_delays(o, k.delay) for o in live} for k in corners]
    launch = [_launch(live, fo, k) for k in corners]
    period = [k.cycle_ns for k in corners]
    budget = [k.budget_ns for k in corners]
    cycle: dict[int, int] = {}
    t_abs: list[dict[int, float]] = [{} for _ in n]  # from the block's start
    fresh: list[dict[int, float]] = [{} for _ in n]  # from a serial loop's registers (-inf: none)
    span: list[dict[int, float]] = [{} for _ in n]  # from the nearest registers
    valid: dict[int, int] = {}  # the last cycle in whose end the value is still this sample's
    held: set[int] = set()
    loops: dict[Loop, LoopTiming] = {}
    shared: dict[int, tuple[str, int]] = {}
    busy: dict[int, int] = {}
    by_index = {o.index: o for o in live}
    deps: dict[int, frozenset[str]] = {}  # the states whose old value the op's result depends on
    last: dict[str, int] = {}  # the last cycle in whose end a value depending on a state's old value is used

    def used(a: Op, c: int) -> None:
        for name in deps[a.index]:
            last[name] = max(last.get(name, 0), c)

    def hold(a: Op) -> None:
        if a.kind in ("input", "const"):
            return  # inputs hold for the whole sample, constants are wires
        held.add(a.index)
        if a.is_wiring and a.kind not in SOURCES:  # bits of another value: from that value's register
            for x in a.args[: 2 if a.kind == "compare" else 1]:
                if x.kind != "const":
                    hold(x)

    def comb(a: Op, c: int) -> bool:
        return a.index not in held or c <= cycle[a.index]

    def evaluate(o: Op, c: int) -> tuple[list[float], list[float], list[float]]:
        bits = is_bits(o)
        args = [(a, i) for i, a in enumerate(_timed_args(o)) if a.kind != "const"]
        ts, fs, ss = [], [], []
        for k in n:
            d = ds[k][o.index]
            t = f = s = -math.inf
            for a, i in args:
                lk = 0.0 if bits else launch[k][a.index]
                if comb(a, c):
                    t = max(t, t_abs[k][a.index] + lk + d[i])
                    f = max(f, fresh[k][a.index] + lk + d[i])
                    s = max(s, span[k][a.index] + lk + d[i])
                else:  # its held register, loaded at the end of its cycle
                    t = max(t, (cycle[a.index] + 1) * period[k] + lk + d[i])
                    s = max(s, lk + d[i])
            if not args:
                t = s = max(d, default=0.0)
            ts.append(t)
            fs.append(f)
            ss.append(s)
        return ts, fs, ss

    def settle(t: list[float], c: int) -> int:
        for k in n:
            if t[k] > c * period[k] + budget[k] + 1e-9:
                c = max(c, math.ceil((t[k] - budget[k] - 1e-9) / period[k]))
        return c

    def put(o: Op, c: int, ts: list[float], fs: list[float], ss: list[float]) -> None:
        cycle[o.index] = c
        for k in n:
            t_abs[k][o.index], fresh[k][o.index], span[k][o.index] = ts[k], fs[k], ss[k]
        args = [a for a in _timed_args(o) if a.kind != "const" and comb(a, c)]
        valid[o.index] = min((valid[a.index] for a in args), default=_NEVER)
        deps[o.index] = frozenset().union(*(deps[a.index] for a in args))
        for a in args:
            used(a, c)

    for o in live:
        if o.kind in SOURCES:
            zero = [0.0 for _ in n]
            put(o, 0, zero, [-math.inf for _ in n], zero)
            if o.kind == "state":
                valid[o.index] = update.get(o.attrs["state"], _NEVER)
                deps[o.index] = frozenset({o.attrs["state"]})
            continue
        timed = [a for a in _timed_args(o) if a.kind != "const"]
        lo = max((cycle[a.index] for a in timed), default=0)
        if o.kind == "loop":
            lp = o.attrs["loop"]
            if lp not in loops:
                c = lo
                changed = True
                while changed:  # into the load: one cycle from the nearest register, and still this sample's
                    changed = False
                    for a in timed:
                        if not comb(a, c):
                            continue
                        i = _timed_args(o).index(a)
                        long = any(
                            span[k][a.index] + launch[k][a.index] + ds[k][o.index][i] > budget[k] + 1e-9 for k in n
                        )
                        if long or valid[a.index] < c:
                            hold(a)
                            c = max(c, cycle[a.index] + 1)
                            changed = True
                shifts = {id(v) for ops in lp.shifted.values() for v in ops}
                if shifts:
                    shifts |= {id(v) for v in _index_cone(lp)}
                body_corners = [
                    replace(k, delay=lambda v, s=shifts, d=k.delay: 0.0 if id(v) in s else d(v), multicycle=False)
                    for k in corners
                ]
                body = schedule(lp.body, body_corners, strobe=False)
                loops[lp] = LoopTiming(c, max(1, body.latency), body, lp.n, bool(shifts), _control(lp, corners))
                for a in timed:
                    if comb(a, c):
                        used(a, c)  # the load takes them at the end of the start cycle
                for a in timed:
                    if comb(a, c):
                        used(a, c)  # the load takes them at the end of the start cycle
            done = loops[lp].done
            put(o, done, [done * p for p in period], [0.0 for _ in n], [0.0 for _ in n])
            valid[o.index] = _NEVER  # the carried registers hold from the loop's end to the next sample's load
            deps[o.index] = frozenset()
            continue
        if mults and o.kind == "mul" and not is_shift_product(o):
            # A shared multiplier (see ``schedule``): its arguments held, loaded into the operand registers
            # (which have no load cycle: one period from the held registers) in the cycle before, a free unit.
            for a in timed:
                hold(a)
            c = max(1, *(in_register(a, cycle) + 1 for a in timed))
            while busy.get(c, 0) >= mults:
                c += 1
            shared[o.index] = ("mult", busy.get(c, 0))
            busy[c] = busy.get(c, 0) + 1
            d = [max(ds[k][o.index], default=0.0) for k in n]
            put(o, c, [c * period[k] + d[k] for k in n], [-math.inf for _ in n], d)
            valid[o.index] = c  # the unit computes another product in the next cycle
            continue
        while True:
            c = lo
            while True:
                ts, fs, ss = evaluate(o, c)
                c2 = settle(ts, c)
                if c2 == c:
                    break
                c = c2
            if any(fs[k] > budget[k] + 1e-9 for k in n):
                # A path from a serial loop's registers that does not fit one cycle: register its fresh inputs.
                late = [a for a in timed if comb(a, c) and any(fresh[k][a.index] > -math.inf for k in n)]
                if late:
                    for a in late:
                        hold(a)
                    lo = max(lo, *(cycle[a.index] + 1 for a in late))
                    continue
            stale = [a for a in timed if comb(a, c) and valid[a.index] < c]
            if stale:
                # An argument that depends on a state updated before this cycle: its held copy.
                for a in stale:
                    hold(a)
                lo = max(lo, *(cycle[a.index] + 1 for a in stale))
                continue
            break
        put(o, c, ts, fs, ss)
    timed_outputs = [o for o in dp.outputs.values() if o.kind != "const"]
    latency = max((cycle[o.index] + 1 for o in timed_outputs), default=0)
    for o in timed_outputs:
        if valid[o.index] < latency - 1:
            hold(o)
        if o.index not in held:
            used(o, latency - 1)
    nexts = {s.name: s.next for s in dp.states.values() if s.next is not None}
    for name, nxt in nexts.items():
        load = max(cycle[nxt.index], update.get(name, 0))
        if comb(nxt, load):
            used(nxt, load)
    # A state register loads as late as its old value is used (no held copy of it), while its next value is
    # still this sample's; the next pass checks the reads against these cycles.
    new_update = {name: max(cycle[nxt.index], min(last.get(name, 0), valid[nxt.index])) for name, nxt in nexts.items()}
    # Arrivals within the op's cycle (a path from a loop's registers: from them), as the pipelined schedule's.
    arrivals = tuple(
        {
            i: (fresh[k][i] if fresh[k][i] > -math.inf else t_abs[k][i] - cycle[i] * period[k])
            if by_index[i].kind not in SOURCES and by_index[i].kind != "loop"
            else 0.0
            for i in cycle
        }
        for k in n
    )
    tight = min(n, key=lambda k: budget[k])
    return Schedule(
        cycle,
        arrivals[tight],
        latency,
        new_update,
        {o.index: o.index for o in live},
        budget[tight],
        arrivals,
        tuple(k.name for k in corners),
        tuple(budget),
        loops,
        multicycle=True,
        held=frozenset(held),
        **_clock(corners),
        shared=shared,
    )


def _multicycle_arrivals(
    live: list[Op], cycle: dict[int, int], sched: Schedule, corner: Corner, launch: dict[int, float]
) -> dict[int, float]:
    """:func:`arrivals` of a multicycle schedule, recomputed from its placement, held set and loops."""
    period = corner.cycle_ns
    t: dict[int, float] = {}
    f: dict[int, float] = {}
    out: dict[int, float] = {}
    for o in live:
        i = o.index
        if o.kind in SOURCES:
            t[i], f[i], out[i] = 0.0, -math.inf, 0.0
            continue
        if o.kind == "loop":
            t[i], f[i], out[i] = sched.loops[o.attrs["loop"]].done * period, 0.0, 0.0
            continue
        bits = is_bits(o)
        d = _arg_delays(o, corner.delay)
        ti = fi = -math.inf
        timed = [(a, dk) for a, dk in zip(_timed_args(o), d, strict=True) if a.kind != "const"]
        for a, dk in timed:
            lk = 0.0 if bits else launch[a.index]
            if a.index in sched.held and cycle[i] > cycle[a.index]:
                ti = max(ti, (cycle[a.index] + 1) * period + lk + dk)
            else:
                ti = max(ti, t[a.index] + lk + dk)
                fi = max(fi, f[a.index] + lk + dk)
        if not timed:
            ti = max(d, default=0.0)
        t[i], f[i] = ti, fi
        out[i] = fi if fi > -math.inf else ti - cycle[i] * period
    return out
