"""Fixed-point formats, rounding and overflow modes, and the full-precision result rules.

A format describes how a raw two's-complement (or unsigned) integer maps to a real number:
``real = raw * 2**-frac``. The result rules here are shared by the integer model and the hardware, so that
the two cannot disagree about the width of anything.
"""

from __future__ import annotations

import enum
import functools
import math
import re
from dataclasses import dataclass

from ..limits import MAX_FORMAT_WIDTH

__all__ = ["MAX_USER_WIDTH", "Format", "FormatError", "Overflow", "Rounding"]

MAX_USER_WIDTH = MAX_FORMAT_WIDTH


class FormatError(ValueError):
    """A format or a value that does not fit a format; the message names both."""


class Rounding(enum.StrEnum):
    """How a resize drops fractional bits (see the package docstring for exact definitions)."""

    TRUNCATE = "truncate"  # toward -inf (floor)
    ROUND = "round"  # to nearest, halves away from zero
    CONVERGENT = "convergent"  # to nearest, halves to even

    @classmethod
    def cast(cls, value: Rounding | str) -> Rounding:
        """Accept a member or its text; anything else is a ValueError that lists the choices."""
        try:
            return cls(value)
        except ValueError:
            choices = ", ".join(m.value for m in cls)
            raise ValueError(f"Unknown rounding {value!r}; use one of {choices}.") from None


class Overflow(enum.StrEnum):
    """What a resize does with a value outside the destination range."""

    WRAP = "wrap"  # keep the low bits (two's complement modulo 2**width)
    SATURATE = "saturate"  # clamp to the nearest end of the range

    @classmethod
    def cast(cls, value: Overflow | str) -> Overflow:
        """Accept a member or its text; anything else is a ValueError that lists the choices."""
        try:
            return cls(value)
        except ValueError:
            choices = ", ".join(m.value for m in cls)
            raise ValueError(f"Unknown overflow mode {value!r}; use one of {choices}.") from None


# ASCII digits only ('\d' would take '١٢' and int() read it), and few enough of them for int().
_TEXT = re.compile(r"\s*([su])\s*([0-9]{1,6})\s*\.\s*(-?[0-9]{1,6})\s*", re.ASCII)


def _text(signed: object, width: object, frac: object) -> str:
    return f"{'s' if signed else 'u'}{width}.{frac}"


@dataclass(frozen=True)
class Format:
    """A fixed-point format: signedness, total width in bits and number of fractional bits.

    Intermediate formats (what add/sub/mul/neg/shift produce) may be wider than 64 bits and may have any
    ``frac``, even negative or larger than the width; formats that a user writes go through
    :meth:`user` or :meth:`parse`, which enforce ``1 <= width <= 64`` and ``0 <= frac <= width``.
    """

    signed: bool
    width: int
    frac: int

    def __post_init__(self) -> None:
        if not isinstance(self.signed, bool):
            raise TypeError(f"Format signedness must be a bool, not {self.signed!r}.")
        for name in ("width", "frac"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool):
                raise TypeError(f"Format {name} must be an int, not {v!r}.")
        if self.width < 1:
            raise FormatError(
                f"Format {_text(self.signed, self.width, self.frac)} has width {self.width}; "
                f"a width must be 1..{MAX_USER_WIDTH}."
            )

    # -- construction -----------------------------------------------------------------------------------

    @classmethod
    def user(cls, signed: bool, width: int, frac: int) -> Format:
        """A format a user may write: width 1..64 and frac 0..width, else FormatError."""
        text = _text(signed, width, frac)
        if not isinstance(width, int) or not 1 <= width <= MAX_USER_WIDTH:
            raise FormatError(f"Format {text} has width {width}; a width must be 1..{MAX_USER_WIDTH}.")
        if not isinstance(frac, int) or not 0 <= frac <= width:
            raise FormatError(f"Format {text} has {frac} fractional bits; frac must be 0..{width} (0..width).")
        return cls(bool(signed), width, frac)

    @classmethod
    def parse(cls, text: str) -> Format:
        """Parse the compact form ``s12.4`` (signed, 12 bits, 4 fractional) or ``u8.0``."""
        if isinstance(text, Format):
            return text
        m = _TEXT.fullmatch(text) if isinstance(text, str) else None
        if m is None:
            raise FormatError(
                f"Cannot read {text!r} as a fixed-point format; write s<width>.<frac> or "
                f"u<width>.<frac>, e.g. s12.4 or u8.0."
            )
        return cls.user(m.group(1) == "s", int(m.group(2)), int(m.group(3)))

    def __str__(self) -> str:
        return _text(self.signed, self.width, self.frac)

    # -- range ------------------------------------------------------------------------------------------

    @property
    def int_bits(self) -> int:
        """Bits left of the binary point (the sign bit included for signed formats)."""
        return self.width - self.frac

    @functools.cached_property
    def min_raw(self) -> int:
        return -(1 << (self.width - 1)) if self.signed else 0

    @functools.cached_property
    def max_raw(self) -> int:
        return (1 << (self.width - 1)) - 1 if self.signed else (1 << self.width) - 1

    @functools.cached_property
    def min_real(self) -> float:
        return math.ldexp(float(self.min_raw), -self.frac)

    @functools.cached_property
    def max_real(self) -> float:
        return math.ldexp(float(self.max_raw), -self.frac)

    @property
    def resolution(self) -> float:
        """The weight of one LSB, ``2**-frac``."""
        return math.ldexp(1.0, -self.frac)

    def contains_raw(self, raw: int) -> bool:
        """True if the raw integer is representable in this format."""
        return self.min_raw <= raw <= self.max_raw

    @property
    def _sint_bits(self) -> int:
        """Integer bits this format needs when held as a signed number (one more if unsigned)."""
        return self.int_bits + (0 if self.signed else 1)

    # -- full-precision result rules ----------------------------------------------------------------------

    def union(self, *others: Format) -> Format:
        """The smallest format that holds every value of this one and of ``others`` exactly (signed if any
        is): where a multiplexer or a comparison between them needs no rounding and cannot overflow."""
        fmts = (self, *others)
        signed = any(f.signed for f in fmts)
        frac = max(f.frac for f in fmts)
        ints = max(f.int_bits + (1 if signed and not f.signed else 0) for f in fmts)
        return Format(signed, max(1, ints + frac), frac)

    def add_result(self, other: Format) -> Format:
        """Format of ``self + other``: frac = max, int = max + 1 (unsigned only if both are)."""
        frac = max(self.frac, other.frac)
        if not self.signed and not other.signed:
            return Format(False, max(self.int_bits, other.int_bits) + 1 + frac, frac)
        return Format(True, max(self._sint_bits, other._sint_bits) + 1 + frac, frac)

    def sub_result(self, other: Format) -> Format:
        """Format of ``self - other``: always signed; frac = max, int = max + 1."""
        frac = max(self.frac, other.frac)
        if not self.signed and not other.signed:
            return Format(True, max(self.int_bits, other.int_bits) + 1 + frac, frac)
        return Format(True, max(self._sint_bits, other._sint_bits) + 1 + frac, frac)

    def mul_result(self, other: Format) -> Format:
        """Format of ``self * other``: width = sum of widths, frac = sum; signed if either is."""
        return Format(self.signed or other.signed, self.width + other.width, self.frac + other.frac)

    def neg_result(self) -> Format:
        """Format of ``-self``: signed, one bit wider."""
        return Format(True, self.width + 1, self.frac)

    def shift_result(self, n: int) -> Format:
        """Format of ``self * 2**n``: the same bits with the binary point moved (no hardware)."""
        if not isinstance(n, int) or isinstance(n, bool):
            raise TypeError(f"A shift amount must be an int, not {n!r}.")
        return Format(self.signed, self.width, self.frac - n)
