"""Loops in the op graph: unrolled (parallel) and kept whole (serial) are one arithmetic, bit for bit.

The word-serial CORDIC (``atan2`` with ``architecture: serial``) reuses one micro-rotation ``iterations`` times
under a counter; the parallel one is the same loop unrolled. Both models and the hardware must agree exactly.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from blockkit import datapath_sequence, fixed_sequence, hardware_sequence, make_block, random_raw

from ugvhdl.blocks import Events
from ugvhdl.fixed import Format
from ugvhdl.ir import build_graph
from ugvhdl.ops import BIT, Datapath, FixedModel, FloatModel, schedule, select
from ugvhdl.sim import run_mission
from ugvhdl.spec import load_design

S13_4 = Format.parse("s13.4")
S12_4 = Format.parse("s12.4")


def _pair(params, fmts):
    par = make_block("atan2", {**params, "architecture": "parallel"}, fmts)
    ser = make_block("atan2", {**params, "architecture": "serial"}, fmts)
    return par, ser


def _dense(rng, fx: Format, fy: Format, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Random vectors, a grid around the origin, and the axes and corners of the input range."""
    g = np.arange(-12, 13)
    gx, gy = np.meshgrid(g, g)
    edge = np.array([fx.min_raw, fx.max_raw, 0, 1, -1])
    ex, ey = np.meshgrid(edge, np.array([fy.min_raw, fy.max_raw, 0, 1, -1]))
    x = np.concatenate([random_raw(rng, fx, n), gx.ravel(), ex.ravel()])
    y = np.concatenate([random_raw(rng, fy, n), gy.ravel(), ey.ravel()])
    lo_x, lo_y = max(fx.min_raw, -12), max(fy.min_raw, -12)
    return np.clip(x, lo_x if fx.signed else 0, fx.max_raw), np.clip(y, lo_y if fy.signed else 0, fy.max_raw)


@pytest.mark.parametrize(
    ("iterations", "width", "fy", "fx"),
    [(16, 24, S13_4, S13_4), (12, 20, S12_4, S12_4), (1, 24, S13_4, S13_4), (2, 16, S13_4, S13_4),
     (3, 12, S13_4, S13_4), (7, 8, Format.parse("u8.3"), S12_4), (20, 32, Format.parse("s16.0"), S13_4)],
)  # fmt: skip
def test_serial_cordic_is_the_parallel_one_bit_for_bit(iterations, width, fy, fx):
    """Dense inputs through both bit-true models (the zero-vector rule included); the float faces agree too."""
    params = {"format": "angle", "iterations": iterations, "width": width}
    par, ser = _pair(params, {"y": fy, "x": fx})
    assert not any(o.kind == "loop" for o in par.datapath.ops)
    assert sum(o.kind == "loop" for o in ser.datapath.ops) == 4
    x, y = _dense(np.random.default_rng(iterations * 100 + width), fx, fy, 30000)
    a, _ = par.fixed_step({"x": x, "y": y}, {}, Events())
    b, _ = ser.fixed_step({"x": x, "y": y}, {}, Events())
    assert np.array_equal(a["out"], b["out"])
    assert np.all(b["out"][(x == 0) & (y == 0)] == 0)
    xf, yf = x * 2.0**-fx.frac, y * 2.0**-fy.frac
    fa, _ = par.float_step({"x": xf, "y": yf}, {})
    fb, _ = ser.float_step({"x": xf, "y": yf}, {})
    assert np.array_equal(fa["out"], fb["out"])


def _python_loop_atan2(block, dp: Datapath, ins) -> None:
    """atan2's micro-rotations as a Python loop over the stages (the block's code before loops were ops)."""
    from ugvhdl.fixed import Overflow, Rounding

    w, zf = Format(True, block.p["width"], 0), block.z_fmt

    def scaled(v, s):
        return v.shift(v.format.frac + s).resize(w)

    zero = dp.const(0, w)
    xs, ys = scaled(ins["x"], block.shift_x).named("xs"), scaled(ins["y"], block.shift_y).named("ys")
    left = (xs < zero).named("left")
    x = select(left, (-xs).resize(w), xs).named("x0")
    y = select(left, (-ys).resize(w), ys).named("y0")
    pi, minus_pi, z0 = dp.const(block.pi, zf), dp.const(-block.pi, zf), dp.const(0, zf)
    z = select(left, select(ys >= zero, pi, minus_pi), z0).named("z0")
    last = len(block.table) - 1
    for i, a in enumerate(block.table):
        if i == block._zero_stage:
            is_zero = ((x == zero) & (y == zero) if i == last else x == zero).named(f"zero{i + 1}")
        up = (y >= zero).named(f"up{i}")
        x_shifted, y_shifted = x.shift(-i).resize(w), y.shift(-i).resize(w)
        angle = dp.const(a, zf)
        x, y, z = (
            select(up, x + y_shifted, x - y_shifted).resize(w).named(f"x{i + 1}"),
            select(up, y - x_shifted, y + x_shifted).resize(w).named(f"y{i + 1}"),
            select(up, z + angle, z - angle).resize(zf).named(f"z{i + 1}"),
        )
    z = select(is_zero, z0, z).named("angle")
    angle = z.resize(block.p["format"], Rounding.ROUND, Overflow.SATURATE)
    dp.output("out", dp.ideal(lambda y, x: np.arctan2(y, x), angle, ins["y"], ins["x"]).named("out"))


def _ops(dp: Datapath) -> list[tuple]:
    return [
        (o.kind, o.fmt, o.name, o.index, [a.index for a in o.args], {k: v for k, v in o.attrs.items() if k != "fn"})
        for o in dp.ops
    ]


@pytest.mark.parametrize("iterations", [1, 2, 3, 16])
def test_the_unrolled_loop_is_the_python_loop_op_for_op(iterations):
    """Folding the index away leaves exactly the ops (kinds, formats, names, numbers) of a Python loop, so the
    parallel registers, their names and the Verilog do not change."""
    block = make_block(
        "atan2",
        {"format": "angle", "iterations": iterations, "width": 24, "architecture": "parallel"},
        {"y": S13_4, "x": S13_4},
    )
    ref = Datapath(block.name)
    _python_loop_atan2(block, ref, {p: ref.input(p, f) for p, f in block.in_formats.items()})
    assert _ops(block.datapath) == _ops(ref)


def _toy(serial: bool) -> Datapath:
    """A loop that uses every feature: a ROM and a shift by the index, a flag captured when i == 2, a
    comparison of the index, a constant of the enclosing datapath, and a state register around the loop."""
    f, one = Format(True, 16, 6), Format(True, 16, 6)
    dp = Datapath("toy")
    a = dp.input("a", f)
    acc = dp.state("acc", f)
    k = dp.const(3 << 6, one, name="k")
    a_k = dp.const(1 << 5, Format(True, 15, 6), name="a_k")
    table = [5, -7, 11, 13, -17, 19]

    def body(i, c):
        s, flag = c
        r = dp.rom(table, [float(v) for v in table], i, f)
        # s >> i: a shift register in the serial hardware; (s + r) >> i: a barrel shifter
        grown = select(s >= k, (s - (s >> i)).resize(f), (((s + r).resize(f) >> i) + a_k).resize(f))
        return grown, select(i == dp.literal(2, i.format), s < k, flag)

    s, flag = dp.loop(len(table), ((a + acc).resize(f), dp.literal(0, BIT)), body, names=("s", "flag"), serial=serial)
    dp.update("acc", select(flag, s, acc).named("acc_next"))
    dp.output("out", s)
    return dp


def _delay(o):
    return {"add": 3.0, "sub": 3.0, "select": 1.0, "compare": 3.0, "vshift": 2.0, "rom": 1.0, "loop": 1.0}.get(
        o.kind, 0.0
    )


def test_a_serial_loop_is_the_unrolled_one_in_both_models_and_in_hardware():
    par, ser = _toy(False), _toy(True)
    assert "vshift" not in {o.kind for o in par.ops} and "rom" not in {o.kind for o in par.ops}
    rng = np.random.default_rng(5)
    f = Format(True, 16, 6)
    a = random_raw(rng, f, 4000)
    acc = np.zeros(len(a), dtype=np.int64)
    for _ in range(3):  # the state register carries the loop's flag-selected result across samples
        (pa, sa, _), (pb, sb, _) = (FixedModel(d).run({"a": a}, {"acc": acc}, len(a)) for d in (par, ser))
        assert np.array_equal(pa["out"], pb["out"]) and np.array_equal(sa["acc"], sb["acc"])
        acc = sa["acc"]
    af = a * 2.0**-6
    fa, fb = (FloatModel(d).run({"a": af}, {"acc": np.zeros(len(a))}, len(a))[0] for d in (par, ser))
    assert np.array_equal(fa["out"], fb["out"])

    vectors = [int(v) for v in a[:40]]
    want = [int(FixedModel(ser).run({"a": np.array([v])}, {"acc": np.zeros(1, dtype=np.int64)}, 1)[0]["out"][0])
            for v in vectors]  # fmt: skip
    ks = []
    for budget in (100.0, 6.5, 3.5):  # one iteration in one cycle and in more
        sched = schedule(ser, _delay, budget)
        (timing,) = sched.loops.values()
        ks.append(timing.k)
        assert timing.shifting  # s >> i: a copy and 0 + 1 + ... + 5 shifts of the shift register
        assert timing.done == timing.start + 6 * timing.k + 21 + 1
        assert sched.latency > timing.done
        assert datapath_sequence(_reset_state(ser), sched, {"a": vectors}) == want
    assert ks[0] == 1 and ks[2] > ks[1] > 1, ks


def _reset_state(dp: Datapath) -> Datapath:
    """The toy without its state update (each simulated sample then starts from acc = 0, like ``want``)."""
    dp.states["acc"].next = None
    return dp


def test_serial_cordic_hardware_equals_the_model():
    """Random vectors (and the origin) through the Amaranth simulation of the serial block."""
    block = make_block(
        "atan2", {"format": "angle", "iterations": 16, "width": 24, "architecture": "serial"}, {"y": S13_4, "x": S13_4}
    )
    (timing,) = block.schedule.loops.values()
    assert block.latency == timing.done + 1  # the zero rule and the rounding behind the loop
    rng = np.random.default_rng(14)
    vectors = {"x": random_raw(rng, S13_4, 150), "y": random_raw(rng, S13_4, 150)}
    vectors["x"][:3], vectors["y"][:3] = [0, 0, 5], [0, 7, 0]
    want = fixed_sequence(block, vectors)
    got = hardware_sequence(block, vectors, spacing=block.latency + 1)
    assert got["out"] == want["out"]


@pytest.mark.parametrize("budget", [4.0, 5.0])
def test_serial_cordic_takes_more_cycles_per_iteration_when_the_clock_asks(budget):
    """A micro-rotation that does not fit the clock period (here a period of ``budget`` ns on Spartan-3A -4,
    the sign test's net to every bit of the adder-subtractors included) gets registers inside the body: k > 1."""
    from ugvhdl.back.family import family

    block = make_block(
        "atan2", {"format": "angle", "iterations": 8, "width": 16, "architecture": "serial"}, {"y": S13_4, "x": S13_4}
    )
    dp = block.datapath
    sched = schedule(dp, [family("xc3sa").op_delays("-4").corner(budget)])
    (timing,) = sched.loops.values()
    assert timing.k >= 2
    assert sched.latency >= 8 * timing.k + 1
    rng = np.random.default_rng(int(budget))
    x, y = random_raw(rng, S13_4, 25), random_raw(rng, S13_4, 25)
    want = FixedModel(dp).run({"x": x, "y": y}, {}, len(x))[0]["out"].tolist()

    got = datapath_sequence(dp, sched, {"x": x, "y": y})
    assert got == want


def serial_design(tmp: Path) -> Path:
    """designs/rc_truck.yaml with the bearing's CORDIC word-serial."""
    text = Path("designs/rc_truck.yaml").read_text()
    anchor = "    width: 24                  # internal x/y width of the CORDIC datapath\n"
    assert anchor in text
    path = tmp / "rc_truck_serial.yaml"
    path.write_text(text.replace(anchor, anchor + "    architecture: serial\n"))
    return path


def test_thesis_design_with_a_serial_bearing_runs_bit_true_in_hardware(tmp_path):
    """The star mission's first 50 samples: the Amaranth controller equals the bit-true model, and the latency
    the controller's timing uses includes the loop's cycles."""
    design = load_design(serial_design(tmp_path))
    g = build_graph(design, "star")
    bearing = g.blocks["bearing"]
    (timing,) = bearing.schedule.loops.values()
    assert timing.n == 16
    assert bearing.latency >= 16 * timing.k + 1
    parallel = build_graph(load_design("designs/rc_truck.yaml"), "star")
    # 16 iterations, each behind a copy and i shifts: more cycles than the parallel CORDIC, far inside the 1 % budget
    assert bearing.latency == timing.done + 1
    assert g.cycles_to_done - parallel.cycles_to_done == bearing.latency - parallel.blocks["bearing"].latency
    assert g.cycles_to_done <= 0.01 * design.clock_hz * design.sample_period
    hw = run_mission(g, "amaranth", time_limit=5.0)
    ref = run_mission(g, "fixed", time_limit=5.0)
    par = run_mission(parallel, "fixed", time_limit=5.0)
    keys = [k for k in ref.rows[0] if k.startswith(("in_", "out_", "state_"))]
    assert hw.samples == ref.samples == 50
    assert [[r[k] for k in keys] for r in hw.rows] == [[r[k] for k in keys] for r in ref.rows]
    assert [[r[k] for k in keys] for r in ref.rows] == [[r[k] for k in keys] for r in par.rows]
    assert hw.cycles == hw.samples * g.cycles_to_done
    assert hw.summary()["bit_true_check"]["agree"]
    assert math.isfinite(bearing.error_bound(1.0))
    from ugvhdl.back.lint import lint_verilog
    from ugvhdl.back.verilog import controller_verilog

    assert lint_verilog(controller_verilog(g, "rc_truck"), "rc_truck") == []


def test_a_loop_body_uses_only_its_carried_values_and_constants():
    f = Format(True, 12, 4)
    for serial in (False, True):
        dp = Datapath("t")
        a, b = dp.input("a", f), dp.input("b", f)
        if serial:  # unrolled, the body is built into the datapath itself and may read anything
            with pytest.raises(ValueError, match="only as carried values"):
                dp.loop(2, (a,), lambda i, c, b=b: ((c[0] + b).resize(f),), names=("a",), serial=True)
        with pytest.raises(TypeError, match=r"returns s13\.4 for carried value 0, which is s12\.4; resize it"):
            dp.loop(2, (a,), lambda i, c: (c[0] + c[0],), names=("a",), serial=serial)
        with pytest.raises(ValueError, match="needs as many names"):
            dp.loop(2, (a,), lambda i, c: c, names=(), serial=serial)


_LOOP_REGISTER = re.compile(
    r'attribute \\ugvhdl_role "loop"\n(?:\s*attribute .*\n)*\s*wire width \d+ (?:signed )?\\(\S+)'
)


@pytest.mark.parametrize("budget", [10.0, 5.0])
def test_a_serial_loop_body_reads_the_registers_that_hold_for_an_iteration_without_copies(budget):
    """The carried values, the index, the shift registers and the index table's register hold for a whole
    iteration: the body's schedule reads them at arrival 0 in any cycle and the hardware reads them directly, so
    the loop's only other registers are those of values the body computes and reads a cycle later. At 10 ns
    the micro-rotation fits one cycle (k = 1) and the start values load the carried registers in the block's
    first cycle (no registers for them)."""
    from amaranth.back import rtlil
    from amaranth.hdl import Module, Signal

    from ugvhdl.back.family import family
    from ugvhdl.fixed import Fixed
    from ugvhdl.ops import emit

    block = make_block(
        "atan2", {"format": "angle", "iterations": 16, "width": 24, "architecture": "serial"}, {"y": S13_4, "x": S13_4}
    )
    dp = block.datapath
    sched = schedule(dp, [family("xc3sa").op_delays("-4").corner(budget)])
    ((lp, t),) = sched.loops.items()
    held = {o.index for ops in lp.shifted.values() for o in ops} | {o.index for o in lp.indexed}
    assert held
    for o in lp.body.live():
        if o.index in held:
            assert t.body.cycle[o.index] == 0 and all(a[o.index] == 0.0 for a in t.body.arrivals)
    m = Module()
    ins = {p: Signal(Fixed(o.fmt), name=f"in_{p}") for p, o in dp.inputs.items()}
    valid = Signal()
    outs, _ = emit(m, dp, sched, ins, valid)
    ports = [valid, *(s.as_value() for s in ins.values()), *(s.as_value() for s in outs.values())]
    regs = set(_LOOP_REGISTER.findall(rtlil.convert(m, ports=ports, emit_src=False)))
    own = {*lp.names, *(f"{lp.names[c]}_shifted" for c in lp.shifted), *(f"{o.name}_reg" for o in lp.indexed)}
    own |= {"i", "to_shift", "busy", "copy", "step", "shift", *(("phase",) if t.k > 1 else ())}
    assert own <= regs
    computed = {o.name for o in lp.body.live() if o.kind not in ("input", "const") and o.index not in held}
    assert regs - own <= computed, regs - own - computed
    if budget == 10.0:
        assert t.k == 1 and regs == own
        assert t.start == 0
    else:
        assert t.k > 1
