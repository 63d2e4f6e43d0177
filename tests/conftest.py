import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
os.chdir(ROOT)  # design paths in the tests are relative to the repository


def pytest_collection_modifyitems(config, items):
    """The slow tests first, the longest (``slow(minutes=N)``: place and route, the whole word-length proposal,
    cold tool warm-ups) at the very front, so that ``pytest -n 2`` runs them on both workers at once instead
    of leaving one worker with two of them at the end (the Makefile's ``--dist worksteal`` lets an idle worker
    take the ones still waiting behind a long one)."""

    def rank(item):
        slow = item.get_closest_marker("slow")
        return (0, -slow.kwargs.get("minutes", 0)) if slow is not None else (1, 0)

    items.sort(key=rank)
