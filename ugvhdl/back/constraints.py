"""Multicycle constraints for ISE: the held registers grouped by load cycle, one FROM:TO TIMESPEC per pair.

The timing estimate (``timing.analyze``) gives a path from a held register loaded at the end of sample cycle
a to one loaded at the end of cycle b ``k`` clock periods; ISE's ``trce`` must be told the same, or it times
every such path in one period and reports failures the design does not have. Each held register bit of the
synthesised board top (its ``ugvhdl_cycle`` attribute, :data:`~ugvhdl.back.synth.CYCLE_ATTR`) gets a TNM on
its flip-flop instance, ``UGV_C<a>``, and every (a, b) pair with paths gets
``TIMESPEC "TS_UGV_<a>_<b>" = FROM "UGV_C<a>" TO "UGV_C<b>" <clock TS> * k;``. A group holds only registers
of one cycle, so a constraint relaxes no path that the estimate times in fewer periods; a register that loads
in several (values bound to one register) has a group of its own set of cycles, ``UGV_C3x9``; registers
without a cycle (strobes, loop registers, the UART) stay under the clock's PERIOD.

Instance names are XST's for the flattened hierarchy: ``core.speed_ctl.acc[3]`` becomes
``core/speed_ctl/acc_3`` (the hierarchy separator ``/``, a bus bit as ``_<i>``): an assumption, as no ISE run
checks it here.
"""

from __future__ import annotations

import re

from .synth import CYCLE_ATTR, Netlist
from .timing import Cycles, TimingReport, parse_cycles

__all__ = ["multicycle_ucf", "period_spec", "xst_instance"]

_BIT = re.compile(r"^(.*)\[(\d+)\]$")
_PERIOD = re.compile(r'TIMESPEC\s+"?([A-Za-z0-9_]+)"?\s*=\s*PERIOD', re.IGNORECASE)


def xst_instance(register: str) -> str:
    """The XST instance name of a register bit named as the yosys netlist names it."""
    m = _BIT.match(register)
    base, bit = (m.group(1), m.group(2)) if m else (register, None)
    path = base.replace(".", "/")
    return path if bit is None else f"{path}_{bit}"


def period_spec(ucf: str) -> str:
    """The name of the first PERIOD TIMESPEC of a UCF (the board clock's), which the multicycle specs scale."""
    m = _PERIOD.search(ucf)
    if m is None:
        raise ValueError("The UCF has no PERIOD TIMESPEC for the multicycle constraints to refer to.")
    return m.group(1)


def _group(cycles: Cycles) -> str:
    """The group name's cycles: "3", or "3x9" for a register loaded in cycles 3 and 9."""
    return "x".join(str(c) for c in (cycles if isinstance(cycles, tuple) else (cycles,)))


def multicycle_ucf(netlist: Netlist, report: TimingReport, clock_spec: str) -> str:
    """The UCF lines of the multicycle constraints of ``netlist`` as ``report`` (its estimate) found them; empty
    where the report has no multicycle paths."""
    if not report.multicycle_pairs:
        return ""
    used = {a for a, _b, _k in report.multicycle_pairs} | {b for _a, b, _k in report.multicycle_pairs}
    groups: dict[str, list[str]] = {}
    for bit, owner in netlist.register_owners.items():
        cycles = parse_cycles(owner.get(CYCLE_ATTR))
        if cycles is None or cycles not in used or bit not in netlist.register_names:
            continue
        groups.setdefault(_group(cycles), []).append(xst_instance(netlist.register_names[bit]))
    lines = [
        "# ugvhdl: multicycle paths between held registers (loaded once per sample, then holding), grouped by",
        f"# the sample cycle at whose end they load; {report.sample_interval} cycles at least between two starts.",
    ]
    for key in sorted(groups, key=lambda g: tuple(int(x) for x in g.split("x"))):
        lines += [f'INST "{name}" TNM = "UGV_C{key}";' for name in sorted(groups[key])]
    for a, b, k in report.multicycle_pairs:
        ga, gb = _group(a), _group(b)
        if ga in groups and gb in groups:
            lines.append(f'TIMESPEC "TS_UGV_{ga}_{gb}" = FROM "UGV_C{ga}" TO "UGV_C{gb}" {clock_spec} * {k};')
    return "\n".join(lines) + "\n"
