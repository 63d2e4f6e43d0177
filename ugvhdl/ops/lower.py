"""Lowering: rewrite a datapath into ops that each fit the hardware, bit for bit the same.

A product whose operand is wider than the hard multiplier's (18 bits signed on Virtex-II Pro and Spartan-3A)
is built by synthesis as several multipliers and an adder that joins their partial products, all in one
cycle: longer than the clock on a slow part, and out of the scheduler's reach. :func:`lower` writes it out
at the op level instead: the operands split into slices (unsigned low slices of ``width - 1`` bits, the
signed rest on top), one product per pair of slices, each one hard multiplier, and the shifted partial
products summed. The sum is the exact product (no bit is dropped), so the bit-true model and the hardware
give what the product gave, and the scheduler can put a register between the multipliers and the adder. The
float model still sees the product (an ``ideal`` op over the original operands).
"""

from __future__ import annotations

from typing import Any

from ..fixed import Format, Overflow, Rounding
from .graph import Datapath, Op, State, Val

__all__ = ["is_shift_product", "lower", "split_product"]


def _fits(fmt: Format, width: int) -> bool:
    """A value of ``fmt`` is one operand of a ``width``-bit signed multiplier (unsigned needs a zero on top)."""
    return fmt.width <= (width if fmt.signed else width - 1)


def is_shift_product(o: Op) -> bool:
    """A product by a constant power of two (or 0): synthesis makes it a shift, no multiplier."""
    if o.kind != "mul":
        return False
    return any(a.kind == "const" and (abs(a.attrs["raw"]) & (abs(a.attrs["raw"]) - 1)) == 0 for a in o.args)


def _too_wide(o: Op, width: int) -> bool:
    return o.kind == "mul" and not is_shift_product(o) and not all(_fits(a.fmt, width) for a in o.args)


def _slices(v: Val, width: int, name: str) -> list[tuple[Val, int]]:
    """``v``'s raw integer as slices (value, bit offset) that each fit one multiplier operand: unsigned low
    slices of ``width - 1`` bits, the rest (signed if ``v`` is) on top; their weighted sum is the raw value."""
    f = v.format
    if _fits(f, width):
        return [(v.shift(f.frac) if f.frac else v, 0)]
    step = width - 1
    dp = v.dp
    whole = v.op.kind == "const"
    raw = v.shift(f.frac) if not whole else None  # the raw bits as an integer (frac 0)
    out: list[tuple[Val, int]] = []
    lo = 0
    while True:
        rest = f.width - lo
        top = rest <= (width if f.signed else step)
        fmt = Format(f.signed, rest, 0) if top else Format(False, step, 0)
        if whole:
            r = v.op.attrs["raw"] >> lo
            r = r if top else r & ((1 << step) - 1)
            s = dp.const(r, fmt, name=f"{name}_s{lo}")
        else:
            s = raw.shift(-lo).resize(fmt, Rounding.TRUNCATE, Overflow.WRAP).named(f"{name}_s{lo}")
        out.append((s, lo))
        if top:
            return out
        lo += step


def _product(a: Any, b: Any) -> Any:
    """The float model's reading of a split product: the product."""
    return a * b


def split_product(a: Val, b: Val, width: int, name: str = "mul") -> Val:
    """``a * b`` from products of slices that fit a ``width``-bit signed multiplier, summed exactly (lowest
    weights first); the result has the format of ``a * b``."""
    want = a.format.mul_result(b.format)
    terms = []
    for i, (sa, la) in enumerate(_slices(a, width, f"{name}_a")):
        for j, (sb, lb) in enumerate(_slices(b, width, f"{name}_b")):
            p = (sa * sb).named(f"{name}_pp{i}{j}")
            terms.append((la + lb, p.shift(la + lb) if la + lb else p))
    terms.sort(key=lambda t: t[0])
    total = terms[0][1]
    for k, (_w, t) in enumerate(terms[1:]):
        total = (total + t).named(f"{name}_sum{k}")
    exact = total.resize(Format(want.signed, want.width, 0), Rounding.TRUNCATE, Overflow.WRAP).named(name)
    impl = exact.shift(-want.frac).named(name) if want.frac else exact
    assert impl.format == want, (impl.format, want)
    return a.dp.ideal(_product, impl, a, b).named(name)


def lower(dp: Datapath, mult_width: int) -> Datapath:
    """``dp`` with every product too wide for one ``mult_width``-bit multiplier split (:func:`split_product`);
    ``dp`` itself when there is none. Names of the ops, inputs, outputs, states and events are kept."""
    if not any(_too_wide(o, mult_width) for o in dp.live("fixed")):
        return dp
    new = Datapath(dp.owner)
    m: dict[int, Val] = {}
    for o in dp.ops:
        args = [m[a.index] for a in o.args]
        if _too_wide(o, mult_width):
            v = split_product(args[0], args[1], mult_width, o.name)
        else:
            v = new.op(o.kind, o.fmt, args, **o.attrs).named(o.name)
            if o.kind == "input":
                new.inputs[o.attrs["port"]] = v.op
            elif o.kind == "state":
                s = dp.states[o.attrs["state"]]
                new.states[s.name] = State(s.name, s.fmt, v.op, s.init, s.discrete)
        m[o.index] = v
    for port, o in dp.outputs.items():
        new.outputs[port] = m[o.index].op
    for s in dp.states.values():
        if s.next is not None:
            new.states[s.name].next = m[s.next.index].op
    for signal, flags in dp.events.items():
        new.events[signal] = [m[f.index].op for f in flags]
    return new
