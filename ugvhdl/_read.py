"""Reading a user's input file (a design, a pin file) without hanging on it or reading it without end.

A named pipe would block ``open`` until a writer comes, and ``/dev/zero`` or a huge file would be read into
memory. So the file is opened without blocking, checked on the opened descriptor (``fstat``: no race between
a check of the path and the open) to be a regular file, and read up to :data:`~ugvhdl.limits.MAX_INPUT_BYTES`.
"""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Iterator
from pathlib import Path

from .limits import MAX_INPUT_BYTES

__all__ = ["InputFileError", "file_kind", "inputs_read", "read_input_file", "recording_inputs"]

#: The regular files read while :func:`recording_inputs` is active: (the path as named, device, inode).
_recorded: list[tuple[str, int, int]] | None = None

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def file_kind(mode: int) -> str:
    """What a file that is not a regular one is, for a message: "a named pipe (FIFO)", "a folder", ..."""
    return next((kind for test, kind in _KINDS if test(mode)), "not a regular file")


class InputFileError(OSError):
    """Why an input file cannot be read, as a sentence that names the file."""


def read_input_file(path: Path | str, what: str = "design file", limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them, else :class:`InputFileError`
    (``what`` names the file in the message: "the design file 'x.yaml' does not exist.")."""
    p = str(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise InputFileError(f"the {what} '{p}' does not exist.") from None
    except IsADirectoryError:
        raise InputFileError(f"'{p}' is a folder, not a {what}.") from None
    except OSError as exc:
        raise InputFileError(f"cannot read the {what} '{p}': {exc.strerror}.") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputFileError(f"'{p}' is {file_kind(st.st_mode)}, not a {what}.")
        if _recorded is not None:
            _recorded.append((p, st.st_dev, st.st_ino))
        too_big = f"a {what} may be at most {limit / 1e6:g} MB"
        if st.st_size > limit:
            raise InputFileError(f"the {what} '{p}' is {st.st_size / 1e6:.1f} MB; {too_big}.")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while chunk := os.read(fd, min(1 << 20, limit + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:  # it grew while being read
                raise InputFileError(f"the {what} '{p}' is larger than {limit / 1e6:g} MB; {too_big}.")
        return b"".join(chunks)
    except OSError as exc:
        if isinstance(exc, InputFileError):
            raise
        raise InputFileError(f"cannot read the {what} '{p}': {exc.strerror}.") from None
    finally:
        os.close(fd)


@contextlib.contextmanager
def recording_inputs() -> Iterator[None]:
    """Record every file :func:`read_input_file` opens until the block ends (a command: ``ugvhdl/cli.py``), so that
    no output of the command replaces one (``ugvhdl/_files.py``): the design, its subsystem files at any depth and
    a pin file, however they were named (a pin file only in the environment, too). A nested block shares the record.
    """
    global _recorded
    if _recorded is not None:
        yield
        return
    _recorded = []
    try:
        yield
    finally:
        _recorded = None


def inputs_read() -> tuple[tuple[str, int, int], ...]:
    """The files read so far under :func:`recording_inputs`: (the path as named, device, inode), in order."""
    return tuple(_recorded or ())
