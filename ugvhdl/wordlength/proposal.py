"""``ugvhdl wordlength``: search, then check the proposal the slow and sure way, and write it up.

After the search (:mod:`.search`) the proposal is

* chosen among the few cheapest passing candidates by real synthesis (the cost model ranks, yosys decides);
* flown again over whole missions, without early stop, on the fixed backend and on the amaranth simulation of
  its RTL (which must agree with the fixed backend bit for bit); under the Monte Carlo criterion its campaign
  (and those of the float design and of the design as given, on the same trucks) is what decides, the whole
  missions only show the deviations and the bit-exactness;
* budgeted: the error of each format alone (:mod:`.budget`);
* synthesised for every target, as is the design's own word lengths, for the before/after table;
* written as the user's design text with the new formats and comments (``proposed.yaml``), loaded back and
  checked to give exactly the formats that were evaluated.

A Ctrl-C at any point keeps what is done: the steps not reached are listed as skipped.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._read import InputFileError, read_input_file
from ..errors import DesignError, DesignErrors
from ..fixed import Format
from ..ir import Graph, Ref
from ..spec import parse_design_text
from ..spec._yaml import read_design_text
from .budget import BudgetEntry, BudgetPoint, error_budget
from .cost import CostModel, default_model, rtl_features, synthesis_figures
from .evaluate import CampaignOutcome, MissionResult, fly, fly_campaign
from .knobs import Knob, build_all
from .pool import Pool, make_pool
from .ranges import OverflowRisk, RangeLog, record_ranges
from .search import Assignment, Evaluation, SearchConfig, SearchResult, WordlengthSearch

__all__ = ["DEFAULT_TARGETS", "Proposal", "propose"]

DEFAULT_TARGETS = ("xc3s1400an-4", "xc2vp30-7")


@dataclass
class Proposal:
    """Everything ``ugvhdl wordlength`` found and checked (see :mod:`.report` for what is written)."""

    path: str
    search: SearchResult
    pool: str
    model: CostModel
    text: str | None = None  # proposed.yaml
    assignment: Assignment | None = None
    original_text: str = ""
    original_formats: dict[str, str] = field(default_factory=dict)  # the design's names and parameters as given
    original_runs: dict[str, MissionResult] = field(default_factory=dict)
    verification: dict[str, dict[str, MissionResult]] = field(default_factory=dict)  # backend -> mission
    bit_exact: dict[str, bool] = field(default_factory=dict)  # mission -> amaranth == fixed
    budget: list[BudgetEntry] = field(default_factory=list)
    budget_original: list[BudgetEntry] = field(default_factory=list)
    overflow_original: list[OverflowRisk] = field(default_factory=list)
    overflow_proposal: list[OverflowRisk] = field(default_factory=list)
    synthesis: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)  # before/after -> target
    estimates: dict[str, dict[str, float]] = field(default_factory=dict)  # before/after -> model estimate
    refinement: list[dict[str, Any]] = field(default_factory=list)  # synthesised finalists
    skipped: list[str] = field(default_factory=list)
    campaigns: dict[str, dict[str, CampaignOutcome]] = field(default_factory=dict)  # float/original/proposal
    interrupted: bool = False
    timing: dict[str, float] = field(default_factory=dict)
    #: The subsystem files the design reads (as its messages name them) and their bytes: copied beside
    #: proposed.yaml (``report.relocated``).
    files: dict[str, bytes] = field(default_factory=dict)

    @property
    def knobs(self) -> list[Knob]:
        return self.search.knobs

    @property
    def ok(self) -> bool:
        """A proposal exists, and every verification that ran passed (under the Monte Carlo criterion: its
        campaign passed and amaranth equals fixed)."""
        if self.text is None:
            return False
        if self.search.config.campaign is not None:
            mine = self.campaigns.get("proposal", {})
            return bool(mine) and all(c.ok for c in mine.values()) and all(self.bit_exact.values())
        runs = [r for ms in self.verification.values() for r in ms.values()]
        return all(r.ok for r in runs) and all(self.bit_exact.values())


def _formats_of(g: Graph) -> dict[str, Format]:
    return {**g.formats, **g.state_formats()}


def _notes(search: WordlengthSearch, a: Assignment) -> tuple[dict[str, str], list[str]]:
    """Comments for proposed.yaml: what changed and why, keyed as SearchSpace.render expects."""
    sp = search.space
    notes: dict[str, str] = {}
    for k in search.knobs:
        level = a[k.name]
        if k.kind == "param":
            if level != k.original:
                notes[f"{k.block}.{k.param}"] = f"wordlength: {k.param} {k.original} -> {level}"
            continue
        new = k.format(level)
        why = "; ".join(k.notes)
        if k.name in sp.design.formats:
            if new != k.original:
                notes[k.name] = f"wordlength: {k.original} -> {new} ({why})"
        else:
            notes[k.name] = (
                f"wordlength: split from '{k.origin}' ({k.original}) for {', '.join(u.label for u in k.uses)}"
            )
            for u in k.uses:
                if not u.implicit:
                    notes[u.label] = f"wordlength: {u.ref or u.format} -> {k.name} ({new}; {why})"
                else:
                    notes[u.label] = f"wordlength: was '{u.follows}' ({u.format}); {why}"
    cfg = search.config
    mc = cfg.campaign
    header = [
        "wordlength: formats proposed by 'ugvhdl wordlength' for the missions "
        + ", ".join(cfg.missions or ())
        + (
            f", each completing at least {mc.required} of {mc.runs} Monte Carlo runs (seed {mc.seed})"
            if mc
            else f" with a tolerance of {cfg.tolerance:g} m"
        ),
        (
            (f"within {cfg.tolerance:g} m of their float twins" if mc else "from the float path")
            if math.isfinite(cfg.tolerance)
            else "(no tolerance)"
        )
        + f" (integer bits from the float ranges x{cfg.margin:g}); lines marked 'wordlength:' were",
        "changed, see wordlength.json and report.md beside this file.",
        "",
    ]
    return notes, header


def _budget_points(search: WordlengthSearch) -> list[BudgetPoint]:
    blocks_with_params = {k.block for k in search.knobs if k.kind == "param"}
    points = []
    for k in search.knobs:
        if k.kind != "format" or not k.signals:
            continue
        bit_true = tuple(b for b in blocks_with_params if any(Ref.parse(s).block == b for s in k.signals))
        points.append(BudgetPoint(k.name, k.signals, bit_true))
    return points


def _interruptible(prop: Proposal, name: str, fn: Callable[[], Any]) -> Any:
    if prop.interrupted:
        prop.skipped.append(name)
        return None
    t = time.perf_counter()
    try:
        return fn()
    except KeyboardInterrupt:
        prop.interrupted = True
        prop.skipped.append(name)
        return None
    finally:
        prop.timing[name] = round(time.perf_counter() - t, 3)


def propose(
    path: str | Path,
    config: SearchConfig | None = None,
    *,
    pool: Pool | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    model: CostModel | None = None,
    synth: bool = True,
    synth_top: int = 3,
    targets: tuple[str, ...] = DEFAULT_TARGETS,
    verify: tuple[str, ...] = ("fixed", "amaranth"),
    progress: Callable[[dict[str, Any]], None] | None = None,
    text: str | None = None,
) -> Proposal:
    """Search the word lengths of the design at ``path`` and check the proposal (see the module docstring)."""
    path = str(path)
    text = read_design_text(path) if text is None else text  # a regular file of at most 10 MB
    config = config or SearchConfig()
    model = model or default_model()
    say = progress or (lambda _e: None)
    own_pool = pool is None
    pool = pool or make_pool(workers, scheduler)
    t0 = time.perf_counter()
    try:
        search = WordlengthSearch(text, path, config, model, pool, progress)
        result = search.run()
    finally:
        if own_pool:
            pool.close()
    prop = Proposal(path, result, pool.describe(), model, original_text=text, interrupted=result.interrupted)
    prop.timing["search"] = round(time.perf_counter() - t0, 3)
    try:
        prop.files = {f: read_input_file(f, "subsystem file") for f in search.space.design.files}
    except InputFileError as exc:  # changed during the search
        raise DesignErrors([DesignError(str(exc), None)]) from None
    prop.original_formats = {n: str(f) for n, f in search.space.design.formats.items()}
    prop.original_formats.update({k.name: str(k.original) for k in search.knobs if k.kind == "param"})
    missions = search.space.missions
    refs = search.refs
    original_graphs = build_all(search.space.design, missions)
    prop.overflow_original = sorted(result.log.overflows.values(), key=lambda o: o.signal)

    def original_runs() -> None:
        say({"phase": "original design (fixed)"})
        for m, g in original_graphs.items():
            prop.original_runs[m] = fly(g, "fixed", refs[m], config.tolerance, early_stop=False)[0]

    _interruptible(prop, "original runs", original_runs)
    mc = config.campaign
    if mc is not None:
        prop.campaigns["float"] = dict(result.float_campaigns)

        def original_campaigns() -> None:
            say({"phase": f"Monte Carlo campaign of the original design ({mc.runs} runs per mission)"})
            prop.campaigns["original"] = {
                m: fly_campaign(g, "fixed", mc, config.tolerance, search.campaign_refs[m])[0]
                for m, g in original_graphs.items()
            }

        _interruptible(prop, "original campaigns", original_campaigns)
    prop.budget_original = (
        _interruptible(
            prop, "budget of the original", lambda: error_budget(original_graphs, refs, _budget_points(search))
        )
        or []
    )
    prop.estimates["before"] = model.from_features(rtl_features(original_graphs[missions[0]])).to_json()
    if result.best is None:
        prop.timing["total"] = round(time.perf_counter() - t0, 3)
        return prop

    chosen: Evaluation = result.best
    if synth and synth_top > 1 and not prop.interrupted:

        def refine() -> Evaluation:
            say({"phase": f"synthesis of the {synth_top} cheapest passing candidates"})
            passing = sorted(
                (e for e in result.evaluations if e.verdict.ok and e.cost is not None),
                key=lambda e: (e.cost.cost, sorted(e.assignment.items())),  # type: ignore[union-attr]
            )
            seen, finalists = set(), []
            for e in passing:
                key = tuple(sorted(e.assignment.items()))
                if key not in seen:
                    seen.add(key)
                    finalists.append(e)
                if len(finalists) == synth_top:
                    break
            best, best_cost = chosen, None
            for e in finalists:
                figs = synthesis_figures(search.graph(e.assignment), targets[:1])[targets[0]]
                real = figs["luts"] + model.mult_weight * figs["mults"]
                prop.refinement.append(
                    {
                        "formats": {k.name: k.describe(e.assignment[k.name]) for k in search.knobs},
                        "estimate": e.cost.to_json() if e.cost else None,
                        "synthesis": {"target": targets[0], **figs},
                        "cost": real,
                    }
                )
                if best_cost is None or real < best_cost:
                    best, best_cost = e, real
            return best

        chosen = _interruptible(prop, "synthesis of the finalists", refine) or chosen
    a = chosen.assignment
    prop.assignment = a
    if mc is not None:  # the chosen candidate's own campaign (same seed: a rerun gives the same outcome)
        prop.campaigns["proposal"] = {c.mission: c for c in chosen.verdict.campaigns}
    notes, header = _notes(search, a)
    proposed = search.text(a, notes=notes, header=header)
    # Load it back: the commented text must give exactly the formats that were evaluated.
    evaluated = build_all(parse_design_text(search.text(a), path), missions)
    loaded = build_all(parse_design_text(proposed, path), missions)
    for m in missions:
        if _formats_of(evaluated[m]) != _formats_of(loaded[m]):
            raise RuntimeError(f"proposed.yaml does not load back to the evaluated formats (mission {m}).")
    prop.text = proposed
    prop.estimates["after"] = model.from_features(rtl_features(loaded[missions[0]])).to_json()

    def verification() -> None:
        outputs: dict[str, dict[str, list]] = {}
        for backend in verify:
            say({"phase": f"verification on the {backend} backend"})
            prop.verification[backend] = {}
            outputs[backend] = {}
            for m, g in loaded.items():
                res, be = fly(g, backend, refs[m], config.tolerance, early_stop=False, keep_outputs=True)
                prop.verification[backend][m] = res
                outputs[backend][m] = be.raw_outputs
        for backend in verify:
            if backend != "fixed" and "fixed" in outputs:
                for m in missions:
                    prop.bit_exact[m] = outputs[backend][m] == outputs["fixed"][m]

    _interruptible(prop, "verification", verification)
    prop.budget = _interruptible(prop, "error budget", lambda: error_budget(loaded, refs, _budget_points(search))) or []

    def overflow_check() -> None:
        log = record_ranges(loaded, RangeLog())
        prop.overflow_proposal = sorted(log.overflows.values(), key=lambda o: o.signal)

    _interruptible(prop, "overflow check of the proposal", overflow_check)
    if synth:

        def figures() -> None:
            say({"phase": "synthesis before/after for " + ", ".join(targets)})
            prop.synthesis["before"] = synthesis_figures(original_graphs[missions[0]], targets)
            prop.synthesis["after"] = synthesis_figures(loaded[missions[0]], targets)

        _interruptible(prop, "synthesis before/after", figures)
    prop.timing["total"] = round(time.perf_counter() - t0, 3)
    return prop
