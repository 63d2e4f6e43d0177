"""The sign-magnitude product by shift and add that the pulse mapper and the count scaler share: one bit of the
operand a cycle, so a product by a wide constant costs no multiplier block (the iCE40UP5K's are the core's)."""

from __future__ import annotations

from dataclasses import dataclass

from amaranth.hdl import Module, Mux, Signal, Value, unsigned

__all__ = ["ShiftAdd", "shift_add"]


@dataclass(frozen=True)
class ShiftAdd:
    """The product's state: ``acc`` holds round + |x|·k once ``finished`` is high (one cycle, unless a new
    ``start`` comes); ``negative`` is the operand's sign; ``busy`` is high from ``start`` until then."""

    acc: Signal
    negative: Signal
    busy: Signal
    finished: Value


def shift_add(m: Module, start: Value, x: Value, k: Value | int, round_half: int, x_bits: int, k_bits: int) -> ShiftAdd:
    """Start |x|·k + ``round_half`` at ``start`` (``x`` signed, at most ``x_bits`` of magnitude; ``k`` below
    2**k_bits, taken at ``start``); one cycle per bit of |x| up to its highest set bit, then ``finished``."""
    mag = Signal(unsigned(x_bits))
    kk = Signal(unsigned(k_bits + x_bits))
    acc = Signal(unsigned(k_bits + x_bits + 1))
    negative, busy = Signal(), Signal()
    with m.If(start):
        m.d.sync += [mag.eq(Mux(x < 0, -x, x)), negative.eq(x < 0), kk.eq(k), acc.eq(round_half), busy.eq(1)]
    with m.Elif(busy & (mag != 0)):
        with m.If(mag[0]):
            m.d.sync += acc.eq(acc + kk)
        m.d.sync += [mag.eq(mag >> 1), kk.eq(kk << 1)]
    with m.Elif(busy):
        m.d.sync += busy.eq(0)
    return ShiftAdd(acc, negative, busy, busy & (mag == 0) & ~start)
