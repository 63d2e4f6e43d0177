"""The math blocks: sin_cos, lookup, matvec, sqrt and divide.

For each: the bit-true model against the float face on dense inputs, within the error bound its docstring
states (and not vacuously: some input comes close to it); the Amaranth hardware equal to the bit-true model on a
few hundred random samples; malformed parameters with their exact located messages. One slow test flies
tests/data/math_blocks.yaml, which uses all five, on Verilator against the bit-true model.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from blockkit import fixed_sequence, hardware_sequence, make_block, random_raw
from test_spec import edit

from ugvhdl.blocks import Events
from ugvhdl.blocks._formula import Formula, FormulaError
from ugvhdl.errors import DesignErrors
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design, parse_design_text

F = Format.parse
DESIGN = Path("tests/data/math_blocks.yaml")


def faces(block, raws: dict[str, np.ndarray]) -> tuple[dict, dict]:
    """The bit-true outputs (in real units) and the float face's, on the same input values."""
    out, _ = block.fixed_step(raws, {}, Events())
    ref, _ = block.float_step({p: v * block.in_formats[p].resolution for p, v in raws.items()}, {})
    got = {p: np.asarray(v) * block.out_formats[p].resolution for p, v in out.items()}
    return got, ref


def agree(block, n: int = 300, seed: int = 5, special: dict[str, list[int]] | None = None) -> dict:
    """The hardware equals the bit-true model on ``n`` random samples (after some chosen ones)."""
    rng = np.random.default_rng(seed)
    vectors = {p: random_raw(rng, f, n) for p, f in block.in_formats.items()}
    for p, vals in (special or {}).items():
        vectors[p][: len(vals)] = vals
    want = fixed_sequence(block, vectors)
    assert hardware_sequence(block, vectors) == want
    return want


def every_raw(fmt: Format) -> np.ndarray:
    return np.arange(fmt.min_raw, fmt.max_raw + 1, dtype=np.int64)


# --- sin_cos ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("iterations", "width"), [(8, 16), (12, 20), (16, 24), (20, 28)])
def test_sin_cos_error_bound_holds_densely(iterations, width):
    fin = F("s16.12")
    block = make_block("sin_cos", {"format": "s20.18", "iterations": iterations, "width": width}, {"in": fin})
    x = every_raw(fin)
    x = x[np.abs(x * fin.resolution) <= 3 * math.pi]  # (-3π, 3π]: one correction by 2π suffices
    got, ref = faces(block, {"in": x})
    np.testing.assert_array_equal(ref["sin"], np.sin(x * fin.resolution))  # the float face is numpy's
    err = np.maximum(np.abs(got["sin"] - ref["sin"]), np.abs(got["cos"] - ref["cos"]))
    bound = block.error_bound()
    assert err.max() <= bound, err.max() / bound
    assert err.max() > 0.6 * bound  # the bound is near the worst case (measured 0.77 to 0.88 of it)
    if iterations == 16:
        assert bound < 6e-5


def test_sin_cos_hardware_equals_model():
    fin = F("s16.12")
    block = make_block("sin_cos", {"format": "s18.16", "iterations": 14, "width": 22}, {"in": fin})
    special = [round(v * 4096) for v in (0, math.pi, -math.pi, math.pi / 2, -math.pi / 2)] + [fin.min_raw, fin.max_raw]
    random = agree(block, special={"in": special})
    assert len(set(random["sin"])) > 250
    # cos(0) = 1 and sin(±π/2) = ±1 within the bound, through the hardware too
    assert abs(random["cos"][0] / 2**16 - 1) <= block.error_bound()
    assert abs(random["sin"][3] / 2**16 - 1) <= block.error_bound()
    assert abs(random["sin"][4] / 2**16 + 1) <= block.error_bound()


def test_sin_cos_architectures_give_the_same_integers_on_every_input():
    fin = F("s14.10")
    params = {"format": "s18.16", "iterations": 14, "width": 22}
    base = make_block("sin_cos", {**params, "architecture": "parallel"}, {"in": fin})
    block = make_block("sin_cos", {**params, "architecture": "serial"}, {"in": fin})
    assert not any(o.kind == "loop" for o in base.datapath.live())
    assert any(o.kind == "loop" for o in block.datapath.live())
    x = every_raw(fin)
    want, _ = base.fixed_step({"in": x}, {}, Events())
    got, _ = block.fixed_step({"in": x}, {}, Events())
    for port in ("sin", "cos"):
        np.testing.assert_array_equal(np.asarray(got[port]), np.asarray(want[port]))


def test_serial_sin_cos_hardware_equals_model():
    fin = F("s16.12")
    block = make_block(
        "sin_cos", {"format": "s18.16", "iterations": 12, "width": 20, "architecture": "serial"}, {"in": fin}
    )
    special = [round(v * 4096) for v in (0, math.pi, -math.pi, math.pi / 2, -math.pi / 2)] + [fin.min_raw, fin.max_raw]
    random = agree(block, n=40, special={"in": special})
    assert abs(random["cos"][0] / 2**16 - 1) <= block.error_bound()


# --- lookup -----------------------------------------------------------------------------------------------------

LOOKUPS = [
    ({"format": "s16.12", "formula": "sin(x) * exp(-x / 4)", "range": [0, 6], "segments": 32}, "s12.6"),
    ({"format": "s12.8", "points": [[-1, 0.3], [-0.25, 1], [0.5, 0.55], [1.25, -2]], "rounding": "truncate"}, "s8.4"),
    (
        {
            "format": "s20.16",
            "formula": "atan(x) + sqrt(x * x + 1) / 10",
            "range": [-4, 4],
            "segments": 64,
            "fraction_bits": 16,
            "table_format": "s24.20",
        },
        "s16.10",
    ),
]


@pytest.mark.parametrize(("params", "fin"), LOOKUPS, ids=["formula", "points", "fine"])
def test_lookup_error_bound_holds_on_every_input(params, fin):
    block = make_block("lookup", params, {"in": F(fin)})
    x = every_raw(F(fin))  # the range and beyond both ends, where the table holds its end values
    got, ref = faces(block, {"in": x})
    err = np.abs(got["out"] - ref["out"])
    bound = block.error_bound()
    assert err.max() <= bound, err.max() / bound
    assert err.max() > 0.5 * bound  # measured 0.74, 0.60 and 0.80 of it
    # the float face is the table interpolated: exact at its points, held beyond its ends
    np.testing.assert_allclose(ref["out"][[0, -1]], block.ys[[0, -1]])


def test_lookup_of_a_formula_is_near_the_formula():
    """The table's own error against its formula is the interpolation's (h²/8·max|f''|), plus the bound."""
    params, fin = LOOKUPS[0]
    block = make_block("lookup", params, {"in": F(fin)})
    x = every_raw(F(fin))
    xr = x * F(fin).resolution
    inside = (xr >= 0) & (xr <= 6)
    got, _ = faces(block, {"in": x[inside]})
    h = 6 / 32
    exact = np.sin(xr[inside]) * np.exp(-xr[inside] / 4)
    assert np.max(np.abs(got["out"] - exact)) <= h**2 / 8 * 1.3 + block.error_bound()  # |f''| < 1.3 on [0, 6]


@pytest.mark.parametrize(("params", "fin"), LOOKUPS[:2], ids=["formula", "points"])
def test_lookup_hardware_equals_model(params, fin):
    block = make_block("lookup", params, {"in": F(fin)})
    f = F(fin)
    agree(block, special={"in": [f.min_raw, f.max_raw, 0, round(block.xs[-1] / f.resolution)]})


def test_the_formula_reader_refuses_what_is_not_arithmetic():
    f = Formula("-x ** 2 / 2 + cos(pi * x) - e")
    v = np.linspace(-2, 2, 9)
    np.testing.assert_allclose(f(v), -(v**2) / 2 + np.cos(np.pi * v) - np.e)
    for text, col, message in [
        ("__import__('os').system('true')", 0, "calls '__import__('os').system', which is not one of its functions"),
        ("x.real", 0, "cannot contain an attribute"),
        ("x if x else 1", 0, "cannot contain an 'if'"),
        ("2 * x % 3", 6, "has the operator '%'"),
        ("sin(x, 2)", 0, "calls 'sin' with 2 arguments; it takes one: sin(x)"),
        ("'text'", 0, "takes numbers, not 'text'"),
        ("y + 1", 0, "has the unknown name 'y'"),
        ("1 + sin", 4, "uses the function 'sin' without calling it"),
        ("2 * 1e999", 4, "has a number too large for a float"),
        ("1" * 5000, 0, "is not a formula: a number has too many digits"),
        ("-" * 300 + "x", 201, "is too deeply nested"),
    ]:
        with pytest.raises(FormulaError) as exc:
            Formula(text)
        assert str(exc.value).startswith(message), (text, str(exc.value))
        assert exc.value.col == col, text


# --- matvec -----------------------------------------------------------------------------------------------------

MATRIX = [[1.0, 0.1, 0.0], [-0.5, 0.25, 0.3333], [0.0, 0.0, 0.0]]
MATVEC_INS = {"in0": F("s16.8"), "in1": F("s16.8"), "in2": F("s12.4")}


def test_matvec_error_bound_holds_at_the_corners_and_inside():
    block = make_block("matvec", {"matrix": MATRIX, "format": "s24.12", "rounding": "round"}, MATVEC_INS)
    assert block.INPUTS == ("in0", "in1", "in2") and block.OUTPUTS == ("out0", "out1", "out2")
    rng = np.random.default_rng(3)
    corners = np.array(np.meshgrid(*[[f.min_raw, f.max_raw] for f in MATVEC_INS.values()])).reshape(3, -1)
    raws = {p: np.concatenate([corners[i], random_raw(rng, f, 20000)]) for i, (p, f) in enumerate(MATVEC_INS.items())}
    got, ref = faces(block, raws)
    for j, bound in enumerate(block.error_bound()):
        err = np.abs(got[f"out{j}"] - ref[f"out{j}"])
        assert err.max() <= bound, (j, err.max() / bound)
        if j < 2:
            assert err.max() > 0.8 * bound
    assert not got["out2"].any()  # a row of zeros: a constant 0, no multiplier
    assert block.datapath.outputs["out2"].kind == "const"
    assert sum(o.kind == "mul" for o in block.datapath.live()) == 5  # the zero entries cost none


def test_matvec_hardware_equals_model():
    block = make_block("matvec", {"matrix": MATRIX, "format": "s24.12", "rounding": "convergent"}, MATVEC_INS)
    agree(block)
    exact = make_block("matvec", {"matrix": [[0.75, -2.0]]}, {"in0": F("s12.4"), "in1": F("u8.0")})
    assert exact.error_bound() == [0.0]  # both entries exact, no output resize
    agree(exact)


# --- sqrt ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fin", "fmt", "iterations"),
    [("s16.4", "u16.8", 12), ("u16.4", "u12.8", 10), ("s16.12", "u8.4", 6), ("u12.0", "u16.8", 8)],
)
def test_sqrt_error_bound_holds_on_every_input(fin, fmt, iterations):
    block = make_block("sqrt", {"format": fmt, "iterations": iterations}, {"in": F(fin)})
    x = every_raw(F(fin))
    got, ref = faces(block, {"in": x})
    inside = ref["out"] <= F(fmt).max_real  # beyond, the root saturates
    err = np.abs(got["out"] - ref["out"])[inside]
    bound = block.error_bound()
    assert err.max() <= bound, err.max() / bound
    assert err.max() > 0.75 * bound
    assert (got["out"][x < 0] == 0).all()
    assert (got["out"][~inside] >= F(fmt).max_real - bound).all()


def test_sqrt_with_every_iteration_is_the_integer_square_root():
    block = make_block("sqrt", {"format": "u16.8", "iterations": 14}, {"in": F("u16.4")})
    assert block.bits == 14
    x = every_raw(F("u16.4"))
    out, _ = block.fixed_step({"in": x}, {}, Events())
    want = [math.isqrt(int(v) << 12) for v in x]  # sqrt(raw·2^-4)·2^8 = sqrt(raw·2^12)
    assert out["out"].tolist() == want


def test_sqrt_hardware_equals_model():
    block = make_block("sqrt", {"format": "u16.8", "iterations": 13}, {"in": F("s16.4")})
    agree(block, special={"in": [0, 1, -1, F("s16.4").max_raw, F("s16.4").min_raw]})


# --- divide -------------------------------------------------------------------------------------------------------

DIVIDES = [
    ("s12.4", "s12.6", "s16.8", 15, True),
    ("u10.2", "s8.4", "s12.6", 9, True),
    ("s12.8", "u12.0", "s20.12", 19, False),  # |a/b| < 8 always fits
]


@pytest.mark.parametrize(("fa", "fb", "fmt", "iterations", "saturates"), DIVIDES)
def test_divide_error_bound_holds_densely(fa, fb, fmt, iterations, saturates):
    block = make_block("divide", {"format": fmt, "iterations": iterations}, {"a": F(fa), "b": F(fb)})
    rng = np.random.default_rng(9)
    a = np.concatenate([random_raw(rng, F(fa), 40000), np.repeat(every_raw(F(fa))[::7], 3)])
    b = np.concatenate([random_raw(rng, F(fb), 40000), rng.integers(-4, 5, 3 * len(every_raw(F(fa))[::7]))])
    if not F(fb).signed:
        b = np.abs(b)
    got, ref = faces(block, {"a": a, "b": b})
    out = F(fmt)
    q = ref["out"]
    inside = (b != 0) & (q >= out.min_real) & (q <= out.max_real)
    err = np.abs(got["out"] - q)[inside]
    bound = block.error_bound()
    assert inside.sum() > 20000
    assert err.max() <= bound, err.max() / bound
    assert err.max() > 0.9 * bound
    # a quotient beyond the format saturates; division by 0 gives the end of the range on a's side
    big = (b != 0) & (np.abs(q) > out.max_real + bound)
    assert big.any() == saturates
    np.testing.assert_allclose(np.abs(got["out"][big]), out.max_real, atol=bound)
    zero = b == 0
    assert zero.any()
    np.testing.assert_array_equal(got["out"][zero], np.where(a[zero] < 0, out.min_real, out.max_real))
    np.testing.assert_array_equal(ref["out"][zero], got["out"][zero])


def test_divide_hardware_equals_model():
    block = make_block("divide", {"format": "s16.8", "iterations": 15}, {"a": F("s12.4"), "b": F("s12.6")})
    agree(block, special={"a": [5, -5, 0, F("s12.4").min_raw, 7], "b": [0, 0, 0, -1, F("s12.6").min_raw]})


# --- malformed parameters ------------------------------------------------------------------------------------------

BASE = DESIGN.read_text(encoding="utf-8")
FILE = "rc.yaml"

MALFORMED = [
    (
        "formula-unknown-name",
        [('formula: "0.5 * (1 - x) ** 2"', 'formula: "0.5 * (1 - §v) ** 2"')],
        [
            "{0}: error: 'formula' of block 'feed_forward' has the unknown name 'v'; it knows the input 'x' and the "
            "constants 'pi' and 'e'."
        ],
    ),
    (
        "formula-operator",
        [('formula: "0.5 * (1 - x) ** 2"', "formula: 0.5 * (1 - x) §// 2")],
        ["{0}: error: 'formula' of block 'feed_forward' has the operator '//'; a formula takes + - * / and **."],
    ),
    (
        "formula-function",
        [('formula: "0.5 * (1 - x) ** 2"', "formula: '0.5 * §tan(x)'")],
        [
            "{0}: error: 'formula' of block 'feed_forward' calls 'tan', which is not one of its functions 'sin', "
            "'cos', 'sqrt', 'exp' or 'atan'; did you mean 'atan'?"
        ],
    ),
    (
        "formula-keyword-argument",
        [('formula: "0.5 * (1 - x) ** 2"', "formula: 0.5 * §sin(x=1)")],
        [
            "{0}: error: 'formula' of block 'feed_forward' calls 'sin' with an argument by name or unpacked ('*'); "
            "it takes one argument, by position: sin(x)."
        ],
    ),
    (
        "formula-no-argument",
        [('formula: "0.5 * (1 - x) ** 2"', "formula: 0.5 * §cos()")],
        ["{0}: error: 'formula' of block 'feed_forward' calls 'cos' with 0 arguments; it takes one: cos(x)."],
    ),
    (
        "formula-not-finite",
        [('formula: "0.5 * (1 - x) ** 2"', 'formula: §"1 / (x - 1)"')],
        [
            "{0}: error: block 'feed_forward' (lookup): its formula '1 / (x - 1)' is not finite at x = 1, a point of "
            "its table."
        ],
    ),
    (
        "lookup-points-and-formula",
        [("    range: [0, 2]\n", "    range: [0, 2]\n    points: §[[0, 1], [1, 2]]\n")],
        ["{0}: error: block 'feed_forward' (lookup): has both 'points' and 'formula'; give the table as one of them."],
    ),
    (
        "lookup-uneven-points",
        [('formula: "0.5 * (1 - x) ** 2"\n    range: [0, 2]', "points: [[0, 1], [1, 0], [§2.5, 0]]")],
        [
            "{0}: error: 'points' of block 'feed_forward' must have x in equal steps (the table is addressed by the "
            "input's bits), but 'points[2]' of block 'feed_forward' is 1.5 after the previous point, not 1."
        ],
    ),
    (
        "lookup-points-and-segments",
        [
            ('formula: "0.5 * (1 - x) ** 2"\n    range: [0, 2]', "points: [[0, 1], [2, 0]]"),
            ("    segments: 16\n", "    segments: §16\n"),
        ],
        ["{0}: error: block 'feed_forward' (lookup): has 'points' and 'segments'; the points give the segments."],
    ),
    (
        "lookup-no-table",
        [
            ("  - name: feed_forward", "  - §name: feed_forward"),
            ('    formula: "0.5 * (1 - x) ** 2"\n    range: [0, 2]\n    segments: 16\n', ""),
        ],
        [
            "{0}: error: block 'feed_forward' (lookup): has neither 'points' nor 'formula'; give the table as one of "
            "them."
        ],
    ),
    (
        "lookup-formula-without-range",
        [('formula: "0.5 * (1 - x) ** 2"\n    range: [0, 2]\n', 'formula: §"0.5 * (1 - x) ** 2"\n')],
        ["{0}: error: block 'feed_forward' (lookup): has a 'formula' but no 'range: [from, to]' to tabulate it over."],
    ),
    (
        "lookup-range-reversed",
        [("range: [0, 2]", "range: §[2, 0]")],
        ["{0}: error: block 'feed_forward' (lookup): its range must be [from, to] with from < to, not [2, 0]."],
    ),
    (
        "lookup-entry-outside-its-format",
        [('formula: "0.5 * (1 - x) ** 2"', 'formula: §"100000 * x"')],
        [
            "{0}: error: block 'feed_forward' (lookup): its table entry 3 (x = 0.375) is 37500, outside its table "
            "format s32.16."
        ],
    ),
    (
        "lookup-points-not-pairs",
        [('formula: "0.5 * (1 - x) ** 2"\n    range: [0, 2]\n    segments: 16', "points: [[0, 1], §[1, 2, 3]]")],
        ["{0}: error: 'points[1]' of block 'feed_forward' must be a pair [x, y], not a list of 3 numbers."],
    ),
    (
        "lookup-too-many-points",  # 200 001 points took 42 s to check
        [
            (
                'formula: "0.5 * (1 - x) ** 2"\n    range: [0, 2]\n    segments: 16',
                "points: §[" + ", ".join(f"[{i}, 0]" for i in range(4098)) + "]",
            )
        ],
        ["{0}: error: 'points' of block 'feed_forward' has 4098 points; a table has at most 4097 (4096 segments)."],
    ),
    (
        "formula-not-text",
        [('formula: "0.5 * (1 - x) ** 2"', "formula: §3")],
        ["{0}: error: 'formula' of block 'feed_forward' must be a formula of 'x' such as 'sin(x) / 2', not 3."],
    ),
    (
        "formula-syntax",
        [('formula: "0.5 * (1 - x) ** 2"', 'formula: "0.5 * §(1 - x"')],
        ["{0}: error: 'formula' of block 'feed_forward' is not a formula: '(' was never closed."],
    ),
    (
        "matvec-not-a-matrix",
        [("matrix: [[1.0, -0.05]]", "matrix: [§1.0, §-0.05]")],  # a row, not a matrix: each entry is reported
        [
            "{0}: error: 'matrix[0]' of block 'mix' must be a list, not 1.0.",
            "{1}: error: 'matrix[1]' of block 'mix' must be a list, not -0.05.",
        ],
    ),
    (
        "matvec-ragged",
        [("matrix: [[1.0, -0.05]]", "matrix: [[1.0, -0.05], §[2.0]]")],
        [
            "{0}: error: 'matrix[1]' of block 'mix' has 1 entries, but the first row has 2; every row of a matrix "
            "has one entry per input."
        ],
    ),
    (
        "matvec-unknown-port",
        [("inputs: {in0: speed_error, in1: root_v}", "inputs: {in0: speed_error, §in2: root_v}")],
        ["{0}: error: block 'mix' (matvec) has no input 'in2'; did you mean 'in1'?"],
    ),
    (
        "sqrt-iterations",
        [("    iterations: 12\n", "    iterations: §30\n")],
        [
            "{0}: error: block 'root_v' (sqrt): its iterations are 30, but the root of its s32.16 input in u16.8 has "
            "only 16 bits, one per iteration; at most 16."
        ],
    ),
    (
        "divide-iterations",
        [("    iterations: 15\n", "    iterations: §16\n")],
        [
            "{0}: error: block 'ratio' (divide): its iterations are 16, but its format s16.8 holds a quotient of 15 "
            "bits, one per iteration; at most 15."
        ],
    ),
    (
        "sin-cos-unsigned",
        [("    format: s18.16\n", "    format: §u18.16\n")],
        [
            "{0}: error: block 'error_sc' (sin_cos): its format u18.16 is unsigned, but sine and cosine are negative "
            "too."
        ],
    ),
]


@pytest.mark.parametrize(("changes", "expected"), [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED])
def test_malformed_math_block_parameters_are_located(changes, expected):
    text, locs = edit(*changes, base=BASE)
    try:
        design = parse_design_text(text, FILE)
        build_graph(design, "star")
    except DesignErrors as exc:
        got = [str(e) for e in exc.errors]
    else:
        pytest.fail("the design was accepted")
    assert got == [e.format(*locs) for e in expected]


# --- a design with all five, on Verilator ------------------------------------------------------------------------


@pytest.mark.slow(minutes=3)
def test_math_blocks_design_on_verilator_equals_fixed_bit_for_bit():
    g = build_graph(load_design(DESIGN), "star")
    assert {b.TYPE for b in g.blocks.values()} >= {"sin_cos", "lookup", "matvec", "sqrt", "divide"}
    ref = run_mission(g, "fixed")
    hw = run_mission(g, "verilator")
    assert ref.summary()["completed"]
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert hw.samples == ref.samples
    assert [[r[k] for k in keys] for r in hw.rows] == [[r[k] for k in keys] for r in ref.rows]
    assert hw.summary()["bit_true_check"] == {"samples": ref.samples, "agree": True, "first_divergence": None}
