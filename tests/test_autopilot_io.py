"""The autopilot's I/O units in Amaranth's simulator, cycle by cycle against the bit-true models of ugvhdl.vehicle.

Clocks and periods are scaled down (a few clock cycles a tick, tens of ticks a period) so each runs in seconds;
the units take them as parameters, so nothing but the numbers differs from the truck's 1 µs and 20 ms.
"""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import replace

import pytest
from amaranth.hdl import Module, Signal
from amaranth.sim import Simulator

from ugvhdl.fixed import Format
from ugvhdl.rtl.autopilot import (
    PIN_LATENCY,
    EncoderDecoder,
    ModeLogic,
    PulseCapture,
    PulseGenerator,
    PulseMapper,
    PulseSelect,
    TickGenerator,
)
from ugvhdl.spec import load_design
from ugvhdl.vehicle import AUTO, HOLD, MANUAL, Encoder, ModeState, Receiver, mode_step, pulse_map, pulse_ticks
from ugvhdl.vehicle.model import encoder_counts, encoder_phases, encoder_position, select_pulse

DESIGN = load_design("examples/rc_truck_autopilot.yaml")
#: The capture's two synchroniser stages, like the decoder's.
SYNC = 2


def run(dut, bench, clock=True):
    sim = Simulator(dut)
    if clock:
        sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()


@pytest.mark.parametrize("n", [1, 3, 5])
def test_a_tick_every_n_cycles(n):
    ticks = []

    async def bench(ctx):
        for _ in range(4 * n):
            ticks.append(ctx.get(dut.tick))
            await ctx.tick()

    dut = TickGenerator(n)
    top = Module()
    top.submodules.dut = dut
    toggle = Signal()
    top.d.sync += toggle.eq(~toggle)  # a clock domain for the simulator where the tick has no register (n = 1)
    run(top, bench)
    assert ticks == [int(k % n == n - 1) for k in range(4 * n)]


class _Chain:
    """A tick, a pulse generator and a capture reading its pin: the servo output looped back to a receiver input."""

    def __init__(self, n, period, pulse_min, pulse_max, lost_after, init=0):
        self.m = Module()
        self.m.submodules.tick = self.tick = TickGenerator(n)
        self.m.submodules.gen = self.gen = PulseGenerator(period, 8, init)
        self.m.submodules.cap = self.cap = PulseCapture(pulse_min, pulse_max, lost_after)
        self.m.d.comb += [
            self.gen.tick.eq(self.tick.tick),
            self.cap.tick.eq(self.tick.tick),
            self.cap.pin.eq(self.gen.pin),
        ]


def test_each_pulse_is_its_width_in_ticks_and_reads_back_exactly():
    n, period = 3, 40
    chain = _Chain(n, period, pulse_min=8, pulse_max=30, lost_after=100, init=20)
    widths = [20, 10, 15, 5, 30, 31, 12, 8]  # 5 and 31 are outside 8..30: not captured
    pins, captured, frames = [], [], []

    async def bench(ctx):
        w = iter(widths[1:])
        valid = 0
        for k in range(len(widths) * period * n + 6):
            pins.append(ctx.get(chain.gen.pin))
            if valid:
                captured.append(ctx.get(chain.cap.width))  # the width a cycle after its strobe
            valid = ctx.get(chain.cap.valid)
            if ctx.get(chain.gen.frame):
                frames.append(k)
                ctx.set(chain.gen.width, next(w, 0))
            elif k % 7 == 3:
                ctx.set(chain.gen.width, 99)  # a change between frames is not seen until the next frame
            await ctx.tick()

    run(chain.m, bench)
    starts = [0] + [f + 1 for f in frames]
    highs = [sum(pins[a:b]) for a, b in itertools.pairwise(starts)]
    assert highs == [w * n for w in widths[: len(highs)]]
    assert all(b - a == period * n for a, b in itertools.pairwise(starts[1:]))
    assert captured == [w for w in widths if 8 <= w <= 30]


def test_the_capture_counts_the_ticks_of_any_pulse_and_says_when_the_receiver_is_lost():
    """Pulses not aligned with the tick: the width is the ticks seen while the synchronised pin is high."""
    n, lost_after = 4, 12
    rng = random.Random(7)
    pins = []
    for _ in range(40):
        pins += [1] * rng.randint(1, 40) + [0] * rng.randint(1, 20)
    pins += [0] * (lost_after + 3) * n
    dut = PulseCapture(pulse_min=3, pulse_max=8, lost_after=lost_after)
    ticks = [int(k % n == n - 1) for k in range(len(pins))]
    captured, lost, valid = [], [], []

    async def bench(ctx):
        for k, p in enumerate(pins):
            ctx.set(dut.pin, p)
            ctx.set(dut.tick, ticks[k])
            if ctx.get(dut.valid):
                valid.append(k)
            if k - 1 in valid:
                captured.append((k - 1, ctx.get(dut.width)))  # the width a cycle after its strobe
            lost.append(ctx.get(dut.lost))
            await ctx.tick()

    run(dut, bench)
    expected, k = [], 0
    while k < len(pins):
        if pins[k]:
            e = k
            while pins[e]:
                e += 1
            count = sum(ticks[k + SYNC : e + SYNC])
            if 3 <= count <= 8:
                expected.append((e + SYNC, count))
            k = e
        k += 1
    assert captured == expected and len(expected) > 5 and len(valid) == len(expected)
    # lost from power-on until the first valid pulse, then again once lost_after ticks have passed without one
    first = expected[0][0]
    assert all(lost[:first]) and not lost[first + 1]
    last = expected[-1][0]
    ticks_after = [k for k in range(last + 1, len(pins)) if ticks[k]]
    assert lost.index(1, last + 1) == ticks_after[lost_after - 1] + 1


def _angles(cycles, strobes, rng, single):
    """A wheel turning forward and back at up to one count a cycle; a single-channel wheel turns back only where
    the decoder's samples begin (its counts have no sign)."""
    theta, t, speed = [], 0.0, 0.0
    turns = {s - PIN_LATENCY for s in strobes}
    for k in range(cycles):
        turn = k - 1 in turns  # the step after a sample's first angle
        if turn if single else rng.random() < 0.01:
            speed = rng.uniform(-0.9, 0.9) * 2 * math.pi / 64
        t += speed
        theta.append(t)
    return theta


@pytest.mark.parametrize("quadrature", [True, False])
def test_the_decoder_counts_what_the_model_counts_from_the_wheel_angle(quadrature):
    enc = Encoder(64, quadrature, 400.0, 12, 0.05)
    rng = random.Random(3)
    cycles = 2500
    strobes = sorted(rng.sample(range(10, cycles - 5), 25))
    theta = _angles(cycles, strobes, rng, single=not quadrature)
    dut = EncoderDecoder(enc.counter_bits, quadrature)
    counts = []

    async def bench(ctx):
        for k in range(cycles):
            a, b = encoder_phases(encoder_position(theta[k], 64), quadrature)
            ctx.set(dut.a, a)
            ctx.set(dut.b, b)
            ctx.set(dut.sample, k in strobes)
            if k - 1 in strobes:
                counts.append(ctx.get(dut.count))
            await ctx.tick()
        assert not ctx.get(dut.skipped)

    run(dut, bench)
    at = [0.0] + [theta[s - PIN_LATENCY] for s in strobes]
    expected = [encoder_counts(a, b, enc) for a, b in itertools.pairwise(at)]
    assert counts == expected and any(c < 0 for c in expected) == quadrature and max(map(abs, expected)) > 10


def test_a_wheel_too_fast_for_the_clock_is_flagged():
    dut = EncoderDecoder(8)
    seen = []

    async def bench(ctx):
        for k, pos in enumerate([0, 1, 3, 3, 3, 3]):  # 1 -> 3 skips a state: its direction is unknown
            a, b = encoder_phases(pos, True)
            ctx.set(dut.a, a)
            ctx.set(dut.b, b)
            ctx.set(dut.sample, k == 5)
            await ctx.tick()
        seen.append((ctx.get(dut.count), ctx.get(dut.skipped)))

    run(dut, bench)
    assert seen == [(1, 1)]


@pytest.mark.parametrize("until", ["manual", "recovered"])
def test_the_mode_logic_is_the_model_on_every_cycle(until):
    rx: Receiver = DESIGN.vehicle.receiver
    dut = ModeLogic(rx, until)
    rng = random.Random(11 if until == "manual" else 12)
    lost = stale = done = False
    steps = []
    for _ in range(3000):
        lost = (not lost) if rng.random() < 0.01 else lost
        stale = (not stale) if rng.random() < 0.02 else stale
        done = (not done) if rng.random() < 0.005 else done
        pulse = rng.choice((1000, 1299, 1300, 1301, 1500, 1699, 1700, 2000)) if rng.random() < 0.1 else None
        steps.append((pulse, lost, stale, done))
    got = []

    async def bench(ctx):
        for pulse, rc_lost, s, d in steps:
            got.append((ctx.get(dut.mode), ctx.get(dut.cause), ctx.get(dut.switch)))
            ctx.set(dut.mode_valid, pulse is not None)
            ctx.set(dut.mode_pulse, pulse or 0)
            ctx.set(dut.rc_lost, rc_lost)
            ctx.set(dut.stale, s)
            ctx.set(dut.mission_done, d)
            await ctx.tick()

    run(dut, bench)
    state, expected = ModeState(), []
    for pulse, rc_lost, s, d in steps:
        expected.append((state.mode, state.cause, state.switch))
        state = mode_step(state, rx, until, mode_pulse=pulse, rc_lost=rc_lost, stale=s, mission_done=d)
    assert got == expected
    assert {m for m, _, _ in got} == {MANUAL, AUTO, HOLD}


def test_the_pulse_select_is_the_model():
    out = DESIGN.vehicle.steering
    dut = PulseSelect(out, DESIGN.vehicle.receiver.pulse_max)
    cases = [(mode, rc, 1234) for mode in (MANUAL, AUTO, HOLD, 3) for rc in (0, 800, 999, 1000, 1700, 2000, 2001, 2200)]
    got = []

    async def bench(ctx):
        for mode, rc, auto in cases:
            ctx.set(dut.mode, mode)
            ctx.set(dut.rc, rc)
            ctx.set(dut.auto, auto)
            got.append(ctx.get(dut.pulse))

    run(dut, bench, clock=False)
    assert got == [select_pulse(mode, rc, auto, out) for mode, rc, auto in cases]


def _mapped(dut, raws):
    """Each raw through the mapper: a start strobe, then the ticks once it is ready again."""
    got = []

    async def bench(ctx):
        assert ctx.get(dut.ticks) == dut.map.centre and ctx.get(dut.ready)
        for raw in raws:
            ctx.set(dut.raw, raw)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            ctx.set(dut.raw, 0)  # the command is taken at the strobe
            await ctx.tick().until(dut.ready)
            got.append(ctx.get(dut.ticks))

    run(dut, bench)
    return got


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_pulse_mapper_is_pulse_ticks_bit_for_bit(reversed_):
    fmt = DESIGN.outputs["steering"].format
    m = pulse_map(replace(DESIGN.vehicle.steering, reversed=reversed_), fmt)
    rng = random.Random(5)
    raws = [fmt.min_raw, fmt.max_raw, 0, 1, -1, m.limit, -m.limit, m.limit + 1, -m.limit - 1]
    raws += [rng.randint(-m.limit - 100, m.limit + 100) for _ in range(400)]
    raws += [rng.randint(fmt.min_raw, fmt.max_raw) for _ in range(100)]
    got = _mapped(PulseMapper(m, fmt.width), raws)
    assert got == [pulse_ticks(r, m) for r in raws]


def test_the_esc_mapper_of_a_narrow_format_over_its_whole_range():
    fmt = Format.user(True, 10, 6)
    m = pulse_map(DESIGN.vehicle.throttle, fmt)
    raws = list(range(fmt.min_raw, fmt.max_raw + 1))
    got = _mapped(PulseMapper(m, fmt.width), raws)
    assert got == [pulse_ticks(r, m) for r in raws]
    assert min(got) == 1000 and max(got) == 2000


@pytest.mark.parametrize("quadrature", [True, False])
def test_the_count_scaler_is_counts_raw_bit_for_bit(quadrature):
    from ugvhdl.rtl.autopilot import CountScaler
    from ugvhdl.vehicle.model import count_scale, counts_raw

    enc = replace(DESIGN.vehicle.encoder, quadrature=quadrature, counter_bits=12)
    fmt = Format.user(True, 10, 6)  # 3.14 raw a count (0.049 m/s): saturates from 163 counts on
    scale = count_scale("velocity", enc, 0.1, fmt)
    lo, hi = (-2048, 2047) if quadrature else (0, 4095)
    rng = random.Random(9)
    counts = [lo, hi, 0, 1, 162, 163, 164] + [rng.randint(-200, 200) for _ in range(100)]
    counts += [rng.randint(lo, hi) for _ in range(50)]
    counts = [c for c in counts if lo <= c <= hi]
    if quadrature:
        counts += [-1, -162, -163, -164]
    dut = CountScaler(scale, enc.counter_bits, quadrature)
    got = []

    async def bench(ctx):
        for c in counts:
            ctx.set(dut.counts, c)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            for _ in range(dut.latency()):
                await ctx.tick()
            assert ctx.get(dut.ready)
            got.append(ctx.get(dut.raw))

    run(dut, bench)
    assert got == [counts_raw(c, scale) for c in counts]
    assert fmt.max_raw in got and (fmt.min_raw in got) == quadrature
