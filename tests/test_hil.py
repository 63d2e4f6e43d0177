"""Hardware in the loop without a board: the host runner against the board top's Verilog (Verilator) behind a
pseudo-terminal or a loopback socket, optionally through a proxy that damages, drops and duplicates frames.

Every run is compared with the bit-true ``fixed`` backend on the raw inputs, raw outputs and the waypoint
column: they must be identical, faults or not (no sample applied twice, none skipped).
"""

from __future__ import annotations

import json
import os
import random
import select
import socket
import threading
import tty

import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.hil import BoardServer, HilBackend, HilError, SimulatedBoard
from ugvhdl.ir import build_graph
from ugvhdl.link import ESC, FLAG, FrameCodec
from ugvhdl.rtl.board import response_fields, sensor_fields
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design

DESIGN = "designs/rc_truck.yaml"


@pytest.fixture(scope="module")
def graph():
    return build_graph(load_design(DESIGN), "star")


@pytest.fixture(scope="module")
def fixed_star(graph):
    return run_mission(graph, "fixed")


def columns(run):
    names = [c for c in run.rows[0] if c.startswith(("in_", "out_"))] + ["waypoint"]
    assert len(names) == 7
    return [tuple(r[c] for c in names) for r in run.rows]


def assert_same_as_fixed(run, fixed_star):
    got, want = columns(run), columns(fixed_star)
    assert len(got) == run.samples and run.samples <= len(want)
    assert got == want[: len(got)]


@pytest.fixture
def board(graph):
    b = SimulatedBoard(graph)
    yield b
    b.close()


class FaultProxy:
    """A loopback TCP proxy between host and board that, per frame and seeded, drops it, flips one bit of
    it, or sends it twice. Frames are found by their FLAG and unstuffed length, as a receiver does."""

    def __init__(self, target: str, graph, *, seed: int, drop: float, flip: float, dup: float) -> None:
        self.target = target.removeprefix("socket://").rsplit(":", 1)
        self.lengths = {
            "up": FrameCodec(sensor_fields(graph)).body_len,
            "down": FrameCodec(response_fields(graph)).body_len,
        }
        self.rates = (drop, flip, dup)
        self.rngs = {"up": random.Random(seed), "down": random.Random(seed + 1)}
        self.counts = {"dropped": 0, "flipped": 0, "doubled": 0}
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self.listener.getsockname()[1]}"
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []
        self.sockets: list[socket.socket] = []

    def __enter__(self) -> FaultProxy:
        t = threading.Thread(target=self._accept, daemon=True)
        t.start()
        self.threads.append(t)
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)
        for s in [*self.sockets, self.listener]:
            s.close()

    def _accept(self) -> None:
        host, _ = self.listener.accept()
        board = socket.create_connection((self.target[0], int(self.target[1])))
        self.sockets += [host, board]
        for s in (host, board):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for src, dst, way in ((host, board, "up"), (board, host, "down")):
            t = threading.Thread(target=self._pump, args=(src, dst, way), daemon=True)
            t.start()
            self.threads.append(t)

    def _pump(self, src: socket.socket, dst: socket.socket, way: str) -> None:
        n_body, rng = self.lengths[way], self.rngs[way]
        frame: bytearray | None = None
        count, esc = 0, False
        while not self.stop.is_set():
            if not select.select([src], [], [], 0.05)[0]:
                continue
            data = src.recv(4096)
            if not data:
                return
            out = bytearray()
            for byte in data:
                if byte == FLAG:
                    frame, count, esc = bytearray([byte]), 0, False
                    continue
                if frame is None:
                    out.append(byte)
                    continue
                frame.append(byte)
                if byte == ESC and not esc:
                    esc = True
                    continue
                esc = False
                count += 1
                if count == n_body:
                    out += self._fate(bytes(frame), rng)
                    frame = None
            if out:
                dst.sendall(out)

    def _fate(self, frame: bytes, rng: random.Random) -> bytes:
        drop, flip, dup = self.rates
        r = rng.random()
        if r < drop:
            self.counts["dropped"] += 1
            return b""
        if r < drop + flip:
            self.counts["flipped"] += 1
            b = bytearray(frame)
            i = rng.randrange(1, len(b))
            b[i] ^= 1 << rng.randrange(8)
            return bytes(b)
        if r < drop + flip + dup:
            self.counts["doubled"] += 1
            return frame + frame
        return frame


def test_hil_over_a_pty_matches_fixed(graph, board, fixed_star):
    with BoardServer(board, "pty") as server, HilBackend(graph, port=server.port, timeout=1.0) as hil:
        run = run_mission(graph, hil, time_limit=4.0)
    assert run.samples == 40 and run.backend == "hil"
    assert_same_as_fixed(run, fixed_star)
    assert hil.stats.resends == 0 and hil.stats.frames_sent == 40 and hil.stats.board_link_errors == 0
    assert run.cycles == 40 * graph.cycles_to_done


def test_hil_through_a_faulty_link_matches_fixed(graph, board, fixed_star):
    with (
        BoardServer(board, "socket") as server,
        FaultProxy(server.port, graph, seed=3, drop=0.08, flip=0.08, dup=0.08) as proxy,
        HilBackend(graph, port=proxy.url, timeout=0.1) as hil,
    ):
        run = run_mission(graph, hil, time_limit=8.0)
    assert run.samples == 80
    assert_same_as_fixed(run, fixed_star)
    s = hil.stats
    assert min(proxy.counts.values()) > 0, proxy.counts
    assert s.resends > 0 and s.timeouts > 0 and s.damaged_responses + hil.stats.board_link_errors > 0
    assert s.stale_responses > 0  # doubled responses and answers to doubled frames came back and were ignored
    assert s.max_tries >= 2


def test_a_dead_link_stops_with_a_clear_error(graph):
    master, slave = os.openpty()  # a port with nobody at the far end
    tty.setraw(master)
    try:
        hil = HilBackend(graph, port=os.ttyname(slave), timeout=0.02, retries=2)
        with hil, pytest.raises(HilError) as info:
            run_mission(graph, hil, time_limit=1.0)
        assert hil.stats.frames_sent == 3
    finally:
        os.close(master)
        os.close(slave)
    msg = str(info.value)
    assert "No answer from the board" in msg and "after 3 tries" in msg and "115200 baud" in msg
    # the host sent the same frame three times: the same sequence number, never a second sample
    assert "sample 0 (sequence number 0)" in msg


def test_cli_hil_dead_port_and_bad_port(tmp_path):
    master, slave = os.openpty()
    tty.setraw(master)
    try:
        args = ["hil", DESIGN, "--port", os.ttyname(slave), "--timeout", "0.02", "--retries", "1"]
        res = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "h")])
    finally:
        os.close(master)
        os.close(slave)
    assert res.exit_code == 1 and "Error: No answer from the board" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "h").exists()
    res = CliRunner().invoke(cli, ["hil", DESIGN, "--port", str(tmp_path / "no-such-tty")])
    assert res.exit_code == 1 and "Cannot open the serial port" in res.output
    res = CliRunner().invoke(cli, ["hil", DESIGN])
    assert res.exit_code == 2 and "--port" in res.output


def test_cli_hil_simulated_writes_the_simulate_outputs(tmp_path):
    out = tmp_path / "h"
    res = CliRunner().invoke(cli, ["hil", DESIGN, "--simulate", "--time-limit", "2", "--no-plots", "--out", str(out)])
    assert res.exit_code == 3, res.output  # the time limit ends the mission early
    assert {p.name for p in out.iterdir()} == {".ugvhdl-output.json", "trace.csv", "summary.json", "hil.json"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"] == "hil" and summary["samples"] == 20
    link = json.loads((out / "hil.json").read_text())
    assert link["frames_sent"] == 20 and link["samples"] == 20


@pytest.mark.slow
def test_hil_whole_star_mission_matches_fixed(graph, board, fixed_star):
    with BoardServer(board, "socket") as server, HilBackend(graph, port=server.port, timeout=1.0) as hil:
        run = run_mission(graph, hil)
    s = run.summary()
    assert s["completed"] and s["waypoints_reached"] == s["waypoints_total"] == 6
    assert run.samples == fixed_star.samples
    assert_same_as_fixed(run, fixed_star)
    # the bit-true model beside the board counts the same saturations as the fixed backend and agrees
    assert s["overflow_events"] == fixed_star.summary()["overflow_events"] == {"heading_ctl.out": 20}
    assert s["bit_true_check"] == {"samples": run.samples, "agree": True, "first_divergence": None}


@pytest.mark.slow
def test_hil_whole_star_mission_through_a_faulty_link(graph, board, fixed_star):
    with (
        BoardServer(board, "socket") as server,
        FaultProxy(server.port, graph, seed=11, drop=0.01, flip=0.01, dup=0.01) as proxy,
        HilBackend(graph, port=proxy.url, timeout=0.1) as hil,
    ):
        run = run_mission(graph, hil)
    assert run.summary()["completed"] and run.samples == fixed_star.samples
    assert_same_as_fixed(run, fixed_star)
    assert min(proxy.counts.values()) > 0 and hil.stats.resends > 0
