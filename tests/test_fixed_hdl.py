"""The Amaranth side of ugvhdl.fixed, simulated, against the integer model and APyTypes on the same vectors.

Simulation is slow per step, so each test builds one combinational circuit holding many random operations,
packs all their operands into one wide input and all results into one wide output, and drives a batch of
random vectors through it: one ``ctx.set`` and one ``ctx.get`` per vector.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from amaranth.back import verilog
from amaranth.hdl import Cat, Module, Signal, Value
from amaranth.sim import Simulator
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from test_fixed_model import HAND_TABLE
from test_fixed_oracle import apy, apy_raw, oracle_cast, oracle_overflows, user_formats

from ugvhdl.back.lint import lint_verilog
from ugvhdl.fixed import (
    Fixed,
    FixedValue,
    Format,
    FormatError,
    Overflow,
    Rounding,
    add,
    compare,
    mul,
    neg,
    overflows,
    resize,
    select,
    sub,
)

S = Format.parse
OPS = ["<", "<=", "==", "!=", ">", ">="]
HW_SETTINGS = settings(
    derandomize=True,
    deadline=None,
    max_examples=40,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],  # no shrinking: each example is a simulation
    suppress_health_check=[HealthCheck.large_base_example, HealthCheck.too_slow, HealthCheck.data_too_large],
)


# -- a bank of random operations in one circuit --------------------------------------------------------------


@dataclass
class Case:
    """One operation: its operand formats, how to build it, how the model and the oracle compute it."""

    formats: list[Format]
    out_width: int
    out_signed: bool
    hw: Callable[..., Any]  # FixedValues -> FixedValue or 1-bit Value
    model: Callable[..., int]  # raws -> raw (or bool)
    oracle: Callable[..., int]  # raws -> raw (or bool), via APyTypes


def _src(kind: str, fa: Format, fb: Format, n: int) -> tuple[Callable, Callable, Callable, Format]:
    """A resize source: an input, or a wide/odd intermediate (product, sum, shifted value)."""
    if kind == "mul":
        f = fa.mul_result(fb)
        return (lambda a, b: a * b), (lambda a, b: mul(a, fa, b, fb)[0]), (lambda a, b: apy(a, fa) * apy(b, fb)), f
    if kind == "add":
        f = fa.add_result(fb)
        return (lambda a, b: a + b), (lambda a, b: add(a, fa, b, fb)[0]), (lambda a, b: apy(a, fa) + apy(b, fb)), f
    if kind == "shift":
        f = fa.shift_result(n)
        return (lambda a, b: a.shift(n)), (lambda a, b: a), (lambda a, b: apy(a, f)), f
    return (lambda a, b: a), (lambda a, b: a), (lambda a, b: apy(a, fa)), fa


@st.composite
def cases(draw: st.DrawFn) -> Case:
    fa, fb = draw(user_formats()), draw(user_formats())
    kind = draw(st.sampled_from(["add", "sub", "mul", "neg", "cmp", "resize", "resize", "overflows", "select"]))
    if kind in ("add", "sub", "mul"):
        fn = {"add": add, "sub": sub, "mul": mul}[kind]
        r = fn(0, fa, 0, fb)[1]
        pyop = {"add": lambda x, y: x + y, "sub": lambda x, y: x - y, "mul": lambda x, y: x * y}[kind]
        return Case(
            [fa, fb],
            r.width,
            r.signed,
            lambda a, b: pyop(a, b),
            lambda a, b: fn(a, fa, b, fb)[0],
            lambda a, b: apy_raw(pyop(apy(a, fa), apy(b, fb)), r.frac),
        )
    if kind == "neg":
        r = fa.neg_result()
        return Case([fa], r.width, True, lambda a: -a, lambda a: neg(a, fa)[0], lambda a: apy_raw(-apy(a, fa), r.frac))
    if kind == "cmp":
        op = draw(st.sampled_from(OPS))
        pyop = {
            "<": lambda x, y: x < y,
            "<=": lambda x, y: x <= y,
            "==": lambda x, y: x == y,
            "!=": lambda x, y: x != y,
            ">": lambda x, y: x > y,
            ">=": lambda x, y: x >= y,
        }[op]
        return Case(
            [fa, fb],
            1,
            False,
            lambda a, b: pyop(a, b),
            lambda a, b: int(compare(op, a, fa, b, fb)),
            lambda a, b: int(bool(pyop(apy(a, fa), apy(b, fb)))),
        )
    if kind == "select":
        return Case(
            [Format(False, 1, 0), fa, fa],
            fa.width,
            fa.signed,
            lambda c, a, b: select(c.raw, a, b),
            lambda c, a, b: a if c else b,
            lambda c, a, b: apy_raw(apy(a if c else b, fa), fa.frac),
        )
    src_kind = draw(st.sampled_from(["input", "mul", "add", "shift"]))
    n = draw(st.integers(-70, 70))
    hw_src, model_src, oracle_src, fs = _src(src_kind, fa, fb, n)
    dst = draw(user_formats())
    rounding = draw(st.sampled_from(list(Rounding)))
    if kind == "overflows":
        return Case(
            [fa, fb],
            1,
            False,
            lambda a, b: hw_src(a, b).overflows(dst, rounding),
            lambda a, b: int(overflows(model_src(a, b), fs, dst, rounding)),
            lambda a, b: int(oracle_overflows(oracle_src(a, b), dst, rounding)),
        )
    overflow = draw(st.sampled_from(list(Overflow)))
    return Case(
        [fa, fb],
        dst.width,
        dst.signed,
        lambda a, b: hw_src(a, b).resize(dst, rounding, overflow),
        lambda a, b: resize(model_src(a, b), fs, dst, rounding, overflow),
        lambda a, b: oracle_cast(oracle_src(a, b), dst, rounding, overflow),
    )


def _raw_of(bits: int, width: int, is_signed: bool) -> int:
    bits &= (1 << width) - 1
    return bits - (1 << width) if is_signed and bits >> (width - 1) else bits


def _random_raw(rng: random.Random, fmt: Format) -> int:
    pick = rng.random()
    if pick < 0.2:
        return rng.choice([fmt.min_raw, fmt.max_raw, 0, min(1, fmt.max_raw), max(-1, fmt.min_raw)])
    if pick < 0.4:  # values near a power of two, where overflow decides
        k = rng.randint(0, fmt.width)
        v = (1 << k) * rng.choice([1, -1]) + rng.randint(-2, 2)
        return min(max(v, fmt.min_raw), fmt.max_raw)
    if pick < 0.7:  # low bits 100...0: exact halves when a resize drops k bits (products keep the pattern)
        k = rng.randint(1, fmt.width)
        v = (rng.randint(fmt.min_raw >> k, fmt.max_raw >> k) << k) | (1 << (k - 1))
        return min(max(v, fmt.min_raw), fmt.max_raw)
    return rng.randint(fmt.min_raw, fmt.max_raw)


def run_bank(bank: list[Case], vectors: list[list[list[int]]]) -> list[list[int]]:
    """Simulate all cases on all vectors; returns per vector the raw result of each case."""
    in_width = sum(f.width for c in bank for f in c.formats)
    inp = Signal(in_width)
    m = Module()
    results, off = [], 0
    for c in bank:
        operands = []
        for f in c.formats:
            operands.append(FixedValue(f, inp[off : off + f.width]))
            off += f.width
        r = c.hw(*operands)
        rv = Value.cast(r)
        assert len(rv) == c.out_width, "hardware result width differs from the model's result format"
        if isinstance(r, FixedValue):
            assert (r.format.width, r.format.signed) == (c.out_width, c.out_signed)
        results.append(rv)
    out = Signal(sum(c.out_width for c in bank))
    m.d.comb += out.eq(Cat(*results))
    got: list[list[int]] = []

    async def testbench(ctx: Any) -> None:
        for vec in vectors:
            word, pos = 0, 0
            for c, raws in zip(bank, vec, strict=True):
                for f, raw in zip(c.formats, raws, strict=True):
                    word |= (raw & ((1 << f.width) - 1)) << pos
                    pos += f.width
            ctx.set(inp, word)
            bits, row, pos = ctx.get(out), [], 0
            for c in bank:
                row.append(_raw_of(bits >> pos, c.out_width, c.out_signed))
                pos += c.out_width
            got.append(row)

    sim = Simulator(m)
    sim.add_testbench(testbench)
    sim.run()
    return got


@HW_SETTINGS
@given(bank=st.lists(cases(), min_size=30, max_size=30), seed=st.integers(0, 2**32 - 1))
def test_hardware_model_and_apytypes_agree(bank: list[Case], seed: int) -> None:
    rng = random.Random(seed)  # the vectors come from a seeded generator: drawing them one by one
    vectors = [[[_random_raw(rng, f) for f in c.formats] for c in bank] for _ in range(32)]
    got = run_bank(bank, vectors)
    for vec, row in zip(vectors, got, strict=True):
        for c, raws, hw in zip(bank, vec, row, strict=True):
            model = int(c.model(*raws))
            assert hw == model, (c.formats, raws)
            assert model == int(c.oracle(*raws)), (c.formats, raws)


def test_hand_worked_table_in_hardware() -> None:
    bank = []
    for src, _raw, dst, rnd, ovf, _expected, _ovfl in HAND_TABLE:
        fs, fd = S(src), S(dst)
        bank.append(Case([fs], fd.width, fd.signed, lambda a, fd=fd, r=rnd, o=ovf: a.resize(fd, r, o), None, None))
        bank.append(Case([fs], 1, False, lambda a, fd=fd, r=rnd: a.overflows(fd, r), None, None))
    vector = [[row[1]] for row in HAND_TABLE for _ in range(2)]
    (got,) = run_bank(bank, [vector])
    assert got[0::2] == [row[5] for row in HAND_TABLE]
    assert got[1::2] == [int(row[6]) for row in HAND_TABLE]


# -- the value type itself ----------------------------------------------------------------------------------


def test_signals_constants_and_simulator_values() -> None:
    fmt = S("s8.4")
    a = Signal(Fixed(fmt), init=-3)  # raw int
    b = Signal(Fixed(fmt), init=0.3)  # real, quantised with round: 0.3 * 16 = 4.8 -> 5
    c = Signal(Fixed(fmt), init=Fixed(fmt).const(-0.5))
    assert isinstance(a, FixedValue) and a.format == fmt and a.shape() == Fixed(fmt)
    assert len(Value.cast(a)) == 8 and Value.cast(a).shape().signed
    assert Value.cast(Fixed(fmt).const(1.0)).value == 16
    assert Value.cast(Fixed(S("u4.0")).const(15)).value == 15
    s = Signal(Fixed(fmt))
    m = Module()
    m.d.comb += s.eq(select(a.raw[0], b, c))
    seen = []

    async def testbench(ctx: Any) -> None:
        seen.append((ctx.get(a), ctx.get(b), ctx.get(c), ctx.get(s)))
        ctx.set(a, 0.75)  # a float is a real value, quantised
        ctx.set(b, -128)  # an int is a raw value
        seen.append((ctx.get(a), ctx.get(b), ctx.get(s)))

    sim = Simulator(m)
    sim.add_testbench(testbench)
    sim.run()
    assert seen == [(-3, 5, -8, 5), (12, -128, -8)]


def test_constants_that_do_not_fit() -> None:
    with pytest.raises(FormatError, match=r"Constant 8\.0 does not fit format s8\.4"):
        Fixed(S("s8.4")).const(8.0)
    with pytest.raises(FormatError, match=r"Raw constant 128 does not fit format s8\.4 \(-128\.\.127\)"):
        Fixed(S("s8.4")).const(128)
    with pytest.raises(TypeError, match="Initial value must be a constant initializer") as e:
        Signal(Fixed(S("u4.0")), init=-1)
    assert isinstance(e.value.__context__, FormatError)
    assert Value.cast(Fixed(S("s8.0")).const(-2.5, rounding="convergent")).value == -2


def test_floats_never_enter_hardware_implicitly() -> None:
    a = Signal(Fixed(S("s8.4")))
    for expr in (lambda: a + 0.5, lambda: 0.5 * a, lambda: a - 1, lambda: a < 0.25, lambda: a == 1.0):
        with pytest.raises(TypeError, match="quantise it first") as e:
            expr()
        assert "s8.4" in str(e.value) and "const(" in str(e.value)
    with pytest.raises(TypeError, match="quantise it first"):
        a.eq(0.5)
    with pytest.raises(TypeError, match="both operands must be FixedValues"):
        a + Signal(8)
    with pytest.raises(TypeError, match="cannot be used as a Python bool"):
        bool(a)


def test_assignment_and_select_need_equal_formats() -> None:
    a, b = Signal(Fixed(S("s8.4"))), Signal(Fixed(S("s8.3")))
    with pytest.raises(TypeError, match=r"Cannot assign a FixedValue s8\.3 to a FixedValue s8\.4; .*resize"):
        a.eq(b)
    with pytest.raises(TypeError, match=r"same format, not s8\.4 and s8\.3"):
        select(1, a, b)
    with pytest.raises(TypeError, match="needs a 8-bit raw value, not 7 bits"):
        FixedValue(S("s8.4"), Signal(7))
    stmt = a.eq(b.resize(S("s8.4")))  # s8.3 -> s8.4: one zero appended below the point, then the top 8 bits
    assert stmt.lhs is a.raw and len(stmt.rhs) == 8
    assert repr(stmt.rhs) == f"(s (slice (s (cat (const 1'd0) {b.raw!r})) 0:8))"
    assert (a * b).format == S("s8.4").mul_result(S("s8.3"))
    assert a.shift(3).format == Format(True, 8, 1) and a.shift(3).raw is a.raw


# -- Verilog ------------------------------------------------------------------------------------------------

# Yosys writes every Amaranth operator as a Verilog expression on its operands' natural widths and slices
# wide intermediates; Verilator's -Wall style warnings flag exactly these idioms: WIDTHEXPAND (an adder whose
# operands are narrower than its result, e.g. `$signed(x) + $signed(7'h3f)`) and UNUSEDSIGNAL (the bits a
# truncating resize drops). Both are intended here; only these two rules are waived.
WAIVED = ("WIDTHEXPAND", "UNUSEDSIGNAL")


def test_generated_verilog_passes_verilator_lint(tmp_path: Path) -> None:
    fa, fb, dst = S("s12.6"), S("u8.7"), S("s6.2")
    m = Module()
    a, b = Signal(Fixed(fa), name="a"), Signal(Fixed(fb), name="b")
    ports = [Value.cast(a), Value.cast(b)]

    def out(name: str, value: Any) -> None:
        shape = value.shape() if isinstance(value, FixedValue) else 1
        s = Signal(shape, name=name)
        m.d.comb += s.eq(value)
        ports.append(Value.cast(s))

    for rounding in Rounding:
        for overflow in Overflow:
            out(f"r_{rounding.value}_{overflow.value}", (a * b).resize(dst, rounding, overflow))
            out(f"u_{rounding.value}_{overflow.value}", (a - b).resize(S("u5.1"), rounding, overflow))
        out(f"ovf_{rounding.value}", (a * b).overflows(dst, rounding))
    out("sum", a + b)
    out("neg", -b)
    out("lt", a < b)
    out("sel", select(a < b, a.resize(S("s8.4")), b.resize(S("s8.4"), overflow="saturate")))
    text = verilog.convert(m, ports=ports, emit_src=False, name="fixed_top")
    assert lint_verilog(text, "fixed_top", waivers=WAIVED) == []
    # The waiver is narrow: without it, the only warnings are the two waived rules.
    rules = {line.split(":")[0] for line in lint_verilog(text, "fixed_top", waivers=()) if line.startswith("%Warning-")}
    assert rules <= {f"%Warning-{w}" for w in WAIVED}, rules
    assert str(Path.cwd()) not in text and str(tmp_path) not in text and "module fixed_top" in text


def test_shape_protocol() -> None:
    f = Fixed("s8.4")
    assert f == Fixed(S("s8.4")) and hash(f) == hash(Fixed(S("s8.4"))) and f != Fixed(S("u8.4"))
    assert repr(f) == "Fixed(s8.4)" and f.fmt == S("s8.4")
    assert f.as_shape().width == 8 and f.as_shape().signed
    assert [f.from_bits(b) for b in (0, 127, 128, 255)] == [0, 127, -128, -1]
    assert Fixed(S("u8.0")).from_bits(255) == 255
    assert Value.cast(f.const(f.from_bits(200))).value == -56  # const(from_bits(raw)) round-trips
    with pytest.raises(TypeError, match="Fixed\\(\\) takes a Format"):
        Fixed(8)  # type: ignore[arg-type]
