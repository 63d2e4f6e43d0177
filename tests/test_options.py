"""Hostile values on the command line and hostile input files: a usage error (exit code 2) naming the accepted
range, or a file error (exit code 1), before any work starts and without writing anything; never a traceback,
never a hang. And a NaN can never pass a tolerance."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import click
import numpy as np
import pytest
from click.testing import CliRunner

import ugvhdl._options
import ugvhdl.cli
from ugvhdl.cli import cli
from ugvhdl.hil import HilBackend, HilError
from ugvhdl.ir import build_graph
from ugvhdl.rtl.uart import baud_divisor
from ugvhdl.spec import load_design
from ugvhdl.wordlength import SearchConfig
from ugvhdl.wordlength.evaluate import _Tracked, within
from ugvhdl.wordlength.ranges import int_bits_for

DESIGN = "designs/rc_truck.yaml"


@pytest.fixture
def no_work(monkeypatch):
    """Loading the design is the first step of every command: it must not be reached."""

    def refuse(*_a, **_k):
        raise AssertionError("the command started working")

    monkeypatch.setattr(ugvhdl.cli, "_load", refuse)


def _error_line(result) -> str:
    assert "Traceback" not in result.output
    return result.output.strip().splitlines()[-1]


SIMULATE = ["simulate", DESIGN]
HIL_SIM = ["hil", DESIGN, "--simulate"]
HIL = ["hil", DESIGN, "--port", "/dev/null"]
BUILD = ["build", DESIGN, "--no-synth"]
WORDLENGTH = ["wordlength", DESIGN]
MONTECARLO = ["montecarlo", DESIGN]
PROVE = ["prove", DESIGN]
TIME, BAUD, TIMEOUT = "0<x<=86400", "300<=x<=12000000", "0<x<=60"
BOARD_BUILD = [*BUILD, "--board", "icebreaker"]
HIL_BOARD = [*HIL_SIM, "--board", "icebreaker"]
CLOCK = "1000000<=x<=1000000000"


def nonfinite(value: str, rng: str) -> str:
    return f"{value} is not a finite number in the range {rng}."


def outside(value: str, rng: str) -> str:
    return f"{value} is not in the range {rng}."


def not_an_address(value: str) -> str:
    return f"'{value}' is not an address such as tcp://HOST:8786 (a port from 1 to 65535)."


# (command, option, value, the message after "Error: Invalid value for 'OPTION': ")
OPTION_CASES = [
    (SIMULATE, "--time-limit", "nan", nonfinite("nan", TIME)),
    (SIMULATE, "--time-limit", "inf", nonfinite("inf", TIME)),
    (SIMULATE, "--time-limit", "0", outside("0.0", TIME)),
    (SIMULATE, "--time-limit", "1e308", outside("1e+308", TIME)),
    (SIMULATE, "--time-limit", "abc", "'abc' is not a valid float."),
    (HIL_SIM, "--baud", "inf", nonfinite("inf", BAUD)),
    (HIL_SIM, "--baud", "nan", nonfinite("nan", BAUD)),
    (HIL_SIM, "--baud", "1e12", outside("1000000000000.0", BAUD)),
    (HIL_SIM, "--baud", "-9600", outside("-9600.0", BAUD)),
    (HIL_SIM, "--time-limit", "-inf", nonfinite("-inf", TIME)),
    (HIL, "--timeout", "nan", nonfinite("nan", TIMEOUT)),
    (HIL, "--timeout", "0", outside("0.0", TIMEOUT)),
    (HIL, "--retries", "-1", outside("-1", "0<=x<=1000")),
    (HIL, "--retries", str(10**30), outside(str(10**30), "0<=x<=1000")),
    (BUILD, "--paths", "-1", outside("-1", "0<=x<=1000")),
    (PROVE, "--timeout", "nan", nonfinite("nan", "0<x<=86400")),
    (PROVE, "--timeout", "1e6", outside("1000000.0", "0<x<=86400")),
    (PROVE, "--depth", "0", outside("0", "1<=x<=65536")),
    ([*BUILD, "--board", "xup_v2p"], "--baud", "nan", nonfinite("nan", BAUD)),
    (WORDLENGTH, "--margin", "nan", nonfinite("nan", "1<=x<=1000")),
    (WORDLENGTH, "--margin", "0.5", outside("0.5", "1<=x<=1000")),
    (WORDLENGTH, "--max-frac", "1000", outside("1000", "0<=x<=64")),
    (WORDLENGTH, "--max-frac", "-5", outside("-5", "0<=x<=64")),
    (WORDLENGTH, "--tolerance", "nan", nonfinite("nan", "0<x<=1000")),
    (WORDLENGTH, "--tolerance", "inf", nonfinite("inf", "0<x<=1000")),
    (WORDLENGTH, "--tolerance", "0", outside("0.0", "0<x<=1000")),
    (WORDLENGTH, "--mult-weight", "nan", nonfinite("nan", "0<=x<=1000000")),
    (WORDLENGTH, "--mult-weight", "-1", outside("-1.0", "0<=x<=1000000")),
    (WORDLENGTH, "--workers", "0", outside("0", "1<=x<=1024")),
    # numpy allocated 7.28 TiB for this (ArrayMemoryError): the criterion flies the runs as one batch
    (WORDLENGTH, "--runs", "1000000000000", outside("1000000000000", "1<=x<=10000")),
    (MONTECARLO, "--runs", "10000001", outside("10000001", "1<=x<=10000000")),
    (MONTECARLO, "--runs", "0", outside("0", "1<=x<=10000000")),
    (MONTECARLO, "--workers", "1025", outside("1025", "1<=x<=1024")),
    (WORDLENGTH, "--scheduler", "garbage", not_an_address("garbage")),  # Dask waited 60 s, then a traceback
    (WORDLENGTH, "--scheduler", "tcp://h:99999", not_an_address("tcp://h:99999")),
    # --clock-hz nan passed click's FloatRange and was refused later as "not the nan MHz asked for"
    (BOARD_BUILD, "--clock-hz", "nan", nonfinite("nan", CLOCK)),
    (BOARD_BUILD, "--clock-hz", "inf", nonfinite("inf", CLOCK)),
    (BOARD_BUILD, "--clock-hz", "-inf", nonfinite("-inf", CLOCK)),
    (BOARD_BUILD, "--clock-hz", "1e5", outside("100000.0", CLOCK)),
    (HIL_BOARD, "--clock-hz", "nan", nonfinite("nan", CLOCK)),
    (HIL_BOARD, "--clock-hz", "inf", nonfinite("inf", CLOCK)),
    ([*WORDLENGTH, "--runs", "5"], "--min-success", "inf", nonfinite("inf", "0<x<=1")),
    ([*WORDLENGTH, "--runs", "5"], "--min-success", "-nan", nonfinite("-nan", "0<x<=1")),
]
#: How click names an option that has a short form too.
LABELS = {("montecarlo", "--runs"): "'--runs' / '-n'"}


@pytest.mark.parametrize(
    ("command", "option", "value", "message"), OPTION_CASES, ids=[f"{c[0][0]} {c[1]} {c[2]}" for c in OPTION_CASES]
)
def test_a_bad_number_is_a_usage_error_before_any_work(tmp_path, no_work, command, option, value, message):
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, [*command, option, value, "--out", str(out)])
    assert result.exit_code == 2, result.output
    label = LABELS.get((command[0], option), f"'{option}'")
    assert _error_line(result) == f"Error: Invalid value for {label}: {message}"
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_every_float_option_refuses_nan():
    """Every option that takes a number refuses NaN as a usage error (the type Real), a new one included."""
    seen = []
    for name, command in cli.commands.items():
        for param in command.params:
            if isinstance(param.type, click.types.FloatParamType | click.FloatRange):
                seen.append(f"{name} {param.opts[0]}")
                assert isinstance(param.type, ugvhdl._options.Real), f"{name} {param.opts[0]}"
                with pytest.raises(click.BadParameter, match="is not a finite number"):
                    param.type.convert("nan", param, None)
    assert {"build --clock-hz", "hil --clock-hz", "wordlength --min-success", "hil --baud"} <= set(seen)


PORT_CASES = {
    # pyserial said "'debug|info|warning|error'" (its message's format string lost its braces)
    "socket://:notaport": "'socket://:notaport' is not a network port such as socket://HOST:PORT (a host, and a "
    "port from 1 to 65535).",
    # pyserial said "'<=' not supported between instances of 'int' and 'NoneType'"
    "rfc2217://": "'rfc2217://' is not a network port such as rfc2217://HOST:PORT (a host, and a port from 1 to "
    "65535).",
    "socket://host:65536": "'socket://host:65536' is not a network port such as socket://HOST:PORT (a host, and a "
    "port from 1 to 65535).",
    "socket://:5000": "'socket://:5000' is not a network port such as socket://HOST:PORT (a host, and a port from 1 "
    "to 65535).",
    "socket://[::1:5000": "'socket://[::1:5000' is not a network port such as socket://HOST:PORT (a host, and a "
    "port from 1 to 65535).",
    "socket://h:5000?logging=loud": "'socket://h:5000?logging=loud' asks for logging=loud; the level is one of "
    "debug, info, warning, error.",
    "socket://h:5000?speed=9": "'socket://h:5000?speed=9' has the option 'speed', which socket:// does not take "
    "(it takes logging=LEVEL).",
    "rfc2217://h:5000?timeout=nan": "'rfc2217://h:5000?timeout=nan' asks for timeout=nan; the network timeout is a "
    "finite number of seconds above 0.",
    "ftp://h:21": "'ftp://h:21' is not a serial port: pyserial has no URL scheme 'ftp://' (it has alt://, "
    "cp2110://, hwgrep://, loop://, rfc2217://, socket://, spy://).",
    "": "the port name is empty; name a serial device (/dev/ttyUSB0) or a URL such as socket://HOST:PORT.",
}


@pytest.mark.parametrize("port", list(PORT_CASES))
def test_a_malformed_port_is_a_usage_error(tmp_path, no_work, port):
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["hil", DESIGN, "--port", port, "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert _error_line(result) == f"Error: Invalid value for '--port' / '-p': {PORT_CASES[port]}"
    assert list(tmp_path.iterdir()) == []


def test_well_formed_ports_pass_the_check():
    for port in ("/dev/ttyUSB0", "COM3", "socket://127.0.0.1:5000", "SOCKET://[::1]:5000?logging=debug", "loop://",
                 "rfc2217://board.local:2217?poll_modem&timeout=2.5&ign_set_control"):  # fmt: skip
        assert ugvhdl._options.serial_port_problem(port) is None, port


#: Integer options that count nothing: a seed names a random stream, any size is as cheap as another.
NOT_COUNTS = {"seed"}


def test_every_count_option_has_its_bound_from_limits_in_its_help():
    """Every integer option of every command is bounded above by a constant of ugvhdl.limits, which --help
    shows: none can ask for work (or memory) without end."""
    import click

    from ugvhdl import limits

    bounds = {getattr(limits, k) for k in limits.__all__ if isinstance(getattr(limits, k), int)}
    seen = []
    for name, command in cli.commands.items():
        help_text = " ".join(CliRunner().invoke(cli, [name, "--help"]).output.split())
        for p in command.params:
            if isinstance(p.type, click.IntRange) and p.name not in NOT_COUNTS:
                seen.append(f"{name} --{p.name.replace('_', '-')}")
                assert p.type.max in bounds, (name, p.name, p.type.max)
                assert f"<=x<={p.type.max}]" in help_text, (name, p.name)
    assert sorted(seen) == [
        "build --paths",
        "hil --retries",
        "montecarlo --runs",
        "montecarlo --workers",
        "prove --depth",
        "wordlength --max-frac",
        "wordlength --mc-runs",
        "wordlength --workers",
    ]


def test_help_states_the_ranges():
    text = CliRunner().invoke(cli, ["hil", "--help"]).output
    assert "[default: 115200; 300<=x<=12000000]" in " ".join(text.split())
    assert "[default: 0.25; 0<x<=60]" in " ".join(text.split())
    text = CliRunner().invoke(cli, ["wordlength", "--help"]).output
    assert "[default: 16; 0<=x<=64]" in " ".join(text.split())


# --- hil --simulate --baud ---------------------------------------------------------------------------------------


@pytest.fixture
def served(monkeypatch):
    """Record what the command asks of the simulated board, and stop there (no Verilator run)."""
    import ugvhdl.hil

    calls = []

    def fake_serve(graph, kind="pty", **kw):
        calls.append(kw)
        raise HilError("stopped by the test.")

    monkeypatch.setattr(ugvhdl.hil, "serve_simulated", fake_serve)
    return calls


def test_hil_simulate_passes_the_baud_rate_to_the_simulated_board(tmp_path, served):
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["hil", DESIGN, "--simulate", "--baud", "115200", "--out", str(out)])
    assert result.exit_code == 1 and _error_line(result) == "Error: stopped by the test."
    assert [kw.get("divisor") for kw in served] == [868]  # 100 MHz / 115200 baud
    result = CliRunner().invoke(cli, ["hil", DESIGN, "--simulate", "--out", str(out)])
    assert [kw.get("divisor") for kw in served] == [868, None]  # without --baud: the fast simulated bit time
    assert not out.exists()


def test_hil_simulate_refuses_a_baud_rate_the_design_clock_cannot_make(tmp_path, served):
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["hil", DESIGN, "--simulate", "--baud", "10.5e6", "--out", str(out)])
    assert result.exit_code == 2
    assert _error_line(result) == (
        "Error: Invalid value for --baud: 1.05e+07 baud cannot be made from a 1e+08 Hz clock: the nearest divisor "
        "10 gives 1e+07 baud, 4.76 % off (at most 2 % is allowed)."
    )
    assert served == [] and not out.exists()


def test_the_library_refuses_what_the_options_refuse():
    graph = build_graph(load_design(DESIGN), "star")
    for baud in (math.nan, math.inf, 1e12, -9600.0):
        with pytest.raises(ValueError) as info:
            HilBackend(graph, port="/dev/null", baud=baud)
        assert str(info.value) == f"The baud rate must be from 300 to 12000000, not {baud!r}."
    with pytest.raises(ValueError) as info:
        HilBackend(graph, port="/dev/null", timeout=math.nan)
    assert str(info.value) == "The response timeout must be above 0 and at most 60 s, not nan."
    with pytest.raises(ValueError) as info:
        HilBackend(graph, port="socket://:notaport")
    assert str(info.value) == PORT_CASES["socket://:notaport"]  # begins with a quote: nothing to capitalise
    with pytest.raises(ValueError) as info:
        baud_divisor(math.inf, 115200)  # was an OverflowError from round(inf)
    assert str(info.value) == "Clock (inf Hz) and baud rate (115200) must both be positive and finite."


# --- tolerances are false-safe --------------------------------------------------------------------------------------


def test_search_config_refuses_nan():
    for kw, message in (
        ({"tolerance": math.nan}, "the tolerance must be a positive finite number of metres, not nan."),
        ({"tolerance": math.inf}, "the tolerance must be a positive finite number of metres, not inf."),
        ({"margin": math.nan}, "the safety margin must be a finite number of at least 1, not nan."),
        ({"max_frac": 1000}, "max_frac must be a whole number from 0 to 64, not 1000."),
        ({"max_frac": -5}, "max_frac must be a whole number from 0 to 64, not -5."),
    ):
        with pytest.raises(ValueError) as info:
            SearchConfig(**kw)
        assert str(info.value) == message
    with pytest.raises(ValueError) as info:
        int_bits_for(-1.0, 1.0, True, margin=math.nan)
    assert str(info.value) == "the safety margin must be at least 1 (no headroom), not nan."


def test_within_is_false_for_nan():
    assert within(0.4, 0.5) and within(0.5, 0.5) and not within(0.6, 0.5)
    assert not within(math.nan, 0.5) and not within(0.1, math.nan) and not within(math.inf, 0.5)


class _Once:
    """A backend loop that senses one sample."""

    def run(self, sense, apply):
        self.sensed = sense()


class _TrackedOnce(_Tracked, _Once):
    pass


@pytest.mark.parametrize("x", [math.nan, 0.6])
def test_a_nan_deviation_fails_the_tolerance(x):
    t = _TrackedOnce()
    t._track(np.zeros((3, 2)), 0.5, True, False)
    t.run(lambda: {"x": np.array([x]), "y": np.array([0.0])}, lambda _res: None)
    assert t.stopped_at == 0 and t.sensed is None  # stopped at the first sample
    assert t.max_dev == (math.inf if math.isnan(x) else 0.6)


def test_a_deviation_within_the_tolerance_passes():
    t = _TrackedOnce()
    t._track(np.zeros((3, 2)), 0.5, True, False)
    t.run(lambda: {"x": np.array([0.3]), "y": np.array([0.4])}, lambda _res: None)
    assert t.stopped_at is None and t.sensed is not None and t.max_dev == pytest.approx(0.5)


# --- input files -------------------------------------------------------------------------------------------------


def test_check_on_a_fifo_returns_at_once(tmp_path):
    fifo = tmp_path / "design.yaml"
    os.mkfifo(fifo)
    r = subprocess.run(
        [sys.executable, "-m", "ugvhdl", "check", str(fifo)], capture_output=True, text=True, timeout=60
    )  # the old code blocked in open() until the timeout
    assert r.returncode == 1, r.stderr
    assert r.stderr.splitlines() == [f"error: '{fifo}' is a named pipe (FIFO), not a design file.", "1 error found."]


def test_check_on_dev_zero_reads_nothing():
    result = CliRunner().invoke(cli, ["check", "/dev/zero"])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        "error: '/dev/zero' is a character device, not a design file.",
        "1 error found.",
    ]


def test_check_on_an_11_mb_file(tmp_path):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(11 * 1024 * 1024)  # sparse: nothing is written, and nothing may be read
    result = CliRunner().invoke(cli, ["check", str(big)])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"error: the design file '{big}' is 11.5 MB; a design file may be at most 10 MB.",
        "1 error found.",
    ]


def test_wordlength_on_a_fifo_writes_nothing(tmp_path):
    fifo = tmp_path / "design.yaml"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "ugvhdl", "wordlength", str(fifo), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (
        r.returncode == 1 and r.stderr.splitlines()[0] == f"error: '{fifo}' is a named pipe (FIFO), not a design file."
    )
    assert not out.exists()


def test_a_pin_file_that_is_a_fifo(tmp_path):
    fifo = tmp_path / "pins.yaml"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "ugvhdl", *BUILD, "--board", "ugv_autopilot", "--pins", str(fifo), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    assert r.stderr.splitlines() == [
        f"error: '{fifo}' is a named pipe (FIFO), not a ugv_autopilot pin file.",
        "1 error found.",
    ]
    assert not out.exists()


def test_a_pin_file_that_is_not_utf8(tmp_path):
    import boards

    p = tmp_path / "pins.yaml"
    p.write_bytes(b"clock: {pin: \xff}\n")  # was a UnicodeDecodeError
    with pytest.raises(boards.BoardError) as info:
        boards.load_pin_file(p)
    assert info.value.message == f"The ugv_autopilot pin file '{p}' is not UTF-8 text."


def test_montecarlo_refuses_more_worker_processes_than_cores_before_any_work(tmp_path, no_work):
    """Checked before the design is loaded; it used to be found inside the campaign, where every ValueError
    (a NaN reading among them) was then reported as this usage error."""
    cores = os.cpu_count() or 1
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, [*MONTECARLO, "--workers", str(cores + 1), "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert _error_line(result) == (
        f"Error: Invalid value for --workers: this machine has {cores} cores; more local workers than that only "
        "slow the sweep down (use --scheduler for a cluster)."
    )
    assert not out.exists()
