"""Several rates: a block may compute on every k-th sample only (``rate: 1/k``, ``phase: p``).

A block at rate 1/k computes (updates its state and its outputs) on the samples n with n mod k = p and holds
its outputs on the others, as System Generator's down-sample and zero-order-hold up-sample blocks do (thesis,
chapter 5.4). The controller still takes every sample: what changes is which blocks compute in it. This module
reads ``rate`` and ``phase`` from a block of the design file; the graph checks the connections between rates
(:mod:`ugvhdl.ir.rates`), the models skip the block's step (``Block.fixed_step``) and the hardware gates its
``valid`` strobe with a sample counter (``rtl.controller``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from ..errors import Location
from ._yaml import Node
from .schema import Context, describe, short

__all__ = ["EVERY_SAMPLE", "MAX_RATE_DIVISOR", "TRANSITIONS", "Rate", "check_rate"]

#: The largest k of ``rate: 1/k``: the sample counters of the hardware have at most 16 bits (at 0.1 s per
#: sample, 1/65536 is once in 1.8 hours).
MAX_RATE_DIVISOR = 65536
#: The words of an explicit rate transition on a connection (``{from: slow, transition: hold}``).
TRANSITIONS = ("hold", "sample")

_FRACTION = re.compile(r"\s*([0-9]+)\s*/\s*([0-9]+)\s*", re.ASCII)
_ORDINAL = {2: "second", 3: "third", 4: "fourth", 5: "fifth", 6: "sixth", 7: "seventh", 8: "eighth", 9: "ninth"}


@dataclass(frozen=True)
class Rate:
    """On which samples a block computes: those with ``n % every == phase`` (``every`` 1: all of them)."""

    every: int = 1
    phase: int = 0
    #: Where ``rate`` is written (None: the default, or a rate given in code).
    loc: Location | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not 1 <= self.every <= MAX_RATE_DIVISOR or not 0 <= self.phase < self.every:
            raise ValueError(f"A rate needs 1 <= every <= {MAX_RATE_DIVISOR} and 0 <= phase < every, not {self}.")

    @property
    def multirate(self) -> bool:
        """The block skips samples."""
        return self.every > 1

    def runs_on(self, sample: int) -> bool:
        return sample % self.every == self.phase

    def within(self, outer: Rate) -> Rate:
        """This rate of a block inside a subsystem that itself runs at ``outer``: the j-th sample the subsystem
        computes is n = outer.phase + j·outer.every, and the block computes on the j with j mod every = phase."""
        return Rate(self.every * outer.every, outer.phase + outer.every * self.phase, self.loc or outer.loc)

    def covers(self, other: Rate) -> bool:
        """Every sample ``other`` computes on is one this rate computes on too."""
        return other.every % self.every == 0 and other.phase % self.every == self.phase

    def text(self) -> str:
        """``every sample``, ``rate 1/3`` or ``rate 1/3, phase 1``, for messages."""
        if self.every == 1:
            return "every sample"
        return f"rate 1/{self.every}" + (f", phase {self.phase}" if self.phase else "")

    def to_json(self) -> dict[str, int]:
        return {"every": self.every, "phase": self.phase}


#: The rate of every block that says none, of the design's inputs and outputs and of the plant.
EVERY_SAMPLE = Rate()


def ordinal(k: int) -> str:
    """``third`` for 3, ``10th`` for 10: "every third sample"."""
    return _ORDINAL.get(k, f"{k}th")


def check_rate(rate: Node | None, phase: Node | None, ctx: Context, label: str) -> Rate:
    """The ``rate`` and ``phase`` of a block (``label``: "block 'slow'"), each mistake recorded in ``ctx``
    at its value; every sample when either is wrong (so that nothing else is reported because of it)."""
    every = 1 if rate is None else _every(rate, ctx, label)
    if phase is None:
        return Rate(every, 0, rate.loc if rate is not None else None) if every else EVERY_SAMPLE
    if every is None:
        return EVERY_SAMPLE  # the rate is wrong: its phase cannot be checked
    what = f"'phase' of {label}"
    v = phase.value
    if every == 1 and v == 0 and not isinstance(v, bool):  # the one phase of 1/1 (docs: 0 to k - 1)
        return EVERY_SAMPLE
    if every == 1:
        ctx.error(
            f"{what} needs a 'rate' 1/k with k above 1: a block that computes on every sample has no phase.",
            phase.loc,
        )
        return EVERY_SAMPLE
    if isinstance(v, bool) or not isinstance(v, int):
        ctx.error(f"{what} must be a whole number of samples from 0 to {every - 1}, not {describe(phase)}.", phase.loc)
        return EVERY_SAMPLE
    if not 0 <= v < every:
        ctx.error(
            f"{what} is {v}, but a block at rate 1/{every} computes on the samples n with n mod {every} = phase, "
            f"so its phase must be from 0 to {every - 1}.",
            phase.loc,
        )
        return EVERY_SAMPLE
    assert rate is not None
    return Rate(every, v, rate.loc)


def _no(ctx: Context, message: str, loc: Location) -> None:
    """Record the error; the rate is unknown."""
    ctx.error(message, loc)


def _every(node: Node, ctx: Context, label: str) -> int | None:
    """The k of ``rate: 1/k``, or None after recording why the value is not such a rate."""
    what = f"'rate' of {label}"
    v: Any = node.value
    rule = (
        f"a fraction 1/k with a whole number k from 1 to {MAX_RATE_DIVISOR} (the block computes on every k-th sample)"
    )
    if isinstance(v, str) and (m := _FRACTION.fullmatch(v)) is not None:
        if len(m.group(1)) > 9 or len(m.group(2)) > 9:
            return _no(ctx, f"{what} is {short(v.strip())}; it must be {rule}.", node.loc)
        num, den = int(m.group(1)), int(m.group(2))
        if den == 0:
            return _no(ctx, f"{what} is {num}/0, which divides by zero; it must be {rule}.", node.loc)
        if num == 0:
            return _no(ctx, f"{what} is 0/{den}: the block would never compute; it must be {rule}.", node.loc)
        if num != 1:
            if den % num == 0:
                hint = f"write 1/{den // num}"
            elif num > den:
                hint = "a block computes at most once per sample"
            else:
                hint = "a block computes on every k-th sample, so the rates are 1/k"
            return _no(ctx, f"{what} is {num}/{den}, but it must be {rule}; {hint}.", node.loc)
        if den > MAX_RATE_DIVISOR:
            return _no(
                ctx,
                f"{what} is 1/{den}, but k may be at most {MAX_RATE_DIVISOR} (the hardware's sample counter has "
                "at most 16 bits).",
                node.loc,
            )
        return den
    if isinstance(v, int) and not isinstance(v, bool):
        if v == 1:
            return 1
        if v > 1:
            return _no(
                ctx,
                f"{what} is {v}, but a block computes at most once per sample; for every {ordinal(v)} sample "
                f"write 1/{v}.",
                node.loc,
            )
        return _no(ctx, f"{what} must be {rule}, not {describe(node)}.", node.loc)
    if isinstance(v, float) and 1 / MAX_RATE_DIVISOR <= v < 1 and abs(1 / v - round(1 / v)) < 1e-9 / v:
        return _no(ctx, f"{what} must be written as a fraction: for {describe(node)} write 1/{round(1 / v)}.", node.loc)
    return _no(ctx, f"{what} must be {rule}, such as 1/10, not {describe(node)}.", node.loc)
