"""The sign-magnitude product by shift and add that the pulse mapper, the duty mapper and the count scaler share:
one bit of the operand a cycle, so a product by a wide constant costs no multiplier block (the iCE40UP5K's are
the core's).

Its two ends are built for a short critical path (the autopilot top meets 100 MHz on the Xilinx parts): the
magnitude of the clamped operand and the saturated result are each one carry chain wide, the comparisons beside
the add or negation rather than after it."""

from __future__ import annotations

from dataclasses import dataclass

from amaranth.hdl import Module, Mux, Signal, Value, unsigned

__all__ = ["ShiftAdd", "clamped_magnitude", "offset_saturated", "shift_add"]


@dataclass(frozen=True)
class ShiftAdd:
    """The product's state: ``acc`` holds round + mag·k once ``finished`` is high (one cycle, unless a new
    ``start`` comes); ``negative`` is the operand's sign; ``busy`` is high from ``start`` until then."""

    acc: Signal
    negative: Signal
    busy: Signal
    finished: Value


def clamped_magnitude(x: Value, below: int | None, above: int | None, bits: int) -> Value:
    """|x| with x clamped to ``-below``..``above`` (None: no clamp, ``bits`` must hold every |x|), in ``bits``.

    The negation only needs ``bits`` (a clamped value fits), and the comparisons run beside it."""
    mag = Mux(x < 0, -x, x)[:bits]
    if above is not None:
        mag = Mux(x > above, above, mag)
    if below is not None:
        mag = Mux(x < -below, below, mag)
    return mag


def offset_saturated(base: int, step: Value, negative: Value, low: int, high: int, width: int) -> Value:
    """``base`` ± ``step`` (minus if ``negative``) kept within ``low``..``high`` (``low`` <= ``base`` <=
    ``high``, ``step`` >= 0), as ``width`` bits of two's complement (enough for ``low`` and ``high``).

    Each side can pass only one bound, at a threshold known here, so the comparisons of ``step`` run beside the
    add and the subtraction, which need only ``width`` bits."""
    up = Mux(step > high - base, high, (base + step)[:width])
    down = Mux(step > base - low, low, (base - step)[:width])
    return Mux(negative, down, up)


def shift_add(
    m: Module, start: Value, mag: Value, negative: Value, k: Value | int, round_half: int, x_bits: int, k_bits: int
) -> ShiftAdd:
    """Start ``mag``·k + ``round_half`` at ``start`` (``mag`` below 2**x_bits, ``negative`` its sign, ``k`` below
    2**k_bits, all taken at ``start``); one cycle per bit of ``mag`` up to its highest set bit, then
    ``finished``."""
    mg = Signal(unsigned(x_bits))
    kk = Signal(unsigned(k_bits + x_bits))
    acc = Signal(unsigned(max(k_bits + x_bits, round_half.bit_length()) + 1))  # the sum never wraps
    neg, busy = Signal(), Signal()
    with m.If(start):
        m.d.sync += [mg.eq(mag), neg.eq(negative), kk.eq(k), acc.eq(round_half), busy.eq(1)]
    with m.Elif(busy & (mg != 0)):
        with m.If(mg[0]):
            m.d.sync += acc.eq(acc + kk)
        m.d.sync += [mg.eq(mg >> 1), kk.eq(kk << 1)]
    with m.Elif(busy):
        m.d.sync += busy.eq(0)
    return ShiftAdd(acc, neg, busy, busy & (mg == 0) & ~start)
