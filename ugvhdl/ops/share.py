"""``architecture: shared``: the joined controller (``ops.join``) scheduled under a unit budget, bound to units.

The whole controller is one datapath, and its products are list-scheduled onto a budget of hard multipliers
(:func:`~ugvhdl.ops.schedule.schedule`'s ``units``): one product per unit and cycle, the unit's operand
registers loaded from a multiplexer in the cycle before, so the unit's area barely grows with the number of
products. Every other op keeps its own logic, and each serial CORDIC its own loop. The schedule is the
block's kind at the build's corners (multicycle on the Xilinx families: a value read later is read
combinationally from held sources, but a unit's result and what is computed from it is valid in the unit's
cycle only, so a later reader takes its held register). The latency is the schedule's: it does not depend
on the data.

:func:`violations` checks what the hardware relies on, for the tests: every op's arguments are computed
before it reads them (in registers for a shared unit), no unit is used twice in one cycle, and no two values
bound to one held register (:func:`bind`: a unit's results, by lifetime) are live in it at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .graph import SOURCES, Op
from .join import Joined, dump, join
from .schedule import Schedule, in_register, schedule

if TYPE_CHECKING:
    from ..ir import Graph

__all__ = ["DEFAULT_UNITS", "SharedPlan", "bind", "lifetimes", "plan", "violations"]

#: The unit budget of ``architecture: shared``: one hard multiplier (MULT18X18, SB_MAC16, MULT18X18D).
DEFAULT_UNITS = {"mult": 1}


@dataclass
class SharedPlan:
    """The joined datapath, its schedule under the budget, and the latency the controller top counts."""

    joined: Joined
    schedule: Schedule
    units: dict[str, int]

    @property
    def latency(self) -> int:
        """Cycles from the input registers to the output registers (the schedule's, which :func:`plan` makes
        cover every state's update too)."""
        return self.schedule.latency

    def result_registers(self) -> dict[str, int]:
        """The unit results read in a later cycle and the held registers they take (:func:`bind`)."""
        s = self.schedule
        results = [i for i in s.shared if i in lifetimes(self)]
        return {"results": len(results), "registers": len({s.registers.get(i, i) for i in results})}

    def dump(self) -> str:
        """The joined graph with each op's cycle and, on a shared unit, its unit (``@12 mult0``)."""
        s = self.schedule
        units = {i: f"{k}{u}" for i, (k, u) in s.shared.items()}
        head = f"# shared: units {self.units}, latency {self.latency} cycles\n"
        return head + dump(self.joined.dp, s.cycle, units)


def plan(graph: Graph, units: dict[str, int] | None = None) -> SharedPlan:
    """Join ``graph`` and schedule it under ``units`` at the corners of its targets and clock."""
    from ..back.family import family
    from ..back.targets import corners

    units = dict(DEFAULT_UNITS if units is None else units)
    period = 1e9 / graph.clock_hz
    ks = [family(fam).op_delays(speed).corner(period, family(fam).multicycle) for fam, speed in corners(graph.targets)]
    joined = join(graph)
    s = schedule(joined.dp, ks, units=units)
    # The outputs load when every state holds its next value, so ``done`` means both (as for the blocks).
    s.latency = max(s.latency, s.update_delay - 1, 1)
    p = SharedPlan(joined, s, units)
    s.registers = bind(p)
    return p


def lifetimes(p: SharedPlan) -> dict[int, tuple[int, int]]:
    """Each held register's lifetime in the sample, by its op: (the cycle at whose end it loads, the last cycle
    in which anything reads it). A read through logic counts in the cycle of the register that logic feeds: in
    multicycle mode a value read later is its sources' logic, so they must hold until then. The reads are those
    of ``ops.emit`` (``_Emitter.at``), in the same cases."""
    s, dp = p.schedule, p.joined.dp
    cyc = s.cycle
    next_of = {st.next.index: st.name for st in dp.states.values() if st.next is not None}
    now: dict[int, frozenset[int]] = {}  # op -> the held registers its value in its own cycle reads

    def at(a: Op, c: int) -> frozenset[int]:
        if a.kind in ("const", "input"):
            return frozenset()
        if c == cyc[a.index] or (a.kind == "state" and c <= s.update.get(a.attrs["state"], c)):
            return now[a.index]
        if not s.registered(a):
            return now[a.index]
        if a.is_wiring:
            return frozenset().union(*(at(x, c) for x in a.args[: 2 if a.kind == "compare" else 1]))
        if a.index in next_of and c > s.update[next_of[a.index]]:
            return frozenset()  # the state register itself
        return frozenset({a.index})

    live = dp.live()
    for o in live:
        if o.kind in SOURCES or o.kind == "loop" or o.index in s.shared:
            now[o.index] = frozenset()  # a register of its own kind (state, loop, unit), not a held one
        else:
            now[o.index] = frozenset().union(*(at(a, cyc[o.index]) for a in o.args[: 1 if o.kind == "ideal" else None]))
    # Every register load, with the registers it reads: unit operands, loop starts, states, outputs.
    loads: list[tuple[frozenset[int], int]] = []
    for i in s.shared:
        loads += [(at(a, cyc[i] - 1), cyc[i] - 1) for a in dp.ops[i].args]
    for o in live:
        if o.kind == "loop":
            start = s.loops[o.attrs["loop"]].start
            loads += [(at(a, start), start) for a in o.args]
    for st in dp.states.values():
        if st.next is not None:
            loads.append((at(st.next, s.update[st.name]), s.update[st.name]))
    loads += [(at(o, s.latency - 1), s.latency - 1) for o in dp.outputs.values() if o.kind != "const"]
    end: dict[int, int] = {}
    todo = list(loads)
    while todo:
        regs, c = todo.pop()
        for h in regs:
            if h not in end:
                todo.append((now[h], cyc[h]))  # its own load
            end[h] = max(end.get(h, c), c)
    return {h: (cyc[h], e) for h, e in end.items()}


def bind(p: SharedPlan) -> dict[int, int]:
    """The unit results' held registers bound by lifetime (left edge, per unit): a result whose register loads
    no earlier than another's last read takes that register, as wide as its widest value. The results of one
    unit load from the same product bits, so sharing costs no data multiplexer, only the OR of the load
    strobes. Returns op -> the op that owns the register, for registers of two values or more."""
    s = p.schedule
    life = lifetimes(p)
    out: dict[int, int] = {}
    for key in sorted(set(s.shared.values())):
        free: list[tuple[int, int]] = []  # per register: (its last read so far, its owner)
        groups: dict[int, list[int]] = {}
        for i in sorted((i for i, k in s.shared.items() if k == key and i in life), key=lambda i: (life[i], i)):
            start, last = life[i]
            n = next((n for n, (e, _) in enumerate(free) if e <= start), None)
            if n is None:
                free.append((last, i))
                groups[i] = [i]
            else:
                free[n] = (last, free[n][1])
                groups[free[n][1]].append(i)
        out |= {i: owner for owner, ops in groups.items() if len(ops) > 1 for i in ops}
    return out


def violations(p: SharedPlan) -> list[str]:
    """What breaks the hardware's assumptions, one sentence each (empty: none): an op that reads an argument
    before the argument's cycle, an op on a shared unit whose arguments are not in registers in the cycle
    before its own, a later read of a unit's result without a register, a unit that two ops use in one cycle,
    and a value loaded into a shared register (``Schedule.registers``) while another is still read from it."""
    s, dp = p.schedule, p.joined.dp
    out: list[str] = []
    live = dp.live()

    for o in live:
        if o.kind in SOURCES:
            continue
        read = s.read_cycle(o)
        for a in o.args[:1] if o.kind == "ideal" else o.args:
            if a.kind == "const":
                continue
            if s.cycle[a.index] > read:
                out.append(f"{o.name} reads {a.name} in cycle {read}, before its cycle {s.cycle[a.index]}.")
            if o.index in s.shared and in_register(a, s.cycle) > read:
                out.append(f"{o.name} loads {a.name} into its unit in cycle {read}, before it is in a register.")
    # A unit's result (and what is computed from it without a register) is valid in the unit's cycle only.
    volatile: set[int] = set()
    for o in live:
        if o.index in s.shared or any(
            a.index in volatile and not (s.registered(a) and s.cycle[o.index] > s.cycle[a.index]) for a in o.args
        ):
            volatile.add(o.index)
    for o in live:
        for a in o.args:
            if a.index in volatile and s.read_cycle(o) > s.cycle[a.index] and not s.registered(a):
                out.append(f"{o.name} reads {a.name} in cycle {s.read_cycle(o)} without its register.")
    used: dict[tuple[str, int, int], str] = {}
    for i, (kind, u) in s.shared.items():
        key = (kind, u, s.cycle[i])
        if key in used:
            out.append(f"{kind}{u} is used twice in cycle {s.cycle[i]}, by {used[key]} and {dp.ops[i].name}.")
        used[key] = dp.ops[i].name
    life = lifetimes(p)
    bound: dict[int, list[int]] = {}
    for i, owner in s.registers.items():
        bound.setdefault(owner, []).append(i)
    for ops in bound.values():
        ops.sort(key=lambda i: (life.get(i, (s.cycle[i], s.cycle[i])), i))
        for n, a in enumerate(ops):
            for b in ops[n + 1 :]:
                (_, last), (load, _) = life.get(a, (s.cycle[a],) * 2), life.get(b, (s.cycle[b],) * 2)
                if load < last:
                    out.append(
                        f"{dp.ops[b].name} is loaded into the register of {dp.ops[a].name} in cycle {load}, "
                        f"while {dp.ops[a].name} is still read in cycle {last}."
                    )
    for i, (kind, u) in s.shared.items():
        if u >= p.units.get(kind, 0):
            out.append(f"{dp.ops[i].name} is bound to {kind}{u}, beyond the budget of {p.units.get(kind, 0)}.")
    return out
