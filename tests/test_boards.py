"""Board platforms: registry, Amaranth's family/toolchain choice, the ISE build plan, pin files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from amaranth.build.run import BuildPlan
from amaranth.hdl import Elaboratable, Module, Signal
from amaranth.lib import io
from amaranth.vendor import XilinxPlatform

import boards
from boards import BOARDS, BoardError, get_board
from boards.ugv_autopilot import PIN_FILE_ENV
from ugvhdl.errors import DesignError, DesignErrors

PIN_FILE = """\
package: fgg676
speed: 4
iostandard: LVCMOS33
clock: {pin: c13, frequency: 100e6}
uart: {tx: A3, rx: B3, iostandard: LVTTL}
reset: {pin: D7, active_low: true}
leds: {pins: [E1, E2, E3]}
buttons: {pins: [F1], active_low: true}
"""

# (clock port, pin, period ns), uart (tx, rx), LED pins in order, device string for xst -p
EXPECTED = {
    "xup_v2p": (("clk100", "AJ15", 10.0), ("AE7", "AJ8"), ["AC4", "AC3", "AA6", "AA5"], "xc2vp30ff896-7"),
    "s3an_starter": (
        ("clk50", "E12", 20.0),
        ("F15", "E16"),
        ["R20", "T19", "U20", "U19", "V19", "V20", "Y22", "W21"],
        "xc3s700anfgg484-4",
    ),
    "ugv_autopilot": (("clk100", "C13", 10.0), ("A3", "B3"), ["E1", "E2", "E3"], "xc3s1400anfgg676-4"),
}


@pytest.fixture
def pin_file(tmp_path: Path) -> Path:
    p = tmp_path / "autopilot_pins.yaml"
    p.write_text(PIN_FILE)
    return p


def make(name: str, pin_file: Path):
    cls = get_board(name)
    return cls(pin_file) if cls.needs_pin_file else cls()


class Blinker(Elaboratable):
    """LED 0 blinks; the UART echoes rx on tx, so both pins appear in the constraints."""

    def elaborate(self, platform):
        m = Module()
        uart = platform.request("uart", 0, dir="-")
        m.submodules.led = led = io.Buffer("o", platform.request("led", 0, dir="-"))
        m.submodules.tx = tx = io.Buffer("o", uart.tx)
        m.submodules.rx = rx = io.Buffer("i", uart.rx)
        counter = Signal(24)
        m.d.sync += counter.eq(counter + 1)
        m.d.comb += [led.o.eq(counter[-1]), tx.o.eq(rx.i)]
        return m


def test_registry_names_and_unknown_board():
    assert set(BOARDS) == {"xup_v2p", "s3an_starter", "ugv_autopilot", "icebreaker", "ulx3s"}
    assert get_board("xup_v2p") is boards.XupV2PPlatform
    with pytest.raises(BoardError) as info:
        get_board("basys3")
    msg = str(info.value)
    assert "basys3" in msg and all(name in msg for name in BOARDS)
    assert isinstance(info.value, DesignError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("name", "amaranth_family", "family"),
    [
        ("xup_v2p", "virtex2p", "virtex2p"),
        ("s3an_starter", "spartan3", "spartan3a"),
        ("ugv_autopilot", "spartan3", "spartan3a"),
    ],
)
def test_family_and_toolchain(name, amaranth_family, family, pin_file):
    cls = get_board(name)
    raw = type(
        "Raw",
        (XilinxPlatform,),
        {"device": cls.device, "package": cls.package, "speed": cls.speed, "resources": [], "connectors": []},
    )()
    assert raw.family == amaranth_family  # Amaranth's own derivation (xc3s…an → spartan3)
    assert raw.toolchain == "ISE"
    plat = make(name, pin_file)
    assert plat.family == family
    assert plat.toolchain == "ISE"
    assert "trce" in plat.required_tools


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_ise_build_plan(name, pin_file):
    (clk, clk_pin, period), (tx, rx), leds, part = EXPECTED[name]
    plan = make(name, pin_file).build(Blinker(), do_build=False, emit_src=False)
    assert isinstance(plan, BuildPlan)
    files = plan.files
    assert {"top.ucf", "top.prj", "top.xst", "top.v", "build_top.sh"} <= set(files)

    ucf = files["top.ucf"]
    assert f'NET "{clk}_0__io" LOC={clk_pin};' in ucf
    assert f'NET "uart_0__tx__io" LOC={tx};' in ucf
    assert f'NET "uart_0__rx__io" LOC={rx};' in ucf
    assert f'NET "led_0__io" LOC={leds[0]};' in ucf
    m = re.search(rf'TIMESPEC "TS{clk}_0__io"=PERIOD "PRD{clk}_0__io" ([0-9.]+) ns HIGH 50%;', ucf)
    assert m and float(m.group(1)) == pytest.approx(period)
    assert f'NET "{clk}_0__io" TNM_NET="PRD{clk}_0__io";' in ucf

    assert "verilog work top.v" in files["top.prj"]
    assert f"-p {part}" in files["top.xst"]

    steps = [line.split()[0].strip('"') for line in files["build_top.sh"].splitlines() if line.startswith('"$')]
    assert steps == ["$XST", "$NGDBUILD", "$MAP", "$PAR", "$TRCE", "$BITGEN"]
    trce = next(line for line in files["build_top.sh"].splitlines() if line.startswith('"$TRCE"'))
    assert trce.split()[1:] == ["-v", "10", "-u", "10", "-o", "top.twr", "-xml", "top.twx", "top_par.ncd", "top.pcf"]
    checkout = str(Path(__file__).resolve().parents[1])
    assert not any(checkout in (c if isinstance(c, str) else c.decode(errors="replace")) for c in files.values())


def test_trce_options_override(pin_file):
    plan = boards.XupV2PPlatform().build(Blinker(), do_build=False, emit_src=False, trce_opts="-v 3")
    trce = next(line for line in plan.files["build_top.sh"].splitlines() if line.startswith('"$TRCE"'))
    assert trce.split()[1:3] == ["-v", "3"]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_led_pins_in_order(name, pin_file):
    plat = make(name, pin_file)
    leds = EXPECTED[name][2]
    for i, pin in enumerate(leds):
        assert plat.lookup("led", i).ios[0].map_names(None, None)[0] == pin
    with pytest.raises(Exception, match="led"):
        plat.lookup("led", len(leds))


def test_xup_user_io_is_active_low_and_inverted():
    plat = boards.XupV2PPlatform()
    for name, count in (("led", 4), ("switch", 4), ("button", 5)):
        for i in range(count):
            assert plat.lookup(name, i).ios[0].invert, (name, i)
    assert plat.lookup("rst", 0).ios[0].invert
    assert plat.default_rst == "rst"


def test_s3an_buttons_pull_down_and_are_active_high():
    plat = boards.S3ANStarterPlatform()
    for i, pin in enumerate(["T14", "T16", "T15", "U15"]):
        res = plat.lookup("button", i)
        assert res.ios[0].names == [pin] and not res.ios[0].invert
        assert res.attrs["PULLDOWN"] == "TRUE"


def test_autopilot_without_pin_file_stops(monkeypatch):
    monkeypatch.delenv(PIN_FILE_ENV, raising=False)
    with pytest.raises(BoardError) as info:
        boards.UgvAutopilotPlatform()
    msg = str(info.value)
    assert PIN_FILE_ENV in msg and "docs/boards.md" in msg and "pin file" in msg


def test_autopilot_pin_file_from_environment(monkeypatch, pin_file):
    monkeypatch.setenv(PIN_FILE_ENV, str(pin_file))
    plat = boards.UgvAutopilotPlatform()
    assert plat.default_rst == "rst" and plat.lookup("rst", 0).ios[0].invert
    assert plat.lookup("button", 0).ios[0].invert and not plat.lookup("led", 0).ios[0].invert
    assert plat.lookup("uart", 0).attrs["IOSTANDARD"] == "LVTTL"
    assert plat.default_clk_frequency == pytest.approx(100e6)


def test_autopilot_package_and_speed_from_pin_file(tmp_path):
    p = tmp_path / "pins.yaml"
    p.write_text("package: FGG484\nspeed: 5\nclock: {pin: A1}\nuart: {tx: A2, rx: A4}\n")
    plat = boards.UgvAutopilotPlatform(p)
    assert (plat.package, plat.speed, plat.default_rst) == ("fgg484", "5", None)
    assert boards.UgvAutopilotPlatform.package == "fgg676"  # the class default is untouched


def test_autopilot_bad_pin_file_reports_every_mistake_with_location(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(
        "clock: {pin: C13, frequency: fast}\n"  # line 1: bad frequency
        "uart: {tx: C13}\n"  # line 2: duplicate pin, rx missing
        "leds: {pins: [Z, E2], colour: red}\n"  # line 3: bad pin name, unknown key
        "speed: 7\n"  # line 4: bad speed
    )
    with pytest.raises(DesignErrors) as info:
        boards.UgvAutopilotPlatform(p)
    errors = info.value.errors
    text = str(info.value)
    assert len(errors) == 6, text
    assert all(e.loc is not None and e.loc.file == str(p) for e in errors)
    assert [e.loc.line for e in errors] == [1, 2, 2, 3, 3, 4]
    for needle in ("clock.frequency", "already used by clock.pin", "uart.rx is missing", "'Z'", "colour", "speed '7'"):
        assert needle in text, needle


def test_autopilot_pin_file_needs_clock_and_uart(tmp_path):
    p = tmp_path / "empty.yaml"
    p.write_text("leds: {pins: [A1]}\n")
    with pytest.raises(DesignErrors) as info:
        boards.load_pin_file(p)
    assert "'clock'" in str(info.value) and "'uart'" in str(info.value)


def test_autopilot_pin_file_invalid_yaml_and_missing_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("clock: {pin: A1\nuart: [\n")
    with pytest.raises(DesignErrors) as info:
        boards.load_pin_file(p)
    assert info.value.errors[0].loc is not None and "not valid YAML" in str(info.value)
    with pytest.raises(BoardError) as missing:
        boards.load_pin_file(tmp_path / "nope.yaml")
    assert missing.value.message == f"The ugv_autopilot pin file '{tmp_path / 'nope.yaml'}' does not exist."
