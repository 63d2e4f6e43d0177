"""The schedule meets the clock at every corner of the build, the lowering is bit-exact, and the build of
the thesis design meets 100 MHz on the three default targets by the estimate (properties, not counts)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from amaranth.hdl import Module, Signal
from amaranth.sim import Simulator
from blockkit import datapath_sequence
from click.testing import CliRunner

from ugvhdl.back.family import family
from ugvhdl.back.targets import DEFAULT_TARGETS, corners
from ugvhdl.cli import cli
from ugvhdl.fixed import Fixed, Format, Overflow, Rounding
from ugvhdl.fixed import model as fx
from ugvhdl.ir import build_graph
from ugvhdl.ops import Datapath, FixedModel, FloatModel, emit, lower, schedule
from ugvhdl.ops.schedule import arrivals, fanout, is_addsub, is_bits, negated_arm
from ugvhdl.spec import load_design

PERIOD_NS = 10.0


@pytest.fixture(scope="module")
def graph():
    return build_graph(load_design("designs/rc_truck.yaml"))


def _alone(dp, corner):
    """Each op's arrival with all of its arguments in registers: what no register can shorten (an
    adder-subtractor is one unit with its sum and difference)."""
    fo = fanout(dp)
    out = {}
    for o in dp.live():
        args = o.args[:1] if o.kind == "ideal" else o.args
        d = corner.delay(o)
        ds = list(d) if isinstance(d, tuple) else [d] * len(args)
        t = []
        for a, x in zip(args, ds, strict=True):
            if a.kind == "const":
                continue
            # a unit: an adder-subtractor with its sum and difference, a conditional negation with its negation,
            # bits of a value with the value
            arm = negated_arm(o)
            unit = is_bits(o) or (is_addsub(o) and a is not o.args[0]) or (arm is not None and a is o.args[arm])
            start = out[a.index] if unit else 0.0
            t.append(start + (0.0 if is_bits(o) else corner.net(fo[a.index])) + x)
        out[o.index] = max(t, default=max(ds, default=0.0))
    return out


def test_the_default_graph_is_scheduled_for_every_default_target(graph):
    assert graph.targets == DEFAULT_TARGETS
    want = tuple(f"{f}{s}" for f, s in corners(DEFAULT_TARGETS))
    for b in graph.blocks.values():
        assert b.schedule.corners == want


def test_every_op_arrives_within_the_budget_of_every_corner(graph):
    """At each corner, recomputed from the placement alone, every op fits its cycle, unless at some corner it
    exceeds the budget even with all of its inputs registered (no register can help it there, so it stays
    behind its inputs). The schedule's own arrivals are those of the recomputation."""
    found = [family(f).op_delays(s).corner(PERIOD_NS, family(f).multicycle) for f, s in corners(DEFAULT_TARGETS)]
    checked = 0
    for b in graph.blocks.values():
        dp, s = b.datapath, b.schedule
        arr = [arrivals(dp, s.cycle, c, s) for c in found]
        alone = [_alone(dp, c) for c in found]
        for k, c in enumerate(found):
            for o in dp.live():
                assert arr[k][o.index] == pytest.approx(s.arrivals[s.corners.index(c.name)][o.index])
        for o in dp.live():
            if all(al[o.index] <= c.budget_ns for al, c in zip(alone, found, strict=True)):
                for a, c in zip(arr, found, strict=True):
                    assert a[o.index] <= c.budget_ns + 1e-9, (b.name, o, c.name)
                checked += 1
    assert checked > 100


def test_a_slower_target_set_gets_no_fewer_cycles(graph):
    """The schedule for the fast part alone chains more per cycle than the one for all three."""
    fast = build_graph(load_design("designs/rc_truck.yaml"), targets=("xc2vp30-7",))
    assert fast.targets == ("xc2vp30-7",)
    assert fast.cycles_to_done <= graph.cycles_to_done
    assert sum(b.latency for b in fast.blocks.values()) < sum(b.latency for b in graph.blocks.values())


def test_wide_products_are_split_into_multipliers_of_the_family(graph):
    for b in graph.blocks.values():
        for o in b.datapath.live():
            if o.kind == "mul" and not all(
                a.kind == "const" and a.attrs["raw"] & (a.attrs["raw"] - 1) == 0 for a in o.args[1:]
            ):
                assert all(a.fmt.width <= (18 if a.fmt.signed else 17) for a in o.args), (b.name, o)
    assert any(o.name.startswith("p_term_pp") for o in graph.blocks["speed_ctl"].datapath.live())


FORMATS = [
    (Format(True, 32, 16), Format(True, 18, 17)),
    (Format(True, 50, 20), Format(True, 40, 3)),
    (Format(False, 36, 0), Format(True, 20, 10)),
    (Format(False, 19, 4), Format(False, 30, -2)),
    (Format(True, 64, 40), Format(False, 18, 18)),
]


def _dense(fmt: Format, n: int, rng) -> np.ndarray:
    """Random raws over the whole range, with both ends and 0 among them."""
    lo, hi = fmt.min_raw, fmt.max_raw
    vals = [lo, hi, 0, lo + 1, hi - 1, -1 if fmt.signed else 1]
    vals += (
        [int(v) for v in rng.integers(0, 2**63, n) % (hi - lo + 1) + lo]
        if hi - lo < 2**62
        else [lo + int.from_bytes(rng.bytes(9), "little") % (hi - lo + 1) for _ in range(n)]
    )
    return np.array(vals, dtype=object)


@pytest.mark.parametrize(("fa", "fb"), FORMATS, ids=lambda f: str(f))
def test_split_product_is_the_product_bit_for_bit(fa, fb):
    dp = Datapath("mul")
    a, b = dp.input("a", fa), dp.input("b", fb)
    dp.output("p", a * b)
    low = lower(dp, 18)
    assert low is not dp
    assert all(max(x.fmt.width for x in o.args) <= 18 for o in low.live() if o.kind == "mul")
    rng = np.random.default_rng(11)
    n = 400
    xa, xb = _dense(fa, n, rng), _dense(fb, n, rng)
    xb = np.resize(xb, len(xa))
    want, wf = fx.mul(xa, fa, xb, fb)
    outs, _, _ = FixedModel(low).run({"a": xa, "b": xb}, {}, len(xa))
    assert low.outputs["p"].fmt == wf
    assert [int(v) for v in outs["p"]] == [int(v) for v in want]
    real = FloatModel(low).run({"a": np.array([1.5, -2.25]), "b": np.array([0.5, 3.0])}, {}, 2)[0]["p"]
    assert list(real) == [0.75, -6.75]  # the float model still reads the product


def test_split_product_of_a_constant_and_the_hardware_agree():
    """A wide constant gain split into constant slices; the Amaranth hardware equals the model."""
    fmt, kf = Format(True, 32, 16), Format(True, 24, 20)
    dp = Datapath("gain")
    x = dp.input("x", fmt)
    k = dp.const(-5_123_457, kf, name="k")
    dp.output("y", (x * k).resize(fmt, Rounding.ROUND, Overflow.SATURATE))
    low = lower(dp, 18)
    assert not any(o.kind == "mul" and o.args[1].fmt.width > 18 for o in low.live())
    corner = family("xc3sa").op_delays("-4").corner(PERIOD_NS)
    sched = schedule(low, [corner])
    assert sched.latency >= 2  # the partial products are registered before they are summed
    rng = np.random.default_rng(5)
    xs = [int(v) for v in _dense(fmt, 12, rng)]
    want = [int(v) for v in FixedModel(dp).run({"x": np.array(xs, dtype=np.int64)}, {}, len(xs))[0]["y"]]
    got = datapath_sequence(low, sched, {"x": xs}, "y")
    assert got == want


def test_sign_tests_are_the_sign_bit_in_hardware():
    fmt = Format(True, 12, 3)
    dp = Datapath("sign")
    x = dp.input("x", fmt)
    zero = dp.const(0, fmt)
    u = dp.input("u", Format(False, 5, 0))
    uzero = dp.const(0, Format(False, 5, 0))
    dp.output("neg", (x < zero).named("neg"))
    dp.output("nonneg", (x >= zero).named("nonneg"))
    dp.output("uneg", (u < uzero).named("uneg"))
    dp.output("unonneg", (u >= uzero).named("unonneg"))
    assert all(dp.outputs[p].is_wiring for p in dp.outputs)
    sched = schedule(dp, lambda o: 0.0, 1.0)
    m = Module()
    x_in, u_in, valid = Signal(Fixed(fmt)), Signal(Fixed(Format(False, 5, 0))), Signal()
    outs, _ = emit(m, dp, sched, {"x": x_in, "u": u_in}, valid)
    sim = Simulator(m)
    sim.add_clock(1e-8)
    xs = [fmt.min_raw, -1, 0, 1, fmt.max_raw]

    async def bench(ctx):
        for v in xs:
            ctx.set(x_in.as_value(), v)
            ctx.set(u_in.as_value(), 7)
            ctx.set(valid, 1)  # the output registers load in the sample's cycle
            await ctx.tick()
            got = {p: ctx.get(outs[p].as_value()) for p in outs}
            assert got == {"neg": int(v < 0), "nonneg": int(v >= 0), "uneg": 0, "unonneg": 1}

    sim.add_testbench(bench)
    sim.run()


@pytest.mark.slow(minutes=2)
def test_the_thesis_design_meets_100_mhz_on_every_default_target(tmp_path):
    out = tmp_path / "rc_truck"
    result = CliRunner().invoke(cli, ["build", "designs/rc_truck.yaml", "--out", str(out), "--no-explore"])
    assert result.exit_code == 0, result.output
    design = json.loads((out / "design.json").read_text())
    assert design["graph"]["scheduled_for"] == list(DEFAULT_TARGETS)
    for t in DEFAULT_TARGETS:
        r = json.loads((out / t / "report.json").read_text())
        assert r["clock_mhz"] == 100
        assert r["timing"]["meets_clock"] and r["timing"]["worst_slack_ns"] >= 0, (t, r["timing"]["paths"][0])
        assert r["resources"]["mults"] <= 6
        assert r["latency_cycles"] == design["graph"]["latency_cycles"] + 2
