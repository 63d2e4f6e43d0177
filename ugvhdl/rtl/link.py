"""Serial link endpoint: sensor frames in, response frames out, over one 8N1 UART.

The frame format is :mod:`ugvhdl.link.frame` (imported, not restated). Wiring to a controller
core with ``start``/``done`` ports::

    m.d.comb += [ctrl.start.eq(link.frame_valid), link.send.eq(ctrl.done)]
    # inputs:  ctrl.<input>.eq(link.rx_data.<field>)   (held until the next good frame)
    # outputs: link.tx_data.<field>.eq(ctrl.<output>)  (taken in the cycle ``send`` is high)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from amaranth.hdl import Cat, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from ..link.frame import CRC_ALGORITHM, ESC, ESC_XOR, FLAG, Field, FrameCodec
from .uart import UartRx, UartTx, baud_divisor

__all__ = ["ERROR_COUNT_WIDTH", "LinkEndpoint"]

#: Width of the saturating bad-frame counter.
ERROR_COUNT_WIDTH = 16


def _layout(codec: FrameCodec) -> data.StructLayout:
    return data.StructLayout({f.name: (signed if f.signed else unsigned)(f.width) for f in codec.fields})


class LinkEndpoint(wiring.Component):
    """Receives frames of ``rx_fields``, answers with frames of ``tx_fields``.

    Ports:

    * ``rx`` / ``tx``: the serial lines (idle high).
    * ``rx_data`` (struct of ``rx_fields``), ``rx_seq``: the last good frame, held until the next.
    * ``frame_valid``: high for one cycle when a good frame has just been taken into ``rx_data``.
    * ``link_error`` (sticky) and ``error_count`` (saturating): frames dropped for a bad CRC, a
      frame cut short by a FLAG, or a UART stop-bit error inside a frame. ``clear_errors`` clears
      both.
    * ``tx_data`` (struct of ``tx_fields``), ``send``: a pulse on ``send`` while ``tx_busy`` is low
      sends ``tx_data`` (taken in that cycle) as one frame echoing ``rx_seq``; a pulse while busy
      is ignored. ``tx_busy`` stays high until the last stop bit is on the line.

    ``clk_hz`` and ``baud`` give the UART divisor through :func:`baud_divisor`, which rejects a
    baud rate more than 2 % off what the clock can make.
    """

    def __init__(
        self,
        rx_fields: Iterable[Field | Sequence],
        tx_fields: Iterable[Field | Sequence],
        *,
        clk_hz: float,
        baud: float,
    ) -> None:
        self.rx_codec = FrameCodec(rx_fields)
        self.tx_codec = FrameCodec(tx_fields)
        self.divisor = baud_divisor(clk_hz, baud)
        super().__init__(
            {
                "rx": In(1, init=1),
                "tx": Out(1, init=1),
                "rx_data": Out(_layout(self.rx_codec)),
                "rx_seq": Out(8),
                "frame_valid": Out(1),
                "link_error": Out(1),
                "error_count": Out(ERROR_COUNT_WIDTH),
                "clear_errors": In(1),
                "tx_data": In(_layout(self.tx_codec)),
                "send": In(1),
                "tx_busy": Out(1),
            }
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        m.submodules.uart_rx = urx = UartRx(self.divisor)
        m.submodules.uart_tx = utx = UartTx(self.divisor)
        m.d.comb += [urx.rx.eq(self.rx), self.tx.eq(utx.tx)]
        bad = self._receiver(m, urx)
        self._error_counter(m, bad)
        self._transmitter(m, utx)
        return m

    def _receiver(self, m: Module, urx: UartRx) -> Signal:
        codec = self.rx_codec
        n_body = codec.body_len
        n_kept = 1 + codec.payload_len  # seq + payload; the CRC bytes only go through the checker
        m.submodules.rx_crc = crc = CRC_ALGORITHM(8).create()

        buf = Signal(8 * n_kept)
        count = Signal(range(n_body + 1))
        in_frame = Signal()
        esc = Signal()
        check = Signal()
        bad = Signal()
        byte = Mux(esc, urx.data ^ ESC_XOR, urx.data)
        # The byte is there a whole stop bit before ``valid`` (MIN_DIVISOR cycles at least): compared a cycle early,
        # so the frame logic's enables are not behind an 8-bit compare (the autopilot top at 100 MHz).
        is_flag, is_esc = Signal(), Signal()
        m.d.sync += [is_flag.eq(urx.data == FLAG), is_esc.eq(urx.data == ESC)]

        m.d.sync += [check.eq(0), self.frame_valid.eq(0)]
        with m.If(check):
            with m.If(crc.match_detected):
                m.d.sync += [self.frame_valid.eq(1), self.rx_seq.eq(buf[:8])]
                for f in codec.fields:
                    lo = 8 * (1 + codec.offsets[f.name])
                    m.d.sync += self.rx_data[f.name].eq(buf[lo : lo + f.width])
            with m.Else():
                m.d.comb += bad.eq(1)

        with m.If(urx.frame_error):
            with m.If(in_frame):
                m.d.comb += bad.eq(1)
                m.d.sync += in_frame.eq(0)
        with m.Elif(urx.valid):
            with m.If(is_flag):
                with m.If(in_frame & ((count != 0) | esc)):
                    m.d.comb += bad.eq(1)
                m.d.sync += [in_frame.eq(1), esc.eq(0), count.eq(0)]
            with m.Elif(~in_frame):
                pass  # outside a frame: wait for the next FLAG
            with m.Elif(is_esc & ~esc):
                m.d.sync += esc.eq(1)
            with m.Else():
                m.d.comb += [crc.data.eq(byte), crc.valid.eq(1), crc.start.eq(count == 0)]
                m.d.sync += [esc.eq(0), count.eq(count + 1)]
                with m.If(count < n_kept):
                    m.d.sync += buf.eq(Cat(buf[8:], byte))
                with m.If(count == n_body - 1):
                    m.d.sync += [in_frame.eq(0), check.eq(1)]
        return bad

    def _error_counter(self, m: Module, bad: Signal) -> None:
        with m.If(bad):
            m.d.sync += self.link_error.eq(1)
            with m.If(self.error_count != (1 << ERROR_COUNT_WIDTH) - 1):
                m.d.sync += self.error_count.eq(self.error_count + 1)
        with m.Elif(self.clear_errors):
            m.d.sync += [self.link_error.eq(0), self.error_count.eq(0)]

    def _transmitter(self, m: Module, utx: UartTx) -> None:
        codec = self.tx_codec
        n_kept = 1 + codec.payload_len
        m.submodules.tx_crc = crc = CRC_ALGORITHM(8).create()

        parts = [self.rx_seq]
        for f in codec.fields:
            padded = Signal(8 * f.nbytes, name=f"tx_{f.name}")
            m.d.comb += padded.eq(self.tx_data[f.name])  # sign- or zero-extends to whole bytes
            parts.append(padded)
        buf = Signal(8 * n_kept)
        index = Signal(range(n_kept + 2))
        cur = Signal(8)
        m.d.comb += cur.eq(Mux(index < n_kept, buf[:8], Mux(index == n_kept, crc.crc[8:], crc.crc[:8])))
        # cur changes only as a byte is taken, and the UART is busy for ten bits after that: registered, escape is
        # its own by the time it is read, and the enables of buf and index are not behind its compares.
        escape = Signal()
        m.d.sync += escape.eq((cur == FLAG) | (cur == ESC))

        def advance() -> None:
            m.d.sync += [buf.eq(buf >> 8), index.eq(index + 1)]
            with m.If(index == n_kept + 1):
                m.next = "IDLE"
            with m.Else():
                m.next = "BYTE"

        with m.FSM(name="tx") as fsm:
            with m.State("IDLE"):
                with m.If(self.send):
                    m.d.sync += [buf.eq(Cat(*parts)), index.eq(0)]
                    m.next = "FLAG"
            with m.State("FLAG"):
                m.d.comb += [utx.data.eq(FLAG), utx.valid.eq(1)]
                with m.If(utx.ready):
                    m.next = "BYTE"
            with m.State("BYTE"):
                m.d.comb += [utx.data.eq(Mux(escape, ESC, cur)), utx.valid.eq(1)]
                with m.If(utx.ready):
                    with m.If(index < n_kept):
                        m.d.comb += [crc.data.eq(cur), crc.valid.eq(1), crc.start.eq(index == 0)]
                    with m.If(escape):
                        m.next = "ESCAPED"
                    with m.Else():
                        advance()
            with m.State("ESCAPED"):
                m.d.comb += [utx.data.eq(cur ^ ESC_XOR), utx.valid.eq(1)]
                with m.If(utx.ready):
                    advance()
        m.d.comb += self.tx_busy.eq(~fsm.ongoing("IDLE") | ~utx.ready)
