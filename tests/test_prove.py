"""``ugvhdl prove``: the RC truck's handshake and hold proved on the Verilog that ``build`` writes, and planted
faults in that Verilog caught with a counterexample from reset."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.back.prove import prove
from ugvhdl.back.verilog import controller_verilog
from ugvhdl.cli import cli
from ugvhdl.ir import build_graph
from ugvhdl.sim.replay import read_replay
from ugvhdl.spec import load_design

RC_TRUCK = Path("designs/rc_truck.yaml")


@pytest.fixture(scope="module")
def graph():
    return build_graph(load_design(RC_TRUCK), None)


def _early_done(verilog: str) -> str:
    """A broken handshake: ``done`` also rises the cycle after ``start``."""
    broken, n = re.subn(r"    done <= (\\\$\d+) ;", r"    done <= \1  | start;", verilog)
    assert n == 1
    return broken


def _vcd_vars(path: Path) -> set[str]:
    return set(re.findall(r"\$var \S+ \d+ \S+ (\S+)", path.read_text()))


def test_every_property_of_rc_truck_is_proved(tmp_path: Path, graph) -> None:
    out = tmp_path / "prove"
    result = CliRunner().invoke(cli, ["prove", str(RC_TRUCK), "-o", str(out)])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "prove.json").read_text())
    assert report["cycles_to_done"] == graph.cycles_to_done
    rows = {p["name"]: p for p in report["properties"]}
    assert list(rows) == ["handshake", "hold", "ranges", "link"]
    for row in rows.values():
        assert (row["result"], row["vcd"]) == ("proved", None)
        assert row["seconds"] > 0
    assert [rows[n]["kind"] for n in rows] == ["control", "control", "range", "link"]
    # the very Verilog build writes, and the checks generated from the schedule, not from a number
    assert (out / "rc_truck.v").read_text() == controller_verilog(graph)
    assert f"assert(done == (since == {graph.cycles_to_done}));" in (out / "handshake.sv").read_text()
    hold = (out / "hold.sv").read_text()
    for watched in ("steering", "motor_voltage", "waypoint", "speed_ctl_acc", "speed_ctl_prev"):
        assert f"hold_{watched}: assert(" in hold
    assert "  handshake: proved (depth 4, " in result.output
    assert "  hold: proved (depth 4, " in result.output
    assert re.search(
        r"  ranges: proved \(depth 4, [0-9.]+ s\); steering within \[-0.523605, 0.523605\]\n", result.output
    )


def test_another_architecture_proves_the_verilog_build_writes_for_it(tmp_path: Path) -> None:
    """The checks follow the schedule (the parallel CORDIC's cycles), on build's very Verilog."""
    n = build_graph(load_design(RC_TRUCK), None, architecture="parallel").cycles_to_done
    runner = CliRunner()
    args = ["--architecture", "parallel"]
    built = runner.invoke(cli, ["build", str(RC_TRUCK), "--no-synth", "-o", str(tmp_path / "b"), *args])
    assert built.exit_code == 0, built.output
    proved = runner.invoke(cli, ["prove", str(RC_TRUCK), "--property", "handshake", "-o", str(tmp_path / "p"), *args])
    assert proved.exit_code == 0, proved.output
    assert (tmp_path / "p" / "rc_truck.v").read_bytes() == (tmp_path / "b" / "rc_truck.v").read_bytes()
    report = json.loads((tmp_path / "p" / "prove.json").read_text())
    assert report["cycles_to_done"] == n < build_graph(load_design(RC_TRUCK), None).cycles_to_done
    assert report["properties"][0]["result"] == "proved"
    assert f"assert(done == (since == {n}));" in (tmp_path / "p" / "handshake.sv").read_text()


def test_done_one_cycle_after_start_is_a_counterexample(tmp_path: Path, graph) -> None:
    (r,) = prove(graph, tmp_path, ["handshake"], verilog=_early_done(controller_verilog(graph)))
    assert (r.name, r.result, r.vcd) == ("handshake", "failed", "handshake.vcd")
    assert r.failed_assertion in ("handshake", "lemma_control")
    names = _vcd_vars(tmp_path / "handshake.vcd")
    assert {"start", "done", "since"} <= names
    rows = json.loads((tmp_path / "prove.json").read_text())["properties"]
    assert rows[0]["result"] == "failed" and rows[0]["vcd"] == "handshake.vcd"
    # from reset: the inputs of the sample it started, as simulate --replay reads them
    assert rows[0]["trace"] == r.trace == "handshake.replay.csv"
    samples = read_replay(tmp_path / r.trace, graph)
    assert len(samples) >= 1 and set(samples[0]) == set(graph.design.inputs)


def test_an_output_that_moves_between_samples_fails_hold(tmp_path: Path, graph) -> None:
    """A broken hold: the steering register counts up whenever it is not loaded."""
    text = controller_verilog(graph)
    broken, n = re.subn(r"(\\\$\d+)  = steering;", r"\1  = steering + 32'sd1;", text)
    assert n == 1
    (r,) = prove(graph, tmp_path, ["hold"], verilog=broken)
    assert (r.result, r.failed_assertion, r.vcd) == ("failed", "hold_steering", "hold.vcd")
    assert "steering" in _vcd_vars(tmp_path / "hold.vcd")


def test_the_steering_limit_is_proved_and_one_lsb_more_is_not(tmp_path: Path, graph) -> None:
    """ranges: the interval analysis bounds the steering by the P controller's clamp (30 deg in s32.16, raw
    34315); a core whose clamp lets one LSB more through is no longer proved, and the step shows the value."""
    limit = graph.blocks["heading_ctl"].limit
    for sub in ("ok", "bad"):
        (tmp_path / sub).mkdir()
    (ok,) = prove(graph, tmp_path / "ok", ["ranges"])
    assert ok.result == "proved"
    assert ok.bounds == [{"output": "steering", "low": -limit / 2**16, "high": limit / 2**16, "raw": [-limit, limit]}]
    text = controller_verilog(graph)
    broken, n = re.subn(rf"\? 32'd{limit} :", f"? 32'd{limit + 1} :", text)
    assert n == 1
    (bad,) = prove(graph, tmp_path / "bad", ["ranges"], verilog=broken)
    # the clamp's result reaches the output registers only at the end of a sample, 164 cycles from reset, far
    # beyond the bounded check of 4: the induction step fails, from a state the lemma allows, and shows it
    assert (bad.result, bad.vcd, bad.induction_vcd) == ("bounded", None, "ranges.induction.vcd")
    assert bad.failed_assertion in ("range_steering", "range_heading_ctl_out")
    vcd = (tmp_path / "bad" / "ranges.induction.vcd").read_text()
    assert f"b{limit + 1:032b} " in vcd  # the out-of-range value, in the 32-bit register the assertion names


def test_the_link_accepts_exactly_the_good_frames_and_a_receiver_that_skips_the_crc_fails(
    tmp_path: Path, graph
) -> None:
    for sub in ("ok", "bad"):
        (tmp_path / sub).mkdir()
    (ok,) = prove(graph, tmp_path / "ok", ["link"])
    assert (ok.name, ok.kind, ok.result) == ("link", "link", "proved")
    assert ok.depth >= 2 * 16 + 4  # a whole frame of escaped bytes fits the bounded check
    text = (tmp_path / "ok" / "ugvhdl_link.v").read_text()
    head, rx_crc = text.split("module \\ugvhdl_link.rx_crc ", 1)  # the receiver's checker, not the sender's
    rx_crc, n = re.subn(r"assign match_detected = ! crc_reg;", "assign match_detected = 1'h1;", rx_crc, count=1)
    assert n == 1
    broken = head + "module \\ugvhdl_link.rx_crc " + rx_crc
    (bad,) = prove(graph, tmp_path / "bad", ["link"], link_verilog=broken)
    assert (bad.result, bad.vcd) == ("failed", "link.vcd")
    assert bad.failed_assertion == "accepts_exactly_the_good_frames"
    assert {"b_data", "frame_valid", "accept"} <= _vcd_vars(tmp_path / "bad" / "link.vcd")


def test_a_failed_property_exits_with_3_and_writes_the_report(tmp_path: Path, monkeypatch, graph) -> None:
    import ugvhdl.back.prove as module

    real = module.controller_signal_names

    def planted(g, name=None):
        text, *rest = real(g, name)
        return (_early_done(text), *rest)

    monkeypatch.setattr(module, "controller_signal_names", planted)
    out = tmp_path / "prove"
    result = CliRunner().invoke(cli, ["prove", str(RC_TRUCK), "-o", str(out), "--property", "handshake"])
    assert result.exit_code == 3, result.output
    assert "  handshake: failed (depth 4, " in result.output
    assert (out / "handshake.vcd").exists()
    assert json.loads((out / "prove.json").read_text())["properties"][0]["result"] == "failed"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--property", "links"],
            "Invalid value for '--property': 'links' is not one of 'handshake', 'hold', 'ranges', 'assert', 'pulses', "
            "'failsafe', 'mission', 'link'.",
        ),
        (
            ["--property", "mission"],
            f"Invalid value for --property: {RC_TRUCK} has no 'vehicle:' section, so no autopilot top to prove "
            "pulses, failsafe or mission of.",
        ),
        (["--depth", "0"], "Invalid value for '--depth': 0 is not in the range 1<=x<=65536."),
        (["--timeout", "0"], "Invalid value for '--timeout': 0.0 is not in the range 0<x<=86400."),
    ],
)
def test_usage_errors_exit_2(tmp_path: Path, args: list[str], message: str) -> None:
    result = CliRunner().invoke(cli, ["prove", str(RC_TRUCK), "-o", str(tmp_path / "p"), *args])
    assert result.exit_code == 2
    assert message in result.output
    assert not (tmp_path / "p").exists()


#: The true steering limit as the design states it (30 deg in s32.16: raw 34315), an assertion of the design file.
_STEERING_ASSERT = """
assert:
  steering_limit:
    expr: abs(s) <= limit
    signals: {s: steering}
    params: {limit: {value: 30 deg, format: angle}}
"""


def test_a_limit_one_lsb_too_far_fails_its_assertion_and_the_replay_shows_it(tmp_path: Path) -> None:
    # the planted fault: the heading controller saturates at 34316 / 2**16, one LSB beyond 30 deg (34315);
    # parallel: 23 cycles from start to done, so the bounded check from reset reaches the first done
    text = RC_TRUCK.read_text(encoding="utf-8")
    assert text.count("    limit: 30 deg\n") == 1
    fault = tmp_path / "fault.yaml"
    fault.write_text(text.replace("    limit: 30 deg\n", "    limit: 0.52362060546875\n") + _STEERING_ASSERT)
    out = tmp_path / "prove"
    args = ["prove", str(fault), "-o", str(out), "--architecture", "parallel", "--property", "assert"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 3, result.output
    (row,) = json.loads((out / "prove.json").read_text())["properties"]
    assert (row["name"], row["kind"], row["result"], row["depth"]) == ("assert.steering_limit", "assert", "failed", 26)
    assert row["failed_assertion"] == "assert_steering_limit"
    assert row["vcd"] == "assert_steering_limit.vcd" and row["trace"] == "assert_steering_limit.replay.csv"
    assert {"start", "since", "done", "holds", "heading_reg"} <= _vcd_vars(out / row["vcd"])
    assert (
        "always @(*) if (done) assert_steering_limit: assert(holds);" in (out / "assert_steering_limit.sv").read_text()
    )
    replay = out / row["trace"]
    assert replay.read_text().splitlines()[:3] == [
        "# ugvhdl replay 1",
        "sample,x,y,heading,velocity",
        "format,s12.4,s12.4,s32.16,s32.16",
    ]
    # played open loop, the bit-true model and the hardware show the value beyond the limit, bit for bit
    traces = {}
    for backend in ("fixed", "amaranth"):
        sim = tmp_path / backend
        result = CliRunner().invoke(
            cli, ["simulate", str(fault), "--replay", str(replay), "-b", backend, "-o", str(sim)]
        )
        assert result.exit_code == 3, result.output
        assert re.search(
            rf"^{re.escape(str(fault))}:\d+:3: assertion failed: 'steering_limit' \(line \d+\) does not hold on sample "
            r"\d+ \(t = [0-9.]+ s\): s = -?0\.523621\.$",
            result.stderr,
            re.MULTILINE,
        ), result.stderr
        traces[backend] = list(csv.DictReader((sim / "trace.csv").open()))
    raw = [c for c in traces["fixed"][0] if c.startswith(("in_", "out_", "state_"))]
    assert [[r[c] for c in raw] for r in traces["fixed"]] == [[r[c] for c in raw] for r in traces["amaranth"]]
    assert abs(int(traces["fixed"][-1]["out_steering"])) == 34316
    # the same assertion on the design as it is: proved
    good = tmp_path / "good.yaml"
    good.write_text(text + _STEERING_ASSERT)
    args = ["prove", str(good), "-o", str(tmp_path / "good"), "--architecture", "parallel", "--property", "assert"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert "  assert.steering_limit: proved (depth 4, " in result.output


AUTOPILOT = Path("examples/rc_truck_autopilot.yaml")


def test_the_autopilot_pulses_and_failsafe_are_proved_and_planted_faults_are_not(tmp_path: Path) -> None:
    g = build_graph(load_design(AUTOPILOT), None)
    for folder in ("good", "bad", "blind"):
        (tmp_path / folder).mkdir()
    pulses, failsafe = prove(g, tmp_path / "good", ["pulses", "failsafe"])
    assert (pulses.name, pulses.kind, pulses.result) == ("pulses", "autopilot", "proved")
    assert (failsafe.name, failsafe.kind, failsafe.result) == ("failsafe", "autopilot", "proved")
    lost = g.design.vehicle.receiver.lost_after
    assert (
        "always @(*) if (was_lost) hold_when_lost: assert(mode == 2);"
        in (tmp_path / "good" / "failsafe.sv").read_text()
    )
    assert f"since0 != {lost}) since0 <= since0 + 1;" in (tmp_path / "good" / "failsafe.sv").read_text()
    sv = (tmp_path / "good" / "pulses.sv").read_text()
    for label in ("steering_command", "steering_pulse", "throttle_command", "throttle_pulse"):
        assert f"{label}: assert(" in sv
    assert "cutpoint ugvhdl_autopilot/controller" in (tmp_path / "good" / "pulses.sby").read_text()
    # the planted fault: MANUAL keeps the receiver's steering pulse within 1000..2001 ticks, one too many
    text = (tmp_path / "good" / "ugvhdl_autopilot.v").read_text()
    head, sep, rest = text.partition("module \\ugvhdl_autopilot.steering_select")
    body, end, tail = rest.partition("endmodule")
    assert body.count("11'h7d0") == 1 and body.count("12'h7d0") == 1
    broken = head + sep + body.replace("11'h7d0", "11'h7d1").replace("12'h7d0", "12'h7d1") + end + tail
    (r,) = prove(g, tmp_path / "bad", ["pulses"], autopilot_verilog=broken)
    # the receiver's pulse of 2001 ticks takes 2001 ticks of 100 cycles to capture, far beyond the bounded
    # check from reset: the induction fails on the steering pulse, from a state not shown reachable
    assert (r.result, r.failed_assertion) == ("bounded", "steering_pulse")
    assert (tmp_path / "bad" / "pulses.induction.vcd").exists()
    # a capture that never reports its channel lost: from reset, the receiver is silent and the mode leaves HOLD
    silent = f"assign lost = silence == 17'h{lost:x};"
    assert text.count(silent) == 3
    (r,) = prove(g, tmp_path / "blind", ["failsafe"], autopilot_verilog=text.replace(silent, "assign lost = 1'h0;"))
    assert (r.result, r.failed_assertion, r.vcd, r.trace) == ("failed", "hold_when_lost", "failsafe.vcd", None)


def test_the_mission_ram_is_not_written_in_auto_and_a_loader_that_ignores_the_mode_fails(tmp_path: Path) -> None:
    from ugvhdl.back.prove import _vcd_steps

    g = build_graph(load_design(AUTOPILOT), None)
    for folder in ("good", "blind", "own"):
        (tmp_path / folder).mkdir()
    (ok,) = prove(g, tmp_path / "good", ["mission"])
    assert (ok.name, ok.kind, ok.result, ok.vcd) == ("mission", "autopilot", "proved", None)
    sv = (tmp_path / "good" / "mission.sv").read_text()
    assert "if (we) planner_bank_not_written: assert(addr[6] != bank);" in sv  # 64 waypoints a bank: bit 6
    assert "if (restart) no_restart_in_auto: assert(mode != 1);" in sv
    assert "if (past && bank != prev_bank) no_switch_in_auto: assert(!prev_auto);" in sv
    sby = (tmp_path / "good" / "mission.sby").read_text()
    for cut in ("controller", "link", "rc_steering", "rc_throttle", "rc_mode"):
        assert f"cutpoint ugvhdl_autopilot/{cut}\n" in sby
    assert "cutpoint ugvhdl_autopilot/mission" not in sby and "cutpoint ugvhdl_autopilot/mode" not in sby
    text = (tmp_path / "good" / "ugvhdl_autopilot.v").read_text()
    head, sep, rest = text.partition("module \\ugvhdl_autopilot.mission ")
    loader, end, tail = rest.partition("endmodule")
    # the planted fault: a loader that ignores the mode, taking uploads in AUTO
    refuse = "end else if (refuse) begin"
    assert loader.count(refuse) > 0
    blind = head + sep + loader.replace(refuse, "end else if (1'h0) begin") + end + tail
    (r,) = prove(g, tmp_path / "blind", ["mission"], autopilot_verilog=blind)
    # from reset: AUTO, then an upload whose END restarts the core in AUTO (the bank switches the cycle after)
    assert (r.result, r.failed_assertion, r.vcd, r.trace) == ("failed", "no_restart_in_auto", "mission.vcd", None)
    steps = _vcd_steps(tmp_path / "blind" / "mission.vcd", {"mode", "restart"})
    assert steps[-1] == {"mode": "01", "restart": "1"}
    # a loader that writes the bank the planner reads
    own, n = re.subn(r"(planner_waypoints_addr = \{ )\\\$\d+ (, due)", r"\1planner_waypoints_bank \2", loader)
    assert n == 1
    (r,) = prove(g, tmp_path / "own", ["mission"], autopilot_verilog=head + sep + own + end + tail)
    assert (r.result, r.failed_assertion, r.vcd) == ("failed", "planner_bank_not_written", "mission.vcd")


def test_the_autopilot_link_takes_exactly_the_good_mission_frames_and_one_that_skips_their_crc_fails(
    tmp_path: Path,
) -> None:
    g = build_graph(load_design(AUTOPILOT), None)
    for sub in ("ok", "bad"):
        (tmp_path / sub).mkdir()
    (ok,) = prove(g, tmp_path / "ok", ["link"])
    assert (ok.name, ok.kind, ok.result, ok.vcd) == ("link", "link", "proved", None)
    assert ok.depth >= 2 * 16 + 4 + 2  # FLAG ESC KIND and the longer kind's escaped body fit the bounded check
    sv = (tmp_path / "ok" / "link.sv").read_text()
    assert "if (b_data == 8'h4d) m_kind <= 1; else m_in <= 0;  // another kind: skipped" in sv
    assert "accepts_exactly_the_good_missions: assert(mission_valid == accept2);" in sv
    text = (tmp_path / "ok" / "ugvhdl_link.v").read_text()
    # the planted fault: the mission frames' CRC check always matches (the first kind's stays as it is)
    broken, n = text, 0
    for port in ("mission_valid", "mission_seq", "mission_rx"):
        (nxt,) = re.findall(rf"^    {port} <= (\\\$\d+) ;$", text, re.MULTILINE)
        for block in re.findall(r"  always @\* begin\n.*?\n  end\n", text, re.DOTALL):
            if f"    {nxt}  = " in block and "match_detected" in block:
                broken = broken.replace(block, block.replace("if (match_detected)", "if (1'h1)"))
                n += 1
    assert n == 3
    (bad,) = prove(g, tmp_path / "bad", ["link"], link_verilog=broken)
    assert (bad.result, bad.vcd, bad.trace) == ("failed", "link.vcd", None)
    assert bad.failed_assertion == "accepts_exactly_the_good_missions"
    assert {"b_data", "mission_valid", "accept2"} <= _vcd_vars(tmp_path / "bad" / "link.vcd")
