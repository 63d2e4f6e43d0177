"""The autopilot core in Amaranth's simulator, at its pins: receiver pulses, the companion's UART frames and the
PWM outputs, with periods scaled down (2 cycles a tick, a 60-tick frame) so a whole scenario takes seconds.

One run: MANUAL passes the receiver through; a sensor frame, the wheel encoder (the speed input) and the switch
to AUTO make the servo follow the controller (its outputs the bit-true model's, sample by sample); a human takes
over, carries the truck elsewhere (the next sensor frame says where) and hands back, after which the outputs are
the re-entered model's (:func:`ugvhdl.vehicle.model.reenter`); a silent receiver gives HOLD within
``lost_after`` plus one PWM period.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from amaranth.sim import Simulator

from ugvhdl.ir import build_graph
from ugvhdl.link.frame import FrameCodec
from ugvhdl.rtl.autopilot import AutopilotCore
from ugvhdl.rtl.autopilot.top import TELEMETRY_VERSION, AutopilotTop
from ugvhdl.sim.backends import FixedBackend
from ugvhdl.spec import load_design
from ugvhdl.vehicle import AUTO, HOLD, MANUAL, pulse_map, pulse_ticks
from ugvhdl.vehicle.model import CAUSE_NONE, CAUSE_RC_LOST, count_scale, counts_raw, encoder_phases, reenter

EXAMPLE = "examples/rc_truck_autopilot.yaml"
DESIGN = load_design(EXAMPLE)
DIVISOR = 4
CLK = 115_200.0 * DIVISOR
TICK = 2  # cycles
PERIOD = 60  # ticks of a servo, ESC and receiver frame
SAMPLE = 400  # cycles of a sample period


def _vehicle():
    v = DESIGN.vehicle
    out = {"period": PERIOD, "low": 20, "centre": 30, "high": 40}
    rx = replace(v.receiver, pulse_min=15, pulse_max=45, manual_below=26, auto_above=34, lost_after=150)
    return replace(v, steering=replace(v.steering, **out), throttle=replace(v.throttle, **out), receiver=rx)


def _rc(cycles, width, start, stop):
    """A receiver channel: a pulse of ``width`` ticks every frame from cycle ``start`` to ``stop``."""
    pin = np.zeros(cycles, dtype=np.uint8)
    for t in range(start, stop - width * TICK, PERIOD * TICK):
        pin[t : t + width * TICK] = 1
    return pin


def _uart(line, start, data):
    """8N1 bytes onto the line from cycle ``start``."""
    t = start
    for byte in data:
        for bit in [0, *((byte >> i) & 1 for i in range(8)), 1]:
            line[t : t + DIVISOR] = bit
            t += DIVISOR
    return t


def _pulses(pin):
    """(start cycle, high cycles) of every pulse on a recorded pin."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], pin, [0]])))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _uart_bytes(tx):
    out, t = [], 1
    while t < len(tx) - 10 * DIVISOR:
        if tx[t - 1] and not tx[t]:
            mid = t + DIVISOR // 2
            out.append(sum(int(tx[mid + DIVISOR * (i + 1)]) << i for i in range(8)))
            t = mid + 9 * DIVISOR
        else:
            t += 1
    return bytes(out)


@pytest.fixture(scope="module")
def run():
    graph = build_graph(DESIGN, None, clock_hz=CLK)
    vehicle = _vehicle()
    core = AutopilotCore(graph, clk_hz=CLK, vehicle=vehicle, cycles_per_tick=TICK, sample_period_cycles=SAMPLE)
    cycles, auto_at, take_at, back_at, off_at = 13_000, 1500, 5200, 6800, 10_400
    rc = np.zeros((4, cycles), dtype=np.uint8)
    rc[0] = _rc(cycles, 25, 10, off_at)  # steering
    rc[1] = _rc(cycles, 35, 30, off_at)  # throttle
    rc[2] = (  # the mode switch: MANUAL, AUTO, a human takes over (MANUAL) and hands back (AUTO)
        _rc(cycles, 20, 50, auto_at)
        | _rc(cycles, 40, auto_at + 50, take_at)
        | _rc(cycles, 20, take_at + 50, back_at)
        | _rc(cycles, 40, back_at + 50, off_at)
    )
    sensor = FrameCodec(core.rx_fields)
    backend = FixedBackend(core.graph)  # the re-entrant graph the core runs
    real = {"x": 3.0, "y": -2.0, "heading": 0.4, "velocity": 1.5}  # the frame's velocity is not used:
    moved = {"x": -20.0, "y": 15.0, "heading": -0.6, "velocity": 1.5}  # where the human leaves the truck
    raw_in = backend.gateway_in_one({k: np.array([v]) for k, v in real.items()})
    raw_moved = backend.gateway_in_one({k: np.array([v]) for k, v in moved.items()})
    fmt = DESIGN.inputs["velocity"].format
    real["velocity"] = counts_raw(50, count_scale("velocity", vehicle.encoder, DESIGN.sample_period, fmt)) / 2**fmt.frac
    moved["velocity"] = real["velocity"]
    assert core.encoder_inputs == ["velocity"] and real["velocity"] != 1.5
    line = np.ones(cycles, dtype=np.uint8)
    frame_end = _uart(line, 200, sensor.encode(7, {**raw_in, "flags": 0}))
    assert frame_end < auto_at
    assert _uart(line, take_at + 100, sensor.encode(8, {**raw_moved, "flags": 0})) < back_at  # not stale after
    servo, esc, tx = (np.zeros(cycles, dtype=np.uint8) for _ in range(3))
    wheel = [encoder_phases(k // 8, True) for k in range(cycles)]  # a count every 8 cycles: 50 a sample

    async def bench(ctx):
        for k in range(cycles):
            ctx.set(core.enc_a, wheel[k][0])
            ctx.set(core.enc_b, wheel[k][1])
            ctx.set(core.rc, int(rc[0, k] | rc[1, k] << 1 | rc[2, k] << 2))
            ctx.set(core.rx, int(line[k]))
            servo[k], esc[k], tx[k] = ctx.get(core.servo), ctx.get(core.esc), ctx.get(core.tx)
            await ctx.tick()

    sim = Simulator(core)
    sim.add_clock(1 / CLK)
    sim.add_testbench(bench)
    sim.run()
    frames = FrameCodec(core.tx_fields).decoder().feed(_uart_bytes(tx))
    return {
        "graph": graph,
        "vehicle": vehicle,
        "backend": backend,
        "raw_in": {k: np.array([v]) for k, v in raw_in.items()},
        "real": real,
        "moved": moved,
        "servo": _pulses(servo),
        "esc": _pulses(esc),
        "frames": frames,
        "auto_at": auto_at,
        "take_at": take_at,
        "rc": rc,
        "back_at": back_at,
        "off_at": off_at,
    }


def test_manual_passes_the_receiver_through(run):
    before_auto = [w for t, w in run["servo"] if 3 * PERIOD * TICK < t < run["auto_at"]]
    assert before_auto and set(before_auto) == {25 * TICK}
    assert {w for t, w in run["esc"] if 3 * PERIOD * TICK < t < run["auto_at"]} == {35 * TICK}
    manual = [f for f in run["frames"] if f.values["mode"] == MANUAL]
    assert manual and all(f.values["version"] == TELEMETRY_VERSION and f.values["cause"] == CAUSE_NONE for f in manual)


def _spells(run):
    """The telemetry frames of the two AUTO spells (each frame sent after a sample: ``samples`` says which one),
    and the samples of the first: the ones before the human took over."""
    frames = run["frames"]
    held = [k for k, f in enumerate(frames) if f.values["mode"] == MANUAL and f.values["samples"]]
    assert len({frames[k].values["samples"] for k in held}) == 1  # no sample computed while the human drives
    n1 = frames[held[0]].values["samples"]
    # by position: the hand-back's first frame may leave before its first sample (still ``samples`` n1)
    first = [f for f in frames[: held[0]] if f.values["mode"] == AUTO and f.values["samples"]]
    second = [f for f in frames[held[-1] :] if f.values["mode"] == AUTO and f.values["samples"] > n1]
    return first, second, n1


def _model_runs(run, n1, n2, re_enter=True):
    """The bit-true model's outputs of each sample: ``n1`` at the first frame's position, then (re-entered, or
    not for comparison) ``n2`` at the position the human left the truck at."""
    backend = FixedBackend(run["backend"].graph)
    out = []
    for k in range(n1 + n2):
        if k == n1 and re_enter:
            backend.states = reenter(backend.graph, backend.states)
        res = backend.compute({n: np.array([x]) for n, x in run["real" if k < n1 else "moved"].items()})
        out.append((int(res.outputs_raw["steering"][0]), int(res.outputs_raw["motor_voltage"][0])))
    return out


def _telemetry(frames):
    return [(f.values["samples"], (f.values["steering"], f.values["motor_voltage"])) for f in frames]


def test_auto_drives_the_servo_and_esc_from_the_controller_as_the_bit_true_model(run):
    # a frame carries the values of when it leaves: the first AUTO frame may leave before the first sample
    first, second, n1 = _spells(run)
    assert len(first) >= 3 and second and len({f.values["motor_voltage"] for f in first}) >= 3  # the PI integrates
    v, graph = run["vehicle"], run["graph"]
    model = _model_runs(run, n1, 0)
    for f in first:  # the same sensor frame every sample: the model steps from its state as the core does
        assert f.values["frame_seq"] == 7 and f.values["encoder_count"] == 50
    # telemetry at this baud rate skips samples; each frame says which sample it is
    got = _telemetry(first)
    assert got == [(s, model[s - 1]) for s, _ in got]
    for spell, end in ((first, run["take_at"]), (second, run["off_at"])):  # the servo at the end of each spell
        fmt = graph.design.outputs["steering"].format
        steer = pulse_ticks(spell[-1].values["steering"], pulse_map(v.steering, fmt))
        assert [w for t, w in run["servo"] if end - 3 * PERIOD * TICK < t < end][-1] == steer * TICK
        assert steer != 30 and steer != 25  # neither the centre nor the receiver's


def test_a_human_takes_over_moves_the_truck_and_hands_back_to_the_re_entered_model(run):
    take, back = run["take_at"], run["back_at"]
    assert {w for t, w in run["servo"] if take + 3 * PERIOD * TICK < t < back} == {25 * TICK}
    _, second, n1 = _spells(run)
    assert len(second) >= 3 and all(f.values["frame_seq"] == 8 for f in second)
    n2 = max(f.values["samples"] for f in second) - n1
    model = _model_runs(run, n1, n2)
    got = _telemetry(second)
    assert got == [(s, model[s - 1]) for s, _ in got]  # sample by sample, from the re-entry on
    continued = _model_runs(run, n1, n2, re_enter=False)  # the state held through MANUAL, not re-entered
    assert got != [(s, continued[s - 1]) for s, _ in got]


def test_a_silent_receiver_holds_within_lost_after_and_one_pwm_period(run):
    v, off = run["vehicle"], run["off_at"]
    silent = min(max(t + w for t, w in _pulses(ch)) for ch in run["rc"][:3])  # the first channel to fall silent
    centred = [t for t, w in run["servo"] if t > off and w == v.steering.centre * TICK]
    neutral = [t for t, w in run["esc"] if t > off and w == v.throttle.centre * TICK]
    bound = (v.receiver.lost_after + PERIOD) * TICK + 8  # + the synchronisers and the width's latch
    assert centred and centred[0] - silent <= bound and neutral[0] - silent <= bound
    assert centred[0] - silent > v.receiver.lost_after * TICK  # not before the receiver counts as lost
    held = [f for f in run["frames"] if f.values["mode"] == HOLD]
    assert held and held[-1].values["cause"] == CAUSE_RC_LOST


@pytest.mark.parametrize(
    "board,clk,pins",
    [
        ("icebreaker", 12e6, ["4", "2", "47", "45", "3", "48", "43", "38"]),  # PMOD1A 1-4, 7, 8; PMOD1B 1, 2
        ("ulx3s", 25e6, ["B11", "A10", "A9", "B9", "A7", "C8", "C11", "A11"]),  # GP0-GP5; GN0, GN1
    ],
)
def test_the_top_takes_its_pins_from_the_board_table(board, clk, pins):
    from amaranth.hdl import Fragment

    from boards import get_board

    graph = build_graph(DESIGN, None, clock_hz=clk)
    platform = get_board(board)()
    top = AutopilotTop.for_platform(graph, board, platform)
    core = top.core
    assert (core.cycles_per_tick, core.n_rc, core.n_leds) == (round(clk * 1e-6), 4, 4)
    Fragment.get(top, platform)  # requests every pin of the table

    def package_pin(name):  # 'pmod_0:7' -> the chip's pin
        conn, pin = name.split(":")
        kind, number = conn.rsplit("_", 1)
        return platform.connectors[kind, int(number)].mapping[pin]

    got = {(r.name, r.number): package_pin(r.ios[0].names[0]) for r in platform.resources.values() if r.name in NAMES}
    names = [("rc", i) for i in range(4)] + [("encoder_a", 0), ("encoder_b", 0), ("servo", 0), ("esc", 0)]
    assert got == dict(zip(names, pins, strict=True))


NAMES = ("rc", "encoder_a", "encoder_b", "servo", "esc")


def test_a_design_without_vehicle_or_with_a_channel_the_board_lacks_is_refused():
    plain = build_graph(load_design("designs/rc_truck.yaml"), None, clock_hz=12e6)
    with pytest.raises(ValueError, match="The design 'rc_truck' has no 'vehicle:' section"):
        AutopilotCore(plain, clk_hz=12e6)
    graph = build_graph(DESIGN, None, clock_hz=12e6)
    six = replace(DESIGN.vehicle, receiver=replace(DESIGN.vehicle.receiver, mode=6))
    with pytest.raises(
        ValueError, match=r"The board has 4 receiver inputs, but 'vehicle.receiver.mode' is channel 6\."
    ):
        AutopilotCore(graph, clk_hz=12e6, vehicle=six)
    fast = replace(DESIGN.vehicle, encoder=replace(DESIGN.vehicle.encoder, counts_per_rev=60_000))
    with pytest.raises(
        ValueError, match=r"one every 3\.14 cycles of the 1\.2e\+07 Hz clock; the decoder needs at least 4\."
    ):
        AutopilotCore(graph, clk_hz=12e6, vehicle=fast)


def _build(*args):
    from click.testing import CliRunner

    from ugvhdl.cli import cli

    return CliRunner().invoke(cli, ["build", *args])


def test_build_top_autopilot_writes_the_icebreaker_project_with_its_pins(tmp_path):
    import json

    out = tmp_path / "b"
    r = _build(str(EXAMPLE), "--board", "icebreaker", "--top", "autopilot", "--no-synth", "-o", str(out))
    assert r.exit_code == 0, r.output
    board = json.loads((out / "icebreaker" / "board.json").read_text())
    assert board["top"] == "autopilot" and board["strobe"] == "timer" and board["uart_divisor"] == 104
    assert [f["name"] for f in board["response_frame"]["fields"]][-7:] == [
        "version",
        "mode",
        "cause",
        "frame_seq",
        "samples",
        "encoder_count",
        "mission_checksum",
    ]
    assert board["leds"]["0"] == "mode AUTO" and board["leds"]["1"] == "mode HOLD (failsafe)"
    pcf = (out / "icebreaker" / "top.pcf").read_text()
    for pin in ("4", "2", "47", "45", "3", "48", "43", "38"):
        assert f" {pin}\n" in pcf
    readme = (out / "icebreaker" / "README.txt").read_text()
    assert "--top autopilot" in readme and "ugvhdl hil" not in readme


@pytest.mark.parametrize(
    "args,message",
    [
        (
            ["--top", "autopilot"],
            "Error: --top autopilot is a board top; it needs --board icebreaker or ulx3s (or xup_v2p, ugv_autopilot "
            "with --pins).",
        ),
        (
            ["--board", "s3an_starter", "--top", "autopilot"],
            "Error: Invalid value for --top: The s3an_starter board has no autopilot pin table; the autopilot top is "
            "built for icebreaker, ulx3s, and for xup_v2p and ugv_autopilot with their pins in a pin file.",
        ),
    ],
)
def test_build_top_autopilot_usage_errors(tmp_path, args, message):
    r = _build(str(EXAMPLE), *args, "--no-synth", "-o", str(tmp_path / "b"))
    assert r.exit_code == 2 and message in " ".join(r.output.split()), r.output
    assert not (tmp_path / "b").exists()


def test_build_top_autopilot_needs_a_vehicle(tmp_path):
    r = _build(
        "designs/rc_truck.yaml", "--board", "icebreaker", "--top", "autopilot", "--no-synth", "-o", str(tmp_path / "b")
    )
    assert r.exit_code == 2
    assert (
        "Error: Invalid value for --top: The design 'rc_truck' has no 'vehicle:' section; the autopilot top needs its "
        "servo, throttle and receiver (docs/design-format.md, Vehicle)." in " ".join(r.output.split())
    )
    assert not (tmp_path / "b").exists()
