"""A small declarative schema for design files: fields that check located YAML nodes.

Every check appends to one error list instead of stopping, so that ``ugvhdl check`` shows all mistakes at
once. A field returns the checked Python value, or :data:`INVALID` after recording why it is wrong.

Messages name what they are about with ``what``, one of two styles that :func:`child` and :func:`item` extend:
a quoted path for the fixed structure of the file (``'plant.params'`` → ``'plant.params.M'``), or a phrase
for things the user named (``block 'planner'`` → ``'threshold' of block 'planner'``).
"""

from __future__ import annotations

import difflib
import math
import re
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import DesignError, Location
from ._yaml import Node

__all__ = [
    "INVALID",
    "Choice",
    "Context",
    "Field",
    "FormatRef",
    "Integer",
    "ListOf",
    "Number",
    "Record",
    "SignalRef",
    "Text",
    "check_format_text",
    "child",
    "closest",
    "describe",
    "did_you_mean",
    "gain_unit",
    "item",
    "one_of",
    "rate_text",
    "short",
]


class _Invalid:
    def __repr__(self) -> str:
        return "INVALID"


#: What a field returns for a value it rejected (the reason is in the context's errors already).
INVALID: Any = _Invalid()
_MISSING: Any = object()


@dataclass
class Context:
    """Where checking records its findings.

    ``formats`` resolves named formats for :class:`FormatRef`; a name whose definition was rejected maps to
    :data:`INVALID`, so that references to it are not reported a second time. ``sample_period`` (s) converts
    a rate given per second (``0.02 /s``) into the per-sample number the hardware uses; ``None`` when unknown.
    """

    errors: list[DesignError] = field(default_factory=list)
    formats: Mapping[str, Any] = field(default_factory=dict)
    sample_period: float | None = None

    def error(self, message: str, loc: Location | None) -> Any:
        self.errors.append(DesignError(message, loc))
        return INVALID


# --- naming things in messages -----------------------------------------------------------------------------

_PATH = re.compile(r"'([A-Za-z0-9_.\[\]]+)'")
_KEYED = re.compile(r"'([A-Za-z0-9_]+)'( of .+)")


def child(what: str, key: str) -> str:
    """The name of entry ``key`` of the mapping called ``what``."""
    if what in ("", "the design"):
        return f"'{key}'"
    m = _PATH.fullmatch(what)
    if m:
        return f"'{m.group(1)}.{key}'"
    return f"'{key}' of {what}"


def item(what: str, index: int) -> str:
    """The name of item ``index`` (from 0) of the list called ``what``."""
    m = _PATH.fullmatch(what) or _KEYED.fullmatch(what)
    if m:
        return f"'{m.group(1)}[{index}]'" + (m.group(2) if m.re is _KEYED else "")
    return f"item {index} of {what}"


def short(text: str) -> str:
    """A user's text for quoting in a one-line message: newlines shown as \\n, long texts cut."""
    shown = text.replace("\n", "\\n")
    return shown if len(shown) <= 60 else shown[:56] + " ..."


def describe(node: Node) -> str:
    """The value of a node as a message shows it: ``the text 'abc'``, ``a list``, ``nothing``, ``-1.5``."""
    v = node.value
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, list):
        return "a list"
    if v is None:
        return "nothing"
    if isinstance(v, bool):
        written = f" (YAML 1.1 reads {node.text} as {str(v).lower()}; quote it if it is text)"
        return f"the boolean {str(v).lower()}" + (written if node.text not in (None, "true", "false") else "")
    if isinstance(v, str):
        return f"the text '{short(v)}'"
    return node.text if node.text is not None and not node.quoted else f"{v!r}"


def one_of(options: Sequence[str], quote: bool = True, word: str = "or") -> str:
    """``'a', 'b' or 'c'``."""
    items = [f"'{o}'" if quote else o for o in options]
    if len(items) <= 1:
        return "".join(items)
    return f"{', '.join(items[:-1])} {word} {items[-1]}"


def closest(word: str, options: Sequence[str], prefer: Sequence[str] = ()) -> str | None:
    """The option closest to ``word`` (searching ``prefer`` first; case differences count as close)."""
    for pool in (list(prefer), list(options)):
        close = difflib.get_close_matches(word, pool, n=1, cutoff=0.6)
        if close:
            return close[0]
        lower = {o.lower(): o for o in pool}
        if word.lower() in lower:
            return lower[word.lower()]
        prefixed = [o for o in pool if len(word) >= 2 and o.lower().startswith(word.lower())]
        if len(prefixed) == 1:
            return prefixed[0]
    return None


def did_you_mean(word: str, options: Sequence[str], prefer: Sequence[str] = ()) -> str:
    """``"; did you mean 'x'?"`` for the closest option, or ``"."`` when none is close."""
    guess = closest(word, options, prefer)
    return f"; did you mean '{guess}'?" if guess is not None else "."


# --- fields --------------------------------------------------------------------------------------------------


class Field(ABC):
    """Base of all fields: ``required`` fields must be present; others take ``default``."""

    def __init__(self, *, required: bool = True, default: Any = _MISSING) -> None:
        self.required = required and default is _MISSING
        self.default = None if default is _MISSING else default

    @abstractmethod
    def check(self, node: Node, ctx: Context, what: str) -> Any:
        """The checked value, or :data:`INVALID` after recording why it is wrong."""


_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
#: Units of a rate (a gain per unit of time: times the sample period) and of a derivative gain (a time: divided by
#: it), converted with the design's sample period.
_RATE_UNITS = ("/s",)
_DERIVATIVE_UNITS = ("s",)
# re.ASCII: '\d' and '\s' would also match other scripts' digits and spaces, which float() then reads ('٣٠').
_QUANTITY = re.compile(r"\s*([-+]?(?:\d[\d_]*\.?[\d_]*|\.\d[\d_]*)(?:[eE][-+]?\d+)?)\s*(/?[A-Za-z°]+)\s*", re.ASCII)
_NUMBER_TEXT = re.compile(r"[-+]?(?:\d[\d_]*\.?[\d_]*|\.\d[\d_]*)(?:[eE][-+]?\d+)?", re.ASCII)


def yaml11_float(text: str) -> str:
    """A spelling of the number ``text`` that YAML 1.1 reads as a float: a decimal point, a signed exponent."""
    m = re.fullmatch(r"([-+]?)(\d[\d_]*)?(?:\.([\d_]*))?(?:[eE]([-+]?)(\d+))?", text.strip(), re.ASCII)
    assert m is not None
    sign, whole, frac, esign, exp = m.groups()
    out = f"{sign}{whole or '0'}.{frac or '0'}"
    if exp is not None:
        out += f"e{esign or '+'}{exp}"
    return out


def _digits_hint(text: str) -> str:
    """A hint for a text with digits of another script ('١٢'), which a design file does not take as numbers."""
    return "; write its digits as ASCII 0-9" if any(c.isdigit() and not c.isascii() for c in text) else ""


def _number_hint(node: Node) -> str:
    """Why a text that looks like a number is text, and how to write it."""
    v = node.value
    if isinstance(v, str) and _digits_hint(v):
        return _digits_hint(v)
    if not isinstance(v, str) or not _NUMBER_TEXT.fullmatch(v.strip()):
        return ""
    if node.quoted:
        return "; remove the quotes to make it a number"
    return f"; YAML 1.1 reads {v} as text, so write it as {yaml11_float(v)}"


def rate_text(text: str) -> bool:
    """Whether ``text`` is a rate with its unit (``0.02 /s``), which :class:`Number` converts per sample."""
    return gain_unit(text) == "/s"


def gain_unit(text: str) -> str | None:
    """The time unit of a gain written with one: ``'/s'`` (``0.02 /s``, times the sample period), ``'s'``
    (``0.1 s``, a derivative gain: divided by it), else None."""
    m = _QUANTITY.fullmatch(text)
    if m is None or m.group(2) not in (*_RATE_UNITS, *_DERIVATIVE_UNITS):
        return None
    return m.group(2)


class Number(Field):
    """A real number; ``angle=True`` also takes ``"30 deg"`` or ``"0.5 rad"`` and gives radians.

    ``rate=True`` is a gain per sample that may also be given per second, ``"0.02 /s"``: it is multiplied by
    the sample period (so that the design keeps its behaviour in time when the sample period changes).
    ``derivative=True`` is a gain on a difference of two samples that may also be given in seconds, ``"0.1 s"``
    (a derivative gain kd·de/dt ≈ kd·Δe/T): it is divided by the sample period.
    ``positive`` rejects zero and below; ``minimum``/``maximum`` are inclusive, ``below`` is a strict bound.
    """

    def __init__(
        self,
        *,
        positive: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
        below: float | None = None,
        angle: bool = False,
        rate: bool = False,
        derivative: bool = False,
        **kw: Any,
    ) -> None:
        super().__init__(**kw)
        self.positive, self.minimum, self.maximum, self.below = positive, minimum, maximum, below
        self.angle, self.rate, self.derivative = angle, rate, derivative

    def _show(self, v: float) -> str:
        if self.angle:
            return f"{math.degrees(v):g} deg ({v:.6g} rad)"
        return f"{v:g}"

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        v = node.value
        quantity = _QUANTITY.fullmatch(v) if isinstance(v, str) and not _NUMBER_TEXT.fullmatch(v.strip()) else None
        if quantity is not None:
            number, unit = quantity.groups()
            if self.rate or self.derivative:
                v = self._per_sample(number, unit, ctx, what, node.loc, derivative=self.derivative)
                if v is INVALID:
                    return v
            elif not self.angle:
                return ctx.error(
                    f"{what} must be a plain number, not the text '{v}'; only angles ('30 deg') and integral gains "
                    "('0.02 /s') take a unit.",
                    node.loc,
                )
            elif unit not in _UNITS:
                guess = closest(unit, list(_UNITS))
                hint = f"; did you mean '{number} {guess}'?" if guess is not None else "."
                return ctx.error(
                    f"{what} has the unknown unit '{unit}': an angle is in 'deg' or 'rad' (a plain number is in "
                    f"radians){hint}",
                    node.loc,
                )
            else:
                v = float(number.replace("_", "")) * _UNITS[unit]
        elif isinstance(v, bool) or not isinstance(v, int | float):
            expected = "an angle (a number in radians, or such as '30 deg')" if self.angle else "a number"
            if self.rate:
                expected = "a number (per sample, or per second such as '0.02 /s')"
            if self.derivative:
                expected = "a number (per sample, or in seconds such as '0.1 s')"
            return ctx.error(f"{what} must be {expected}, not {describe(node)}{_number_hint(node)}.", node.loc)
        try:
            v = float(v)
        except OverflowError:  # an integer with hundreds of digits
            v = math.inf
        shown = short(node.text) if node.text is not None else f"{v:g}"
        if not math.isfinite(v):
            return ctx.error(f"{what} must be a finite number, not {shown}.", node.loc)
        if self.positive and v <= 0:
            return ctx.error(f"{what} must be positive, not {shown}.", node.loc)
        if self.minimum is not None and v < self.minimum:
            return ctx.error(f"{what} must be at least {self._show(self.minimum)}, not {shown}.", node.loc)
        if self.maximum is not None and v > self.maximum:
            return ctx.error(f"{what} must be at most {self._show(self.maximum)}, not {shown}.", node.loc)
        if self.below is not None and v >= self.below:
            return ctx.error(f"{what} must be below {self._show(self.below)}, not {shown}.", node.loc)
        return v

    @staticmethod
    def _per_sample(number: str, unit: str, ctx: Context, what: str, loc: Location, derivative: bool = False) -> Any:
        """A rate (``0.02 /s``) or a derivative gain (``0.1 s``) written with its unit, as the number per sample,
        or INVALID."""
        units = _DERIVATIVE_UNITS if derivative else _RATE_UNITS
        if unit not in units:
            guess = closest(unit, list(units))
            hint = f"; did you mean '{number} {guess}'?" if guess is not None else "."
            kind = "a derivative gain is in seconds ('s')" if derivative else "a gain is per second ('/s')"
            return ctx.error(
                f"{what} has the unknown unit '{unit}': {kind} or, as a plain number, per sample{hint}",
                loc,
            )
        if ctx.sample_period is None:
            if ctx.errors:  # the sample period is wrong or missing, and that is reported already
                return INVALID
            return ctx.error(f"{what} is per second, but the design has no sample period to convert it with.", loc)
        if derivative:
            return float(number.replace("_", "")) / ctx.sample_period
        return float(number.replace("_", "")) * ctx.sample_period


class Integer(Field):
    """A whole number, optionally within ``minimum``..``maximum``."""

    def __init__(self, *, minimum: int | None = None, maximum: int | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.minimum, self.maximum = minimum, maximum

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        v = node.value
        if isinstance(v, bool) or not isinstance(v, int):
            return ctx.error(f"{what} must be a whole number, not {describe(node)}{_number_hint(node)}.", node.loc)
        lo, hi = self.minimum, self.maximum
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            if lo is not None and hi is not None:
                bound = f"from {lo} to {hi}"
            else:
                bound = f"at least {lo}" if lo is not None else f"at most {hi}"
            return ctx.error(f"{what} must be {bound}, not {v}.", node.loc)
        return v


NAME_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
NAME_RULE = "letters, digits and '_', not starting with a digit"


class Text(Field):
    """A string; ``name=True`` restricts it to an identifier (it becomes a Verilog/Amaranth name)."""

    def __init__(self, *, name: bool = False, **kw: Any) -> None:
        super().__init__(**kw)
        self.name = name

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, str):
            expected = f"a name ({NAME_RULE})" if self.name else "text"
            return ctx.error(f"{what} must be {expected}, not {describe(node)}.", node.loc)
        if self.name and not NAME_PATTERN.fullmatch(node.value):
            return ctx.error(f"{what} must be a name ({NAME_RULE}), not {describe(node)}.", node.loc)
        return node.value


class Choice(Field):
    def __init__(self, *options: str, **kw: Any) -> None:
        super().__init__(**kw)
        self.options = list(options)

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        v = node.value
        if not isinstance(v, str) or v not in self.options:
            hint = did_you_mean(v, self.options) if isinstance(v, str) else "."
            return ctx.error(f"{what} must be {one_of(self.options)}, not {describe(node)}{hint}", node.loc)
        return v


_FORMAT_TEXT = re.compile(r"\s*([su])\s*([0-9]+)\s*\.\s*(-?[0-9]+)\s*", re.ASCII)  # ASCII digits only


def check_format_text(text: str, ctx: Context, what: str, loc: Location) -> Any:
    """A format written as ``s12.4``/``u8.0``, with width 1..64 and 0 <= frac <= width, or an error."""
    from ..fixed import MAX_USER_WIDTH, Format

    m = _FORMAT_TEXT.fullmatch(text)
    if m is None:
        return ctx.error(
            f"{what} must be a fixed-point format such as 's12.4' (signed, 12 bits, 4 of them fractional) "
            f"or 'u8.0' (unsigned), not the text '{short(text)}'{_digits_hint(text)}.",
            loc,
        )
    if len(m.group(2)) > 6 or len(m.group(3)) > 7:  # no format is that wide, and int() refuses 4300 digits
        spelled = short(f"{m.group(1)}{m.group(2)}.{m.group(3)}")
        return ctx.error(f"{what} is {spelled}; a width must be 1 to {MAX_USER_WIDTH} bits.", loc)
    signed, width, frac = m.group(1) == "s", int(m.group(2)), int(m.group(3))
    spelled = f"{m.group(1)}{width}.{frac}"
    if not 1 <= width <= MAX_USER_WIDTH:
        return ctx.error(f"{what} is {spelled}, {width} bits wide; a width must be 1 to {MAX_USER_WIDTH} bits.", loc)
    if not 0 <= frac <= width:
        return ctx.error(
            f"{what} is {spelled}, with {frac} fractional bits in {width} bits; "
            f"the fractional bits must be 0 to {width}.",
            loc,
        )
    return Format.user(signed, width, frac)


class FormatRef(Field):
    """A fixed-point format: the name of one in ``formats:`` or an inline text such as ``s12.4``."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        v = node.value
        if not isinstance(v, str):
            return ctx.error(
                f"{what} must name a format (such as 'position') or write one (such as 's12.4'), not {describe(node)}.",
                node.loc,
            )
        if v in ctx.formats:
            return ctx.formats[v]  # INVALID if its definition was wrong: that is reported there
        if _FORMAT_TEXT.fullmatch(v):
            return check_format_text(v, ctx, what, node.loc)
        names = sorted(n for n in ctx.formats if NAME_PATTERN.fullmatch(n))
        hint = did_you_mean(v, names)
        if hint == ".":
            known = f"the design defines {one_of(names, word='and')}" if names else "the design defines no formats"
            hint = f"; {known}, or write one such as 's12.4'."
        return ctx.error(f"{what} names the unknown format '{short(v)}'{hint}", node.loc)


class SignalRef(Field):
    """A connection source: an input port name, ``block`` (its only output) or ``block.port``.

    Only the spelling is checked here; whether the signal exists is checked once all blocks are known.
    """

    _SIG = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")  # several dots: inside subsystems

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, str) or not self._SIG.fullmatch(node.value):
            return ctx.error(
                f"{what} must name a signal: an input such as 'x', a block with one output such as 'dx', "
                f"or a block's output such as 'planner.x_sp'; not {describe(node)}.",
                node.loc,
            )
        return node.value


class ListOf(Field):
    def __init__(self, item_field: Field, *, min_length: int = 0, **kw: Any) -> None:
        super().__init__(**kw)
        self.item, self.min_length = item_field, min_length

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, list):
            return ctx.error(f"{what} must be a list, not {describe(node)}.", node.loc)
        if len(node.value) < self.min_length:
            return ctx.error(f"{what} must not be empty.", node.loc)
        out = [self.item.check(n, ctx, item(what, i)) for i, n in enumerate(node.value)]
        return INVALID if any(v is INVALID for v in out) else out


class Record(Field):
    """A mapping with known keys.

    An unknown key is reported with a 'did you mean' that prefers the required keys that are missing; a
    required key that the suggestion names is then not reported as missing as well (one typo, one error).
    ``refuse`` maps keys that are not allowed to the reason (said instead of 'unknown key').
    """

    def __init__(
        self,
        fields: Mapping[str, Field],
        *,
        expected: str = "a mapping",
        key_noun: str = "key",
        refuse: Mapping[str, str] | None = None,
        **kw: Any,
    ) -> None:
        super().__init__(**kw)
        self.fields = dict(fields)
        self.expected = expected
        self.key_noun = key_noun
        self.refuse = dict(refuse or {})

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, dict):
            return ctx.error(f"{what} must be {self.expected}, not {describe(node)}.", node.loc)
        return self.check_keys(node, ctx, what, self.fields)

    def check_keys(self, node: Node, ctx: Context, what: str, fields: Mapping[str, Field]) -> Any:
        """Check the entries of ``node`` against ``fields``: the checked values, or INVALID."""
        out, bad = self.check_entries(node, ctx, what, fields)
        if bad:
            return INVALID
        return out

    def check_entries(
        self, node: Node, ctx: Context, what: str, fields: Mapping[str, Field]
    ) -> tuple[dict[str, Any], bool]:
        """Like :meth:`check_keys`, but returns what was checked (INVALID entries included) and whether any
        entry was wrong, for callers that go on with the valid parts."""
        out: dict[str, Any] = {}
        bad = False
        noun = self.key_noun
        missing = [k for k, f in fields.items() if f.required and k not in node.value]
        suggested: set[str] = set()
        for key in node.value:
            if key in fields:
                continue
            bad = True
            if key in self.refuse:
                ctx.error(self.refuse[key], node.key_locs[key])
                continue
            guess = closest(key, list(fields), prefer=missing)
            if guess is not None:
                hint = f"; did you mean '{guess}'?"
                suggested.add(guess)
            else:
                hint = f"; the {noun}s are {one_of(list(fields), word='and')}." if len(fields) <= 20 else "."
            where = f"unknown top-level {noun}" if what == "the design" else f"unknown {noun}"
            place = "" if what == "the design" else f" in {what}"
            ctx.error(f"{where} '{key}'{place}{hint}", node.key_locs[key])
        for key, f in fields.items():
            if key in node.value:
                v = f.check(node.value[key], ctx, child(what, key))
                bad |= v is INVALID
                out[key] = v
            elif f.required:
                if key not in suggested:
                    ctx.error(f"{what} is missing the required {noun} '{key}'.", node.where)
                bad = True
            else:
                out[key] = f.default
        return out, bad
