"""Serial link endpoint: sensor frames in, response frames out, over one 8N1 UART.

The frame format is :mod:`ugvhdl.link.frame` (imported, not restated). Wiring to a controller
core with ``start``/``done`` ports::

    m.d.comb += [ctrl.start.eq(link.frame_valid), link.send.eq(ctrl.done)]
    # inputs:  ctrl.<input>.eq(link.rx_data.<field>)   (held until the next good frame)
    # outputs: link.tx_data.<field>.eq(ctrl.<output>)  (taken in the cycle ``send`` is high)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from amaranth.hdl import Cat, Module, Mux, Signal, Value, signed, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from ..link.frame import CRC_ALGORITHM, ESC, ESC_XOR, FLAG, KIND_MISSION, Field, FrameCodec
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

    * With ``mission`` (two codecs of the kind ``KIND_MISSION``, ``link.mission``): ``mission_rx``,
      ``mission_seq`` and ``mission_valid`` as ``rx_data``, ``rx_seq`` and ``frame_valid`` for the frames of
      that kind; ``mission_send`` (held until ``mission_taken``) sends ``mission_tx`` echoing ``mission_seq``
      before any further response frame (``tx_busy`` is high while it waits), so telemetry cannot starve it.
      Frames of a kind the endpoint does not take are skipped, not errors.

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
        mission: tuple[FrameCodec, FrameCodec] | None = None,
    ) -> None:
        self.rx_codec = FrameCodec(rx_fields)
        self.tx_codec = FrameCodec(tx_fields)
        self.divisor = baud_divisor(clk_hz, baud)
        #: The frames of a second kind (``link.mission``'s requests in, replies out), or None.
        self.mission = mission
        extra = {}
        if mission is not None:
            extra = {
                "mission_rx": Out(_layout(mission[0])),
                "mission_seq": Out(8),
                "mission_valid": Out(1),
                "mission_tx": In(_layout(mission[1])),
                "mission_send": In(1),
                "mission_taken": Out(1),
            }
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
                **extra,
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

        mission = self.mission[0] if self.mission is not None else None
        n_body2 = mission.body_len if mission is not None else 0
        buf = Signal(8 * n_kept)
        count = Signal(range(max(n_body, n_body2) + 1))
        in_frame = Signal()
        esc = Signal()
        check = Signal()
        bad = Signal()
        byte = Mux(esc, urx.data ^ ESC_XOR, urx.data)
        # The byte is there a whole stop bit before ``valid`` (MIN_DIVISOR cycles at least): compared a cycle early,
        # so the frame logic's enables are not behind an 8-bit compare (the autopilot top at 100 MHz).
        is_flag, is_esc = Signal(), Signal()
        m.d.sync += [is_flag.eq(urx.data == FLAG), is_esc.eq(urx.data == ESC)]
        # the second kind's frames; named, so that `prove`'s link check finds them in the Verilog
        start, opening = Signal(name="mission_start"), Signal(name="mission_opening")
        kind, check2 = Signal(name="mission_kind"), Signal(name="mission_check")
        buf2 = Signal(8 * (n_body2 - 2) if mission is not None else 1)

        m.d.sync += [check.eq(0), self.frame_valid.eq(0)]
        if mission is not None:
            m.d.sync += [check2.eq(0), self.mission_valid.eq(0)]
            with m.If(check2):
                with m.If(crc.match_detected):
                    m.d.sync += [self.mission_valid.eq(1), self.mission_seq.eq(buf2[:8])]
                    for f in mission.fields:
                        lo = 8 * (1 + mission.offsets[f.name])
                        m.d.sync += self.mission_rx[f.name].eq(buf2[lo : lo + f.width])
                with m.Else():
                    m.d.comb += bad.eq(1)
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
                if mission is not None:
                    m.d.sync += [start.eq(1), opening.eq(0), kind.eq(0)]
            with m.Elif(~in_frame):
                pass  # outside a frame: wait for the next FLAG
            if mission is not None:  # FLAG ESC KIND: a byte after the ESC that no stuffing makes
                with m.Elif(opening & (urx.data != FLAG ^ ESC_XOR) & (urx.data != ESC ^ ESC_XOR)):
                    m.d.sync += [opening.eq(0), esc.eq(0)]
                    with m.If(urx.data == KIND_MISSION):
                        m.d.sync += kind.eq(1)
                    with m.Else():
                        m.d.sync += in_frame.eq(0)  # a kind this endpoint does not take: skip it
            with m.Elif(is_esc & ~esc):
                m.d.sync += esc.eq(1)
                if mission is not None:
                    m.d.sync += [opening.eq(start), start.eq(0)]
            with m.Else():
                m.d.comb += [crc.data.eq(byte), crc.valid.eq(1), crc.start.eq(count == 0)]
                m.d.sync += [esc.eq(0), count.eq(count + 1)]

                def first_kind() -> None:
                    with m.If(count < n_kept):
                        m.d.sync += buf.eq(Cat(buf[8:], byte))
                    with m.If(count == n_body - 1):
                        m.d.sync += [in_frame.eq(0), check.eq(1)]

                if mission is None:
                    first_kind()
                else:
                    m.d.sync += [start.eq(0), opening.eq(0)]
                    with m.If(kind):
                        with m.If(count < n_body2 - 2):
                            m.d.sync += buf2.eq(Cat(buf2[8:], byte))
                        with m.If(count == n_body2 - 1):
                            m.d.sync += [in_frame.eq(0), check2.eq(1)]
                    with m.Else():
                        first_kind()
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
        m.submodules.tx_crc = crc = CRC_ALGORITHM(8).create()

        def parts_of(codec: FrameCodec, data, seq, prefix: str) -> list[Value]:
            parts = [seq]
            for f in codec.fields:
                padded = Signal(8 * f.nbytes, name=f"{prefix}_{f.name}")
                m.d.comb += padded.eq(data[f.name])  # sign- or zero-extends to whole bytes
                parts.append(padded)
            return parts

        parts = parts_of(codec, self.tx_data, self.rx_seq, "tx")
        mission = self.mission[1] if self.mission is not None else None
        mparts = parts_of(mission, self.mission_tx, self.mission_seq, "mtx") if mission is not None else []
        n_kept = 1 + codec.payload_len
        n_max = max(n_kept, 1 + mission.payload_len) if mission is not None else n_kept
        buf = Signal(8 * n_max)
        index = Signal(range(n_max + 2))
        kind = Signal()  # sending a frame of the second kind
        n_now = n_kept if mission is None else Mux(kind, 1 + mission.payload_len, n_kept)
        cur = Signal(8)
        m.d.comb += cur.eq(Mux(index < n_now, buf[:8], Mux(index == n_now, crc.crc[8:], crc.crc[:8])))
        # cur changes only as a byte is taken, and the UART is busy for ten bits after that: registered, escape is
        # its own by the time it is read, and the enables of buf and index are not behind its compares.
        escape = Signal()
        m.d.sync += escape.eq((cur == FLAG) | (cur == ESC))

        def advance() -> None:
            m.d.sync += [buf.eq(buf >> 8), index.eq(index + 1)]
            with m.If(index == n_now + 1):
                m.next = "IDLE"
            with m.Else():
                m.next = "BYTE"

        with m.FSM(name="tx") as fsm:
            with m.State("IDLE"):
                if mission is not None:  # a mission reply first: tx_busy holds the response frames back for it
                    with m.If(self.mission_send):
                        m.d.sync += [buf.eq(Cat(*mparts)), index.eq(0), kind.eq(1)]
                        m.d.comb += self.mission_taken.eq(1)
                        m.next = "FLAG"
                with m.Elif(self.send) if mission is not None else m.If(self.send):
                    m.d.sync += [buf.eq(Cat(*parts)), index.eq(0)]
                    if mission is not None:
                        m.d.sync += kind.eq(0)
                    m.next = "FLAG"
            with m.State("FLAG"):
                m.d.comb += [utx.data.eq(FLAG), utx.valid.eq(1)]
                with m.If(utx.ready):
                    m.next = "BYTE" if mission is None else "KIND_ESC"
            if mission is not None:
                with m.State("KIND_ESC"):
                    with m.If(~kind):
                        m.next = "BYTE"
                    with m.Else():
                        m.d.comb += [utx.data.eq(ESC), utx.valid.eq(1)]
                        with m.If(utx.ready):
                            m.next = "KIND"
                with m.State("KIND"):
                    m.d.comb += [utx.data.eq(KIND_MISSION), utx.valid.eq(1)]
                    with m.If(utx.ready):
                        m.next = "BYTE"
            with m.State("BYTE"):
                m.d.comb += [utx.data.eq(Mux(escape, ESC, cur)), utx.valid.eq(1)]
                with m.If(utx.ready):
                    with m.If(index < n_now):
                        m.d.comb += [crc.data.eq(cur), crc.valid.eq(1), crc.start.eq(index == 0)]
                    with m.If(escape):
                        m.next = "ESCAPED"
                    with m.Else():
                        advance()
            with m.State("ESCAPED"):
                m.d.comb += [utx.data.eq(cur ^ ESC_XOR), utx.valid.eq(1)]
                with m.If(utx.ready):
                    advance()
        busy = ~fsm.ongoing("IDLE") | ~utx.ready
        m.d.comb += self.tx_busy.eq(busy if mission is None else busy | self.mission_send)
