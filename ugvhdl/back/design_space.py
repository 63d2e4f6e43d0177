"""The design space of a build: the architectures ``build`` tries, and why it builds the one it builds.

A design whose blocks offer several hardware forms (``architecture:``, today the CORDIC of ``atan2``) has
several candidate controllers: every such block ``parallel``, every one ``serial``, and what the design and
``auto`` chose (which may mix them, when a block asks for its own). Each distinct candidate (the same form for
every block with a choice is the same controller) is elaborated here; the build synthesises each once per
family and times it per target, and every target's report gets a table of them, the chosen one marked, and a
sentence saying why it was chosen. The choice itself stays the graph's (``ugvhdl.ir.graph.build_graph``: made
from the schedule, so ``check``, ``simulate`` and ``hil`` agree with ``build``); the table shows what it
costs and what the other forms would have cost on each device.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass, field
from typing import Any

from ..errors import DesignError, DesignErrors
from ..ir import Graph, build_graph
from ..ir.graph import AUTO_CYCLE_SHARE

__all__ = [
    "AREA_WEIGHTS",
    "Candidate",
    "area",
    "candidates",
    "choice_reason",
    "forms_of",
    "reason_lines",
    "row_json",
    "table_lines",
    "target_note",
]

#: The forms every block is asked for in turn, in the order of the table (the chosen one, if different, last);
#: ``shared`` is the whole controller as one datapath on shared multipliers (``ops.share``).
EXPLORED = ("parallel", "serial", "shared")

#: What "smallest" means for a candidate: one area figure, in LUTs, with these fixed weights per resource of
#: the synthesised netlist. A flip-flop counts as a LUT (a logic element has one of each); LUT RAM and shift
#: registers are already counted by the LUTs they take (``luts``); a hard multiplier as the 324 LUTs of the
#: 18 x 18 array it replaces; a block RAM as its 18 kbit in 16-bit LUT RAM (1152 LUTs). ``auto`` takes the
#: blocks' forms smallest first (``Block.ARCHITECTURES``) without synthesis; the figure is how the build's
#: table checks that order (docs/timing-model.md, "Design space").
AREA_WEIGHTS = {"luts": 1, "ffs": 1, "mults": 324, "brams": 1152}


def area(res: dict[str, Any]) -> int:
    """The area figure of a resource report (:data:`AREA_WEIGHTS`; iCE40 and ECP5 name their multipliers
    ``dsps`` and their block RAMs ``ebrs``)."""
    counts = {
        "luts": res["luts"],
        "ffs": res["ffs"],
        "mults": res.get("mults", res.get("dsps", 0)),
        "brams": res.get("brams", res.get("ebrs", 0)),
    }
    return sum(AREA_WEIGHTS[k] * int(v) for k, v in counts.items())


def forms_of(graph: Graph) -> dict[str, str]:
    """Block -> its hardware form, for the blocks that have a choice: what makes two candidates distinct."""
    return {n: b.architecture for n, b in graph.blocks.items() if b.ARCHITECTURES and b.architecture is not None}


def _label(forms: dict[str, str], shared: bool = False) -> str:
    if shared:
        return "shared"
    kinds = sorted(set(forms.values()))
    if not kinds:
        return "single"
    return kinds[0] if len(kinds) == 1 else "mixed"


@dataclass(eq=False)
class Candidate:
    """One controller the build tries: its graph (None if it cannot be built, then ``error`` says why)."""

    label: str
    forms: dict[str, str]
    chosen: bool
    graph: Graph | None = None
    error: str | None = None
    #: The synthesis and timing figures per target, filled by the build (see :func:`row_json`).
    results: dict[str, dict[str, Any]] = field(default_factory=dict)


def candidates(graph: Graph, explore: bool = True) -> list[Candidate]:
    """The distinct candidates for ``graph`` (the chosen one): every block with a choice ``parallel``, every one
    ``serial``, and the chosen forms if they are neither; just the chosen one without ``explore`` or when no
    block has a choice. A candidate the schedule cannot fit into a sample period is listed with its error."""
    chosen_forms = forms_of(graph)
    chosen = Candidate(_label(chosen_forms, graph.shared is not None), chosen_forms, True, graph)
    if not explore or (not chosen_forms and graph.shared is None):
        return [chosen]
    out: list[Candidate] = []

    def add(c: Candidate) -> None:
        if c.error is not None or not any(o.forms == c.forms and o.label == c.label for o in out):
            out.append(c)

    for arch in EXPLORED:
        shared = graph.shared is not None
        if (arch == "shared" and shared) or (not shared and all(f == arch for f in chosen_forms.values())):
            add(chosen)
            continue
        try:
            g = build_graph(
                graph.design,
                graph.mission.name,
                family=graph.family,
                targets=graph.targets,
                clock_hz=graph.clock_hz,
                architecture=arch,
            )
        except DesignErrors as exc:
            out.append(Candidate(arch, dict.fromkeys(chosen_forms, arch), False, error=exc.errors[0].message))
            continue
        except DesignError as exc:
            out.append(Candidate(arch, dict.fromkeys(chosen_forms, arch), False, error=exc.message))
            continue
        forms = forms_of(g)  # a block without the asked form gets its fastest: two asks may give one controller
        same = forms == chosen_forms and (g.shared is None) == (graph.shared is None)
        add(chosen if same else Candidate(_label(forms, g.shared is not None), forms, False, g))
    if not any(c is chosen for c in out):
        out.append(chosen)
    return out


def _share(graph: Graph) -> float:
    return graph.cycles_to_done / graph.cycles_per_sample


def _pct(share: float) -> str:
    """A share in per cent, three significant digits, never in exponent form (0.00181 %, 12.5 %)."""
    x = 100 * share
    digits = 0 if x <= 0 else max(0, 2 - math.floor(math.log10(x)))
    return f"{x:.{digits}f} %"


def choice_reason(graph: Graph, architecture: str | None, cands: list[Candidate]) -> str:
    """Why ``graph`` has the forms it has: ``--architecture`` (``architecture``, the override it was built
    with), the design's or a block's ``architecture:``, or the rule of ``auto``. Target-independent."""
    forms = forms_of(graph)
    if graph.shared is not None:
        units = graph.shared.units.get("mult", 0)
        products = len(graph.shared.schedule.shared)
        what = (
            f"one datapath for the whole controller, its {products} products on {units} shared "
            f"multiplier{'s' if units != 1 else ''}, every block in its smallest form"
        )
        if architecture == "shared":
            return f"--architecture shared asks for {what}, over what the design asks for."
        node = graph.design.root.value.get("architecture")
        line = f", line {node.loc.line}" if node is not None and node.loc is not None else ""
        return f"The design asks for {what} ('architecture: shared'{line})."
    if not forms:
        return "No block of the design has a choice of hardware form, so there is one candidate."
    blocks = ", ".join(f"'{n}'" for n in forms)
    if architecture not in (None, "auto"):
        return (
            f"--architecture {architecture} asks for the {architecture} form of every block that has a choice "
            f"({blocks}), over what the design asks for."
        )
    parts: list[str] = []
    autos: list[str] = []
    by_design: list[str] = []
    for n in forms:
        b = graph.blocks[n]
        asked = b.asked_architecture(architecture)
        if asked == "auto":
            autos.append(n)
        elif architecture is None and b.p.get("architecture"):
            parts.append(
                f"block '{n}' asks for {asked} itself ('architecture: {asked}', line {b.loc('architecture').line})"
            )
        else:
            by_design.append(n)
    if by_design:
        arch = graph.design.architecture
        node = graph.design.root.value.get("architecture")
        line = f", line {node.loc.line}" if node is not None and node.loc is not None else ""
        names = ", ".join(f"'{n}'" for n in by_design)
        parts.append(f"the design asks for {arch} ('architecture: {arch}'{line}) for {names}")
    bumped = [n for n in autos if n in graph.clock_misses]
    autos = [n for n in autos if n not in bumped]
    for n in bumped:
        form, path, corner, delay, period = graph.clock_misses[n]
        parts.append(
            f"with 'architecture: auto', '{n}' gets its {graph.blocks[n].architecture} form: its {form} form misses "
            f"the clock by the schedule's timing model ({path} takes {delay:.2f} ns of a {period:.2f} ns period at "
            f"{corner})"
        )
    if autos:
        names = ", ".join(f"'{n}'" for n in autos)
        first = graph.blocks[autos[0]]
        smallest = all(graph.blocks[n].architecture == graph.blocks[n].ARCHITECTURES[0] for n in autos)
        got = "/".join(sorted({graph.blocks[n].architecture or "" for n in autos}))
        share = AUTO_CYCLE_SHARE * graph.cycles_per_sample
        budget = str(int(share)) if share == int(share) else f"{share:g}"
        if smallest:
            parts.append(
                f"with 'architecture: auto', {names} gets its smallest form ({got}): the controller then takes "
                f"{graph.cycles_to_done} cycles from start to done, {_pct(_share(graph))} of the sample period, "
                f"within the {100 * AUTO_CYCLE_SHARE:g} % ({budget} cycles) that auto allows"
            )
        else:
            small = first.ARCHITECTURES[0]
            other = next((c for c in cands if c.label == small and c.graph is not None), None)
            need = f" ({other.graph.cycles_to_done} cycles with every block {small})" if other else ""
            parts.append(
                f"with 'architecture: auto', {names} gets its fastest form ({got}): its smallest would make the "
                f"controller take more than the {100 * AUTO_CYCLE_SHARE:g} % ({budget} cycles) of the sample "
                f"period that auto allows{need}; it now takes {graph.cycles_to_done} cycles"
            )
    text = "; ".join(parts)
    return text[0].upper() + text[1:] + "."


def reason_lines(label: str, reason: str, width: int = 112) -> list[str]:
    """The report.txt lines of the reason, wrapped."""
    return textwrap.wrap(reason, width, initial_indent=f"  Why {label}: ", subsequent_indent="    ")


def _fig(c: Candidate, target: str) -> dict[str, Any] | None:
    return c.results.get(target)


def target_note(cands: list[Candidate], target: str) -> str | None:
    """A sentence for one target when the synthesis disagrees with the choice: another candidate is smaller
    (its :func:`area`) or meets the clock where the chosen one does not. ``auto`` decides from the forms' order and
    the cycle budget, not from the synthesis, so the table is where to see it."""
    chosen = next(c for c in cands if c.chosen)
    mine = _fig(chosen, target)
    if mine is None:
        return None
    notes = []
    for c in cands:
        r = _fig(c, target)
        if c.chosen or r is None:
            continue
        if r["area"] < mine["area"]:
            notes.append(f"{c.label} is smaller (area {r['area']} against {mine['area']})")
        if r["meets_clock"] and not mine["meets_clock"]:
            notes.append(f"{c.label} meets the clock and the chosen one does not")
    if not notes:
        return None
    return "On this target, " + "; ".join(notes) + "."


def row_json(c: Candidate, target: str) -> dict[str, Any]:
    """One ``design_space`` entry of a target's report.json: the candidate's forms, resources, timing and
    cycles (None where it could not be built, with ``error``)."""
    g = c.graph
    r = _fig(c, target) or {}
    keys = ("luts", "ffs", "mults", "mult_unit", "slices_est", "packed_unit", "area", "fmax_mhz", "worst_slack_ns")
    return {
        "architecture": c.label,
        "blocks": dict(c.forms),
        "chosen": c.chosen,
        **{k: r.get(k) for k in keys},
        "meets_clock": r.get("meets_clock"),
        "cycles_to_done": g.cycles_to_done if g is not None else None,
        "cycles_per_sample": g.cycles_per_sample if g is not None else None,
        "sample_share": _share(g) if g is not None else None,
        "error": c.error,
    }


def table_lines(cands: list[Candidate], target: str, mult_unit: str, packed_unit: str) -> list[str]:
    """The report.txt table of the candidates on one target, ``*`` marking the one built."""
    lines = [
        f"    {'architecture':<13}{'LUTs':>6}{'FFs':>7}{mult_unit:>11}{packed_unit:>8}{'Fmax MHz':>10}"
        f"{'slack ns':>10}{'cycles':>8}  {'of sample':<12}{'area':>7}",
    ]
    for c in cands:
        mark = "*" if c.chosen else " "
        r = _fig(c, target)
        if c.graph is None or r is None:
            lines.append(f"  {mark} {c.label:<13}not built: {c.error or 'no synthesis'}")
            continue
        fmax = f"{r['fmax_mhz']:10.1f}" if r["fmax_mhz"] is not None else f"{'-':>10}"
        slack = f"{r['worst_slack_ns']:+10.3f}" if r["worst_slack_ns"] is not None else f"{'-':>10}"
        lines.append(
            f"  {mark} {c.label:<13}{r['luts']:>6}{r['ffs']:>7}{r['mults']:>11}{r['slices_est']:>8}{fmax}{slack}"
            f"{c.graph.cycles_to_done:>8}  {_pct(_share(c.graph)):<12}{r['area']:>7}"
        )
    for c in cands:
        if c.label == "mixed":
            lines.append("    mixed: " + ", ".join(f"{n} {f}" for n, f in c.forms.items()))
    return lines
