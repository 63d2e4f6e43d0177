"""The serial frame between the host and the FPGA, defined once for both sides.

The RTL endpoint (:mod:`ugvhdl.rtl.link`) imports the constants, the CRC and the field layout from
here, so the hardware and the host cannot drift apart.

Wire format (one frame)::

    FLAG | stuffed( SEQ | PAYLOAD ... | CRC_HI | CRC_LO )

* ``FLAG`` = 0x7E opens every frame; it never occurs inside a frame.
* Inside a frame, the bytes 0x7E and 0x7D are sent as ``ESC, byte ^ 0x20`` with ``ESC`` = 0x7D
  (HDLC/PPP asynchronous byte stuffing, RFC 1662).
* ``SEQ`` is a sequence number (0..255); the FPGA echoes it in its response.
* ``PAYLOAD`` is a fixed list of fields, each in whole bytes, little-endian, in the order given.
  A field of ``width`` bits takes ``ceil(width / 8)`` bytes; its value is its two's complement
  in ``width`` bits, and the padding bits above repeat the sign (signed) or are zero (unsigned).
  A receiver reads only the low ``width`` bits.
* ``CRC`` is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR) over the
  unstuffed ``SEQ | PAYLOAD`` bytes, sent most significant byte first; a good frame therefore
  leaves the CRC register at the residue 0 after its last byte.

Frames of another kind (the mission frames of :mod:`ugvhdl.link.mission`) open with ``FLAG | ESC | KIND``:
after an ESC only 0x5E and 0x5D occur in a stuffed frame, so a ``KIND`` byte outside those two cannot be the
start of a frame of the first kind. :class:`Decoder` (and an RTL endpoint built to take mission frames) takes
the frames of its own kind and skips the others to the next FLAG without counting them as errors.

Resynchronisation: a FLAG always starts a new frame, whatever state the receiver is in; a frame
that was still incomplete is dropped and counted as truncated. After exactly ``1 + payload + 2``
unstuffed bytes the receiver checks the CRC and then ignores bytes until the next FLAG. So a
corrupted or lost byte costs at most the frame it belongs to. Repeated FLAGs (idle fill) are
allowed and are not errors. Timeouts are left to the host.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from amaranth.lib import crc as _crc

__all__ = [
    "CRC_ALGORITHM",
    "ESC",
    "ESC_XOR",
    "FLAG",
    "KIND_MISSION",
    "Decoder",
    "Field",
    "Frame",
    "FrameCodec",
    "crc16",
    "stuff",
]

FLAG = 0x7E
ESC = 0x7D
ESC_XOR = 0x20
#: The kind byte of a mission frame (``FLAG | ESC | KIND_MISSION | ...``): 'M', neither 0x5E nor 0x5D.
KIND_MISSION = 0x4D

#: CRC-16/CCITT-FALSE: Hamming distance 4 for frames up to 4 KiB, every odd number of bit errors
#: and every burst up to 16 bits is caught; 8-bit CRCs would let 1 in 256 random corruptions pass.
CRC_ALGORITHM: _crc.Algorithm = _crc.catalog.CRC16_CCITT_FALSE
_CRC_BYTES = 2


def _make_table() -> tuple[int, ...]:
    algo = CRC_ALGORITHM
    assert algo.crc_width == 16 and not algo.reflect_input and not algo.reflect_output
    table = []
    for byte in range(256):
        reg = byte << 8
        for _ in range(8):
            reg = ((reg << 1) ^ algo.polynomial) if reg & 0x8000 else (reg << 1)
        table.append(reg & 0xFFFF)
    return tuple(table)


_TABLE = _make_table()


def crc16(data: bytes | Iterable[int]) -> int:
    """CRC of ``data`` with :data:`CRC_ALGORITHM`, table-driven (the host side of the CRC)."""
    reg = CRC_ALGORITHM.initial_crc
    for byte in data:
        reg = ((reg << 8) & 0xFFFF) ^ _TABLE[((reg >> 8) ^ byte) & 0xFF]
    return reg ^ CRC_ALGORITHM.xor_output


def stuff(body: bytes) -> bytes:
    """Escape FLAG and ESC bytes of a frame body (everything after the opening FLAG)."""
    out = bytearray()
    for byte in body:
        if byte in (FLAG, ESC):
            out += bytes((ESC, byte ^ ESC_XOR))
        else:
            out.append(byte)
    return bytes(out)


class Field(NamedTuple):
    """One payload field: its name, its width in bits and whether it is two's complement."""

    name: str
    width: int
    signed: bool = False

    @property
    def nbytes(self) -> int:
        return (self.width + 7) // 8

    @property
    def min(self) -> int:
        return -(1 << (self.width - 1)) if self.signed else 0

    @property
    def max(self) -> int:
        return (1 << (self.width - 1)) - 1 if self.signed else (1 << self.width) - 1


def _as_field(spec: Field | Sequence) -> Field:
    if isinstance(spec, Field):
        f = spec
    elif isinstance(spec, Sequence) and not isinstance(spec, str) and len(spec) in (2, 3):
        f = Field(*spec)
    else:
        raise TypeError(f"A payload field is (name, width_bits) or (name, width_bits, signed), not {spec!r}.")
    if not isinstance(f.name, str) or not f.name.isidentifier():
        raise ValueError(f"Field name {f.name!r} must be a Python identifier.")
    if not isinstance(f.width, int) or isinstance(f.width, bool) or not 1 <= f.width <= 64:
        raise ValueError(f"Field {f.name!r} has width {f.width!r}; a width must be an integer from 1 to 64.")
    return Field(f.name, f.width, bool(f.signed))


@dataclass(frozen=True)
class Frame:
    """A decoded frame: its sequence number and its field values by name."""

    seq: int
    values: dict[str, int] = field(hash=False)


class FrameCodec:
    """The byte layout of one direction of the link, given its payload fields in order."""

    def __init__(self, fields: Iterable[Field | Sequence], kind: int | None = None) -> None:
        if kind is not None and (kind in (FLAG ^ ESC_XOR, ESC ^ ESC_XOR, FLAG, ESC) or not 0 <= kind <= 255):
            raise ValueError(f"A frame kind byte cannot be {kind!r}: it must not read as an escaped byte.")
        #: The kind byte after ``FLAG | ESC`` (None: the frames of the first kind, which have none).
        self.kind = kind
        self.fields: tuple[Field, ...] = tuple(_as_field(f) for f in fields)
        names = [f.name for f in self.fields]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"Field names must be unique; repeated: {', '.join(dupes)}.")
        offsets, pos = {}, 0
        for f in self.fields:
            offsets[f.name] = pos
            pos += f.nbytes
        #: Byte offset of each field inside the payload.
        self.offsets: dict[str, int] = offsets
        #: Payload length in bytes.
        self.payload_len: int = pos
        #: Unstuffed bytes after the FLAG: sequence number, payload, CRC.
        self.body_len: int = 1 + pos + _CRC_BYTES

    def pack_payload(self, values: Mapping[str, int]) -> bytes:
        """Payload bytes for ``values``; every field must be given and fit its width."""
        missing = [f.name for f in self.fields if f.name not in values]
        extra = sorted(set(values) - {f.name for f in self.fields})
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"missing {', '.join(missing)}")
            if extra:
                parts.append(f"unknown {', '.join(extra)}")
            raise ValueError(f"Frame values do not match the fields ({'; '.join(parts)}).")
        out = bytearray()
        for f in self.fields:
            v = values[f.name]
            if not isinstance(v, int) or isinstance(v, bool):
                raise TypeError(f"Field {f.name!r} needs an int, not {v!r}.")
            if not f.min <= v <= f.max:
                raise ValueError(
                    f"Field {f.name!r} value {v} does not fit in {f.width} bits "
                    f"({'signed' if f.signed else 'unsigned'}: {f.min}..{f.max})."
                )
            out += (v & ((1 << (8 * f.nbytes)) - 1)).to_bytes(f.nbytes, "little")
        return bytes(out)

    def unpack_payload(self, payload: bytes) -> dict[str, int]:
        """Field values from payload bytes (padding bits above each field's width are ignored)."""
        if len(payload) != self.payload_len:
            raise ValueError(f"A payload has {self.payload_len} bytes, not {len(payload)}.")
        values = {}
        for f in self.fields:
            o = self.offsets[f.name]
            raw = int.from_bytes(payload[o : o + f.nbytes], "little") & ((1 << f.width) - 1)
            if f.signed and raw >> (f.width - 1):
                raw -= 1 << f.width
            values[f.name] = raw
        return values

    def body(self, seq: int, values: Mapping[str, int]) -> bytes:
        """Unstuffed frame body: sequence number, payload and CRC."""
        if not isinstance(seq, int) or not 0 <= seq <= 255:
            raise ValueError(f"The sequence number must be an int from 0 to 255, not {seq!r}.")
        data = bytes((seq,)) + self.pack_payload(values)
        return data + crc16(data).to_bytes(_CRC_BYTES, "big")

    def encode(self, seq: int, values: Mapping[str, int]) -> bytes:
        """The frame as sent on the wire: FLAG and the stuffed body."""
        opener = bytes((FLAG,)) if self.kind is None else bytes((FLAG, ESC, self.kind))
        return opener + stuff(self.body(seq, values))

    def decoder(self) -> Decoder:
        return Decoder(self)


class Decoder:
    """Incremental receiver; the same state machine as the RTL endpoint's receiver.

    Counters: ``frames`` (good), ``crc_errors``, ``truncated`` (a FLAG arrived before the frame
    was complete) and ``skipped`` (bytes seen outside any frame, not errors).
    """

    def __init__(self, codec: FrameCodec) -> None:
        self.codec = codec
        self.frames = 0
        self.crc_errors = 0
        self.truncated = 0
        self.skipped = 0
        self._in_frame = False
        self._esc = False
        self._opening = False  # the byte after an ESC that follows the FLAG: a kind byte or an escaped SEQ
        self._start = False  # the next byte is the first after a FLAG
        self._buf = bytearray()

    @property
    def errors(self) -> int:
        """Bad frames dropped so far."""
        return self.crc_errors + self.truncated

    def feed(self, data: bytes) -> list[Frame]:
        """Consume received bytes and return the good frames completed by them, in order."""
        out: list[Frame] = []
        kind = self.codec.kind
        for byte in data:
            if byte == FLAG:
                if self._in_frame and (self._buf or self._esc or self._opening):
                    self.truncated += 1
                self._in_frame, self._esc, self._opening, self._start = True, False, False, True
                self._buf.clear()
                continue
            if not self._in_frame:
                self.skipped += 1
                continue
            if self._start:  # the first byte after the FLAG: an ESC may open a kind byte
                self._start = False
                if byte == ESC:
                    self._opening = True
                    continue
                if kind is not None:  # a frame of the first kind: not ours
                    self._in_frame = False
                    self.skipped += 1
                    continue
            elif self._opening:
                self._opening = False
                escaped = byte in (FLAG ^ ESC_XOR, ESC ^ ESC_XOR)
                if not escaped and byte == kind:
                    continue
                if not escaped or kind is not None:  # another kind's byte, or a first-kind frame (not ours)
                    self._in_frame = False
                    self.skipped += 1
                    continue
                self._esc = True  # the escaped SEQ of a frame of the first kind
            elif byte == ESC and not self._esc:
                self._esc = True
                continue
            self._buf.append(byte ^ ESC_XOR if self._esc else byte)
            self._esc = False
            if len(self._buf) == self.codec.body_len:
                self._in_frame = False
                frame = self._check(bytes(self._buf))
                self._buf.clear()
                if frame is not None:
                    out.append(frame)
        return out

    def _check(self, body: bytes) -> Frame | None:
        data, tail = body[:-_CRC_BYTES], body[-_CRC_BYTES:]
        if crc16(data) != int.from_bytes(tail, "big"):
            self.crc_errors += 1
            return None
        self.frames += 1
        return Frame(data[0], self.codec.unpack_payload(data[1:]))
