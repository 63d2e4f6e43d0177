"""A simulated board for the HIL loop: the board top's Verilog in Verilator, behind a pseudo-terminal or a socket.

The host runner talks to it exactly as to a real board (pyserial on a device path or a ``socket://`` URL);
only the far end differs. The model is clocked through its UART pins: every byte from the host is shifted
into ``rx`` bit by bit at the model's own bit time (``divisor`` cycles, small so that simulating a frame
costs a few thousand cycles, not a hundred thousand), and ``tx`` is decoded like a UART receiver would
(start edge, then mid-bit samples). Clock cycles run in C++ (``tick``/``run_until``); Python only acts
on bit boundaries. When the board is idle and the host is silent, nothing is simulated (the controller
only acts on a frame, so idle cycles change nothing; the timer strobe is the exception and is clocked
all the time).
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import threading
import tty
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path

from amaranth.back import verilog

from ..ir import Graph
from ..rtl.board import BoardCore
from ..sim.verilator import Port, VerilatorModel, compile_model

__all__ = ["SIM_DIVISOR", "BoardServer", "SimulatedBoard", "board_verilog", "serve_simulated"]

#: UART bit time of the simulated board in clock cycles (the minimum the receiver allows is 4).
SIM_DIVISOR = 8
_TOP = "ugv_board"
_N_LEDS = 8
_SETTLE = 16  # cycles after the last stop bit before an idle board is believed idle (rx sync, CRC, start)


def board_verilog(graph: Graph, *, clk_hz: float, baud: float, strobe: str = "frame", **kw) -> str:
    """Verilog of :class:`~ugvhdl.rtl.board.BoardCore` with plain ports (``rx``, ``tx``, ``led``, ``idle``)."""
    core = BoardCore(graph, clk_hz=clk_hz, baud=baud, strobe=strobe, n_leds=_N_LEDS, **kw)
    return verilog.convert(core, name=_TOP, emit_src=False)


class SimulatedBoard:
    """The board top as a Verilated model, fed and read through its serial pins.

    ``write(data)`` queues bytes for ``rx``; ``run(max_cycles)`` clocks the model until it waits for the host
    (or for at most ``max_cycles``) and returns the bytes it sent on ``tx``. ``leds`` and ``cycles`` show
    its state. The clock is the graph's (the design's ``clock_hz``, or the core clock of a board build) and the
    bit time ``divisor`` cycles.
    """

    def __init__(
        self,
        graph: Graph,
        *,
        divisor: int = SIM_DIVISOR,
        strobe: str = "frame",
        sample_period_cycles: int | None = None,
        cache_dir: Path | None = None,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        clk_hz = graph.clock_hz
        self.divisor = divisor
        self.strobe = strobe
        kw = {} if sample_period_cycles is None else {"sample_period_cycles": sample_period_cycles}
        text = board_verilog(graph, clk_hz=clk_hz, baud=clk_hz / divisor, strobe=strobe, **kw)
        ports = [
            Port("rx", 1, "in"),
            Port("clear_errors", 1, "in"),
            Port("tx", 1, "out"),
            Port("idle", 1, "out"),
            Port("led", _N_LEDS, "out"),
        ]
        self.model: VerilatorModel = compile_model(text, _TOP, ports, cache_dir=cache_dir, progress=progress)
        m = self.model
        m.set("rx", 1)
        m.set("clear_errors", 0)
        m.reset(2)
        self.now = 0  # cycles since reset
        self._rx: deque[list[int]] = deque()  # [level, bit times] runs still to put on the line
        self._rx_next = 0  # cycle at which the next level goes on the line
        self._rx_quiet_at = 0  # cycle from which the line has been idle long enough
        self._tx_at: int | None = None  # next tx sample time, or None while hunting for a start bit
        self._tx_bit = 0
        self._tx_byte = 0
        self._out = bytearray()
        #: Bytes whose stop bit read 0 (never expected from the board; counted, not raised).
        self.tx_framing_errors = 0

    @property
    def cycles(self) -> int:
        return self.now

    @property
    def leds(self) -> int:
        return self.model.get("led")

    def write(self, data: bytes) -> None:
        """Queue bytes for the board's ``rx`` pin (8N1, back to back)."""
        if not self._rx:
            self._rx_next = max(self._rx_next, self.now)
        runs = self._rx
        for byte in data:
            for level in (0, *((byte >> i) & 1 for i in range(8)), 1):  # start, data LSB first, stop
                if runs and runs[-1][0] == level:
                    runs[-1][1] += 1
                else:
                    runs.append([level, 1])

    def waiting(self) -> bool:
        """True if the board waits for the host: nothing queued, nothing computing or being sent."""
        return (
            self.strobe == "frame"
            and not self._rx
            and self.now >= self._rx_quiet_at
            and self._tx_at is None
            and bool(self.model.get("idle"))
        )

    def run(self, max_cycles: int) -> bytes:
        """Clock until the board waits for the host or ``max_cycles`` have run; the bytes it sent."""
        m, d = self.model, self.divisor
        end = self.now + max_cycles
        while self.now < end and not self.waiting():
            if self._rx and self.now >= self._rx_next:
                level, bits = self._rx.popleft()
                m.set("rx", level)
                self._rx_next = self.now + bits * d
                if not self._rx:
                    self._rx_quiet_at = self._rx_next + _SETTLE
            horizon = min(end, self._rx_next if self._rx else max(self._rx_quiet_at, self.now + d))
            if self._tx_at is None:
                budget = max(horizon - self.now, 1)
                try:
                    self.now += m.run_until("tx", 0, budget)
                except TimeoutError:
                    self.now += budget
                    continue
                self._tx_at, self._tx_bit, self._tx_byte = self.now + d // 2, -1, 0
                continue
            t = min(horizon, self._tx_at)
            if t > self.now:
                m.tick(t - self.now)
                self.now = t
            if self.now == self._tx_at:
                self._sample_tx(m.get("tx"))
        out = bytes(self._out)
        self._out.clear()
        return out

    def _sample_tx(self, level: int) -> None:
        if self._tx_bit < 0 and level:  # not a start bit after all
            self._tx_at = None
            return
        if self._tx_bit == 8:
            if level:
                self._out.append(self._tx_byte)
            else:
                self.tx_framing_errors += 1
            self._tx_at = None
            return
        if self._tx_bit >= 0:
            self._tx_byte |= level << self._tx_bit
        self._tx_bit += 1
        self._tx_at += self.divisor

    def exchange(self, data: bytes, max_cycles: int = 1_000_000) -> bytes:
        """Send ``data``, clock until the board waits again, return its answer (for tests without a port)."""
        self.write(data)
        return self.run(max_cycles)

    def close(self) -> None:
        self.model.close()


class BoardServer:
    """Serves a :class:`SimulatedBoard` on a pseudo-terminal or a loopback TCP socket, in a thread.

    ``port`` is what the host opens: the pty's device path, or ``socket://127.0.0.1:PORT``. Use it as a
    context manager (or ``start()``/``stop()``). A socket server takes one connection at a time; a new
    connection continues with the same board, as a reconnected cable would.
    """

    _CHUNK = 20_000  # cycles simulated between two looks at the host side

    def __init__(self, board: SimulatedBoard, kind: str = "pty") -> None:
        if kind not in ("pty", "socket"):
            raise ValueError(f"A board server is 'pty' or 'socket', not {kind!r}.")
        self.board = board
        self.kind = kind
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._fds: list[int] = []
        self._listener: socket.socket | None = None
        self.error: BaseException | None = None
        if kind == "pty":
            master, slave = os.openpty()
            tty.setraw(master)
            tty.setraw(slave)
            self._master, self._slave = master, slave
            self._fds = [master, slave]
            self.port = os.ttyname(slave)
        else:
            self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind(("127.0.0.1", 0))
            self._listener.listen(1)
            self.port = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"

    def start(self) -> BoardServer:
        self._thread = threading.Thread(target=self._serve, name="ugvhdl-simboard", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._listener is not None:
            self._listener.close()
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds = []

    def __enter__(self) -> BoardServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------------------------------------

    def _serve(self) -> None:
        try:
            if self.kind == "pty":
                self._pump(lambda n: os.read(self._master, n), lambda b: _write_all_fd(self._master, b), self._master)
            else:
                while not self._stop.is_set():
                    conn = self._accept()
                    if conn is None:
                        continue
                    with conn:
                        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                        self._pump(conn.recv, conn.sendall, conn.fileno())
        except BaseException as exc:  # reported to whoever waits for the board
            self.error = exc

    def _accept(self) -> socket.socket | None:
        assert self._listener is not None
        ready, _, _ = select.select([self._listener], [], [], 0.05)
        if not ready:
            return None
        conn, _ = self._listener.accept()
        return conn

    def _pump(self, read: Callable[[int], bytes], write: Callable[[bytes], object], fd: int) -> None:
        board = self.board
        while not self._stop.is_set():
            timeout = 0.05 if board.waiting() else 0.0
            ready, _, _ = select.select([fd], [], [], timeout)
            if ready:
                try:
                    data = read(4096)
                except OSError:  # pty: the host side closed (EIO); keep serving the next open
                    data = None
                if data == b"" and self.kind == "socket":
                    return  # the host disconnected
                if data:
                    board.write(data)
            if not board.waiting():
                out = board.run(self._CHUNK)
                if out:
                    write(out)


def _write_all_fd(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


@contextlib.contextmanager
def serve_simulated(graph: Graph, kind: str = "pty", **board_kw) -> Iterator[BoardServer]:
    """A simulated board of ``graph`` served on a pty or socket for the duration of the block."""
    board = SimulatedBoard(graph, **board_kw)
    server = BoardServer(board, kind)
    try:
        with server:
            yield server
    finally:
        board.close()
