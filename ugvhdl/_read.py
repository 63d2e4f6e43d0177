"""Reading a user's input file (a design, a pin file) without hanging on it or reading it without end.

A named pipe would block ``open`` until a writer comes, and ``/dev/zero`` or a huge file would be read into
memory. So the file is opened without blocking, checked on the opened descriptor (``fstat``: no race between
a check of the path and the open) to be a regular file, and read up to :data:`~ugvhdl.limits.MAX_INPUT_BYTES`.

:func:`parse_json` reads a JSON file that ugvhdl wrote and a user may have edited (a run's ``summary.json``):
Python's ``json`` takes the last of a key given twice, stops at a whole number of more than 4300 digits with
a ``ValueError`` and at deep nesting with a ``RecursionError``; here each is a located :class:`JSONTextError`.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .limits import MAX_FORMAT_WIDTH, MAX_INPUT_BYTES

__all__ = [
    "InputFileError",
    "JSONTextError",
    "file_kind",
    "inputs_read",
    "parse_json",
    "read_input_file",
    "recording_inputs",
]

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


#: No file ugvhdl writes nests deeper than a few levels, nor holds a whole number wider than 64 bits.
MAX_JSON_DEPTH = 32
MAX_JSON_DIGITS = len(str(2**MAX_FORMAT_WIDTH))  # 20

_JSON_TOKEN = re.compile(
    r'(?P<str>"[^"\\]*+(?:\\.[^"\\]*+)*+")(?P<key>\s*+:)?|(?P<open>[\[{])|(?P<close>[\]}])'
    r"|(?P<num>-?[0-9]++)(?P<real>\.[0-9]*+)?(?P<exp>[eE][-+]?+[0-9]*+)?"
)


class JSONTextError(ValueError):
    """Why a text is not JSON that ugvhdl can trust, at its line (1-based)."""

    def __init__(self, line: int, message: str) -> None:
        super().__init__(message)
        self.line, self.message = line, message


class _TooLong(Exception):
    pass


def _whole(text: str) -> int:
    if len(text.lstrip("-")) > MAX_JSON_DIGITS:
        raise _TooLong
    return int(text)


def _scan(text: str) -> tuple[tuple[int, str] | None, tuple[int, str] | None]:
    """The first place nested too deeply, and the first whole number too long or key given twice (position,
    message), found on the tokens alone (exact wherever the text is valid JSON so far)."""
    stack: list[dict[str, int] | None] = []
    problem = None
    lines, counted = 1, 0  # the line of position ``counted``, counted on as the tokens go (not from 0 each time)

    for m in _JSON_TOKEN.finditer(text):
        if m["open"]:
            stack.append({} if m["open"] == "{" else None)
            if len(stack) > MAX_JSON_DEPTH:
                deep = f"the file nests objects and lists more than {MAX_JSON_DEPTH} deep; it is damaged."
                return (m.start(), deep), None
        elif m["close"]:
            if stack:
                stack.pop()
        elif problem is not None:
            continue
        elif m["num"] and not (m["real"] or m["exp"]) and len(m["num"].lstrip("-")) > MAX_JSON_DIGITS:
            digits = len(m["num"].lstrip("-"))
            problem = (
                m.start(),
                f"a whole number of {digits} digits; none that ugvhdl writes has more than {MAX_JSON_DIGITS} "
                f"({MAX_FORMAT_WIDTH} bits), so the file is damaged.",
            )
        elif m["key"] and stack and stack[-1] is not None:
            key = m["str"][1:-1]
            if "\\" in key:  # an escape: the key's own text
                try:
                    key = json.loads(m["str"])
                except ValueError:
                    continue
            seen = stack[-1]
            if key in seen:
                problem = (
                    m.start(),
                    f"the key {json.dumps(key)} is given twice in one object (first at line {seen[key]}); the file "
                    "is ambiguous, so it is damaged.",
                )
            else:
                lines, counted = lines + text.count("\n", counted, m.start()), m.start()
                seen[key] = lines
    return None, problem


def parse_json(text: str) -> Any:
    """The value of the JSON ``text``, else :class:`JSONTextError` at the line of the first mistake: not JSON,
    nested more than :data:`MAX_JSON_DEPTH` deep, a whole number of more than :data:`MAX_JSON_DIGITS` digits,
    or a key given twice in one object."""

    def at(pos: int) -> int:
        return text.count("\n", 0, pos) + 1

    deep, problem = _scan(text)
    if deep is not None:  # before json.loads, which would recurse that deep
        raise JSONTextError(at(deep[0]), deep[1])
    try:
        value = json.loads(text, parse_int=_whole)
    except json.JSONDecodeError as exc:
        raise JSONTextError(exc.lineno, f"the file is not valid JSON ({exc.msg}); it is damaged.") from None
    except _TooLong:
        pass  # the scan found it
    if problem is not None:
        raise JSONTextError(at(problem[0]), problem[1])
    return value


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
