"""The autopilot top on the Xilinx boards: its pins from a pin file's ``autopilot:`` group (the XUP board's
expansion header and the autopilot board's pin-out are not public here), an ISE project from ``build --top
autopilot``, and every board or pin file without the pins a clear error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli

EXAMPLE = Path("examples/rc_truck_autopilot.yaml")
AUTOPILOT = """autopilot:
  rc: [H1, H2, H3, H4]
  encoder_a: J1
  encoder_b: J2
  servo: K1
  esc: K2
"""
#: A ugv_autopilot pin file of docs/boards.md's format.
BOARD = "clock: {pin: C13}\nuart: {tx: A3, rx: B3}\nleds: {pins: [E1, E2, E3, E4]}\n"


def build(*args: str):
    return CliRunner().invoke(cli, ["build", *args])


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def one_line(output: str) -> str:
    return " ".join(output.split())


@pytest.mark.parametrize(
    "board,file",
    [("xup_v2p", AUTOPILOT), ("ugv_autopilot", BOARD + AUTOPILOT)],
)
def test_an_ise_project_of_the_autopilot_top_with_the_pin_files_pins(tmp_path, board, file):
    pins = write(tmp_path, "pins.yaml", file)
    out = tmp_path / "b"
    r = build(str(EXAMPLE), "--board", board, "--top", "autopilot", "--pins", pins, "--no-synth", "-o", str(out))
    assert r.exit_code == 0, r.output
    ucf = (out / board / "top.ucf").read_text()
    for name, ball in [("rc_0", "H1"), ("rc_3", "H4"), ("encoder_a_0", "J1"), ("servo_0", "K1"), ("esc_0", "K2")]:
        assert f'NET "{name}__io" LOC={ball};' in ucf
    assert 'NET "encoder_b_0__io" PULLUP=TRUE;' in ucf and 'NET "rc_0__io" IOSTANDARD=LVCMOS33;' in ucf
    assert "direction" not in ucf  # an ESC has no direction pin
    facts = json.loads((out / board / "board.json").read_text())
    assert facts["top"] == "autopilot" and facts["leds"]["0"] == "mode AUTO"
    readme = (out / board / "README.txt").read_text()
    assert "--top autopilot" in readme and "ugvhdl hil" not in readme and "sh build_top.sh" in readme


def test_an_h_bridge_needs_and_gets_its_direction_pin(tmp_path):
    text = EXAMPLE.read_text(encoding="utf-8")
    esc = text[text.index("    type: esc\n") : text.index("    # The plant's motor voltage")]
    design = write(tmp_path, "truck.yaml", text.replace(esc, "    type: h_bridge\n    frequency: 20 kHz\n"))
    without = write(tmp_path, "pins.yaml", AUTOPILOT)
    r = build(design, "--board", "xup_v2p", "--top", "autopilot", "--pins", without, "--no-synth", "-o", "x")
    assert r.exit_code == 2, r.output
    assert (
        "Error: Invalid value for --top: The throttle is an H-bridge, but the xup_v2p board's autopilot pins have no "
        "'direction' pin." in one_line(r.output)
    )
    with_dir = write(tmp_path, "dir.yaml", AUTOPILOT + "  direction: K3\n")
    out = tmp_path / "b"
    r = build(design, "--board", "xup_v2p", "--top", "autopilot", "--pins", with_dir, "--no-synth", "-o", str(out))
    assert r.exit_code == 0, r.output
    assert 'NET "direction_0__io" LOC=K3;' in (out / "xup_v2p" / "top.ucf").read_text()


def test_a_board_without_the_pins_is_a_clear_error(tmp_path):
    board_only = write(tmp_path, "board.yaml", BOARD)
    cases = [
        (
            ["--board", "xup_v2p"],
            "Error: Invalid value for --top: ugvhdl does not know the xup_v2p board's expansion-header pins; give the "
            "autopilot top's receiver, encoder, servo and throttle pins in a pin file (--pins, its 'autopilot:' group; "
            "docs/boards.md, 'Autopilot pins').",
        ),
        (
            ["--board", "ugv_autopilot", "--pins", board_only],
            "Error: Invalid value for --top: The pin file board.yaml has no 'autopilot:' group; the autopilot top "
            "takes its receiver, encoder, servo and throttle pins from there (docs/boards.md, 'Autopilot pins').",
        ),
    ]
    for args, message in cases:
        out = tmp_path / "b"
        r = build(str(EXAMPLE), *args, "--top", "autopilot", "--no-synth", "-o", str(out))
        assert r.exit_code == 2 and message in one_line(r.output), r.output
        assert not out.exists()


def test_every_mistake_of_an_autopilot_pin_file_at_once_with_its_place(tmp_path):
    pins = write(
        tmp_path,
        "pins.yaml",
        "autopilot:\n  rc: [H1, AJ15]\n  encoder_a: J1\n  encoder_b: J1\n  servo: 12\n  speed: K9\n",
    )
    out = tmp_path / "b"
    r = build(str(EXAMPLE), "--board", "xup_v2p", "--top", "autopilot", "--pins", pins, "--no-synth", "-o", str(out))
    assert r.exit_code == 1 and "Traceback" not in r.output, r.output
    assert [line for line in r.output.splitlines() if ": error: " in line] == [
        f"{pins}:2:3: error: autopilot.esc is missing.",
        f"{pins}:2:12: error: autopilot.rc[1] uses pin AJ15, already used by the board's clk100.",
        f"{pins}:4:14: error: autopilot.encoder_b uses pin J1, already used by autopilot.encoder_a.",
        f"{pins}:5:10: error: autopilot.servo '12' is not a BGA ball name such as 'C13' or 'AB7'.",
        f"{pins}:6:3: error: Unknown key 'speed' in autopilot; expected one of: rc, encoder_a, encoder_b, servo, "
        "esc, direction, iostandard.",
    ]
    assert not out.exists()


def test_a_pin_file_on_the_xup_board_is_for_the_autopilot_top(tmp_path):
    pins = write(tmp_path, "pins.yaml", AUTOPILOT)
    r = build(str(EXAMPLE), "--board", "xup_v2p", "--pins", pins, "--no-synth", "-o", str(tmp_path / "b"))
    assert r.exit_code == 2
    assert "Error: --pins on xup_v2p gives the autopilot top's pins; it needs --top autopilot." in one_line(r.output)


def test_hil_refuses_the_xup_boards_autopilot_pins(tmp_path):
    pins = write(tmp_path, "pins.yaml", AUTOPILOT)
    r = CliRunner().invoke(cli, ["hil", str(EXAMPLE), "--board", "xup_v2p", "--pins", pins, "--simulate"])
    assert r.exit_code == 2
    assert (
        "Error: --pins on xup_v2p gives the autopilot top's pins; hil flies the link top, which has none."
        in one_line(r.output)
    )


def _units():
    """The example's arithmetic units of the autopilot, each as the top builds it."""
    from ugvhdl.rtl.autopilot import CountScaler, PulseMapper
    from ugvhdl.spec import load_design
    from ugvhdl.vehicle.model import count_scale, pulse_map

    d = load_design(str(EXAMPLE))
    v = d.vehicle
    scale = count_scale("velocity", v.encoder, d.sample_period, d.inputs["velocity"].format)
    yield "scale_velocity", CountScaler(scale, v.encoder.counter_bits, v.encoder.quadrature)
    for role, name in (("steering", "steering"), ("throttle", "motor_voltage")):
        fmt = d.outputs[name].format
        yield f"{role}_map", PulseMapper(pulse_map(getattr(v, role), fmt), fmt.width)


@pytest.mark.slow(minutes=1)
def test_the_count_scaler_and_pulse_mappers_meet_100_mhz_on_the_xc3s1400an_by_the_estimate():
    """Each alone, out of context: 56.3, 67.1 and 66.7 MHz when the saturation came after the product's negation
    and offset, and the operand's magnitude after its clamp (the top's worst paths, 16.3 and 14.1 ns)."""
    from amaranth.back import verilog

    from ugvhdl.back.synth import synthesize
    from ugvhdl.back.timing import analyze

    for name, unit in _units():
        net = synthesize(verilog.convert(unit, name="top"), "top", "xc3sa")
        report = analyze(net, "xc3sa", "-4", 10.0, 1)
        assert report.failing_endpoints == 0, (name, report.fmax_mhz, report.paths[0].start, report.paths[0].end)
