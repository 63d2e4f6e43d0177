"""The cases a hostile user found beyond issue 11's list: each a message and an exit code, never a traceback, a
silent default or a wrong exit code."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import ugvhdl.cli
from ugvhdl.cli import cli

DESIGN = str(Path(__file__).parent.parent / "designs" / "rc_truck.yaml")
DEEP = "/".join(["a" * 200] * 25)  # 5024 bytes: longer than a path may be (4095)


def _run(*args: str):
    return CliRunner().invoke(cli, list(args))


@pytest.mark.parametrize(
    "command",
    [
        ("build", DESIGN, "--no-synth"),
        ("simulate", DESIGN, "--time-limit", "0.2", "--no-plots"),
        ("montecarlo", DESIGN, "-n", "2", "--time-limit", "0.2", "--no-plots"),
    ],
)
def test_an_output_path_too_long_is_a_message(tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    res = _run(*command, "-o", DEEP)
    assert res.exit_code == 1, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert res.stderr == (
        f"Error: cannot write {DEEP[:100]}...{DEEP[-60:]}: the path has 5024 bytes; a path may have at most 4095.\n"
    )
    assert list(tmp_path.iterdir()) == []


def test_a_vcd_path_too_long_is_a_usage_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = _run("simulate", DESIGN, "-b", "amaranth", "--vcd", DEEP + "/w.vcd", "-o", "out")
    assert res.exit_code == 2, res.output
    assert res.stderr.endswith(
        f"Error: Invalid value for --vcd: cannot write {DEEP[:100]}...{(DEEP + '/w.vcd')[-60:]}: the path has "
        "5030 bytes; a path may have at most 4095.\n"
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["simulate", "build", "hil", "montecarlo", "wordlength"])
def test_an_empty_output_folder_name_is_refused(tmp_path, monkeypatch, command):
    """``-o "$OUT"`` with an unset variable wrote into the default folder as if nothing had been given."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(ugvhdl.cli, "_load", lambda *_: pytest.fail("the command started working"))
    res = _run(command, "d.yaml", "-o", "")
    assert res.exit_code == 2, res.output
    assert res.stderr.endswith("Error: Invalid value for '--out' / '-o': the folder name is empty; name a folder.\n")
    assert list(tmp_path.iterdir()) == []


def test_compare_refuses_an_empty_output_folder_name(tmp_path):
    res = _run("compare", str(tmp_path), str(tmp_path), "-o", "")
    assert res.exit_code == 2, res.output
    assert res.stderr.endswith("Error: Invalid value for '--out' / '-o': the folder name is empty; name a folder.\n")


def _design_with(tmp_path: Path, old: str, new: str) -> Path:
    text = Path(DESIGN).read_text()
    assert old in text
    path = tmp_path / "d.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_a_start_outside_the_position_format_is_a_located_warning(tmp_path):
    """The gateway saturates x = 500 to 127.9 m: the controller steers toward a truck that is not there."""
    path = _design_with(tmp_path, "initial: {x: 0.0, y: 0.0,", "initial: {x: 500.0, y: -200.0,")
    res = _run("check", str(path))
    assert res.exit_code == 0, res.output
    warn = "the truck starts at {} = {}, outside the format of input '{}', 'position' (s12.4): -128 to 127.938; "
    assert res.stderr.splitlines() == [
        f"{path}:32:16: warning: " + warn.format("x", 500, "x") + "the controller reads 127.938 until the truck "
        "is back in range.",
        f"{path}:32:26: warning: " + warn.format("y", -200, "y") + "the controller reads -128 until the truck is "
        "back in range.",
    ]


def test_a_start_outside_a_wrapping_input_says_it_wraps(tmp_path):
    path = _design_with(tmp_path, "  velocity: {format: control}", "  velocity: {format: s8.4, overflow: wrap}")
    path.write_text(path.read_text().replace("velocity: 0.0}", "velocity: 9.0}"))
    res = _run("check", str(path))
    assert res.exit_code == 0, res.output
    assert res.stderr == (
        f"{path}:32:53: warning: the truck starts at velocity = 9, outside the format of input 'velocity', s8.4: "
        "-8 to 7.9375; the controller reads a wrapped value until the truck is back in range.\n"
    )


def test_the_design_start_inside_its_formats_warns_nothing():
    res = _run("check", DESIGN)
    assert res.exit_code == 0 and res.stderr == ""


def test_a_trace_with_a_byte_order_mark_is_compared(tmp_path):
    """An editor that saves trace.csv with a BOM made compare say the header had no column 'sample'."""
    a = tmp_path / "a"
    res = _run("simulate", DESIGN, "-b", "fixed", "--time-limit", "1", "--no-plots", "-o", str(a))
    assert res.exit_code == 3, res.output
    b = tmp_path / "b"
    shutil.copytree(a, b)
    (b / "trace.csv").write_bytes(b"\xef\xbb\xbf" + (a / "trace.csv").read_bytes())
    res = _run("compare", str(a), str(b), "-o", str(tmp_path / "c"))
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "c" / "compare.json").read_text())["bit_exact"] is True


def test_sigterm_caught_by_a_campaign_exits_143(tmp_path, monkeypatch):
    """montecarlo (and wordlength) catch the interruption to write what they have; after SIGTERM the exit code
    must still be 143, as documented, not Ctrl-C's 130."""
    import ugvhdl.montecarlo

    def killed(*_a, **_k):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises in here
        pytest.fail("SIGTERM was not handled")

    monkeypatch.setattr(ugvhdl.montecarlo, "run_campaign", killed)
    monkeypatch.setattr(ugvhdl.cli, "_SIGTERM_SEEN", False)
    old = signal.signal(signal.SIGTERM, ugvhdl.cli._on_sigterm)
    try:
        res = _run("montecarlo", DESIGN, "-n", "2", "-o", str(tmp_path / "mc"))
    finally:
        signal.signal(signal.SIGTERM, old)
    assert res.exit_code == 143, res.output
    assert res.stderr == "montecarlo: interrupted before any run finished; nothing written.\n"
    assert list(tmp_path.iterdir()) == []


def test_a_broken_pipe_is_no_traceback(tmp_path):
    """``ugvhdl check D | head -0``: the reader is gone before the summary is written."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent))
    p = subprocess.Popen(
        [sys.executable, "-m", "ugvhdl", "check", DESIGN],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        cwd=Path(__file__).parent.parent,
    )
    p.stdout.close()  # head -0
    err = p.stderr.read().decode()
    p.wait(60)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert p.returncode == 1


def _simulate_vcd(tmp_path: Path, vcd: str, out: str = "out"):
    return _run("simulate", DESIGN, "-b", "amaranth", "--time-limit", "0.2", "--no-plots", "--vcd", vcd, "-o", out)


def test_a_vcd_onto_a_device_or_pipe_never_replaces_it(tmp_path):
    """The VCD is written by renaming a new file over the old: ``--vcd /dev/null`` (as root) replaced /dev/null
    itself with a regular file. Tested on a FIFO, which the old code replaced the same way."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    res = _simulate_vcd(tmp_path, str(fifo), str(tmp_path / "out"))
    assert res.exit_code == 2, res.output
    assert res.stderr.endswith(
        f"Error: Invalid value for --vcd: cannot write {fifo}: it is a named pipe (FIFO), which ugvhdl does not "
        "replace; name a file.\n"
    )
    assert fifo.is_fifo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


def test_a_vcd_device_is_refused_before_any_work():
    from ugvhdl._files import OutputError, check_file_target

    with pytest.raises(OutputError) as exc:
        check_file_target(Path(os.devnull))
    assert str(exc.value) == (
        f"cannot write {os.devnull}: it is a character device, which ugvhdl does not replace; name a file."
    )


@pytest.mark.parametrize("name", ["trace.csv", "summary.json"])
def test_a_vcd_in_the_place_of_a_run_file_is_refused(tmp_path, monkeypatch, name):
    """``--vcd OUT/trace.csv -o OUT``: the run's trace silently replaced the VCD the user asked for."""
    monkeypatch.chdir(tmp_path)
    res = _simulate_vcd(tmp_path, f"out/{name}")
    assert res.exit_code == 2, res.output
    assert res.stderr.endswith(
        f"Error: Invalid value for --vcd: 'out/{name}' is the place of the run's own {name}; name another file.\n"
    )
    assert list(tmp_path.iterdir()) == []


def test_a_vcd_in_the_place_of_the_manifest_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = _simulate_vcd(tmp_path, "out/.ugvhdl-output.json")
    assert res.exit_code == 2, res.output
    assert res.stderr.endswith(
        "Error: Invalid value for --vcd: 'out/.ugvhdl-output.json' is the output folder's manifest; name another "
        "file.\n"
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "vary, reach",
    [
        ("x0=N(0,1e300)", "'N(0,1e300)' lets 'x0' reach -6e+300 (within 6 standard deviations)"),
        ("y0=U(-200,0)", "'U(-200,0)' lets 'y0' reach -200"),
    ],
)
def test_a_start_the_controller_cannot_sense_is_a_usage_error(tmp_path, vary, reach):
    """x0=N(0,1e300) flew, overflowed the distances to inf and ended in a traceback of the histogram plot."""
    res = _run("montecarlo", DESIGN, "-n", "2", "--time-limit", "1", "-o", str(tmp_path / "mc"), "--vary", vary)
    assert res.exit_code == 2, res.output
    state = vary[0]
    assert res.stderr.endswith(
        f"Error: Invalid value for --vary: {reach}, outside the format of input '{state}', 'position' (s12.4): "
        "-128 to 127.938; the controller could not sense such a start.\n"
    )
    assert list(tmp_path.iterdir()) == []


def test_a_design_start_distribution_the_controller_cannot_sense_is_a_located_error(tmp_path):
    path = tmp_path / "d.yaml"
    path.write_text(Path(DESIGN).read_text() + "uncertainty:\n  x0: N(0, 1e300)\n")
    res = _run("check", str(path))
    assert res.exit_code == 1, res.output
    assert res.stderr == (
        f"{path}:112:7: error: 'uncertainty.x0': 'N(0, 1e300)' lets 'x0' reach -6e+300 (within 6 standard "
        "deviations), outside the format of input 'x', 'position' (s12.4): -128 to 127.938; the controller could "
        "not sense such a start.\n1 error found.\n"
    )


def test_a_command_started_with_stderr_closed_still_runs(tmp_path):
    """``ugvhdl simulate D 2>&-``: sys.stderr is None, and the status line crashed on ``None.isatty()``."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent))
    out = tmp_path / "out"
    p = subprocess.run(
        [
            "sh",
            "-c",
            'exec "$0" -m ugvhdl simulate "$1" --time-limit 1 --no-plots -o "$2" 2>&-',
            sys.executable,
            DESIGN,
            str(out),
        ],
        env=env,
        stdout=subprocess.PIPE,
        timeout=120,
    )
    assert p.returncode == 3, p.stdout  # the mission is not completed in 1 s
    assert p.stdout.decode().startswith("star [float]: NOT completed: 0/6 waypoints in 1.0 s simulated")
    assert (out / "trace.csv").is_file()


def test_an_input_no_block_reads_is_a_located_warning(tmp_path):
    """``dy = y_sp - x`` by a slip of the pen: the controller never reads y, and check said ok."""
    path = _design_with(tmp_path, "    inputs: {x: x, y: y}", "    inputs: {x: x, y: x}")
    path.write_text(path.read_text().replace("inputs: {a: planner.y_sp, b: y}", "inputs: {a: planner.y_sp, b: x}"))
    res = _run("check", str(path))
    assert res.exit_code == 0, res.output
    assert res.stderr == f"{path}:49:3: warning: input 'y' is read by no block or output; the controller ignores it.\n"


def test_a_block_that_drives_nothing_is_a_located_warning(tmp_path):
    path = _design_with(
        tmp_path,
        "  motor_voltage: {from: speed_ctl, format: control}",
        "  motor_voltage: {from: velocity, format: control}",
    )
    res = _run("check", str(path))
    assert res.exit_code == 0, res.output
    assert res.stderr == (
        f"{path}:104:5: warning: block 'speed_ctl' drives no block and no output; its result is not used.\n"
    )
