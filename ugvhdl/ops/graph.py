"""The operation graph of one block: fixed-point operations with a format on every edge.

A block builds its datapath once, with operators on :class:`Val` (``e * kp + acc.shift(-1)``,
``select(x < zero, a, b)``, ``v.resize(fmt, rounding, overflow)``); every operator appends one :class:`Op` to
the block's :class:`Datapath`, so the ops are in a topological order by construction. The float model, the
bit-true model and the hardware are interpreters of this one description (``ugvhdl.ops.interpret``,
``ugvhdl.ops.emit``), and where the hardware puts its registers is the business of a pass
(``ugvhdl.ops.schedule``), not of the block.

Formats follow the full-precision rules of :mod:`ugvhdl.fixed` (an add is one bit wider, a product the sum of
the widths); only ``resize`` loses information. A comparison is a one-bit value (format ``u1.0``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..fixed import Format, Overflow, Rounding

__all__ = ["BIT", "Datapath", "Op", "Val", "clamp", "select"]

#: The format of a one-bit value: a comparison, a flag.
BIT = Format(False, 1, 0)

#: Op kinds with no inputs; they are available in every cycle (constants) or at the start (inputs, state).
SOURCES = frozenset({"input", "const", "state"})
COMPARISONS = ("<", "<=", "==", "!=", ">", ">=")


@dataclass(eq=False)
class Op:
    """One operation. ``args`` are earlier ops; ``attrs`` hold what the kind needs (a constant's raw and real
    value, a resize's modes, a comparison's operator, a ROM's table). ``name`` is its role in the block: the
    name of its register in the Verilog, the VCD and the timing paths."""

    kind: str
    fmt: Format
    args: tuple[Op, ...] = ()
    attrs: dict[str, Any] = field(default_factory=dict)
    name: str = ""
    index: int = -1

    @property
    def is_wiring(self) -> bool:
        """The result is bits of the argument (a shift, a slice or sign extension, a sign test): no logic,
        so it is never worth a register of its own, and it belongs in the cycle of its reader."""
        if self.kind in ("shift", "ideal"):
            return True
        if self.kind == "compare":
            b = self.args[1]
            return b.kind == "const" and b.attrs["raw"] == 0 and self.attrs["op"] in ("<", ">=")
        if self.kind != "resize":
            return False
        src = self.args[0].fmt
        # Not a narrowing one: registering its wider source instead would cost more bits than it saves.
        return (
            self.attrs["overflow"] == "wrap"
            and (self.attrs["rounding"] == "truncate" or src.frac <= self.fmt.frac)
            and src.width <= self.fmt.width
        )

    def __repr__(self) -> str:
        args = ", ".join(a.name for a in self.args)
        return f"<{self.kind} {self.name}: {self.fmt} ({args})>"


class Val:
    """A value of a datapath under construction: the result of one op. Operators build new ops."""

    __slots__ = ("dp", "op")

    def __init__(self, dp: Datapath, op: Op) -> None:
        self.dp = dp
        self.op = op

    @property
    def format(self) -> Format:
        return self.op.fmt

    def named(self, name: str) -> Val:
        """Give the op a name (its register's name in the hardware); returns self."""
        self.op.name = name
        return self

    def _val(self, other: Any, what: str) -> Val:
        if isinstance(other, Val):
            if other.dp is not self.dp:
                raise ValueError(f"Cannot {what} values of two different datapaths.")
            return other
        raise TypeError(
            f"Cannot {what} a {self.format} value and {other!r}: both operands must be datapath values; make "
            f"a constant with Datapath.const(value, format)."
        )

    # arithmetic at full precision -----------------------------------------------------------------------

    def __add__(self, other: Any) -> Val:
        o = self._val(other, "add")
        return self.dp.op("add", self.format.add_result(o.format), (self, o))

    def __sub__(self, other: Any) -> Val:
        o = self._val(other, "subtract")
        return self.dp.op("sub", self.format.sub_result(o.format), (self, o))

    def __mul__(self, other: Any) -> Val:
        o = self._val(other, "multiply")
        return self.dp.op("mul", self.format.mul_result(o.format), (self, o))

    def __neg__(self) -> Val:
        return self.dp.op("neg", self.format.neg_result(), (self,))

    def shift(self, n: int) -> Val:
        """``self * 2**n``: the same raw bits with the binary point moved (no hardware)."""
        return self.dp.op("shift", self.format.shift_result(n), (self,), n=n)

    def resize(self, fmt: Format, rounding: Rounding = Rounding.TRUNCATE, overflow: Overflow = Overflow.WRAP) -> Val:
        """This value in ``fmt``: round the dropped fractional bits, then wrap or saturate."""
        if fmt == self.format:
            return self
        return self.dp.op("resize", fmt, (self,), rounding=Rounding.cast(rounding), overflow=Overflow.cast(overflow))

    def overflows(self, fmt: Format, rounding: Rounding = Rounding.TRUNCATE) -> Val:
        """One bit: the resize to ``fmt`` leaves its range (for overflow events; no hardware)."""
        return self.dp.op("overflows", BIT, (self,), rounding=Rounding.cast(rounding), to=fmt)

    # comparisons and logic on one-bit values --------------------------------------------------------------

    def _cmp(self, other: Any, op: str) -> Val:
        o = self._val(other, "compare")
        return self.dp.op("compare", BIT, (self, o), op=op)

    def __lt__(self, other: Any) -> Val:
        return self._cmp(other, "<")

    def __le__(self, other: Any) -> Val:
        return self._cmp(other, "<=")

    def __gt__(self, other: Any) -> Val:
        return self._cmp(other, ">")

    def __ge__(self, other: Any) -> Val:
        return self._cmp(other, ">=")

    def __eq__(self, other: Any) -> Val:  # type: ignore[override]
        return self._cmp(other, "==")

    def __ne__(self, other: Any) -> Val:  # type: ignore[override]
        return self._cmp(other, "!=")

    __hash__ = None  # type: ignore[assignment]  # == builds an op

    def _bit(self, what: str) -> None:
        if self.format != BIT:
            raise TypeError(f"Cannot {what} a {self.format} value; logic works on one-bit values (comparisons).")

    def __and__(self, other: Any) -> Val:
        o = self._val(other, "and")
        self._bit("and")
        o._bit("and")
        return self.dp.op("and", BIT, (self, o))

    def __or__(self, other: Any) -> Val:
        o = self._val(other, "or")
        self._bit("or")
        o._bit("or")
        return self.dp.op("or", BIT, (self, o))

    def __invert__(self) -> Val:
        self._bit("invert")
        return self.dp.op("not", BIT, (self,))

    def __bool__(self) -> bool:
        raise TypeError("A datapath value has no Python truth value; use select() to choose between values.")


def select(cond: Val, a: Val, b: Val) -> Val:
    """``a`` where ``cond`` is 1, else ``b`` (a multiplexer); ``a`` and ``b`` must have one format."""
    if cond.format != BIT:
        raise TypeError(f"select() needs a one-bit condition, not a {cond.format} value.")
    a, b = cond._val(a, "select"), cond._val(b, "select")
    if a.format != b.format:
        raise TypeError(f"select() needs two values of one format, not {a.format} and {b.format}; resize one.")
    return cond.dp.op("select", a.format, (cond, a, b))


def clamp(v: Val, lo: Val, hi: Val) -> tuple[Val, Val]:
    """``v`` limited to [lo, hi] (all three of one format), and the one-bit flag "it was limited"."""
    above, below = v > hi, v < lo
    return select(above, hi, select(below, lo, v)), above | below


@dataclass
class State:
    """A register that holds across samples: read at the start of a sample, written once per sample."""

    name: str
    fmt: Format
    read: Op
    init: int = 0
    #: Holds an integer in the float model too (a waypoint index, a flag), not a real quantity.
    discrete: bool = False
    next: Op | None = None


class Datapath:
    """The ops of one block, its inputs, outputs, state registers and overflow events."""

    def __init__(self, owner: str = "") -> None:
        self.owner = owner
        self.ops: list[Op] = []
        self.inputs: dict[str, Op] = {}
        self.outputs: dict[str, Op] = {}
        self.states: dict[str, State] = {}
        #: Overflow events: signal name -> one-bit ops (any of them set counts the sample once).
        self.events: dict[str, list[Op]] = {}

    def op(self, kind: str, fmt: Format, args: Sequence[Val] = (), **attrs: Any) -> Val:
        o = Op(kind, fmt, tuple(a.op for a in args), attrs, index=len(self.ops))
        o.name = f"{kind}{o.index}"
        self.ops.append(o)
        return Val(self, o)

    def input(self, port: str, fmt: Format) -> Val:
        v = self.op("input", fmt, port=port).named(f"in_{port}")
        self.inputs[port] = v.op
        return v

    def const(self, raw: int, fmt: Format, real: float | None = None, name: str | None = None) -> Val:
        """A constant given by its raw integer in ``fmt``; ``real`` is its value in the float model (the value
        the design asked for, before quantisation; by default the quantised value)."""
        if not fmt.contains_raw(raw):
            raise ValueError(f"The constant {raw} does not fit {fmt}.")
        value = raw * 2.0**-fmt.frac if real is None else float(real)
        v = self.op("const", fmt, raw=int(raw), real=value)
        return v.named(name) if name else v

    def state(self, name: str, fmt: Format, init: int = 0, *, discrete: bool = False) -> Val:
        """The register ``name``: its value at the start of the sample. Give it the next value with
        :meth:`update`."""
        if name in self.states:
            raise ValueError(f"The datapath has a state register '{name}' already.")
        v = self.op("state", fmt, state=name).named(name)
        self.states[name] = State(name, fmt, v.op, init, discrete)
        return v

    def update(self, name: str, value: Val) -> None:
        st = self.states[name]
        if value.format != st.fmt:
            raise TypeError(
                f"The next value of state '{name}' is {value.format}, but the register is {st.fmt}; resize it."
            )
        st.next = value.op

    def output(self, port: str, value: Val) -> None:
        self.outputs[port] = value.op

    def count(self, signal: str, flag: Val) -> None:
        """Count an overflow event of ``signal`` in every sample where ``flag`` is 1 (bit-true model only)."""
        self.events.setdefault(signal, []).append(flag.op)

    def rom(self, raws: Sequence[int], reals: Sequence[float], index: Val, fmt: Format, name: str = "") -> Val:
        """A read-only table indexed by an unsigned value; ``reals`` is the table of the float model."""
        if index.format.signed or index.format.frac != 0:
            raise TypeError(f"A ROM index must be an unsigned integer format, not {index.format}.")
        v = self.op("rom", fmt, (index,), table=tuple(int(r) for r in raws), reals=tuple(float(r) for r in reals))
        return v.named(name) if name else v

    def ideal(self, fn: Callable[..., Any], impl: Val, *args: Val) -> Val:
        """``impl`` in the bit-true model and the hardware, ``fn(*args)`` (on float arrays) in the float model:
        for an iteration such as the CORDIC, whose reference is the function it approximates."""
        return self.op("ideal", impl.format, (impl, *args), fn=fn)

    def live(self, model: str = "hardware") -> list[Op]:
        """The ops that outputs and state updates depend on, in order: for the ``hardware`` (and the bit-true
        ``fixed`` model, which adds the overflow flags), or for the ``float`` model, where an ``ideal`` op
        needs its reference's arguments instead of its implementation."""
        need: set[int] = set()
        stack = [*self.outputs.values(), *(s.next for s in self.states.values() if s.next is not None)]
        if model == "fixed":
            stack += [f for flags in self.events.values() for f in flags]
        while stack:
            o = stack.pop()
            if o.index in need:
                continue
            need.add(o.index)
            if o.kind == "ideal":
                stack.extend(o.args[1:] if model == "float" else o.args[:1])
            else:
                stack.extend(o.args)
        return [o for o in self.ops if o.index in need]
