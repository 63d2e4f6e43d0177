import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path

import pytest

from ugvhdl.back.synth import SYNTH_CACHE_ENV

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
os.chdir(ROOT)  # design paths in the tests are relative to the repository


def pytest_configure(config):
    _take_ctrl_c()
    _share_synthesis(config)


def _take_ctrl_c() -> None:
    """A suite started in the background without job control (``cmd &`` in a script, some CI runners) inherits
    SIGINT ignored, and so would every command the tests start; the tests of Ctrl-C need it delivered."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _share_synthesis(config) -> None:
    """One synthesis cache for the whole session (``UGVHDL_SYNTH_CACHE``, unless the caller set one): the same
    Verilog synthesised by several tests (the designs' builds, the design-space candidates, the word-length
    figures) runs yosys once. Made by the main process before the xdist workers start, which inherit it."""
    if hasattr(config, "workerinput") or os.environ.get(SYNTH_CACHE_ENV):
        return
    config._ugvhdl_synth_cache = tempfile.mkdtemp(prefix="ugvhdl-test-synth-cache-")
    os.environ[SYNTH_CACHE_ENV] = config._ugvhdl_synth_cache


def pytest_unconfigure(config):
    folder = getattr(config, "_ugvhdl_synth_cache", None)
    if folder is not None:
        os.environ.pop(SYNTH_CACHE_ENV, None)
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def uncached_synthesis(monkeypatch):
    """For the tests of determinism: every synthesis of the test runs yosys, whatever the cache holds."""
    monkeypatch.delenv(SYNTH_CACHE_ENV, raising=False)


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
