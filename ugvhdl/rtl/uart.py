"""8N1 UART receiver and transmitter with a fixed clock divisor.

The divisor is the number of clock cycles per bit; :func:`baud_divisor` derives it from the clock
and the baud rate and refuses a combination whose rate error would make the link unreliable.
"""

import math

from amaranth.hdl import Module, Signal
from amaranth.lib import wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

__all__ = ["MAX_BAUD_ERROR", "MIN_DIVISOR", "UartRx", "UartTx", "baud_divisor"]

#: Largest accepted relative baud-rate error of one side. A receiver sampling mid-bit tolerates
#: about 5 % between both ends over the 9.5 bits up to the stop bit; 2 % per side leaves margin.
MAX_BAUD_ERROR = 0.02
#: The receiver samples half a bit after the start edge, which needs a few cycles per bit.
MIN_DIVISOR = 4


def baud_divisor(clk_hz: float, baud: float) -> int:
    """Clock cycles per bit for ``baud`` at ``clk_hz``; ValueError if the rate error exceeds 2 %.

    This is what a board can make of a baud rate; the command line's ``--baud`` also keeps to the rates a
    serial port offers (:data:`ugvhdl.limits.MIN_BAUD` .. :data:`~ugvhdl.limits.MAX_BAUD`).
    """
    if not (math.isfinite(clk_hz) and clk_hz > 0 and math.isfinite(baud) and baud > 0):  # NaN fails too
        raise ValueError(f"Clock ({clk_hz!r} Hz) and baud rate ({baud!r}) must both be positive and finite.")
    divisor = round(clk_hz / baud)
    if divisor < MIN_DIVISOR:
        raise ValueError(
            f"A {clk_hz:g} Hz clock is too slow for {baud:g} baud: the UART needs at least "
            f"{MIN_DIVISOR} clock cycles per bit (at most {clk_hz / MIN_DIVISOR:g} baud)."
        )
    actual = clk_hz / divisor
    error = abs(actual - baud) / baud
    if error > MAX_BAUD_ERROR:
        raise ValueError(
            f"{baud:g} baud cannot be made from a {clk_hz:g} Hz clock: the nearest divisor "
            f"{divisor} gives {actual:.6g} baud, {100 * error:.2f} % off "
            f"(at most {100 * MAX_BAUD_ERROR:g} % is allowed)."
        )
    return divisor


def _check_divisor(divisor: int) -> int:
    if not isinstance(divisor, int) or divisor < MIN_DIVISOR:
        raise ValueError(f"The UART divisor must be an integer of at least {MIN_DIVISOR}, not {divisor!r}.")
    return divisor


class UartRx(wiring.Component):
    """8N1 receiver: ``data`` is valid in the cycle ``valid`` pulses; no back-pressure.

    ``rx`` is synchronised with two flip-flops. A start bit is confirmed half a bit after the
    falling edge, then every bit is sampled mid-bit. A stop bit that reads 0 pulses
    ``frame_error`` instead of ``valid``, and the receiver waits for the line to return high.
    """

    rx: In(1, init=1)
    data: Out(8)
    valid: Out(1)
    frame_error: Out(1)

    def __init__(self, divisor: int) -> None:
        self.divisor = _check_divisor(divisor)
        super().__init__()

    def elaborate(self, platform) -> Module:
        m = Module()
        d = self.divisor
        rx = Signal(init=1)
        m.submodules.sync_rx = FFSynchronizer(self.rx, rx, init=1)

        timer = Signal(range(d))
        bit = Signal(range(9))
        shreg = Signal(8)

        m.d.comb += self.data.eq(shreg)
        with m.If(timer != 0):
            m.d.sync += timer.eq(timer - 1)

        with m.FSM():
            with m.State("IDLE"):
                with m.If(~rx):
                    m.d.sync += timer.eq(d // 2 - 1)
                    m.next = "START"
            with m.State("START"):
                with m.If(timer == 0):
                    with m.If(rx):
                        m.next = "IDLE"  # a glitch, not a start bit
                    with m.Else():
                        m.d.sync += [timer.eq(d - 1), bit.eq(0)]
                        m.next = "DATA"
            with m.State("DATA"):
                with m.If(timer == 0):
                    m.d.sync += [shreg.eq((shreg >> 1) | (rx << 7)), timer.eq(d - 1), bit.eq(bit + 1)]
                    with m.If(bit == 7):
                        m.next = "STOP"
            with m.State("STOP"):
                with m.If(timer == 0):
                    with m.If(rx):
                        m.d.comb += self.valid.eq(1)
                        m.next = "IDLE"
                    with m.Else():
                        m.d.comb += self.frame_error.eq(1)
                        m.next = "BREAK"
            with m.State("BREAK"):
                with m.If(rx):
                    m.next = "IDLE"
        return m


class UartTx(wiring.Component):
    """8N1 transmitter: a byte is taken in a cycle where ``valid`` and ``ready`` are both high."""

    data: In(8)
    valid: In(1)
    ready: Out(1)
    tx: Out(1, init=1)

    def __init__(self, divisor: int) -> None:
        self.divisor = _check_divisor(divisor)
        super().__init__()

    def elaborate(self, platform) -> Module:
        m = Module()
        d = self.divisor
        timer = Signal(range(d))
        bits_left = Signal(range(11))
        # stop bit, 8 data bits LSB first, start bit; shifted out from the bottom
        shreg = Signal(10, init=0x3FF)

        m.d.comb += [self.tx.eq(shreg[0]), self.ready.eq(bits_left == 0)]
        with m.If(bits_left == 0):
            with m.If(self.valid):
                m.d.sync += [shreg.eq((1 << 9) | (self.data << 1)), bits_left.eq(10), timer.eq(d - 1)]
        with m.Elif(timer != 0):
            m.d.sync += timer.eq(timer - 1)
        with m.Else():
            m.d.sync += [shreg.eq((shreg >> 1) | (1 << 9)), bits_left.eq(bits_left - 1), timer.eq(d - 1)]
        return m
