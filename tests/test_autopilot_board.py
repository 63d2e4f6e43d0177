"""The whole autopilot top at its pins (issue 24, item 5): Verilator at the iCEBreaker's 12 MHz, every cycle
(:mod:`ugvhdl.sim.board_level`), the truck model in the loop through the decoded PWM pulses.

In AUTO the closed loop through the pins is the bit-true model's (``simulate -b fixed`` with the vehicle
section, on the graph the board runs) on every sample of 20.1 s of each mission, compared as integers (pulse
widths in ticks, encoder counts, the core's outputs and status from telemetry) and the truck's state exactly.
Scenarios: a human takes over and hands back, the receiver goes silent, the companion's frames stop and resume,
a mission uploaded through ``rx`` in MANUAL is flown (and a corrupted upload keeps it), an upload in AUTO is
refused. Each prints its reaction times measured at the pins.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ugvhdl.link.frame import ESC, FLAG, FrameCodec
from ugvhdl.link.mission import OPS, STATUS
from ugvhdl.sim.backends import FixedBackend
from ugvhdl.sim.board_level import FRAME_GUARD, BoardLevel, Period
from ugvhdl.sim.loop import run_mission
from ugvhdl.spec import MissionSpec, load_design
from ugvhdl.vehicle import AUTO, HOLD, MANUAL, pulse_map, pulse_ticks
from ugvhdl.vehicle.model import CAUSE_NONE, CAUSE_RC_LOST, CAUSE_STALE, count_scale, counts_raw, reenter

EXAMPLE = "examples/rc_truck_autopilot.yaml"
DESIGN = load_design(EXAMPLE)
V = DESIGN.vehicle
FRAMES = 5  # receiver and PWM frames (20 ms) a sample period (100 ms)
CENTRE = {"steering": V.steering.centre, "throttle": V.throttle.centre}
SWITCH = {MANUAL: 1000, AUTO: 2000}  # ticks of 1 us: the mode channel's two positions
AUTO_FROM = 5  # the receiver's frame where the switch goes to AUTO: the first AUTO sample is strobe 2
FIRST = 2


def _pilot(*spells):
    """The receiver: ``(from frame, mode, steering, throttle)`` spells (None for mode: silent)."""

    def receiver(f):
        _, mode, steering, throttle = [s for s in spells if s[0] <= f][-1]
        return None if mode is None else {"steering": steering, "throttle": throttle, "mode": SWITCH[mode]}

    return receiver


def _auto(p: Period):
    """The telemetry of the sample computed at the period's strobe in AUTO, or None."""
    frames = [f.values for _, f in p.telemetry if f.values["mode"] == AUTO]
    assert len(frames) <= 1
    return frames[0] if frames else None


def _ticks(board, raw):
    fmts, v = board.graph.design.outputs, board.vehicle
    return (
        pulse_ticks(raw[0], pulse_map(v.steering, fmts["steering"].format)),
        pulse_ticks(raw[1], pulse_map(v.throttle, fmts["motor_voltage"].format)),
    )


def _model(board, periods, re_enter=True, graph=None):
    """The bit-true model's raw (steering, motor voltage) of each AUTO sample, from the inputs the board had:
    the last sensor frame it latched, the encoder's counts; re-entered at the start of each AUTO spell. ``graph``:
    the board's (default) or the one of a mission uploaded before the first AUTO sample."""
    graph = board.graph if graph is None else graph
    backend = FixedBackend(graph)
    out, last, spell = {}, None, False
    for p in periods:
        last = p.sent if p.sent is not None else last
        if _auto(p) is None:
            spell = False
            continue
        if not spell and re_enter:
            backend.states = reenter(graph, backend.states)
        spell = True
        real = {}
        for name, inp in graph.design.inputs.items():
            fmt = inp.format
            raw = counts_raw(p.counts, count_scale(name, board.vehicle.encoder, DESIGN.sample_period, fmt))
            real[name] = np.array([(raw if name in board.core.encoder_inputs else last[name]) * 2.0**-fmt.frac])
        res = backend.compute(real)
        out[p.j] = (int(res.outputs_raw["steering"][0]), int(res.outputs_raw["motor_voltage"][0]))
    return out


def _check_auto_samples(board, periods, model):
    """Every AUTO sample: telemetry's outputs are the model's, and the frame it latched the newest complete one; the
    pins carry their ticks from the period's second frame on (but in a spell's last, which AUTO may leave)."""
    latched = None
    for p, after in zip(periods, [*periods[1:], None], strict=True):
        latched = p.seq if p.sent is not None else latched
        t = _auto(p)
        if t is None:
            continue
        assert (t["steering"], t["motor_voltage"]) == model[p.j], p.j
        assert t["frame_seq"] == latched and t["encoder_count"] == p.counts, p.j
        if after is not None and _auto(after) is not None:  # AUTO to the period's end (the last one may not be)
            ticks = _ticks(board, model[p.j])
            assert p.drive == ticks and set(p.servo[1:]) == {ticks[0]} and set(p.esc[1:]) == {ticks[1]}, p.j


def _check_trace(periods, rows):
    """The periods of an AUTO spell from power-on (or a new mission) equal the bit-true model's rows sample by
    sample: the truck's state to the last bit, the frames, the counts, the outputs, the waypoint and the pulses."""
    assert len(rows) == len(periods)
    before = None
    for row, p in zip(rows, periods, strict=True):
        t = _auto(p)
        assert t is not None and t["samples"] == (row["sample"] + 1) % 256, p.j
        assert {k: row[k] for k in p.truck} == p.truck, p.j  # the same truck, to the last bit
        assert {k: p.sent[k] for k in ("x", "y", "heading")} == {k: row[f"in_{k}"] for k in ("x", "y", "heading")}
        assert t["frame_seq"] == p.seq and row["io_encoder_counts"] == p.counts == t["encoder_count"], p.j
        assert (t["steering"], t["motor_voltage"]) == (row["out_steering"], row["out_motor_voltage"]), p.j
        assert (t["waypoint"], t["arrived"]) == (row["state_planner.index"], row["state_planner.arrived"]), p.j
        ticks = (row["io_steering_ticks"], row["io_throttle_ticks"])
        assert p.drive == ticks and set(p.servo[1:]) == {ticks[0]} and set(p.esc[1:]) == {ticks[1]}, p.j
        if before is not None:  # the period's first frame still carries the sample before
            assert (p.servo[0], p.esc[0]) == before, p.j
        before = ticks


def _first_pulse(board, pin, after, width):
    return next(t for t, w in board.pulses[pin] if t >= after and w == width * board.cycles_per_tick)


def _resumed(board, p):
    """The start of the first pulse of the first sample of an AUTO spell: its period's second PWM frame."""
    return next(t for t, _ in board.pulses["servo"] if t >= p.strobe + board.frame_cycles)


def _ms(board, cycles):
    return round(cycles / board.clk_hz * 1e3, 3)


@pytest.mark.slow(minutes=2)
@pytest.mark.parametrize("mission", list(DESIGN.missions))
def test_auto_trace_at_the_pins_equals_the_bit_true_model(mission):
    samples = 201  # 20.1 s
    board = BoardLevel(DESIGN, mission)
    board.fly(FIRST + samples, _pilot((0, MANUAL, *CENTRE.values()), (AUTO_FROM, AUTO, *CENTRE.values())))
    rows = run_mission(board.graph, "fixed", time_limit=samples * DESIGN.sample_period).rows
    _check_trace(board.periods[FIRST:], rows)
    # a real flight: the truck went tens of metres, steered both ways and changed speed
    assert max(abs(r["x"]) + abs(r["y"]) for r in rows) > 30
    assert len({r["io_steering_ticks"] for r in rows}) > 10 and len({r["io_throttle_ticks"] for r in rows}) > 10
    assert not any(f.values["link_errors"] for _, f in board.telemetry)


@pytest.mark.slow(minutes=1)
def test_a_human_takes_over_mid_mission_and_hands_back():
    take, back, end = AUTO_FROM + 5 * 20, AUTO_FROM + 5 * 30, 46  # frames; periods flown
    human = (1800, 1700)  # steering right, throttle forward
    board = BoardLevel(DESIGN, "star")
    board.fly(
        end,
        _pilot(
            (0, MANUAL, *CENTRE.values()),
            (AUTO_FROM, AUTO, *CENTRE.values()),
            (take, MANUAL, *human),
            (back, AUTO, *CENTRE.values()),
        ),
    )
    ps = board.periods
    F = board.frame_cycles
    auto = [p.j for p in ps if _auto(p) is not None]
    first, second = [j for j in auto if j * FRAMES <= take], [j for j in auto if j * FRAMES > take]
    assert first == list(range(FIRST, take // FRAMES + 1)) and second == list(range(back // FRAMES + 1, end))
    # MANUAL: the receiver's pulses pass through from the next PWM frame, and no sample is computed
    mode_fall = [t + w for t, w in board.rc_pulses["mode"]]
    took = mode_fall[take]
    manual = [p for p in ps if take // FRAMES < p.j <= back // FRAMES]
    held = {f.values["samples"] for p in manual for _, f in p.telemetry}
    assert held == {len(first)} and {f.values["mode"] for p in manual for _, f in p.telemetry} == {MANUAL}
    servo_at = _first_pulse(board, "servo", took, human[0])
    esc_at = _first_pulse(board, "esc", took, human[1])
    tick = board.cycles_per_tick
    assert {w for t, w in board.pulses["servo"] if servo_at <= t < mode_fall[back]} == {human[0] * tick}
    assert {w for t, w in board.pulses["esc"] if esc_at <= t < mode_fall[back]} == {human[1] * tick}
    assert servo_at - took <= F and esc_at - took <= F
    # handed back: every sample from the first is the model re-entered where the human left the truck
    model = _model(board, ps)
    _check_auto_samples(board, ps, model)
    held_state = _model(board, ps, re_enter=False)
    assert held_state[second[0]][1] != model[second[0]][1]  # the PI's integral was reset, not held
    moved = ps[second[0]].truck
    assert abs(moved["x"] - ps[first[-1]].truck["x"]) + abs(moved["y"] - ps[first[-1]].truck["y"]) > 1
    handed = mode_fall[back]
    resumed = _resumed(board, ps[second[0]])
    assert resumed - handed <= board.sample_cycles + F
    # until then the outputs are centred and neutral, as at power-on: not the last command before the takeover
    for pin, centre in (("servo", CENTRE["steering"]), ("esc", CENTRE["throttle"])):
        between = [w for t, w in board.pulses[pin] if mode_fall[back] < t < resumed]
        assert len(between) == FRAMES and set(between) == {centre * tick}, pin
    print(
        f"\nboard-level takeover: receiver's pulse at the servo {_ms(board, servo_at - took)} ms, at the ESC "
        f"{_ms(board, esc_at - took)} ms after the switch's MANUAL pulse; the controller's pulses "
        f"{_ms(board, resumed - handed)} ms after the AUTO pulse (bounds {_ms(board, F)} and "
        f"{_ms(board, board.sample_cycles + F)} ms)"
    )


def _hold_from(board, after, until=None):
    """Per output (servo, esc): the start of the first pulse from which on it is centred until cycle ``until`` (or
    the end), and the width in ticks of the pulse before it."""
    tick = board.cycles_per_tick
    until = board.cycle if until is None else until
    starts = []
    for pin, centre in (("servo", CENTRE["steering"]), ("esc", CENTRE["throttle"])):
        pulses = [(t, w) for t, w in board.pulses[pin] if after <= t < until]
        k = len(pulses)
        while k and pulses[k - 1][1] == centre * tick:
            k -= 1
        assert k < len(pulses)
        starts.append((pulses[k][0], pulses[k - 1][1] // tick if k else None))
    return starts


@pytest.mark.slow(minutes=1)
def test_a_silent_receiver_holds_within_lost_after_plus_one_pwm_period():
    cut, back, end = AUTO_FROM + 5 * 10, AUTO_FROM + 5 * 20, 26
    board = BoardLevel(DESIGN, "star")
    board.fly(
        end,
        _pilot(
            (0, MANUAL, *CENTRE.values()),
            (AUTO_FROM, AUTO, *CENTRE.values()),
            (cut, None, 0, 0),
            (back, AUTO, *CENTRE.values()),  # the receiver back, its switch at AUTO: the hold stays
        ),
    )
    # silent from the end of the first channel's last pulse (steering's: the channels follow each other)
    silent = min(max(t + w for t, w in pulses if t < cut * board.frame_cycles) for pulses in board.rc_pulses.values())
    (servo_at, servo_before), (esc_at, esc_before) = _hold_from(board, silent)
    assert servo_before != CENTRE["steering"] and esc_before != CENTRE["throttle"]  # AUTO drove them elsewhere
    bound = (V.receiver.lost_after + V.steering.period) * board.cycles_per_tick
    assert 0 < servo_at - silent <= bound and 0 < esc_at - silent <= bound
    after = [f.values for p in board.periods for t, f in p.telemetry if t > silent + bound]
    assert after and {(v["mode"], v["cause"]) for v in after} == {(HOLD, CAUSE_RC_LOST)}
    _check_auto_samples(board, board.periods, _model(board, board.periods))
    print(
        f"\nboard-level receiver loss: HOLD at the servo {_ms(board, servo_at - silent)} ms, at the ESC "
        f"{_ms(board, esc_at - silent)} ms after the receiver's last pulse (bound {_ms(board, bound)} ms)"
    )


@pytest.mark.slow(minutes=1)
def test_the_companions_frames_stop_then_resume():
    stop, resume, manual, end = 12, 20, 23, 35  # strobes: no frames for 12..19; MANUAL for periods 23, 24
    board = BoardLevel(DESIGN, "star")
    board.fly(
        end,
        _pilot(
            (0, MANUAL, *CENTRE.values()),
            (AUTO_FROM, AUTO, *CENTRE.values()),
            (manual * FRAMES, MANUAL, *CENTRE.values()),
            ((manual + 2) * FRAMES, AUTO, *CENTRE.values()),
        ),
        companion=lambda j: not stop <= j < resume,
    )
    ps = board.periods
    last_frame = ps[stop - 1].strobe - FRAME_GUARD  # the last good frame's stop bit
    (servo_at, servo_before), (esc_at, esc_before) = _hold_from(board, last_frame, ps[manual].strobe)
    assert servo_before != CENTRE["steering"] and esc_before != CENTRE["throttle"]
    # until the hold, samples go on from the last good frame (the link holds it) and the encoder's counts
    assert [_auto(ps[j])["frame_seq"] for j in (stop - 1, stop, stop + 1)] == [stop - 1] * 3
    bound = round(V.link.stale_after / V.tick + V.steering.period) * board.cycles_per_tick
    assert 0 < servo_at - last_frame <= bound and 0 < esc_at - last_frame <= bound
    held = [f.values for p in ps[stop + 3 : manual] for _, f in p.telemetry]
    assert held and {(v["mode"], v["cause"]) for v in held} == {(HOLD, CAUSE_STALE)}  # resumed frames: held on
    assert {(f.values["mode"], f.values["cause"]) for _, f in ps[manual + 1].telemetry} == {(MANUAL, CAUSE_NONE)}
    again = [p.j for p in ps if p.j > manual and _auto(p) is not None]
    assert again == list(range(manual + 3, end))
    _check_auto_samples(board, ps, _model(board, ps))
    handed = [t + w for t, w in board.rc_pulses["mode"]][(manual + 2) * FRAMES]
    resumed = _resumed(board, ps[again[0]])
    print(
        f"\nboard-level stale sensors: HOLD at the servo {_ms(board, servo_at - last_frame)} ms, at the ESC "
        f"{_ms(board, esc_at - last_frame)} ms after the last good frame (bound {_ms(board, bound)} ms); "
        f"after MANUAL and back to AUTO the controller's pulses {_ms(board, resumed - handed)} ms after the AUTO pulse"
    )


@pytest.mark.slow(minutes=1)
def test_a_damaged_frame_sent_through_the_hook_is_counted_and_the_sample_keeps_the_good_one():
    # the hook a scenario of its own (a mission upload) drives the link through: any bytes, within free_line
    board = BoardLevel(DESIGN, "star")
    codec = FrameCodec(board.core.rx_fields)
    sent = []

    def damage(b, j):
        if j == 4:
            start, end = b.free_line(j)
            data = bytearray(codec.encode(99, {**{f.name: 0 for f in codec.fields}, "flags": 1}))  # a restart
            data[-1] ^= 0x10  # its CRC broken: dropped, so no restart either
            sent.append((b.send_bytes(end, bytes(data)), start))

    board.fly(8, _pilot((0, MANUAL, *CENTRE.values()), (AUTO_FROM, AUTO, *CENTRE.values())), on_period=damage)
    ((at, start),) = sent
    assert at >= start
    ps = board.periods
    errors = [_auto(p)["link_errors"] for p in ps[FIRST:]]
    assert errors == [0, 0, 0, 1, 1, 1]  # counted from the sample after it
    assert [_auto(p)["samples"] for p in ps[FIRST:]] == [1, 2, 3, 4, 5, 6]  # no restart
    _check_auto_samples(board, ps, _model(board, ps))


@pytest.mark.slow(minutes=1)
def test_a_single_channel_encoder_and_a_hold_that_ends_when_the_frames_are_back():
    # the vehicle section's other choices: every edge of phase A counts; failsafe.until 'recovered'
    vehicle = replace(V, encoder=replace(V.encoder, quadrature=False), failsafe=replace(V.failsafe, until="recovered"))
    board = BoardLevel(replace(DESIGN, vehicle=vehicle), "star")
    stop, resume, end = 8, 14, 22
    board.fly(
        end,
        _pilot((0, MANUAL, *CENTRE.values()), (AUTO_FROM, AUTO, *CENTRE.values())),
        companion=lambda j: not stop <= j < resume,
    )
    ps = board.periods
    auto = [p.j for p in ps if _auto(p) is not None]
    assert auto[: stop + 2 - FIRST] == list(range(FIRST, stop + 2))  # on from the last good frame, then stale
    held = [f.values for p in ps[stop + 2 : resume] for _, f in p.telemetry]
    assert held and {(v["mode"], v["cause"]) for v in held} == {(HOLD, CAUSE_STALE)}
    assert auto[stop + 2 - FIRST :] == list(range(resume, end))  # the frames back: AUTO again by itself
    assert all(p.counts >= 0 for p in ps) and max(p.counts for p in ps) > 50  # unsigned: the edges of A
    _check_auto_samples(board, ps, _model(board, ps))


@pytest.mark.slow(minutes=1)
def test_a_frame_complete_just_after_the_strobe_waits_for_the_next_sample():
    # the core starts start_delay cycles after the strobe; a frame that completes in between is not the sample's
    board = BoardLevel(DESIGN, "star")
    codec = FrameCodec(board.core.rx_fields)
    # stop bits ending 52-60 cycles after the strobe: the link takes a frame at its stop bit's middle, half a bit
    # (52 cycles) before its end, so these become valid just after the strobe and before the core starts
    late = {4: 52, 6: 56, 8: 60}
    assert max(late.values()) - board.divisor // 2 < board.core.start_delay

    def send_late(b, j):
        if j + 1 in late:
            b.send_bytes(
                (j + 1) * b.sample_cycles + late[j + 1], codec.encode(100 + j, {f.name: 0 for f in codec.fields})
            )

    board.fly(
        10,
        _pilot((0, MANUAL, *CENTRE.values()), (AUTO_FROM, AUTO, *CENTRE.values())),
        lambda j: j not in late,
        send_late,
    )
    ps = board.periods
    assert [_auto(ps[j])["frame_seq"] for j in late] == [j - 1 for j in late]  # the frame before, not the late one
    assert [_auto(ps[j + 1])["frame_seq"] for j in late] == [j + 1 for j in late]
    _check_auto_samples(board, ps, _model(board, ps))


#: A mission for an upload: its first waypoint is reached about 1 s after AUTO, its second about 2.2 s.
UPLOADED = MissionSpec("uploaded", [5.0, 8.0, 2.0], [1.0, 6.0, 8.0], DESIGN.missions["star"].loc)


def _raws(graph):
    p = graph.blocks[graph.planner]
    return list(zip(p.wx, p.wy, strict=True))


class _Host:
    """The companion's side of an upload, through the hook: from period ``first`` on, one request a period at the
    start of the line's free cycles; its reply comes within the period (stop and wait at the period's pace)."""

    def __init__(self, frames, first):
        self.frames, self.first = frames, first
        self.sent = []  # (period, cycle its last stop bit ends) of each request

    def __call__(self, board, j):
        k = j - self.first
        if 0 <= k < len(self.frames):
            start, stop = board.free_line(j)
            end = start + 10 * board.divisor * len(self.frames[k])
            assert end <= stop
            board.send_bytes(end, self.frames[k])
            self.sent.append((j, end))

    def replies(self, board):
        """Per request, its reply (the one frame on ``tx`` between its end and the period's), or None."""
        out = []
        for j, end in self.sent:
            got = [(t, f) for t, f in board.replies if end < t <= (j + 1) * board.sample_cycles]
            assert len(got) <= 1
            out.append(got[0] if got else None)
        return out


def _summary(reply):
    """(op, status, arg, count, checksum) of a reply."""
    return tuple(reply.values[k] for k in ("op", "status", "arg", "count", "checksum"))


@pytest.mark.slow(minutes=1)
def test_a_mission_uploaded_in_manual_is_flown_and_a_corrupted_upload_keeps_it():
    board = BoardLevel(DESIGN, "star")
    ml, dt = board.mission, DESIGN.sample_period
    new = board.with_mission(UPLOADED)
    old_sum, new_sum = ml.checksum(_raws(board.graph)), ml.checksum(_raws(new))
    assert old_sum != new_sum
    # periods 0-3 (MANUAL): BEGIN, two chunks, END; AUTO from strobe 5 to 23; MANUAL again from period 23, with
    # another upload whose first chunk has a broken CRC (periods 24-27); AUTO again from strobe 30 to the end
    good = _Host(ml.upload_frames(_raws(new), 10), 0)
    other = board.with_mission(replace(UPLOADED, name="other", x=[-5.0, -8.0, -2.0], y=[-1.0, -6.0, -8.0]))
    frames = ml.upload_frames(_raws(other), 20)
    damaged = bytearray(frames[1])
    damaged[-1] ^= 0x10
    assert FLAG not in damaged[1:] and damaged[-2] != ESC  # still one whole frame: only its CRC is wrong
    bad = _Host([frames[0], bytes(damaged), *frames[2:]], 24)
    spell, again, end = (5, 23), 30, 40
    board.fly(
        end,
        _pilot(
            (0, MANUAL, *CENTRE.values()),
            ((spell[0] - 1) * FRAMES, AUTO, *CENTRE.values()),
            (spell[1] * FRAMES, MANUAL, *CENTRE.values()),
            ((again - 1) * FRAMES, AUTO, *CENTRE.values()),
        ),
        on_period=lambda b, j: (good(b, j), bad(b, j)),
    )
    ps = board.periods
    # every request acknowledged; the reply carries the mission the planner reads after the request
    acks = good.replies(board)
    assert None not in acks and [f.seq for _, f in acks] == [10, 11, 12, 13]
    assert [_summary(f) for _, f in acks] == [
        (OPS["BEGIN"], 0, 0, 6, old_sum),
        (OPS["CHUNK"], 0, 2, 6, old_sum),
        (OPS["CHUNK"], 0, 3, 6, old_sum),
        (OPS["END"], 0, new_sum, 3, new_sum),
    ]
    switched = acks[-1][0]
    assert {f.values["mission_checksum"] for t, f in board.telemetry if t < switched} == {old_sum}
    assert {f.values["mission_checksum"] for t, f in board.telemetry if t > switched} == {new_sum}
    assert [p.j for p in ps if _auto(p) is not None] == [*range(spell[0], spell[1] + 1), *range(again, end)]
    # the new mission flown: every sample is its bit-true model's, through its first waypoint switch
    rows = run_mission(new, "fixed", time_limit=(spell[1] - spell[0]) * dt).rows
    _check_trace(ps[spell[0] : spell[1]], rows)
    assert [r["state_planner.index"] for r in rows].count(0) > 5 and rows[-1]["state_planner.index"] == 1
    # the corrupted upload: the chunk dropped (no reply, counted), the next refused as out of order, END as
    # incomplete; the mission, its checksum and the waypoint the truck goes to stay
    refused = bad.replies(board)
    assert refused[1] is None
    assert [_summary(f) for _, f in (refused[0], *refused[2:])] == [
        (OPS["BEGIN"], 0, 0, 3, new_sum),
        (OPS["CHUNK"], STATUS["ORDER"], 2, 3, new_sum),
        (OPS["END"], STATUS["INCOMPLETE"], ml.checksum(_raws(other)), 3, new_sum),
    ]
    dropped = bad.sent[1][1]
    assert {f.values["link_errors"] for t, f in board.telemetry if t < dropped} == {0}
    assert {f.values["link_errors"] for t, f in board.telemetry if t > dropped} == {1}
    # both spells (the second re-entered where MANUAL left the truck) equal the uploaded mission's model
    _check_auto_samples(board, ps, _model(board, ps, graph=new))
    assert min(_auto(ps[j])["waypoint"] for j in range(again, end)) >= 1  # not restarted at waypoint 0
    (_, end_sent), ack = good.sent[-1], acks[-1][0]
    taken = end_sent - board.divisor // 2  # the link takes a byte at its stop bit's middle
    print(
        f"\nboard-level upload: the ack's first start bit {board.tx_frame_start(ack) - taken} cycles after the link "
        f"took END, its last stop bit {_ms(board, ack - end_sent)} ms after END's"
    )


@pytest.mark.slow(minutes=1)
def test_an_upload_in_auto_is_refused_and_the_mission_and_samples_unchanged():
    board = BoardLevel(DESIGN, "star")
    ml = board.mission
    old_sum = ml.checksum(_raws(board.graph))
    host = _Host(ml.upload_frames(_raws(board.with_mission(UPLOADED)), 30), FIRST + 1)  # periods 3-6, in AUTO
    samples = 10
    board.fly(
        FIRST + samples, _pilot((0, MANUAL, *CENTRE.values()), (AUTO_FROM, AUTO, *CENTRE.values())), on_period=host
    )
    replies = host.replies(board)
    assert [f.seq for _, f in replies] == [30, 31, 32, 33]
    assert [_summary(f)[:2] + _summary(f)[3:] for _, f in replies] == [
        (OPS[op], STATUS["AUTO"], 6, old_sum) for op in ("BEGIN", "CHUNK", "CHUNK", "END")
    ]
    assert {f.values["mission_checksum"] for _, f in board.telemetry} == {old_sum}
    rows = run_mission(board.graph, "fixed", time_limit=samples * DESIGN.sample_period).rows
    _check_trace(board.periods[FIRST:], rows)
    assert not any(f.values["link_errors"] for _, f in board.telemetry)
    (_, sent), (t, _) = host.sent[-1], replies[-1]
    print(f"\nboard-level upload in AUTO: END's last stop bit to the refusal's last stop bit {_ms(board, t - sent)} ms")
