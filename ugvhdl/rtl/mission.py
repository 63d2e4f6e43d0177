"""The board's mission loader: the mission frames of :mod:`ugvhdl.link.mission` into the planner's RAM.

The planner's RAM (:class:`~ugvhdl.ops.emit.RamPort`) has two banks; the planner reads one. An upload writes
the other, waypoint by waypoint as its chunks come, with each word's segment start (the previous waypoint,
or the planner's start for waypoint 0) and ``last`` flag, and runs the checksum over the coordinates' bytes.
Only an ``END`` whose checksum equals the board's switches the bank (and pulses ``restart``, so the
controller starts the new mission at waypoint 0 with its initial state); any refusal, a corrupted frame (the
link drops it) or an upload that stops keeps the old mission. ``refuse`` (the autopilot's AUTO) refuses every
upload request with status ``AUTO``; downloads (``READ``) are always answered.
"""

from __future__ import annotations

from amaranth.hdl import Cat, Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ..link.frame import CRC_ALGORITHM
from ..link.mission import CHUNK, MISSION_VERSION, OPS, STATUS, MissionLink
from ..ops.emit import RamPort
from .link import LinkEndpoint

__all__ = ["MissionLoader"]


class MissionLoader(wiring.Component):
    """Answers the mission frames of ``link`` (a :class:`LinkEndpoint` built with ``mission``) and writes
    ``ram``. Ports: ``refuse`` (in: refuse uploads), ``restart`` (out: one cycle, a new mission is in place),
    ``count`` and ``checksum`` (out: the mission the planner reads), ``busy`` (out: a request in hand)."""

    def __init__(self, mission: MissionLink, ram: RamPort, link: LinkEndpoint, checksum: int, count: int) -> None:
        self.mission, self.ram, self.link = mission, ram, link
        self.init_checksum, self.init_count = checksum, count
        super().__init__({"refuse": In(1), "restart": Out(1), "count": Out(16), "checksum": Out(16), "busy": Out(1)})

    def elaborate(self, platform) -> Module:
        m = Module()
        ml, ram, link = self.mission, self.ram, self.link
        w, bits = ml.width, ram.index_bits
        nb = (w + 7) // 8
        req, rep = link.mission_rx, link.mission_tx
        m.submodules.crc = crc = CRC_ALGORITHM(8).create()

        count = Signal(16, init=self.init_count)
        checksum = Signal(16, init=self.init_checksum)
        bank = Signal()
        m.d.comb += [ram.bank.eq(bank), self.count.eq(count), self.checksum.eq(checksum)]
        loading = Signal()  # an upload is under way
        total = Signal(16)  # its waypoint count
        due = Signal(16)  # the next waypoint it expects
        prev_x = Signal(w, init=ml.start[0] & ((1 << w) - 1))
        prev_y = Signal(w, init=ml.start[1] & ((1 << w) - 1))
        coords = Signal(2 * w * CHUNK)  # the chunk's coordinates, x0 y0 x1 y1 ...
        slot = Signal(range(CHUNK + 1))  # the chunk's waypoint being written
        nbyte = Signal(range(2 * nb + 1))  # the byte of it in the checksum
        word = Signal(2 * 8 * nb)  # its two coordinates as bytes, x first
        reading = Signal(range(CHUNK + 1))

        status = Signal(8)
        arg = Signal(16)
        out = Signal(2 * w * CHUNK)
        m.d.comb += [
            rep["version"].eq(MISSION_VERSION),
            rep["op"].eq(req["op"]),
            rep["status"].eq(status),
            rep["arg"].eq(arg),
            rep["count"].eq(count),
            rep["checksum"].eq(checksum),
        ]
        for k in range(CHUNK):
            for j, a in enumerate("xy"):
                m.d.comb += rep[f"{a}{k}"].eq(out[(2 * k + j) * w : (2 * k + j + 1) * w])
        m.d.comb += crc.data.eq(word[:8])

        def reply(code: int | Signal, value=None) -> None:
            m.d.sync += status.eq(code)
            if value is not None:
                m.d.sync += arg.eq(value)
            m.next = "REPLY"

        def padded(v: Signal) -> Signal:
            s = Signal(8 * nb)
            m.d.comb += s.eq(v.as_signed())  # sign-extended to whole bytes, as the frame sends it
            return s

        op = req["op"]
        with m.FSM(name="mission") as fsm:
            with m.State("IDLE"):
                with m.If(link.mission_valid):
                    m.d.sync += [arg.eq(req["arg"]), out.eq(0)]
                    with m.If((req["version"] != MISSION_VERSION) | (op == 0) | (op > OPS["READ"])):
                        reply(STATUS["FRAME"])
                    with m.Elif(op == OPS["READ"]):
                        with m.If(req["arg"] >= count):
                            reply(STATUS["INDEX"])
                        with m.Else():
                            m.d.sync += [ram.raddr.eq(Cat(req["arg"][:bits], bank)), reading.eq(0)]
                            m.next = "READ"
                    with m.Elif(self.refuse):
                        m.d.sync += loading.eq(0)  # an upload cut by AUTO starts again from BEGIN
                        reply(STATUS["AUTO"])
                    with m.Elif(op == OPS["BEGIN"]):
                        with m.If((req["arg"] == 0) | (req["arg"] > ml.max_waypoints)):
                            m.d.sync += loading.eq(0)
                            reply(STATUS["COUNT"])
                        with m.Else():
                            m.d.sync += [
                                loading.eq(1),
                                total.eq(req["arg"]),
                                due.eq(0),
                                prev_x.eq(ml.start[0]),
                                prev_y.eq(ml.start[1]),
                            ]
                            m.d.comb += [crc.start.eq(1), crc.valid.eq(0)]
                            reply(0, 0)
                    with m.Elif(op == OPS["CHUNK"]):
                        with m.If(~loading | (req["arg"] != due)):
                            reply(STATUS["ORDER"])
                        with m.Else():
                            m.d.sync += [
                                coords.eq(Cat(*(req[f"{a}{k}"] for k in range(CHUNK) for a in "xy"))),
                                slot.eq(0),
                            ]
                            m.next = "WRITE"
                    with m.Else():  # END
                        with m.If(~loading):
                            reply(STATUS["ORDER"])
                        with m.Elif(due != total):
                            m.d.sync += loading.eq(0)
                            reply(STATUS["INCOMPLETE"])
                        with m.Elif(crc.crc != req["arg"]):
                            m.d.sync += loading.eq(0)
                            reply(STATUS["CHECKSUM"])
                        with m.Else():
                            m.d.sync += [
                                loading.eq(0),
                                bank.eq(~bank),
                                count.eq(total),
                                checksum.eq(crc.crc),
                            ]
                            m.d.comb += self.restart.eq(1)
                            reply(0)
            with m.State("WRITE"):  # one waypoint of the chunk a cycle, then its bytes into the checksum
                x, y = coords[:w], coords[w : 2 * w]
                with m.If((slot == CHUNK) | (due == total)):
                    reply(0, due)
                with m.Else():
                    m.d.comb += [
                        ram.we.eq(1),
                        ram.addr.eq(Cat(due[:bits], ~bank)),
                        ram.data.eq(Cat(x, y, prev_x, prev_y, due == total - 1)),
                    ]
                    m.d.sync += [
                        prev_x.eq(x),
                        prev_y.eq(y),
                        word.eq(Cat(padded(x), padded(y))),
                        nbyte.eq(0),
                        coords.eq(coords >> (2 * w)),
                        slot.eq(slot + 1),
                        due.eq(due + 1),
                    ]
                    m.next = "SUM"
            with m.State("SUM"):
                m.d.comb += crc.valid.eq(1)
                m.d.sync += [word.eq(word >> 8), nbyte.eq(nbyte + 1)]
                with m.If(nbyte == 2 * nb - 1):
                    m.next = "WRITE"
            with m.State("READ"):  # the word of raddr comes a cycle later: x_sp, y_sp in its low bits
                with m.If(reading != 0):
                    k = reading - 1
                    pair = Signal(2 * w)
                    m.d.comb += pair.eq(Mux(req["arg"] + k < count, ram.rdata[: 2 * w], 0))
                    m.d.sync += out.eq(Cat(out[2 * w :], pair))
                m.d.sync += [reading.eq(reading + 1), ram.raddr.eq(ram.raddr + 1)]
                with m.If(reading == CHUNK):
                    reply(0)
            with m.State("REPLY"):
                m.d.comb += link.mission_send.eq(1)
                with m.If(link.mission_taken):
                    m.next = "IDLE"
        m.d.comb += self.busy.eq(~fsm.ongoing("IDLE"))
        return m
