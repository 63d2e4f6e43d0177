"""The Amaranth side: a fixed-point shape (:class:`Fixed`) and value (:class:`FixedValue`).

In the spirit of Amaranth RFC 41. Every operator builds exactly the arithmetic of the integer model in
:mod:`ugvhdl.fixed.model` (same result formats, same rounding formulas), so the two can be compared bit for
bit. Python numbers never enter the arithmetic implicitly: a real constant is quantised explicitly with
``Fixed(fmt).const(x)``.
"""

from __future__ import annotations

from typing import Any

from amaranth.hdl import Cat, Const, Mux, Shape, ShapeCastable, Value, ValueCastable, signed, unsigned

from .format import Format, FormatError, Overflow, Rounding
from .model import quantize_constant

__all__ = ["Fixed", "FixedValue", "add_or_sub", "negate_if", "select"]


def _shape(fmt: Format) -> Shape:
    return signed(fmt.width) if fmt.signed else unsigned(fmt.width)


def _fit(v: Value, width: int, is_signed: bool) -> Value:
    """``v`` (exact in its own signedness) as exactly ``width`` bits: truncate, or sign/zero-extend."""
    n = len(v)
    if n == width and v.shape().signed == is_signed:
        return v  # already so: no slice and no cast (each is an operation in the simulator)
    if n == 0:
        out: Value = Const(0, width)
    elif n >= width:
        out = v[:width]
    elif v.shape().signed:
        # Sign extension as one operation (an "or" with a wider signed zero) rather than a concatenation of
        # copies of the sign bit, which Amaranth's simulator evaluates bit by bit.
        out = v | Const(0, signed(width))
    else:
        out = Cat(v, Const(0, width - n))
    return out.as_signed() if is_signed else out.as_unsigned()


def _as_signed_exact(v: Value) -> Value:
    """``v`` as a signed value with the same numeric value (an unsigned value gains a zero MSB)."""
    if v.shape().signed:
        return v
    return Cat(v, Const(0, 1)).as_signed()


def _float_error(what: str, other: Any, fmt: Format) -> TypeError:
    return TypeError(
        f"Cannot {what} a Python {type(other).__name__} ({other!r}) and a FixedValue {fmt}; floats never "
        f"enter fixed-point hardware implicitly: quantise it first, e.g. "
        f"Fixed(Format.parse('{fmt}')).const({other!r})."
    )


class Fixed(ShapeCastable):
    """The shape of a fixed-point signal: ``Signal(Fixed(fmt))`` is a :class:`FixedValue`.

    Constants (``init=``, ``ctx.set``) are raw ints (the bit pattern's integer value), Python floats (the real
    value, quantised with round-half-away-from-zero; FormatError if out of range) or a constant FixedValue of
    the same format. In the simulator, ``ctx.get`` of a FixedValue gives the raw int.
    """

    def __init__(self, fmt: Format | str) -> None:
        # The attribute is ``fmt``, not ``format``: ShapeCastable.format() is Amaranth's printing hook.
        self.fmt = Format.parse(fmt) if isinstance(fmt, str) else fmt
        if not isinstance(self.fmt, Format):
            raise TypeError(f"Fixed() takes a Format, not {fmt!r}.")

    def as_shape(self) -> Shape:
        return _shape(self.fmt)

    def __call__(self, value: Any) -> FixedValue:
        return FixedValue(self.fmt, value)

    def const(self, init: Any, rounding: Rounding = Rounding.ROUND) -> FixedValue:
        """A constant of this format from a raw int, a real float (quantised) or a constant FixedValue."""
        fmt = self.fmt
        if init is None:
            raw = 0
        elif isinstance(init, FixedValue):
            if init.format != fmt:
                raise TypeError(f"A constant of format {init.format} cannot initialise a format {fmt}.")
            return init
        elif isinstance(init, bool):
            raise TypeError(f"A constant for format {fmt} must be a raw int or a real float, not {init!r}.")
        elif isinstance(init, int):
            if not fmt.contains_raw(init):
                raise FormatError(f"Raw constant {init} does not fit format {fmt} ({fmt.min_raw}..{fmt.max_raw}).")
            raw = init
        elif isinstance(init, float):
            raw, _ = quantize_constant(init, fmt, rounding)
        else:
            raise TypeError(f"A constant for format {fmt} must be a raw int or a real float, not {init!r}.")
        return FixedValue(fmt, Const(raw, _shape(fmt)))

    def from_bits(self, raw: int) -> int:
        """The raw integer (sign-extended for signed formats) of a bit pattern."""
        fmt = self.fmt
        raw &= (1 << fmt.width) - 1
        if fmt.signed and raw >> (fmt.width - 1):
            raw -= 1 << fmt.width
        return raw

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Fixed) and other.fmt == self.fmt

    def __hash__(self) -> int:
        return hash((Fixed, self.fmt))

    def __repr__(self) -> str:
        return f"Fixed({self.fmt})"


class FixedValue(ValueCastable):
    """A fixed-point value in hardware: a raw Amaranth value plus its :class:`Format`."""

    def __init__(self, fmt: Format | str, value: Any) -> None:
        fmt = Format.parse(fmt) if isinstance(fmt, str) else fmt
        if isinstance(value, FixedValue):
            raise TypeError(
                f"FixedValue() wraps a raw value; a FixedValue {value.format} is already fixed point "
                f"(use .resize() to change its format)."
            )
        if isinstance(value, float):
            raise _float_error("wrap", value, fmt)
        if isinstance(value, int) and not isinstance(value, bool):
            if not fmt.contains_raw(value):
                raise FormatError(f"Raw constant {value} does not fit format {fmt} ({fmt.min_raw}..{fmt.max_raw}).")
            v = Const(value, _shape(fmt))
        else:
            v = Value.cast(value)
            if len(v) != fmt.width:
                raise TypeError(
                    f"A FixedValue of format {fmt} needs a {fmt.width}-bit raw value, not {len(v)} bits ({v!r})."
                )
            if v.shape() != _shape(fmt):
                if isinstance(v, Const):
                    v = Const(Fixed(fmt).from_bits(v.value), _shape(fmt))
                else:
                    v = v.as_signed() if fmt.signed else v.as_unsigned()
        self._format = fmt
        self._raw = v

    @property
    def format(self) -> Format:
        return self._format

    @property
    def raw(self) -> Value:
        return self._raw

    def shape(self) -> Fixed:
        return Fixed(self._format)

    def as_value(self) -> Value:
        return self._raw

    def __repr__(self) -> str:
        return f"(fixed {self._format} {self._raw!r})"

    def __bool__(self) -> bool:
        raise TypeError("A FixedValue cannot be used as a Python bool (compare in hardware or use Mux).")

    __hash__ = None  # type: ignore[assignment]  # == builds hardware, as for Amaranth values

    # -- arithmetic ------------------------------------------------------------------------------------

    def _other(self, other: Any, what: str) -> FixedValue:
        if isinstance(other, FixedValue):
            return other
        if isinstance(other, (float, int)) and not isinstance(other, bool):
            raise _float_error(what, other, self._format)
        raise TypeError(f"Cannot {what} a FixedValue {self._format} and {other!r}; both operands must be FixedValues.")

    def _aligned(self, other: FixedValue, frac: int, as_signed: bool) -> tuple[Value, Value]:
        da, db = frac - self._format.frac, frac - other._format.frac
        a = self._raw.shift_left(da) if da else self._raw
        b = other._raw.shift_left(db) if db else other._raw
        if as_signed:
            a, b = _as_signed_exact(a), _as_signed_exact(b)
        return a, b

    def __add__(self, other: Any) -> FixedValue:
        other = self._other(other, "add")
        r = self._format.add_result(other._format)
        a, b = self._aligned(other, r.frac, r.signed)
        return FixedValue(r, _fit(a + b, r.width, r.signed))

    def __radd__(self, other: Any) -> FixedValue:
        return self._other(other, "add") + self

    def __sub__(self, other: Any) -> FixedValue:
        other = self._other(other, "subtract")
        r = self._format.sub_result(other._format)
        a, b = self._aligned(other, r.frac, True)
        return FixedValue(r, _fit(a - b, r.width, True))

    def __rsub__(self, other: Any) -> FixedValue:
        return self._other(other, "subtract") - self

    def __mul__(self, other: Any) -> FixedValue:
        other = self._other(other, "multiply")
        r = self._format.mul_result(other._format)
        a, b = self._raw, other._raw
        if r.signed:
            a, b = _as_signed_exact(a), _as_signed_exact(b)
        return FixedValue(r, _fit(a * b, r.width, r.signed))

    def __rmul__(self, other: Any) -> FixedValue:
        return self._other(other, "multiply") * self

    def __neg__(self) -> FixedValue:
        r = self._format.neg_result()
        return FixedValue(r, _fit(-_as_signed_exact(self._raw), r.width, True))

    def __pos__(self) -> FixedValue:
        return self

    def shift(self, n: int) -> FixedValue:
        """``self * 2**n``: the same bits with the binary point moved (no hardware)."""
        return FixedValue(self._format.shift_result(n), self._raw)

    # -- comparisons (1-bit results) ---------------------------------------------------------------------

    def _compare(self, other: Any, op: str) -> Value:
        other = self._other(other, "compare")
        frac = max(self._format.frac, other._format.frac)
        mixed = self._format.signed != other._format.signed
        a, b = self._aligned(other, frac, mixed)
        return {
            "<": a < b,
            "<=": a <= b,
            "==": a == b,
            "!=": a != b,
            ">": a > b,
            ">=": a >= b,
        }[op]

    def __lt__(self, other: Any) -> Value:
        return self._compare(other, "<")

    def __le__(self, other: Any) -> Value:
        return self._compare(other, "<=")

    def __eq__(self, other: Any) -> Value:  # type: ignore[override]
        return self._compare(other, "==")

    def __ne__(self, other: Any) -> Value:  # type: ignore[override]
        return self._compare(other, "!=")

    def __gt__(self, other: Any) -> Value:
        return self._compare(other, ">")

    def __ge__(self, other: Any) -> Value:
        return self._compare(other, ">=")

    # -- resize ------------------------------------------------------------------------------------------

    def _quantized(self, dst: Format, rounding: Rounding) -> Value:
        """The rounded raw at ``dst.frac``, exact and wide enough (the model's ``_quantize_raw``)."""
        rounding = Rounding.cast(rounding)
        x = self._raw
        d = self._format.frac - dst.frac
        if d == 0:
            return x
        if d < 0:
            return x.shift_left(-d)
        if rounding is Rounding.TRUNCATE:
            return x.shift_right(d)
        is_signed = self._format.signed
        half = 1 << (d - 1)
        if rounding is Rounding.ROUND:
            # x + half - [x < 0]  ==  x + (half - 1) + [x >= 0]
            terms = [x, ~x[-1]] if is_signed else [x, Const(1, 1)]
        else:
            # x + (half - 1) + bit d of x (bit d beyond the MSB is the sign, or 0 if unsigned)
            if d < len(x):
                lsb = x[d]
            else:
                lsb = x[-1] if is_signed else Const(0, 1)
            terms = [x, lsb]
        if half > 1:
            terms.append(Const(half - 1))
        t = terms[0]
        for term in terms[1:]:
            t = t + term
        return t.shift_right(d)

    @staticmethod
    def _overflow_of(q: Value, dst: Format) -> Value:
        """1 if the exact ``q`` lies outside the raw range of ``dst`` (checked on the high bits)."""
        w, qw, qs = dst.width, len(q), q.shape().signed
        if dst.signed:
            if qs:
                if qw <= w:
                    return Const(0, 1)
                top = q[w - 1 :]
                return top.any() & ~top.all()
            return q[w - 1 :].any() if qw >= w else Const(0, 1)
        if qw > w:
            return q[w:].any()
        return q[-1] if qs else Const(0, 1)

    def overflows(self, fmt: Format | str, rounding: Rounding = Rounding.TRUNCATE) -> Value:
        """1-bit value: the resize to ``fmt`` with this rounding leaves its range (before wrap/saturate)."""
        fmt = Format.parse(fmt) if isinstance(fmt, str) else fmt
        return self._overflow_of(self._quantized(fmt, rounding), fmt)

    def resize(
        self,
        fmt: Format | str,
        rounding: Rounding = Rounding.TRUNCATE,
        overflow: Overflow = Overflow.WRAP,
    ) -> FixedValue:
        """This value in ``fmt``: round the dropped fractional bits, then wrap or saturate."""
        fmt = Format.parse(fmt) if isinstance(fmt, str) else fmt
        overflow = Overflow.cast(overflow)
        q = self._quantized(fmt, rounding)
        wrapped = _fit(q, fmt.width, fmt.signed)
        if overflow is Overflow.WRAP:
            return FixedValue(fmt, wrapped)
        ovf = self._overflow_of(q, fmt)
        if isinstance(ovf, Const) and ovf.value == 0:
            return FixedValue(fmt, wrapped)
        shape = _shape(fmt)
        negative = q[-1] if q.shape().signed else Const(0, 1)
        limit = Mux(negative, Const(fmt.min_raw, shape), Const(fmt.max_raw, shape))
        return FixedValue(fmt, _fit(Mux(ovf, limit, wrapped), fmt.width, fmt.signed))

    # -- assignment ----------------------------------------------------------------------------------------

    def eq(self, other: Any) -> Any:
        """Assign a FixedValue of exactly this format (resize first otherwise)."""
        if isinstance(other, FixedValue):
            if other.format != self._format:
                raise TypeError(
                    f"Cannot assign a FixedValue {other.format} to a FixedValue {self._format}; the formats "
                    f"must match exactly: resize it first, e.g. value.resize(Format.parse('{self._format}'), "
                    f"rounding, overflow)."
                )
            return self._raw.eq(other._raw)
        if isinstance(other, float):
            raise _float_error("assign", other, self._format)
        raise TypeError(
            f"Cannot assign {other!r} to a FixedValue {self._format}; assign a FixedValue of the same "
            f"format (a constant: Fixed(fmt).const(x))."
        )


def select(cond: Any, a: FixedValue, b: FixedValue) -> FixedValue:
    """``a`` if ``cond`` else ``b`` (a Mux); both must have exactly the same format."""
    if not isinstance(a, FixedValue) or not isinstance(b, FixedValue):
        raise TypeError("select() takes two FixedValues; quantise constants with Fixed(fmt).const(x).")
    if a.format != b.format:
        raise TypeError(
            f"select() needs two FixedValues of the same format, not {a.format} and {b.format}; resize one."
        )
    return FixedValue(a.format, _fit(Mux(cond, a.raw, b.raw), a.format.width, a.format.signed))


def add_or_sub(a: FixedValue, b: FixedValue, subtract: Value) -> FixedValue:
    """``a - b`` where the bit ``subtract`` is high, else ``a + b``, in the format of the difference (the same
    integers as ``select(subtract, a - b, a + b)`` where both have that format): one carry chain.

    Written ``{a, 1} + {b XOR subtract, subtract}``, the low bit pair carrying ``subtract`` into the chain (the
    carry-in yosys does not infer from ``a + (b ^ m) + subtract``, which it maps as two adders): yosys maps it to
    one LUT per bit (``a``, ``b``, ``subtract``) in front of one carry chain, where a multiplexer of a sum and a
    difference maps to two chains and a LUT that chooses between them."""
    r = a._format.sub_result(b._format)
    w = r.width
    x, y = a._aligned(b, r.frac, True)
    x, y = _fit(x, w, True).as_unsigned(), _fit(y, w, True).as_unsigned()
    sub = Value.cast(subtract)
    if len(sub) != 1:
        raise ValueError(f"add_or_sub() needs a one-bit subtract signal, not one of {len(sub)} bits.")
    total = Cat(Const(1, 1), x) + Cat(sub, (y ^ sub.replicate(w))[:w])
    return FixedValue(r, total[1 : w + 1].as_signed())


def negate_if(a: FixedValue, cond: Value) -> FixedValue:
    """``-a`` wrapped into ``a``'s own format where the bit ``cond`` is high, else ``a``: ``(a XOR cond) + cond``,
    one LUT per bit in front of one carry chain (a multiplexer of ``a`` and its negation maps to an inverter per
    bit, the chain of the negation and a LUT that chooses)."""
    fmt = a._format
    c = Value.cast(cond)
    if len(c) != 1:
        raise ValueError(f"negate_if() needs a one-bit condition, not one of {len(c)} bits.")
    x = a._raw.as_unsigned()
    total = (x ^ c.replicate(fmt.width))[: fmt.width] + c
    return FixedValue(fmt, _fit(total[: fmt.width], fmt.width, fmt.signed))
