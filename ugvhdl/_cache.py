"""Content-addressed cache folders shared by processes: the Verilator builds and the yosys runs.

An entry is built in a temporary folder beside it and renamed into place under a per-entry file lock, so
parallel test workers (or two commands) making the same entry neither corrupt nor duplicate each other's
work; an entry is complete when its marker file (written last) is present.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["cached_entry"]


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def cached_entry(cache_dir: Path, name: str, marker: str, build: Callable[[Path], None]) -> tuple[Path, bool]:
    """Return cache_dir/name, building it first if needed; True if it was built now.

    `marker` is the file whose presence says the entry is complete (it is written last by `build`). A failed
    `build` leaves nothing behind, so a failure is never cached.
    """
    entry = cache_dir / name
    if (entry / marker).is_file():
        return entry, False
    with _locked(cache_dir / f".{name}.lock"):
        if (entry / marker).is_file():  # another process built it while we waited
            return entry, False
        for stale in cache_dir.glob(f".tmp-{name}-*"):  # left by a killed build; only lock holders make them
            shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(dir=cache_dir, prefix=f".tmp-{name}-"))
        try:
            build(tmp)
            tmp.chmod(0o755)  # mkdtemp makes it private; a cache entry is for everyone to read
            if entry.exists():  # an incomplete leftover; it has no marker
                shutil.rmtree(entry)
            os.rename(tmp, entry)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return entry, True
