"""The design file's assertions (``assert:``): checked by ``check`` at their line and column, on every sample of
the bit-true backends in ``simulate``, and the replay files that ``simulate --replay`` plays open loop."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.ir import build_graph
from ugvhdl.sim.replay import format_replay, read_replay, run_replay
from ugvhdl.spec import load_design

RC_TRUCK = Path("designs/rc_truck.yaml")
MARK = "§"
#: The RC truck's steering limit as the p controller quantises it: 30 deg in s32.16 is raw 34315.
LIMIT = "limit: {value: 30 deg, format: angle}"


def _design(tmp_path: Path, section: str, name: str = "asserted.yaml") -> tuple[Path, list[str]]:
    """rc_truck with ``section`` appended (an ``assert:``), and the ``file:line:col`` of each ``§`` in it."""
    text = RC_TRUCK.read_text(encoding="utf-8") + "\n" + section
    path = tmp_path / name
    locs = []
    while MARK in text:
        i = text.index(MARK)
        text = text[:i] + text[i + 1 :]
        line = text.count("\n", 0, i) + 1
        locs.append(f"{path}:{line}:{i - (text.rfind(chr(10), 0, i) + 1) + 1}")
    path.write_text(text, encoding="utf-8")
    return path, locs


GOOD = f"""assert:
  steering_limit:
    expr: abs(s) <= limit
    signals: {{s: steering}}
    params: {{{LIMIT}}}
  integrator:
    expr: abs(acc) < 4096 and i <= 5
    signals: {{acc: speed_ctl.acc, i: planner.index}}
"""


def test_assertions_that_hold_pass_check_and_a_whole_mission(tmp_path: Path) -> None:
    path, _ = _design(tmp_path, GOOD)
    assert CliRunner().invoke(cli, ["check", str(path)]).exit_code == 0
    g = build_graph(load_design(path))
    assert [a.name for a in g.assertions] == ["steering_limit", "integrator"]
    assert g.assertions[1].signals["acc"][:2] == ("speed_ctl.acc", True)
    out = tmp_path / "run"
    result = CliRunner().invoke(cli, ["simulate", str(path), "-b", "fixed", "-o", str(out), "--no-plots"])
    assert result.exit_code == 0, result.output
    assert json.loads((out / "summary.json").read_text())["assertions_failed"] == []


def test_every_mistake_of_the_section_at_its_line_and_column(tmp_path: Path) -> None:
    path, at = _design(
        tmp_path,
        """assert:
  wide:
    expr: §s + 1
    signals: {s: steering}
  names:
    expr: abs(§q) <= §lmt
    signals: {s: §steerin, t: §speed_ctl.ac}
    params: {limit: 30 deg}
""",
    )
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"{at[0]}: error: assertion 'wide' must be a condition (a comparison, 'and', 'or' or 'not': one bit), but "
        "'s + 1' is s33.16.",
        f"{at[3]}: error: signal 's' of assertion 'names' names 'steerin', which is no input, output, block output "
        "or state register of the design; did you mean 'steering'?",
        f"{at[4]}: error: signal 't' of assertion 'names' names 'speed_ctl.ac', which is no input, output, block "
        "output or state register of the design; did you mean 'speed_ctl.acc'?",
        "3 errors found.",
    ]
    # once the signals exist, the expression's own names
    path, at = _design(
        tmp_path,
        """assert:
  names:
    expr: abs(q) <= lmt
    signals: {s: steering}
    params: {limit: 30 deg}
  syntax:
    expr: §abs(s) <=
    signals: {s: steering}
""",
        "second.yaml",
    )
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.stderr.splitlines() == [
        f"{at[0]}: error: 'expr' of assertion 'syntax' cannot be read: invalid syntax.",
        "1 error found.",
    ]
    path, at = _design(
        tmp_path,
        """assert:
  names:
    expr: abs(q) <= lmt
    signals: {s: §steering}
    params: {limit: 30 deg, s: 1}
  typo:
    expr: s > 0
    signals: {s: steering}
    §parms: {}
""",
        "third.yaml",
    )
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.stderr.splitlines() == [
        f"{at[0]}: error: 's' is both a signal and a parameter of assertion 'names'; give them two names.",
        f"{at[1]}: error: unknown key 'parms' in assertion 'typo'; did you mean 'params'?",
        "2 errors found.",
    ]


def test_expression_names_are_located(tmp_path: Path) -> None:
    path, at = _design(
        tmp_path,
        """assert:
  names:
    expr: abs(§q) <= §lmt
    signals: {s: steering}
    params: {limit: 30 deg}
""",
    )
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.stderr.splitlines() == [
        f"{at[0]}: error: 'q' is not a signal or parameter of assertion 'names'.",
        f"{at[1]}: error: 'lmt' is not a signal or parameter of assertion 'names'; did you mean 'limit'?",
        "2 errors found.",
    ]


def test_an_assertion_that_fails_in_a_mission_is_reported_with_its_sample(tmp_path: Path) -> None:
    # the steering saturates at -30 deg on the first sample of the star mission (raw -34315)
    path, at = _design(
        tmp_path,
        f"""assert:
  steering_limit:
    expr: abs(s) <= limit
    signals: {{s: steering}}
    params: {{{LIMIT}}}
  §gentle:
    expr: abs(s) < 0.25
    signals: {{s: steering}}
""",
    )
    for backend in ("fixed", "amaranth"):
        out = tmp_path / backend
        args = ["simulate", str(path), "-b", backend, "-o", str(out), "--no-plots", "--time-limit", "0.3"]
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 3, result.output
        assert result.stderr.splitlines() == [
            f"{at[0]}: assertion failed: 'gentle' (line {at[0].split(':')[1]}) does not hold on sample 0 (t = 0 s): "
            "s = -0.523605."
        ]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["assertions_failed"] == [
            {"name": "gentle", "line": int(at[0].split(":")[1]), "sample": 0, "values": {"s": -34315 / 2**16}}
        ]
        rows = list(csv.DictReader((out / "trace.csv").open()))
        assert rows[0]["out_steering"] == "-34315"


def test_a_replay_file_round_trips_and_plays_bit_for_bit(tmp_path: Path) -> None:
    g = build_graph(load_design(RC_TRUCK))
    samples = [
        {"x": 723, "y": -111, "heading": -236448, "velocity": 0},
        {"x": -2048, "y": 2047, "heading": 2**31 - 1, "velocity": -(2**31)},
    ]
    path = tmp_path / "r.csv"
    path.write_text(format_replay(g, samples))
    assert read_replay(path, g) == samples
    fixed, hw = (run_replay(g, b, samples) for b in ("fixed", "amaranth"))
    raw = [c for c in fixed.rows[0] if c.startswith(("in_", "out_", "state_"))]
    assert [[r[c] for c in raw] for r in fixed.rows] == [[r[c] for c in raw] for r in hw.rows]
    assert [r["in_heading"] for r in fixed.rows] == [-236448, 2**31 - 1]
    assert hw.model_check is not None and hw.model_check["agree"]


def test_a_malformed_replay_file_is_reported_at_its_lines_and_columns(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(
        "# ugvhdl replay 1\n"
        "sample,x,y,heading,velocity\n"
        "format,s12.4,s12.4,s32.16,s32.16\n"
        "0,1,2,3,4\n"
        "2,1,2,3,4\n"
        "2,5000,2,x3,4\n"
        "3,1,2\n"
    )
    result = CliRunner().invoke(cli, ["simulate", str(RC_TRUCK), "--replay", str(path), "-o", str(tmp_path / "o")])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"{path}:5:1: error: the samples are numbered from 0 in order; this row is sample 1, not 2.",
        f"{path}:6:3: error: 5000 in column 'x' is outside its format s12.4 (-2048 to 2047).",
        f"{path}:6:10: error: 'x3' in column 'heading' is not a whole number.",
        f"{path}:7:1: error: the row has 3 values, but the file has 5 columns.",
        "4 errors found.",
    ]
    assert not (tmp_path / "o").exists()
    path.write_text("# ugvhdl replay 1\nsample,x,y,speed,velocity\nformat,s12.4,s12.4,s32.8,s32.16\n")
    result = CliRunner().invoke(cli, ["simulate", str(RC_TRUCK), "--replay", str(path), "-o", str(tmp_path / "o")])
    assert result.stderr.splitlines() == [
        f"{path}:2:1: error: the replay file has no column for the input heading.",
        f"{path}:2:12: error: the column 'speed' is no input of the design 'rc_truck'; its inputs are x, y, heading, "
        "velocity.",
        "2 errors found.",
    ]
    path.write_text("sample,x\n")
    result = CliRunner().invoke(cli, ["simulate", str(RC_TRUCK), "--replay", str(path), "-o", str(tmp_path / "o")])
    assert result.stderr.splitlines() == [
        f"{path}:1:1: error: a replay file starts with the line '# ugvhdl replay 1' (the format and its version), "
        "not 'sample,x'.",
        "1 error found.",
    ]
