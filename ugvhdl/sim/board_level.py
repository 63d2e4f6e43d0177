"""The autopilot top at its pins, every cycle of the board's own clock (issue 24, item 5): Verilator at 12 MHz.

The core the board build places (:class:`~ugvhdl.rtl.autopilot.AutopilotTop`'s, for the board's graph and
clock) is verilated with plain ports; Python drives its pins from models and decodes its outputs, stepping
Verilator from one input edge to the next (``ugv_board_run`` of ``harness/board.cpp``, which also records every
change of the output pins), never one call per cycle. Per sample period (strobe ``j`` at cycle ``j·P``, the
sample timer's; P the sample period in cycles):

* **receiver**: ``receiver(f)`` gives the widths in ticks (``steering``, ``throttle``, ``mode``) of receiver frame
  ``f`` (one every ``steering.period``), or None for silence; the channels' pulses follow each other 2.5 ms apart
  as a receiver sends them, each a whole number of ticks long (which the capture reads exactly at any phase);
* **truck**: the truck model (:mod:`ugvhdl.plant`) is stepped once a period, with what a servo and an ESC make of
  the pulses of the period's second PWM frame (the first one after the sample's outputs; the period's first frame
  still carries the previous sample's), as ``simulate`` holds a sample's outputs (zero-order hold);
* **encoder**: the pins step through the decoder's positions from the wheel angle at strobe ``j`` to that at
  strobe ``j+1``, evenly between the end of those pulses and ``ENCODER_GUARD`` cycles before the strobe, so the
  counts latched at each strobe are the model's (:func:`~ugvhdl.vehicle.model.encoder_counts`);
* **companion**: if ``companion(j+1)``, the sensor frame of the truck's state at strobe ``j+1`` (quantised by the
  gateways, as ``simulate`` and ``hil`` do; sequence number ``j+1`` mod 256) is sent at the link's bit time so that
  its stop bit ends ``FRAME_GUARD`` cycles before that strobe: the sample started there latches it.

So a sample in AUTO computes from the state of the truck at its strobe, exactly as a ``simulate -b fixed`` sample
does, and the truck follows the pulses the pins carry. Outputs: the width in ticks of every pulse of ``servo``
and ``esc`` (:attr:`BoardLevel.pulses`), and the telemetry frames and mission replies decoded from ``tx``
(:attr:`telemetry`, :attr:`replies`, with the cycle each one ended).
"""

from __future__ import annotations

import ctypes
import heapq
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from amaranth.back import verilog

from ..back.board_build import board_graph, board_platform
from ..ir import Graph, build_graph
from ..link.frame import FLAG, Frame, FrameCodec
from ..link.mission import MissionLink
from ..plant.model import plant_model
from ..rtl.autopilot import AutopilotTop
from ..spec.design import MissionSpec
from ..vehicle.model import encoder_phases, encoder_position, pulse_value
from ..vehicle.spec import DECODER_CYCLES_PER_COUNT
from .backends import FixedBackend
from .verilator import Port, VerilatorModel, compile_model, harness_template

__all__ = ["ENCODER_GUARD", "FRAME_GUARD", "BoardLevel", "Period"]

_TOP = "ugv_autopilot"
#: Cycles between the sensor frame's last stop bit and the strobe that latches it (the link's CRC check and
#: the stop bit's sampling take a few).
FRAME_GUARD = 2000
#: Cycles between the last encoder edge of a period and the strobe (the pins' synchronisers take two).
ENCODER_GUARD = 64
_ROLES = ("steering", "throttle", "mode")
_WATCH = ("servo", "esc", "tx")
_CAP = 1 << 14  # output changes per call into C++ before Python reads them


Receiver = Callable[[int], dict[str, int] | None]


@dataclass
class Period:
    """One sample period at the pins, from strobe ``j`` (cycle ``strobe``) to the next."""

    j: int
    strobe: int
    truck: dict[str, float]  #: the truck's state at the strobe (:meth:`Plant.trace`)
    sent: dict[str, int] | None  #: the raw values of the sensor frame latched at the strobe (None: none sent)
    seq: int | None  #: that frame's sequence number
    counts: int  #: the encoder counts of the period that ended at the strobe (what the decoder latches)
    drive: tuple[int, int] = (0, 0)  #: the (servo, esc) widths in ticks the truck was driven with
    servo: list[int] = field(default_factory=list)  #: widths in ticks of the servo pulses starting in the period
    esc: list[int] = field(default_factory=list)
    telemetry: list[tuple[int, Frame]] = field(default_factory=list)  #: (end cycle, frame) that ended in it


class _Uart:
    """Bytes from the recorded changes of a UART line (8N1, ``divisor`` cycles a bit), sampled mid-bit."""

    def __init__(self, divisor: int) -> None:
        self.divisor = divisor
        self.at: list[int] = [0]
        self.level: list[int] = [1]
        self._next = 0  # the first cycle not yet searched for a start bit

    def edge(self, at: int, level: int) -> None:
        self.at.append(at)
        self.level.append(level)

    def _level(self, t: int) -> int:
        return self.level[bisect_right(self.at, t) - 1]

    def bytes_until(self, now: int) -> list[tuple[int, int]]:
        """(cycle of the stop bit's end, byte) of every byte whose stop bit ended by cycle ``now``."""
        out, d = [], self.divisor
        i = bisect_right(self.at, self._next)
        while True:
            start = next((self.at[k] for k in range(i, len(self.at)) if self.level[k] == 0), None)
            if start is None or start < self._next or start + 10 * d > now:
                if start is None:
                    self._next = max(self._next, now)
                return out
            byte = sum(self._level(start + d * (b + 1) + d // 2) << b for b in range(8))
            out.append((start + 10 * d, byte))
            self._next = start + 9 * d + d // 2  # mid stop bit: the next start edge comes after
            i = bisect_right(self.at, self._next)


class BoardLevel:
    """The autopilot core of a board build (default the iCEBreaker at 12 MHz) verilated, driven at its pins.

    ``design`` needs a ``vehicle:`` section; ``mission`` is the planner's; ``cache_dir`` as for
    :func:`~ugvhdl.sim.verilator.compile_model`. ValueError for a design the autopilot top refuses or one with
    sensor models (the companion sends the plant's values as they are).
    """

    def __init__(
        self,
        design: Any,
        mission: str | None = None,
        board: str = "icebreaker",
        *,
        cache_dir: Path | None = None,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        if design.sensors:
            raise ValueError("The board-level simulation sends the plant's values as they are; it has no sensors.")
        self.design = design
        platform = board_platform(board)
        top = AutopilotTop.for_platform(board_graph(design, mission, board), board, platform)
        top._MustUse__silence = True  # the core is what is simulated; the top only places it
        self.core = core = top.core
        #: The graph the core runs (re-entrant): its ``fixed`` backend is the bit-true model of every sample.
        self.graph = core.graph
        v = self.vehicle = core.vehicle
        self.clk_hz, self.cycles_per_tick = core.clk_hz, core.cycles_per_tick
        self.sample_cycles = core.sample_period_cycles
        self.frame_cycles = v.steering.period * self.cycles_per_tick
        if v.throttle.period != v.steering.period or self.sample_cycles % self.frame_cycles:
            raise ValueError("The board-level simulation needs the servo's and the ESC's frames to divide a sample.")
        self.divisor = core.divisor
        text = verilog.convert(core, name=_TOP, emit_src=False)
        ports = [
            Port("rx", 1, "in"),
            Port("rc", core.n_rc, "in"),
            Port("enc_a", 1, "in"),
            Port("enc_b", 1, "in"),
            Port("clear_errors", 1, "in"),
            Port("tx", 1, "out"),
            Port("servo", 1, "out"),
            Port("esc", 1, "out"),
            Port("led", max(core.n_leds, 1), "out"),
        ]
        self.model: VerilatorModel = compile_model(
            text,
            _TOP,
            ports,
            cache_dir=cache_dir,
            progress=progress,
            extra_cpp=harness_template("board.cpp"),
            optimize="-O2",  # a run is hundreds of millions of cycles
        )
        m = self.model
        run = m._lib.ugv_board_run
        run.restype = ctypes.c_int64
        run.argtypes = [ctypes.c_void_p] + [ctypes.c_uint64, ctypes.c_int] + [ctypes.c_void_p] * 3 + [ctypes.c_int64]
        self._run = run
        index = {p.name: i for i, p in enumerate(m.ports)}
        self._watch = (ctypes.c_int * len(_WATCH))(*(index[n] for n in _WATCH))
        self._at = (ctypes.c_uint64 * _CAP)()
        self._what = (ctypes.c_uint8 * _CAP)()
        m.set("rx", 1)
        self._rc = 0
        self._inputs: list[tuple[int, int, str, int]] = []  # (cycle, order, pin, value), applied before the cycle
        self._order = 0
        self._rise: dict[str, int | None] = {"servo": None, "esc": None}
        #: (start cycle, width in cycles) of every pulse on ``servo`` and ``esc``
        self.pulses: dict[str, list[tuple[int, int]]] = {"servo": [], "esc": []}
        self._uart = _Uart(self.divisor)
        self._telemetry = FrameCodec(core.tx_fields).decoder()
        #: (end cycle, frame) of every telemetry frame decoded from ``tx``
        self.telemetry: list[tuple[int, Frame]] = []
        g = self.graph
        #: The mission frames of the planner's RAM (None: the planner has a ROM)
        self.mission = MissionLink.of(g) if g.planner is not None and g.design.runtime_missions else None
        self._replies = self.mission.reply.decoder() if self.mission is not None else None
        #: (end cycle, frame) of every mission reply decoded from ``tx``
        self.replies: list[tuple[int, Frame]] = []
        #: (end cycle of its stop bit, byte) of every byte on ``tx``
        self.tx_bytes: list[tuple[int, int]] = []
        #: (start cycle, width in cycles) of every pulse the receiver sent, by role
        self.rc_pulses: dict[str, list[tuple[int, int]]] = {r: [] for r in _ROLES}
        self._sensor = FrameCodec(core.rx_fields)
        #: The longest a sensor frame takes on the line (every byte stuffed).
        self.sensor_frame_cycles = 10 * self.divisor * (1 + 2 * self._sensor.body_len)
        self._gateway = FixedBackend(self.graph)
        # the truck
        model = plant_model(design.plant.model)
        self.plant = model.create(design.plant.params, design.sample_period)
        self.state = self.plant.initial(1, design.plant.initial)
        self._sensed = tuple(n for n in design.inputs)
        self.plant.use(self._sensed)
        self._position = self._wheel_position()
        a, b = encoder_phases(self._position, self.vehicle.encoder.quadrature) if v.encoder else (0, 0)
        m.set("enc_a", a)
        m.set("enc_b", b)
        self.periods: list[Period] = []
        self._pending = Period(0, 0, self.plant.trace(self.state), None, None, 0)

    # -- pins -------------------------------------------------------------------------------------

    @property
    def cycle(self) -> int:
        """Clock cycles run since power-on."""
        return self.model.cycles

    def drive(self, cycle: int, pin: str, value: int) -> None:
        """Set input ``pin`` (``rx``, ``rc0``.., ``enc_a``, ``enc_b``) to ``value`` from cycle ``cycle`` on."""
        if cycle < self.cycle:
            raise ValueError(f"Cycle {cycle} has passed (the model is at {self.cycle}).")
        heapq.heappush(self._inputs, (cycle, self._order, pin, value))
        self._order += 1

    def _apply(self, pin: str, value: int) -> None:
        if pin.startswith("rc"):
            bit = 1 << int(pin[2:])
            self._rc = (self._rc | bit) if value else (self._rc & ~bit)
            self.model.set("rc", self._rc)
        else:
            self.model.set(pin, value)

    def run_to(self, cycle: int) -> None:
        """Clock the model until ``cycle`` cycles have run, applying the inputs scheduled before then."""
        while self.cycle < cycle:
            while self._inputs and self._inputs[0][0] <= self.cycle:
                _, _, pin, value = heapq.heappop(self._inputs)
                self._apply(pin, value)
            stop = min(cycle, self._inputs[0][0]) if self._inputs else cycle
            n = stop - self.cycle
            got = self._run(self.model._handle(), n, len(_WATCH), self._watch, self._at, self._what, _CAP)
            if got < 0:
                self.model._check(int(got), "ugv_board_run()")
            for k in range(got):
                self._output(self._at[k], self._what[k])
        for end, byte in self._uart.bytes_until(self.cycle):
            self.tx_bytes.append((end, byte))
            for frame in self._telemetry.feed(bytes([byte])):
                self.telemetry.append((end, frame))
            for frame in self._replies.feed(bytes([byte])) if self._replies is not None else ():
                self.replies.append((end, frame))

    def tx_frame_start(self, end: int) -> int:
        """The cycle the start bit of the opening FLAG begins, of the frame on ``tx`` whose last byte ended at
        cycle ``end`` (a FLAG occurs only at a frame's start)."""
        at = max(t for t, byte in self.tx_bytes if byte == FLAG and t <= end)
        return at - 10 * self.divisor

    def _output(self, at: int, what: int) -> None:
        name, level = _WATCH[what >> 1], what & 1
        if name == "tx":
            self._uart.edge(at, level)
        elif level:
            self._rise[name] = at
        elif self._rise[name] is not None:
            self.pulses[name].append((self._rise[name], at - self._rise[name]))
            self._rise[name] = None

    def receiver_frame(self, start: int, widths: dict[str, int] | None) -> None:
        """One frame of the receiver from cycle ``start``: each channel's pulse in turn, ``widths`` in ticks by
        role, 2.5 ms apart (None: silence)."""
        if widths is None:
            return
        rx, tick = self.vehicle.receiver, self.cycles_per_tick
        gap = round(2.5e-3 * self.clk_hz / tick) * tick
        for i, role in enumerate(_ROLES):
            t, pin = start + i * gap, f"rc{getattr(rx, role) - 1}"
            self.drive(t, pin, 1)
            self.drive(t + widths[role] * tick, pin, 0)
            self.rc_pulses[role].append((t, widths[role] * tick))

    def send_bytes(self, end: int, data: bytes) -> int:
        """Bytes on ``rx`` (8N1 at the link's bit time) whose last stop bit ends at cycle ``end``; returns the
        cycle the first start bit begins. Any frame of the link (a mission upload's too) goes through here."""
        d = self.divisor
        t = start = end - 10 * d * len(data)
        for byte in data:
            for bit in [0, *((byte >> i) & 1 for i in range(8)), 1]:
                self.drive(t, "rx", bit)
                t += d
        return start

    def send_frame(self, end: int, values: dict[str, int], seq: int) -> int:
        """A sensor frame (raw input values, flags 0) whose stop bit ends at cycle ``end``; returns its start."""
        return self.send_bytes(end, self._sensor.encode(seq % 256, {**values, "flags": 0}))

    def with_mission(self, mission: MissionSpec) -> Graph:
        """The graph the core runs with ``mission`` in its planner's RAM (an upload's): the bit-true model of
        flying it, the board's in all else (family, targets, clock, re-entrant)."""
        g = self.graph
        design = replace(g.design, missions={mission.name: mission})
        return build_graph(
            design, mission.name, family=g.family, targets=g.targets, clock_hz=g.clock_hz,
            architecture=g.architecture, reenter=True,
        )  # fmt: skip

    def free_line(self, j: int) -> tuple[int, int]:
        """The cycles of sample period ``j`` in which :meth:`fly` sends nothing on ``rx``: from the second PWM
        frame to the sensor frame (of at most :attr:`sensor_frame_cycles`), for other frames of the link."""
        s = j * self.sample_cycles
        return s + 2 * self.frame_cycles, s + self.sample_cycles - FRAME_GUARD - self.sensor_frame_cycles

    # -- the truck ----------------------------------------------------------------------------------

    def _wheel_position(self) -> int:
        enc = self.vehicle.encoder
        if enc is None:
            return 0
        return encoder_position(float(self.plant.wheel_angle(self.state)[0]), enc.counts_per_rev)

    def _sense(self) -> dict[str, int]:
        sensed = self.plant.sense(self.state, self._sensed)
        return self._gateway.gateway_in_one(sensed)

    def _encoder_moves(self, to: int, start: int, end: int) -> None:
        enc, p = self.vehicle.encoder, self._position
        n = abs(to - p)
        if n == 0:
            return
        if (end - start) // (n + 1) < DECODER_CYCLES_PER_COUNT:
            raise ValueError(f"{n} encoder counts do not fit into {end - start} cycles.")
        step = 1 if to > p else -1
        for i in range(n):
            a, b = encoder_phases(p + step * (i + 1), enc.quadrature)
            t = start + (i + 1) * (end - start) // (n + 1)
            self.drive(t, "enc_a", a)
            self.drive(t, "enc_b", b)
        self._position = to

    def fly(
        self,
        periods: int,
        receiver: Receiver,
        companion: Callable[[int], bool] = lambda j: True,
        on_period: Callable[[BoardLevel, int], None] | None = None,
    ) -> None:
        """Run ``periods`` sample periods from the current strobe (power-on is strobe 0): the receiver sends
        ``receiver(f)`` in frame ``f``, the companion the frame of strobe ``j`` if ``companion(j)``.
        ``on_period(self, j)`` is called at the start of period ``j``, to drive pins of its own (other frames of
        the link within :meth:`free_line`: the hook for uploads at run time)."""
        P, F = self.sample_cycles, self.frame_cycles
        per = P // F
        phase = 2 * self.cycles_per_tick  # the receiver's frames start just after the PWM's
        for _ in range(periods):
            j = len(self.periods)
            s = j * P
            rec = self._pending
            for f in range(per):
                self.receiver_frame(s + f * F + phase, receiver(j * per + f))
            if on_period is not None:
                on_period(self, j)
            # the pulses of the period's second frame carry this sample's outputs
            self.run_to(s + 2 * F)
            drive = [self._ticks(w) for n in ("servo", "esc") for t, w in self.pulses[n] if s + F <= t < s + 2 * F]
            if len(drive) != 2:
                raise RuntimeError(f"Not one servo and one ESC pulse at the pins in frame 1 of sample period {j}.")
            servo, esc = rec.drive = tuple(drive)
            v = self.vehicle
            held = {
                "steering": np.array([pulse_value(servo, v.steering)]),
                "motor_voltage": np.array([pulse_value(esc, v.throttle)]),
            }
            before = self._position
            self.state = self.plant.step(self.state, held)
            after = self._wheel_position()
            self._encoder_moves(after, s + 2 * F + 16 * self.cycles_per_tick, s + P - ENCODER_GUARD)
            counts = after - before if v.encoder is None or v.encoder.quadrature else abs(after - before)
            sent = self._sense() if companion(j + 1) else None
            if sent is not None:
                self.send_frame(s + P - FRAME_GUARD, sent, j + 1)
            self._pending = Period(
                j + 1, s + P, self.plant.trace(self.state), sent, None if sent is None else (j + 1) % 256, counts
            )
            self.run_to(s + P)
            rec.servo = [self._ticks(w) for t, w in self.pulses["servo"] if s <= t < s + P]
            rec.esc = [self._ticks(w) for t, w in self.pulses["esc"] if s <= t < s + P]
            rec.telemetry = [(t, fr) for t, fr in self.telemetry if s <= t < s + P]
            self.periods.append(rec)

    def _ticks(self, cycles: int) -> int | float:
        """A pulse's width in ticks (a float if it is no whole number of ticks, which no model equals)."""
        q, r = divmod(cycles, self.cycles_per_tick)
        return q if r == 0 else cycles / self.cycles_per_tick
