"""Missions at run time (issue 24, item 3): the planner's RAM, the mission frames and ``ugvhdl mission``.

The frames: the host's codec against the RTL endpoint in Amaranth's simulator. The RAM: written in the core,
read by the planner, every sample equal to the bit-true model of the written mission. The commands: against
the simulated board of ``hil --simulate`` (Verilator behind a pty), end to end; the refusal in AUTO at the
autopilot core.
"""

from __future__ import annotations

import os
import time
import tty
from dataclasses import replace

import numpy as np
import pytest
import serial
from amaranth.sim import Simulator
from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.hil import BoardServer, HilBackend, SimulatedBoard
from ugvhdl.ir import build_graph
from ugvhdl.link.frame import FrameCodec
from ugvhdl.link.mission import CHUNK, MISSION_VERSION, OPS, STATUS, MissionLink
from ugvhdl.rtl.board import sensor_fields
from ugvhdl.rtl.controller import ControllerTop
from ugvhdl.rtl.link import LinkEndpoint
from ugvhdl.sim import run_mission
from ugvhdl.sim.backends import FixedBackend
from ugvhdl.spec import MissionSpec, load_design

EXAMPLE = "examples/rc_truck_autopilot.yaml"
DESIGN = load_design(EXAMPLE)
DIVISOR = 4


def _with_mission(x, y, name="uploaded"):
    """The example's graph flying another mission: the bit-true model of what an upload puts in the RAM."""
    spec = MissionSpec(name, list(x), list(y), DESIGN.missions["star"].loc)
    return build_graph(replace(DESIGN, missions={name: spec}), name)


@pytest.fixture(scope="module")
def graph():
    return build_graph(DESIGN, "star")


@pytest.fixture(scope="module")
def link(graph):
    return MissionLink.of(graph)


def _uart(data: bytes) -> list[int]:
    """The 8N1 line levels of ``data``, a level per cycle at DIVISOR cycles a bit."""
    out = []
    for byte in data:
        for bit in [0, *((byte >> i) & 1 for i in range(8)), 1]:
            out += [bit] * DIVISOR
    return out


def _uart_bytes(tx: list[int]) -> bytes:
    out, t = [], 1
    while t < len(tx) - 10 * DIVISOR:
        if tx[t - 1] and not tx[t]:
            mid = t + DIVISOR // 2
            out.append(sum(int(tx[mid + DIVISOR * (i + 1)]) << i for i in range(8)))
            t = mid + 9 * DIVISOR
        else:
            t += 1
    return bytes(out)


def test_the_design_key_max_waypoints_sizes_the_index_and_is_bounded(graph, tmp_path):
    assert DESIGN.max_waypoints == 64 and graph.blocks[graph.planner].index_fmt.width == 6  # 6 waypoints, 64 slots
    plain = build_graph(load_design("designs/rc_truck.yaml"), "star")
    assert plain.blocks[plain.planner].index_fmt.width == 3  # a design without vehicle: keeps its ROM's index
    assert all("ram" not in o.attrs for o in plain.blocks[plain.planner].datapath.ops)
    text = open(EXAMPLE).read().replace("clock_hz: 100_000_000", "max_waypoints: 300\nclock_hz: 100_000_000", 1)
    bad = tmp_path / "d.yaml"
    bad.write_text(text)
    r = CliRunner().invoke(cli, ["check", str(bad)])
    assert r.exit_code == 1
    line = text.splitlines().index("max_waypoints: 300") + 1
    assert f"{bad}:{line}:16: error: 'max_waypoints' must be from 1 to 256, not 300." in r.output
    small = text.replace("max_waypoints: 300", "max_waypoints: 8")
    bad.write_text(small)
    r = CliRunner().invoke(cli, ["check", str(bad)])
    assert r.exit_code == 1
    mline = small.splitlines().index("  double_loop:") + 1
    assert (
        f"{bad}:{mline}:3: error: mission 'double_loop' has 17 waypoints, more than the planner's RAM holds "
        "(max_waypoints: 8)." in r.output
    )


def test_host_frames_against_the_rtl_endpoint(graph, link):
    """A sensor frame, a mission frame, a corrupted mission frame and another one, back to back: the endpoint
    takes each kind into its own fields, drops the corrupted one as an error, and its mission reply decodes on
    the host."""
    sensor = FrameCodec(sensor_fields(graph))
    ep = LinkEndpoint(
        sensor.fields, [("a", 8)], clk_hz=115_200.0 * DIVISOR, baud=115_200, mission=(link.request, link.reply)
    )
    raw_in = {f.name: (k * 37) % 100 for k, f in enumerate(sensor.fields)}
    wps = [(-5, 7), (120, -300), (2047, -2048), (0, 1)][:CHUNK]
    req = link._values("CHUNK", 4, wps)
    bad = bytearray(link.request.encode(9, req))
    bad[8] ^= 0x01
    wire = sensor.encode(3, raw_in) + link.request.encode(8, req) + bytes(bad) + link.request.encode(10, req)
    line = _uart(wire) + [1] * 100
    reply = {**{f.name: 0 for f in link.reply_fields()}, "version": 1, "op": 2, "status": 5, "arg": 9, "count": 3}
    reply.update({"checksum": 0xBEEF, "x0": -1, f"y{CHUNK - 1}": 2047})
    seen, tx = [], []

    async def bench(ctx):
        for k, level in enumerate(line + [1] * 2000):
            ctx.set(ep.rx, level)
            if ctx.get(ep.frame_valid):
                seen.append(("sensor", ctx.get(ep.rx_seq), {n: ctx.get(ep.rx_data[n]) for n in raw_in}))
            if ctx.get(ep.mission_valid):
                values = {f.name: ctx.get(ep.mission_rx[f.name]) for f in link.request_fields()}
                seen.append(("mission", ctx.get(ep.mission_seq), values))
            if k == len(line):
                for n, v in reply.items():
                    ctx.set(ep.mission_tx[n], v)
                ctx.set(ep.mission_send, 1)
            taken = ctx.get(ep.mission_taken)  # the request is taken at this cycle's edge
            tx.append(ctx.get(ep.tx))
            await ctx.tick()
            if taken:
                ctx.set(ep.mission_send, 0)
        seen.append(("errors", ctx.get(ep.error_count), {}))

    sim = Simulator(ep)
    sim.add_clock(1 / (115_200.0 * DIVISOR))
    sim.add_testbench(bench)
    sim.run()
    assert seen == [("sensor", 3, raw_in), ("mission", 8, req), ("mission", 10, req), ("errors", 1, {})]
    got = link.reply.decoder().feed(_uart_bytes(tx))
    assert [(f.seq, f.values) for f in got] == [(10, reply)]
    # and the host's decoders skip the other kind's frames without counting errors
    dec = FrameCodec(sensor.fields).decoder()
    assert dec.feed(link.request.encode(1, req) + sensor.encode(2, raw_in))[0].seq == 2 and dec.errors == 0
    mdec = link.request.decoder()
    assert [f.seq for f in mdec.feed(sensor.encode(0x7E, raw_in) + link.request.encode(0x7D, req))] == [0x7D]
    assert mdec.errors == 0 and mdec.skipped > 0  # a stuffed SEQ after the FLAG is not a kind byte


def _words(link, raws):
    """The RAM's words of a mission: x, y, the segment start (the previous waypoint) and the last flag."""
    w, mask = link.width, (1 << link.width) - 1
    prev = link.start
    out = []
    for k, (x, y) in enumerate(raws):
        word = (x & mask) | (y & mask) << w | (prev[0] & mask) << 2 * w | (prev[1] & mask) << 3 * w
        out.append(word | int(k == len(raws) - 1) << 4 * w)
        prev = (x, y)
    return out


def test_the_planner_ram_written_in_the_core_is_read_by_the_planner(graph, link):
    """A core reads the compiled mission from bank 0; another gets a mission written into bank 1 and reads that
    bank: every sample's outputs and waypoint equal the bit-true model of the mission it reads."""
    new = _with_mission([1.0, 30.0, -20.0], [2.0, 25.0, 10.0])
    raws = list(zip(new.blocks[new.planner].wx, new.blocks[new.planner].wy, strict=True))
    inputs = {"x": np.array([1.2]), "y": np.array([1.9]), "heading": np.array([0.3]), "velocity": np.array([2.0])}

    def fly(write: bool, n: int) -> list[tuple[int, ...]]:
        core = ControllerTop(graph)
        ram, got = core.mission_ram, []

        async def bench(ctx):
            if write:
                ctx.set(ram.bank, 1)
                for k, word in enumerate(_words(link, raws)):
                    ctx.set(ram.addr, 2**ram.index_bits + k)
                    ctx.set(ram.data, word)
                    ctx.set(ram.we, 1)
                    await ctx.tick()
                ctx.set(ram.we, 0)
            raw = FixedBackend(graph).gateway_in_one(inputs)
            for _ in range(n):
                for name, sig in core.inputs.items():
                    ctx.set(sig.as_value(), int(raw[name]))
                ctx.set(core.start, 1)
                await ctx.tick()
                ctx.set(core.start, 0)
                while not ctx.get(core.done):
                    await ctx.tick()
                got.append((*(ctx.get(s.as_value()) for s in core.outputs.values()), ctx.get(core.waypoint)))

        sim = Simulator(core)
        sim.add_clock(1e-8)
        sim.add_testbench(bench)
        sim.run()
        return got

    def model(g, n):
        b, out = FixedBackend(g), []
        for _ in range(n):
            r = b.compute(inputs)
            out.append((*(int(v[0]) for v in r.outputs_raw.values()), int(r.state[f"{g.planner}.index"][0])))
        return out

    assert fly(False, 2) == model(graph, 2)
    want = model(new, 3)
    assert fly(True, 3) == want and [s[-1] for s in want] == [1, 1, 1]  # its waypoint 0 is reached at once
    assert want != model(graph, 3)


# --- the commands against the simulated board ---------------------------------------------------------------


@pytest.fixture(scope="module")
def server(graph):
    board = SimulatedBoard(graph)
    srv = BoardServer(board, "pty")
    with srv:
        yield srv
    board.close()


def _cli(*args):
    return CliRunner().invoke(cli, ["mission", *args])


def _ask(port_name, link, values, seq, wire=None):
    """One request on the port, and the reply frames that came within half a second."""
    with serial.serial_for_url(port_name, baudrate=115200, timeout=0.05) as p:
        p.write(wire if wire is not None else link.request.encode(seq, values))
        dec, frames, end = link.reply.decoder(), [], time.monotonic() + 0.5
        while time.monotonic() < end and not frames:
            frames += dec.feed(p.read(256))
        return frames


def test_upload_download_and_fly_on_the_simulated_board(server, link, tmp_path):
    mfile = tmp_path / "loop.yaml"
    mfile.write_text("x: [0, 12.5, 20, 5, -3.25]\ny: [8, 12, 0, -6.5, 1]\n")
    r = _cli("upload", EXAMPLE, "--port", server.port, "--mission", str(mfile))
    new = _with_mission([0, 12.5, 20, 5, -3.25], [8, 12, 0, -6.5, 1], "loop")
    raws = list(zip(new.blocks[new.planner].wx, new.blocks[new.planner].wy, strict=True))
    assert r.exit_code == 0, r.output
    assert r.output == f"uploaded mission 'loop' (5 waypoints) to {server.port}: checksum 0x{link.checksum(raws):04x}\n"
    out = tmp_path / "back.yaml"
    r = _cli("download", EXAMPLE, "--port", server.port, "-o", str(out))
    assert r.exit_code == 0, r.output
    assert out.read_text() == (
        f"# read from {server.port}: 5 waypoints, checksum 0x{link.checksum(raws):04x}\n"
        "x: [0, 12.5, 20, 5, -3.25]\ny: [8, 12, 0, -6.5, 1]\n"
    )
    # fly it: every sample of the board equals the bit-true model of the uploaded mission
    with HilBackend(new, port=server.port, timeout=1.0) as backend:
        run = run_mission(new, backend, time_limit=8.0)
    s = run.summary()
    assert s["bit_true_check"]["agree"] and s["samples"] == 80 and s["waypoints_reached"] >= 1


def test_a_corrupted_upload_is_rejected_and_the_old_mission_kept(server, link):
    before = _cli("download", EXAMPLE, "--port", server.port)
    assert before.exit_code == 0, before.output
    wps = [(16, 16), (32, 32), (48, 48), (64, 64), (80, 80)]
    (begin,) = _ask(server.port, link, link._values("BEGIN", 5), 40)
    assert begin.values["status"] == 0 and begin.values["version"] == MISSION_VERSION
    bad = bytearray(link.request.encode(41, link._values("CHUNK", 0, wps[:CHUNK])))
    bad[6] ^= 0x40
    assert _ask(server.port, link, None, 41, wire=bytes(bad)) == []  # the link drops it: no reply
    (end,) = _ask(server.port, link, link._values("END", link.checksum(wps)), 42)
    assert end.values["status"] == STATUS["ORDER"] or end.values["status"] == STATUS["INCOMPLETE"]
    after = _cli("download", EXAMPLE, "--port", server.port)
    assert after.output == before.output
    (skip,) = _ask(server.port, link, link._values("CHUNK", 4, wps[4:]), 43)  # out of order (due: 0): refused
    assert skip.values["status"] == STATUS["ORDER"] and skip.values["op"] == OPS["CHUNK"]


def test_the_host_checks_a_mission_before_anything_is_sent(tmp_path):
    mfile = tmp_path / "far.yaml"
    mfile.write_text("x: [0, 200]\ny: [0, 1]\n")
    r = _cli("upload", EXAMPLE, "--port", "/dev/null-no-such-port", "--mission", str(mfile))
    assert r.exit_code == 1
    assert r.output == (
        f"{mfile}:1:8: error: waypoint 1 of mission 'far' has x = 200, which does not fit the planner's format "
        "s12.4 (-128 to 127.938).\n1 error found.\n"
    )
    many = tmp_path / "many.yaml"
    many.write_text(f"x: [{', '.join(['1'] * 65)}]\ny: [{', '.join(['2'] * 65)}]\n")
    r = _cli("upload", EXAMPLE, "--port", "/dev/null-no-such-port", "--mission", str(many))
    assert r.exit_code == 1
    assert r.output == (
        f"{many}:1:1: error: mission 'many' has 65 waypoints, more than the board's planner holds "
        f"(max_waypoints: 64 in {EXAMPLE}).\n1 error found.\n"
    )
    r = _cli("upload", "designs/rc_truck.yaml", "--port", "/dev/null-no-such-port", "--mission", "star")
    assert r.exit_code == 1
    assert r.output == (
        "designs/rc_truck.yaml:3:1: error: the design 'rc_truck' loads no missions at run time: that takes a "
        "'mission_planner' block and a 'vehicle:' section (the autopilot's designs).\n1 error found.\n"
    )


def test_a_board_that_does_not_answer_is_a_clear_error():
    master, slave = os.openpty()
    tty.setraw(master)
    name = os.ttyname(slave)
    try:
        r = _cli("download", EXAMPLE, "--port", name, "--timeout", "0.1", "--retries", "1")
    finally:
        os.close(master)
        os.close(slave)
    assert r.exit_code == 5
    assert r.output == (
        f"error: No answer from the board on {name} to the mission frame READ after 2 tries of 0.1 s each. "
        "Check that the board is connected and powered, that it is programmed with this design's build (its "
        "max_waypoints and planner format), and the baud rate.\n"
    )


def test_the_autopilot_refuses_an_upload_in_auto_and_takes_it_in_manual(link):
    """The autopilot core (the example's I/O at a fast tick): a BEGIN in MANUAL is accepted, one in AUTO refused
    with the reason code AUTO; the reply waits for no telemetry frame."""
    from ugvhdl.rtl.autopilot import AutopilotCore

    clk, tick, period = 115_200.0 * DIVISOR, 2, 60
    v = DESIGN.vehicle
    out = {"period": period, "low": 20, "centre": 30, "high": 40}
    rx = replace(v.receiver, pulse_min=15, pulse_max=45, manual_below=26, auto_above=34, lost_after=150)
    v = replace(v, steering=replace(v.steering, **out), throttle=replace(v.throttle, **out), receiver=rx)
    g = build_graph(DESIGN, None, clock_hz=clk)
    core = AutopilotCore(g, clk_hz=clk, vehicle=v, cycles_per_tick=tick, sample_period_cycles=400)
    cycles, auto_at, manual_begin, auto_begin = 9000, 3500, 1200, 5200
    rc = np.zeros((3, cycles), dtype=np.uint8)
    for ch, width in ((0, 30), (1, 30)):
        for t in range(10, cycles - 80, period * tick):
            rc[ch, t : t + width * tick] = 1
    for t in range(50, cycles - 80, period * tick):
        rc[2, t : t + (20 if t < auto_at else 40) * tick] = 1
    line = [1] * cycles
    sensor = FrameCodec(core.rx_fields)
    raw = FixedBackend(core.graph).gateway_in_one(
        {"x": np.array([0.0]), "y": np.array([0.0]), "heading": np.array([0.0]), "velocity": np.array([0.0])}
    )
    for start, data in (
        (100, sensor.encode(1, {**raw, "flags": 0})),
        (manual_begin, link.request.encode(20, link._values("BEGIN", 3))),
        (auto_begin - 1200, sensor.encode(2, {**raw, "flags": 0})),  # not stale in AUTO
        (auto_begin, link.request.encode(21, link._values("BEGIN", 3))),
    ):
        bits = _uart(data)
        line[start : start + len(bits)] = bits
    tx, modes = [], {}

    async def bench(ctx):
        for k in range(cycles):
            ctx.set(core.rc, int(rc[0, k] | rc[1, k] << 1 | rc[2, k] << 2))
            ctx.set(core.rx, line[k])
            tx.append(ctx.get(core.tx))
            if k in (manual_begin, auto_begin):
                modes[k] = ctx.get(core.led) & 1  # LED 0: mode AUTO
            await ctx.tick()

    sim = Simulator(core)
    sim.add_clock(1 / clk)
    sim.add_testbench(bench)
    sim.run()
    replies = link.reply.decoder().feed(_uart_bytes(tx))
    assert modes == {manual_begin: 0, auto_begin: 1}
    assert [(f.seq, f.values["op"], f.values["status"]) for f in replies] == [
        (20, OPS["BEGIN"], 0),
        (21, OPS["BEGIN"], STATUS["AUTO"]),
    ]
