"""Device families: the table, the Xilinx reports unchanged by the refactor, iCE40/ECP5 synthesis and the
parsing of nextpnr's routed report; one slow test builds the bitstreams of both open boards."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_synth import ADDER_WIDTHS, REGISTER_BITS, VERILOG, synthesized

from ugvhdl.back import delay_table, device, resources, synthesize
from ugvhdl.back.family import family, family_names
from ugvhdl.back.pnr import PlaceRouteError, Tool, nextpnr, routed_timing, routed_utilization
from ugvhdl.back.synth import SYNTH_CACHE_ENV, Cell, Netlist
from ugvhdl.back.timing import advise, analyze, histogram_text
from ugvhdl.cli import cli
from ugvhdl.ir import build_graph
from ugvhdl.spec import load_design

REFERENCE = Path(__file__).parent / "data" / "xilinx_reference.json"


def test_family_table():
    assert family_names() == ("xc2vp", "xc3sa", "ice40", "ecp5")
    widths = {name: family(name).mult_width for name in family_names()}
    assert widths == {"xc2vp": 18, "xc3sa": 18, "ice40": 16, "ecp5": 18}
    assert family("ice40").mult_cells == ("SB_MAC16",) and family("ecp5").mult_cells == ("MULT18X18D",)
    assert family("ice40").bram_cells == ("SB_RAM40_4K",) and family("ecp5").carry_cells == ("CCU2C",)
    assert [family(n).pnr_tool for n in family_names()] == [None, None, "nextpnr-ice40", "nextpnr-ecp5"]
    with pytest.raises(ValueError) as info:
        family("xc7")
    assert str(info.value) == "Unsupported family 'xc7'; use one of: xc2vp, xc3sa, ice40, ecp5."
    up5k, ecp5 = device("ice40up5k-sg48"), device("LFE5U-85F-6BG381C")
    assert (up5k.lcs.value, up5k.dsps.value, up5k.ebrs.value) == (5280, 8, 30)
    assert (ecp5.luts.value, ecp5.slices.value, ecp5.dsps.value, ecp5.ebrs.value) == (83640, 41820, 156, 208)
    for fam, speed in (("ice40", "up5k"), ("ecp5", "-6")):
        table = delay_table(fam, speed)
        assert table is family(fam).delay_table(speed)
        for key in table:
            p = table[key]
            assert p.value_ns >= 0 and p.meaning and ("icestorm" in p.source or "prjtrellis-db" in p.source)
        assert sorted(k for k in table if table[k].assumption) == ["net_base", "net_log2fo"]
    assert delay_table("ice40", "up5k").ns("Tmac") == 9.05  # timings_up5k.txt, SB_MAC16_MUL_S_16X16_BYPASS
    assert delay_table("ecp5", 6).ns("Tmult") == 3.927  # cells.json, MULT18X18D:REGS=NONE


def test_the_gain_width_comes_from_the_family():
    d = load_design("designs/rc_truck.yaml")
    for fam, width in ((None, 18), ("xc3sa", 18), ("ecp5", 18), ("ice40", 16)):
        g = build_graph(d, family=fam)
        pi = g.blocks["speed_ctl"]
        assert (pi.kp_fmt.width, pi.ki_fmt.width, g.blocks["heading_ctl"].kfmt.width) == (width, width, width)
    assert str(build_graph(d, family="ice40").blocks["speed_ctl"].kp_fmt) == "s16.15"


def test_xilinx_reports_are_those_of_the_code_before_the_family_refactor():
    """The reference was computed by ugvhdl/back at commit d3aeca5 (before the Family abstraction) on the same
    circuit; resources, timing reports, guidance and histograms must be identical."""
    ref = json.loads(REFERENCE.read_text())["families"]
    for fam, entry in ref.items():
        net = synthesized(fam)
        for dev, res in entry["resources"].items():
            assert json.loads(json.dumps(resources(net, dev))) == res, (fam, dev)
        for speed, t in entry["timing"].items():
            rep = analyze(net, fam, speed, 5.0, n_paths=5)
            got = json.loads(json.dumps(rep.to_json()))
            # The multicycle fields came later (docs/timing-model.md); everything the reference has is unchanged.
            added = {"worst_cycles", "multicycle", "sample_interval_cycles", "endpoint_cycles", "multicycle_pairs"}
            assert set(got) - set(t["report"]) == added
            assert got["worst_cycles"] == 1 and not got["multicycle"] and set(got["endpoint_cycles"]) == {1}
            for path in got["paths"]:
                assert (path.pop("cycles"), path.pop("start_cycle"), path.pop("end_cycle")) == (1, None, None)
            assert {k: got[k] for k in t["report"]} == t["report"], (fam, speed)
            assert json.loads(json.dumps(advise(rep.paths[0], None).to_json())) == t["advice"]
            assert histogram_text(rep) == t["histogram"]


@pytest.fixture(scope="module")
def ice40():
    return synthesize(VERILOG, "top", "ice40")


@pytest.fixture(scope="module")
def ecp5():
    return synthesize(VERILOG, "top", "ecp5")


def test_ice40_resources_and_timing(ice40):
    res = resources(ice40, "ice40up5k")
    assert res["ffs"] == REGISTER_BITS and res["ebrs"] == 0
    assert res["dsps"] == 3  # 18 x 18 signed on 16 x 16 MACs: yosys' mul2dsp splits it three ways
    # A wrapping n-bit adder has n-1 carries (the top bit's carry out is unused); the MACs' sums add more.
    assert res["carries"] == res["cells"]["SB_CARRY"] > sum(n - 1 for n in ADDER_WIDTHS)
    # Every sum LUT takes its flip-flop into its logic cell, and so does each LUT of the product's sum.
    assert max(res["luts"], res["ffs"]) <= res["lcs_est"] <= res["luts"] + res["ffs"] - sum(ADDER_WIDTHS)
    assert res["utilization"]["lcs_est"] == round(res["lcs_est"] / 5280, 6)
    assert list(res) == [
        "device",
        "family",
        "cells",
        "luts",
        "ffs",
        "carries",
        "lcs_est",
        "dsps",
        "ebrs",
        "lcs_est_method",
        "capacity",
        "utilization",
    ]
    rep = analyze(ice40, "ice40", "up5k", 10.0, n_paths=200)
    assert rep.family == "ice40" and rep.speed == "up5k" and not rep.warnings
    for p in rep.paths:
        assert p.delay_ns == pytest.approx(sum(s.delay_ns for s in p.steps), abs=1e-9)
    mult = next(p for p in rep.paths if p.end.startswith("mul18"))
    assert "Tmac" in [s.param for s in mult.steps]  # the multiplier path goes through a MAC
    # The registers keep their declared names (the flip-flop cells are not renamed by autoname).
    add = next(p for p in rep.paths if p.end == "add32.s" and p.start == "add32.rb")
    t = delay_table("ice40", "up5k")
    carries = [s for s in add.steps if s.param == "Tcarry_ci"]
    assert len(carries) >= 20 and all(s.delay_ns == t.ns("Tcarry_ci") for s in carries)
    assert add.steps[0].param == "Tcko" and add.steps[-1].param == "Tsu"


def test_ecp5_resources_and_timing(ecp5):
    res = resources(ecp5, "lfe5u-85f")
    counts = res["cells"]
    assert res["ffs"] == REGISTER_BITS and res["dsps"] == 1 == counts["MULT18X18D"]
    assert res["luts"] == counts.get("LUT4", 0) + 2 * counts["CCU2C"]  # nextpnr's TRELLIS_COMB count
    assert res["slices_est"] == math.ceil((res["luts"] + res["ffs"] - sum(ADDER_WIDTHS)) / 2)
    rep = analyze(ecp5, "ecp5", "-6", 10.0, n_paths=20)
    mult = next(p for p in rep.paths if p.end.startswith("mul18"))
    t = delay_table("ecp5", "-6")
    assert [s.param for s in mult.steps if s.kind == "mult"] == ["Tmult"]
    expected = t.ns("Tcko") + 2 * t.ns("net_base") + t.ns("Tmult") + t.ns("Tsu")  # fanout-1 nets in and out
    assert mult.delay_ns == pytest.approx(expected, abs=1e-9)


# ---------------------------------------------------------------------------------------------------------
# nextpnr's report
# ---------------------------------------------------------------------------------------------------------


def _cell(name: str, typ: str, conns: dict[str, list[int]], outs: tuple[str, ...]) -> Cell:
    dirs = {p: ("output" if p in outs else "input") for p in conns}
    return Cell(name, typ, {}, {}, dirs, conns)


def _tiny_netlist() -> Netlist:
    """Two flip-flops and a LUT between them, with their register names as synthesis keeps them."""
    cells = {
        "a_ff": _cell("a_ff", "SB_DFF", {"C": [1], "D": [2], "Q": [3]}, ("Q",)),
        "lut": _cell("lut", "SB_LUT4", {"I0": [3], "I1": [3], "I2": [3], "I3": [3], "O": [4]}, ("O",)),
        "b_ff": _cell("b_ff", "SB_DFF", {"C": [1], "D": [4], "Q": [5]}, ("Q",)),
    }
    return Netlist("top", "ice40", {}, cells, {}, "", "", register_names={3: "core.acc[2]", 5: "core.out[0]"})


def _step(kind: str, delay: float, frm: str, to: str, net: str | None = None) -> dict:
    s = {"type": kind, "delay": delay, "from": {"cell": frm, "port": "O"}, "to": {"cell": to, "port": "I0"}}
    return {**s, "net": net} if net else s


REPORT = {
    "fmax": {"board.clk": {"achieved": 50.0, "constraint": 12.0}},
    "utilization": {
        "ICESTORM_LC": {"available": 5280, "used": 3},
        "ICESTORM_RAM": {"available": 30, "used": 0},
    },
    "critical_paths": [
        {
            "from": "posedge board.clk",
            "to": "posedge board.clk",
            "path": [
                _step("clk-to-q", 1.39, "a_ff_DFFLC", "a_ff_DFFLC"),
                _step("routing", 2.5, "a_ff_DFFLC", "lut_LC", "core.acc[2]"),
                _step("logic", 1.28, "lut_LC", "lut_LC"),
                _step("setup", 0.1, "lut_LC", "lut_LC"),
            ],
        },
        {
            "from": "posedge board.clk",
            "to": "posedge $PACKER_GND_NET_$glb_clk",
            "path": [
                _step("clk-to-q", 1.39, "a_ff_DFFLC", "a_ff_DFFLC"),
                _step("routing", 3.5, "a_ff_DFFLC", "mac_DSP", "core.acc[2]"),
                _step("setup", 0.1, "mac_DSP", "mac_DSP"),
            ],
        },
        {
            "from": "posedge $PACKER_GND_NET_$glb_clk",
            "to": "posedge board.clk",
            "path": [
                _step("clk-to-q", 0.1, "mac_DSP", "mac_DSP"),
                _step("routing", 3.0, "mac_DSP", "b_ff_DFFLC", "mac.o[3]"),
                _step("setup", 1.2, "b_ff_DFFLC", "b_ff_DFFLC"),
            ],
        },
        {
            "from": "<async>",
            "to": "posedge board.clk",
            "path": [_step("source", 0.0, "button_0.buf0", "button_0.buf0"), _step("routing", 2.9, "x", "a_ff_DFFLC")],
        },
    ],
}


def test_routed_timing_from_a_nextpnr_report():
    net = _tiny_netlist()
    fam = family("ice40")
    t = routed_timing(REPORT, net, 20.0, is_register=fam.is_register, data_pins=fam.ff_data_pins)
    assert t["source"] == "nextpnr" and t["fmax_mhz"] == 50.0 and t["meets_clock"]
    assert t["clocks"] == {"board.clk": {"achieved_mhz": 50.0, "constraint_mhz": 12.0}}
    first = t["paths"][0]
    # Start and end map back through nextpnr's packed cell names (<cell>_DFFLC, <lut>_LC -> its flip-flop).
    assert (first["start"], first["start_bit"], first["end"], first["end_bit"]) == ("core.acc", 2, "core.out", 0)
    assert (first["delay_ns"], first["routing_ns"], first["levels"]) == (5.27, 2.5, 1)
    assert [p["from_clock"] for p in t["io_paths"]] == ["<async>"]
    assert t["warnings"] == []  # without the DSP delay the DSP halves are left out
    joined = routed_timing(
        REPORT, net, 20.0, is_register=fam.is_register, data_pins=fam.ff_data_pins, untimed_through_ns=20.0
    )
    bound = (1.39 + 3.5 + 0.1) + 20.0 + (0.1 + 3.0 + 1.2) - 0.2
    assert joined["paths"][0]["delay_ns"] == pytest.approx(bound) and joined["paths"][0]["end"] == "core.out"
    assert joined["fmax_mhz"] == round(1000 / bound, 2) < 50.0
    assert joined["warnings"] == [
        "nextpnr does not time through combinational DSP cells; the worst path into one (4.990 ns), the DSP's "
        "own delay (20.000 ns, estimate table) and the worst path out of one (4.300 ns) give an upper bound of "
        f"{bound:.3f} ns, counted in Fmax."
    ]
    assert routed_utilization(REPORT) == {"ICESTORM_LC": {"used": 3, "available": 5280}}


FAKE_NEXTPNR = """
import sys
from pathlib import Path

def run(argv):
    if argv == ["--version"]:  # the warm-up (ugvhdl.back._yowasp)
        return 0
    log = argv[argv.index("--log") + 1]
    Path(log).write_text("Info: Device utilisation:\\nInfo: \\t         ICESTORM_LC:    6619/   5280   125%\\n"
                         "Info: \\t        ICESTORM_DSP:       6/      8    75%\\n"
                         "ERROR: Failed to expand region (0, 0) |_> (25, 31) of 6619 ICESTORM_LCs\\n")
    return 1
"""


def test_a_design_that_does_not_fit_says_so(tmp_path):
    (tmp_path / "fake_nextpnr.py").write_text(FAKE_NEXTPNR)
    with pytest.raises(PlaceRouteError) as info:
        nextpnr(Tool("nextpnr-ice40", "fake_nextpnr", "run"), ["--up5k"], tmp_path, "ice40up5k")
    assert str(info.value) == "The board top does not fit the ice40up5k: it needs 6619 ICESTORM_LC of 5280 (125 %)."
    assert "fake_nextpnr" not in sys.modules  # it ran in a child process


# ---------------------------------------------------------------------------------------------------------
# The open boards, all the way to a bitstream
# ---------------------------------------------------------------------------------------------------------


def test_open_board_project_without_synthesis(tmp_path):
    out = tmp_path / "b"
    result = CliRunner().invoke(
        cli, ["build", "designs/rc_truck.yaml", "--board", "icebreaker", "--no-synth", "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    folder = out / "icebreaker"
    assert sorted(p.name for p in folder.iterdir()) == [
        "README.txt",
        "board.json",
        "build_top.bat",
        "build_top.json",
        "build_top.sh",
        "top.debug.v",
        "top.il",
        "top.pcf",
        "top.ys",
    ]
    assert (
        "Not built (--no-synth): without it, ugvhdl places and routes this top into top.bin."
        in (folder / "README.txt").read_text()
    )
    pcf = (folder / "top.pcf").read_text()
    assert (
        "set_io uart_0__rx__io 6" in pcf
        and "set_io uart_0__tx__io 9" in pcf
        and "set_frequency clk12_0__io 12.0" in pcf
    )
    assert sum(1 for line in pcf.splitlines() if line.startswith("set_io led_")) == 7
    facts = json.loads((folder / "board.json").read_text())
    assert (facts["target"], facts["yosys_family"], facts["board_clock_hz"], facts["uart_divisor"]) == (
        "ice40up5k-sg48",
        "ice40",
        12e6,
        104,
    )
    assert f"board icebreaker (iCE40UP5KSG48): {folder}: the Amaranth build plan, board.json; 12 MHz" in result.output


def _board(design: str, board: str, out: Path, *extra: str):
    args = ["build", design, "--board", board, "-t", "xc2vp30-7", "--out", str(out), "--no-explore", *extra]
    return CliRunner().invoke(cli, args)


@pytest.mark.slow(minutes=7)
def test_bitstreams_of_both_open_boards(tmp_path, monkeypatch):
    # The thesis design on the ULX3S: placed, routed, packed.
    result = _board("designs/rc_truck.yaml", "ulx3s", tmp_path / "ulx3s")
    assert result.exit_code == 0, result.output
    folder = tmp_path / "ulx3s" / "ulx3s"
    bit = (folder / "top.bit").read_bytes()
    assert len(bit) > 100_000 and b"LFE5U-85F" in bit
    r = json.loads((folder / "report.json").read_text())
    assert r["timing"]["source"] == "nextpnr" and r["timing_estimate"]["source"] == "estimate"
    assert r["timing"]["fmax_mhz"] > 25 and r["timing"]["meets_clock"]
    assert r["resources_routed"]["MULT18X18D"]["used"] == r["resources"]["dsps"]
    worst = r["timing"]["paths"][0]
    assert worst["block"] in r_blocks("designs/rc_truck.yaml") and isinstance(worst["line"], int)
    assert (folder / "program.sh").read_text().endswith("exec openFPGALoader -b ulx3s top.bit\n")
    assert "routed: Fmax" in result.output and "openFPGALoader -b ulx3s top.bit" in result.output
    # The thesis design fits the iCE40UP5K (the serial CORDIC), at the board's 12 MHz.
    result = _board("designs/rc_truck.yaml", "icebreaker", tmp_path / "thesis")
    assert result.exit_code == 0, result.output
    r = json.loads((tmp_path / "thesis" / "icebreaker" / "report.json").read_text())
    assert r["timing"]["meets_clock"] and r["clock_mhz"] == 12.0
    used = r["resources_routed"]["ICESTORM_LC"]
    assert used["used"] <= used["available"] == 5280
    # The word-length proposal fits: the iCEBreaker bitstream, its core at 24 MHz from the PLL.
    pll = ("--clock-hz", "24e6")
    result = _board("designs/rc_truck_proposed.yaml", "icebreaker", tmp_path / "ib", *pll)
    assert result.exit_code == 0, result.output
    folder = tmp_path / "ib" / "icebreaker"
    assert (folder / "top.bin").stat().st_size == 104_090  # the UP5K's bitstream size
    r = json.loads((folder / "report.json").read_text())
    assert r["timing"]["source"] == "nextpnr" and r["resources_routed"]["ICESTORM_LC"]["available"] == 5280
    assert r["resources_routed"]["ICESTORM_PLL"]["used"] == 1 and r["clock_mhz"] == 24.0
    assert [c["constraint_mhz"] for c in r["timing"]["clocks"].values()] == [24.0]  # derived by nextpnr
    assert (
        r["timing"]["meets_clock"]
        and "Derived frequency constraint of 24.0 MHz" in (folder / "nextpnr.log").read_text()
    )
    err = r["estimate_error"]
    assert err["lcs_est_routed"] == r["resources_routed"]["ICESTORM_LC"]["used"]
    assert abs(err["lcs_est_error_percent"]) < 10
    assert (folder / "program.sh").read_text().endswith("exec iceprog top.bin\n")
    # Placement, routing, the bitstream and the logs are deterministic.
    # yosys runs again on the board top (its netlist is routed here), not on the core's xc2vp30-7 estimate,
    # which is not compared.
    import ugvhdl.back.board_build as bb

    def uncached(*args, **kw):
        with monkeypatch.context() as m:
            m.delenv(SYNTH_CACHE_ENV, raising=False)
            return synthesize(*args, **kw)

    monkeypatch.setattr(bb, "synthesize", uncached)
    result = _board("designs/rc_truck_proposed.yaml", "icebreaker", tmp_path / "again", *pll)
    assert result.exit_code == 0, result.output
    again = tmp_path / "again" / "icebreaker"
    files = sorted(p.name for p in folder.iterdir())
    assert files == sorted(p.name for p in again.iterdir()) and "nextpnr.log" in files
    for name in files:
        assert (folder / name).read_bytes() == (again / name).read_bytes(), name


def r_blocks(design: str) -> set[str]:
    return {b.name for b in load_design(design).blocks}
