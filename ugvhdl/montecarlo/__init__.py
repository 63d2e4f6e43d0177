"""Monte Carlo campaigns: many missions with uncertain trucks and noisy sensors, on any backend."""

from .campaign import CampaignResult, Metrics, RunRow, run_campaign, simulate_runs
from .output import runs_csv, summary, wilson, write_campaign
from .table import RunTable
from .vary import merge_vary, parse_vary

__all__ = [
    "CampaignResult",
    "Metrics",
    "RunRow",
    "RunTable",
    "merge_vary",
    "parse_vary",
    "run_campaign",
    "runs_csv",
    "simulate_runs",
    "summary",
    "wilson",
    "write_campaign",
]
