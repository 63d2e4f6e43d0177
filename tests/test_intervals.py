"""``ugvhdl.ops.intervals``: the static bounds hold for the bit-true model on random inputs and states of every
block of every design, and a clamp's result is bounded by exactly its limits."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from ugvhdl.fixed import Format, Overflow, Rounding
from ugvhdl.ir import build_graph
from ugvhdl.ops.graph import Datapath, clamp
from ugvhdl.ops.intervals import format_interval, output_intervals
from ugvhdl.spec import load_design

DESIGNS = sorted(Path("designs").glob("*.yaml"))


def _random_raw(rng: np.random.Generator, fmt: Format, n: int) -> np.ndarray:
    # the ends of the format as well as values between: a bound is most often wrong at an end
    lo, hi = fmt.min_raw, fmt.max_raw
    values = rng.integers(lo, hi, size=n, endpoint=True, dtype=np.int64)
    values[: n // 8] = lo
    values[n // 8 : n // 4] = hi
    return values


@pytest.mark.parametrize("path", DESIGNS, ids=[p.stem for p in DESIGNS])
def test_bounds_hold_for_the_bit_true_model(path: Path) -> None:
    graph = build_graph(load_design(path), None)
    rng = np.random.default_rng(25)
    n = 4096
    checked = 0
    for name, block in graph.blocks.items():
        fmts = [*block.in_formats.values(), *block.state_formats.values()]
        # int64 raw values; a ROM's index state may hold only its table's rows (the planner's waypoints)
        if any(f.width > 62 for f in fmts) or any(o.kind == "rom" for o in block.datapath.ops):
            continue
        ins = {p: _random_raw(rng, f, n) for p, f in block.in_formats.items()}
        state = {s: _random_raw(rng, f, n) for s, f in block.state_formats.items()}
        outs, _ = block.fixed_step(ins, state, None)
        for port, (lo, hi) in output_intervals(block.datapath).items():
            frac = block.datapath.outputs[port].fmt.frac
            raw = np.asarray(outs[port], dtype=object)
            low, high = min(raw), max(raw)
            assert lo <= Fraction(int(low), 2**frac) and Fraction(int(high), 2**frac) <= hi, (name, port)
            checked += 1
    assert checked > 0


def test_a_clamp_is_bounded_by_its_limits_and_a_wrap_that_may_overflow_by_its_format() -> None:
    fmt = Format(True, 16, 8)
    dp = Datapath("t")
    x = dp.input("x", fmt)
    hi, lo = dp.const(300, fmt), dp.const(-200, fmt)
    limited, _ = clamp(x, lo, hi)
    dp.output("limited", limited)
    dp.output("wrapped", (x + x).resize(fmt, Rounding.TRUNCATE, Overflow.WRAP))
    dp.output("saturated", (x + x).resize(fmt, Rounding.TRUNCATE, Overflow.SATURATE))
    bounds = output_intervals(dp)
    assert bounds["limited"] == (Fraction(-200, 256), Fraction(300, 256))
    assert bounds["wrapped"] == format_interval(fmt)
    assert bounds["saturated"] == format_interval(fmt)
    # inputs narrower than their format: the sum of two of them fits, so even the wrapping resize keeps it
    narrow = output_intervals(dp, {"x": (Fraction(-1), Fraction(1))})
    assert narrow["limited"] == (Fraction(-200, 256), Fraction(1))
    assert narrow["wrapped"] == (Fraction(-2) - Fraction(1, 256), Fraction(2) + Fraction(1, 256))
