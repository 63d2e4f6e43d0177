"""The operation graph of one block: fixed-point operations with a format on every edge.

A block builds its datapath once, with operators on :class:`Val` (``e * kp + acc.shift(-1)``,
``select(x < zero, a, b)``, ``v.resize(fmt, rounding, overflow)``); every operator appends one :class:`Op` to
the block's :class:`Datapath`, so the ops are in a topological order by construction. The float model, the
bit-true model and the hardware are interpreters of this one description (``ugvhdl.ops.interpret``,
``ugvhdl.ops.emit``), and where the hardware puts its registers is the business of a pass
(``ugvhdl.ops.schedule``), not of the block.

Formats follow the full-precision rules of :mod:`ugvhdl.fixed` (an add is one bit wider, a product the sum of
the widths); only ``resize`` loses information. A comparison is a one-bit value (format ``u1.0``).

An iteration (the CORDIC's micro-rotations) is :meth:`Datapath.loop`: its body is written once, as a function
of the iteration index, and the loop is either unrolled into the datapath (the index a constant, folded away)
or kept as one ``loop`` op whose body is a datapath of its own, reused in every iteration by the hardware.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..fixed import Format, Overflow, Rounding

__all__ = ["BIT", "Datapath", "Loop", "Op", "Val", "clamp", "select"]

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
        """Give the op a name (its register's name in the hardware); returns self. Inside a loop body the name
        may hold ``{i}`` and ``{next}``: the iteration and the one after it when the loop is unrolled
        (``x{next}`` is ``x5`` in iteration 4), nothing and ``_next`` in the one body of a serial loop."""
        self.op.name = self.dp._name(name)
        return self

    def _val(self, other: Any, what: str) -> Val:
        if isinstance(other, Val):
            if other.dp is not self.dp and not (
                (other.dp is self.dp.parent and other.op.kind == "const")
                or (self.dp is other.dp.parent and self.op.kind == "const")
            ):
                raise ValueError(
                    f"Cannot {what} values of two different datapaths (a loop body may use the constants of its "
                    f"datapath, but other values only as carried values)."
                )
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

    def __rshift__(self, amount: Any) -> Val:
        """``floor(self / 2**amount)`` in the format of ``self``: by a constant ``int`` the bits move (no
        hardware); by an unsigned integer value it is a barrel shifter, or, for a carried value shifted by the
        index of a serial loop, a shift register (``ugvhdl.ops.loop``)."""
        if isinstance(amount, int) and not isinstance(amount, bool):
            return self.shift(-amount).resize(self.format)
        a = self._val(amount, "shift")
        if a.format.signed or a.format.frac != 0:
            raise TypeError(f"A shift amount must be an unsigned integer value, not a {a.format} value.")
        return self.dp.op("vshift", self.format, (self, a))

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


def _next_values(nxt: Sequence[Val], carried: tuple[Val, ...]) -> tuple[Val, ...]:
    nxt = tuple(nxt)
    if len(nxt) != len(carried):
        raise ValueError(f"A loop body must return its {len(carried)} carried values, not {len(nxt)}.")
    for j, (a, b) in enumerate(zip(nxt, carried, strict=True)):
        if not isinstance(a, Val) or a.format != b.format:
            got = a.format if isinstance(a, Val) else repr(a)
            raise TypeError(f"The loop body returns {got} for carried value {j}, which is {b.format}; resize it.")
    return nxt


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


@dataclass(eq=False)
class Loop:
    """A loop kept whole (``serial``): ``n`` runs of ``body``, a datapath whose inputs are the iteration index
    ``i`` (format ``index``) and the carried values ``c0`` … and whose outputs ``c0`` … are their next values.
    In the enclosing datapath every carried value's final value is one ``loop`` op (attrs ``loop``, ``j``)."""

    n: int
    body: Datapath
    index: Format
    #: The carried values' names: the names of their registers in the hardware.
    names: tuple[str, ...]

    @property
    def shifted(self) -> dict[int, list[Op]]:
        """The body's shifts of a carried value by the index, by carried value (``c<j>`` -> its ``vshift`` ops):
        the hardware makes each a shift register that copies the value and shifts it by one bit per cycle before
        the iteration's body runs (``i + 1`` cycles in iteration ``i``) instead of a barrel shifter."""
        found: dict[int, list[Op]] = {}
        for o in self.body.ops:
            if o.kind != "vshift":
                continue
            x, amount = o.args
            if x.kind == "input" and x.attrs["port"] != "i" and amount.kind == "input" and amount.attrs["port"] == "i":
                found.setdefault(int(x.attrs["port"][1:]), []).append(o)
        return found

    @property
    def indexed(self) -> list[Op]:
        """The body's values that depend on the index alone (a ROM read at ``i``, ``i == k``) and that a value
        depending on the carried ones reads: where the loop has shift registers, the hardware computes them in
        the iteration's first cycle (the copy) and reads them from registers."""
        alone: set[int] = set()
        for o in self.body.ops:
            if o.kind == "input":
                if o.attrs["port"] == "i":
                    alone.add(o.index)
            elif o.kind != "const" and all(a.index in alone or a.kind == "const" for a in o.args):
                alone.add(o.index)
        read = {a.index for o in self.body.ops if o.index not in alone for a in o.args}
        read |= {o.index for o in self.body.outputs.values()}
        return [o for o in self.body.ops if o.index in alone and o.index in read and o.kind != "input"]


class Datapath:
    """The ops of one block, its inputs, outputs, state registers and overflow events."""

    def __init__(self, owner: str = "", parent: Datapath | None = None) -> None:
        self.owner = owner
        #: The enclosing datapath of a loop body (whose constants the body may use).
        self.parent = parent
        #: While an unrolled loop body is built: the iteration (for the names ``{i}``, ``{next}``).
        self._iteration: int | None = None
        self._imported: dict[int, Op] = {}
        self.ops: list[Op] = []
        self.inputs: dict[str, Op] = {}
        self.outputs: dict[str, Op] = {}
        self.states: dict[str, State] = {}
        #: Overflow events: signal name -> one-bit ops (any of them set counts the sample once).
        self.events: dict[str, list[Op]] = {}

    def op(self, kind: str, fmt: Format, args: Sequence[Val] = (), **attrs: Any) -> Val:
        for a in args:
            if a.dp is not self and a.dp.parent is self:  # a constant of ours with a value of a loop body
                return a.dp.op(kind, fmt, args, **attrs)
        args = [a if a.dp is self else Val(self, self._import(a.op)) for a in args]
        if any(a.op.index < 0 for a in args):  # a literal (an unrolled loop's index): fold, or make it an op
            folded = self._fold(kind, fmt, args, attrs)
            if folded is not None:
                return folded
            for a in args:
                self._materialize(a.op)
        o = Op(kind, fmt, tuple(a.op for a in args), attrs, index=len(self.ops))
        o.name = f"{kind}{o.index}"
        self.ops.append(o)
        return Val(self, o)

    def _name(self, name: str) -> str:
        if self._iteration is not None:
            return name.format(i=self._iteration, next=self._iteration + 1)
        if self.parent is not None:
            return name.format(i="", next="_next")
        return name

    def _import(self, o: Op) -> Op:
        """A constant of the enclosing datapath, as a constant of this loop body."""
        if self.parent is None or o.kind != "const":
            raise ValueError(
                f"A loop body cannot use the value '{o.name}' of the datapath around it; only its constants (pass "
                f"the others in as carried values)."
            )
        if id(o) not in self._imported:
            name = None if o.index < 0 else o.name  # a literal gets a constant's default name
            self._imported[id(o)] = self.const(o.attrs["raw"], o.fmt, real=o.attrs["real"], name=name).op
        return self._imported[id(o)]

    def literal(self, raw: int, fmt: Format) -> Val:
        """A constant that becomes an op only where it is used (operations on literals are folded): the index of
        an unrolled loop, or a carried value's start that the unrolled iterations replace before reading it."""
        if not fmt.contains_raw(raw):
            raise ValueError(f"The constant {raw} does not fit {fmt}.")
        return Val(self, Op("const", fmt, (), {"raw": int(raw), "real": float(raw * 2.0**-fmt.frac)}, "literal"))

    def _materialize(self, o: Op) -> Op:
        if o.index < 0:
            o.index = len(self.ops)
            o.name = f"const{o.index}" if o.name == "literal" else o.name
            self.ops.append(o)
        return o

    def _fold(self, kind: str, fmt: Format, args: Sequence[Val], attrs: dict[str, Any]) -> Val | None:
        """The result of an op on literals without an op: a literal, one of the arguments, or a constant; None
        where the op needs hardware after all."""
        lit = [a.op.index < 0 for a in args]
        raw = [a.op.attrs.get("raw") if a.op.kind == "const" else None for a in args]
        if kind == "compare" and None not in raw:
            f = max(a.format.frac for a in args)
            x, y = (r << (f - a.format.frac) for r, a in zip(raw, args, strict=True))
            ops = {"<": x < y, "<=": x <= y, "==": x == y, "!=": x != y, ">": x > y, ">=": x >= y}
            return self.literal(int(ops[attrs["op"]]), BIT)
        if kind == "not" and lit[0]:
            return self.literal(1 - raw[0], BIT)
        if kind in ("and", "or"):
            for j in (0, 1):
                if lit[j]:
                    absorbing = raw[j] == (0 if kind == "and" else 1)
                    return args[j] if absorbing else args[1 - j]
        if kind == "select" and lit[0]:
            return args[1] if raw[0] else args[2]
        if kind == "rom" and lit[0]:
            k = min(raw[0], len(attrs["table"]) - 1)  # past the end: the last entry, as the hardware pads it
            return self.const(attrs["table"][k], fmt, real=attrs["reals"][k])
        if kind == "vshift" and lit[1] and not lit[0]:
            return args[0] >> raw[1]
        return None

    def loop(
        self,
        n: int,
        carried: Sequence[Val],
        body: Callable[[Val, tuple[Val, ...]], Sequence[Val]],
        *,
        names: Sequence[str],
        serial: bool = False,
    ) -> tuple[Val, ...]:
        """``n`` iterations of ``body(i, carried) -> next carried`` from the values ``carried``: their final
        values. ``i`` is the iteration index, an unsigned integer value; the body may use it in ``rom``, in a
        variable shift ``x >> i`` and in comparisons with constants, and it may use the constants of this
        datapath. Formats of the carried values must not change.

        Unrolled (``serial`` false), the body is built ``n`` times into this datapath with ``i`` a literal:
        everything that depends on it alone is folded (a ROM read becomes its entry, a shift moves bits, a
        ``select`` on ``i == k`` keeps one branch) and ops that the iteration's results do not use are dropped,
        so the unrolled graph is what a Python loop over the iterations would build. Serial, the body is built
        once into a datapath of its own, and each carried value's result is one ``loop`` op (:class:`Loop`):
        the hardware reuses the one body ``n`` times."""
        carried = tuple(carried)
        names = tuple(names)
        if n < 1:
            raise ValueError(f"A loop needs at least one iteration, not {n}.")
        if len(names) != len(carried):
            raise ValueError(f"A loop with {len(carried)} carried values needs as many names, not {len(names)}.")
        for v in carried:
            if v.dp is not self:
                raise ValueError("A loop's carried values must be values of the datapath that builds the loop.")
        index = Format(False, max(1, (n - 1).bit_length()), 0)
        if not serial:
            vals = carried
            for it in range(n):
                start = len(self.ops)
                self._iteration = it
                try:
                    vals = _next_values(body(self.literal(it, index), vals), vals)
                finally:
                    self._iteration = None
                self._drop_dead(start, vals)
            return vals
        sub = Datapath(self.owner, parent=self)
        i = sub.input("i", index).named("i")
        cs = tuple(
            sub.input(f"c{j}", v.format).named(name) for j, (v, name) in enumerate(zip(carried, names, strict=True))
        )
        nxt = _next_values(body(i, cs), cs)
        if sub.states or sub.events or sub.outputs:
            raise ValueError("A loop body cannot have state registers, overflow events or outputs of its own.")
        for j, v in enumerate(nxt):
            sub.output(f"c{j}", v if v.dp is sub else Val(sub, sub._import(v.op)))
        lp = Loop(n, sub, index, names)
        return tuple(
            self.op("loop", v.format, carried, loop=lp, j=j).named(name)
            for j, (v, name) in enumerate(zip(carried, names, strict=True))
        )

    def _drop_dead(self, start: int, vals: Sequence[Val]) -> None:
        """Remove the ops built since ``start`` that ``vals`` do not depend on, renumbering the rest (an op's
        default name follows its number), so that a folded branch leaves nothing behind."""
        keep: set[int] = set()
        stack = [v.op for v in vals]
        while stack:
            o = stack.pop()
            if o.index >= start and id(o) not in keep:
                keep.add(id(o))
                stack.extend(o.args)
        new = self.ops[:start]
        for o in self.ops[start:]:
            if id(o) in keep:
                default = o.name == f"{o.kind}{o.index}"
                o.index = len(new)
                if default:
                    o.name = f"{o.kind}{o.index}"
                new.append(o)
        self.ops = new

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
        self._materialize(value.op)
        st = self.states[name]
        if value.format != st.fmt:
            raise TypeError(
                f"The next value of state '{name}' is {value.format}, but the register is {st.fmt}; resize it."
            )
        st.next = value.op

    def output(self, port: str, value: Val) -> None:
        self.outputs[port] = self._materialize(value.op)

    def count(self, signal: str, flag: Val) -> None:
        """Count an overflow event of ``signal`` in every sample where ``flag`` is 1 (bit-true model only)."""
        self.events.setdefault(signal, []).append(self._materialize(flag.op))

    def rom(
        self, raws: Sequence[int], reals: Sequence[float], index: Val, fmt: Format, name: str = "", ram: str = ""
    ) -> Val:
        """A read-only table indexed by an unsigned value; ``reals`` is the table of the float model.

        ``ram`` names a block RAM that holds the table as one column beside the other tables of that name (the
        planner's run-time mission): the models read ``raws`` (its power-on contents) as from a ROM; the
        hardware reads a synchronous port, so the value comes a cycle after its index (``ops.schedule``), and
        a writer outside the datapath may change the contents (``ops.emit``, :class:`~ugvhdl.ops.emit.RamPort`)."""
        if index.format.signed or index.format.frac != 0:
            raise TypeError(f"A ROM index must be an unsigned integer format, not {index.format}.")
        extra = {"ram": ram} if ram else {}
        table, table_reals = tuple(int(r) for r in raws), tuple(float(r) for r in reals)
        v = self.op("rom", fmt, (index,), table=table, reals=table_reals, **extra)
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
