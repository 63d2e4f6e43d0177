"""User mistakes, reported with the place in the design file where they were made.

A :class:`DesignError` is always the user's to fix and is printed without a traceback as
``design.yaml:12:5: error: message``. Any other exception escaping ugvhdl is a bug in ugvhdl.

A :class:`DesignWarning` is a design that works, but probably not as its author meant (a constant that lost
most of its value when it was quantised); a :class:`DesignNote` says what a value was turned into (a gain per
second as the per-sample number the hardware uses). Both are printed like errors, with their own word
(``warning:``, ``note:``), and never change the exit code.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["DesignError", "DesignErrors", "DesignNote", "DesignWarning", "Location"]


@dataclass(frozen=True, order=True)
class Location:
    """A position in a source file; line and column count from 1."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


class DesignError(Exception):
    """One mistake in a design, with its location (or ``None`` when it has none in a file)."""

    def __init__(self, message: str, loc: Location | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.loc = loc

    def __str__(self) -> str:
        where = f"{self.loc}: " if self.loc is not None else ""
        return f"{where}error: {self.message}"


class DesignErrors(Exception):
    """Every mistake found in one pass, so that the user sees them all at once."""

    def __init__(self, errors: Iterable[DesignError]) -> None:
        self.errors = sorted(errors, key=lambda e: (e.loc is None, e.loc or Location("", 0, 0)))
        super().__init__("\n".join(str(e) for e in self.errors))


class DesignWarning:
    """A located remark on a design that does not stop it: printed as ``design.yaml:12:5: warning: message``."""

    KIND = "warning"

    def __init__(self, message: str, loc: Location | None = None) -> None:
        self.message = message
        self.loc = loc

    def __str__(self) -> str:
        where = f"{self.loc}: " if self.loc is not None else ""
        return f"{where}{self.KIND}: {self.message}"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and str(other) == str(self)

    def __hash__(self) -> int:
        return hash((type(self), str(self)))


class DesignNote(DesignWarning):
    """Information for the user to verify, not a suspected mistake: ``design.yaml:12:5: note: message``."""

    KIND = "note"
