"""Fixed-point arithmetic for ugvhdl: one semantics, two implementations (integer model and Amaranth).

Formats
    ``Format(signed, width, frac)`` means ``real = raw * 2**-frac`` with ``raw`` a two's-complement
    (``signed``) or plain binary integer of ``width`` bits; ``int_bits = width - frac``. Text form
    ``s12.4`` / ``u8.0``. User formats (``Format.user``, ``Format.parse``) have ``1 <= width <= 64`` and
    ``0 <= frac <= width``; intermediate results may be wider (a 64x64 product has 128 bits) and have any
    ``frac``.

Full-precision results (exact: arithmetic never loses information; only ``resize`` does). With
``ia, ib`` the integer bits and ``fa, fb`` the fractional bits of the operands, and an unsigned operand
counting one integer bit more when the result is signed (``sint = int_bits + 1`` for unsigned):
    * ``a + b``: frac = max(fa, fb). Both unsigned: unsigned, int = max(ia, ib) + 1. Otherwise signed,
      int = max(sint_a, sint_b) + 1.
    * ``a - b``: always signed; frac = max(fa, fb); both unsigned: int = max(ia, ib) + 1, otherwise
      int = max(sint_a, sint_b) + 1.
    * ``a * b``: width = wa + wb, frac = fa + fb; signed if either operand is.
    * ``-a``: signed, width = wa + 1, same frac.
    * ``a.shift(n)`` = ``a * 2**n``: the same raw bits, frac - n (no hardware; frac may become negative).
    * comparisons ``< <= == != > >=`` are exact between any two formats.
    For signed operands these are the rules of APyTypes, the oracle the tests compare against.

Rounding, when ``resize`` drops ``d > 0`` fractional bits, on the exact value ``v = raw / 2**d``:
    * ``truncate``: toward minus infinity, i.e. ``floor(v)`` (an arithmetic right shift). -2.5 -> -3.
    * ``round``: to nearest, exact halves away from zero: 2.5 -> 3, -2.5 -> -3, -0.5 -> -1.
      Bit-level: ``floor((raw + 2**(d-1) - [raw < 0]) / 2**d)``.
    * ``convergent``: to nearest, exact halves to the even neighbour: 2.5 -> 2, 3.5 -> 4, -2.5 -> -2,
      -0.5 -> 0. Bit-level: ``floor((raw + 2**(d-1) - 1 + bit_d(raw)) / 2**d)``.
    Rounding happens first; the rounded value is then checked against the destination range.

Overflow, when the rounded value lies outside the destination range (``overflows`` tells where):
    * ``wrap``: keep the low ``width`` bits (two's complement modulo ``2**width``).
    * ``saturate``: clamp to ``min_raw`` or ``max_raw``.

Constants are quantised with ``round`` by default; ``quantize_constant`` returns the quantisation error and
rejects constants that do not fit. ``quantize`` rounds from the exact binary value of each float64.

Integer model: raws are Python ints or numpy arrays (``int64`` where the format fits, ``object`` arrays of
Python ints otherwise; each operation takes the vectorised int64 path only when every intermediate fits in
63 bits, so callers never need to care). Amaranth side: ``Signal(Fixed(fmt))`` is a :class:`FixedValue`
whose operators build the same arithmetic in hardware; Python floats are never accepted as operands.
"""

from .format import MAX_USER_WIDTH, Format, FormatError, Overflow, Rounding
from .hdl import Fixed, FixedValue, select
from .model import (
    add,
    check_raw,
    compare,
    mul,
    neg,
    overflows,
    quantize,
    quantize_constant,
    quantize_float,
    raw_array,
    resize,
    shift,
    sub,
    to_real,
)

__all__ = [
    "MAX_USER_WIDTH",
    "Fixed",
    "FixedValue",
    "Format",
    "FormatError",
    "Overflow",
    "Rounding",
    "add",
    "check_raw",
    "compare",
    "mul",
    "neg",
    "overflows",
    "quantize",
    "quantize_constant",
    "quantize_float",
    "raw_array",
    "resize",
    "select",
    "shift",
    "sub",
    "to_real",
]
