"""Static timing estimate of a mapped netlist, in the spirit of PyRTL's ``analysis.py``.

The netlist is walked as a DAG of net bits: every path starts at a register output (clock-to-out) or an
input port and ends at a register input (plus its setup time) or an output port. Each primitive adds the
delay of its pin-to-pin arc from the family's delay table (``devices.py``), the carry chain bit by bit
(``MUXCY`` CI->O per bit, ``XORCY`` at the end); each connection adds the net-delay model's estimate, or
nothing where the connection is a dedicated wire inside a slice or along the carry chain. The longest
arrival per endpoint gives the endpoint's path delay; the worst of them gives Fmax.

This is a pre-place-and-route estimate: no placement, no routing, no clock skew. Its purpose is the
thesis' section 5.4/6.5 loop: find the paths that would fail and what dominates them, before the ISE run.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from .devices import DelayTable, delay_table
from .family import CellTiming, Family
from .family import family as fam_of
from .synth import CYCLE_ATTR, Netlist, display_name

__all__ = [
    "Advice",
    "Step",
    "StepKind",
    "TimingPath",
    "TimingReport",
    "advise",
    "analyze",
    "histogram_png",
    "histogram_text",
]

_ROUND = 4
_HIGH_FANOUT = 16


# ---------------------------------------------------------------------------------------------------------
# Result types
# ---------------------------------------------------------------------------------------------------------


class StepKind(StrEnum):
    """What a step of a path is; a ``StrEnum``, so the JSON and the family models keep the plain words."""

    LAUNCH = "launch"  # a register's clock-to-out (or a memory's, a registered multiplier's)
    INPUT = "input"  # the path starts at an input port
    NET = "net"  # a connection between two cells
    LOGIC = "logic"  # a LUT or a wide multiplexer
    CARRY = "carry"  # one step along a carry chain
    MULT = "mult"  # a hard multiplier
    MEMORY = "memory"  # a block or distributed RAM/ROM read
    SETUP = "setup"  # the end register's setup time
    OUTPUT = "output"  # the path ends at an output port


@dataclass(frozen=True)
class Step:
    """One delay along a path: a clock-to-out, a net, a cell arc or a setup time."""

    kind: StepKind  # a plain word from a family's model is checked and converted
    delay_ns: float
    param: str
    cell: str | None = None
    cell_type: str | None = None
    arc: str | None = None
    net: str | None = None
    fanout: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", StepKind(self.kind))

    def to_json(self) -> dict:
        out: dict = {"kind": self.kind.value, "delay_ns": round(self.delay_ns, _ROUND), "param": self.param}
        for key in ("cell", "cell_type", "arc", "net", "fanout"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


@dataclass(frozen=True)
class TimingPath:
    """The worst path into one endpoint."""

    start: str
    start_bit: int | None
    end: str
    end_bit: int | None
    end_pin: str
    kind: str  # "reg->reg", "in->reg", "reg->out", "in->out"
    delay_ns: float
    slack_ns: float
    levels: int
    cells: list[str]
    steps: list[Step]
    #: Clock periods the path may take (a multicycle path between held registers, see :func:`analyze`): its
    #: slack is ``cycles`` times the clock period minus its delay.
    cycles: int = 1
    #: The sample cycles at whose end the start and end registers load (None: not a held register).
    start_cycle: Cycles = None
    end_cycle: Cycles = None

    @property
    def per_cycle_ns(self) -> float:
        """The delay per clock period of the path's budget: what limits the clock."""
        return self.delay_ns / self.cycles

    def to_json(self) -> dict:
        return {
            "start": self.start,
            "start_bit": self.start_bit,
            "end": self.end,
            "end_bit": self.end_bit,
            "end_pin": self.end_pin,
            "kind": self.kind,
            "delay_ns": round(self.delay_ns, _ROUND),
            "slack_ns": round(self.slack_ns, _ROUND),
            "cycles": self.cycles,
            "start_cycle": self.start_cycle,
            "end_cycle": self.end_cycle,
            "levels": self.levels,
            "cells": list(self.cells),
            "steps": [s.to_json() for s in self.steps],
        }


@dataclass
class TimingReport:
    """Result of :func:`analyze`. ``paths`` are the worst paths with distinct (start, end) names."""

    family: str
    speed: str
    clock_period_ns: float
    fmax_mhz: float | None
    worst_delay_ns: float | None
    worst_slack_ns: float | None
    paths: list[TimingPath]
    endpoint_delays_ns: list[float]
    failing_endpoints: int
    delay_model: dict
    warnings: list[str] = field(default_factory=list)
    #: Clock periods of each endpoint's critical path (same order as ``endpoint_delays_ns``, which holds the
    #: delay per period: the path's delay divided by this).
    endpoint_cycles: list[int] = field(default_factory=list)
    #: Clock periods of the worst path (``worst_delay_ns`` is its whole delay).
    worst_cycles: int = 1
    #: Minimum clock cycles between two samples' ``start`` that the multicycle paths assume; None: every path
    #: was timed in one clock period.
    sample_interval: int | None = None
    #: (start cycle, end cycle, periods) of every class of multicycle paths found (periods > 1): what the
    #: vendor tool's FROM:TO constraints must say (``constraints.multicycle_ucf``).
    multicycle_pairs: list[tuple[Cycles, Cycles, int]] = field(default_factory=list)

    @property
    def endpoints(self) -> int:
        return len(self.endpoint_delays_ns)

    def to_json(self) -> dict:
        def r(x: float | None) -> float | None:
            return None if x is None else round(x, _ROUND)

        return {
            "family": self.family,
            "speed": self.speed,
            "clock_period_ns": self.clock_period_ns,
            "fmax_mhz": None if self.fmax_mhz is None else round(self.fmax_mhz, 2),
            "worst_delay_ns": r(self.worst_delay_ns),
            "worst_slack_ns": r(self.worst_slack_ns),
            "worst_cycles": self.worst_cycles,
            "multicycle": self.sample_interval is not None,
            "sample_interval_cycles": self.sample_interval,
            "endpoints": self.endpoints,
            "failing_endpoints": self.failing_endpoints,
            "paths": [p.to_json() for p in self.paths],
            "endpoint_delays_ns": [round(d, _ROUND) for d in self.endpoint_delays_ns],
            "endpoint_cycles": list(self.endpoint_cycles),
            "multicycle_pairs": [list(p) for p in self.multicycle_pairs],
            "estimate": "pre-place-and-route (no placement, routing or clock skew); see docs/timing-model.md",
            "delay_model": self.delay_model,
            "warnings": list(self.warnings),
        }


#: The load cycles of a held register: one, several (a bound register, a tuple), or None (not held).
Cycles = int | tuple[int, ...] | None


def parse_cycles(text: str | None) -> Cycles:
    """A ``ugvhdl_cycle`` attribute's cycles: "3" is 3, "3,9" is (3, 9), None is None."""
    if text is None:
        return None
    cycles = tuple(int(x) for x in text.split(","))
    return cycles[0] if len(cycles) == 1 else cycles


def _pair_key(pair: tuple[Cycles, Cycles, int]) -> tuple:
    def one(c: Cycles) -> tuple[int, ...]:
        return (-1,) if c is None else c if isinstance(c, tuple) else (c,)

    return (one(pair[0]), one(pair[1]), pair[2])


# ---------------------------------------------------------------------------------------------------------
# The graph
# ---------------------------------------------------------------------------------------------------------

_Load = tuple[str, str, int]  # (cell name or "<port>", pin or port name, bit index)


class _Graph:
    def __init__(self, netlist: Netlist, table: DelayTable, fam: Family, sample_interval: int | None = None) -> None:
        self.netlist = netlist
        self.sample_interval = sample_interval
        self.table = table
        self.family = fam
        self.models: dict[str, CellTiming] = {}
        self.drivers: dict[int, tuple[str, str, int]] = {}
        self.loads: dict[int, list[_Load]] = {}
        self.warnings: list[str] = []
        unknown: dict[str, int] = {}
        for name, cell in netlist.cells.items():
            if cell.type.startswith("$"):
                continue
            model = fam.cell_timing(cell, table)
            self.models[name] = model
            if model.unknown:
                unknown[cell.type] = unknown.get(cell.type, 0) + 1
            for pin, bits in cell.connections.items():
                direction = cell.port_directions.get(pin, "input")
                for idx, bit in enumerate(bits):
                    if not isinstance(bit, int):
                        continue
                    if direction == "output":
                        self.drivers[bit] = (name, pin, idx)
                    elif pin not in fam.clock_pins:
                        self.loads.setdefault(bit, []).append((name, pin, idx))
        for pname, port in netlist.ports.items():
            for idx, bit in enumerate(port["bits"]):
                if not isinstance(bit, int):
                    continue
                if port["direction"] == "input":
                    self.drivers.setdefault(bit, ("<port>", pname, idx))
                else:
                    self.loads.setdefault(bit, []).append(("<port>", pname, idx))
        for typ in sorted(unknown):
            self.warnings.append(f"{unknown[typ]} cell(s) of unknown type {typ} timed as one LUT delay per arc.")
        self._packed = self._packed_ffs()
        self._fanout = {bit: sum(1 for ld in lds if not self._is_dedicated(bit, ld)) for bit, lds in self.loads.items()}
        #: Bit -> start class (a held register's load cycle, or None) -> (longest arrival, predecessor).
        self.arrival: dict[int, dict[int | None, tuple[float, tuple | None]]] = {}

    def _packed_ffs(self) -> set[tuple[int, str]]:
        """(bit, FF name): the one flip-flop per LUT/XORCY/MUXF output that sits in the same logic element."""
        packed: set[tuple[int, str]] = set()
        for bit, lds in self.loads.items():
            drv = self.drivers.get(bit)
            if drv is None or drv[0] == "<port>":
                continue
            if self.netlist.cells[drv[0]].type not in self.family.packable_into_ff:
                continue
            ffs = sorted(
                name
                for name, pin, _ in lds
                if name != "<port>"
                and pin in self.family.ff_data_pins
                and self.family.is_register(self.netlist.cells[name].type)
            )
            if ffs:
                packed.add((bit, ffs[0]))
        return packed

    def _is_dedicated(self, bit: int, load: _Load) -> bool:
        drv = self.drivers.get(bit)
        if drv is None or drv[0] == "<port>" or load[0] == "<port>":
            return False
        dcell, lcell = self.netlist.cells[drv[0]], self.netlist.cells[load[0]]
        if (bit, load[0]) in self._packed and load[1] in self.family.ff_data_pins:
            return True
        return self.family.dedicated(dcell, drv[1], lcell, load[1])

    def net_delay(self, bit: int, load: _Load) -> tuple[float, int, bool]:
        """(delay, routed fanout, dedicated) of the connection from ``bit``'s driver to ``load``."""
        fanout = max(1, self._fanout.get(bit, 1))
        if self._is_dedicated(bit, load):
            return 0.0, fanout, True
        t = self.table
        return t.ns("net_base") + t.ns("net_log2fo") * math.log2(fanout), fanout, False

    # -- arrival times -----------------------------------------------------------------------------------

    def cycle_of(self, q_bit: int) -> Cycles:
        """The sample cycle at whose end the held register driving ``q_bit`` loads (its ``ugvhdl_cycle``
        attribute), or None: not a held register, or the analysis is single-cycle. A register that loads in
        several cycles (values bound to one register, ``ops.share.bind``) gives them all, "3,9": (3, 9)."""
        if self.sample_interval is None:
            return None
        return parse_cycles(self.netlist.register_owners.get(q_bit, {}).get(CYCLE_ATTR))

    def periods(self, src: Cycles, end: Cycles) -> int:
        """Clock periods a path from a register loaded at the end of cycle ``src`` to one loaded at the end of
        cycle ``end`` may take: ``end - src``, or ``end - src + S`` where the end loads first in the sample (it
        takes the start's value of the previous sample; S is the minimum sample interval); 1 without both.
        A start that loads in several cycles counts from its last load before the end's; an end that loads
        in several takes the least of its loads."""
        if src is None or end is None or self.sample_interval is None:
            return 1
        srcs = src if isinstance(src, tuple) else (src,)

        def one(e: int) -> int:
            before = [s for s in srcs if s < e]
            return e - max(before) if before else e - max(srcs) + self.sample_interval

        return min(one(e) for e in (end if isinstance(end, tuple) else (end,)))

    def _start_arrival(self, bit: int) -> tuple[float, tuple | None] | None:
        drv = self.drivers.get(bit)
        if drv is None:
            return None
        name, pin, _idx = drv
        if name == "<port>":
            return 0.0, ("input", pin, bit)
        model = self.models.get(name)
        if model is None or model.constant:
            return None
        if pin in model.launches:
            ns, param, kind = model.launches[pin]
            return ns, ("launch", name, pin, param, kind, bit)
        return None

    def _comb_inputs(self, name: str, out_pin: str, out_idx: int) -> list[tuple[str, int, int, float, str, str]]:
        cell = self.netlist.cells[name]
        model = self.models[name]
        result = []
        for in_pin, o_pin, ns, param, kind in model.arcs:
            if o_pin != out_pin:
                continue
            for in_idx, bit in enumerate(cell.connections.get(in_pin, [])):
                if isinstance(bit, int):
                    result.append((in_pin, in_idx, bit, ns, param, kind))
        return result

    def compute(self) -> None:
        """Longest arrival of every driven bit per class of path start (iterative depth-first search; loops are
        broken and reported). The class is the load cycle of the launching held register (None for any other
        start): paths from different cycles have different budgets, so each keeps its own longest arrival."""
        state: dict[int, int] = {}
        loops = 0
        for root in sorted(self.drivers):
            if root in self.arrival:
                continue
            stack: list[tuple[int, bool]] = [(root, False)]
            while stack:
                bit, expanded = stack.pop()
                if bit in self.arrival:
                    continue
                start = self._start_arrival(bit)
                drv = self.drivers.get(bit)
                if start is not None or drv is None or drv[0] == "<port>" or drv[0] not in self.models:
                    if start is None:
                        self.arrival[bit] = {}
                    else:
                        cls = self.cycle_of(bit) if start[1] is not None and start[1][0] == "launch" else None
                        self.arrival[bit] = {cls: start}
                    state[bit] = 2
                    continue
                name, pin, idx = drv
                inputs = self._comb_inputs(name, pin, idx)
                if not expanded:
                    state[bit] = 1
                    stack.append((bit, True))
                    for _pin, _idx, in_bit, *_ in inputs:
                        if in_bit in self.arrival:
                            continue
                        if state.get(in_bit) == 1:
                            loops += 1
                            continue
                        stack.append((in_bit, False))
                    continue
                best: dict[int | None, tuple[float, tuple | None]] = {}
                for in_pin, in_idx, in_bit, ns, param, kind in inputs:
                    arrs = self.arrival.get(in_bit)
                    if not arrs:
                        continue
                    net_ns = self.net_delay(in_bit, (name, in_pin, in_idx))[0]
                    for cls, arr in arrs.items():
                        total = arr[0] + net_ns + ns
                        if cls not in best or total > best[cls][0]:
                            best[cls] = (total, ("arc", name, in_pin, in_idx, in_bit, ns, param, kind, pin))
                self.arrival[bit] = best
                state[bit] = 2
        if loops:
            self.warnings.append(f"{loops} combinational loop edge(s) broken; paths through them are not timed.")

    # -- endpoints ----------------------------------------------------------------------------------------

    def _end_cycle(self, name: str, pin: str) -> Cycles:
        """The load cycle of the held register whose input ``pin`` is (None for a memory or multiplier input).

        Every input pin of a held register counts, its clock enable too: synthesis folds data into the enable
        (``index <= near ? index + 1 : index`` becomes CE = valid & near), and the register changes only at the
        end of its cycle whatever the data does before; the strobe's own path into the enable starts at a
        register without a cycle, so it keeps one period (ISE's FROM:TO groups treat every pin so too)."""
        cell = self.netlist.cells[name]
        if not self.family.is_register(cell.type):
            return None
        q = cell.connections.get("Q", [])
        return self.cycle_of(q[0]) if q and isinstance(q[0], int) else None

    def endpoints(self) -> list[_End]:
        """Every timed path class into every endpoint pin: (delay, periods, endpoint name, pin, idx, data bit,
        setup, param, start class, end cycle)."""
        result: list[_End] = []
        for name in sorted(self.models):
            model = self.models[name]
            cell = self.netlist.cells[name]
            for pin, (setup, param) in sorted(model.captures.items()):
                end = self._end_cycle(name, pin)
                for idx, bit in enumerate(cell.connections.get(pin, [])):
                    if not isinstance(bit, int):
                        continue
                    arrs = self.arrival.get(bit)
                    if not arrs:
                        continue
                    net_ns, _, _ = self.net_delay(bit, (name, pin, idx))
                    for cls, arr in arrs.items():
                        k = self.periods(cls, end)
                        result.append(_End(arr[0] + net_ns + setup, k, name, pin, idx, bit, setup, param, cls, end))
        for pname in sorted(self.netlist.ports):
            port = self.netlist.ports[pname]
            if port["direction"] == "input":
                continue
            for idx, bit in enumerate(port["bits"]):
                if not isinstance(bit, int):
                    continue
                arrs = self.arrival.get(bit)
                if not arrs:
                    continue
                net_ns, _, _ = self.net_delay(bit, ("<port>", pname, idx))
                for cls, arr in arrs.items():
                    result.append(_End(arr[0] + net_ns, 1, "<port>", pname, idx, bit, 0.0, "output port", cls, None))
        return result

    # -- paths -------------------------------------------------------------------------------------------

    def trace(self, bit: int, load: _Load, cls: Cycles = None) -> tuple[list[Step], tuple | None]:
        """The steps from the path's start (of class ``cls``) to the net into ``load`` (in order), and the
        start record."""
        steps: list[Step] = []
        cur_bit, cur_load = bit, load
        while True:
            net_ns, fanout, dedicated = self.net_delay(cur_bit, cur_load)
            steps.append(
                Step(
                    kind=StepKind.NET,
                    delay_ns=net_ns,
                    param="dedicated" if dedicated else "net_base+net_log2fo*log2(fanout)",
                    net=self.netlist.bit_name(cur_bit),
                    fanout=fanout,
                )
            )
            _, pred = self.arrival[cur_bit][cls]
            if pred is None:
                return list(reversed(steps)), None
            if pred[0] == "arc":
                _, name, in_pin, in_idx, in_bit, ns, param, kind, out_pin = pred
                cell = self.netlist.cells[name]
                steps.append(Step(kind, ns, param, cell=name, cell_type=cell.type, arc=f"{in_pin}->{out_pin}"))
                cur_bit, cur_load = in_bit, (name, in_pin, in_idx)
                continue
            if pred[0] == "launch":
                _, name, pin, param, kind, _bit = pred
                cell = self.netlist.cells[name]
                ns = self.models[name].launches[pin][0]
                steps.append(Step(StepKind.LAUNCH, ns, param, cell=name, cell_type=cell.type, arc=f"->{pin}"))
                return list(reversed(steps)), pred
            # input port
            steps.append(Step(kind=StepKind.INPUT, delay_ns=0.0, param="input port", net=pred[1]))
            return list(reversed(steps)), pred


@dataclass(frozen=True)
class _End:
    """One class of paths into one endpoint pin bit: its delay and the clock periods it may take."""

    delay: float
    periods: int
    name: str
    pin: str
    idx: int
    bit: int
    setup: float
    param: str
    cls: Cycles
    end: Cycles

    @property
    def per_period(self) -> float:
        return self.delay / self.periods


_BIT_RE = re.compile(r"^(.*)\[(\d+)\]$")


def _split(label: str) -> tuple[str, int | None]:
    m = _BIT_RE.match(label)
    return (m.group(1), int(m.group(2))) if m else (label, None)


def _endpoint_label(g: _Graph, name: str, pin: str, idx: int) -> str:
    if name == "<port>":
        width = len(g.netlist.ports[pin]["bits"])
        return display_name(pin) if width == 1 else f"{display_name(pin)}[{idx}]"
    cell = g.netlist.cells[name]
    for out in g.family.label_pins:
        bits = cell.connections.get(out)
        if bits and isinstance(bits[0], int) and cell.port_directions.get(out) == "output":
            if out == "P" and pin in ("A", "B"):
                return g.netlist.bit_name(bits[min(idx, len(bits) - 1)])
            return g.netlist.bit_name(bits[0])
    return name


def _start_label(g: _Graph, start: tuple | None) -> tuple[str, str]:
    """(name of the launching register bit or input port bit, "reg"/"in")."""
    if start is None:
        return "?", "?"
    return g.netlist.bit_name(start[-1]), ("in" if start[0] == "input" else "reg")


def analyze(
    netlist: Netlist,
    family: str,
    speed: str | int,
    clock_period_ns: float,
    n_paths: int = 10,
    *,
    sample_interval: int | None = None,
) -> TimingReport:
    """Estimate the timing of ``netlist`` on ``family`` at ``speed`` against ``clock_period_ns``.

    Every endpoint (register data/enable/reset input, block RAM or multiplier register input, output
    port bit) gets the arrival of its worst path plus its setup time; ``fmax_mhz`` is 1000 / the worst of
    them and ``worst_slack_ns`` the clock period minus it. Input ports arrive at 0 ns and output ports need
    no setup (out of context: the neighbouring logic is not known). ``paths`` holds the ``n_paths`` worst
    paths with distinct (start, end) register names, each with its cells and step-by-step delays.

    Multicycle paths: with ``sample_interval`` (S, the fewest clock cycles between two ``start`` strobes) given
    and a family whose sign-off understands them (``Family.multicycle``), a path from a held register loaded at
    the end of sample cycle a (its ``ugvhdl_cycle`` attribute) into the data pin of one loaded at the end of
    cycle b may take k = b - a clock periods (b > a), or b - a + S (b <= a: the end takes the start's value
    of the previous sample); every other path (from or into a register without a cycle, an enable or reset
    pin, a port) takes one. Slack is k·T minus the delay; Fmax is the least k / delay over all paths.
    """
    if clock_period_ns <= 0:
        raise ValueError(f"The clock period must be positive, not {clock_period_ns} ns.")
    if n_paths < 0:
        raise ValueError(f"n_paths must not be negative, not {n_paths}.")
    if netlist.family != family:
        raise ValueError(f"The netlist was synthesised for {netlist.family}, not for {family}.")
    if sample_interval is not None and sample_interval < 1:
        raise ValueError(f"The sample interval must be at least one cycle, not {sample_interval}.")
    table = delay_table(family, speed)
    fam = fam_of(netlist.family)
    interval = sample_interval if fam.multicycle else None
    g = _Graph(netlist, table, fam, interval)
    g.compute()
    ends = g.endpoints()

    # One delay per endpoint (register bit, memory/multiplier cell bit, output port bit) for the histogram:
    # that of its critical class (the largest delay per period of budget).
    per_endpoint: dict[tuple[str, str], _End] = {}
    for e in ends:
        key = (e.name, _endpoint_label(g, e.name, e.pin, e.idx))
        old = per_endpoint.get(key)
        if old is None or e.per_period > old.per_period:
            per_endpoint[key] = e
    critical = sorted(per_endpoint.values(), key=lambda e: -e.per_period)
    endpoint_delays = [e.per_period for e in critical]

    worst = critical[0] if critical else None
    order = sorted(ends, key=lambda e: (-e.per_period, e.name, e.pin, e.idx))
    paths: list[TimingPath] = []
    seen: set[tuple[str, str]] = set()
    for e in order:
        if len(paths) >= n_paths:
            break
        steps, start = g.trace(e.bit, (e.name, e.pin, e.idx), e.cls)
        start_label, start_kind = _start_label(g, start)
        end_label = _endpoint_label(g, e.name, e.pin, e.idx)
        s_name, s_bit = _split(start_label)
        e_name, e_bit = _split(end_label)
        if (s_name, e_name) in seen:
            continue
        seen.add((s_name, e_name))
        if e.name == "<port>":
            steps.append(Step(kind=StepKind.OUTPUT, delay_ns=0.0, param="output port", net=end_label))
            end_kind = "out"
        else:
            cell = netlist.cells[e.name]
            steps.append(
                Step(kind=StepKind.SETUP, delay_ns=e.setup, param=e.param, cell=e.name, cell_type=cell.type, arc=e.pin)
            )
            end_kind = "reg"
        cells = [s.cell_type for s in steps if s.cell_type is not None]
        levels = sum(1 for s in steps if s.cell_type is not None and s.kind not in (StepKind.LAUNCH, StepKind.SETUP))
        paths.append(
            TimingPath(
                start=s_name,
                start_bit=s_bit,
                end=e_name,
                end_bit=e_bit,
                end_pin=e.pin if e.name != "<port>" else "",
                kind=f"{start_kind}->{end_kind}",
                delay_ns=e.delay,
                slack_ns=e.periods * clock_period_ns - e.delay,
                levels=levels,
                cells=cells,
                steps=steps,
                cycles=e.periods,
                start_cycle=e.cls,
                end_cycle=e.end,
            )
        )
    slack = min((e.periods * clock_period_ns - e.delay for e in ends), default=None)
    return TimingReport(
        family=table.family,
        speed=table.speed,
        clock_period_ns=float(clock_period_ns),
        fmax_mhz=(1000.0 / worst.per_period) if worst and worst.delay > 0 else None,
        worst_delay_ns=worst.delay if worst else None,
        worst_slack_ns=slack,
        paths=paths,
        endpoint_delays_ns=endpoint_delays,
        failing_endpoints=sum(1 for e in critical if e.delay > e.periods * clock_period_ns),
        delay_model=table.to_json(),
        warnings=list(g.warnings),
        endpoint_cycles=[e.periods for e in critical],
        worst_cycles=worst.periods if worst else 1,
        sample_interval=interval,
        multicycle_pairs=sorted({(e.cls, e.end, e.periods) for e in ends if e.periods > 1}, key=_pair_key),
    )


# ---------------------------------------------------------------------------------------------------------
# Histograms
# ---------------------------------------------------------------------------------------------------------


def _bin_width(span: float, max_bins: int = 20) -> float:
    if span <= 0:
        return 0.1
    for exp in range(-3, 4):
        for mant in (1.0, 2.0, 2.5, 5.0):
            width = mant * 10.0**exp
            if span / width <= max_bins:
                return width
    return span / max_bins


def _bins(delays: list[float], upper: float) -> tuple[float, list[int]]:
    width = _bin_width(upper)
    n = max(1, math.ceil(upper / width - 1e-9))
    counts = [0] * n
    for d in delays:
        i = min(n - 1, max(0, int(d / width)))
        counts[i] += 1
    return width, counts


def histogram_text(report: TimingReport, width: int = 50) -> str:
    """Histogram of all endpoint path delays as text (like figure 24 of the thesis: count per delay bin)."""
    delays = report.endpoint_delays_ns
    head = (
        f"Endpoint path delays: {report.family} {report.speed}, clock period {report.clock_period_ns:.3f} ns, "
        f"{len(delays)} endpoints (pre-place-and-route estimate)"
    )
    multi = sum(1 for k in report.endpoint_cycles if k > 1)
    if multi:
        head += (
            f"\n{multi} endpoint(s) end multicycle paths: their delay is counted per clock period of budget "
            "(delay / k for a path of k periods)"
        )
    if not delays:
        return head + "\n(no timed endpoints)\n"
    bw, counts = _bins(delays, max(delays))
    peak = max(counts)
    lines = [head, f"{'delay (ns)':>17} | {'count':>5} |"]
    for i, c in enumerate(counts):
        lo, hi = i * bw, (i + 1) * bw
        bar = "#" * (0 if c == 0 else max(1, round(width * c / peak)))
        flag = "  > clock period" if c and hi > report.clock_period_ns else ""
        lines.append(f"{lo:7.2f} - {hi:7.2f} | {c:5d} | {bar}{flag}")
    fmax = f"{report.fmax_mhz:.1f} MHz" if report.fmax_mhz else "n/a"
    over = f" over {report.worst_cycles} cycles" if report.worst_cycles > 1 else ""
    lines.append(
        f"worst {report.worst_delay_ns:.3f} ns{over} (Fmax {fmax}), slack {report.worst_slack_ns:.3f} ns, "
        f"{report.failing_endpoints} endpoint(s) fail {report.clock_period_ns:.3f} ns"
    )
    return "\n".join(lines) + "\n"


def histogram_png(report: TimingReport, path: str | Path) -> Path:
    """Write the endpoint-delay histogram as a PNG; returns the path (a Figure, no pyplot: no global backend)."""
    from matplotlib.figure import Figure

    out = Path(path)
    delays = report.endpoint_delays_ns
    fig = Figure(figsize=(7.0, 4.0), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    upper = max([*delays, report.clock_period_ns]) * 1.05 if delays else report.clock_period_ns
    if delays:
        bw, counts = _bins(delays, max(delays))
        lefts = [i * bw for i in range(len(counts))]
        colors = ["tab:red" if lo + bw > report.clock_period_ns else "tab:green" for lo in lefts]
        ax.bar(lefts, counts, width=bw, align="edge", color=colors, edgecolor="black", linewidth=0.5)
    ax.axvline(report.clock_period_ns, color="black", linestyle="--", linewidth=1.0)
    ax.text(report.clock_period_ns, ax.get_ylim()[1] * 0.95, " clock period", va="top", fontsize=8)
    ax.set_xlim(0, upper)
    ax.set_xlabel("path delay per clock period of budget (ns)" if report.sample_interval else "path delay (ns)")
    ax.set_ylabel("endpoints")
    fmax = f"{report.fmax_mhz:.1f} MHz" if report.fmax_mhz else "n/a"
    ax.set_title(f"Timing estimate {report.family} {report.speed}: Fmax {fmax}, {len(delays)} endpoints", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png", metadata={"Software": None})
    return out


# ---------------------------------------------------------------------------------------------------------
# Guidance
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Advice:
    """What dominates a path and what would shorten it."""

    start_block: str | None
    end_block: str | None
    dominant: str
    breakdown_ns: dict[str, float]
    carry_bits: int
    multipliers: int
    lut_levels: int
    summary: str
    suggestions: list[str]

    def to_json(self) -> dict:
        return {
            "start_block": self.start_block,
            "end_block": self.end_block,
            "dominant": self.dominant,
            "breakdown_ns": {k: round(v, _ROUND) for k, v in sorted(self.breakdown_ns.items())},
            "carry_bits": self.carry_bits,
            "multipliers": self.multipliers,
            "lut_levels": self.lut_levels,
            "summary": self.summary,
            "suggestions": list(self.suggestions),
        }


def _block_of(name: str, blocks: Mapping[str, str] | Callable[[str], str | None] | None) -> str | None:
    if blocks is None:
        return None
    if callable(blocks):
        return blocks(name)
    base = _split(name)[0]
    parts = base.split(".")
    for n in range(len(parts), 0, -1):
        key = ".".join(parts[:n])
        if key in blocks:
            return blocks[key]
    return None


def advise(
    path: TimingPath,
    blocks: Mapping[str, str] | Callable[[str], str | None] | None = None,
    *,
    clock_period_ns: float | None = None,
) -> Advice:
    """Say which operation dominates ``path`` and what would help, in terms of the design's blocks.

    ``blocks`` maps register names (or dotted prefixes such as ``speed_pi``) to design block names, or is a
    function doing that. The breakdown sorts every step of the path into ``carry`` (MUXCY/XORCY), ``mult``
    (MULT18X18*), ``logic`` (LUTs, wide muxes), ``memory``, ``routing`` (nets) and ``register`` (clock-to-out
    and setup); the largest share other than ``register`` is the dominant one.
    """
    period = clock_period_ns if clock_period_ns is not None else (path.delay_ns + path.slack_ns) / path.cycles
    budget = period * path.cycles
    cats = {"carry": 0.0, "mult": 0.0, "logic": 0.0, "memory": 0.0, "routing": 0.0, "register": 0.0}
    carry_bits = 0
    per_bit = 0.0
    mults = 0
    luts = 0
    worst_net: Step | None = None
    routed = 0
    for s in path.steps:
        if s.kind is StepKind.CARRY:
            cats["carry"] += s.delay_ns
            carry_bits += 1 if s.cell_type == "MUXCY" else 0
            if s.param == "Tbyp/2":
                per_bit = s.delay_ns
            if s.cell_type == "XORCY":
                carry_bits += 1  # the sum bit at the end of the chain
        elif s.kind is StepKind.MULT:
            cats["mult"] += s.delay_ns
            mults += 1
        elif s.kind is StepKind.LOGIC:
            cats["logic"] += s.delay_ns
            luts += 1
        elif s.kind is StepKind.MEMORY:
            cats["memory"] += s.delay_ns
        elif s.kind is StepKind.NET:
            cats["routing"] += s.delay_ns
            routed += 1 if s.delay_ns > 0 else 0
            if worst_net is None or s.delay_ns > worst_net.delay_ns:
                worst_net = s
        elif s.kind in (StepKind.LAUNCH, StepKind.SETUP):
            cats["register"] += s.delay_ns
    ranked = sorted((v, k) for k, v in cats.items() if k != "register")
    dominant = ranked[-1][1] if ranked and ranked[-1][0] > 0 else "register"
    start_block = _block_of(path.start, blocks)
    end_block = _block_of(path.end, blocks)
    where = end_block or start_block or path.end
    total = path.delay_ns
    excess = total - budget
    share = 100.0 * cats[dominant] / total if total > 0 else 0.0
    over = f" over {path.cycles} cycles" if path.cycles > 1 else ""
    status = (
        f"fails {budget:.3f} ns by {excess:.3f} ns"
        if excess > 0
        else f"meets {budget:.3f} ns with {-excess:.3f} ns slack"
    )
    summary = (
        f"Path {path.start} -> {path.end} ({total:.3f} ns{over}, {path.levels} levels) {status}; "
        f"{dominant} dominates with {cats[dominant]:.3f} ns ({share:.0f}%)."
    )
    tips: list[str] = []
    if dominant == "carry":
        tip = (
            f"The {carry_bits}-bit carry chain in {where} takes {cats['carry']:.3f} ns; "
            f"each carry bit costs {per_bit:.3f} ns."
        )
        if excess > 0 and per_bit > 0:
            need = math.ceil(excess / per_bit)
            if need < carry_bits:
                tip += f" About {need} fewer bits in this word length would meet the clock."
            else:
                tip += " Shortening the word alone cannot meet the clock."
        tips.append(tip)
        tips.append(
            f"Reduce the word length of {where} (thesis 6.5: shrink until timing is met), or split the addition "
            "with a pipeline register (two halves, registered carry)."
        )
    elif dominant == "mult":
        tips.append(f"{mults} multiplier stage(s) in {where} take {cats['mult']:.3f} ns.")
        tips.append("Register the product (a pipeline register after the multiplier, or MULT18X18S/PREG).")
        tips.append(
            "Keep operands at or below 18 bits so that one MULT18X18 suffices (wider operands need several "
            "multipliers and an adder tree), or multiply sequentially over several cycles; for trigonometric "
            "functions use a sequential CORDIC."
        )
    elif dominant == "logic":
        tips.append(f"{luts} LUT level(s) in {where} take {cats['logic']:.3f} ns.")
        tips.append(
            "Insert a pipeline register halfway through this logic, or simplify it (fewer comparator bits, "
            "fewer mux inputs); a function approximated by logic may be cheaper as a block-RAM table or a "
            "sequential CORDIC."
        )
    elif dominant == "memory":
        tips.append(f"Memory access in {where} takes {cats['memory']:.3f} ns; register the memory output.")
    elif dominant == "routing":
        net = worst_net.net if worst_net else "?"
        fo = worst_net.fanout if worst_net else 0
        steps = list(path.steps)
        at = next((i for i, st in enumerate(steps) if st is worst_net), 0)
        driver = steps[at - 1] if at > 0 else None
        if fo >= _HIGH_FANOUT and driver is not None and driver.kind is StepKind.LAUNCH:
            tips.append(
                f"Net delays take {cats['routing']:.3f} ns; the slowest is {net} (fanout {fo}). Replicate the "
                "register driving it to cut the fan-out (thesis 5.4), or add a pipeline register after it."
            )
        elif fo >= _HIGH_FANOUT:
            kind = driver.cell_type if driver is not None and driver.cell_type else "logic"
            tips.append(
                f"Net delays take {cats['routing']:.3f} ns; the slowest is {net}, computed by a {kind} and "
                f"driving {fo} loads (for example a comparison selecting a wide multiplexer). Register it (one "
                "pipeline stage), or duplicate the logic computing it so that each copy drives fewer loads."
            )
        else:
            ops = [k for k in ("carry", "logic", "mult", "memory") if cats[k] > 0]
            tips.append(
                f"Net delays take {cats['routing']:.3f} ns over {routed} routed connection(s) (the slowest {net}, "
                f"fanout {fo}): the path chains several operations ({', '.join(ops) or 'none'}) without a "
                f"register between them. A pipeline register between two of them in {where} splits the path."
            )
        tips.append("Net delays are pre-route assumptions of this estimate (docs/timing-model.md).")
    else:
        tips.append("The path is register overhead (clock-to-out and setup) only; the design cannot shorten it.")
    if excess > 0:
        tips.append(
            "The controller is idle between samples, so an added pipeline register only lengthens the "
            "reported latency (cycles to 'done'), not the sample period."
        )
    return Advice(
        start_block=start_block,
        end_block=end_block,
        dominant=dominant,
        breakdown_ns=cats,
        carry_bits=carry_bits,
        multipliers=mults,
        lut_levels=luts,
        summary=summary,
        suggestions=tips,
    )
