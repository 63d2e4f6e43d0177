"""``ugvhdl build``: the Verilog of the core, the resolved design, and per target a resource and timing report.

Targets name a device and speed grade. Synthesis runs once per family (the mapped netlist does not depend on
the speed grade); the timing estimate runs per speed grade. Every timing path is mapped back to the design
block that owns its registers and that block's line in the design file (from the registers' ``ugvhdl_block``
netlist attributes; by name only for the controller's own registers, which have none), and a failing path
comes with guidance. Everything written is deterministic (no dates, no paths of this machine).
"""

from __future__ import annotations

import json
import os
import textwrap
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from ..ir import Graph
from . import design_space as ds
from .devices import device
from .family import family
from .synth import Netlist, resources, synthesize
from .targets import DEFAULT_TARGETS, TARGETS, Target
from .timing import TimingReport, advise, analyze, histogram_png, histogram_text
from .verilog import controller_verilog

__all__ = [
    "DEFAULT_TARGETS",
    "TARGETS",
    "Owner",
    "Target",
    "block_of",
    "build",
    "estimate",
    "owner_of",
    "resource_lines",
    "resource_summary",
    "timing_json",
    "timing_lines",
]


#: Maps a register (its name and its netlist owner attributes) to its design block and line.
Owner = Callable[[Graph, str, Mapping[str, str]], tuple[str, int | None]]


def owner_of(graph: Graph, name: str, attrs: Mapping[str, str] | None = None) -> tuple[str, int | None]:
    """The design block (or gateway) a register belongs to, and its line in the design file.

    ``attrs`` are the register's owner attributes in the netlist (:meth:`Netlist.owner_attributes`): a
    block's registers name their block there, whatever they are called. Only registers without them (the
    controller's gateways, valid chain) are recognised by their name.
    """
    d = graph.design
    block = (attrs or {}).get("ugvhdl_block")
    if block is not None:
        if block not in graph.blocks:
            raise ValueError(
                f"Register '{name}' belongs to block '{block}' by its netlist attributes, but design "
                f"'{d.name}' has no such block; the netlist was not built from this design."
            )
        return block, d.block(block).loc.line
    parts = name.split("[")[0].split(".")
    for n in range(len(parts) - 1, 0, -1):  # the longest prefix: a block of a subsystem has dots in its name
        head = ".".join(parts[:n])
        if head in graph.blocks:
            return head, d.block(head).loc.line
    base = name.split("[")[0]
    if base.endswith("_reg") and base[:-4] in d.inputs:
        return f"input {base[:-4]}", d.inputs[base[:-4]].loc.line
    if base in d.outputs:
        return f"output {base}", d.outputs[base].loc.line
    if base in d.inputs:
        return f"input {base}", d.inputs[base].loc.line
    return "controller", None


def block_of(graph: Graph, netlist: Netlist, owner: Owner = owner_of) -> Callable[[str], str]:
    """Register name -> its design block (by its owner attributes in ``netlist``), as :func:`advise` wants."""
    return lambda reg: owner(graph, reg, netlist.owner_attributes(reg))[0]


def timing_json(graph: Graph, rep: TimingReport, netlist: Netlist, owner: Owner = owner_of) -> dict[str, Any]:
    """The report's timing object: every path with the design block (and line) of its end and start,
    taken from the owner attributes of their registers in ``netlist`` (the one ``rep`` was timed on)."""
    j = rep.to_json()
    paths = []
    for p in j["paths"]:
        block, line = owner(graph, p["end"], netlist.owner_attributes(p["end"]))
        start_block, start_line = owner(graph, p["start"], netlist.owner_attributes(p["start"]))
        path = {**p, "block": block, "line": line, "start_block": start_block, "start_line": start_line}
        file = graph.design.block(block).loc.file if block in graph.blocks else graph.design.path
        if file != graph.design.path:  # a block of a subsystem written in a file of its own
            path["file"] = file
        paths.append(path)
    j["paths"] = paths
    j["meets_clock"] = rep.worst_slack_ns is not None and rep.worst_slack_ns >= 0
    return j


def resource_lines(res: dict[str, Any]) -> list[str]:
    """The resource part of a report.txt (shared by core and board reports), in the family's terms."""
    lines = []
    util = res.get("utilization", {})
    for key in family(res["family"]).resource_keys:
        share = util.get(key)
        pct = f"  ({100 * share:.2f} % of {res['device']})" if isinstance(share, int | float) else ""
        lines.append(f"  {key:<11}{res.get(key)}{pct}")
    lines.append("  cells: " + ", ".join(f"{k} {v}" for k, v in sorted(res["cells"].items())))
    return lines


def resource_summary(res: dict[str, Any]) -> dict[str, Any]:
    """LUTs, flip-flops, hard multipliers and packed logic units of a resource report, with the family's
    names for the last two (``MULT18X18``/``SB_MAC16``/``MULT18X18D``, ``slices``/``LCs``)."""
    fam = family(res["family"])
    return {
        "luts": res["luts"],
        "ffs": res["ffs"],
        "mults": res[fam.mult_key],
        "mult_unit": fam.mult_unit,
        "slices_est": res[fam.packed_key],
        "packed_unit": fam.packed_unit,
    }


def timing_lines(timing: dict[str, Any], clock_hz: float) -> list[str]:
    """Fmax, slack and the worst paths with their design blocks (shared by core and board reports)."""
    mhz = clock_hz / 1e6
    if timing["fmax_mhz"] is None:
        return ["  no timed path (the design has no register-to-register or port path)"]
    status = "meets" if timing["meets_clock"] else "FAILS"
    lines = [
        f"  Fmax {timing['fmax_mhz']:.1f} MHz, worst slack {timing['worst_slack_ns']:+.3f} ns: {status} {mhz:g} MHz",
        "  worst paths:",
    ]
    for p in timing["paths"]:
        at = f"{p['file']}:{p['line']}" if p.get("file") else f"line {p['line']}"
        where = f"{p['block']}" + (f" ({at})" if p["line"] else "")
        over = f" over {p['cycles']} cycles" if p.get("cycles", 1) > 1 else ""
        lines.append(f"    {p['delay_ns']:7.3f} ns{over}  {p['start']} -> {p['end']}  [{where}; {p['levels']} levels]")
    return lines


def _report_text(
    graph: Graph,
    target: Target,
    res: dict[str, Any],
    timing: dict[str, Any],
    advice,
    hist: str,
    space: list[str] | None = None,
) -> str:
    d = graph.design
    lines = [
        f"ugvhdl build report: design '{d.name}' (mission ROM '{graph.mission.name}') on {target.name}",
        f"  {target.board}",
        f"  clock {graph.clock_hz / 1e6:g} MHz, {graph.cycles_to_done} cycles from start to done",
        "",
        f"Resources ({family(target.family).synth_pass}, out of context; "
        f"{family(target.family).packed_unit} are an estimate)",
        *resource_lines(res),
        "",
        "Timing estimate (pre-place-and-route; see docs/timing-model.md)",
        *timing_lines(timing, graph.clock_hz),
    ]
    if space:
        lines += ["", *space]
    over = _over_budget(graph, target)
    if over:
        lines += [
            "",
            "Operations the schedule could not fit into one cycle's budget (each exceeds it on its own, so a",
            "pipeline register in front of it would not help; the budget is a share of the clock period, see",
            "docs/timing-model.md):",
            *over,
        ]
    if advice is not None:
        lines += ["", "Guidance for the worst path", f"  {advice.summary}"]
        lines += [f"  - {s}" for s in advice.suggestions]
    assumed = sorted(k for k, v in timing.get("delay_model", {}).get("params", {}).items() if v.get("assumption"))
    if assumed:
        lines += ["", "Delay values marked as assumptions (not checked against the data sheet): " + ", ".join(assumed)]
    lines += ["", "Histogram of endpoint path delays", hist]
    return "\n".join(lines).rstrip() + "\n"


def _over_budget(graph: Graph, target: Target) -> list[str]:
    """One line per block with ops over the schedule's budget at the target's corner: how many, the worst."""
    corner = f"{target.family}{target.speed}"
    lines = []
    for name, b in graph.summary()["blocks"].items():
        o = b["over_budget"].get(corner)
        if o:
            lines.append(
                f"  {name}: {o['ops']} op(s), the worst {o['worst_op']} at {o['arrival_ns']:.2f} ns of logic and "
                f"nets, budget {o['budget_ns']:.2f} ns"
            )
    return lines


def estimate(
    verilog: str,
    top: str,
    targets: tuple[str, ...],
    clock_period_ns: float,
    n_paths: int = 10,
    progress: Callable[[str], None] | None = None,
    sample_interval: int | None = None,
) -> Iterator[tuple[Target, Netlist, dict[str, Any], TimingReport]]:
    """Resources and timing per target: yosys once per family (the netlist does not depend on the speed
    grade), the timing estimate per speed grade; ``sample_interval`` (the fewest cycles between two starts)
    times the held registers' multicycle paths where the family takes them (see ``timing.analyze``)."""
    say = progress or (lambda _m: None)
    netlists: dict[str, Netlist] = {}
    for tname in targets:
        t = TARGETS[tname]
        if t.family not in netlists:
            say(f"synthesising for {t.family} (yosys {family(t.family).synth_pass})")
            netlists[t.family] = synthesize(verilog, top, t.family)
        net = netlists[t.family]
        say(f"timing estimate for {t.name}")
        rep = analyze(net, t.family, t.speed, clock_period_ns, n_paths, sample_interval=sample_interval)
        yield t, net, resources(net, device(t.device)), rep


def _netlists(
    texts: list[str], top: str, families: list[str], say: Callable[[str], None]
) -> dict[tuple[str, str], Netlist]:
    """Each distinct Verilog text synthesised once per family. The yosys runs are independent processes, so
    they run side by side (as many as there are cores): exploring the design space costs little wall time
    where the machine has the cores for it."""
    jobs = [(v, f) for v in dict.fromkeys(texts) for f in families]
    n = len(dict.fromkeys(texts))
    for f in families:
        say(f"synthesising for {f} (yosys {family(f).synth_pass})" + (f", {n} architectures" if n > 1 else ""))
    pool = ThreadPoolExecutor(max_workers=max(1, min(len(jobs), os.cpu_count() or 1)))
    try:
        futures = [pool.submit(synthesize, v, top, f) for v, f in jobs]
        nets = [f.result() for f in futures]
    finally:  # a failure or an interrupt starts no further yosys run
        pool.shutdown(wait=True, cancel_futures=True)
    return dict(zip(jobs, nets, strict=True))


def build(
    graph: Graph,
    out: Path,
    targets: tuple[str, ...] = DEFAULT_TARGETS,
    *,
    synth: bool = True,
    n_paths: int = 10,
    progress: Callable[[str], None] | None = None,
    architecture: str | None = None,
    explore: bool = True,
) -> dict[str, Any]:
    """Write the build into the (empty, temporary) folder ``out``; returns a summary per target.

    ``architecture`` is the override ``graph`` was built with (``build --architecture``), for the report's
    sentence on why it has its forms. With ``explore``, the other architectures of the design
    (:mod:`.design_space`) are synthesised and timed too and tabled in every target's report; only ``graph``'s
    Verilog is written.
    """
    say = progress or (lambda _m: None)
    d = graph.design
    name = d.name
    say("generating Verilog")
    verilog = controller_verilog(graph, name)
    (out / f"{name}.v").write_text(verilog)
    resolved = {"design": d.to_json(), "graph": graph.summary()}
    (out / "design.json").write_text(json.dumps(resolved, indent=2, sort_keys=True) + "\n")
    summary: dict[str, Any] = {"verilog": f"{name}.v", "targets": {}}
    if not synth:
        return summary
    period = 1e9 / graph.clock_hz
    if explore:
        say("elaborating the other architectures")
    cands = ds.candidates(graph, explore)
    texts = {id(c): verilog if c.chosen else controller_verilog(c.graph, name) for c in cands if c.graph is not None}
    families = list(dict.fromkeys(TARGETS[t].family for t in targets))
    nets = _netlists(list(texts.values()), name, families, say)
    reason = ds.choice_reason(graph, architecture, cands)
    chosen_rep: dict[str, tuple[Netlist, dict[str, Any], TimingReport]] = {}
    timed: dict[tuple[str, str], tuple[dict[str, Any], TimingReport]] = {}
    for tname in targets:
        t = TARGETS[tname]
        say(f"timing estimate for {t.name}")
        for c in cands:
            if c.graph is None:
                continue
            net = nets[(texts[id(c)], t.family)]
            key = (texts[id(c)], t.name)
            if key not in timed:
                rep = analyze(net, t.family, t.speed, period, n_paths, sample_interval=c.graph.min_interval)
                timed[key] = resources(net, device(t.device)), rep
            res, rep = timed[key]
            j = rep.to_json()  # the figures as the report gives them (rounded)
            c.results[t.name] = {
                **resource_summary(res),
                "area": ds.area(res),
                "fmax_mhz": j["fmax_mhz"],
                "worst_slack_ns": j["worst_slack_ns"],
                "meets_clock": rep.worst_slack_ns is not None and rep.worst_slack_ns >= 0,
            }
            if c.chosen:
                chosen_rep[t.name] = net, res, rep
    for tname in targets:
        t = TARGETS[tname]
        net, res, rep = chosen_rep[t.name]
        timing = timing_json(graph, rep, net)
        advice = advise(rep.paths[0], block_of(graph, net), clock_period_ns=period) if rep.paths else None
        folder = out / t.name
        folder.mkdir()
        hist = histogram_text(rep)
        histogram_png(rep, folder / "timing_histogram.png")
        fam = family(t.family)
        note = ds.target_note(cands, t.name)
        space = [
            "Design space: the architectures tried (* the one built)"
            if explore or not ds.forms_of(graph)
            else "Design space: only the one built (--no-explore)",
            *ds.table_lines(cands, t.name, fam.mult_unit, fam.packed_unit),
            *ds.reason_lines(next(c.label for c in cands if c.chosen), reason),
            *(textwrap.wrap(note, 112, initial_indent="  ", subsequent_indent="    ") if note else []),
        ]
        report = {
            "target": t.to_json(),
            "design": name,
            "mission": graph.mission.name,
            "clock_mhz": graph.clock_hz / 1e6,
            "latency_cycles": graph.cycles_to_done,
            "resources": res,
            "timing": timing,
            "guidance": advice.to_json() if advice else None,
            "blocks": sorted(graph.blocks),
            "design_space": [ds.row_json(c, t.name) for c in cands],
            "design_space_reason": reason,
            "design_space_explored": explore,
        }
        (folder / "report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
        (folder / "report.txt").write_text(_report_text(graph, t, res, timing, advice, hist, space))
        (folder / "synth.log").write_text(net.log)
        summary["targets"][t.name] = {
            "fmax_mhz": timing["fmax_mhz"],
            "worst_slack_ns": timing["worst_slack_ns"],
            "meets_clock": timing["meets_clock"],
            **resource_summary(res),
            "architecture": next(c.label for c in cands if c.chosen),
            "alternatives": [ds.row_json(c, t.name) for c in cands if not c.chosen],
            "worst_path": timing["paths"][0] if timing["paths"] else None,
            "guidance": advice.summary if advice is not None else None,
        }
    return summary
