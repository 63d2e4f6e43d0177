"""Helpers of the signal blocks (switch, minmax, …): bringing two inputs to one format without loss."""

from __future__ import annotations

from ..fixed import Format
from ..ops import Val


def common_format(*formats: Format) -> Format:
    """The smallest format that holds every value of each of ``formats`` exactly (so a multiplexer or a
    comparison between them needs no rounding and can never overflow)."""
    signed = any(f.signed for f in formats)
    frac = max(f.frac for f in formats)
    ints = max(f.int_bits + (1 if signed and not f.signed else 0) for f in formats)
    return Format(signed, max(1, ints + frac), frac)


def aligned(v: Val, fmt: Format) -> Val:
    """``v`` in ``fmt``, which holds it exactly (wiring in the hardware: sign extension and zero fill)."""
    return v.resize(fmt)
