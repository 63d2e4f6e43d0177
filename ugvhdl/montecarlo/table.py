"""A campaign's rows as they finish, kept on disk: memory stays flat for any number of runs.

Each run is one fixed-size binary record at the offset of its run number in an unnamed temporary file (so rows
may come in any order, from any worker, and a row given twice is stored once), beside a flag per run that says
whether it has finished. Only the paths of the first :data:`~.campaign.PATH_RUNS` runs stay in memory, for the
plot of all paths. Reading back goes block by block (runs.csv) or one column at a time (percentiles, plots: 8
bytes per run, while that figure is computed).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunTable", "records"]

#: The figures of a row besides the drawn values, with their types (the record's layout, in runs.csv's order).
_FIELDS = (
    ("run", np.int64),
    ("completed", np.bool_),
    ("diverged", np.bool_),
    ("waypoints_reached", np.int64),
    ("samples", np.int64),
    ("max_dist_m", np.float64),
    ("rms_dist_m", np.float64),
    ("max_xtrack_m", np.float64),
    ("rms_xtrack_m", np.float64),
    ("sat_inputs", np.int64),
    ("steer_at_limit", np.int64),
    ("max_deviation_m", np.float64),
)
#: Records read at a time (about 1 MB), and rows gathered before they are written.
_BLOCK = 8192
_PENDING = 4096


def _dtype(drawn: Sequence[str]) -> np.dtype:
    return np.dtype([(f"drawn_{k}", np.float64) for k in drawn] + list(_FIELDS))


def records(rows: Sequence[Any], drawn: Sequence[str]) -> np.ndarray:
    """Rows (RunRow) as records of the table's layout, in their order."""
    rec = np.zeros(len(rows), dtype=_dtype(drawn))
    for k in drawn:
        rec[f"drawn_{k}"] = [r.drawn[k] for r in rows]
    for name, _ in _FIELDS:
        rec[name] = [getattr(r, name) for r in rows]
    return rec


class RunTable:
    """The finished runs of a campaign of ``runs`` runs whose trucks drew the values ``drawn`` (names)."""

    def __init__(self, runs: int, drawn: Sequence[str], folder: Path | None = None) -> None:
        """``folder``: where the temporary file goes (the output's temporary folder; it has no name there and
        disappears when the table is closed, or the process ends)."""
        from .campaign import PATH_RUNS

        self.runs = runs
        self.drawn = list(drawn)
        self._dtype = _dtype(self.drawn)
        self._file = tempfile.TemporaryFile(dir=folder, prefix=".ugvhdl-runs-")
        self._fd = self._file.fileno()
        self._have = np.zeros(runs, dtype=bool)
        self._path_runs = PATH_RUNS
        self._pending: list[Any] = []
        self.paths: dict[int, tuple[bool, np.ndarray]] = {}  # run -> (completed, path), for the first runs

    @classmethod
    def of(cls, rows: Iterable[Any], runs: int, drawn: Sequence[str] | None = None) -> RunTable:
        """A table holding ``rows`` (RunRow), for a campaign of ``runs`` runs."""
        rows = list(rows)
        table = cls(runs, drawn if drawn is not None else (list(rows[0].drawn) if rows else []))
        table.add(rows)
        return table

    def __len__(self) -> int:
        self._flush()
        return int(np.count_nonzero(self._have))

    def add(self, rows: Iterable[Any]) -> None:
        """Store finished runs (RunRow); a run stored before is overwritten with the same row."""
        self._pending.extend(rows)
        if len(self._pending) >= _PENDING:
            self._flush()

    def _flush(self) -> None:
        rows, self._pending = self._pending, []
        if not rows:
            return
        rec = records(rows, self.drawn)
        for r in rows:
            if r.run < self._path_runs:
                self.paths[r.run] = (bool(r.completed), r.path)
        size = self._dtype.itemsize
        order = np.argsort(rec["run"], kind="stable")
        rec = rec[order]
        runs = rec["run"]
        # one write per stretch of consecutive runs (a batch of this process is one; a thread's every other)
        breaks = np.flatnonzero(np.diff(runs) != 1) + 1
        for part in np.split(rec, breaks):
            os.pwrite(self._fd, part.tobytes(), int(part["run"][0]) * size)
        self._have[runs] = True

    def blocks(self) -> Iterator[np.ndarray]:
        """The stored records in run order, a block at a time."""
        self._flush()
        size = self._dtype.itemsize
        for start in range(0, self.runs, _BLOCK):
            have = self._have[start : start + _BLOCK]
            if not have.any():
                continue
            data = os.pread(self._fd, len(have) * size, start * size)
            rec = np.frombuffer(data.ljust(len(have) * size, b"\0"), dtype=self._dtype)
            yield rec[have]

    def column(self, name: str) -> np.ndarray:
        """One figure (``drawn_<name>`` for a drawn value) of every stored run, in run order."""
        out = np.empty(len(self), dtype=self._dtype[name])
        i = 0
        for rec in self.blocks():
            out[i : i + len(rec)] = rec[name]
            i += len(rec)
        return out

    def rows(self) -> list[Any]:
        """Every stored run as a RunRow (all in memory: for a library caller's small campaign)."""
        from .campaign import RunRow

        out = []
        for rec in self.blocks():
            for r in rec:
                run = int(r["run"])
                path = self.paths.get(run, (False, np.zeros((0, 2))))[1]
                kw = {name: r[name].item() for name, _ in _FIELDS}
                out.append(RunRow(drawn={k: float(r[f"drawn_{k}"]) for k in self.drawn}, path=path, **kw))
        return out

    def close(self) -> None:
        self._file.close()
