"""The board top (controller + UART link): frame layout, single-step behaviour, retries, restart, errors, LEDs,
the timer strobe, and the ISE project of a board build (pins, period constraint, part and family per board).

The board top runs as Verilog in Verilator (:class:`ugvhdl.hil.SimulatedBoard`, 8 cycles per bit), driven
frame by frame without a port; one test runs the same frame through Amaranth's simulator and checks that both
send the same bytes.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from amaranth.sim import Simulator
from click.testing import CliRunner

from ugvhdl.back.board_build import board_build, check_board
from ugvhdl.cli import cli
from ugvhdl.errors import DesignErrors
from ugvhdl.hil import SimulatedBoard
from ugvhdl.ir import build_graph
from ugvhdl.link import FLAG, FrameCodec
from ugvhdl.rtl.board import FLAG_RESTART, BoardCore, response_fields, sensor_fields
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design

DESIGN = "designs/rc_truck.yaml"
N_SAMPLES = 25
PIN_FILE = """\
clock: {pin: C13, frequency: 100e6}
uart: {tx: A3, rx: B3}
leds: {pins: [E1, E2, E3]}
"""


@pytest.fixture(scope="module")
def graph():
    return build_graph(load_design(DESIGN), "star")


@pytest.fixture(scope="module")
def reference(graph):
    """The first samples of the star mission on the bit-true model: the raw inputs and what must come back."""
    run = run_mission(graph, "fixed", time_limit=N_SAMPLES * graph.design.sample_period)
    assert run.samples == N_SAMPLES
    return run.rows


@pytest.fixture(scope="module")
def codecs(graph):
    return FrameCodec(sensor_fields(graph)), FrameCodec(response_fields(graph))


@pytest.fixture
def board(graph):
    b = SimulatedBoard(graph)
    yield b
    b.close()


def inputs_of(row, flags=0):
    return {"x": row["in_x"], "y": row["in_y"], "heading": row["in_heading"], "velocity": row["in_velocity"]} | {
        "flags": flags
    }


def expected(row, next_row):
    """Response values for a trace row: its raw outputs and the planner state after the sample."""
    return {
        "steering": row["out_steering"],
        "motor_voltage": row["out_motor_voltage"],
        "waypoint": next_row["waypoint"],
        "arrived": 0,
    }


def ask(board, codecs, seq, values):
    sensor, response = codecs
    frames = response.decoder().feed(board.exchange(sensor.encode(seq, values)))
    return frames


def test_frame_layout(graph, codecs):
    sensor, response = codecs
    assert [(f.name, f.width, f.signed) for f in sensor.fields] == [
        ("x", 12, True),
        ("y", 12, True),
        ("heading", 32, True),
        ("velocity", 32, True),
        ("flags", 8, False),
    ]
    assert [(f.name, f.width, f.signed) for f in response.fields] == [
        ("steering", 32, True),
        ("motor_voltage", 32, True),
        ("waypoint", 3, False),
        ("arrived", 1, False),
        ("link_errors", 16, False),
    ]
    assert (sensor.body_len, response.body_len) == (1 + 13 + 2, 1 + 12 + 2)


def test_single_step_matches_the_bit_true_model(board, codecs, reference):
    for k, row in enumerate(reference[:-1]):
        frames = ask(board, codecs, k, inputs_of(row, FLAG_RESTART if k == 0 else 0))
        assert len(frames) == 1 and frames[0].seq == k
        got = frames[0].values
        assert {n: got[n] for n in ("steering", "motor_voltage", "waypoint", "arrived")} == expected(
            row, reference[k + 1]
        ), f"sample {k}"
        assert got["link_errors"] == 0


def test_a_repeated_sequence_number_gets_the_held_response_and_is_not_computed_again(board, codecs, reference):
    first = ask(board, codecs, 0, inputs_of(reference[0], FLAG_RESTART))
    second = ask(board, codecs, 1, inputs_of(reference[1]))
    # the host's retry of sample 1 (its response was lost); different values would show a recomputation
    odd = inputs_of(reference[1]) | {"velocity": reference[1]["in_velocity"] + 12345, "x": -5}
    again = ask(board, codecs, 1, odd)
    assert again == second != first
    third = ask(board, codecs, 2, inputs_of(reference[2]))  # the integrator advanced once, not twice
    assert third[0].values["motor_voltage"] == reference[2]["out_motor_voltage"]
    assert third[0].values["steering"] == reference[2]["out_steering"]


def test_restart_flag_resets_the_controller(board, codecs, reference):
    firsts = [
        ask(board, codecs, k, inputs_of(r, FLAG_RESTART if k == 0 else 0))[0] for k, r in enumerate(reference[:6])
    ]
    # a new run: any sequence number, even the one just used, with the restart flag
    again = [
        ask(board, codecs, (5 + k) % 256, inputs_of(r, FLAG_RESTART if k == 0 else 0))[0]
        for k, r in enumerate(reference[:6])
    ]
    assert [f.values for f in again] == [f.values for f in firsts]


def test_damaged_frames_are_dropped_counted_and_shown(board, codecs, reference, graph):
    sensor, _ = codecs
    ask(board, codecs, 0, inputs_of(reference[0], FLAG_RESTART))
    wire = bytearray(sensor.encode(1, inputs_of(reference[1])))
    wire[5] ^= 0x04
    assert wire[5] not in (FLAG, 0x7D)
    assert board.exchange(bytes(wire)) == b""  # no response to a bad CRC
    assert board.exchange(sensor.encode(1, inputs_of(reference[1]))[:7]) == b""  # cut short ...
    frames = ask(board, codecs, 1, inputs_of(reference[1]))  # ... by this frame's FLAG
    assert frames[0].values["link_errors"] == 2
    assert frames[0].values["steering"] == reference[1]["out_steering"]
    assert board.leds >> 7 == 1  # the top LED: link error
    board.model.set("clear_errors", 1)
    board.model.tick(2)
    board.model.set("clear_errors", 0)
    assert board.leds >> 7 == 0
    assert ask(board, codecs, 2, inputs_of(reference[2]))[0].values["link_errors"] == 0


def test_leds_show_the_waypoint_index(board, codecs, graph):
    m = graph.mission
    at_first = {"x": int(m.x[0] * 16), "y": int(m.y[0] * 16), "heading": 0, "velocity": 0}
    frames = ask(board, codecs, 0, at_first | {"flags": FLAG_RESTART})
    assert frames[0].values["waypoint"] == 1
    assert board.leds & 0x7F == 1


def test_timer_strobe_sends_telemetry_every_sample_period(graph, codecs, reference):
    sensor, response = codecs
    period = 3000
    b = SimulatedBoard(graph, strobe="timer", sample_period_cycles=period)
    try:
        dec = response.decoder()
        frames = dec.feed(b.run(3 * period + 100))
        assert len(frames) == 3 and {f.seq for f in frames} == {0}  # no sensor frame yet: seq 0, zero inputs
        b.write(sensor.encode(9, inputs_of(reference[0], FLAG_RESTART)))
        frames = [f for f in dec.feed(b.run(4 * period)) if f.seq == 9]
        assert len(frames) >= 3 and dec.errors == 0
        # after the restart, one sample per period on the held inputs of frame 9: the first from the reset
        # state, as the bit-true model's first sample; the P heading controller gives the same steering
        first = frames[0].values
        assert (first["steering"], first["motor_voltage"]) == (
            reference[0]["out_steering"],
            reference[0]["out_motor_voltage"],
        )
        assert {f.values["steering"] for f in frames} == {first["steering"]}
    finally:
        b.close()


def test_amaranth_simulation_sends_the_same_bytes(graph, codecs, reference, board):
    sensor, _ = codecs
    wire = sensor.encode(0, inputs_of(reference[0], FLAG_RESTART))
    divisor = 8
    core = BoardCore(graph, clk_hz=graph.design.clock_hz, baud=graph.design.clock_hz / divisor, n_leds=8)
    out: list[int] = []

    async def bench(ctx):
        ctx.set(core.rx, 1)
        await ctx.tick().repeat(4)
        for byte in wire:
            for bit in [0, *((byte >> i) & 1 for i in range(8)), 1]:
                ctx.set(core.rx, bit)
                await ctx.tick().repeat(divisor)
        for _ in range(3000):  # read the response from tx, sampling mid-bit
            await ctx.tick()
            if not ctx.get(core.tx):
                await ctx.tick().repeat(divisor // 2 + divisor)
                byte = 0
                for i in range(8):
                    byte |= ctx.get(core.tx) << i
                    await ctx.tick().repeat(divisor)
                out.append(byte)
            elif out and ctx.get(core.idle):
                return

    sim = Simulator(core)
    sim.add_clock(1 / graph.design.clock_hz)
    sim.add_testbench(bench)
    sim.run()
    assert bytes(out) == board.exchange(wire) != b""


# ------------------------------------------------------------------------------------------- board builds

BUILDS = {
    # board: clock net, clock pin, period ns, uart (tx, rx), LED pins, part, Amaranth family, divisor, sample cycles
    "xup_v2p": (
        "clk100",
        "AJ15",
        10.0,
        ("AE7", "AJ8"),
        ["AC4", "AC3", "AA6", "AA5"],
        "xc2vp30ff896-7",
        "virtex2p",
        868,
    ),
    "s3an_starter": (
        "clk50",
        "E12",
        20.0,
        ("F15", "E16"),
        ["R20", "T19", "U20", "U19", "V19", "V20", "Y22", "W21"],
        "xc3s700anfgg484-4",
        "spartan3a",
        434,
    ),
    "ugv_autopilot": ("clk100", "C13", 10.0, ("A3", "B3"), ["E1", "E2", "E3"], "xc3s1400anfgg676-4", "spartan3a", 868),
}
TARGET_OF = {"xup_v2p": "xc2vp30-7", "s3an_starter": "xc3s700an-4", "ugv_autopilot": "xc3s1400an-4"}


@pytest.fixture
def pin_file(tmp_path: Path) -> Path:
    p = tmp_path / "pins.yaml"
    p.write_text(PIN_FILE)
    return p


@pytest.mark.parametrize("name", sorted(BUILDS))
def test_board_project_files_pins_period_and_family(name, graph, tmp_path, pin_file):
    clk, clk_pin, period, (tx, rx), leds, part, family, divisor = BUILDS[name]
    pins = pin_file if name == "ugv_autopilot" else None
    out = tmp_path / name
    summary = board_build(graph, out, name, pins=pins, synth=False)
    files = {p.name for p in out.iterdir()}
    assert {"top.v", "top.ucf", "top.prj", "top.xst", "build_top.sh", "build_top.bat", "board.json"} <= files
    ucf = (out / "top.ucf").read_text()
    assert f'NET "{clk}_0__io" LOC={clk_pin};' in ucf
    assert f'NET "uart_0__tx__io" LOC={tx};' in ucf
    assert f'NET "uart_0__rx__io" LOC={rx};' in ucf
    for i, pin in enumerate(leds):
        assert f'NET "led_{i}__io" LOC={pin};' in ucf
    m = re.search(rf'TIMESPEC "TS{clk}_0__io"=PERIOD "PRD{clk}_0__io" ([0-9.]+) ns HIGH 50%;', ucf)
    assert m and float(m.group(1)) == pytest.approx(period)
    assert f"-p {part}" in (out / "top.xst").read_text()
    assert "verilog work top.v" in (out / "top.prj").read_text()
    script = (out / "build_top.sh").read_text()
    assert script.index('"$PAR"') < script.index('"$TRCE"') < script.index('"$BITGEN"')
    facts = json.loads((out / "board.json").read_text())
    assert facts["family"] == family and facts["part"] == part and facts["target"] == TARGET_OF[name]
    assert facts["uart_divisor"] == divisor and facts["baud"] == 115200
    assert facts["sample_period_cycles"] == round(0.1 * 1e3 / period * 1e6)
    assert str(len(leds) - 1) in facts["leds"] and "link error" in facts["leds"][str(len(leds) - 1)]
    assert bool(facts["notes"]) == (name == "s3an_starter")  # 50 MHz on the kit, 100 MHz in the design
    assert summary["target"] == TARGET_OF[name]
    for f in ("top.v", "README.txt", "board.json", "build_top.sh"):
        assert str(Path.cwd()) not in (out / f).read_text() and str(tmp_path) not in (out / f).read_text()


def test_board_project_is_deterministic(graph, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    board_build(graph, a, "s3an_starter", synth=False)
    board_build(graph, b, "s3an_starter", synth=False)
    assert {p.name: p.read_bytes() for p in a.iterdir()} == {p.name: p.read_bytes() for p in b.iterdir()}


def test_board_options_are_checked(graph, pin_file):
    from boards import BoardError

    assert check_board(graph, "ugv_autopilot", pins=pin_file) == "xc3s1400an-4"
    with pytest.raises(BoardError, match="pin file"):
        check_board(graph, "ugv_autopilot")
    with pytest.raises(BoardError, match="only for ugv_autopilot, and for the autopilot top's pins on xup_v2p"):
        check_board(graph, "s3an_starter", pins=pin_file)
    with pytest.raises(
        DesignErrors, match="Unknown key 'clock' in the pin file; expected one of: iostandard, autopilot"
    ):
        check_board(graph, "xup_v2p", pins=pin_file)  # the XUP board reads only the autopilot top's pins from one
    with pytest.raises(BoardError, match="Unknown board"):
        check_board(graph, "basys3")
    with pytest.raises(ValueError, match="% off"):
        check_board(graph, "s3an_starter", baud=7_000_000)  # 50 MHz / 7 = 7.14 MBd
    assert check_board(graph, "s3an_starter", baud=1_000_000) == "xc3s700an-4"


def test_cli_build_with_board_says_which_clock(tmp_path):
    out = tmp_path / "b"
    res = CliRunner().invoke(cli, ["build", DESIGN, "--board", "s3an_starter", "--no-synth", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "note: The core runs at the board's 50 MHz oscillator; the design says 100 MHz" in res.output
    assert "note: The controller is built for Spartan-3A/3AN at 50 MHz" in res.output
    assert "divisor 434" in res.output
    assert (out / "s3an_starter" / "top.ucf").is_file() and (out / "rc_truck.v").is_file()


@pytest.mark.parametrize(
    ("args", "code", "text"),
    [
        (["--board", "basys3"], 1, "error: Unknown board 'basys3'"),
        (["--board", "ugv_autopilot"], 1, "no public pin-out"),
        (["--pins", "x.yaml"], 2, "--pins needs --board"),
        (["--board", "xup_v2p", "--baud", "7e6"], 2, "% off"),
    ],
)
def test_cli_build_board_mistakes(args, code, text, tmp_path, monkeypatch):
    monkeypatch.delenv("UGVHDL_AUTOPILOT_PINS", raising=False)
    out = tmp_path / "b"
    res = CliRunner().invoke(cli, ["build", DESIGN, "--no-synth", "--out", str(out), *args])
    assert res.exit_code == code, res.output
    assert text in res.output and "Traceback" not in res.output
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["xup_v2p", "s3an_starter"])
def test_cli_build_board_with_reports(name, tmp_path):
    out = tmp_path / "b"
    target = TARGET_OF[name]
    res = CliRunner().invoke(
        cli, ["build", DESIGN, "--board", name, "--target", target, "--out", str(out), "--no-explore"]
    )
    assert res.exit_code == 0, res.output
    assert (out / target / "report.json").is_file()  # the core's report for the board's device
    rep = json.loads((out / name / "report.json").read_text())
    assert rep["target"]["name"] == target and rep["target"]["board"] == name
    assert rep["resources"]["device"] == target.split("-")[0]
    assert rep["resources"]["family"] == {"xup_v2p": "xc2vp", "s3an_starter": "xc3sa"}[name]
    assert rep["resources"]["mults"] >= 1 and rep["resources"]["ffs"] > 0
    assert rep["clock_mhz"] == {"xup_v2p": 100, "s3an_starter": 50}[name]
    assert rep["timing"]["paths"] and all(
        {"start", "end", "delay_ns", "block", "line"} <= set(p) for p in rep["timing"]["paths"]
    )
    assert f"board top on {target}" in res.output
    # The estimate's multicycle paths, as ISE's FROM:TO specs on the held registers' groups.
    ucf = (out / name / "top.ucf").read_text()
    assert re.search(r'^INST "board/controller/[\w/$]+" TNM = "UGV_C\d+";$', ucf, re.M)
    assert re.search(r'^TIMESPEC "TS_UGV_\d+_\d+" = FROM "UGV_C\d+" TO "UGV_C\d+" TS\w+ \* \d+;$', ucf, re.M)
