"""The thesis' design method as warnings (``ugvhdl.ir.method``): costly math on a state's path within one
sample, products and quotients by a power of two written as general ones, and a square root that only feeds
comparisons. Each is located and worded exactly; designs that follow the method get none. Check only, no
simulation."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.blocks import BLOCK_TYPES
from ugvhdl.blocks._base import Block
from ugvhdl.cli import cli
from ugvhdl.fixed import Overflow, Rounding
from ugvhdl.ir import build_graph
from ugvhdl.ir.method import method_warnings
from ugvhdl.spec import load_design, parse_design_text
from ugvhdl.spec.schema import FormatRef

ROOT = Path(__file__).resolve().parent.parent
RC_TRUCK = (ROOT / "designs" / "rc_truck.yaml").read_text(encoding="utf-8")
CUT = RC_TRUCK.index("  - name: speed_ctl")


def with_blocks(blocks: str, feeds: str) -> str:
    """rc_truck.yaml with ``blocks`` before its PI controller, which then reads ``feeds`` instead of the speed
    error."""
    rest = RC_TRUCK[CUT:].replace("inputs: {in: speed_error}", f"inputs: {{in: {feeds}}}")
    return RC_TRUCK[:CUT] + blocks + rest


def at(text: str, line_needle: str, col_needle: str | None = None) -> str:
    """``design.yaml:L:C`` of ``col_needle`` on the first line after the PI's place that holds ``line_needle``."""
    lines = text.splitlines()
    first = RC_TRUCK[:CUT].count("\n")
    i = next(k for k in range(first, len(lines)) if line_needle in lines[k])
    return f"design.yaml:{i + 1}:{lines[i].index(col_needle or line_needle) + 1}"


def remarks(text: str) -> list[str]:
    return [str(r) for r in build_graph(parse_design_text(text)).remarks]


def gain(value: str) -> str:
    return with_blocks(
        f"  - name: scaled\n    type: gain\n    inputs: {{in: speed_error}}\n    gain: {value}\n    format: control\n",
        "scaled",
    )


# --- a product or quotient by a power of two -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "says"),
    [
        (
            "0.5",
            "its gain 0.5 is 2^-1, a shift written as a general product; write it as the shift 'x >> 1' in an expr "
            "block, which moves the binary point exactly for any power of two (s32.17), where the product quantises "
            "the gain into s18.17 and grows to s50.33 (thesis, chapter 5.2).",
        ),
        (
            "-4",
            "its gain -4 is -2^2, a shift written as a general product; write it as the shift '-(x << 2)' in an "
            "expr block, which moves the binary point exactly for any power of two (s33.14), where the product "
            "quantises the gain into s18.15 and grows to s50.31 (thesis, chapter 5.2).",
        ),
    ],
)
def test_a_gain_of_a_power_of_two_is_a_shift(value, says):
    text = gain(value)
    assert remarks(text) == [f"{at(text, 'gain: ', value)}: warning: block 'scaled' (gain): {says}"]


@pytest.mark.parametrize("value", ["0.15", "0.4", "3", "1.0", "-1"])
def test_other_gains_are_no_shift(value):
    """Not a power of two, or ±1: the neutral value of a gain that is tuned (the thesis' kp of 1)."""
    assert remarks(gain(value)) == []


def constant_into(kind: str, value: str, fmt: str = "control", extra: str = "") -> str:
    return with_blocks(
        f"  - name: k\n    type: constant\n    format: {fmt}\n    value: {value}\n"
        f"  - name: scaled\n    type: {kind}\n    inputs: {{a: speed_error, b: k}}\n    format: control\n{extra}",
        "scaled",
    )


def test_a_mul_by_a_constant_power_of_two_is_a_shift():
    text = constant_into("mul", "0.25")
    assert remarks(text) == [
        f"{at(text, 'inputs: {a: speed_error', 'k}')}: warning: block 'scaled' (mul): its input 'b' is 0.25 "
        "(2^-2, block 'k'), so the product is a shift written as a general product; write it as the shift "
        "'a >> 2' in an expr block, which is exact (s32.18), where the product grows to s64.32 (thesis, chapter "
        "5.2)."
    ]


def test_a_divide_by_a_constant_power_of_two_is_a_shift():
    text = constant_into("divide", "4", "s8.0", "    iterations: 24\n")
    assert remarks(text) == [
        f"{at(text, 'inputs: {a: speed_error', 'k}')}: warning: block 'scaled' (divide): its divisor 'b' is 4 "
        "(2^2, block 'k'), so the division is a shift: 'a >> 2' in an expr block is exact and takes no cycle, "
        "where the division takes 24 iterations and 24 cycles (thesis, chapter 5.2)."
    ]


@pytest.mark.parametrize(
    ("kind", "value", "fmt", "extra"),
    [
        ("mul", "0.3", "control", ""),
        ("mul", "1", "control", ""),
        ("divide", "3", "s8.0", "    iterations: 24\n"),
        ("divide", "0.3", "s8.0", "    iterations: 24\n"),  # quantises to 0: a warning of its own, no shift
    ],
)
def test_products_and_quotients_by_other_constants_are_no_shift(kind, value, fmt, extra):
    assert [r for r in remarks(constant_into(kind, value, fmt, extra)) if "shift" in r] == []


EXPR_HEAD = """\
  - name: speed_ctl
    type: expr
    inputs: {e: speed_error}
    params: {kp: 0.5, ki: 0.002, one: 1.0}
    state:
      acc: control = 0
      prev: control = 0
    outputs:
      out: {format: control, rounding: truncate, overflow: saturate}
    do: |
"""
EXPR_DO = """\
acc_next = resize(acc + e + prev, control, truncate, saturate)
acc = acc_next
prev = e
two = one << 1
w = e * (two * 4) * one
out = resize(e * kp + ((acc_next * ki) >> 1) + (e + acc_next) * -2 + 0.25 * e, control) + w"""


def test_expr_products_by_a_power_of_two_are_shifts():
    """A literal or a parameter of ±2^n, at its column; not a product of constants (folded at check time),
    nor a parameter of 1, nor a product by a value that is a power of two only by chance (ki)."""
    text = RC_TRUCK[:CUT] + EXPR_HEAD + "".join(f"      {line}\n" for line in EXPR_DO.split("\n"))
    line = "out = resize("
    head = "warning: block 'speed_ctl' (expr):"
    assert remarks(text) == [
        f"{at(text, line, 'kp')}: {head} 'e * kp' multiplies by its parameter 'kp' = 0.5 (2^-1), a shift written "
        "as a general product; write '(e >> 1)', which moves the binary point exactly for any power of two "
        "(thesis, chapter 5.2).",
        f"{at(text, line, '-2')}: {head} '(e + acc_next) * -2' multiplies by -2 (-2^1), a shift written as a "
        "general product; write '-((e + acc_next) << 1)', which moves the binary point exactly for any power of "
        "two (thesis, chapter 5.2).",
        f"{at(text, line, '0.25')}: {head} '0.25 * e' multiplies by 0.25 (2^-2), a shift written as a general "
        "product; write '(e >> 2)', which moves the binary point exactly for any power of two (thesis, chapter "
        "5.2).",
    ]


# --- a square root that only feeds comparisons ----------------------------------------------------------------

ROOT_BLOCK = "  - name: root\n    type: sqrt\n    inputs: {in: velocity}\n    format: control\n    iterations: 16\n"


def test_a_square_root_that_only_feeds_a_compare_block():
    text = with_blocks(
        ROOT_BLOCK + "  - name: fast\n    type: compare\n    inputs: {a: root, b: speed_setpoint}\n    op: gt\n"
        "  - name: pick\n    type: switch\n    inputs: {cond: fast, a: speed_error, b: speed_setpoint}\n",
        "pick",
    )
    assert remarks(text) == [
        f"{at(text, 'name: root')}: warning: block 'root' (sqrt): its root only feeds comparisons, in block "
        "'fast' (compare); a square root is monotonic, so compare its input with the square of the other side "
        "instead (the planner compares dx² + dy² with threshold², equation 6.1), which saves its 16 iterations "
        "and 18 cycles (thesis, chapter 6.2)."
    ]


def root_into_expr(do: str) -> str:
    ctl = (
        "  - name: gate\n    type: expr\n    inputs: {r: root, e: speed_error}\n    params: {limit: 2.0}\n"
        f"    outputs: {{out: control}}\n    do: |\n      {do}\n"
    )
    return with_blocks(ROOT_BLOCK + ctl, "gate")


def test_a_square_root_compared_in_an_expr_block():
    text = root_into_expr("out = select(r > limit, e, resize(-e, control))")
    assert remarks(text) == [
        f"{at(text, 'name: root')}: warning: block 'root' (sqrt): its root only feeds comparisons, in block "
        "'gate' (expr); a square root is monotonic, so compare its input with the square of the other side "
        "instead (the planner compares dx² + dy² with threshold², equation 6.1), which saves its 16 iterations "
        "and 18 cycles (thesis, chapter 6.2)."
    ]


@pytest.mark.parametrize(
    "do",
    ["out = resize(select(r > limit, e, r), control)", "out = resize(max(r, limit) + e, control)"],
    ids=["selected", "max"],
)
def test_a_square_root_whose_value_is_used_is_needed(do):
    assert remarks(root_into_expr(do)) == []


def test_a_square_root_that_a_matvec_multiplies_by_zero_is_not_compared():
    """Its entry quantises to 0, so the matvec reads the root nowhere: the warning is the lost entry's."""
    text = with_blocks(
        ROOT_BLOCK + "  - name: mv\n    type: matvec\n    inputs: {in0: root, in1: speed_error}\n"
        "    format: control\n    matrix: [[1.0e-9, 1.0]]\n",
        "mv.out0",
    )
    assert remarks(text) == [
        f"{at(text, 'matrix:', '[[')}: warning: block 'mv' (matvec): its matrix[0][0] 1e-09 quantises to 0 in "
        "s18.16 (steps of 1.52588e-05): none of it is left."
    ]


# --- costly math on a state's path within one sample ----------------------------------------------------------


@pytest.fixture
def serial_tracker() -> Iterator[str]:
    """A block type defined here: ``y += (in − y)·2^-8``, the shift done by a serial loop of 8 halvings on the
    path from the state back to its next value. Unregistered afterwards."""

    class SerialTracker(Block):
        TYPE = "test_serial_tracker"
        INPUTS = ("in",)
        PARAMS = {"format": FormatRef()}
        INPUT_FORMAT_PARAM = "format"

        def infer(self, in_formats):
            self.in_formats = dict(in_formats)
            self.out_formats = {"out": self.p["format"]}
            return self.out_formats

        def build(self, dp, ins):
            fmt = self.p["format"]
            y = dp.state("y", fmt)
            diff = (ins["in"] - y).resize(fmt, Rounding.TRUNCATE, Overflow.SATURATE)
            (step,) = dp.loop(8, (diff,), lambda i, c: (c[0] >> 1,), names=("step",), serial=True)
            dp.update("y", (y + step).resize(fmt, Rounding.TRUNCATE, Overflow.SATURATE))
            dp.output("out", y)

    try:
        yield SerialTracker.TYPE
    finally:
        del BLOCK_TYPES[SerialTracker.TYPE]


def test_a_serial_loop_on_a_state_path_is_costly(serial_tracker):
    text = with_blocks(
        f"  - name: smooth\n    type: {serial_tracker}\n    inputs: {{in: speed_error}}\n    format: control\n",
        "smooth",
    )
    assert remarks(text) == [
        f"{at(text, 'name: smooth')}: warning: block 'smooth' ({serial_tracker}): a serial loop of 8 iterations "
        "('step') inside a feedback loop within one sample: state 'y' leads back to its next value through it, "
        "so every sample waits its 8 cycles before the state is updated, and no pipelining can hide them; "
        "compute it from values outside the loop, or with fewer iterations (thesis, chapters 5.1 and 6.2)."
    ]


def test_a_costly_block_on_a_loop_closed_through_a_delay():
    """A loop closed outside the blocks, through a ``delay``: the state path runs across the connections into
    the square root and back."""
    text = with_blocks(ROOT_BLOCK + "  - name: hold\n    type: delay\n    inputs: {in: root}\n", "hold")
    assert method_warnings(build_graph(parse_design_text(text))) == []  # the root reads the sensed velocity
    looped = text.replace("type: sqrt\n    inputs: {in: velocity}", "type: sqrt\n    inputs: {in: hold}")
    assert looped != text
    assert [str(w) for w in method_warnings(build_graph(parse_design_text(looped)))] == [
        f"{at(looped, 'name: root')}: warning: block 'root' (sqrt): a square root of 16 iterations inside a "
        "feedback loop within one sample: state 'd1' of block 'hold' leads back to its next value through it, so "
        "every sample waits its 18 cycles before the state is updated, and no pipelining can hide them; compute "
        "it from values outside the loop, or with fewer iterations (thesis, chapters 5.1 and 6.2)."
    ]


# --- designs that follow the method ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "path", sorted(p.relative_to(ROOT) for p in [*ROOT.glob("designs/*.yaml"), *ROOT.glob("examples/*.yaml")])
)
def test_the_shipped_designs_follow_the_method(path):
    """The thesis' planner compares squares (equation 6.1), its CORDIC is outside every state path, and its
    gains are tuned values: no warning of the method in any design or example."""
    design = load_design(ROOT / path)
    for m in design.missions:
        assert method_warnings(build_graph(design, m)) == []


def test_check_prints_the_warning_and_exits_0(tmp_path):
    path = tmp_path / "design.yaml"
    path.write_text(gain("0.5"), encoding="utf-8")
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 0, result.output
    (line,) = result.stderr.splitlines()
    assert line.startswith(f"{path}:{at(gain('0.5'), 'gain: ', '0.5').split(':', 1)[1]}: warning: block 'scaled'")
