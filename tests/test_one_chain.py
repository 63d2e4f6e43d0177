"""A select of a sum and a difference (the CORDIC's micro-rotation) and a select of a value and its negation
(its quadrant handling) are emitted as one carry chain with a LUT per bit: bit-exact, and mapped by yosys
without a second chain or inverters (structure, not counts of a whole design)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from amaranth.back import verilog
from amaranth.hdl import Module, Signal
from blockkit import datapath_sequence

from ugvhdl.back.family import family
from ugvhdl.back.synth import synthesize
from ugvhdl.fixed import Fixed, Format
from ugvhdl.ops import BIT, Datapath, FixedModel, emit, schedule, select
from ugvhdl.ops.schedule import is_addsub, negated_arm

FA, FB = Format.parse("s4.2"), Format.parse("s3.0")
CORNER = family("xc3sa").op_delays("-4").corner(10.0)


def _addsub(sub_first: bool, const_b: bool = False, fa: Format = FA, fb: Format = FB) -> Datapath:
    dp = Datapath()
    a, m = dp.input("a", fa), dp.input("m", BIT)
    b = dp.const(3, fb) if const_b else dp.input("b", fb)
    arms = (a - b, a + b) if sub_first else (a + b, a - b)
    dp.output("out", select(m, *arms).named("out"))
    return dp


def _negate(neg_first: bool, fa: Format = FA) -> Datapath:
    dp = Datapath()
    a, m = dp.input("a", fa), dp.input("m", BIT)
    n = (-a).resize(fa)
    dp.output("out", select(m, *((n, a) if neg_first else (a, n))).named("out"))
    return dp


def _exhaustive(dp: Datapath) -> dict[str, list[int]]:
    ports = {p: o.fmt for p, o in dp.inputs.items()}
    ranges = [range(f.min_raw, f.max_raw + 1) for f in ports.values()]
    rows = list(itertools.product(*ranges))
    return {p: np.array([r[k] for r in rows], dtype=np.int64) for k, p in enumerate(ports)}


@pytest.mark.parametrize(
    "dp",
    [_addsub(False), _addsub(True), _addsub(False, const_b=True), _negate(False), _negate(True)],
    ids=["add-sub", "sub-add", "constant", "negate-second", "negate-first"],
)
def test_the_one_chain_forms_give_the_integers_of_the_model(dp):
    """Every input combination: the emitted one-chain hardware equals the bit-true model of the select."""
    sched = schedule(dp, [CORNER])
    (sel,) = [o for o in dp.live() if o.kind == "select"]
    assert is_addsub(sel) or negated_arm(sel) is not None
    vectors = _exhaustive(dp)
    want = FixedModel(dp).run(vectors, {}, len(next(iter(vectors.values()))))[0]["out"].tolist()
    assert datapath_sequence(dp, sched, vectors) == want


def _mapped(dp: Datapath) -> dict[str, int]:
    """The xc3sa cells of ``dp`` emitted between registered inputs and its output register."""
    sched = schedule(dp, [CORNER])
    m = Module()
    ports = {p: Signal(Fixed(o.fmt), name=f"in_{p}") for p, o in dp.inputs.items()}
    regs = {p: Signal(Fixed(o.fmt), name=f"reg_{p}") for p, o in dp.inputs.items()}
    m.d.sync += [regs[p].eq(ports[p]) for p in ports]
    valid = Signal()
    outs, _ = emit(m, dp, sched, regs, valid)
    v = verilog.convert(m, name="top", ports=[valid, *(s.as_value() for s in ports.values()), outs["out"].as_value()])
    return synthesize(v, "top", "xc3sa").cell_counts()


def test_an_adder_subtractor_is_one_carry_chain_with_a_lut_per_bit():
    """A sum-or-difference of two 16-bit values: one chain of at most 17 carry muxes, LUTs in front of them
    only, no inverters (the add, sub and multiplexer form maps two chains, an inverter per bit and a LUT per
    bit that chooses)."""
    w = Format.parse("s16.0")
    cells = _mapped(_addsub(False, fa=w, fb=w))
    luts = sum(n for t, n in cells.items() if t.startswith("LUT"))
    assert "INV" not in cells
    assert cells["MUXCY"] <= 17 and cells["XORCY"] <= 17
    assert luts <= 17


def test_a_conditional_negation_is_one_carry_chain_with_a_lut_per_bit():
    w = Format.parse("s16.0")
    cells = _mapped(_negate(True, fa=w))
    luts = sum(n for t, n in cells.items() if t.startswith("LUT"))
    assert "INV" not in cells
    assert cells["MUXCY"] <= 16 and cells["XORCY"] <= 16
    assert luts <= 16
