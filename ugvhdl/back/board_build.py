"""The board build: the board top (controller core + UART link) on one of ``boards/``.

Xilinx boards: Amaranth's build plan of the board gives ``top.v``, ``top.ucf`` (pins and the board clock's
PERIOD), ``top.prj``, ``top.xst`` and ``build_top.sh``/``.bat`` (xst, ngdbuild, map, par, trce, bitgen); the
part cannot be placed and routed with open tools, so ``report.json`` holds the estimate.

Lattice boards (iCEBreaker, ULX3S): the top is synthesised, placed and routed with nextpnr and packed into
the bitstream (``top.bin``/``top.bit``) right here; ``report.json`` carries the routed timing
(``timing.source: "nextpnr"``) and nextpnr's utilisation beside the estimate of the same netlist
(``timing_estimate``, ``resources``), and ``program.sh`` the command that loads the board (not run).

Beside them go ``board.json`` (the board clock, the UART divisor, the sample divider, both frame layouts)
and ``README.txt`` with the tool and HIL steps.

The core clock of a board build is the board's oscillator, or, with ``clock_hz`` (``--clock-hz``), the
output of the board's PLL nearest that frequency (iCE40 ``SB_PLL40_PAD``, ECP5 ``EHXPLLL``; the
parameters as icepll/ecppll compute them, :mod:`ugvhdl.back.pll`). The design's own ``clock_hz`` is the
thesis part's clock and is not taken over: :func:`board_graph` builds the controller for the board's
family and speed grade at the core clock (gain widths, the schedule's operation delays and budget), and
the UART divisor and the sample-period divider count cycles of that clock; the notes say when it differs
from the design's. A routed build whose Fmax misses the core clock says so (``meets_clock`` false; the CLI
exits with 1).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from boards import BoardError, get_board

from ..ir import Graph, build_graph
from ..link.frame import FrameCodec
from ..rtl.board import DEFAULT_BAUD, FLAG_RESTART, STROBES, BoardTop, sample_cycles
from ..rtl.uart import baud_divisor
from ..spec.design import Design
from .build import TARGETS, block_of, owner_of, resource_lines, resource_summary, timing_json, timing_lines
from .constraints import multicycle_ucf, period_spec
from .devices import device
from .family import family
from .pll import Pll, pll_for
from .pnr import routed_timing, routed_utilization
from .synth import Netlist, resources, synthesize
from .timing import advise, analyze, histogram_text

__all__ = ["TOPS", "board_build", "board_clock", "board_graph", "board_platform", "board_target", "check_board"]

_TOP = "top"
#: The board tops: ``link`` (the core behind the serial link: HIL, or stand-alone with the timer strobe) and
#: ``autopilot`` (the core driving the truck's servo and ESC, :mod:`ugvhdl.rtl.autopilot.top`).
TOPS = ("link", "autopilot")


def _make_top(graph: Graph, board: str, platform, *, baud: float, strobe: str, pll: Pll | None, top: str):
    """The board top ``top`` of ``board`` (ValueError for one this board or design cannot have)."""
    if top == "autopilot":
        from ..rtl.autopilot.top import AutopilotTop

        return AutopilotTop.for_platform(graph, board, platform, pll=pll)
    if top != "link":
        raise ValueError(f"The board top must be one of {', '.join(TOPS)}, not {top!r}.")
    return BoardTop.for_platform(graph, platform, baud=baud, strobe=strobe, pll=pll)


def board_platform(board: str, pins: str | os.PathLike | None = None):
    """The platform instance of ``board``; ``pins`` is the pin file of a board that needs one, or of the
    autopilot top's pins on a board whose own pins are built in (xup_v2p)."""
    cls = get_board(board)
    if cls.needs_pin_file or (pins is not None and getattr(cls, "takes_autopilot_pins", False)):
        return cls(pins)
    if pins is not None:
        raise BoardError(
            f"The {board} board has its pins built in; a pin file is only for ugv_autopilot, and for the autopilot "
            "top's pins on xup_v2p."
        )
    return cls()


def board_target(platform) -> str:
    """The ``ugvhdl build`` target of the board's device and speed grade (``xc3s700an-4``, …)."""
    name = getattr(platform, "ugvhdl_target", None) or f"{platform.device}-{platform.speed}"
    if name not in TARGETS:
        raise BoardError(f"The board's device {name} has no timing model; known targets: {', '.join(TARGETS)}.")
    return name


def board_clock(platform, clock_hz: float | None = None) -> tuple[float, Pll | None]:
    """The clock the core gets on ``platform`` and the PLL that makes it (None: the oscillator itself).

    ``clock_hz`` None or the oscillator's frequency: the oscillator. Anything else: the PLL setting nearest
    ``clock_hz`` (``ValueError`` where the family's PLL cannot make it, or the board's family has none here);
    the core gets the achieved frequency, which may differ from ``clock_hz`` by the PLL's resolution.
    """
    osc = float(platform.default_clk_frequency)
    if clock_hz is None or float(clock_hz) == osc:
        return osc, None
    pll = pll_for(platform.yosys_family, osc, float(clock_hz))
    return pll.f_out_hz, pll


def board_graph(
    design: Design,
    mission: str | None,
    board: str,
    *,
    pins: str | os.PathLike | None = None,
    clock_hz: float | None = None,
    architecture: str | None = None,
) -> Graph:
    """The controller graph of ``design`` as a board build makes it: for the board's family and speed grade
    (gain widths, operation delays) and for the core clock of :func:`board_clock`. ``ugvhdl hil`` builds the
    same graph, so the host's bit-true model is the one the board runs."""
    platform = board_platform(board, pins)
    core_hz, _pll = board_clock(platform, clock_hz)
    target = TARGETS[board_target(platform)]
    return build_graph(
        design, mission, family=target.family, targets=(target.name,), clock_hz=core_hz, architecture=architecture
    )


def check_board(
    graph: Graph,
    board: str,
    *,
    pins: str | os.PathLike | None = None,
    baud: float = DEFAULT_BAUD,
    strobe: str = "frame",
    clock_hz: float | None = None,
    top: str = "link",
) -> str:
    """Check a board build's options before anything is built; returns the board's build target.

    :class:`boards.BoardError` (or ``DesignErrors`` of a pin file) for the board, ``ValueError`` for a baud
    rate, sample period or core clock that the board's clock cannot make, or an unknown strobe; for the
    ``autopilot`` top also a design without ``vehicle:`` or a board without its pins.
    """
    platform = board_platform(board, pins)
    clk, pll = board_clock(platform, clock_hz)
    if top == "autopilot":
        made = _make_top(graph, board, platform, baud=baud, strobe=strobe, pll=pll, top=top)
        made._MustUse__silence = made.core._MustUse__silence = True  # made to be checked, not built
        return board_target(platform)
    baud_divisor(clk, baud)
    sample_cycles(graph, clk, exact=pll is None)
    if strobe not in STROBES:
        raise ValueError(f"The sample strobe must be one of {', '.join(STROBES)}, not {strobe!r}.")
    return board_target(platform)


def _owner(graph: Graph, reg: str, attrs: Mapping[str, str] | None = None) -> tuple[str, int | None]:
    """Design block of a board-top register: its ``ugvhdl_block`` netlist attribute, else by name
    (``board.controller.heading_reg`` -> input heading, ``board.link.…`` -> serial link)."""
    name = reg.removeprefix("board.")
    if attrs and "ugvhdl_block" in attrs:
        return owner_of(graph, name, attrs)
    if name.startswith("controller."):
        return owner_of(graph, name.removeprefix("controller."))
    if name.startswith("link."):
        return "serial link", None
    return "board top", None


def _layout(codec: FrameCodec) -> list[dict[str, Any]]:
    return [
        {"name": f.name, "width": f.width, "signed": f.signed, "offset": codec.offsets[f.name], "bytes": f.nbytes}
        for f in codec.fields
    ]


def _facts(graph: Graph, board: str, platform, top: BoardTop) -> dict[str, Any]:
    d = graph.design
    core = top.core
    clk = core.clk_hz
    pll = top.pll
    latency = graph.cycles_to_done
    sensor, response = FrameCodec(core.rx_fields), FrameCodec(core.tx_fields)
    notes = []
    source = (
        f"the board's {clk / 1e6:g} MHz oscillator"
        if pll is None
        else f"the {pll.primitive} PLL: {clk / 1e6:.6g} MHz from the {pll.f_in_hz / 1e6:g} MHz oscillator "
        f"(asked for {pll.f_requested_hz / 1e6:g} MHz)"
    )
    if clk != d.clock_hz:
        notes.append(
            f"The core runs at {source}; the design says {d.clock_hz / 1e6:g} MHz. The controller's timing is in "
            f"clock cycles ({latency} from start to done: {latency / clk * 1e9:g} ns here instead of "
            f"{latency / d.clock_hz * 1e9:g} ns), and the UART divisor ({core.divisor} for {core.baud:g} baud) "
            f"and the sample-period divider ({core.sample_period_cycles} cycles for {d.sample_period:g} s) count "
            f"cycles of the core's clock."
        )
    if graph.clock_hz != clk:
        notes.append(
            f"The controller was scheduled for {graph.clock_hz / 1e6:g} MHz, not for the core's {clk / 1e6:.6g} MHz "
            "(build it with ugvhdl.back.board_build.board_graph)."
        )
    elif graph.family is not None:
        notes.append(
            f"The controller is built for {family(graph.family).title} at {clk / 1e6:.6g} MHz: gains of "
            f"{family(graph.family).mult_width} bits where the design leaves their format open, and a schedule "
            "made with that family's operation delays for that clock."
        )
    actual_period = core.sample_period_cycles / clk
    if abs(actual_period - d.sample_period) > 1e-12 * d.sample_period:
        notes.append(
            f"{d.sample_period:g} s is not a whole number of cycles at {clk / 1e6:.6g} MHz: the sample timer counts "
            f"{core.sample_period_cycles} cycles, {actual_period:.9g} s "
            f"({(actual_period / d.sample_period - 1) * 1e6:+.3g} ppm)."
        )
    actual = clk / core.divisor
    leds = {str(i): f"waypoint index bit {i}" for i in range(core.n_leds - 1)}
    if core.n_leds:
        leds[str(core.n_leds - 1)] = "link error (sticky; a sensor frame was dropped)"
    autopilot = getattr(core, "vehicle", None) is not None
    if autopilot:
        leds = core.led_meaning
        notes.append(
            f"The autopilot top (docs/boards.md, 'The autopilot top'): the receiver, encoder, servo and ESC on the "
            f"board's pins, a tick of {core.cycles_per_tick} cycles, the companion's link at {core.baud:g} baud; "
            "the response frame is the telemetry frame."
        )
    speed = getattr(platform, "speed", None)
    return {
        "board": board,
        "part": f"{platform.device}{platform.package}" + (f"-{speed}" if speed else ""),
        "target": board_target(platform),
        "family": platform.family,
        "yosys_family": platform.yosys_family,
        "board_clock_hz": float(platform.default_clk_frequency),
        "core_clock_hz": clk,
        "pll": None if pll is None else pll.to_json(),
        "design_clock_hz": d.clock_hz,
        "graph": {"family": graph.family, "targets": list(graph.targets), "clock_hz": graph.clock_hz},
        "latency_cycles": latency,
        "baud": core.baud,
        "uart_divisor": core.divisor,
        "baud_actual": round(actual, 3),
        "baud_error_percent": round(100 * abs(actual - core.baud) / core.baud, 4),
        "strobe": core.strobe,
        "sample_period_s": d.sample_period,
        "sample_period_cycles": core.sample_period_cycles,
        "sample_period_actual_s": actual_period,
        "leds": leds,
        "top": "autopilot" if autopilot else "link",
        "clear_errors": "button 0" if _has(platform, "button") else None,
        "sensor_frame": {"fields": _layout(sensor), "body_bytes": sensor.body_len, "flags_restart": FLAG_RESTART},
        "response_frame": {"fields": _layout(response), "body_bytes": response.body_len},
        "notes": notes,
    }


def _has(platform, name: str) -> bool:
    return any(n == name for (n, _num) in platform.resources)


def _pll_text(facts: dict[str, Any]) -> str:
    pll = facts["pll"]
    if pll is None:
        return ""
    return f" -> {pll['primitive']} PLL -> core clock {facts['core_clock_hz'] / 1e6:.6g} MHz"


def _clock_option(facts: dict[str, Any]) -> str:
    """The ``--clock-hz`` a build (and the HIL host) needs to make the same core clock."""
    pll = facts["pll"]
    return "" if pll is None else f" --clock-hz {pll['requested_hz']:g}"


def _readme(graph: Graph, facts: dict[str, Any], pins: str | None) -> str:
    d = graph.design
    design = d.path if not Path(d.path).is_absolute() else Path(d.path).name  # no paths of this machine
    pin_opt = f" --pins {pins}" if pins else ""
    clock = _clock_option(facts)
    lines = [
        f"ugvhdl board build: design '{d.name}' (mission ROM '{graph.mission.name}') on {facts['board']}",
        f"part {facts['part']}, board clock {facts['board_clock_hz'] / 1e6:g} MHz{_pll_text(facts)}, "
        f"{facts['baud']:g} baud (divisor {facts['uart_divisor']}), sample strobe '{facts['strobe']}'",
        "",
        *facts["notes"],
        *([""] if facts["notes"] else []),
        "ISE (14.7, the last release with Virtex-II Pro and Spartan-3AN support), in this folder:",
        "  source /opt/Xilinx/14.7/ISE_DS/settings64.sh     (or set AMARANTH_ENV_ISE to that script)",
        "  sh build_top.sh        xst -> ngdbuild -> map -> par -> trce (top.twr: post-route timing) -> bitgen",
        "  then program top.bit with iMPACT over JTAG.",
        "",
        *(
            [
                "The autopilot top: wire the receiver, encoder, servo and ESC to the pins of the pin file, as",
                "docs/boards.md shows; the companion computer sends sensor frames and reads telemetry on the",
                "serial port.",
                "",
                f"(this build: ugvhdl build {design} --mission {graph.mission.name} --board {facts['board']}{pin_opt}"
                f"{clock} --top autopilot)",
            ]
            if facts["top"] == "autopilot"
            else [
                "Hardware in the loop, with the board on a serial port:",
                f"  ugvhdl hil {design} --mission {graph.mission.name} --board {facts['board']}{pin_opt}{clock} "
                f"--port /dev/ttyUSB0 --baud {facts['baud']:g}",
                "",
                f"(this build: ugvhdl build {design} --mission {graph.mission.name} --board {facts['board']}{pin_opt}"
                f"{clock} --baud {facts['baud']:g})",
            ]
        ),
    ]
    return "\n".join(lines) + "\n"


def _readme_open(graph: Graph, facts: dict[str, Any], platform, built: bool) -> str:
    d = graph.design
    design = d.path if not Path(d.path).is_absolute() else Path(d.path).name  # no paths of this machine
    fam = family(platform.yosys_family)
    clock = _clock_option(facts)
    pin_opt = ""
    lines = [
        f"ugvhdl board build: design '{d.name}' (mission ROM '{graph.mission.name}') on {facts['board']}",
        f"part {facts['part']}, board clock {facts['board_clock_hz'] / 1e6:g} MHz{_pll_text(facts)}, "
        f"{facts['baud']:g} baud (divisor {facts['uart_divisor']}), sample strobe '{facts['strobe']}'",
        "",
        *facts["notes"],
        *([""] if facts["notes"] else []),
        *(
            [
                f"Built here with the open tools: yosys {fam.synth_pass} -> {fam.pnr_tool} -> {platform.bitstream}",
                "(report.json: the routed timing and utilisation, and the estimate of the same netlist).",
                f"Program the board: sh program.sh      ({platform.program_command}; not run by ugvhdl)",
            ]
            if built
            else [f"Not built (--no-synth): without it, ugvhdl places and routes this top into {platform.bitstream}."]
        ),
        "Amaranth's own build script for the same top (yosys, nextpnr, packer on the PATH): sh build_top.sh",
        "",
        *(
            [
                "The autopilot top: wire the receiver, encoder, servo and ESC as docs/boards.md shows for this board;",
                "the companion computer sends sensor frames and reads telemetry on the serial port.",
                "",
                f"(this build: ugvhdl build {design} --mission {graph.mission.name} --board {facts['board']}{clock} "
                "--top autopilot)",
            ]
            if facts["top"] == "autopilot"
            else [
                "Hardware in the loop, with the board on a serial port:",
                f"  ugvhdl hil {design} --mission {graph.mission.name} --board {facts['board']}{pin_opt}{clock} "
                f"--port /dev/ttyUSB0 --baud {facts['baud']:g}",
                "",
                f"(this build: ugvhdl build {design} --mission {graph.mission.name} --board {facts['board']}{clock} "
                f"--baud {facts['baud']:g})",
            ]
        ),
    ]
    return "\n".join(lines) + "\n"


def _report_text(graph: Graph, facts: dict[str, Any], res: dict[str, Any], timing: dict[str, Any]) -> str:
    lines = [
        f"ugvhdl board report: design '{graph.design.name}' on {facts['board']} ({facts['target']})",
        "  the whole board top: controller core, UART link, strobe logic, I/O buffers",
        f"  board clock {facts['board_clock_hz'] / 1e6:g} MHz",
        "",
        "Resources (synth_xilinx of top.v; slices are an estimate)",
        *resource_lines(res),
        "",
        "Timing estimate (pre-place-and-route; trce in build_top.sh gives the real figures)",
        *timing_lines(timing, facts["core_clock_hz"]),
    ]
    return "\n".join(lines) + "\n"


def board_build(
    graph: Graph,
    out: Path,
    board: str,
    *,
    pins: str | os.PathLike | None = None,
    baud: float = DEFAULT_BAUD,
    strobe: str = "frame",
    synth: bool = True,
    n_paths: int = 10,
    progress: Callable[[str], None] | None = None,
    clock_hz: float | None = None,
    top: str = "link",
) -> dict[str, Any]:
    """Write the board project of ``board`` into the (new, empty) folder ``out``; returns its summary.

    ``clock_hz``: the core clock to ask the board's PLL for (:func:`board_clock`; default the oscillator);
    ``graph`` should come from :func:`board_graph` with the same options, else a note says what it was
    scheduled for. Raises :class:`boards.BoardError` for an unknown board or a bad pin file, ``ValueError``
    for a baud rate or core clock the board cannot make (see :func:`ugvhdl.rtl.uart.baud_divisor`) or an
    unknown strobe.
    """
    say = progress or (lambda _m: None)
    platform = board_platform(board, pins)
    _clk, pll = board_clock(platform, clock_hz)
    top = _make_top(graph, board, platform, baud=baud, strobe=strobe, pll=pll, top=top)
    facts = _facts(graph, board, platform, top)
    fam = family(platform.yosys_family)
    routed = fam.pnr_tool is not None
    say(f"board project for {board} (Amaranth build plan)")
    extra = {"debug_verilog": True} if routed else {}
    plan = platform.build(top, name=_TOP, do_build=False, emit_src=False, **extra)
    out.mkdir(parents=True, exist_ok=True)
    for name, content in sorted(plan.files.items()):
        data = content.encode() if isinstance(content, str) else content
        (out / name).write_bytes(data)
    os.chmod(out / f"build_{_TOP}.sh", 0o755)
    (out / "board.json").write_text(json.dumps(facts, indent=2, sort_keys=True) + "\n")
    if routed:
        (out / "README.txt").write_text(_readme_open(graph, facts, platform, synth))
    else:
        (out / "README.txt").write_text(_readme(graph, facts, None if pins is None else Path(pins).name))
    summary: dict[str, Any] = {
        "board": board,
        "folder": out.name,
        "files": sorted(plan.files),
        "routed": routed,
        **facts,
    }
    if not synth:
        return summary
    if routed:
        return _open_board(graph, out, platform, plan, facts, summary, n_paths, say)
    say(f"synthesising the board top for {facts['yosys_family']} (yosys synth_xilinx)")
    net = synthesize(plan.files[f"{_TOP}.v"], _TOP, platform.yosys_family)
    res = resources(net, device(platform.device))
    period = 1e9 / facts["core_clock_hz"]
    rep = analyze(net, platform.yosys_family, f"-{platform.speed}", period, n_paths, sample_interval=graph.min_interval)
    ucf = f"{_TOP}.ucf"
    if ucf in plan.files:
        # The estimate's multicycle paths as TIMESPECs, so that trce times them as the estimate does.
        extra_ucf = multicycle_ucf(net, rep, period_spec(plan.files[ucf]))
        if extra_ucf:
            (out / ucf).write_text(plan.files[ucf].rstrip("\n") + "\n" + extra_ucf)
    timing = timing_json(graph, rep, net, _owner)
    guidance = advise(rep.paths[0], block_of(graph, net, _owner), clock_period_ns=period) if rep.paths else None
    report = {
        "target": {**TARGETS[facts["target"]].to_json(), "board": board},
        "design": graph.design.name,
        "mission": graph.mission.name,
        "clock_mhz": facts["core_clock_hz"] / 1e6,
        "latency_cycles": facts["latency_cycles"],
        "resources": res,
        "timing": timing,
        "guidance": guidance.to_json() if guidance else None,
        "notes": facts["notes"],
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    text = _report_text(graph, facts, res, timing) + "\nHistogram of endpoint path delays\n" + histogram_text(rep)
    (out / "report.txt").write_text(text.rstrip() + "\n")
    (out / "synth.log").write_text(net.log)
    summary.update(
        luts=res["luts"],
        ffs=res["ffs"],
        mults=res["mults"],
        slices_est=res["slices_est"],
        fmax_mhz=timing["fmax_mhz"],
        worst_slack_ns=timing["worst_slack_ns"],
        meets_clock=timing["meets_clock"],
    )
    return summary


def _with_blocks(graph: Graph, timing: dict[str, Any], net: Netlist) -> dict[str, Any]:
    """The routed paths with the design block (and line) of their end and start, as the estimate's."""
    paths = []
    for p in timing["paths"]:
        block, line = _owner(graph, p["end"], net.owner_attributes(p["end"]))
        start_block, start_line = _owner(graph, p["start"], net.owner_attributes(p["start"]))
        paths.append({**p, "block": block, "line": line, "start_block": start_block, "start_line": start_line})
    return {**timing, "paths": paths}


def _open_board(graph, out: Path, platform, plan, facts, summary, n_paths: int, say) -> dict[str, Any]:
    """Synthesis, the estimate, nextpnr and the bitstream of a board with an open tool chain."""
    import tempfile

    fam = family(platform.yosys_family)
    target = TARGETS[facts["target"]]
    dev = device(target.device)
    period = 1e9 / facts["core_clock_hz"]
    constraints = next(n for n in sorted(plan.files) if n.endswith((".pcf", ".lpf")))
    with tempfile.TemporaryDirectory(prefix="ugvhdl-pnr-") as tmp:
        work = Path(tmp)
        say(f"synthesising the board top for {fam.name} (yosys {fam.synth_pass})")
        net = synthesize(plan.files[f"{_TOP}.debug.v"], _TOP, fam.name, workdir=work)
        res = resources(net, dev)
        rep = analyze(net, fam.name, target.speed, period, n_paths, sample_interval=graph.min_interval)
        estimate = {**timing_json(graph, rep, net, _owner), "source": "estimate"}
        (work / constraints).write_text(plan.files[constraints])
        say(f"placing and routing the board top ({fam.pnr_tool})")
        run = fam.place_and_route(work, dev, platform.package, constraints)
        (out / run.bitstream).write_bytes((work / run.bitstream).read_bytes())
    untimed = fam.pnr_untimed_through
    timing = routed_timing(
        run.report,
        net,
        period,
        is_register=fam.is_register,
        data_pins=fam.ff_data_pins,
        n_paths=n_paths,
        untimed_through_ns=None if untimed is None else rep.delay_model["params"][untimed]["value_ns"],
    )
    timing = _with_blocks(graph, timing, net)
    core_mhz = facts["core_clock_hz"] / 1e6
    for name, clock in timing["clocks"].items():
        if abs(clock["constraint_mhz"] - core_mhz) > 0.01:
            timing.setdefault("warnings", []).append(
                f"nextpnr constrained the clock {name} to {clock['constraint_mhz']:g} MHz, not to the core's "
                f"{core_mhz:.6g} MHz; Fmax and slack here are against the core clock."
            )
    routed_util = routed_utilization(run.report)
    guidance = advise(rep.paths[0], block_of(graph, net, _owner), clock_period_ns=period) if rep.paths else None
    program = platform.program_command
    (out / "program.sh").write_text(
        f"#!/bin/sh\n# Loads {run.bitstream} into the {facts['board']} board ({facts['part']}); ugvhdl never runs it.\n"
        f'cd "$(dirname "$0")" && exec {program}\n'
    )
    os.chmod(out / "program.sh", 0o755)
    report = {
        "target": {**target.to_json(), "board": facts["board"]},
        "design": graph.design.name,
        "mission": graph.mission.name,
        "clock_mhz": facts["core_clock_hz"] / 1e6,
        "latency_cycles": facts["latency_cycles"],
        "resources": res,
        "resources_routed": routed_util,
        "timing": timing,
        "timing_estimate": estimate,
        "estimate_error": _estimate_error(estimate, timing, res, routed_util, fam),
        "guidance": guidance.to_json() if guidance else None,
        "bitstream": run.bitstream,
        "program": program,
        "tools": list(run.tools),
        "notes": facts["notes"],
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    (out / "report.txt").write_text(_open_report_text(graph, facts, report, rep))
    (out / "synth.log").write_text(net.log)
    (out / "nextpnr.log").write_text(run.log)
    (out / "nextpnr.json").write_text(json.dumps(run.report, indent=1, sort_keys=True) + "\n")
    summary.update(
        **resource_summary(res),
        fmax_mhz=timing["fmax_mhz"],
        fmax_estimate_mhz=estimate["fmax_mhz"],
        worst_slack_ns=timing["worst_slack_ns"],
        meets_clock=timing["meets_clock"],
        bitstream=run.bitstream,
        program=program,
        routed_utilization=routed_util,
    )
    return summary


#: nextpnr's cell type that holds the family's packed logic unit (for the estimate's error).
_ROUTED_UNITS = {"ice40": ("lcs_est", "ICESTORM_LC"), "ecp5": ("luts", "TRELLIS_COMB")}


def _estimate_error(estimate: dict, timing: dict, res: dict, util: dict, fam) -> dict[str, Any]:
    """How far the estimate is from the routed result: Fmax and the packed logic units."""
    out: dict[str, Any] = {}
    if estimate["fmax_mhz"] and timing["fmax_mhz"]:
        out["fmax_estimate_mhz"] = estimate["fmax_mhz"]
        out["fmax_routed_mhz"] = timing["fmax_mhz"]
        out["fmax_error_percent"] = round(100 * (estimate["fmax_mhz"] / timing["fmax_mhz"] - 1), 2)
    key, cell = _ROUTED_UNITS.get(fam.name, (None, None))
    if key and cell in util:
        out[f"{key}_estimate"] = res[key]
        out[f"{key}_routed"] = util[cell]["used"]
        out[f"{key}_routed_cell"] = cell
        out[f"{key}_error_percent"] = round(100 * (res[key] / util[cell]["used"] - 1), 2)
    return out


def _open_report_text(graph: Graph, facts: dict[str, Any], report: dict[str, Any], rep) -> str:
    timing, est, err = report["timing"], report["timing_estimate"], report["estimate_error"]
    lines = [
        f"ugvhdl board report: design '{graph.design.name}' on {facts['board']} ({facts['target']})",
        "  the whole board top: controller core, UART link, strobe logic, I/O buffers",
        f"  board clock {facts['board_clock_hz'] / 1e6:g} MHz, core clock {facts['core_clock_hz'] / 1e6:.6g} MHz; "
        f"bitstream {report['bitstream']} "
        f"(program: {report['program']})",
        "",
        f"Routed utilisation ({', '.join(report['tools'])})",
        *(
            f"  {k:<14}{v['used']:>6} of {v['available']:<6} ({100 * v['used'] / v['available']:.1f} %)"
            for k, v in report["resources_routed"].items()
        ),
        "",
        "Routed timing (nextpnr)",
        *timing_lines(timing, facts["core_clock_hz"]),
        *(f"  warning: {w}" for w in timing.get("warnings", [])),
        "",
        f"Resources before place and route ({family(report['resources']['family']).synth_pass}; packing estimated)",
        *resource_lines(report["resources"]),
        "",
        "Timing estimate of the same netlist (pre-place-and-route; see docs/timing-model.md)",
        *timing_lines(est, facts["core_clock_hz"]),
        "",
        "Estimate against routed: " + ", ".join(f"{k} {v}" for k, v in sorted(err.items())),
        "",
        "Histogram of endpoint path delays (estimate)",
        histogram_text(rep),
    ]
    return "\n".join(lines).rstrip() + "\n"
