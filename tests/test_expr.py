"""``expr`` blocks: every mistake located at its line and column inside the expressions, the block semantics
(an expr PI controller is the ``pi_controller`` block bit for bit, in the model and in the hardware), and the
thesis controller written in expr blocks flying exactly as ``rc_truck.yaml``."""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from blockkit import fixed_sequence, hardware_sequence, random_raw

from ugvhdl.blocks import Events
from ugvhdl.errors import DesignErrors
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.spec import load_design, parse_design_text

ROOT = Path(__file__).resolve().parent.parent
RC_TRUCK = (ROOT / "designs" / "rc_truck.yaml").read_text(encoding="utf-8")
CUT = RC_TRUCK.index("  - name: speed_ctl")
QUOTE = '"'  # where a quoted value starts

#: The PI controller of rc_truck.yaml as an expr block.
PI_DO = """\
acc_next = resize(acc + e + prev, control, truncate, saturate)
acc = acc_next
prev = e
out = e * kp + ((acc_next * ki) >> 1)"""


def expr_design(do: str, head: str | None = None) -> str:
    """rc_truck.yaml with its PI controller replaced by an expr block whose assignments are ``do``."""
    if head is None:
        head = """\
  - name: speed_ctl
    type: expr
    inputs: {e: speed_error}
    params: {kp: 0.15, ki: 0.002}
    state:
      acc: control = 0
      prev: control = 0
    outputs:
      out: {format: control, rounding: truncate, overflow: saturate}
"""
    body = "".join(f"      {line}\n" for line in do.split("\n"))
    return RC_TRUCK[:CUT] + head + "    do: |\n" + body


def errors(text: str) -> list[str]:
    """Every error of a design: its loading and its graph."""
    try:
        build_graph(parse_design_text(text))
    except DesignErrors as exc:
        return [str(e) for e in exc.errors]
    return []


def at(text: str, line_needle: str, col_needle: str | None = None, nth: int = 0) -> str:
    """``design.yaml:L:C`` of ``col_needle`` (its ``nth`` occurrence) on the first line after the PI's place
    that holds ``line_needle``."""
    lines = text.splitlines()
    first = RC_TRUCK[:CUT].count("\n")
    i = next(k for k in range(first, len(lines)) if line_needle in lines[k])
    col = -1
    for _ in range(nth + 1):
        col = lines[i].index(col_needle or line_needle, col + 1)
    return f"design.yaml:{i + 1}:{col + 1}"


# --- mistakes in expressions: (assignments, line, column needle, occurrence, message) ----------------------

CASES = [
    (
        "unknown_name",
        PI_DO.replace("e * kp", "e * kd"),
        "out =",
        "kd",
        0,
        "'kd' is not an input, parameter, state or earlier result of block 'speed_ctl'.",
    ),
    (
        "division",
        PI_DO.replace("prev = e", "prev = e / 2"),
        "prev =",
        "e / 2",
        0,
        "'/' is not supported: a quotient has no exact fixed-point format; multiply by a parameter (x * k with "
        "k: 0.1 in 'params') or shift by a constant (x >> 3).",
    ),
    (
        "power",
        PI_DO.replace("e * kp", "e ** 2"),
        "out =",
        "e ** 2",
        0,
        "'**' is not supported; write the product out (x * x).",
    ),
    (
        "attribute",
        PI_DO.replace("e * kp", "e.real * kp"),
        "out =",
        "e.real",
        0,
        "attribute access ('a.b') is not supported in an expression.",
    ),
    (
        "subscript",
        PI_DO.replace("e * kp", "e[0] * kp"),
        "out =",
        "e[0]",
        0,
        "subscripts ('a[i]') are not supported in an expression.",
    ),
    (
        "unknown_function",
        PI_DO.replace("prev = e", "prev = sqrt(e)"),
        "prev =",
        "sqrt",
        0,
        "'sqrt' is not a function of expressions; the functions are 'abs', 'clamp', 'max', 'min', 'resize' and "
        "'select'.",
    ),
    (
        "arity",
        PI_DO.replace("prev = e", "prev = clamp(e, e)"),
        "prev =",
        "clamp",
        0,
        "clamp() takes 3 arguments (a value, its lower and its upper limit), not 2.",
    ),
    (
        "arity_one",
        PI_DO.replace("prev = e", "prev = abs(e, e)"),
        "prev =",
        "abs",
        0,
        "abs() takes 1 argument (a value), not 2.",
    ),
    (
        "shift_not_constant",
        PI_DO.replace(">> 1", ">> kp"),
        "out =",
        "kp",
        1,
        "a shift ('>>') is by a whole-number literal such as 'x >> 3', not 'kp'.",
    ),
    (
        "select_condition",
        PI_DO.replace("prev = e", "prev = select(e, e, e)"),
        "prev =",
        "e,",
        0,
        "the condition of a select needs a one-bit value (a comparison), not a s32.16 value.",
    ),
    (
        "if_condition",
        PI_DO.replace("prev = e", "prev = e if e + e else e"),
        "prev =",
        "e + e",
        0,
        "the condition of a select needs a one-bit value (a comparison), not a s33.16 value.",
    ),
    (
        "logic_on_numbers",
        PI_DO.replace("prev = e", "prev = select(e > 0 and e, e, e)"),
        "prev =",
        "e,",
        0,
        "'and' needs a one-bit value (a comparison), not a s32.16 value.",
    ),
    (
        "chained_comparison",
        PI_DO.replace("prev = e", "prev = select(0 < e < 1, e, e)"),
        "prev =",
        "0 < e",
        0,
        "chained comparisons ('a < b < c') are not supported; write 'a < b and b < c'.",
    ),
    (
        "assign_input",
        PI_DO + "\ne = acc_next",
        "e = acc_next",
        "e",
        0,
        "'e' is an input of block 'speed_ctl'; it cannot be assigned.",
    ),
    (
        "assign_parameter",
        PI_DO + "\nkp = e",
        "kp = e",
        "kp",
        0,
        "'kp' is a parameter of block 'speed_ctl'; it cannot be assigned.",
    ),
    (
        "assigned_twice",
        PI_DO.replace("prev = e", "p = e\nprev = p\np = e + e"),
        "p = e + e",
        "p",
        0,
        "'p' is assigned twice in block 'speed_ctl'; it was first assigned at line {line:p = e}.",
    ),
    (
        "state_updated_twice",
        PI_DO.replace("prev = e", "prev = e\nprev = e + 0"),
        "prev = e + 0",
        "prev",
        0,
        "state 'prev' of block 'speed_ctl' is updated twice; it was first updated at line {line:prev = e}.",
    ),
    (
        "state_read_after_update",
        PI_DO.replace("acc_next * ki", "acc * ki"),
        "out =",
        "acc",
        0,
        "state 'acc' is read after its update at line {line:acc = acc_next}, where it is ambiguous; name the new "
        "value (such as "
        "'acc_next = ...'), read that and assign it to 'acc'.",
    ),
    (
        "state_too_narrow",
        PI_DO.replace("acc_next = resize(acc + e + prev, control, truncate, saturate)", "acc_next = acc + e"),
        "acc = acc_next",
        "acc_next",
        0,
        "the next value of state 'acc' is s33.16, which its format control (s32.16) does not hold; resize it: "
        "resize(..., control, truncate, saturate).",
    ),
    (
        "unknown_format",
        PI_DO.replace("control, truncate", "ctrl, truncate"),
        "acc_next =",
        "ctrl",
        0,
        "the format 'ctrl' of resize() does not exist; did you mean 'control'?",
    ),
    (
        "bad_format_literal",
        PI_DO.replace("control, truncate", "s99.16, truncate"),
        "acc_next =",
        "s99.16",
        0,
        "the format of resize() is s99.16, 99 bits wide; a width must be 1 to 64 bits.",
    ),
    (
        "bad_rounding",
        PI_DO.replace("truncate", "rnd"),
        "acc_next =",
        "rnd",
        0,
        "the rounding of resize() must be 'truncate', 'round' or 'convergent', not 'rnd'; did you mean 'round'?",
    ),
    (
        "inexact_literal",
        PI_DO.replace("e * kp", "e * 0.1"),
        "out =",
        "0.1",
        0,
        "the literal 0.1 is not exact in binary; make it a parameter of block 'speed_ctl' ('params:'), which is "
        "quantised into a format that the design states.",
    ),
    (
        "text_literal",
        PI_DO.replace("e * kp", "e * 'kp'"),
        "out =",
        "'kp'",
        0,
        "the literal 'kp' is not a number; an expression takes numbers and names only.",
    ),
    (
        "used_before_assigned",
        "x = y + e\ny = e\n" + PI_DO,
        "x = y + e",
        "y",
        0,
        "'y' is used before it is assigned at line {line:y = e}.",
    ),
    (
        "format_as_value",
        PI_DO.replace("e * kp", "control * kp"),
        "out =",
        "control",
        0,
        "'control' is a format; only resize() takes one.",
    ),
    (
        "not_an_assignment",
        PI_DO + "\nif e > 0: out = e",
        "if e > 0",
        "if",
        0,
        "each line of block 'speed_ctl' must be an assignment 'name = expression'.",
    ),
    (
        "syntax_error",
        PI_DO.replace("prev = e", "prev = (e +"),
        "prev = (e +",
        "(",
        0,
        "'do' of block 'speed_ctl' cannot be read: '(' was never closed.",
    ),
]


@pytest.mark.parametrize(("do", "line", "col", "nth", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_mistake_is_located_inside_the_expression(do, line, col, nth, message):
    text = expr_design(do)
    where = at(text, line, col, nth)
    # '{line:TEXT}': the file line of the earlier assignment that the message names.
    message = re.sub(r"\{line:([^}]*)\}", lambda m: at(text, m.group(1)).split(":")[1], message)
    assert errors(text) == [f"{where}: error: {message}"]


def test_hostile_expressions_are_messages():
    """Nesting that would exhaust the translator's recursion, and products that grow without bound."""
    wide = expr_design(PI_DO.replace("e * kp", "e*e*e*e*e*e*e*e*e*e*e*e*e"))
    assert errors(wide) == [
        f"{at(wide, 'out =', 'e*e')}: error: 'e*e*e*e*e*e*e*e*e' grows to s288.144 (288 bits), more than the 256 "
        "bits an expression may have; resize a part of it."
    ]
    deep = expr_design(PI_DO.replace("e * kp", "-" * 150 + "e"))
    assert errors(deep) == [
        f"{at(deep, 'out =', '-' * 51 + 'e')}: error: 'do' of block 'speed_ctl' nests an expression more than 100 "
        "levels deep; split it into assignments."
    ]
    deeper = expr_design(PI_DO.replace("e * kp", "-" * 20000 + "e"))
    assert errors(deeper) == [
        f"{at(deeper, 'out =')}: error: 'do' of block 'speed_ctl' cannot be read: an expression is too long or "
        "nests too deeply for Python's parser; split it into assignments."
    ]


def test_a_flat_chain_is_not_nesting():
    """``e + e + ... + e`` is nested in Python's tree as deep as it is long: 150 terms translate (in a loop, at
    181 bits) and compute 150·e; 101 terms crashed with AttributeError."""
    chain = "resize(" + " + ".join(["e"] * 150) + ", control, truncate, saturate)"
    text = expr_design(f"acc = acc\nprev = prev\nout = {chain}")
    block = build_graph(parse_design_text(text)).blocks["speed_ctl"]
    e = np.array([0, 1, -1, 1 << 16, -(3 << 10), 218 << 16, -(219 << 16)])
    assert fixed_sequence(block, {"e": e})["out"] == [max(min(150 * int(v), (1 << 31) - 1), -(1 << 31)) for v in e]
    assert sum(o.kind == "add" for o in block.datapath.live()) == 149


@pytest.mark.parametrize("terms", [300, 2000])
def test_a_long_flat_chain_is_refused_where_it_grows_too_wide(terms):
    text = expr_design(PI_DO.replace("e * kp", " + ".join(["e"] * terms)))
    # the 226th operand makes it 257 bits (s32.16, one bit more per add)
    assert errors(text) == [
        f"{at(text, 'out =', 'e')}: error: '{' + '.join(['e'] * 226)[:56]} ...' grows to s257.16 (257 bits), more "
        "than the 256 bits an expression may have; resize a part of it."
    ]


def test_a_chain_too_long_for_the_parser_is_located_at_its_line():
    text = expr_design(PI_DO.replace("e * kp", " + ".join(["e"] * 10_000)))
    assert errors(text) == [
        f"{at(text, 'out =')}: error: 'do' of block 'speed_ctl' cannot be read: an expression is too long or "
        "nests too deeply for Python's parser; split it into assignments."
    ]


def test_a_nul_character_in_the_assignments_is_named():
    """Python's parser refuses it with a ValueError, which was reported as nesting too deeply."""
    text = expr_design(PI_DO).split("    do: |\n")[0] + '    do: "out = e\\0"\n'
    assert errors(text) == [
        f"{at(text, 'do: ', QUOTE)}: error: 'do' of block 'speed_ctl' cannot be read: it contains a NUL character "
        "('\\0')."
    ]


def test_a_name_python_folds_is_refused_where_it_is_written():
    """Python reads the full-width 'ｖ' as 'v' (NFKC): 'ｅ' read the input e without a word."""
    text = expr_design(PI_DO.replace("prev = e", "prev = ｅ").replace("out = e", "ｏｕｔ = e"))
    assert errors(text) == [
        f"{at(text, 'prev = ', 'ｅ')}: error: the name 'ｅ' in 'do' of block 'speed_ctl' is read by Python as 'e' (it "
        "folds such letters, NFKC); write 'e', or another name.",
        f"{at(text, 'ｏｕｔ =')}: error: the name 'ｏｕｔ' in 'do' of block 'speed_ctl' is read by Python as 'out' (it "
        "folds such letters, NFKC); write 'out', or another name.",
    ]


def test_output_never_assigned_and_state_never_updated():
    text = expr_design("acc = resize(acc + e, control, truncate, saturate)\nu = e")
    assert errors(text) == [
        f"{at(text, 'prev: control')}: error: state 'prev' of block 'speed_ctl' is never updated; assign its next "
        "value in 'do' ('prev = ...').",
        f"{at(text, 'out: {format')}: error: output 'out' of block 'speed_ctl' is never assigned.",
    ]


def test_every_mistake_of_a_block_at_once():
    do = PI_DO.replace("e * kp", "e * kd").replace("prev = e", "prev = e / 2").replace("truncate", "rnd")
    text = expr_design(do)
    assert errors(text) == [
        f"{at(text, 'acc_next =', 'rnd')}: error: the rounding of resize() must be 'truncate', 'round' or "
        "'convergent', not 'rnd'; did you mean 'round'?",
        f"{at(text, 'prev =', 'e / 2')}: error: '/' is not supported: a quotient has no exact fixed-point format; "
        "multiply by a parameter (x * k with k: 0.1 in 'params') or shift by a constant (x >> 3).",
        f"{at(text, 'out =', 'kd')}: error: 'kd' is not an input, parameter, state or earlier result of block "
        "'speed_ctl'.",
    ]


def test_mistakes_in_the_block_entries():
    head = """\
  - name: speed_ctl
    type: expr
    inputs: {e: speed_error, abs: x}
    params: {kp: 0.15, ki: {value: 0.002, width: 18}, e: 1.0}
    state:
      acc: contrl = 0
      prev: control = zero
    outputs:
      out: {format: control, overflow: saturat}
"""
    text = expr_design(PI_DO, head)
    assert errors(text) == [
        f"{at(text, 'inputs: {e', 'abs')}: error: 'abs' cannot be an input of block 'speed_ctl': it is a word of the "
        "expressions; choose another name.",
        f"{at(text, 'params: {kp', 'width')}: error: unknown key 'width' in parameter 'ki'; its keys are 'value' and "
        "'format'.",
        f"{at(text, 'params: {kp', 'e: 1.0')}: error: 'e' is both an input and a parameter of block 'speed_ctl'; "
        "give them two names.",
        f"{at(text, 'acc: contrl', 'contrl')}: error: the format of state 'acc' names the unknown format 'contrl'; "
        "did you mean 'control'?",
        f"{at(text, 'prev: control', 'control')}: error: the initial value of state 'prev' must be a number, not the "
        "text 'zero'.",
        f"{at(text, 'out: {format', 'saturat')}: error: the overflow of output 'out' must be 'wrap' or 'saturate', "
        "not the text 'saturat'; did you mean 'saturate'?",
    ]


def test_the_assignments_must_keep_their_lines():
    text = RC_TRUCK[:CUT] + (
        "  - name: speed_ctl\n    type: expr\n    inputs: {e: speed_error}\n    outputs: {out: control}\n"
        "    do: >\n      out = e\n"
    )
    assert errors(text) == [
        f"{at(text, 'do: >', '>')}: error: 'do' of block 'speed_ctl' must be a literal block ('do: |', one "
        "assignment per line) or a single line, so that its lines are the file's lines.",
    ]


def test_one_line_and_quoted_assignments_are_located_too():
    text = RC_TRUCK[:CUT] + (
        "  - name: speed_ctl\n    type: expr\n    inputs: {e: speed_error}\n    outputs: {out: control}\n"
        '    do: "out = e * k"\n'
    )
    assert errors(text) == [
        f"{at(text, 'do: ', 'k')}: error: 'k' is not an input, parameter, state or earlier result of block "
        "'speed_ctl'.",
    ]


def test_an_output_is_connected_by_its_name():
    text = expr_design(PI_DO).replace("motor_voltage: {from: speed_ctl,", "motor_voltage: {from: speed_ctl.u,")
    assert errors(text) == [
        f"design.yaml:{RC_TRUCK.splitlines().index('  motor_voltage: {from: speed_ctl, format: control}') + 1}:25: "
        "error: output 'motor_voltage' is connected to 'speed_ctl.u', but block 'speed_ctl' (expr) has no output "
        "'u'; its output is 'speed_ctl.out'.",
    ]


# --- semantics -----------------------------------------------------------------------------------------------


def _pi_blocks():
    ref = build_graph(load_design(ROOT / "designs" / "rc_truck.yaml")).blocks["speed_ctl"]
    ours = build_graph(parse_design_text(expr_design(PI_DO))).blocks["speed_ctl"]
    return ref, ours


def test_expr_pi_controller_is_the_pi_block_bit_for_bit():
    ref, ours = _pi_blocks()
    assert ours.in_formats == {"e": ref.in_formats["in"]} and ours.out_formats == ref.out_formats
    rng = np.random.default_rng(13)
    fmt = ref.in_formats["in"]
    # Large errors too, so that the accumulator and the output saturate.
    e = np.concatenate([random_raw(rng, fmt, 150), rng.integers(-(1 << 20), 1 << 20, 150)])
    want = fixed_sequence(ref, {"in": e})
    got = fixed_sequence(ours, {"e": e})
    assert got == want
    assert min(want["state.acc"]) == fmt.min_raw and max(want["state.acc"]) == fmt.max_raw  # it saturated


def test_expr_pi_controller_hardware_is_the_pi_blocks():
    ref, ours = _pi_blocks()
    rng = np.random.default_rng(7)
    e = random_raw(rng, ref.in_formats["in"], 6)
    want = hardware_sequence(ref, {"in": e})
    got = hardware_sequence(ours, {"e": e})
    assert got == want == fixed_sequence(ref, {"in": e})


def test_expr_pi_float_model_is_the_pi_blocks():
    ref, ours = _pi_blocks()
    rng = np.random.default_rng(3)
    e = rng.uniform(-10, 10, size=(40, 5))
    s_ref, s_ours = ref.float_state(5), ours.float_state(5)
    for k in range(len(e)):
        o_ref, s_ref = ref.float_step({"in": e[k]}, s_ref)
        o_ours, s_ours = ours.float_step({"e": e[k]}, s_ours)
        np.testing.assert_allclose(o_ours["out"], o_ref["out"], rtol=1e-12, atol=1e-12)
    # Sanity: u = kp e + ki (sum of e + e_prev) / 2 with the values asked for.
    acc = np.cumsum(e, axis=0) + np.cumsum(np.vstack([np.zeros((1, 5)), e[:-1]]), axis=0)
    np.testing.assert_allclose(o_ours["out"], 0.15 * e[-1] + 0.002 * acc[-1] / 2, rtol=1e-12)


GRAMMAR = """\
  - name: speed_ctl
    type: expr
    inputs: {e: speed_error}
    params: {k: {value: 0.75, format: s8.6}}
    state:
      n: u4.0 = 3
    outputs:
      out: control
      lim:
      flag:
    do: |
      a = abs(e) - (e >> 3) + (e << 1) * k
      b = max(min(a, 2.5), -1.25 * k)
      lim = clamp(a, -0.5, 1.5) if e > 0 or not e < -4 else -b
      flag = (e >= -1) and e != 0
      n = resize(n + 1, u4.0)
      out = resize(select(flag, a, b), control, round, saturate)
"""


def _grammar_reference(e: Fraction, n: int) -> dict[str, Fraction | int]:
    k = Fraction(3, 4)
    a = abs(e) - e / 8 + (e * 2) * k
    b = max(min(a, Fraction(5, 2)), Fraction(-5, 4) * k)
    lim = min(max(a, Fraction(-1, 2)), Fraction(3, 2)) if (e > 0 or not e < -4) else -b
    flag = int(e >= -1 and e != 0)
    return {"a": a, "b": b, "lim": lim, "flag": flag, "out": a if flag else b, "n": (n + 1) % 16}


def test_grammar_bit_true_and_hardware_against_exact_arithmetic():
    """Every construct at once, on numbers from the grammar's definition (exact rationals): precision grows
    until the resize; the selects widen their branches without loss."""
    text = (RC_TRUCK[:CUT] + GRAMMAR).replace("from: speed_ctl,", "from: speed_ctl.out,")
    graph = build_graph(parse_design_text(text))
    block = graph.blocks["speed_ctl"]
    fmt = block.in_formats["e"]
    rng = np.random.default_rng(5)
    e = np.concatenate([[0, 1 << 16, -(1 << 16), -(1 << 18), 5 << 17], rng.integers(-(1 << 20), 1 << 20, 60)])
    got = fixed_sequence(block, {"e": e})
    n = 3
    for i, raw in enumerate(e):
        want = _grammar_reference(Fraction(int(raw), 1 << fmt.frac), n)
        n = want["n"]
        lim_fmt = block.out_formats["lim"]
        assert Fraction(got["lim"][i], 1 << lim_fmt.frac) == want["lim"], i
        assert got["flag"][i] == want["flag"], i
        out = want["out"] * (1 << 16)
        assert got["out"][i] == max(min(round_half_away(out), (1 << 31) - 1), -(1 << 31)), i
        assert got["state.n"][i] == n
    assert block.out_formats["flag"] == Format(False, 1, 0)
    hw = hardware_sequence(block, {"e": e[:8]})
    assert hw == {k: v[:8] for k, v in got.items()}


def round_half_away(x: Fraction) -> int:
    return int(x + Fraction(1, 2)) if x >= 0 else -int(-x + Fraction(1, 2))


def test_format_union_holds_both():
    assert Format(False, 8, 0).union(Format(True, 4, 2)) == Format(True, 11, 2)
    assert Format(True, 32, 16).union(Format(True, 33, 16)) == Format(True, 33, 16)
    assert Format(False, 1, 3).union(Format(False, 2, 0)) == Format(False, 5, 3)


# --- the thesis controller in expr blocks ----------------------------------------------------------------------


@pytest.mark.slow(minutes=1)
@pytest.mark.parametrize("mission", ["star", "double_loop"])
def test_rc_truck_expr_flies_exactly_as_rc_truck(mission):
    from ugvhdl.sim import run_mission

    runs = [
        run_mission(build_graph(load_design(ROOT / "designs" / name), mission), "fixed")
        for name in ("rc_truck.yaml", "rc_truck_expr.yaml")
    ]
    ref, ours = runs
    assert list(ours.rows[0]) == list(ref.rows[0])
    assert len(ours.rows) == len(ref.rows)
    for k, (a, b) in enumerate(zip(ref.rows, ours.rows, strict=True)):
        assert a == b, f"sample {k} differs"
    s_ref, s_ours = ref.summary(), ours.summary()
    assert s_ours["overflow_events"] == s_ref["overflow_events"]
    assert s_ours["completed"] and s_ours["waypoints_reached"] == s_ref["waypoints_reached"]


def test_events_are_counted_under_the_assigned_name():
    """A resize that saturates counts under the name it is assigned to (the block's own names: the PI block
    calls its accumulator's events 'acc')."""
    ref, ours = _pi_blocks()
    counts = []
    for block, port in ((ref, "in"), (ours, "e")):
        ev, state = Events(), block.fixed_state(1)
        for raw in [(1 << 31) - 1] * 3 + [-(1 << 31)] * 5:
            _, state = block.fixed_step({port: np.array([raw])}, state, ev)
        counts.append(dict(ev.counts))
    assert counts[0] == {"speed_ctl.acc": 6}
    assert counts[1] == {"speed_ctl.acc_next": 6}


def test_rc_truck_expr_float_reference_is_rc_trucks():
    """The float faces of the expressions are the blocks' too (the first 30 s of the star mission)."""
    from ugvhdl.sim import run_mission

    ref, ours = (
        run_mission(build_graph(load_design(ROOT / "designs" / name), "star"), "float", time_limit=30.0)
        for name in ("rc_truck.yaml", "rc_truck_expr.yaml")
    )
    assert len(ours.rows) == len(ref.rows) == 300
    assert ours.rows == ref.rows


def test_unused_inputs_and_parameters_are_warnings():
    text = expr_design(PI_DO.replace("e * kp", "e"))
    text = text.replace("inputs: {e: speed_error}", "inputs: {e: speed_error, v: velocity}")
    remarks = [str(r) for r in build_graph(parse_design_text(text)).remarks]
    assert remarks == [
        f"{at(text, 'inputs: {e', 'velocity')}: warning: block 'speed_ctl' (expr): its input 'v' is never used.",
        f"{at(text, 'params: {kp', '0.15')}: warning: block 'speed_ctl' (expr): its parameter 'kp' is never used.",
    ]


def test_check_prints_the_located_errors_and_exits_1(tmp_path):
    from click.testing import CliRunner

    from ugvhdl.cli import cli

    text = expr_design(PI_DO.replace("e * kp", "e * kd").replace("prev = e", "prev = e ** 2"))
    path = tmp_path / "design.yaml"
    path.write_text(text, encoding="utf-8")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert result.stdout == ""
    assert result.stderr.splitlines() == [
        f"{path}:{at(text, 'prev =', 'e ** 2').split(':', 1)[1]}: error: '**' is not supported; write the product out "
        "(x * x).",
        f"{path}:{at(text, 'out =', 'kd').split(':', 1)[1]}: error: 'kd' is not an input, parameter, state or earlier "
        "result of block 'speed_ctl'.",
        "2 errors found.",
    ]


def test_sources_as_outputs_a_state_with_an_initial_value_and_the_expr_key():
    """An output may be an input, a state or a parameter itself; a state starts at its initial value in every
    face (the float model too); 'expr:' is the same key as 'do:'."""
    head = """\
  - name: speed_ctl
    type: expr
    inputs: {e: speed_error}
    params: {k: 0.5}
    state:
      s: {format: control, init: 1.5}
    outputs: {out: control, a: , b: , c: }
    expr: |
      out = e
      a = s
      b = k
      c = e > 0
      s = e
"""
    text = (RC_TRUCK[:CUT] + head).replace("from: speed_ctl,", "from: speed_ctl.out,")
    block = build_graph(parse_design_text(text)).blocks["speed_ctl"]
    e = np.array([1, -5, 7, 9, 0]) << 16
    want = {
        "out": list(e),
        "a": [3 << 15, *e[:-1]],
        "b": [1 << 16] * 5,  # 0.5 in s18.17
        "c": [1, 0, 1, 1, 0],
        "state.s": list(e),
    }
    assert fixed_sequence(block, {"e": e}) == want
    assert hardware_sequence(block, {"e": e}) == want
    outs, state = block.float_step({"e": np.array([2.0])}, block.float_state(1))
    assert (outs["a"][0], outs["b"][0], bool(outs["c"][0]), state["s"][0]) == (1.5, 0.5, True, 2.0)
