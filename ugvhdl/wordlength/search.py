"""The word-length search: the cheapest formats with which the truck still flies every mission.

Steps (every candidate is an independent bit-true run, evaluated in batches on a :class:`~.pool.Pool`):

1. *ranges* — the float reference flies every mission, logging the range of every signal; each format knob
   gets the integer bits its signals need times the safety margin (or more, if the design would otherwise not
   build: a limit or π that must fit);
2. *high* — every knob at high precision (``max(design, max_frac)`` fractional bits, the design's parameter
   values); if this fails, no word length can pass and the search says so;
3. *floor* — per knob, the fewest bits that pass with every other knob high (a binary search per knob, all
   knobs in parallel rounds);
4. *combine* — all knobs at their floors; while that fails, one more bit on the knob whose step helps most per
   cost (a step that passes at once wins, the cheapest first);
5. *descend* — while some single bit can go and make the design cheaper, remove the one that saves the most
   cost and still passes; the proposal is the cheapest passing candidate evaluated, and the descent ends there.

The objective is the calibrated cost model's ``luts + mult_weight * mults`` (:mod:`.cost`); a candidate passes
as :mod:`.evaluate` says: within the tolerance of the float path on every mission, or, with
``SearchConfig.campaign``, by the Monte Carlo criterion (enough runs of its campaign completed). A Ctrl-C
(KeyboardInterrupt) stops the search between results: what was found so far is kept and the result says
``interrupted``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..errors import DesignError, DesignErrors
from ..fixed import MAX_USER_WIDTH
from ..ir import Graph, build_graph
from ..spec import parse_design_text
from .cost import CostEstimate, CostModel, rtl_features
from .evaluate import CampaignCriterion, CampaignOutcome, Verdict, evaluate_campaign, evaluate_candidate, fly_campaign
from .knobs import Knob, SearchSpace, build_all, design_errors
from .pool import Pool, SerialPool
from .ranges import DEFAULT_MARGIN, RangeLog, int_bits_for, record_ranges

__all__ = ["Evaluation", "SearchConfig", "SearchResult", "WordlengthSearch"]

Assignment = dict[str, int]


@dataclass
class SearchConfig:
    missions: tuple[str, ...] | None = None  # default: every mission of the design
    tolerance: float = 0.5  # metres from the float path
    margin: float = DEFAULT_MARGIN
    max_frac: int = 16  # fractional bits of the high-precision start (at least the design's own)
    split: bool = True  # give coupled groups of uses their own formats
    params: bool = True  # search the block word-length parameters (CORDIC width, iterations)
    early_stop: bool = True
    campaign: CampaignCriterion | None = None  # the Monte Carlo criterion instead of the tolerance

    def __post_init__(self) -> None:
        # Written so that NaN fails each test: a NaN tolerance would pass every candidate.
        if not (0 < self.tolerance < math.inf):
            raise ValueError(f"the tolerance must be a positive finite number of metres, not {self.tolerance!r}.")
        if not (1 <= self.margin < math.inf):
            raise ValueError(f"the safety margin must be a finite number of at least 1, not {self.margin!r}.")
        if not (isinstance(self.max_frac, int) and 0 <= self.max_frac <= MAX_USER_WIDTH):
            raise ValueError(f"max_frac must be a whole number from 0 to {MAX_USER_WIDTH}, not {self.max_frac!r}.")

    def to_json(self) -> dict[str, Any]:
        return {
            "missions": list(self.missions or ()),
            "tolerance_m": self.tolerance,
            "margin": self.margin,
            "max_frac": self.max_frac,
            "split": self.split,
            "params": self.params,
            "criterion": "montecarlo" if self.campaign else "tolerance",
            "montecarlo": self.campaign.to_json() if self.campaign else None,
        }


@dataclass
class Evaluation:
    assignment: Assignment
    verdict: Verdict
    cost: CostEstimate | None
    phase: str

    def to_json(self, knobs: list[Knob]) -> dict[str, Any]:
        return {
            "phase": self.phase,
            "formats": {k.name: k.describe(self.assignment[k.name]) for k in knobs},
            "ok": self.verdict.ok,
            "valid": self.verdict.valid,
            "error": self.verdict.error,
            "max_deviation_m": round(self.verdict.max_deviation_m, 6) if self.verdict.missions else None,
            "succeeded": {c.mission: c.succeeded for c in self.verdict.campaigns} or None,
            "stopped_at": {c.mission: c.stopped_at for c in self.verdict.campaigns} or None,
            "progress": round(self.verdict.progress, 4),
            "cost": self.cost.to_json() if self.cost else None,
        }


@dataclass
class SearchResult:
    config: SearchConfig
    knobs: list[Knob]
    log: RangeLog
    original: Assignment
    original_int_bits: dict[str, int]
    high: Assignment | None = None
    best: Evaluation | None = None
    evaluations: list[Evaluation] = field(default_factory=list)
    interrupted: bool = False
    feasible: bool = False
    message: str = ""
    wall_s: float = 0.0
    phases: dict[str, float] = field(default_factory=dict)
    float_campaigns: dict[str, CampaignOutcome] = field(default_factory=dict)  # the float reference, if any


class _Stop(Exception):
    """Raised inside the search when a Ctrl-C arrived."""


def _merit(e: Evaluation, progress: float, cost: float) -> tuple:
    """How much a failing step helped: progress gained per unit of cost, then progress, then deviation."""
    gain = e.verdict.progress - progress
    dc = max((e.cost.cost if e.cost else 1e9) - cost, 1.0)
    return (gain / dc if gain > 0 else 0.0, gain, -e.verdict.max_deviation_m)


def _key(a: Assignment) -> tuple:
    return tuple(sorted(a.items()))


class WordlengthSearch:
    """Search one design (see the module docstring); ``progress(dict)`` hears about every finished result."""

    def __init__(
        self,
        text: str,
        file: str,
        config: SearchConfig,
        cost_model: CostModel,
        pool: Pool | None = None,
        progress: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.space = SearchSpace(text, file, config.missions)
        self.config = config
        config.missions = self.space.missions
        self.model = cost_model
        self.pool = pool or SerialPool()
        self.progress = progress or (lambda _e: None)
        self._cache: dict[tuple, Evaluation] = {}
        self._costs: dict[tuple, CostEstimate | None] = {}
        self.evaluations: list[Evaluation] = []
        self.phase = ""
        self._round = (0, 0)
        self.campaign_refs: dict[str, Any] = {}  # mission -> the float campaign's paths (Monte Carlo criterion)

    # --- preparation ----------------------------------------------------------------------------------------

    def prepare(self) -> SearchResult:
        sp = self.space
        graphs = build_all(sp.design, sp.missions)
        log = record_ranges(graphs)
        self.log = log
        knobs = sp.format_knobs(self.config.split) + (sp.param_knobs() if self.config.params else [])
        self.knobs = knobs
        self.refs = {m: r.xy for m, r in log.references.items()}
        original = {k.name: k.original_level for k in knobs}
        original_ib = {k.name: k.int_bits for k in knobs if k.kind == "format"}
        for k in knobs:
            if k.kind != "format":
                continue
            rng = log.range_of(k.signals)
            if rng is None:
                k.notes.append("no signal of this format was seen in the float runs; integer bits kept")
                continue
            k.int_bits = int_bits_for(rng[0], rng[1], k.signed, self.config.margin)
            k.notes.append(
                f"float range {rng[0]:.4g} .. {rng[1]:.4g}; x{self.config.margin:g} margin: {k.int_bits} integer bits"
            )
        self._set_levels()
        self._repair_int_bits()
        self._set_levels()
        result = SearchResult(self.config, knobs, log, original, original_ib)
        if self.config.campaign is not None:  # what the float design achieves on the same trucks
            for m, g in graphs.items():
                outcome, xy = fly_campaign(g, "float", self.config.campaign, keep_xy=True)
                result.float_campaigns[m] = outcome
                self.campaign_refs[m] = xy
        return result

    def _set_levels(self) -> None:
        for k in self.knobs:
            if k.kind == "format":
                top = min(max(k.original.frac, self.config.max_frac), 64 - k.int_bits)
                k.levels = tuple(range(0, top + 1))

    def _errors(self, a: Assignment) -> list[DesignError]:
        text = self.text(a)
        try:
            design = parse_design_text(text, self.space.file)
            build_all(design, self.space.missions)
            return []
        except (DesignError, DesignErrors) as exc:
            return design_errors(exc)

    def _repair_int_bits(self) -> None:
        """If the range-based integer bits break the design (a limit or π that must fit), add bits where an
        extra one removes the most errors."""
        high = self.high_assignment()
        errors = self._errors(high)
        for _ in range(16):
            if not errors:
                return
            trials = []
            for k in self.knobs:
                if k.kind != "format":
                    continue
                k.int_bits += 1
                trials.append((len(self._errors(high)), k))
                k.int_bits -= 1
            n, best = min(trials, key=lambda t: t[0])
            if n >= len(errors):
                break
            best.int_bits += 1
            best.notes.append("one more integer bit so that the design builds")
            errors = self._errors(high)
        if errors:
            raise DesignErrors(errors)

    def high_assignment(self) -> Assignment:
        return {k.name: max(k.levels) for k in self.knobs}

    def text(self, a: Assignment, **kw: Any) -> str:
        return self.space.text_for(self.knobs, a, **kw)

    # --- evaluation -------------------------------------------------------------------------------------------

    def cost(self, a: Assignment) -> CostEstimate | None:
        key = _key(a)
        if key not in self._costs:
            try:
                g = build_graph(parse_design_text(self.text(a), self.space.file), self.space.missions[0])
                self._costs[key] = self.model.from_features(rtl_features(g))
            except (DesignError, DesignErrors):
                self._costs[key] = None
        return self._costs[key]

    def graph(self, a: Assignment, mission: str | None = None) -> Graph:
        return build_graph(parse_design_text(self.text(a), self.space.file), mission or self.space.missions[0])

    def evaluate(self, candidates: list[Assignment]) -> list[Evaluation]:
        """Evaluate candidates (cached ones are not run again); results in the order given."""
        todo = []
        for a in candidates:
            if _key(a) not in self._cache and all(_key(a) != _key(t) for t in todo):
                todo.append(a)
        fn, calls = self._jobs(todo)
        done = 0
        self._round = (0, len(todo))
        try:
            for i, res in self.pool.map_unordered(fn, calls):
                a = todo[i]
                verdict = Verdict.from_json(res)
                # Costs only where they are compared: passing candidates (failing steps of 'combine' ask later).
                ev = Evaluation(a, verdict, self.cost(a) if verdict.ok else None, self.phase)
                self._cache[_key(a)] = ev
                self.evaluations.append(ev)
                done += 1
                self._round = (done, len(todo))
                self._report(ev)
        except KeyboardInterrupt:
            self.pool.cancel()
            raise _Stop() from None
        return [self._cache[_key(a)] for a in candidates]

    def _jobs(self, todo: list[Assignment]) -> tuple[Callable[..., dict[str, Any]], list[tuple]]:
        """The evaluator of the configured criterion and its calls, one per candidate."""
        cfg, file = self.config, self.space.file
        if cfg.campaign is not None:
            refs = self.campaign_refs
            return evaluate_campaign, [
                (self.text(a), file, refs, cfg.tolerance, cfg.campaign, cfg.early_stop) for a in todo
            ]
        return evaluate_candidate, [(self.text(a), file, self.refs, cfg.tolerance, cfg.early_stop) for a in todo]

    def _report(self, ev: Evaluation | None) -> None:
        best = self.best
        self.progress(
            {
                "phase": self.phase,
                "round_done": self._round[0],
                "round_total": self._round[1],
                "evaluations": len(self.evaluations),
                "last_ok": ev.verdict.ok if ev else None,
                "best_cost": best.cost.cost if best and best.cost else None,
                "best_luts": best.cost.luts if best and best.cost else None,
            }
        )

    @property
    def best(self) -> Evaluation | None:
        ok = [e for e in self._cache.values() if e.verdict.ok and e.cost is not None]
        return min(ok, key=lambda e: (e.cost.cost, _key(e.assignment))) if ok else None  # type: ignore[union-attr]

    # --- the phases ----------------------------------------------------------------------------------------------

    def run(self) -> SearchResult:
        t0 = time.perf_counter()
        self.phase = "ranges"
        self._report(None)
        result = self.prepare()
        result.phases["ranges"] = time.perf_counter() - t0
        try:
            self._search(result)
        except _Stop:
            result.interrupted = True
            result.message = "interrupted: the best candidate found so far is proposed"
        result.best = self.best
        result.feasible = result.best is not None
        if not result.feasible and not result.message:
            result.message = "no candidate passed"
        result.evaluations = list(self.evaluations)
        result.wall_s = time.perf_counter() - t0
        return result

    def _timed(self, result: SearchResult, name: str, fn: Callable[[], Any]) -> Any:
        t = time.perf_counter()
        self.phase = name
        try:
            return fn()
        finally:
            result.phases[name] = result.phases.get(name, 0.0) + time.perf_counter() - t

    def _search(self, result: SearchResult) -> None:
        high = self.high_assignment()
        result.high = high
        (ev,) = self._timed(result, "high", lambda: self.evaluate([high]))
        if not ev.verdict.ok:
            what = (
                "the tolerance (noisy sensors can take a run far from its float twin; a large --tolerance, up to "
                "1000 m, judges little but completion), the least success rate"
                if self.config.campaign
                else "the tolerance"
            )
            result.message = (
                f"even at high precision the design does not pass ({ev.verdict.why_not()}); no word length can: "
                f"check {what}, the missions and the blocks' own precision (gains, CORDIC)"
            )
            return
        floors = self._timed(result, "floor", lambda: self._floors(high))
        point = self._timed(result, "combine", lambda: self._combine(floors))
        self._timed(result, "descend", lambda: self._descend(point))

    def _floors(self, high: Assignment) -> Assignment:
        """Per knob, the lowest level that passes with every other knob high (binary search, in rounds)."""
        bounds = {k.name: [0, len(k.levels) - 1] for k in self.knobs}
        while True:
            trials: list[tuple[str, int, Assignment]] = []
            for k in self.knobs:
                lo, hi = bounds[k.name]
                if lo < hi:
                    mid = (lo + hi) // 2
                    trials.append((k.name, mid, {**high, k.name: k.levels[mid]}))
            if not trials:
                break
            evs = self.evaluate([t[2] for t in trials])
            for (name, mid, _), ev in zip(trials, evs, strict=True):
                if ev.verdict.ok:
                    bounds[name][1] = mid
                else:
                    bounds[name][0] = mid + 1
        return {k.name: k.levels[bounds[k.name][1]] for k in self.knobs}

    def _step(self, a: Assignment, k: Knob, d: int) -> Assignment | None:
        i = k.levels.index(a[k.name]) + d
        return {**a, k.name: k.levels[i]} if 0 <= i < len(k.levels) else None

    def _combine(self, floors: Assignment) -> Assignment:
        (ev,) = self.evaluate([floors])
        point = floors
        while not ev.verdict.ok:
            steps = [(k, s) for k in self.knobs if (s := self._step(point, k, +1)) is not None]
            if not steps:
                return self.high_assignment()
            evs = self.evaluate([s for _, s in steps])
            base_cost = self.cost(point)
            passing = [e for e in evs if e.verdict.ok and e.cost is not None]
            if passing:
                best = min(passing, key=lambda e: (e.cost.cost, _key(e.assignment)))  # type: ignore[union-attr]
                return best.assignment

            here, c0 = ev.verdict.progress, base_cost.cost if base_cost else 0.0
            for e in evs:
                e.cost = e.cost or self.cost(e.assignment)
            ev = max(evs, key=lambda e, here=here, c0=c0: _merit(e, here, c0))
            point = ev.assignment
        return point

    def _descend(self, point: Assignment) -> Assignment:
        """Remove single bits while that makes the design cheaper and it still passes; end at the search's best.

        The cost model is not monotone in word length (a narrower signal can change which cells the RTL needs),
        so a step moves only to a strictly cheaper passing neighbour and the descent stops otherwise. If an
        earlier phase evaluated a passing point that is cheaper than where the descent stopped, the descent goes
        on from there: the proposal (:attr:`best`, the cheapest passing point evaluated) is then always a point
        whose every one-bit-smaller neighbour was evaluated and fails or is not cheaper.
        """
        while True:
            here = self.cost(point)
            c0 = here.cost if here is not None else math.inf
            steps = [s for k in self.knobs if (s := self._step(point, k, -1)) is not None]
            evs = self.evaluate(steps) if steps else []
            cheaper = [e for e in evs if e.verdict.ok and e.cost is not None and e.cost.cost < c0]
            if cheaper:
                point = min(cheaper, key=lambda e: (e.cost.cost, _key(e.assignment))).assignment  # type: ignore[union-attr]
                continue
            best = self.best
            if best is None or _key(best.assignment) == _key(point):
                return point
            point = best.assignment  # cheaper (or as cheap and first in order): its neighbours are looked at next
