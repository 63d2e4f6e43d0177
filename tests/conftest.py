import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
os.chdir(ROOT)  # design paths in the tests are relative to the repository


def pytest_collection_modifyitems(config, items):
    """The slow tests first, the longest (``slow(minutes=N)``: place and route, the whole word-length proposal,
    cold tool warm-ups) at the very front of both halves of the collection: ``pytest -n 2 --dist worksteal``
    (the Makefile's) gives each worker one contiguous half and lets an idle worker steal from the end of the
    other's, so the long tests must alternate between the halves to run on both workers at once (all at the
    front of one half, they would run one after another on the first worker)."""

    def minutes(item):
        slow = item.get_closest_marker("slow")
        return None if slow is None else slow.kwargs.get("minutes", 0)

    slow = sorted((i for i in items if minutes(i) is not None), key=lambda i: -minutes(i))
    fast = [i for i in items if minutes(i) is None]
    first, second = slow[0::2], slow[1::2]
    cut = max(0, len(items) // 2 - len(first))
    items[:] = first + fast[:cut] + second + fast[cut:]
