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
before it reads them (in registers for a shared unit), and no unit is used twice in one cycle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .graph import SOURCES
from .join import Joined, dump, join
from .schedule import Schedule, in_register, schedule

if TYPE_CHECKING:
    from ..ir import Graph

__all__ = ["DEFAULT_UNITS", "SharedPlan", "plan", "violations"]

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
    return SharedPlan(joined, s, units)


def violations(p: SharedPlan) -> list[str]:
    """What breaks the hardware's assumptions, one sentence each (empty: none): an op that reads an argument
    before the argument's cycle, an op on a shared unit whose arguments are not in registers in the cycle
    before its own, a later read of a unit's result without a register, and a unit that two ops use in one
    cycle."""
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
    for i, (kind, u) in s.shared.items():
        if u >= p.units.get(kind, 0):
            out.append(f"{dp.ops[i].name} is bound to {kind}{u}, beyond the budget of {p.units.get(kind, 0)}.")
    return out
