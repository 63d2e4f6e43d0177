"""``ugvhdl check DESIGN``: exit 0 and a summary, or every error as file:line:col, exit 1, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli

RC_TRUCK = Path("designs/rc_truck.yaml")
UGVHDL = Path(sys.executable).parent / "ugvhdl"  # the console script of the venv running the tests


def _broken(tmp_path: Path) -> tuple[Path, list[str]]:
    """rc_truck with three mistakes, and the lines ``check`` must print for them."""
    text = RC_TRUCK.read_text(encoding="utf-8")
    text = text.replace("clock_hz: 100_000_000", "clock_hz: 100e6")
    text = text.replace("type: atan2", "type: atan")
    text = text.replace("inputs: {a: planner.x_sp, b: x}", "inputs: {a: planner, b: x}")
    path = tmp_path / "broken.yaml"
    path.write_text(text, encoding="utf-8")
    lines = text.splitlines()

    def at(needle: str, skip: int = 0) -> str:
        (i,) = [k for k, line in enumerate(lines) if needle in line]
        return f"{path}:{i + 1}:{lines[i].index(needle) + skip + 1}"

    return path, [
        f"{at('100e6')}: error: 'clock_hz' must be a number, not the text '100e6'; YAML 1.1 reads 100e6 as text, "
        "so write it as 100.0e+6.",
        f"{at('planner, b: x')}: error: input 'a' of block 'dx' is connected to block 'planner', which has several "
        "outputs; name one: 'planner.x_sp', 'planner.y_sp', 'planner.index', 'planner.arrived', "
        "'planner.x_from' or 'planner.y_from'.",
        f"{at('type: atan', 6)}: error: block 'bearing' has the unknown type 'atan'; did you mean 'atan2'?",
        "3 errors found.",
    ]


def test_good_design_exits_0():
    result = CliRunner().invoke(cli, ["check", str(RC_TRUCK)])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"{RC_TRUCK}: ok: 10 blocks, static latency ")
    assert "  mission star: 6 waypoints\n" in result.stdout
    assert "  mission double_loop: 17 waypoints\n" in result.stdout
    assert result.stderr == ""


def test_every_error_printed_in_file_order(tmp_path):
    path, expected = _broken(tmp_path)
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == expected
    assert result.stdout == ""
    assert result.exception is None or isinstance(result.exception, SystemExit)


def test_graph_errors_are_printed_too(tmp_path):
    text = RC_TRUCK.read_text(encoding="utf-8").replace("inputs: {y: dy, x: dx}", "inputs: {y: heading_error, x: dx}")
    path = tmp_path / "loop.yaml"
    path.write_text(text, encoding="utf-8")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "{y: heading_error, x: dx}" in s)
    col = text.splitlines()[line - 1].index("heading_error") + 1
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"{path}:{line}:{col}: error: combinational loop through the blocks heading_error -> bearing -> "
        "heading_error; connections may form a loop only through an output that holds state from the previous "
        "sample (a delay, an integrator with integration: forward), and this one passes through none.",
        "1 error found.",
    ]


def test_nonexistent_file():
    result = CliRunner().invoke(cli, ["check", "designs/no_such_design.yaml"])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        "error: the design file 'designs/no_such_design.yaml' does not exist.",
        "1 error found.",
    ]


def test_subprocess_has_no_traceback(tmp_path):
    path, expected = _broken(tmp_path)
    bad = subprocess.run([str(UGVHDL), "check", str(path)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1
    assert bad.stderr.splitlines() == expected
    assert "Traceback" not in bad.stderr + bad.stdout
    good = subprocess.run([str(UGVHDL), "check", str(RC_TRUCK)], capture_output=True, text=True, timeout=120)
    assert good.returncode == 0, good.stderr
    assert good.stdout.startswith(f"{RC_TRUCK}: ok: ")
    missing = subprocess.run([str(UGVHDL), "check", str(tmp_path / "nope.yaml")], capture_output=True, text=True)
    assert missing.returncode == 1
    assert f"error: the design file '{tmp_path / 'nope.yaml'}' does not exist." in missing.stderr
    assert "Traceback" not in missing.stderr


def _variant(tmp_path: Path, old: str, new: str) -> tuple[Path, str]:
    """rc_truck with ``old`` replaced by ``new``, and the ``file:line:col`` of the ``§`` that marks a place in it."""
    text = RC_TRUCK.read_text(encoding="utf-8")
    assert text.count(old) == 1
    text = text.replace(old, new)
    i = text.index("§")
    text = text.replace("§", "")
    path = tmp_path / "variant.yaml"
    path.write_text(text, encoding="utf-8")
    return path, f"{path}:{text.count(chr(10), 0, i) + 1}:{i - text.rfind(chr(10), 0, i)}"


_TINY = """\
ugvhdl: 1
name: {name}
clock_hz: 1_000_000
sample_period: 0.001
plant:
  model: rc_truck
  params: {{R: 0.5, L: 0.001, Kt: 1.5, Kv: 2.0, B: 3.0, J: 0.05, N: 1.0, r: 0.05, M: 1.2, wheelbase: 0.33,
           steer_limit: 30 deg}}
missions:
  here: {{x: [1], y: [1]}}
inputs: {{x: {{format: s8.4}}, y: {{format: s8.4}}, heading: {{format: s8.4}}, velocity: {{format: s8.4}}}}
outputs:
  steering: {{from: steer, format: s8.4}}
  motor_voltage: {{from: volts, format: s8.4}}
blocks:
  - {{name: steer, type: sub, inputs: {{a: heading, b: x}}, format: s8.4}}
  - {{name: volts, type: add, inputs: {{a: velocity, b: y}}, format: s8.4}}
"""


def test_a_library_cell_as_design_name_is_a_check_error_because_yosys_loses_the_module(tmp_path):
    from ugvhdl.back import SynthesisError, synthesize
    from ugvhdl.back.verilog import controller_verilog
    from ugvhdl.ir import build_graph
    from ugvhdl.spec import parse_design_text

    path = tmp_path / "fdre.yaml"
    path.write_text(_TINY.format(name="FDRE"), encoding="utf-8")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"{path}:2:7: error: the design name 'FDRE' is taken by a cell of the Xilinx library: the Verilog top module "
        "is named after the design, and yosys would take the library cell in its place; choose another name.",
        "1 error found.",
    ]
    # What the check prevents: the same core under that name, synthesised as a build would, loses its module.
    graph = build_graph(parse_design_text(_TINY.format(name="tiny"), "tiny.yaml"))
    with pytest.raises(SynthesisError, match=r"yosys wrote no module 'FDRE' to pre.json; modules: \[\]\."):
        synthesize(controller_verilog(graph, "FDRE"), "FDRE", "xc2vp")


def test_a_warning_is_printed_once_and_keeps_exit_0(tmp_path):
    path, loc = _variant(tmp_path, "kp: 0.15", "kp: §1.0e-30")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [  # two missions, one warning
        f"{loc}: warning: block 'speed_ctl' (pi_controller): its kp 1e-30 quantises to 0 in s18.17 (steps of "
        "7.62939e-06): none of it is left."
    ]
    assert result.stdout.startswith(f"{path}: ok: 10 blocks")


def test_a_zero_threshold_is_an_error_at_its_line(tmp_path):
    path, loc = _variant(tmp_path, "threshold: 1.0 ", "threshold: §0.03 ")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"{loc}: error: block 'planner' (mission_planner): its threshold² "
        "0.0009 quantises to 0 in s27.8 (steps of 0.00390625), so no waypoint is ever reached.",
        "1 error found.",
    ]


def test_check_says_which_per_sample_ki_it_used(tmp_path):
    path, loc = _variant(tmp_path, "ki: 0.002 ", "ki: §0.02 /s ")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    assert result.stdout.splitlines()[-1] == (
        f"{loc}: note: block 'speed_ctl' (pi_controller): its ki 0.02 /s is 0.002 per "
        "sample (times the sample period of 0.1 s), quantised to 0.0019989 in s18.17."
    )


def test_simulate_prints_the_warnings_too(tmp_path):
    path, loc = _variant(tmp_path, "    value: 5.0 ", "    value: §1.0e-6 ")
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli, ["simulate", str(path), "-b", "fixed", "--time-limit", "0.3", "--no-plots", "-o", str(out)]
    )
    assert result.exit_code == 3, result.output  # not completed in 0.3 s
    assert result.stderr.splitlines()[0] == (
        f"{loc}: warning: block 'speed_setpoint' (constant): "
        "its value 1e-06 quantises to 0 in s32.16 (steps of 1.52588e-05): none of it is left."
    )
