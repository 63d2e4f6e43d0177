"""The H-bridge throttle: its spec, its bit-true model (duty steps and direction pin, also from the pilot's stick in
MANUAL) and its hardware in Amaranth's simulator, against that model on every value and every cycle."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from amaranth.sim import Simulator
from test_spec import edit as spec_edit

from ugvhdl.errors import DesignErrors
from ugvhdl.fixed import Format
from ugvhdl.rtl.autopilot import AutopilotCore, AutopilotTop, DutyMapper, HBridgeOutput, HBridgePwm
from ugvhdl.spec import parse_design_text
from ugvhdl.vehicle import AUTO, HOLD, MANUAL, HBridge
from ugvhdl.vehicle.model import duty_map, hbridge_duty, manual_duty, manual_duty_maps, select_duty
from ugvhdl.vehicle.spec import pwm_cycles_per_step

EXAMPLE = Path("examples/rc_truck_autopilot.yaml")
BASE = EXAMPLE.read_text(encoding="utf-8")
FILE = "truck.yaml"
ESC = BASE[BASE.index("    type: esc\n") : BASE.index("    # The plant's motor voltage")]
#: The example with an H-bridge of 64 steps at 20 kHz instead of its ESC.
BRIDGE = "    type: h_bridge\n    frequency: 20 kHz\n    steps: 64\n"


def edit(*changes):
    return spec_edit(*changes, base=BASE, file=FILE)


def errors(text):
    with pytest.raises(DesignErrors) as exc:
        parse_design_text(text, FILE)
    return [str(e) for e in exc.value.errors]


def bridge_design(extra=""):
    text, _ = edit((ESC, BRIDGE + extra))
    return parse_design_text(text, FILE)


def run(dut, bench):
    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()


# --- the spec -----------------------------------------------------------------------------------------------


def test_the_h_bridge_section_resolves_to_cycles_and_the_pilots_ticks():
    t = bridge_design("    min: 1.1 ms\n    neutral: 1.52 ms\n").vehicle.throttle
    assert t == HBridge(20000.0, 64, 78, False, 1.0, t.loc, (1100, 1520, 2000))  # 100 MHz / (20 kHz x 64) = 78.1


@pytest.mark.parametrize(
    "change,expected",
    [
        (
            BRIDGE.replace("    steps: 64\n", "    steps: 4096\n").replace("20 kHz", "§20 kHz"),
            "{0}: error: 'vehicle.throttle.frequency' is 20 kHz, but 4096 steps of 1 cycle of the 100 MHz clock make "
            "24.4141 kHz, 22.1 % off 20 kHz (at most 5 %; a step would need 1.22 cycles): give fewer 'steps' or "
            "another 'frequency'.",
        ),
        (
            BRIDGE + "    neutral: §2.0 ms\n",
            "{0}: error: 'vehicle.throttle.neutral' must be shorter than 'vehicle.throttle.max', but 2.0 ms is not "
            "below 2 ms.",
        ),
    ],
    ids=["frequency-off-after-rounding", "stick-out-of-order"],
)
def test_h_bridge_mistakes_are_located(change, expected):
    text, locs = edit((ESC, change))
    assert errors(text) == [expected.format(*locs)]


def test_a_pwm_step_is_whole_cycles_within_5_percent_of_the_frequency():
    assert pwm_cycles_per_step(12e6, 20e3, 64) == 9  # 20.83 kHz, 4.2 % off
    with pytest.raises(ValueError) as exc:
        pwm_cycles_per_step(12e6, 20e3, 256)
    assert str(exc.value) == (
        "256 steps of 2 cycles of the 12 MHz clock make 23.4375 kHz, 17.2 % off 20 kHz (at most 5 %; a step would "
        "need 2.34 cycles): give fewer 'steps' or another 'frequency'."
    )


# --- the model ----------------------------------------------------------------------------------------------


def test_the_pilots_stick_drives_the_duty_and_the_pin():
    hb = HBridge(20000.0, 64, 78, False, 1.0, None, (1000, 1500, 2000))
    assert [manual_duty(t, hb) for t in (800, 1000, 1250, 1500, 1750, 2000, 2200)] == [
        (64, 1),
        (64, 1),
        (32, 1),
        (0, 0),
        (32, 0),
        (64, 0),
        (64, 0),
    ]
    assert manual_duty(1250, replace(hb, reversed=True)) == (32, 0)
    lopsided = replace(hb, manual=(1100, 1500, 1900))  # 400 ticks each way: 2000 is full, 1300 half reverse
    assert manual_duty(2000, lopsided) == (64, 0) and manual_duty(1300, lopsided) == (32, 1)
    assert [select_duty(mode, (5, 1), (9, 0)) for mode in (MANUAL, AUTO, HOLD)] == [(5, 1), (9, 0), (0, 0)]


# --- the hardware -------------------------------------------------------------------------------------------


def _mapped(dut, raws):
    got = []

    async def bench(ctx):
        assert ctx.get(dut.duty) == 0
        for raw in raws:
            ctx.set(dut.raw, raw)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            ctx.set(dut.raw, 0)  # taken at the strobe
            for _ in range(len(dut.raw) + 2):
                await ctx.tick()
            got.append((ctx.get(dut.duty), ctx.get(dut.dir)))

    run(dut, bench)
    return got


@pytest.mark.parametrize("reversed_", [False, True])
def test_the_duty_mapper_is_hbridge_duty_over_a_whole_format(reversed_):
    fmt = Format.user(True, 10, 6)
    hb = HBridge(20000.0, 100, 50, reversed_, 1.5)  # 96 raw for full scale: 100 steps do not divide it
    m = duty_map(hb, fmt)
    raws = list(range(fmt.min_raw, fmt.max_raw + 1))
    got = _mapped(DutyMapper(m, m, fmt.width), raws)
    assert got == [hbridge_duty(r, m) for r in raws]
    assert got[0] == (100, int(not reversed_)) and got[-1] == (100, int(reversed_))  # saturated beyond 1.5 V


def test_the_manual_mapper_is_manual_duty_for_every_pulse_the_capture_takes():
    hb = HBridge(20000.0, 256, 20, False, 1.0, None, (1100, 1520, 1900))
    above, below = manual_duty_maps(hb)
    ticks = list(range(800, 2201, 3))
    got = _mapped(DutyMapper(above, below, 14), [t - 1520 for t in ticks])
    assert got == [manual_duty(t, hb) for t in ticks]


def test_the_pwm_is_high_for_its_duty_in_every_period_and_changes_only_between_periods():
    steps, cps = 8, 3
    dut = HBridgePwm(steps, cps)
    plan = [(3, 1), (0, 0), (8, 0), (5, 1), (1, 0)]
    periods = []

    async def bench(ctx):
        for cycle in range(steps * cps * (len(plan) + 1)):
            if cycle % (steps * cps) == 7:  # a new command mid-period: it waits for the next one
                duty, d = plan[min(cycle // (steps * cps), len(plan) - 1)]
                ctx.set(dut.duty, duty)
                ctx.set(dut.direction, d)
            if cycle % (steps * cps) == 0:
                periods.append([])
            periods[-1].append((ctx.get(dut.pwm), ctx.get(dut.dir)))
            await ctx.tick()

    run(dut, bench)
    assert periods[0] == [(0, 0)] * (steps * cps)  # power-on: off
    for (duty, d), period in zip(plan, periods[1:], strict=True):
        assert period == [(1, d)] * (duty * cps) + [(0, d)] * ((steps - duty) * cps)


def test_the_bridge_output_follows_the_mode_like_the_model():
    fmt = Format.user(True, 10, 6)
    hb = HBridge(20000.0, 16, 2, False, 1.0, None, (1000, 1500, 2000))
    dut = HBridgeOutput(hb, fmt, 2200, 2)
    period = 16 * 2
    cases = [(MANUAL, 1250, 40), (AUTO, 1250, -40), (HOLD, 1900, 64), (AUTO, 1900, 64), (MANUAL, 1900, 0)]
    seen = []

    async def bench(ctx):
        for mode, rc, raw in cases:
            ctx.set(dut.mode, mode)
            ctx.set(dut.rc, rc)
            ctx.set(dut.raw, raw)
            ctx.set(dut.rc_valid, 1)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.rc_valid, 0)
            ctx.set(dut.start, 0)
            for _ in range(2 * period):  # the products are made, the next period takes them
                await ctx.tick()
            high = 0
            for _ in range(period):
                high += ctx.get(dut.pwm)
                d = ctx.get(dut.dir)
                await ctx.tick()
            seen.append((high // 2, d))

    run(dut, bench)
    m = duty_map(hb, fmt)
    assert seen == [select_duty(mode, manual_duty(rc, hb), hbridge_duty(raw, m)) for mode, rc, raw in cases]
    assert seen == [(8, 1), (10, 1), (0, 0), (16, 0), (13, 0)]


# --- the autopilot top --------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::amaranth.hdl.UnusedElaboratable")
def test_the_autopilot_top_puts_the_bridge_on_the_esc_and_direction_pins():
    from amaranth.hdl import Fragment

    from boards import get_board
    from ugvhdl.ir import build_graph

    design = bridge_design()
    graph = build_graph(design, None, clock_hz=12e6)
    platform = get_board("icebreaker")()
    top = AutopilotTop.for_platform(graph, "icebreaker", platform)
    assert top.core.cycles_per_step == 9
    Fragment.get(top, platform)
    got = {r.name: r.ios[0].names[0] for r in platform.resources.values() if r.name in ("esc", "direction")}
    assert got == {"esc": "pmod_1:2", "direction": "pmod_1:3"}
    slow = replace(design.vehicle, throttle=replace(design.vehicle.throttle, steps=256))
    with pytest.raises(ValueError, match=r"256 steps of 2 cycles of the 12 MHz clock make 23\.4375 kHz"):
        AutopilotCore(graph, clk_hz=12e6, vehicle=slow)


@pytest.mark.filterwarnings("ignore::amaranth.hdl.UnusedElaboratable")
def test_the_core_passes_the_pilots_stick_to_the_bridge_in_manual_and_stops_it_in_hold():
    """The core at its pins, scaled down (2 cycles a tick, 60-tick receiver frames, a PWM of 8 steps of 3 cycles):
    stopped while the receiver is unheard (HOLD), then the throttle stick's duty and direction in MANUAL."""
    import numpy as np

    from ugvhdl.ir import build_graph

    design = bridge_design()
    v = design.vehicle
    out = {"period": 60, "low": 20, "centre": 30, "high": 40}
    rx = replace(v.receiver, pulse_min=15, pulse_max=45, manual_below=26, auto_above=34, lost_after=150)
    hb = replace(v.throttle, steps=8, manual=(20, 30, 40))
    vehicle = replace(v, steering=replace(v.steering, **out), throttle=hb, receiver=rx)
    clk = 115_200.0 * 4  # the UART at 4 cycles a bit; 8 steps of 3 cycles make 19.2 kHz, 4 % off 20 kHz
    graph = build_graph(design, None, clock_hz=clk)
    core = AutopilotCore(graph, clk_hz=clk, vehicle=vehicle, cycles_per_tick=2, sample_period_cycles=400)
    assert core.cycles_per_step == 3
    cycles, change = 3000, 1500

    def channel(width, start, stop):
        pin = np.zeros(cycles, dtype=np.uint8)
        for t in range(start, stop - 2 * width, 120):
            pin[t : t + 2 * width] = 1
        return pin

    steer, mode = channel(25, 10, cycles), channel(20, 50, cycles)
    throttle = channel(35, 30, change) | channel(24, change + 30, cycles)
    pwm, direction = np.zeros(cycles, dtype=np.uint8), np.zeros(cycles, dtype=np.uint8)

    async def bench(ctx):
        for k in range(cycles):
            ctx.set(core.rc, int(steer[k] | throttle[k] << 1 | mode[k] << 2))
            pwm[k], direction[k] = ctx.get(core.esc), ctx.get(core.throttle_dir)
            await ctx.tick()

    sim = Simulator(core)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    per = [(int(pwm[t : t + 24].sum()) // 3, int(direction[t])) for t in range(0, cycles - 24, 24)]
    assert per[0] == (0, 0)  # HOLD from power-on: the receiver has not been heard
    assert per[1000 // 24] == manual_duty(35, hb) == (4, 0)  # 5 ticks of 10 above neutral: half of 8 steps
    assert per[-1] == manual_duty(24, hb) == (5, 1)  # 6 ticks of 10 below: 4.8 -> 5 steps, reversing


def test_an_unsigned_command_with_its_top_bit_set_drives_forward():
    fmt = Format.user(False, 8, 6)  # 0 .. 3.98 V: raw 200 has its top bit set
    hb = HBridge(20000.0, 16, 2, False, 4.0, None, (1000, 1500, 2000))
    dut = HBridgeOutput(hb, fmt, 2200, 2)
    seen = []

    async def bench(ctx):
        ctx.set(dut.mode, AUTO)
        for raw in (200, 255, 64):
            ctx.set(dut.raw, raw)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            for _ in range(64):
                await ctx.tick()
            high = 0
            for _ in range(32):
                high += ctx.get(dut.pwm)
                await ctx.tick()
            seen.append((high // 2, ctx.get(dut.dir)))

    run(dut, bench)
    m = duty_map(hb, fmt)
    assert seen == [hbridge_duty(r, m) for r in (200, 255, 64)] == [(13, 0), (16, 0), (4, 0)]


def test_the_examples_h_bridge_alternative_checks_and_fits_the_icebreaker():
    """The H-bridge the example offers in its comments, uncommented in place of its ESC."""
    lines = BASE[BASE.index("    # A brushed motor") :].splitlines()[1:]
    block = "".join(line.replace("    #   ", "    ", 1) + "\n" for line in lines if line.startswith("    #   "))
    text, _ = edit((ESC, block))
    t = parse_design_text(text, FILE).vehicle.throttle
    assert t == HBridge(20000.0, 64, 78, False, 1.0, t.loc, (1000, 1500, 2000))
    assert pwm_cycles_per_step(12e6, t.frequency, t.steps) == 9


@pytest.mark.filterwarnings("ignore::amaranth.hdl.UnusedElaboratable")
def test_in_auto_the_bridge_follows_the_bit_true_models_motor_voltage_sample_by_sample():
    """The core at its pins as tests/test_autopilot_top.py drives it (a sensor frame, then the switch to AUTO, the
    wheel still): the duties and directions the PWM shows, period by period, are hbridge_duty of the bit-true
    model's motor voltage, sample after sample (each held for the periods of its sample)."""
    import numpy as np
    from test_autopilot_top import CLK, SAMPLE, TICK, _rc, _uart

    from ugvhdl.ir import build_graph
    from ugvhdl.link.frame import FrameCodec
    from ugvhdl.sim.backends import FixedBackend

    design = bridge_design()
    v = design.vehicle
    rx = replace(v.receiver, pulse_min=15, pulse_max=45, manual_below=26, auto_above=34, lost_after=150)
    hb = replace(v.throttle, frequency=CLK / 32, steps=32, manual=(20, 30, 40))  # a step a cycle
    vehicle = replace(v, steering=replace(v.steering, period=60, low=20, centre=30, high=40), throttle=hb, receiver=rx)
    graph = build_graph(design, None, clock_hz=CLK)
    core = AutopilotCore(graph, clk_hz=CLK, vehicle=vehicle, cycles_per_tick=TICK, sample_period_cycles=SAMPLE)
    step = 32 * core.cycles_per_step  # cycles of a PWM period
    cycles, auto_at = 6000, 1500
    rc = [_rc(cycles, 25, 10, cycles), _rc(cycles, 35, 30, cycles), _rc(cycles, 20, 50, auto_at)]
    rc[2] |= _rc(cycles, 40, auto_at + 50, cycles)
    backend = FixedBackend(core.graph)
    real = {"x": 3.0, "y": -2.0, "heading": 0.4, "velocity": 0.0}  # the wheel stands: 0 counts, 0 m/s
    raw_in = backend.gateway_in_one({k: np.array([x]) for k, x in real.items()})
    line = np.ones(cycles, dtype=np.uint8)
    assert _uart(line, 200, FrameCodec(core.rx_fields).encode(7, {**raw_in, "flags": 0})) < auto_at
    pwm, direction = np.zeros(cycles, dtype=np.uint8), np.zeros(cycles, dtype=np.uint8)

    async def bench(ctx):
        for k in range(cycles):
            ctx.set(core.rc, int(rc[0][k] | rc[1][k] << 1 | rc[2][k] << 2))
            ctx.set(core.rx, int(line[k]))
            pwm[k], direction[k] = ctx.get(core.esc), ctx.get(core.throttle_dir)
            await ctx.tick()

    sim = Simulator(core)
    sim.add_clock(1 / CLK)
    sim.add_testbench(bench)
    sim.run()
    start = auto_at - auto_at % step
    shown = [
        (int(pwm[t : t + step].sum()) // core.cycles_per_step, int(direction[t])) for t in range(start, 5800, step)
    ]
    runs = [d for i, d in enumerate(shown) if i == 0 or d != shown[i - 1]]
    m = duty_map(hb, design.outputs["motor_voltage"].format)
    model = []
    for _ in range(len(runs) + 5):
        out = backend.compute({n: np.array([x]) for n, x in real.items()}).outputs_raw["motor_voltage"][0]
        model.append(hbridge_duty(int(out), m))
    expect = [d for i, d in enumerate(model) if i == 0 or d != model[i - 1]]
    assert len(expect) >= 4  # the PI integrates: the duty rises sample by sample
    # MANUAL's stick (35 of 20/30/40: half forward), stopped in AUTO until the first sample's result, then the model
    assert runs == [manual_duty(35, hb), (0, 0), *expect] and manual_duty(35, hb) == (16, 0)
