"""The operation graph on its own: the two models agree with the arithmetic, the schedule follows the clock."""

from __future__ import annotations

import numpy as np
import pytest
from blockkit import datapath_sequence

from ugvhdl.fixed import Format, Overflow, Rounding
from ugvhdl.fixed import model as fx
from ugvhdl.ops import Datapath, FixedModel, FloatModel, schedule, select

S32_16 = Format.parse("s32.16")
S64_20 = Format.parse("s64.20")


def _mac(fmt: Format, k_fmt: Format) -> Datapath:
    """acc' = sat(acc + x * k) (a state, a product, a saturating resize, an event): the ops every block uses."""
    dp = Datapath("mac")
    x = dp.input("x", fmt)
    acc = dp.state("acc", fmt)
    k = dp.const(-3 * 2**k_fmt.frac // 7, k_fmt, real=-3 / 7, name="k")
    total = acc + (x * k).resize(fmt, Rounding.ROUND, Overflow.WRAP)
    dp.count("mac.acc", total.overflows(fmt))
    nxt = total.resize(fmt, Rounding.TRUNCATE, Overflow.SATURATE).named("acc_next")
    dp.update("acc", nxt)
    dp.output("out", select(x < dp.const(0, fmt), nxt, acc))
    return dp


@pytest.mark.parametrize("fmt", [S32_16, S64_20], ids=["int64", "wide"])
def test_bit_true_model_is_the_fixed_arithmetic(fmt):
    """Both code paths of the generated model (int64 and exact Python ints) give what fixed.model gives."""
    k_fmt = Format(True, 18, 17)
    dp = _mac(fmt, k_fmt)
    model = FixedModel(dp)
    rng = np.random.default_rng(3)
    n = 200
    x = np.array([int(v) for v in rng.integers(-(2**62), 2**62, n)], dtype=object) >> (64 - fmt.width)
    x = x.astype(np.int64) if fmt.width <= 62 else x
    acc = np.zeros(n, dtype=np.int64 if fmt.width <= 62 else object)
    k = -3 * 2**k_fmt.frac // 7
    for _ in range(3):
        outs, new, masks = model.run({"x": x}, {"acc": acc}, n)
        prod, pf = fx.mul(x, fmt, k, k_fmt)
        total, tf = fx.add(acc, fmt, fx.resize(prod, pf, fmt, Rounding.ROUND, Overflow.WRAP), fmt)
        want = fx.resize(total, tf, fmt, Rounding.TRUNCATE, Overflow.SATURATE)
        assert [int(v) for v in new["acc"]] == [int(v) for v in want]
        assert [int(v) for v in masks["mac.acc"]] == [int(v) for v in fx.overflows(total, tf, fmt)]
        assert [int(v) for v in outs["out"]] == [int(w if xi < 0 else a) for xi, w, a in zip(x, want, acc, strict=True)]
        acc = new["acc"]
    assert "fx." in model.source if fmt.width > 62 else "fx." not in model.source.replace("fx.overflows", "")


def test_float_model_reads_the_ops_as_real_arithmetic():
    """A resize is the identity and a constant its asked-for value: no quantisation anywhere."""
    dp = _mac(S32_16, Format(True, 18, 17))
    outs, new = FloatModel(dp).run({"x": np.array([-1.5, 2.0])}, {"acc": np.array([0.25, 0.25])}, 2)
    assert list(new["acc"]) == [0.25 + -1.5 * (-3 / 7), 0.25 + 2.0 * (-3 / 7)]
    assert list(outs["out"]) == [new["acc"][0], 0.25]


def _delay(o):
    return {"add": 3.0, "sub": 3.0, "mul": 5.0, "select": 1.0, "compare": 3.0, "resize": 1.0}.get(o.kind, 0.0)


def test_schedule_cuts_where_the_clock_says_and_the_hardware_keeps_the_model():
    dp = _mac(S32_16, Format(True, 18, 17))
    slow, fast = schedule(dp, _delay, 100.0), schedule(dp, _delay, 6.0)
    assert (slow.latency, slow.update_delay) == (1, 1)  # everything fits one cycle
    assert fast.latency > 1 and fast.update_delay > 1
    assert all(fast.arrival[i] <= 6.0 for i in fast.cycle if _delay(dp.ops[i]) <= 6.0)
    xs = [-5 << 16, 7 << 16, -(1 << 30), 1 << 30, -3]
    want, acc = [], np.zeros(1, dtype=np.int64)
    for x in xs:
        outs, acc, _ = FixedModel(dp).run({"x": np.array([x])}, {"acc": acc}, 1)
        acc = acc["acc"]
        want.append(int(outs["out"][0]))
    for sched in (slow, fast):
        assert datapath_sequence(dp, sched, {"x": xs}) == want
