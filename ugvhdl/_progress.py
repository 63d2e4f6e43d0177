"""Progress on the terminal: one status line rewritten in place, or plain lines in a log (CI)."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["StatusLine", "bar"]


def bar(done: int, total: int, width: int) -> str:
    """``[####----]``-style bar of ``done`` out of ``total``."""
    filled = width * done // total if total > 0 else 0
    return "[" + "#" * filled + "-" * (width - filled) + "]"


class StatusLine:
    """``show`` rewrites the status line (terminals only); ``log`` prints a line that stays, everywhere."""

    def __init__(self, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.stream = stream or sys.stderr  # None when the command was started with stderr closed (2>&-)
        self.tty = (self.stream is not None and self.stream.isatty()) if tty is None else tty
        self._open = False

    def show(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + text)
            self.stream.flush()
            self._open = True

    def log(self, text: str) -> None:
        if self.stream is None:
            return
        self.stream.write(("\r" if self.tty else "") + text + "\n")
        self.stream.flush()
        self._open = False

    def close(self) -> None:
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
