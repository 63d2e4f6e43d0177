"""The bit-true integer model: exact fixed-point arithmetic on raw integers.

A *raw* is a Python ``int`` (scalar in, scalar out) or a numpy array. Arrays are held as ``int64`` when the
format's range fits in it (signed up to 64 bits, unsigned up to 63) and as ``object`` arrays of Python ints
otherwise; each operation works in ``int64`` only when every intermediate provably stays inside 63 bits
(decided from the formats, never from the values) and in Python ints otherwise, so results are exact for any
width, 64x64-bit products included, and the dtype of a result depends only on its format.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any, TypeAlias

import numpy as np

from .format import Format, FormatError, Overflow, Rounding

__all__ = [
    "add",
    "check_raw",
    "compare",
    "mul",
    "neg",
    "overflows",
    "quantize",
    "quantize_constant",
    "raw_array",
    "resize",
    "shift",
    "sub",
    "to_real",
]

Raw: TypeAlias = "int | np.ndarray"


def _mag_bits(fmt: Format) -> int:
    """Every raw of ``fmt`` lies in [-2**b, 2**b) for this b."""
    return fmt.width - 1 if fmt.signed else fmt.width


def _int64_holds(fmt: Format) -> bool:
    """True if an int64 array can store every raw of ``fmt`` (the storage dtype rule)."""
    return fmt.width <= 64 if fmt.signed else fmt.width <= 63


def raw_array(values: Any, fmt: Format) -> np.ndarray:
    """Raw integers of ``fmt`` (Python ints, any sequence) as an array stored by the dtype rule: ``int64`` where
    it holds every raw of the format, else ``object`` (a value wider than 64 bits from a simulator)."""
    return np.array(values, dtype=np.int64 if _int64_holds(fmt) else object)


def _is_scalar(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _array(x: Any) -> np.ndarray:
    a = x if isinstance(x, np.ndarray) else np.asarray(x)
    if a.dtype.kind == "O" or a.dtype == np.int64:
        return a
    if a.dtype.kind in "iu":
        return a.astype(object) if a.dtype == np.uint64 else a.astype(np.int64)
    raise TypeError(
        f"Raw fixed-point values must be integers (int or an integer/object numpy array), not {a.dtype}; "
        f"use quantize() to turn real numbers into raw values."
    )


def _coerce(xs: tuple[Any, ...], int64: bool) -> tuple[tuple[Any, ...], bool]:
    """Bring operands to one representation: all Python ints, or arrays of one dtype."""
    if all(_is_scalar(x) for x in xs):
        return tuple(int(x) for x in xs), True
    for x in xs:
        if isinstance(x, (bool, np.bool_)):
            raise TypeError(f"Raw fixed-point values must be integers, not {x!r}.")
    arrs = tuple(_array(x) for x in xs)
    dtype = np.int64 if int64 else object
    return tuple(a if a.dtype == dtype else a.astype(dtype) for a in arrs), False


def _store(x: Any, fmt: Format, scalar: bool) -> Raw:
    """Give a result the storage dtype of its format."""
    if scalar:
        return int(x)
    dtype = np.int64 if _int64_holds(fmt) else object
    return x if x.dtype == dtype else x.astype(dtype)


def _select(cond: Any, a: Any, b: Any, scalar: bool) -> Any:
    if scalar:
        return a if cond else b
    return np.where(cond, a, b)


def check_raw(raw: Raw, fmt: Format) -> None:
    """Raise FormatError if any raw value lies outside ``fmt`` (the operations assume they do not)."""
    if _is_scalar(raw):
        if not fmt.contains_raw(int(raw)):
            raise FormatError(f"Raw value {int(raw)} does not fit format {fmt} ({fmt.min_raw}..{fmt.max_raw}).")
        return
    a = _array(raw)
    if a.size == 0:
        return
    lo, hi = a.min(), a.max()
    if lo < fmt.min_raw or hi > fmt.max_raw:
        bad = int(lo) if lo < fmt.min_raw else int(hi)
        raise FormatError(f"Raw value {bad} does not fit format {fmt} ({fmt.min_raw}..{fmt.max_raw}).")


# -- arithmetic (full precision, never loses information) ----------------------------------------------


def add(a: Raw, fa: Format, b: Raw, fb: Format) -> tuple[Raw, Format]:
    """Exact sum in ``fa.add_result(fb)``."""
    r = fa.add_result(fb)
    (x, y), scalar = _coerce((a, b), _int64_holds(r))
    return _store((x << (r.frac - fa.frac)) + (y << (r.frac - fb.frac)), r, scalar), r


def sub(a: Raw, fa: Format, b: Raw, fb: Format) -> tuple[Raw, Format]:
    """Exact difference in ``fa.sub_result(fb)``."""
    r = fa.sub_result(fb)
    (x, y), scalar = _coerce((a, b), _int64_holds(r))
    return _store((x << (r.frac - fa.frac)) - (y << (r.frac - fb.frac)), r, scalar), r


def mul(a: Raw, fa: Format, b: Raw, fb: Format) -> tuple[Raw, Format]:
    """Exact product in ``fa.mul_result(fb)`` (64x64 bits gives 128 bits, held as Python ints)."""
    r = fa.mul_result(fb)
    (x, y), scalar = _coerce((a, b), _int64_holds(r))
    return _store(x * y, r, scalar), r


def neg(a: Raw, fa: Format) -> tuple[Raw, Format]:
    """Exact negation in ``fa.neg_result()``."""
    r = fa.neg_result()
    (x,), scalar = _coerce((a,), _int64_holds(r))
    return _store(-x, r, scalar), r


def shift(a: Raw, fa: Format, n: int) -> tuple[Raw, Format]:
    """``a * 2**n``: the raw is unchanged, only the binary point moves."""
    r = fa.shift_result(n)
    (x,), scalar = _coerce((a,), _int64_holds(r))
    return _store(x, r, scalar), r


_COMPARE = {
    "<": lambda x, y: x < y,
    "<=": lambda x, y: x <= y,
    "==": lambda x, y: x == y,
    "!=": lambda x, y: x != y,
    ">": lambda x, y: x > y,
    ">=": lambda x, y: x >= y,
}


def compare(op: str, a: Raw, fa: Format, b: Raw, fb: Format) -> bool | np.ndarray:
    """Exact comparison of two fixed-point values of any formats; ``op`` is one of < <= == != > >=."""
    try:
        fn = _COMPARE[op]
    except KeyError:
        raise ValueError(f"Unknown comparison {op!r}; use one of {', '.join(_COMPARE)}.") from None
    f = max(fa.frac, fb.frac)
    sa, sb = f - fa.frac, f - fb.frac
    int64 = max(_mag_bits(fa) + sa, _mag_bits(fb) + sb) <= 63
    (x, y), scalar = _coerce((a, b), int64)
    res = fn(x << sa, y << sb)
    return bool(res) if scalar else np.asarray(res, dtype=bool)


# -- resize: the only place information is lost ---------------------------------------------------------


def _quantize_raw(x: Any, d: int, rounding: Rounding, mag_bits: int) -> Any:
    """Drop ``d`` fractional bits (or append ``-d`` zero bits) with the given rounding, exactly.

    With ``x = hi * 2**d + lo`` (``hi = x >> d`` is floor, ``0 <= lo < 2**d``), rounding only adds a carry
    of 0 or 1 to ``hi``, computed from ``lo``, so nothing grows beyond ``x``'s own bits (int64 inputs stay
    in int64). The carry is the exact ``floor`` of: ``(lo + 2**(d-1) - [x < 0]) / 2**d`` for round (exact
    halves away from zero) and ``(lo + 2**(d-1) - 1 + bit_d(x)) / 2**d`` for convergent (exact halves to the
    even ``hi``). The same operators serve Python ints, int64 and object arrays; ``x >> mag_bits`` is the
    sign of ``x`` (-1 or 0).
    """
    if d <= 0:
        return x << -d
    hi = x >> d
    if rounding is Rounding.TRUNCATE:
        return hi
    lo = x & ((1 << d) - 1)
    half = 1 << (d - 1)
    if rounding is Rounding.ROUND:
        return hi + ((lo + half + (x >> mag_bits)) >> d)
    return hi + ((lo + (half - 1) + (hi & 1)) >> d)


def _resize_int64(src: Format, dst: Format) -> bool:
    """Whether the int64 path is exact: the source is int64 and so is every intermediate (see above)."""
    d = src.frac - dst.frac
    mb = _mag_bits(src)
    return mb - d <= 63 if d <= 0 else mb <= 63 and d <= 62


def _quantized(raw: Raw, src: Format, dst: Format, rounding: Rounding) -> tuple[Any, bool]:
    """The rounded raw at ``dst.frac``, before any overflow handling, and whether it is a scalar."""
    rounding = Rounding.cast(rounding)
    (x,), scalar = _coerce((raw,), _resize_int64(src, dst))
    q = _quantize_raw(x, src.frac - dst.frac, rounding, _mag_bits(src))
    if not scalar and not _int64_holds(dst) and q.dtype != object:
        q = q.astype(object)  # the destination range itself needs Python ints (u64)
    return q, scalar


def _out_of_range(q: Any, dst: Format) -> tuple[Any, Any]:
    return q > dst.max_raw, q < dst.min_raw


def resize(
    raw: Raw,
    src: Format,
    dst: Format,
    rounding: Rounding = Rounding.TRUNCATE,
    overflow: Overflow = Overflow.WRAP,
) -> Raw:
    """Convert raw values of ``src`` to ``dst``: round the dropped fractional bits, then wrap or saturate."""
    overflow = Overflow.cast(overflow)
    q, scalar = _quantized(raw, src, dst, rounding)
    if overflow is Overflow.SATURATE:
        hi, lo = _out_of_range(q, dst)
        q = _select(hi, dst.max_raw, _select(lo, dst.min_raw, q, scalar), scalar)
    elif scalar or q.dtype == object:
        q = ((q - dst.min_raw) % (1 << dst.width)) + dst.min_raw
    elif dst.signed:
        # int64 path: keep the low bits and sign-extend them (shifting as uint64: no signed overflow).
        k = np.uint64(64 - dst.width)
        q = (q.view(np.uint64) << k).view(np.int64) >> np.int64(64 - dst.width)
    else:
        q = q & ((1 << dst.width) - 1)  # an int64-held unsigned dst has at most 63 bits
    return _store(q, dst, scalar)


def overflows(raw: Raw, src: Format, dst: Format, rounding: Rounding = Rounding.TRUNCATE) -> bool | np.ndarray:
    """True where ``resize(raw, src, dst, rounding)`` leaves the range of ``dst`` (before wrap/saturate)."""
    q, scalar = _quantized(raw, src, dst, rounding)
    hi, lo = _out_of_range(q, dst)
    return bool(hi or lo) if scalar else np.asarray(hi | lo, dtype=bool)


# -- reals ----------------------------------------------------------------------------------------------


def to_real(raw: Raw, fmt: Format) -> float | np.ndarray:
    """The real value(s) of raw integers, as float64 (rounded to nearest once)."""
    if _is_scalar(raw):
        try:
            return math.ldexp(float(int(raw)), -fmt.frac)
        except OverflowError:
            return math.copysign(math.inf, int(raw))
    a = _array(raw)
    return np.ldexp(a.astype(np.float64), -fmt.frac)


def _round_fraction(y: Fraction, rounding: Rounding) -> int:
    f = math.floor(y)
    r = y - f
    if rounding is Rounding.TRUNCATE:
        return f
    if r > Fraction(1, 2):
        return f + 1
    if r < Fraction(1, 2):
        return f
    if rounding is Rounding.ROUND:
        return f + 1 if y > 0 else f
    return f + (f & 1)


def _real_error(value: Any, fmt: Format) -> str:
    return f"Cannot quantise {value!r} into format {fmt}: it is not a finite real number."


def _quantize_scalar(x: Any, fmt: Format, rounding: Rounding, overflow: Overflow) -> int:
    if isinstance(x, float) and not math.isfinite(x):
        if math.isnan(x) or overflow is Overflow.WRAP:
            raise ValueError(_real_error(x, fmt))
        return fmt.max_raw if x > 0 else fmt.min_raw
    if isinstance(x, float) and abs(x) < 1e270:  # ldexp below cannot overflow for frac <= 64
        y = math.ldexp(x, fmt.frac)
        if math.isfinite(y) and math.ldexp(y, -fmt.frac) == x:
            # The scaling was exact, so this is the float algorithm of _quantize_array on one value: the
            # closed loop quantises its gateways every sample, and Fraction arithmetic is slow there.
            f = math.floor(y)
            r = y - f  # exact: y and its integer part lie in one binade (or r is 0)
            if rounding is Rounding.ROUND:
                f += r > 0.5 or (r == 0.5 and y > 0)
            elif rounding is Rounding.CONVERGENT:
                f += r > 0.5 or (r == 0.5 and f & 1 == 1)
            if fmt.min_raw <= f <= fmt.max_raw:
                return f
            if overflow is Overflow.SATURATE:
                return fmt.max_raw if f > fmt.max_raw else fmt.min_raw
            return resize(f, Format(True, max(f.bit_length(), 1) + 1, 0), Format(fmt.signed, fmt.width, 0))
    q = _round_fraction(Fraction(x) * Fraction(2) ** fmt.frac, rounding)
    return resize(q, Format(True, max(q.bit_length(), 1) + 1, fmt.frac), fmt, Rounding.TRUNCATE, overflow)


_TWO32 = float(1 << 32)
_TWO64 = float(1 << 64)


def _float_ints_to_u64(q: np.ndarray) -> np.ndarray:
    """Integer-valued float64 array -> uint64 two's-complement bit pattern of ``q mod 2**64``, exactly."""
    r = np.fmod(q, _TWO64)  # exact; |r| < 2**64
    r_hi = np.floor(r / _TWO32)  # exact power-of-two scaling; |r_hi| <= 2**32
    r_lo = r - r_hi * _TWO32  # exact: the result is an integer in [0, 2**32)
    return (r_hi.astype(np.int64).astype(np.uint64) << np.uint64(32)) + r_lo.astype(np.uint64)


def _quantize_array(x: np.ndarray, fmt: Format, rounding: Rounding, overflow: Overflow) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if np.isnan(x).any():
        raise ValueError(_real_error(float(x[np.isnan(x)][0]), fmt))
    finite = np.isfinite(x)
    if overflow is Overflow.WRAP and not finite.all():
        raise ValueError(_real_error(float(x[~finite][0]), fmt))
    with np.errstate(over="ignore", under="ignore"):
        y = np.ldexp(x, fmt.frac)
    if (finite & ~np.isfinite(y)).any() or (np.ldexp(y, -fmt.frac) != x).any():
        # Scaling was not exact (float overflow or subnormal underflow): take the exact scalar path.
        flat = [_quantize_scalar(float(v), fmt, rounding, overflow) for v in x.ravel()]
        return _store(np.array(flat, dtype=object).reshape(x.shape), fmt, False)
    f = np.floor(y)
    with np.errstate(invalid="ignore"):
        r = y - f  # exact fractional part in [0, 1); NaN for infinities (they saturate below)
    if rounding is Rounding.ROUND:
        f = f + ((r > 0.5) | ((r == 0.5) & (y > 0)))
    elif rounding is Rounding.CONVERGENT:
        f = f + ((r > 0.5) | ((r == 0.5) & (np.fmod(f, 2.0) != 0)))
    lim = math.ldexp(1.0, fmt.width - 1) if fmt.signed else math.ldexp(1.0, fmt.width)
    hi = f >= lim
    lo = f < (-lim if fmt.signed else 0.0)
    if overflow is Overflow.SATURATE:
        f = np.where(hi | lo, 0.0, f)
    u = _float_ints_to_u64(f)
    k = np.uint64(64 - fmt.width)
    if fmt.signed:
        out: np.ndarray = (u << k).view(np.int64) >> np.int64(64 - fmt.width)
    elif fmt.width < 64:
        out = ((u << k) >> k).view(np.int64)
    else:
        out = u.astype(object)
    if overflow is Overflow.SATURATE:
        out = np.where(hi, fmt.max_raw, np.where(lo, fmt.min_raw, out))
    return _store(out, fmt, False)


def quantize(
    x: float | np.ndarray,
    fmt: Format,
    rounding: Rounding = Rounding.ROUND,
    overflow: Overflow = Overflow.SATURATE,
) -> Raw:
    """Real number(s) -> raw integer(s) of ``fmt``, rounded exactly from the binary value of each float.

    NaN is a ValueError; infinities saturate (and are a ValueError with ``wrap``).
    """
    rounding, overflow = Rounding.cast(rounding), Overflow.cast(overflow)
    if isinstance(x, (int, float, Fraction, np.floating, np.integer)) and not isinstance(x, bool):
        exact = int(x) if isinstance(x, (int, np.integer)) else x if isinstance(x, Fraction) else float(x)
        return _quantize_scalar(exact, fmt, rounding, overflow)
    return _quantize_array(np.asarray(x), fmt, rounding, overflow)


def quantize_float(x: float, fmt: Format, rounding: Rounding, overflow: Overflow) -> int:
    """:func:`quantize` of one Python float with the modes already given as members (for hot loops)."""
    return _quantize_scalar(x, fmt, rounding, overflow)


def _int_text(n: int) -> str:
    """An integer for a message: in full up to 20 digits, else rounded (1e-300 / 1e-300 would print 300)."""
    digits = str(abs(n))
    if len(digits) <= 20:
        return str(n)
    return f"{'-' if n < 0 else ''}{digits[0]}.{digits[1:4]}e+{len(digits) - 1}"


def quantize_constant(x: float, fmt: Format, rounding: Rounding = Rounding.ROUND) -> tuple[int, float]:
    """Quantise a constant; returns ``(raw, error)`` with ``error = quantised - x``.

    A constant whose quantised value lies outside ``fmt`` is a FormatError naming both.
    """
    rounding = Rounding.cast(rounding)
    if isinstance(x, bool) or not isinstance(x, (int, float, Fraction, np.floating, np.integer)):
        raise TypeError(f"A constant for format {fmt} must be a real number, not {x!r}.")
    x = int(x) if isinstance(x, np.integer) else x if isinstance(x, (int, Fraction)) else float(x)
    if isinstance(x, float) and not math.isfinite(x):
        raise FormatError(f"Constant {x!r} does not fit format {fmt}: it is not a finite number.")
    exact = Fraction(x)
    q = _round_fraction(exact * Fraction(2) ** fmt.frac, rounding)
    if not fmt.contains_raw(q):
        raise FormatError(
            f"Constant {x!r} does not fit format {fmt}: it quantises to raw {_int_text(q)}, outside "
            f"{fmt.min_raw}..{fmt.max_raw} (reals {fmt.min_real!r} .. {fmt.max_real!r})."
        )
    return q, float(Fraction(q) / Fraction(2) ** fmt.frac - exact)
