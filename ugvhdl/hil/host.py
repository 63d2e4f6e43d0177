"""The host side of hardware in the loop: the truck on the PC, the controller on the board, frame by frame.

:class:`HilBackend` is a :class:`~ugvhdl.sim.backends.Backend`, so :func:`~ugvhdl.sim.run_mission` and
:func:`~ugvhdl.sim.write_run` give the same trace, summary and plots as ``ugvhdl simulate``. Per sample,
``compute`` quantises the sensed values exactly as the bit-true backends do (``gateway_in``), sends them
as one sensor frame and waits for the response frame with the raw outputs and the planner status.

Stop and wait, one sequence number per sample (mod 256). A response is accepted only if its CRC is good
and it echoes the sequence number of the sample being computed; anything else (damaged bytes, the late
duplicate of an earlier response) is dropped. Without an acceptable response within ``timeout`` the
*same* frame is sent again (same sequence number), at once if a damaged frame arrived instead. The board
answers a repeated sequence number with its held response instead of computing again, so no sample is
applied twice or skipped. After ``retries`` resends without an answer the link counts as dead:
:class:`HilError`, with a message that says what to check.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import serial

from .._options import serial_port_problem
from ..ir import Graph
from ..limits import MAX_BAUD, MAX_TIMEOUT_S, MIN_BAUD
from ..link.frame import Frame, FrameCodec
from ..rtl.board import DEFAULT_BAUD, FLAG_RESTART, response_fields, sensor_fields
from ..sim.backends import Arrays, Backend, SampleResult

__all__ = ["DEFAULT_RETRIES", "DEFAULT_TIMEOUT_S", "HilBackend", "HilError", "LinkStats"]

#: Seconds to wait for a response before the frame is sent again. At 115200 baud a round trip takes
#: about 3 ms; USB serial adapters add up to 16 ms of latency each way.
DEFAULT_TIMEOUT_S = 0.25
#: Resends of one frame before the link counts as dead.
DEFAULT_RETRIES = 8
_POLL_S = 0.02


class HilError(RuntimeError):
    """The board cannot be reached or stopped answering; the message says what to check."""


@dataclass
class LinkStats:
    """What the link went through during a run (host side, and the board's own error count)."""

    frames_sent: int = 0  # sensor frames written, resends included
    resends: int = 0
    timeouts: int = 0  # waits that ended without an acceptable response
    stale_responses: int = 0  # good frames with another sequence number (late duplicates)
    damaged_responses: int = 0  # frames the host dropped for a bad CRC or a cut
    board_link_errors: int = 0  # the board's count of dropped sensor frames (from the last response)
    max_tries: int = 0  # the most frames any one sample needed

    def to_json(self) -> dict[str, int]:
        return asdict(self)


class HilBackend(Backend):
    """The controller on a board (or a simulated board) behind a serial port.

    ``port`` is anything :func:`serial.serial_for_url` opens: a device (``/dev/ttyUSB0``, ``COM3``) or a
    URL such as ``socket://127.0.0.1:5000``; or an already open pyserial port. ``baud`` must be the rate
    the board was built for (``ugvhdl build --board … --baud``).
    """

    name = "hil"
    hardware = True  # the bit-true model beside the board counts the overflow events and checks every sample

    def __init__(
        self,
        graph: Graph,
        n: int = 1,
        vcd: Path | None = None,
        *,
        port: str | serial.SerialBase,
        baud: float = DEFAULT_BAUD,
        timeout: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
    ) -> None:
        if n != 1:
            raise ValueError("the 'hil' backend flies one truck at a time; use 'fixed' for batches.")
        if not 0 < timeout <= MAX_TIMEOUT_S:  # false for NaN too
            raise ValueError(f"The response timeout must be above 0 and at most {MAX_TIMEOUT_S:g} s, not {timeout!r}.")
        if not MIN_BAUD <= baud <= MAX_BAUD:
            raise ValueError(f"The baud rate must be from {MIN_BAUD:.0f} to {MAX_BAUD:.0f}, not {baud!r}.")
        if not isinstance(retries, int) or retries < 0:
            raise ValueError(f"The number of resends must be a non-negative int, not {retries!r}.")
        problem = None if isinstance(port, serial.SerialBase) else serial_port_problem(port)
        if problem is not None:  # the checks of --port
            raise ValueError(problem[:1].upper() + problem[1:])
        super().__init__(graph, n, vcd)
        self.sensor = FrameCodec(sensor_fields(graph))
        self.response = FrameCodec(response_fields(graph))
        self.decoder = self.response.decoder()
        self.timeout = float(timeout)
        self.retries = retries
        self.baud = baud
        self.stats = LinkStats()
        if isinstance(port, serial.SerialBase):
            self.port_name = str(port.name or port.port)
            self.port = port
        else:
            self.port_name = port
            try:
                self.port = serial.serial_for_url(port, baudrate=round(baud))
            except (serial.SerialException, OSError, ValueError) as exc:
                raise HilError(f"Cannot open the serial port {port!r}: {exc}.") from None
        # A fixed poll interval: setting pyserial's timeout reconfigures a real port (tcsetattr) each time.
        self.port.timeout = min(self.timeout, _POLL_S)
        self.port.reset_input_buffer()
        self._seq = 0
        self._sample = 0

    def close(self) -> None:
        self.port.close()

    def __enter__(self) -> HilBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------------

    def compute(self, inputs: Arrays) -> SampleResult:
        d = self.graph.design
        raw_in = self.gateway_in(inputs)
        values = {name: int(raw_in[name][0]) for name in d.inputs}
        values["flags"] = FLAG_RESTART if self._sample == 0 else 0
        frame = self._transact(values)
        raw_out = {name: np.array([frame.values[name]]) for name in d.outputs}
        state = {}
        if self.graph.planner is not None:
            state = {
                f"{self.graph.planner}.index": np.array([frame.values["waypoint"]]),
                f"{self.graph.planner}.arrived": np.array([frame.values["arrived"]]),
            }
        self.stats.board_link_errors = frame.values["link_errors"]
        self._sample += 1
        return SampleResult(self.gateway_out(raw_out), raw_in, raw_out, state, self.graph.cycles_to_done)

    def _transact(self, values: dict[str, int]) -> Frame:
        """Send one sample's frame until its response comes; HilError when the link is dead."""
        seq = self._seq
        wire = self.sensor.encode(seq, values)
        st = self.stats
        for attempt in range(1 + self.retries):
            if attempt:
                st.resends += 1
            self._write(wire)
            st.frames_sent += 1
            frame = self._await(seq)
            if frame is not None:
                st.max_tries = max(st.max_tries, attempt + 1)
                self._seq = (seq + 1) % 256
                return frame
        dec = self.decoder
        raise HilError(
            f"No answer from the board on {self.port_name} for sample {self._sample} (sequence number {seq}) "
            f"after {1 + self.retries} tries of {self.timeout:g} s each. Check that the board is connected to "
            f"{self.port_name} and powered, that it is programmed with this design's board build "
            f"(ugvhdl build {self.graph.design.path} --board NAME --mission {self.graph.mission.name}, strobe "
            f"'frame'), and that both ends use {self.baud:g} baud. "
            f"The host received {dec.frames} good frames and dropped {dec.errors} damaged ones so far."
        )

    def _write(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except (serial.SerialException, OSError) as exc:
            raise HilError(f"Writing to the serial port {self.port_name} failed: {exc}.") from None

    def _await(self, seq: int) -> Frame | None:
        """The response for ``seq``, or None after the timeout (or as soon as a damaged frame came)."""
        dec, st = self.decoder, self.stats
        errors = dec.errors
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                st.timeouts += 1
                return None
            frames = dec.feed(self._read())
            mine = [f for f in frames if f.seq == seq]
            st.stale_responses += len(frames) - len(mine[:1])  # late duplicates, or repeats of ours
            if mine:
                st.damaged_responses += dec.errors - errors
                return mine[0]
            if dec.errors != errors:  # our response was probably damaged: ask again now
                st.damaged_responses += dec.errors - errors
                return None

    def _read(self) -> bytes:
        """What has arrived, waiting at most one poll interval for the first byte."""
        p = self.port
        try:
            data = p.read(1)
            while data and (waiting := p.in_waiting):
                data += p.read(waiting)
        except (serial.SerialException, OSError) as exc:
            raise HilError(f"Reading from the serial port {self.port_name} failed: {exc}.") from None
        return data

    def link_report(self, run_wall_s: float | None = None) -> dict[str, Any]:
        """The link statistics as written to ``hil.json``."""
        j: dict[str, Any] = {"port": self.port_name, "baud": self.baud, "timeout_s": self.timeout}
        j["retries_allowed"] = self.retries
        j.update(self.stats.to_json())
        j["host_crc_errors"] = self.decoder.crc_errors
        j["host_truncated"] = self.decoder.truncated
        j["samples"] = self._sample
        if run_wall_s:
            j["samples_per_s"] = round(self._sample / run_wall_s, 1)
        return j
