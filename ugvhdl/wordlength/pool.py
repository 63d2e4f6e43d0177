"""Where candidate evaluations run: in this process, in local worker processes, or on a Dask cluster.

Every pool takes a batch of independent calls and yields their results as they finish, and can drop what is
still pending (a Ctrl-C keeps the results so far). Local workers ignore SIGINT, so that a Ctrl-C in the
terminal reaches only the main process, which then stops them in order instead of every process printing a
traceback. The workers of a Dask cluster import ugvhdl themselves: the cluster's Python must have it installed.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from typing import Any

__all__ = ["DEFAULT_WORKERS", "DaskPool", "LocalPool", "Pool", "SerialPool", "check_local_workers", "make_pool"]

DEFAULT_WORKERS = 2
MAX_LOCAL_WORKERS = os.cpu_count() or 1


class Pool(ABC):
    """Where candidate evaluations run: in this process, in local processes, or on a Dask cluster."""

    name = "pool"
    workers = 1

    @abstractmethod
    def map_unordered(self, fn: Callable[..., Any], calls: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        """Run ``fn(*call)`` for every call; yields ``(index of the call, result)`` as results come in."""

    def cancel(self) -> None:  # noqa: B027 - a pool without queued work has nothing to drop
        """Drop the calls not yet started (called on Ctrl-C)."""

    def close(self) -> None:  # noqa: B027 - a pool without workers has nothing to close
        """Release the workers."""

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> str:
        return self.name


class SerialPool(Pool):
    """Everything in this process, one call after the other (tests, debugging, a single core)."""

    name = "serial"

    def map_unordered(self, fn, calls):
        for i, args in enumerate(calls):
            yield i, fn(*args)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool(Pool):
    """Worker processes on this machine (spawned, so no state of the main process leaks into them)."""

    name = "local"

    def __init__(self, workers: int = DEFAULT_WORKERS) -> None:
        if workers < 1:
            raise ValueError(f"a local pool needs at least one worker, not {workers}.")
        self.workers = workers
        self._ex = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
        )
        self._pending: list[cf.Future] = []

    def map_unordered(self, fn, calls):
        futures = {self._ex.submit(fn, *args): i for i, args in enumerate(calls)}
        self._pending = list(futures)
        for fut in cf.as_completed(futures):
            yield futures[fut], fut.result()

    def cancel(self) -> None:
        for f in self._pending:
            f.cancel()

    def close(self) -> None:
        self._ex.shutdown(wait=True, cancel_futures=True)

    def describe(self) -> str:
        return f"{self.workers} local worker process{'es' if self.workers != 1 else ''}"


class DaskPool(Pool):
    """The workers of a running Dask scheduler (``tcp://host:8786``), or of a ``distributed.Client``."""

    name = "dask"

    def __init__(self, address: str | Any) -> None:
        from distributed import Client

        self._own = isinstance(address, str)
        self.client = Client(address, set_as_default=False) if self._own else address
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self._pending: list[Any] = []

    def map_unordered(self, fn, calls):
        from distributed import as_completed

        futures = [self.client.submit(fn, *args, pure=False) for args in calls]
        index = {f.key: i for i, f in enumerate(futures)}
        self._pending = futures
        for fut in as_completed(futures, loop=self.client.loop):
            yield index[fut.key], fut.result()

    def cancel(self) -> None:
        if self._pending:
            self.client.cancel(self._pending)

    def close(self) -> None:
        if self._own:
            self.client.close()

    def describe(self) -> str:
        return f"Dask scheduler {self.client.scheduler.address} ({self.workers} workers)"


def check_local_workers(workers: int) -> None:
    """Refuse more local worker processes than cores (ValueError), before anything starts."""
    if workers > MAX_LOCAL_WORKERS:
        raise ValueError(
            f"this machine has {MAX_LOCAL_WORKERS} cores; more local workers than that only slow the sweep down "
            "(use --scheduler for a cluster)."
        )


def make_pool(workers: int = DEFAULT_WORKERS, scheduler: str | None = None) -> Pool:
    """A Dask pool for ``scheduler``, else local processes (``workers`` of them; 1: in this process)."""
    if scheduler:
        return DaskPool(scheduler)
    check_local_workers(workers)
    return SerialPool() if workers <= 1 else LocalPool(workers)
