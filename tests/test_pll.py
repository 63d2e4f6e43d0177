"""The board clock: PLL settings as icepll/ecppll compute them, the board top with its PLL, and the controller
graph made for the board's family and core clock."""

from __future__ import annotations

import csv
import json
from fractions import Fraction

import pytest

from ugvhdl.back.board_build import board_build, board_clock, board_graph, board_platform, check_board
from ugvhdl.back.family import family
from ugvhdl.back.pll import ecp5_pll, ice40_pll, pll_for
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.ops import Datapath
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design

PROPOSED = "designs/rc_truck_proposed.yaml"

# icepll's own printouts, quoted in public projects (input MHz, output MHz) -> (DIVR, DIVF, DIVQ, FILTER_RANGE,
# achieved MHz): e.g. Mark-MDO47/FPGA_RBG_2_RBGW rgb_pll/README.md (12 -> 96), wieker/electrolyser ipll.v
# (48 -> 60, 100, 150), theo-brown/f-of-e-tools pll_config.v (96 -> 20), bigjr-mkkong/sv_sandbox
# icestorm_icebreaker/icebreaker.v (12 -> 50, achieved 50.25), and icepll-generated modules for 100 -> 16
# (achieved 16.016), 100 -> 30, 48 -> 16 and 100 -> 20.
ICEPLL = {
    (12, 96): (0, 63, 3, 1, 96.0),
    (48, 60): (0, 19, 4, 4, 60.0),
    (48, 100): (2, 49, 3, 1, 100.0),
    (48, 150): (1, 24, 2, 2, 150.0),
    (96, 20): (2, 19, 5, 3, 20.0),
    (12, 50): (0, 66, 4, 1, 50.25),
    (100, 16): (3, 40, 6, 2, 16.015625),
    (100, 30): (4, 47, 5, 2, 30.0),
    (48, 16): (2, 63, 6, 1, 16.0),
    (100, 20): (4, 31, 5, 2, 20.0),
}

# ecppll's output for the ULX3S's 25 MHz: prjtrellis examples/ulx3s/pll_120.v (120 MHz), Silice
# projects/common/ulx3s_clk_50_25.v (50 MHz), femtoPLL's table "from ecppll -i 25 -o freq" (110, 100 MHz):
# (CLKI_DIV, CLKFB_DIV, CLKOP_DIV, CLKOP_CPHASE).
ECPPLL = {
    (25, 120): (5, 24, 5, 2),
    (25, 50): (1, 2, 12, 5),
    (25, 110): (5, 22, 5, 2),
    (25, 100): (1, 4, 6, 2),
}

# The dividers Lattice's Clarity Designer chose, as tabulated in ecppll.cpp's header comment:
# (input, output) -> (refclk, feedback, output divider, VCO MHz).
CLARITY = {
    (12, 48): (1, 4, 12, 576),
    (12, 60): (1, 5, 10, 600),
    (20, 30): (2, 3, 20, 600),
    (45, 30): (3, 2, 20, 600),
    (70, 40): (7, 4, 15, 600),
    (12, 36): (1, 3, 18, 648),
    (12, 96): (1, 8, 6, 576),
    (90, 40): (9, 4, 15, 600),
    (90, 50): (9, 5, 13, 650),
    (43, 86): (1, 2, 7, 602),
}


@pytest.mark.parametrize(("f_in", "f_out"), sorted(ICEPLL))
def test_ice40_pll_is_icepll(f_in, f_out):
    p = ice40_pll(f_in * 1e6, f_out * 1e6)
    divr, divf, divq, filt, achieved = ICEPLL[(f_in, f_out)]
    assert (p.params["DIVR"], p.params["DIVF"], p.params["DIVQ"], p.params["FILTER_RANGE"]) == (divr, divf, divq, filt)
    assert p.primitive == "SB_PLL40_PAD" and p.params["FEEDBACK_PATH"] == "SIMPLE"
    assert p.f_out_hz == pytest.approx(achieved * 1e6, abs=1e-3)
    assert p.ratio == Fraction(divf + 1, (divr + 1) * 2**divq)


@pytest.mark.parametrize(("f_in", "f_out"), sorted(ECPPLL))
def test_ecp5_pll_is_ecppll(f_in, f_out):
    p = ecp5_pll(f_in * 1e6, f_out * 1e6)
    got = (p.params["CLKI_DIV"], p.params["CLKFB_DIV"], p.params["CLKOP_DIV"], p.params["CLKOP_CPHASE"])
    assert got == ECPPLL[(f_in, f_out)]
    assert p.primitive == "EHXPLLL" and p.params["FEEDBK_PATH"] == "CLKOP" and p.f_out_hz == f_out * 1e6


def test_ecp5_pll_dividers_are_those_of_lattices_tool():
    # The reference and feedback dividers are Clarity's; where several output dividers make the frequency
    # exactly, ecppll keeps the VCO nearest 600 MHz (12 -> 36: 612 MHz, Clarity 648; 90 -> 50: 600, Clarity 650).
    for (f_in, f_out), (ref, fb, out, vco) in CLARITY.items():
        p = ecp5_pll(f_in * 1e6, f_out * 1e6)
        assert (p.params["CLKI_DIV"], p.params["CLKFB_DIV"]) == (ref, fb) and p.f_out_hz == f_out * 1e6
        got = round(p.f_vco_hz / 1e6)
        assert got == p.params["CLKOP_DIV"] * f_out and abs(got - 600) <= abs(vco - 600), (f_in, f_out)
        assert (p.params["CLKOP_DIV"] == out) == (got == vco)


def test_pll_ranges_and_families():
    with pytest.raises(ValueError, match=r"The iCE40 PLL makes 16 to 275 MHz, not the 300 MHz asked for\."):
        ice40_pll(12e6, 300e6)
    with pytest.raises(ValueError, match=r"The iCE40 PLL takes 10 to 133 MHz at its input, not 5 MHz\."):
        ice40_pll(5e6, 48e6)
    with pytest.raises(ValueError, match="The ECP5 PLL makes 10 to 400 MHz"):
        ecp5_pll(25e6, 500e6)
    with pytest.raises(ValueError, match="ugvhdl puts no PLL into a xc3sa board top"):
        pll_for("xc3sa", 50e6, 100e6)
    assert pll_for("ice40", 12e6, 30e6).f_out_hz == 30e6


def _ice40_best(f_in: int, f_out: int) -> Fraction:
    """The iCE40 frequency (Hz, exact) nearest ``f_out`` among every setting the PLL allows, output range too."""
    made = []
    for divr in range(16):
        for divf in range(128):
            for divq in range(1, 7):
                pfd, vco = Fraction(f_in, divr + 1), Fraction(f_in * (divf + 1), divr + 1)
                f = vco / 2**divq
                if 10e6 <= pfd <= 133e6 and 533e6 <= vco <= 1066e6 and 16e6 <= f <= 275e6:
                    made.append(f)
    return min(made, key=lambda f: abs(f - f_out))


def _ecp5_best(f_in: int, f_out: int) -> Fraction:
    made = [
        Fraction(f_in * fb, ref)
        for ref in range(1, 129)
        for fb in range(1, 81)
        if 3.125e6 <= Fraction(f_in, ref) <= 400e6
        and 10e6 <= Fraction(f_in * fb, ref) <= 400e6
        and any(400e6 <= Fraction(f_in * fb * out, ref) <= 800e6 for out in range(1, 129))
    ]
    return min(made, key=lambda f: abs(f - f_out))


@pytest.mark.parametrize("f_in", [10, 12, 25, 48, 100, 133])
def test_the_ice40_pll_makes_a_frequency_in_its_range_at_both_ends(f_in):
    # icepll's best for 16 and 275 MHz from 12 MHz is 15.9375 and 276 MHz, outside the range it enforces on
    # the request: the nearest setting inside the range wins instead.
    for f_out, lo_hi in ((16e6, (16e6, 17e6)), (275e6, (265e6, 275e6))):
        p = ice40_pll(f_in * 1e6, f_out)
        assert lo_hi[0] <= p.f_out_hz <= lo_hi[1], (f_in, f_out, p.f_out_hz)
        assert Fraction(f_in * 10**6) * p.ratio == _ice40_best(f_in * 10**6, int(f_out))
    assert ice40_pll(12e6, 16e6).f_out_hz == 16.125e6 and ice40_pll(12e6, 275e6).f_out_hz == 270e6


@pytest.mark.parametrize("f_in", [8, 12, 12.5, 25, 27, 100])
def test_the_ecp5_pll_makes_a_frequency_in_its_range_at_both_ends(f_in):
    # ecppll's best for 400 MHz from 12 MHz is 402 MHz and for 10 MHz from 12.5 MHz 9.375 MHz.
    hz = round(f_in * 1e6)
    for f_out in (10e6, 400e6):
        p = ecp5_pll(hz, f_out)
        assert 10e6 <= p.f_out_hz <= 400e6, (f_in, f_out, p.f_out_hz)
        assert abs(Fraction(hz) * p.ratio - int(f_out)) == abs(_ecp5_best(hz, int(f_out)) - int(f_out))
    assert ecp5_pll(12e6, 400e6).f_out_hz == 396e6 and ecp5_pll(12.5e6, 10e6).f_out_hz == 12.5e6


def test_a_board_build_at_the_ends_of_the_pll_range_gets_a_clock_inside_it(tmp_path):
    from click.testing import CliRunner

    from ugvhdl.cli import cli

    for clock, made in (("16e6", 16.125e6), ("275e6", 270e6)):
        out = tmp_path / clock
        args = ["build", PROPOSED, "--board", "icebreaker", "--clock-hz", clock, "--no-synth", "-o", str(out)]
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 0, res.output
        facts = json.loads((out / "icebreaker" / "board.json").read_text())
        assert facts["core_clock_hz"] == facts["pll"]["achieved_hz"] == made


def test_board_clock_is_the_oscillator_or_the_pll():
    ib = board_platform("icebreaker")
    assert board_clock(ib) == (12e6, None) and board_clock(ib, 12e6) == (12e6, None)
    hz, pll = board_clock(ib, 50e6)
    assert hz == 50.25e6 and pll.params["DIVF"] == 66 and pll.f_requested_hz == 50e6
    with pytest.raises(ValueError, match="no PLL into a xc3sa board top"):
        board_clock(board_platform("s3an_starter"), 100e6)


# ---------------------------------------------------------------------------------------------------------
# The graph of a board build: its family, speed grade and core clock
# ---------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def proposed():
    return load_design(PROPOSED)


def test_open_families_have_operation_delays():
    dp = Datapath("t")
    a, b = dp.input("a", Format(True, 16, 0)), dp.input("b", Format(True, 16, 0))
    add, mul = (a + b).op, (a * b).op
    for name, carry, mult in (
        ("ice40", ("Tcarry_i0", 16, "Tcarry_ci", "Tlut3"), "Tmac"),
        ("ecp5", ("Tccu_co", 8, "Tccu_ci_co", "Tccu_ci_s1"), "Tmult"),
    ):
        fam = family(name)
        speed = fam.speed_grades()[0]
        timing, t = fam.op_delays(speed), fam.delay_table(speed)
        net = t.ns("net_base") + t.ns("net_log2fo")
        assert timing.overhead_ns == pytest.approx(t.ns("Tcko") + t.ns("Tsu") + net)
        # a 17-bit sum: into the chain, one step per further bit (iCE40) or per CCU2C of two (ECP5), the last sum
        first, steps, step, last = carry
        want = t.ns(first) + steps * t.ns(step) + t.ns(last) + net
        assert add.fmt.width == 17 and timing.delay(add) == pytest.approx(want)
        assert timing.delay(mul) == pytest.approx(t.ns(mult) + net)  # 16 x 16 fits one hard multiplier


def test_board_graph_is_made_for_the_board(proposed):
    g = board_graph(proposed, None, "icebreaker")
    assert (g.family, g.targets, g.clock_hz) == ("ice40", ("ice40up5k-sg48",), 12e6)
    pi = g.blocks["speed_ctl"]
    assert pi.kp_fmt.width == 16 and pi.ki_fmt.width == 16
    blk = next(iter(g.blocks.values()))
    budget = family("ice40").op_delays("up5k").budget_ns(1e9 / 12e6)
    assert blk.schedule.budget_ns == pytest.approx(budget)
    # At 12 MHz the iCE40 schedule needs fewer cycles than the thesis' 100 MHz one.
    default = build_graph(proposed)
    assert g.latency < default.latency and default.clock_hz == 100e6 and default.family is None
    assert g.summary()["built_for"] == {"family": "ice40", "clock_hz": 12e6}
    assert g.summary()["scheduled_for"] == ["ice40up5k-sg48"]
    assert "built_for" not in default.summary()
    # the same forms at a faster clock take at least as many cycles; by default, at 48 MHz the serial CORDIC
    # misses the clock by the iCE40 model, so auto builds it parallel (issue 23)
    g48 = board_graph(proposed, None, "icebreaker", clock_hz=48e6, architecture="serial")
    assert g48.clock_hz == 48e6 and g.latency <= g48.latency
    auto48 = board_graph(proposed, None, "icebreaker", clock_hz=48e6)
    assert auto48.blocks["bearing"].architecture == "parallel" and auto48.clock_misses["bearing"][0] == "serial"
    assert board_graph(proposed, None, "ulx3s", clock_hz=50e6).blocks["speed_ctl"].kp_fmt.width == 18
    # The bit-true model follows the family: the iCE40 graph's 16-bit gains fly another truck (from sample 35).
    a = run_mission(g, "fixed", time_limit=5.0)
    b = run_mission(default, "fixed", time_limit=5.0)
    outs = [c for c in a.rows[0] if c.startswith("out_")]
    assert [[r[c] for c in outs] for r in a.rows] != [[r[c] for c in outs] for r in b.rows]


def test_icebreaker_top_with_its_pll(proposed, tmp_path):
    g = board_graph(proposed, None, "icebreaker", clock_hz=24e6)
    assert check_board(g, "icebreaker", clock_hz=24e6) == "ice40up5k-sg48"
    s = board_build(g, tmp_path / "ib", "icebreaker", synth=False, clock_hz=24e6)
    assert (s["board_clock_hz"], s["core_clock_hz"]) == (12e6, 24e6)
    v = (tmp_path / "ib" / "top.debug.v").read_text()
    pll = v[v.index("SB_PLL40_PAD #(") :]
    pll = pll[: pll.index(");") + 2]
    # icepll -i 12 -o 24: DIVR 0, DIVF 63, DIVQ 5, FILTER_RANGE 1 (VCO 768 MHz).
    for text in (".DIVF(7'h3f)", ".DIVQ(3'h5)", ".DIVR(4'h0)", '.FEEDBACK_PATH("SIMPLE")', ".FILTER_RANGE(3'h1)"):
        assert text in pll
    assert ".PACKAGEPIN(clk12_0__io)" in pll and ".RESETB(1'h1)" in pll and ".LOCK(locked)" in pll
    pcf = (tmp_path / "ib" / "top.pcf").read_text()
    # nextpnr derives the PLL output's constraint from the pad's (and the build checks it against the core clock).
    assert "set_frequency clk12_0__io 12.0" in pcf and "core_clk" not in pcf
    facts = json.loads((tmp_path / "ib" / "board.json").read_text())
    assert facts["pll"]["params"] == {"DIVF": 63, "DIVQ": 5, "DIVR": 0, "FEEDBACK_PATH": "SIMPLE", "FILTER_RANGE": 1}
    assert facts["uart_divisor"] == round(24e6 / 115200) and facts["sample_period_cycles"] == 2_400_000
    assert facts["graph"] == {"family": "ice40", "targets": ["ice40up5k-sg48"], "clock_hz": 24e6}
    readme = (tmp_path / "ib" / "README.txt").read_text()
    assert "--board icebreaker --clock-hz 2.4e+07 --port /dev/ttyUSB0" in readme
    assert "board clock 12 MHz -> SB_PLL40_PAD PLL -> core clock 24 MHz" in readme


def test_ulx3s_top_with_its_pll_and_a_rounded_sample_period(proposed, tmp_path):
    g = board_graph(proposed, None, "ulx3s", clock_hz=33.3e6)
    assert g.clock_hz == pytest.approx(25e6 * 4 / 3)
    s = board_build(g, tmp_path / "ux", "ulx3s", synth=False, clock_hz=33.3e6)
    v = (tmp_path / "ux" / "top.debug.v").read_text()
    pll = v[v.index("EHXPLLL #(") :]
    pll = pll[: pll.index(");") + 2]
    for text in (".CLKI_DIV(32'd3)", ".CLKFB_DIV(32'd4)", ".CLKOP_DIV(32'd18)", '.FEEDBK_PATH("CLKOP")'):
        assert text in pll
    assert v[: v.index("EHXPLLL #(")].rstrip().endswith('(* MFG_GMCREF_SEL = "2" *)')
    assert 'FREQUENCY PORT "clk25_0__io" 25000000.0 HZ;' in (tmp_path / "ux" / "top.lpf").read_text()
    # 0.1 s is not a whole number of cycles of 33.33 MHz: the timer counts the nearest, and the notes say so.
    assert s["sample_period_cycles"] == 3_333_333
    assert any("the sample timer counts 3333333 cycles, 0.09999999 s (-0.1 ppm)" in n for n in s["notes"])


def test_a_routed_board_that_misses_its_clock_exits_1(tmp_path, monkeypatch):
    from click.testing import CliRunner

    import ugvhdl.back.board_build as bb
    from ugvhdl.cli import cli

    real = bb.board_build

    def slow_board(graph, out, board, **kw):  # the plan as usual, then a routed result short of the clock
        summary = real(graph, out, board, **{**kw, "synth": False})
        summary.update(bitstream="top.bin", program="iceprog top.bin", fmax_mhz=20.0, fmax_estimate_mhz=18.0)
        summary.update(worst_slack_ns=-8.3, meets_clock=False, routed_utilization={})
        return summary

    monkeypatch.setattr(bb, "board_build", slow_board)
    args = ["build", PROPOSED, "--board", "icebreaker", "--clock-hz", "24e6", "--no-synth", "-o", str(tmp_path / "o")]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 1, res.output
    assert "error: the routed board top reaches 20.0 MHz, short of its 24 MHz core clock" in res.output
    assert "12 MHz board clock -> SB_PLL40_PAD PLL -> 24 MHz core clock" in res.output
    assert (tmp_path / "o" / "icebreaker" / "board.json").is_file()  # the reports are kept
    assert "program the board with" not in res.output  # ... but not offered for the board
    res = CliRunner().invoke(cli, ["build", PROPOSED, "--clock-hz", "24e6", "--no-synth", "-o", str(tmp_path / "p")])
    assert res.exit_code == 2 and "--clock-hz is the core clock of a board build; it needs --board." in res.output
    res = CliRunner().invoke(cli, [*args[:-1], str(tmp_path / "q"), "--clock-hz", "300e6"])
    assert res.exit_code == 2 and "The iCE40 PLL makes 16 to 275 MHz, not the 300 MHz asked for." in res.output


@pytest.mark.slow(minutes=2)
def test_a_real_nextpnr_run_that_misses_the_clock_keeps_its_reports(tmp_path):
    """nextpnr itself fails a design short of its clock; the build routes it all the same (issue 22, item 13)."""
    from click.testing import CliRunner

    from ugvhdl._files import MANIFEST
    from ugvhdl.cli import cli

    out = tmp_path / "B"
    args = ["build", PROPOSED, "--board", "icebreaker", "--clock-hz", "100e6", "-t", "ice40up5k-sg48", "--no-explore"]
    res = CliRunner().invoke(cli, [*args, "-o", str(out)])
    assert res.exit_code == 1, res.output
    rep = json.loads((out / "icebreaker" / "report.json").read_text())
    t = rep["timing"]
    assert t["source"] == "nextpnr" and not t["meets_clock"] and t["worst_slack_ns"] < 0
    routed = json.loads((out / "icebreaker" / "nextpnr.json").read_text())["fmax"]["board.clk"]
    assert t["fmax_mhz"] <= routed["achieved"] + 0.01  # nextpnr's, or lower through an untimed SB_MAC16
    assert routed["achieved"] < routed["constraint"]  # nextpnr's own verdict: short of the clock
    # the core's estimate misses 100 MHz on the iCE40 too (issue 23's verdict, said first), then the routed top
    estimate, routed_error = res.stderr.splitlines()
    assert estimate.startswith("error: no architecture of the design meets the 100.5 MHz clock on ice40up5k-sg48")
    assert routed_error == (
        f"error: the routed board top reaches {t['fmax_mhz']:.1f} MHz, short of its 100.5 MHz core clock: the "
        "bitstream would not work reliably. Ask for a slower clock (--clock-hz) or a smaller design; the reports "
        f"are in {out / 'icebreaker'}."
    )
    assert f"board top on ice40up5k-sg48, routed: Fmax {t['fmax_mhz']:.1f} MHz (FAILS 100.5 MHz" in res.stdout
    assert "FAIL at 100.56 MHz" in (out / "icebreaker" / "nextpnr.log").read_text()
    listed = set(json.loads((out / MANIFEST).read_text())["files"])
    assert {
        "icebreaker/report.json",
        "icebreaker/report.txt",
        "icebreaker/top.bin",
        "ice40up5k-sg48/report.json",
    } <= listed


@pytest.mark.slow(minutes=2)
def test_hil_with_the_board_flies_the_boards_graph(tmp_path, proposed):
    """The simulated iCEBreaker (its iCE40 graph at the PLL's 24 MHz) against the host's model of the same graph:
    bit-exact past sample 35, where the iCE40 graph's truck leaves the thesis family's."""
    from click.testing import CliRunner

    from ugvhdl.cli import cli

    out = tmp_path / "h"
    args = ["hil", PROPOSED, "--simulate", "--board", "icebreaker", "--clock-hz", "24e6", "--time-limit", "4"]
    res = CliRunner().invoke(cli, [*args, "--no-plots", "--out", str(out)])
    assert res.exit_code == 3, res.output  # the time limit ends the mission early; 4 would be a divergence
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 40 and summary["bit_true_check"]["agree"]
    # ... and it is the iCE40 graph that flew: its outputs are not those of the design's own graph.
    rows = list(csv.DictReader((out / "trace.csv").open()))
    default = run_mission(build_graph(proposed), "fixed", time_limit=4.0)
    outs = [c for c in default.rows[0] if c.startswith("out_")]
    assert [[int(r[c]) for c in outs] for r in rows] != [[r[c] for c in outs] for r in default.rows]
    res = CliRunner().invoke(cli, ["hil", PROPOSED, "--simulate", "--clock-hz", "24e6"])
    assert res.exit_code == 2 and "--pins and --clock-hz describe a board build; they need --board." in res.output
