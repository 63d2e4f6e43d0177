"""Mission frames: a mission uploaded to the board's planner RAM and read back, over the serial link.

Defined once for both ends: the board's loader (:mod:`ugvhdl.rtl.mission`) takes its field layout, op codes,
status codes and checksum from here. A mission frame is a frame of :mod:`ugvhdl.link.frame` of the kind
:data:`~ugvhdl.link.frame.KIND_MISSION` (``FLAG | ESC | 0x4D | stuffed(SEQ | payload | CRC)``), so the sensor
and response frames of the same link stay as they are. Layout version :data:`MISSION_VERSION`::

    request  version | op | arg (16 bits) | x0 | y0 | x1 | y1
    reply    version | op | status | arg (16) | count (16) | checksum (16) | x0 | y0 | x1 | y1

Each coordinate is the raw integer of the planner's format (signed, whole bytes, little-endian, as every
field). A request carries :data:`CHUNK` waypoints; the reply echoes the request's sequence number and op.

* ``BEGIN`` (arg: the number of waypoints) starts an upload into the bank the planner does not read.
* ``CHUNK`` (arg: its first waypoint's number, which must be the next one due) writes up to 2 waypoints; the
  reply's arg is the number of waypoints written so far.
* ``END`` (arg: the host's checksum) makes the new mission the planner's, if every waypoint came and the
  board's checksum equals the host's, and restarts the controller at waypoint 0; anything else keeps the old.
* ``READ`` (arg: the first waypoint) answers with 2 waypoints of the mission the planner reads.

Every reply carries the count and the checksum of the mission the planner reads (after the request). The
checksum is CRC-16/CCITT-FALSE over the waypoints' coordinate bytes in frame order (x then y, per waypoint).
A status other than ``OK`` is a refusal with its reason (:data:`REASONS`); a refused upload leaves the old
mission in place, and so does one that never ends.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import serial

from ..errors import DesignError, DesignErrors
from ..fixed import FormatError, quantize_constant
from ..spec.design import MissionSpec
from .frame import KIND_MISSION, Field, Frame, FrameCodec, crc16

__all__ = [
    "CHUNK",
    "MISSION_VERSION",
    "OPS",
    "REASONS",
    "MissionError",
    "MissionLink",
    "download",
    "upload",
]

#: The layout version of mission frames, their first field.
MISSION_VERSION = 1
#: Waypoints per request and reply: 2 keeps the frame buffers small (each waypoint costs its bits in the
#: receiver's buffer, the request's and the loader's registers and the reply's; on the iCE40UP5K, which the
#: autopilot fills to about 80 %, 4 waypoints a frame cost about 800 flip-flops more than none).
CHUNK = 2
#: The op codes.
OPS = {"BEGIN": 1, "CHUNK": 2, "END": 3, "READ": 4}
OK = 0
#: Status codes of a reply: why the board refused the request.
REASONS = {
    1: "the board is in AUTO; switch the receiver's mode channel to MANUAL (or let it HOLD) and upload again",
    2: "the waypoint count is 0 or more than the board's max_waypoints",
    3: "no upload is under way, or a chunk came out of order",
    4: "the upload ended before every waypoint came",
    5: "the board's checksum of the waypoints it received differs from the host's",
    6: "the waypoint asked for is past the end of the board's mission",
    7: "the board does not know this frame's version or op",
}
STATUS = {
    "AUTO": 1,
    "COUNT": 2,
    "ORDER": 3,
    "INCOMPLETE": 4,
    "CHECKSUM": 5,
    "INDEX": 6,
    "FRAME": 7,
}


class MissionError(RuntimeError):
    """The board refused a mission request, or did not answer; the message says which and why."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        #: The board's status code (:data:`REASONS`), or None for a timeout.
        self.status = status


@dataclass(frozen=True)
class MissionLink:
    """The mission frames of one design: its planner's format and ``max_waypoints``, and its start (the
    segment start of waypoint 0).

    ``width`` is the planner format's width in bits; ``start`` the raw start position."""

    width: int
    max_waypoints: int
    start: tuple[int, int]

    @classmethod
    def of(cls, graph) -> MissionLink:
        """The mission frames of a graph whose planner reads a RAM (a design with ``vehicle:``)."""
        if graph.planner is None or not graph.design.runtime_missions:
            raise ValueError(
                f"The design '{graph.design.name}' has no mission planner that loads missions at run time (a "
                "'mission_planner' block and a 'vehicle:' section)."
            )
        p = graph.blocks[graph.planner]
        return cls(p.p["format"].width, graph.design.max_waypoints, p.start[0])

    def request_fields(self) -> list[Field]:
        coords = [Field(f"{a}{k}", self.width, True) for k in range(CHUNK) for a in "xy"]
        return [Field("version", 8), Field("op", 8), Field("arg", 16), *coords]

    def reply_fields(self) -> list[Field]:
        coords = [Field(f"{a}{k}", self.width, True) for k in range(CHUNK) for a in "xy"]
        head = [Field("version", 8), Field("op", 8), Field("status", 8), Field("arg", 16)]
        return [*head, Field("count", 16), Field("checksum", 16), *coords]

    @property
    def request(self) -> FrameCodec:
        return FrameCodec(self.request_fields(), kind=KIND_MISSION)

    @property
    def reply(self) -> FrameCodec:
        return FrameCodec(self.reply_fields(), kind=KIND_MISSION)

    def raws(self, mission: MissionSpec, fmt, what: str) -> list[tuple[int, int]]:
        """The mission's waypoints as raw integers of the planner's format ``fmt``; :class:`DesignErrors`, each
        located at its coordinate, for every waypoint outside the format and for more than ``max_waypoints``.
        ``what`` names the design's limit in the message."""
        errors = []
        if len(mission.x) > self.max_waypoints:
            errors.append(
                DesignError(
                    f"mission '{mission.name}' has {len(mission.x)} waypoints, more than the board's planner "
                    f"holds (max_waypoints: {self.max_waypoints} in {what}).",
                    mission.loc,
                )
            )
        out = []
        for k, (x, y) in enumerate(mission.waypoints):
            pair = []
            for axis, v in (("x", x), ("y", y)):
                try:
                    pair.append(quantize_constant(v, fmt)[0])
                except FormatError:
                    errors.append(
                        DesignError(
                            f"waypoint {k} of mission '{mission.name}' has {axis} = {v:g}, which does not fit the "
                            f"planner's format {fmt} ({fmt.min_real:g} to {fmt.max_real:g}).",
                            mission.waypoint_loc(k, axis),
                        )
                    )
                    pair.append(0)
            out.append((pair[0], pair[1]))
        if errors:
            raise DesignErrors(errors)
        return out

    def coord_bytes(self, raw: int) -> bytes:
        n = (self.width + 7) // 8
        return (raw & ((1 << (8 * n)) - 1)).to_bytes(n, "little")

    def checksum(self, raws: Sequence[tuple[int, int]]) -> int:
        """The mission's checksum: CRC-16 over its coordinates' bytes, x then y per waypoint."""
        return crc16(b"".join(self.coord_bytes(x) + self.coord_bytes(y) for x, y in raws))

    def _values(self, op: str, arg: int, coords: Sequence[tuple[int, int]] = ()) -> dict[str, int]:
        v = {"version": MISSION_VERSION, "op": OPS[op], "arg": arg}
        for k in range(CHUNK):
            x, y = coords[k] if k < len(coords) else (0, 0)
            v[f"x{k}"], v[f"y{k}"] = x, y
        return v

    def upload_requests(self, raws: Sequence[tuple[int, int]]) -> list[dict[str, int]]:
        """The requests of one upload, in order: BEGIN, the chunks, END with the checksum."""
        out = [self._values("BEGIN", len(raws))]
        out += [self._values("CHUNK", k, raws[k : k + CHUNK]) for k in range(0, len(raws), CHUNK)]
        return [*out, self._values("END", self.checksum(raws))]

    def upload_frames(self, raws: Sequence[tuple[int, int]], seq: int = 0) -> list[bytes]:
        """The wire bytes of one upload, a frame per request, sequence numbers from ``seq`` (mod 256): what a
        board-level simulation sends to the autopilot's ``rx`` pin."""
        req = self.request
        return [req.encode((seq + i) % 256, v) for i, v in enumerate(self.upload_requests(raws))]

    def read_request(self, first: int) -> dict[str, int]:
        return self._values("READ", first)


def _reason(link_status: int) -> str:
    return REASONS.get(link_status, f"an unknown status code {link_status}")


class _Port:
    """Stop and wait over a pyserial port: one request, its reply (same sequence number and op)."""

    def __init__(self, port: serial.SerialBase, link: MissionLink, timeout: float, retries: int, name: str) -> None:
        self.port, self.link, self.timeout, self.retries, self.name = port, link, timeout, retries, name
        self.decoder = link.reply.decoder()
        self.seq = 0
        port.timeout = min(timeout, 0.02)

    def ask(self, values: dict[str, int]) -> Frame:
        wire = self.link.request.encode(self.seq, values)
        for _ in range(1 + self.retries):
            self.port.write(wire)
            deadline = time.monotonic() + self.timeout
            while time.monotonic() < deadline:
                data = self.port.read(1)
                while data and (n := self.port.in_waiting):
                    data += self.port.read(n)
                for f in self.decoder.feed(data):
                    if f.seq == self.seq and f.values["op"] == values["op"]:
                        self.seq = (self.seq + 1) % 256
                        return f
        op = next(k for k, v in OPS.items() if v == values["op"])
        raise MissionError(
            f"No answer from the board on {self.name} to the mission frame {op} after {1 + self.retries} tries of "
            f"{self.timeout:g} s each. Check that the board is connected and powered, that it is programmed with "
            "this design's build (its max_waypoints and planner format), and the baud rate."
        )


def _checked(reply: Frame, what: str) -> Frame:
    status = reply.values["status"]
    if reply.values["version"] != MISSION_VERSION:
        raise MissionError(
            f"The board answered {what} with mission frame version {reply.values['version']}, not "
            f"{MISSION_VERSION}; rebuild the board with this ugvhdl.",
            STATUS["FRAME"],
        )
    if status != OK:
        raise MissionError(f"The board refused {what}: {_reason(status)} (status {status}).", status)
    return reply


def upload(
    port: serial.SerialBase,
    link: MissionLink,
    raws: Sequence[tuple[int, int]],
    *,
    timeout: float,
    retries: int,
    name: str = "the port",
    progress: Callable[[str], None] | None = None,
) -> int:
    """Upload ``raws`` and return the checksum the board acknowledged; :class:`MissionError` if it refuses or
    does not answer (the board then keeps its old mission)."""
    ask = _Port(port, link, timeout, retries, name)
    reqs = link.upload_requests(raws)
    for i, values in enumerate(reqs):
        what = ("BEGIN", "CHUNK", "END")[0 if i == 0 else 2 if i == len(reqs) - 1 else 1]
        reply = _checked(ask.ask(values), f"the mission frame {what}" + (f" {values['arg']}" if i else ""))
        if progress is not None and what == "CHUNK":
            progress(f"{min(reply.values['arg'], len(raws))}/{len(raws)} waypoints acknowledged")
    want = link.checksum(raws)
    if reply.values["checksum"] != want or reply.values["count"] != len(raws):
        raise MissionError(
            f"The board acknowledged the upload with {reply.values['count']} waypoints and checksum "
            f"0x{reply.values['checksum']:04x}, but the mission has {len(raws)} and 0x{want:04x}.",
            STATUS["CHECKSUM"],
        )
    return want


def download(
    port: serial.SerialBase, link: MissionLink, *, timeout: float, retries: int, name: str = "the port"
) -> tuple[list[tuple[int, int]], int]:
    """The mission the board's planner reads, as raw waypoints, and the board's checksum of it."""
    ask = _Port(port, link, timeout, retries, name)
    raws: list[tuple[int, int]] = []
    count = 1
    checksum = 0
    while len(raws) < count:
        reply = _checked(ask.ask(link.read_request(len(raws))), f"the mission frame READ {len(raws)}")
        count, checksum = reply.values["count"], reply.values["checksum"]
        for k in range(min(CHUNK, count - len(raws))):
            raws.append((reply.values[f"x{k}"], reply.values[f"y{k}"]))
    if link.checksum(raws) != checksum:
        raise MissionError(
            f"The waypoints read back have checksum 0x{link.checksum(raws):04x}, but the board reports "
            f"0x{checksum:04x}; read again.",
            STATUS["CHECKSUM"],
        )
    return raws, checksum
