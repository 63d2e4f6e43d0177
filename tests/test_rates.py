"""Several rates (``rate: 1/k``, ``phase``): a block computes on every k-th sample and holds its outputs between.

tests/data/multirate.yaml has the bearing (a serial CORDIC) at 1/2 phase 1, a ramp (an integrator) and the PI
speed loop at 1/3, the rest on every sample: slow blocks feeding fast ones (zero-order holds) and the reverse
(down-samples). The bit-true model, the float model and the hardware (Amaranth, Verilator) must agree on every
sample, and the hardware must gate the blocks with its sample counters.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

from ugvhdl.back.verilog import controller_verilog
from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.sim.loop import run_mission
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.spec.rates import EVERY_SAMPLE, Rate

DESIGN = "tests/data/multirate.yaml"
BASE = Path(DESIGN).read_text(encoding="utf-8")
FILE = "mr.yaml"
MARK = "§"
#: The ramp's rate line (the speed loop has the same one).
RAMP = "    type: integrator\n    rate: 1/3\n"


@functools.cache
def _graph():
    return build_graph(load_design(DESIGN))


@functools.cache
def _run(backend: str, samples: int | None = None):
    g = _graph()
    return run_mission(g, backend, time_limit=None if samples is None else samples * g.design.sample_period)


def _raw_rows(run) -> tuple[list[str], list[list[int]]]:
    keys = [k for k in run.rows[0] if k.startswith(("in_", "out_", "state_"))]
    return keys, [[r[k] for k in keys] for r in run.rows]


def _changes(rows: list[dict], column: str) -> list[int]:
    """The samples after which ``column`` differs from the sample before (the trace has the state after each)."""
    return [k for k in range(1, len(rows)) if rows[k][column] != rows[k - 1][column]]


# --- the design format -----------------------------------------------------------------------------------------


def test_rates_and_transitions_are_read():
    d = load_design(DESIGN)
    rates = {b.name: b.rate for b in d.blocks}
    assert rates["bearing"] == Rate(2, 1) and rates["ramp"] == rates["speed_ctl"] == Rate(3, 0)
    assert {n for n, r in rates.items() if r == EVERY_SAMPLE} == {
        "planner", "dx", "dy", "heading_error", "heading_wrap", "heading_ctl", "cruise", "speed_error",
    }  # fmt: skip
    assert d.block("bearing").inputs["y"].transition == "sample"
    assert d.block("heading_error").inputs["a"].transition == "hold"
    assert d.block("speed_error").inputs["a"].transition is None
    assert d.outputs["motor_voltage"].source.transition == "hold"
    assert d.to_json()["blocks"][3]["rate"] == {"every": 2, "phase": 1}
    assert d.block("bearing").rate.loc.line == BASE.splitlines().index("    rate: 1/2") + 1


@pytest.mark.parametrize("rate", ["    rate: 1/1\n", ""], ids=["1/1", "no-rate"])
def test_phase_0_is_the_one_phase_of_every_sample(rate):
    """The phases of rate 1/k are 0 to k - 1: for 1/1 (or no rate), 0."""
    text, _ = _edit(("    type: integrator\n    rate: 1/3\n", f"    type: integrator\n{rate}    phase: 0\n"))
    assert parse_design_text(text, FILE).block("ramp").rate == EVERY_SAMPLE


def test_a_rate_inside_a_subsystem_at_a_rate():
    """A subsystem at 1/3, phase 2 computes on samples 2, 5, 8, 11, ...; a block in it at 1/2, phase 1 on its
    2nd, 4th, ... of them: 5, 11, 17, ... = rate 1/6, phase 5."""
    inner = Rate(2, 1).within(Rate(3, 2))
    assert inner == Rate(6, 5)
    outer = [n for n in range(40) if Rate(3, 2).runs_on(n)]
    assert [n for j, n in enumerate(outer) if Rate(2, 1).runs_on(j)] == [n for n in range(40) if inner.runs_on(n)]
    assert Rate(1, 0).within(Rate(4, 3)) == Rate(4, 3) and Rate(5, 2).within(EVERY_SAMPLE) == Rate(5, 2)


def test_a_gain_per_second_is_per_sample_of_the_block():
    """At 1/3 of 0.1 s the block's sample period is 0.3 s: ki 0.02 /s is 0.006 per sample of the block."""
    text, locs = _edit(("    ki: 0.006\n", "    ki: §0.02 /s\n"))
    g = build_graph(parse_design_text(text, FILE))
    block = g.blocks["speed_ctl"]
    assert block.p["ki"] == pytest.approx(0.006) and block.sample_period == pytest.approx(0.3)
    assert [str(r) for r in block.remarks] == [
        f"{locs[0]}: note: block 'speed_ctl' (pi_controller): its ki 0.02 /s is 0.006 per sample (times the sample "
        f"period of 0.3 s), quantised to {block.constants['ki'][1]:.6g} in s18.17."
    ]
    assert build_graph(load_design(DESIGN)).blocks["speed_ctl"].p["ki"] == 0.006


def _edit(*changes: tuple[str, str]) -> tuple[str, list[str]]:
    text = BASE
    for old, new in changes:
        assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times"
        text = text.replace(old, new)
    locs = []
    while MARK in text:
        i = text.index(MARK)
        text = text[:i] + text[i + 1 :]
        locs.append(f"{FILE}:{text.count(chr(10), 0, i) + 1}:{i - (text.rfind(chr(10), 0, i) + 1) + 1}")
    return text, locs


_RULE = "a fraction 1/k with a whole number k from 1 to 65536 (the block computes on every k-th sample)"
CASES = [
    ("zero", [(RAMP, RAMP.replace("1/3", "§0"))], f"'rate' of block 'ramp' must be {_RULE}, not 0."),
    (
        "three",
        [(RAMP, RAMP.replace("1/3", "§3"))],
        "'rate' of block 'ramp' is 3, but a block computes at most once per sample; for every third sample write 1/3.",
    ),
    (
        "divide-by-zero",
        [(RAMP, RAMP.replace("1/3", "§1/0"))],
        f"'rate' of block 'ramp' is 1/0, which divides by zero; it must be {_RULE}.",
    ),
    (
        "text",
        [(RAMP, RAMP.replace("1/3", "§abc"))],
        f"'rate' of block 'ramp' must be {_RULE}, such as 1/10, not the text 'abc'.",
    ),
    (
        "numerator",
        [(RAMP, RAMP.replace("1/3", "§2/6"))],
        f"'rate' of block 'ramp' is 2/6, but it must be {_RULE}; write 1/3.",
    ),
    (
        "above-one",
        [(RAMP, RAMP.replace("1/3", "§3/2"))],
        f"'rate' of block 'ramp' is 3/2, but it must be {_RULE}; a block computes at most once per sample.",
    ),
    (
        "never",
        [(RAMP, RAMP.replace("1/3", "§0/4"))],
        f"'rate' of block 'ramp' is 0/4: the block would never compute; it must be {_RULE}.",
    ),
    (
        "decimal",
        [(RAMP, RAMP.replace("1/3", "§0.1"))],
        "'rate' of block 'ramp' must be written as a fraction: for 0.1 write 1/10.",
    ),
    ("negative", [(RAMP, RAMP.replace("1/3", "§-1"))], f"'rate' of block 'ramp' must be {_RULE}, not -1."),
    (
        "too-slow",
        [(RAMP, RAMP.replace("1/3", "§1/100000"))],
        "'rate' of block 'ramp' is 1/100000, but k may be at most 65536 (the hardware's sample counter has at most "
        "16 bits).",
    ),
    (
        "phase-too-large",
        [("    phase: 1\n", "    phase: §2\n")],
        "'phase' of block 'bearing' is 2, but a block at rate 1/2 computes on the samples n with n mod 2 = phase, "
        "so its phase must be from 0 to 1.",
    ),
    (
        "phase-not-whole",
        [("    phase: 1\n", "    phase: §0.5\n")],
        "'phase' of block 'bearing' must be a whole number of samples from 0 to 1, not 0.5.",
    ),
    (
        "phase-without-rate",
        [("    kp: 1.0\n", "    kp: 1.0\n    phase: §1\n")],
        "'phase' of block 'heading_ctl' needs a 'rate' 1/k with k above 1: a block that computes on every sample "
        "has no phase.",
    ),
    (
        "transition-word",
        [("{from: bearing, transition: hold}", "{from: bearing, transition: §later}")],
        "'transition' of the connection of input 'a' of block 'heading_error' must be 'hold' or 'sample', not the "
        "text 'later'.",
    ),
]
GRAPH_CASES = [
    (
        "hold-called-sample",
        [("{from: bearing, transition: hold}", "{from: §bearing, transition: sample}")],
        "the connection of input 'a' of block 'heading_error' says 'transition: sample', but on every sample it "
        "reads 'bearing.out' (rate 1/2, phase 1): that is a zero-order hold (an up-sample); write 'transition: hold'.",
    ),
    (
        "sample-called-hold",
        [("{from: speed_error, transition: sample}", "{from: §speed_error, transition: hold}")],
        "the connection of input 'in' of block 'speed_ctl' says 'transition: hold', but at rate 1/3 it reads "
        "'speed_error.out' (every sample): that is a down-sample; write 'transition: sample'.",
    ),
    (
        "no-crossing",
        [("    inputs: {in: heading_wrap}\n", "    inputs: {in: {from: §heading_wrap, transition: hold}}\n")],
        "the connection of input 'in' of block 'heading_ctl' says 'transition: hold', but both compute on the same "
        "samples (every sample); remove 'transition'.",
    ),
    (
        "output",
        [("format: control, transition: hold}", "format: control, transition: sample}"),
         ("motor_voltage: {from: speed_ctl,", "motor_voltage: {from: §speed_ctl,")],
        "the connection of output 'motor_voltage' says 'transition: sample', but on every sample it reads "
        "'speed_ctl.out' (rate 1/3): that is a zero-order hold (an up-sample); write 'transition: hold'.",
    ),
]  # fmt: skip


@pytest.mark.parametrize(("changes", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_malformed_rate_is_located(changes, expected):
    text, locs = _edit(*changes)
    with pytest.raises(DesignErrors) as e:
        parse_design_text(text, FILE)
    assert [str(x) for x in e.value.errors] == [f"{locs[0]}: error: {expected}"]


@pytest.mark.parametrize(("changes", "expected"), [c[1:] for c in GRAPH_CASES], ids=[c[0] for c in GRAPH_CASES])
def test_a_wrong_transition_is_located(changes, expected):
    text, locs = _edit(*changes)
    design = parse_design_text(text, FILE)  # the file is well-formed: only the graph sees the rates meet
    with pytest.raises(DesignErrors) as e:
        build_graph(design)
    assert [str(x) for x in e.value.errors] == [f"{locs[0]}: error: {expected}"]


def test_an_implicit_crossing_is_a_located_warning():
    text, locs = _edit(("    inputs: {a: ramp, b: velocity}\n", "    inputs: {a: §ramp, b: velocity}\n"))
    remarks = [str(r) for r in build_graph(parse_design_text(text, FILE)).remarks]
    assert remarks == [
        f"{locs[0]}: warning: input 'a' of block 'speed_error' (every sample) reads 'ramp.out' (rate 1/3): that is "
        "a zero-order hold (an up-sample), so on the samples 'ramp' skips it reads the value 'ramp' computed last; "
        "say so with {from: ramp.out, transition: hold}."
    ]
    explicit = text.replace("{a: ramp, b: velocity}", "{a: {from: ramp, transition: hold}, b: velocity}")
    assert build_graph(parse_design_text(explicit, FILE)).remarks == []
    # a slow block reading a fast one without saying so: the down-sample is warned of too
    down = explicit.replace("{from: speed_error, transition: sample}", "speed_error")
    assert [str(r).split(": warning: ")[1] for r in build_graph(parse_design_text(down, FILE)).remarks] == [
        "input 'in' of block 'speed_ctl' (rate 1/3) reads 'speed_error.out' (every sample): that is a down-sample, "
        "so it reads the value of its own samples only; say so with {from: speed_error.out, transition: sample}."
    ]


def test_check_lists_the_slower_blocks():
    from click.testing import CliRunner

    from ugvhdl.cli import cli

    result = CliRunner().invoke(cli, ["check", DESIGN])
    assert result.exit_code == 0, result.output
    assert "\n  rates: every sample but bearing 1/2 (phase 1), ramp 1/3, speed_ctl 1/3\n" in result.output
    plain = CliRunner().invoke(cli, ["check", "designs/rc_truck.yaml"])
    assert plain.exit_code == 0 and "rates:" not in plain.output


def test_a_constant_has_no_rate():
    """The ramp at 1/3 reads the constant 'cruise' (every sample) without a transition and without a warning."""
    remarks = [str(r) for r in _graph().remarks]
    assert len(remarks) == 1 and "of block 'speed_error'" in remarks[0]  # the one implicit crossing


# --- the models --------------------------------------------------------------------------------------------------


def test_the_slow_blocks_compute_on_their_samples_only():
    rows = _run("fixed").rows
    assert _run("fixed").summary()["completed"] and len(rows) > 150
    # the trace has the state after each sample n: a block at 1/k, phase p changes it only where n mod k = p
    for column, k, p in [
        ("state_ramp.y", 3, 0),
        ("state_speed_ctl.acc", 3, 0),
        ("out_motor_voltage", 3, 0),
        ("state_bearing.held_out", 2, 1),
    ]:
        changed = _changes(rows, column)
        assert len(changed) >= 7 and all(n % k == p for n in changed), column
    # the ramp by hand: +0.5 m/s on samples 0, 3, 6, ..., up to its limit of 4 m/s (s32.16)
    assert [r["state_ramp.y"] for r in rows] == [min(n // 3 + 1, 8) * 32768 for n in range(len(rows))]
    # the outputs of a slow block are its held registers; the plant reads them on every sample
    assert all(r["out_motor_voltage"] == r["state_speed_ctl.held_out"] for r in rows)
    assert all(r["state_ramp.held_out"] == r["state_ramp.y"] for r in rows)
    # the fast heading loop moves in the samples the bearing skips too
    assert any(n % 2 == 0 for n in _changes(rows, "out_steering"))
    # the ramp saturates at its limit only on its own samples: the overflow events count those
    limited = sum(1 for n, r in enumerate(rows) if n % 3 == 0 and n // 3 + 1 > 8)
    assert _run("fixed").summary()["overflow_events"]["ramp.out"] == limited


def test_the_float_model_runs_at_the_same_rates():
    rows = _run("float").rows
    for column, k, p in [("state_ramp.y", 3, 0), ("state_speed_ctl.acc", 3, 0), ("state_bearing.held_out", 2, 1)]:
        changed = _changes(rows, column)
        assert len(changed) >= 7 and all(n % k == p for n in changed), column
    assert [r["state_ramp.y"] for r in rows] == [min(0.5 * (n // 3 + 1), 4.0) for n in range(len(rows))]


# --- the hardware ------------------------------------------------------------------------------------------------


def test_the_hardware_gates_the_slow_blocks_with_sample_counters():
    g = _graph()
    text = controller_verilog(g, g.design.name)
    assert "reg sample_mod2 = 1'h1;" in text and "reg [1:0] sample_mod3 = 2'h2;" in text
    assert "sample_mod" not in controller_verilog(build_graph(load_design("designs/rc_truck.yaml")), "rc_truck")
    # the rates do not change the schedule: the same cycles from start to done as on every sample
    plain = BASE.replace("    rate: 1/2\n    phase: 1\n", "").replace("    rate: 1/3\n", "")
    plain = re.sub(r"\{from: (\w+), transition: \w+\}", r"\1", plain).replace(", transition: hold}", "}")
    flat = build_graph(parse_design_text(plain, FILE))
    assert all(not b.rate.multirate for b in flat.blocks.values())
    assert flat.cycles_to_done == g.cycles_to_done
    summary = g.summary()["blocks"]
    assert summary["ramp"]["rate"] == {"every": 3, "phase": 0} and "rate" not in summary["heading_ctl"]


def test_amaranth_equals_fixed_on_every_sample(tmp_path):
    g = _graph()
    hw = run_mission(g, "amaranth", time_limit=30 * g.design.sample_period, vcd=tmp_path / "mr.vcd")
    ref = _run("fixed", 30)
    assert hw.samples == ref.samples == 30
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.summary()["bit_true_check"] == {"samples": 30, "agree": True, "first_divergence": None}
    assert hw.cycles == 30 * g.cycles_to_done  # done after the same cycles on every sample
    vcd = (tmp_path / "mr.vcd").read_text()
    assert "sample_mod3" in vcd and "sample_mod2" in vcd


@pytest.mark.slow(minutes=2)
def test_verilator_equals_fixed_on_the_whole_mission():
    hw, ref = _run("verilator"), _run("fixed")
    assert hw.summary()["completed"] and hw.samples == ref.samples
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.summary()["overflow_events"] == ref.summary()["overflow_events"]
    assert hw.summary()["bit_true_check"]["agree"]


# --- held outputs read straight from a state register (issue 22, item 5) ----------------------------------------

HELD_DESIGN = "tests/data/multirate_held.yaml"
#: The blocks of HELD_DESIGN whose output is their state register: delays (rate, phase, samples, raw init) and
#: the forward integrator; every one read with 'transition: hold' on every sample.
HELD_DELAYS = {"z": (3, 0, 1, 0), "z3": (2, 1, 3, 8192), "zi": (3, 2, 1, -32768)}


@functools.cache
def _held_run(backend: str, samples: int = 30):
    g = build_graph(load_design(HELD_DESIGN))
    return run_mission(g, backend, time_limit=samples * g.design.sample_period)


def _held(outputs: dict[int, int], samples: int) -> list[int]:
    """Per sample, the output of a block that outputs ``outputs[n]`` on its own samples n and holds it on the
    others (0 before its first)."""
    held, last = [], 0
    for n in range(samples):
        last = outputs.get(n, last)
        held.append(last)
    return held


def test_a_slow_registered_output_holds_what_it_output_last():
    """On the samples a slow delay or forward integrator skips, its output is what it output on its last own
    sample (0 before the first), not the state it has stored since; a block that reads it before it steps (the
    feedback loop through 'fb') sees the same."""
    rows = _held_run("fixed").rows
    v = [r["in_velocity"] for r in rows]
    n = len(rows)
    for name, (k, p, depth, init) in HELD_DELAYS.items():
        own = [m for m in range(n) if m % k == p]
        expected = _held({m: v[own[j - depth]] if j >= depth else init for j, m in enumerate(own)}, n)
        assert [r[f"state_{name}.held_out"] for r in rows] == expected, name
    own = [m for m in range(n) if m % 3 == 1]  # fwd: from 0.25, the velocity of its own samples added after
    expected = _held({m: 16384 + sum(v[own[i]] for i in range(j)) for j, m in enumerate(own)}, n)
    assert [r["state_fwd.held_out"] for r in rows] == expected
    # loop_sum (every sample) = velocity + fb; fb (a delay at 1/2 from 0.5) reads loop_sum on the even samples
    loop, fb = [], {}
    for m in range(n):
        out = (32768 if m == 0 else loop[m - 2]) if m % 2 == 0 else fb[m - 1]
        fb[m] = out
        loop.append(v[m] + out)
    assert [r["state_fb.held_out"] for r in rows] == [fb[m] for m in range(n)]
    assert [r["state_loop_seen.d1"] for r in rows] == loop  # on the samples fb skips too
    floats = _held_run("float").rows  # the float model reads the loop the same way
    assert [r["state_loop_seen.d1"] for r in floats] == [r["in_velocity"] + r["state_fb.held_out"] for r in floats]
    assert all(m % 2 == 0 for m in _changes(floats, "state_fb.held_out"))
    assert len({r["state_z.held_out"] for r in rows}) > 5  # the truck moves: the held values change


@pytest.mark.parametrize("backend", ["amaranth", "verilator"])
def test_the_hardware_holds_a_slow_registered_output(backend):
    """The hardware latches a registered output only before its block's own samples: every input, output and
    state register equals the bit-true model's on every sample (on e5e9ca5 it showed the newly stored state on
    the samples skipped, and the init in place of 0 before a block's first sample)."""
    hw, ref = _held_run(backend), _held_run("fixed")
    assert hw.samples == ref.samples == 30
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.summary()["bit_true_check"] == {"samples": 30, "agree": True, "first_divergence": None}


@pytest.mark.slow(minutes=1)
def test_the_simulated_board_holds_a_slow_registered_output():
    """The board top behind a pty (its core reset by the restart frame) answers what the bit-true model does."""
    from ugvhdl.hil import BoardServer, HilBackend, SimulatedBoard

    g = build_graph(load_design(HELD_DESIGN))
    board = SimulatedBoard(g)
    try:
        with BoardServer(board, "pty") as server, HilBackend(g, port=server.port, timeout=1.0) as hil:
            run = run_mission(g, hil, time_limit=30 * g.design.sample_period)
    finally:
        board.close()
    ref = _held_run("fixed")
    names = [c for c in ref.rows[0] if c.startswith(("in_", "out_"))] + ["waypoint"]
    assert run.samples == 30 and [[r[c] for c in names] for r in run.rows] == [[r[c] for c in names] for r in ref.rows]
    assert run.summary()["bit_true_check"] == {"samples": 30, "agree": True, "first_divergence": None}


@pytest.mark.slow(minutes=1)
def test_a_campaign_holds_a_slow_registered_output_on_verilator():
    """The Verilator batch of a campaign (one instance per uncertain truck) gives the rows of the bit-true
    model: the held outputs are those of the models in every run."""
    from ugvhdl.montecarlo import parse_vary, runs_csv, simulate_runs

    g = build_graph(load_design(HELD_DESIGN))
    vary = parse_vary(["M=±20%"], g.design)
    fixed = simulate_runs(g, "fixed", 1, range(4), vary, time_limit=5.0)
    veri = simulate_runs(g, "verilator", 1, range(4), vary, time_limit=5.0)
    a, b = (runs_csv(r.rows, list(vary)) for r in (fixed, veri))
    assert len(a.splitlines()) == 5 and a == b


# --- held outputs wider than 64 bits (issue 22, item 9) -----------------------------------------------------------

WIDE_DESIGN = "tests/data/multirate_wide.yaml"


@functools.cache
def _wide_run(backend: str):
    g = build_graph(load_design(WIDE_DESIGN))
    return run_mission(g, backend, time_limit=20 * g.design.sample_period)


def test_a_held_output_is_as_wide_as_its_format():
    """The sixth power of the velocity (s32.16: 192 bits) at 1/2, held on every sample: the held register has
    the full width, and it holds values far beyond 64 bits."""
    g = build_graph(load_design(WIDE_DESIGN))
    assert g.blocks["sixth"].state_formats["held_out"].width == 192
    rows = _wide_run("fixed").rows
    held = [r["state_sixth.held_out"] for r in rows]
    assert max(held) > 2**100
    assert held == _held({m: rows[m]["in_velocity"] ** 6 for m in range(0, len(rows), 2)}, len(rows))


@pytest.mark.parametrize("backend", ["amaranth", "verilator"])
def test_the_hardware_holds_an_output_wider_than_64_bits(backend):
    """On e5e9ca5 the bit-true check beside the hardware stopped with an OverflowError; now every column of
    every sample equals the bit-true model's, the 192-bit held output included."""
    hw, ref = _wide_run(backend), _wide_run("fixed")
    assert hw.samples == ref.samples == 20
    assert _raw_rows(hw) == _raw_rows(ref)
    assert max(r["state_sixth.held_out"] for r in hw.rows) > 2**100
    assert hw.summary()["bit_true_check"] == {"samples": 20, "agree": True, "first_divergence": None}


def test_the_messages_in_the_format_reference_are_those_given():
    """The warning and errors that docs/design-format.md shows under "Several rates" are word for word (and at
    the places) what tests/data/multirate.yaml with those mistakes gets."""
    doc = Path("docs/design-format.md").read_text(encoding="utf-8").split("## Several rates", 1)[1]
    doc = doc.split("\n## ", 1)[0]
    shown = [line.replace("design.yaml:", f"{FILE}:") for line in doc.splitlines() if line.startswith("design.yaml:")]
    given = []
    for _, changes, expected in CASES + GRAPH_CASES:
        locs = _edit(*changes)[1]
        given.append(f"{locs[0]}: error: {expected}")
    given += [str(r).replace(f"{DESIGN}:", f"{FILE}:") for r in _graph().remarks]
    assert len(shown) == 5 and set(shown) <= set(given), set(shown) - set(given)


@pytest.mark.slow(minutes=2)
def test_hil_on_the_simulated_board_equals_fixed():
    """The board top (its own reset on the restart frame) behind a pty, and the host's bit-true model beside it,
    which carries the held outputs the board does not report."""
    from ugvhdl.hil import BoardServer, HilBackend, SimulatedBoard

    g = _graph()
    board = SimulatedBoard(g)
    try:
        with BoardServer(board, "pty") as server, HilBackend(g, port=server.port, timeout=1.0) as hil:
            run = run_mission(g, hil, time_limit=40 * g.design.sample_period)
    finally:
        board.close()
    ref = _run("fixed", 40)
    names = [c for c in ref.rows[0] if c.startswith(("in_", "out_"))] + ["waypoint"]
    assert run.samples == 40 and [[r[c] for c in names] for r in run.rows] == [[r[c] for c in names] for r in ref.rows]
    assert run.summary()["bit_true_check"] == {"samples": 40, "agree": True, "first_divergence": None}
    assert run.summary()["overflow_events"] == ref.summary()["overflow_events"]


@pytest.mark.slow(minutes=2)
def test_a_monte_carlo_batch_on_fixed_equals_the_verilator_batch_and_single_runs():
    """Eight uncertain trucks in one batch (the rates' sample count per truck), on the bit-true model, in the
    Verilator batch harness and one closed loop per truck: every row equal."""
    from ugvhdl.montecarlo import parse_vary, runs_csv, simulate_runs

    g = _graph()
    vary = parse_vary(["M=±20%", "x0=±2", "heading0=±10 deg"], g.design)
    fixed = simulate_runs(g, "fixed", 5, range(8), vary, time_limit=8.0)
    veri = simulate_runs(g, "verilator", 5, range(8), vary, time_limit=8.0)
    single = simulate_runs(g, "fixed", 5, range(8), vary, time_limit=8.0, one_by_one=True)
    a, b, c = (runs_csv(r.rows, list(vary)) for r in (fixed, veri, single))
    assert len(a.splitlines()) == 9 and a == b == c
    assert len({r.max_xtrack_m for r in fixed.rows}) == 8  # the runs differ from each other
