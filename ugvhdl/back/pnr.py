"""Place and route with nextpnr (the YoWASP WebAssembly builds on PyPI), its routed timing, and bitstreams.

The family says which tools to run and with which options (:meth:`Family.place_and_route`); this module
runs them (:func:`run_tool`, through :mod:`ugvhdl.back._yowasp`, which warms each tool once under a file
lock and runs a tool killed by a signal once more) and turns nextpnr's ``--report`` JSON into the ``timing``
object of report.json: the same shape as the estimate's, with ``source: "nextpnr"``, the routed Fmax of the
clock, and the worst paths with their start and end registers named as the design names them, as far as the
names survive packing (the cells nextpnr reports are the netlist's, so a flip-flop cell maps back to its register).
"""

from __future__ import annotations

import json
import re
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import _yowasp
from ._yowasp import Tool
from .synth import Netlist

__all__ = ["PlaceRouteError", "Tool", "routed_timing", "routed_utilization", "run_tool"]

_TIMEOUT_S = 3600
_ROUND = 4


class PlaceRouteError(RuntimeError):
    """nextpnr or a bitstream packer failed; the message says why (the design does not fit, …)."""


def run_tool(tool: Tool, argv: list[str], cwd: Path, *, log: str | None = None, timeout: float = _TIMEOUT_S) -> str:
    """Run ``tool`` with ``argv`` in ``cwd`` as a child process; returns its output (stdout + stderr).

    The first run of each tool in a process is warmed under a lock and a signal death is run once more
    (:mod:`ugvhdl.back._yowasp`). ``log`` names a log file the tool writes in ``cwd``: its last lines go into
    the error message. A failure raises :class:`PlaceRouteError` with the exit status or the signal's name.
    """
    try:
        proc = _yowasp.run(tool, argv, cwd, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise PlaceRouteError(f"{tool.name} did not finish within {timeout:g} s.") from exc
    except _yowasp.ToolFailure as exc:
        output = exc.proc.stdout + exc.proc.stderr
        text = (cwd / log).read_text() if log and (cwd / log).exists() else output
        errors = [line for line in text.splitlines() if line.startswith("ERROR")]
        tail = "\n".join(text.splitlines()[-15:])
        first = f" {errors[0]}" if errors else ""
        raise PlaceRouteError(f"{exc}.{first}\nLast lines of its log:\n{tail}") from None
    return proc.stdout + proc.stderr


_FIT = re.compile(r"^Info:\s+(\w+):\s+(\d+)/\s*(\d+)\s+(\d+)%", re.M)
# Run times in nextpnr's log: "... time 1.2s", the router's progress table (its last columns are seconds).
_VOLATILE = re.compile(r"(\btime\b|\d+(\.\d+)?\s*s\b|Checksum|Program finished|^Info:\s+\d+\s*\|.*\|\s*$)", re.I)


def nextpnr(tool: Tool, argv: list[str], workdir: Path, device: str) -> tuple[dict[str, Any], str]:
    """Run nextpnr with ``argv`` (plus its report and log files) in ``workdir``; returns the report and the
    log without its run-time lines. A design that does not fit says so, with the counts. A design that misses
    its clock is routed all the same (``--timing-allow-fail``): the build judges the routed Fmax itself and
    keeps the reports that say by how much."""
    args = [*argv, "--report", "nextpnr.json", "--log", "nextpnr.log", "--quiet", "--timing-allow-fail"]
    try:
        run_tool(tool, args, workdir, log="nextpnr.log")
    except PlaceRouteError:
        log = (workdir / "nextpnr.log").read_text() if (workdir / "nextpnr.log").exists() else ""
        over = [(k, int(u), int(a)) for k, u, a, _p in _FIT.findall(log) if int(u) > int(a)]
        if over:
            what = ", ".join(f"{u} {k} of {a} ({100 * u / a:.0f} %)" for k, u, a in over)
            raise PlaceRouteError(f"The board top does not fit the {device}: it needs {what}.") from None
        raise
    log = (workdir / "nextpnr.log").read_text()
    clean = "".join(line for line in log.splitlines(keepends=True) if not _VOLATILE.search(line))
    return load_report(workdir / "nextpnr.json"), clean


# ---------------------------------------------------------------------------------------------------------
# nextpnr's report
# ---------------------------------------------------------------------------------------------------------


def routed_utilization(report: dict[str, Any]) -> dict[str, dict[str, int]]:
    """nextpnr's utilisation (``{"ICESTORM_LC": {"used": …, "available": …}, …}``), sorted, zero rows left out."""
    util = report.get("utilization", {})
    return {
        k: {"used": int(v["used"]), "available": int(v["available"])}
        for k, v in sorted(util.items())
        if int(v.get("used", 0)) > 0
    }


_BIT = re.compile(r"^(.*)\[(\d+)\]$")


def _cell_register(netlist: Netlist, cell: str, family_is_register: Callable[[str], bool]) -> str | None:
    """The register name of a netlist flip-flop cell (by its Q bit), or None for other cells."""
    c = netlist.cells.get(cell)
    if c is None or not family_is_register(c.type):
        return None
    q = c.connections.get("Q", [])
    return netlist.bit_name(q[0]) if q else None


def _name_of(netlist: Netlist, cell: str, is_register: Callable[[str], bool], lut_to_ff: dict[str, str]) -> str:
    """The design's name for a path end: a flip-flop's register, the flip-flop packed with a LUT, or the
    cell's own name without yosys' escapes."""
    for candidate in (cell, lut_to_ff.get(cell)):
        if candidate is None:
            continue
        reg = _cell_register(netlist, candidate, is_register)
        if reg is not None:
            return reg
    return cell.lstrip("\\")


def _lut_to_ff(netlist: Netlist, is_register: Callable[[str], bool], data_pins: tuple[str, ...]) -> dict[str, str]:
    """LUT (or other driver) cell -> the flip-flop cell it feeds: nextpnr names a packed pair after either."""
    by_bit: dict[int, str] = {}
    for c in netlist.cells.values():
        for port, bits in c.connections.items():
            if c.port_directions.get(port) == "output":
                for b in bits:
                    if isinstance(b, int):
                        by_bit[b] = c.name
    found: dict[str, str] = {}
    for c in sorted(netlist.cells.values(), key=lambda x: x.name):
        if not is_register(c.type):
            continue
        for pin in data_pins:
            d = c.connections.get(pin, [])
            if d and isinstance(d[0], int) and d[0] in by_bit:
                found.setdefault(by_bit[d[0]], c.name)
    return found


def _split(label: str) -> tuple[str, int | None]:
    m = _BIT.match(label)
    return (m.group(1), int(m.group(2))) if m else (label, None)


def _path(netlist: Netlist, crit: dict, period: float, is_register, lut_ff: dict[str, str]) -> dict[str, Any]:
    steps = crit.get("path", [])
    delay = sum(float(s.get("delay", 0.0)) for s in steps)
    start = _name_of(netlist, _cell(steps[0].get("from", {})), is_register, lut_ff)
    end = _name_of(netlist, _cell(steps[-1].get("to", {})), is_register, lut_ff)
    routing = sum(float(s.get("delay", 0.0)) for s in steps if s.get("type") == "routing")
    s_name, s_bit = _split(start)
    e_name, e_bit = _split(end)
    return {
        "from_clock": crit.get("from", ""),
        "to_clock": crit.get("to", ""),
        "start": s_name,
        "start_bit": s_bit,
        "end": e_name,
        "end_bit": e_bit,
        "delay_ns": round(delay, _ROUND),
        "slack_ns": round(period - delay, _ROUND),
        "routing_ns": round(routing, _ROUND),
        "logic_ns": round(delay - routing, _ROUND),
        "levels": sum(1 for s in steps if s.get("type") == "logic"),
        "steps": [
            {
                "type": s.get("type", ""),
                "delay_ns": round(float(s.get("delay", 0.0)), _ROUND),
                "from": s.get("from", {}).get("cell", ""),
                "to": s.get("to", {}).get("cell", ""),
                **({"net": s["net"]} if "net" in s else {}),
            }
            for s in steps
        ],
    }


def _cell(end: dict) -> str:
    """The netlist cell of a path end; nextpnr-ice40 names packed logic cells ``<cell>_LC``/``<ff>_DFFLC``."""
    name = str(end.get("cell", ""))
    for suffix in ("_DFFLC", "_LC", "_DSP", "_RAM"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name.split("$CCU2_COMB")[0]


def routed_timing(
    report: dict[str, Any],
    netlist: Netlist,
    clock_period_ns: float,
    *,
    is_register: Callable[[str], bool],
    data_pins: tuple[str, ...],
    n_paths: int = 10,
    untimed_through_ns: float | None = None,
) -> dict[str, Any]:
    """The ``timing`` object of report.json from nextpnr's ``--report`` JSON.

    ``fmax_mhz`` is the lowest achieved frequency over the clocks nextpnr analysed. ``paths`` are its
    critical register-to-register paths (one per clock pair, as nextpnr reports them), worst first, each
    with the design names of its start and end, the routing and logic shares and every step; ``io_paths``
    those that start or end at a pin (not part of Fmax).

    nextpnr-ice40 does not time through a combinational SB_MAC16: it reports the paths into and out of the
    DSP against a constant clock (``$PACKER_GND_NET``). ``untimed_through_ns`` (the family's combinational
    DSP delay) joins them: the worst path into any such cell, the delay through it and the worst path out
    of one bound the true register-to-register path from above; Fmax takes that bound into account and a
    warning says so.
    """
    fmax = report.get("fmax", {})
    clocks = {
        name: {"achieved_mhz": round(float(v["achieved"]), 2), "constraint_mhz": round(float(v["constraint"]), 2)}
        for name, v in sorted(fmax.items())
    }
    lut_ff = _lut_to_ff(netlist, is_register, data_pins)
    reg, io, into_const, out_of_const = [], [], [], []
    for crit in report.get("critical_paths", []):
        if not crit.get("path"):
            continue
        path = _path(netlist, crit, clock_period_ns, is_register, lut_ff)
        src, dst = path["from_clock"], path["to_clock"]
        if "$PACKER_GND_NET" in dst:
            into_const.append((path, crit))
        elif "$PACKER_GND_NET" in src:
            out_of_const.append((path, crit))
        elif src.startswith("posedge") and dst.startswith("posedge"):
            reg.append(path)
        else:
            io.append(path)
    warnings: list[str] = []
    achieved = [c["achieved_mhz"] for c in clocks.values()]
    if into_const and out_of_const and untimed_through_ns is not None:
        a = max(into_const, key=lambda pc: pc[0]["delay_ns"])
        b = max(out_of_const, key=lambda pc: pc[0]["delay_ns"])
        pseudo = _pseudo(a[1], "setup") + _pseudo(b[1], "clk-to-q")
        bound = a[0]["delay_ns"] + untimed_through_ns + b[0]["delay_ns"] - pseudo
        joined = {
            **a[0],
            "from_clock": a[0]["from_clock"],
            "to_clock": b[0]["to_clock"],
            "end": b[0]["end"],
            "end_bit": b[0]["end_bit"],
            "delay_ns": round(bound, _ROUND),
            "slack_ns": round(clock_period_ns - bound, _ROUND),
            "routing_ns": round(a[0]["routing_ns"] + b[0]["routing_ns"], _ROUND),
            "logic_ns": round(bound - a[0]["routing_ns"] - b[0]["routing_ns"], _ROUND),
            "levels": a[0]["levels"] + b[0]["levels"] + 1,
            "steps": [
                *a[0]["steps"],
                {"type": "logic", "delay_ns": untimed_through_ns, "from": "DSP (untimed by nextpnr)", "to": ""},
                *b[0]["steps"],
            ],
            "joined_through_untimed_cell": True,
        }
        reg.append(joined)
        achieved.append(round(1000.0 / bound, 2))
        warnings.append(
            f"nextpnr does not time through combinational DSP cells; the worst path into one ({a[0]['delay_ns']:.3f} "
            f"ns), the DSP's own delay ({untimed_through_ns:.3f} ns, estimate table) and the worst path out of one "
            f"({b[0]['delay_ns']:.3f} ns) give an upper bound of {bound:.3f} ns, counted in Fmax."
        )
    reg.sort(key=lambda p: (-p["delay_ns"], p["start"], p["end"]))
    io.sort(key=lambda p: (-p["delay_ns"], p["start"], p["end"]))
    fmax_mhz = min(achieved, default=None)
    worst = reg[0]["delay_ns"] if reg else None
    if fmax_mhz is not None:
        worst = max(worst or 0.0, 1000.0 / fmax_mhz)
    return {
        "source": "nextpnr",
        "clock_period_ns": clock_period_ns,
        "fmax_mhz": fmax_mhz,
        "clocks": clocks,
        "worst_delay_ns": None if worst is None else round(worst, _ROUND),
        "worst_slack_ns": None if worst is None else round(clock_period_ns - worst, _ROUND),
        "meets_clock": worst is not None and clock_period_ns - worst >= 0,
        "paths": reg[:n_paths],
        "io_paths": io[:n_paths],
        "warnings": warnings,
    }


def _pseudo(crit: dict, kind: str) -> float:
    """The setup or clock-to-out that nextpnr puts at an untimed cell's pins (taken out when joining)."""
    return sum(float(s.get("delay", 0.0)) for s in crit.get("path", []) if s.get("type") == kind)


def load_report(path: Path) -> dict[str, Any]:
    """nextpnr's ``--report`` file."""
    return json.loads(path.read_text())
