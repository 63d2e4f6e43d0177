"""Word lengths from simulation: the cheapest fixed-point formats with which the truck still flies its missions.

The thesis chose its word lengths by reasoning (chapter 6.5) and named the missing tool in chapter 7: one that
converts a floating-point design to fixed point by running many simulations and comparisons. This package is
that tool: :func:`record_ranges` logs the range of every signal in float, :class:`WordlengthSearch` searches the
formats on the bit-true backend, :func:`propose` checks the result (synthesis, whole missions on the fixed and
amaranth backends, an error budget) and :func:`write_outputs` writes ``proposed.yaml``, ``wordlength.json`` and
``report.md``. See docs/wordlength.md.
"""

from .budget import BudgetEntry, BudgetPoint, error_budget
from .cost import CostEstimate, CostModel, calibrate, default_model, rtl_features, synthesis_figures
from .edit import YamlEditor
from .evaluate import (
    CampaignCriterion,
    CampaignOutcome,
    MissionResult,
    Verdict,
    evaluate_campaign,
    evaluate_candidate,
    fly,
    fly_campaign,
)
from .knobs import Knob, SearchSpace, Use
from .pool import DaskPool, LocalPool, Pool, SerialPool, make_pool
from .progress import SweepProgress
from .proposal import DEFAULT_TARGETS, Proposal, propose
from .ranges import DEFAULT_MARGIN, OverflowRisk, RangeLog, SignalRange, int_bits_for, record_ranges
from .report import before_after_table, budget_table, report_json, report_markdown, write_outputs
from .search import Evaluation, SearchConfig, SearchResult, WordlengthSearch

__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_TARGETS",
    "BudgetEntry",
    "BudgetPoint",
    "CampaignCriterion",
    "CampaignOutcome",
    "CostEstimate",
    "CostModel",
    "DaskPool",
    "Evaluation",
    "Knob",
    "LocalPool",
    "MissionResult",
    "OverflowRisk",
    "Pool",
    "Proposal",
    "RangeLog",
    "SearchConfig",
    "SearchResult",
    "SearchSpace",
    "SerialPool",
    "SignalRange",
    "SweepProgress",
    "Use",
    "Verdict",
    "WordlengthSearch",
    "YamlEditor",
    "before_after_table",
    "budget_table",
    "calibrate",
    "default_model",
    "error_budget",
    "evaluate_campaign",
    "evaluate_candidate",
    "fly",
    "fly_campaign",
    "int_bits_for",
    "make_pool",
    "propose",
    "record_ranges",
    "report_json",
    "report_markdown",
    "rtl_features",
    "synthesis_figures",
    "write_outputs",
]
