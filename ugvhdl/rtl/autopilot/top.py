"""The autopilot top (issue 24, a first one): the controller core driving a steering servo and an ESC, with
RC takeover, a failsafe HOLD, a wheel encoder and the companion computer's sensor link.

* A sample timer starts each sample, but only in AUTO: outside AUTO the controller's state is held and the
  planner does not advance. Entering AUTO re-enters the core (its ``reenter`` port, the cycle the mode
  becomes AUTO): every state register back to its init value but the planner's waypoint index and
  ``arrived``, and the planner's current segment starts where the truck is in the first sample after it
  (:meth:`~ugvhdl.ir.Graph.reentrant`; the model's :func:`~ugvhdl.vehicle.model.reenter`), never while a
  sample is in flight. At the strobe the core latches the newest complete sensor frame (the link holds
  the last good one), and telemetry reports that frame's sequence number (``frame_seq``).
* The mode logic (:class:`~.mode.ModeLogic`): MANUAL passes the receiver's pulses through, kept within each
  output's range; AUTO drives the outputs from the controller; HOLD (steering centred, throttle neutral) on a
  lost receiver, stale sensor frames (none for ``link.stale_after``) or the end of the mission.
* Telemetry, one frame a sample period in every mode: the controller's outputs, the planner's waypoint and
  arrival, the link's error count, then ``version`` (:data:`TELEMETRY_VERSION`), ``mode``, ``cause``,
  ``frame_seq``, ``samples`` (the samples computed, modulo 256: telemetry at a low baud rate skips some) and
  the encoder's counts of the last sample period.

* The wheel encoder supplies the design's ``wheel_speed`` and ``velocity`` inputs (its counts of the sample
  period just ended, scaled into their formats; the sensor frame's values of them are unused).

* The throttle is an ESC's pulse like the servo's, or an H-bridge's PWM and direction pin
  (:class:`~.hbridge.HBridgeOutput`, on the ``esc`` and ``direction`` pins).

* Missions at run time: the link also takes the mission frames of :mod:`ugvhdl.link.mission` (a second frame
  kind; ``MissionLink.upload_frames`` gives the bytes of an upload for ``rx``). The loader
  (:mod:`ugvhdl.rtl.mission`) refuses uploads in AUTO, and a mission it puts in place resets the core (waypoint
  0, initial state), as a restart frame does. No port of the top changes.
"""

from __future__ import annotations

import math

from amaranth.build import Attrs, Pins, Resource
from amaranth.hdl import Elaboratable, Module, Mux, ResetInserter, Signal, Value
from amaranth.lib import io, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

from ...ir import Graph
from ...link.frame import Field
from ...vehicle.model import AUTO, ENCODER_INPUTS, HOLD, count_scale, pulse_map
from ...vehicle.spec import DECODER_CYCLES_PER_COUNT, HBridge, Vehicle, pwm_cycles_per_step
from ..board import _count, _pll_domain, mission_link, mission_loader, response_fields, sample_cycles, sensor_fields
from ..controller import ControllerTop
from ..link import LinkEndpoint
from ..uart import baud_divisor
from .encoder import CountScaler, EncoderDecoder
from .hbridge import HBridgeOutput
from .mode import ModeLogic, PulseSelect
from .pulse import PulseCapture, PulseGenerator, PulseMapper, TickGenerator

__all__ = ["AUTOPILOT_PINS", "TELEMETRY_VERSION", "AutopilotCore", "AutopilotTop", "autopilot_pins", "telemetry_fields"]

#: The layout version of the telemetry frame, its first field after the link's. Version 2: ``waypoint`` as
#: wide as ``max_waypoints`` needs, and ``mission_checksum`` (the loaded mission's, ``link.mission``) last.
TELEMETRY_VERSION = 2

#: Per board, the connector pins of the autopilot's I/O: ``rc`` the receiver inputs (channel 1 first), the
#: encoder's phases and the servo and ESC outputs. docs/boards.md has the wiring.
AUTOPILOT_PINS: dict[str, dict[str, object]] = {
    "icebreaker": {
        "conn_in": ("pmod", 0),  # PMOD1A
        "rc": ("1", "2", "3", "4"),
        "enc_a": "7",
        "enc_b": "8",
        "conn_out": ("pmod", 1),  # PMOD1B
        "servo": "1",
        "esc": "2",
        "direction": "3",  # an H-bridge's direction pin; its PWM is on "esc"
        "attrs": {"IO_STANDARD": "SB_LVCMOS"},
        "pull_up": {"PULLUP": 1},
    },
    "ulx3s": {
        "conn_in": ("gpio", 0),  # header J1: GP0-GP5 in, GN0-GN1 out
        "rc": ("0+", "1+", "2+", "3+"),
        "enc_a": "4+",
        "enc_b": "5+",
        "conn_out": ("gpio", 0),
        "servo": "0-",
        "esc": "1-",
        "direction": "2-",
        "attrs": {"IO_TYPE": "LVCMOS33"},
        "pull_up": {"PULLMODE": "UP"},
    },
}

_LEDS = ("mode AUTO", "mode HOLD (failsafe)", "receiver lost", "link error (sticky; a sensor frame was dropped)")


def telemetry_fields(graph: Graph, vehicle: Vehicle) -> list[Field]:
    """The telemetry payload: the board top's response fields, then the autopilot's (versioned)."""
    bits = vehicle.encoder.counter_bits if vehicle.encoder is not None else 8
    signed = vehicle.encoder.quadrature if vehicle.encoder is not None else False
    return [
        *response_fields(graph),
        Field("version", 8),
        Field("mode", 8),
        Field("cause", 8),
        Field("frame_seq", 8),
        Field("samples", 8),
        Field("encoder_count", bits, signed),
        *([Field("mission_checksum", 16)] if graph.design.runtime_missions and graph.planner is not None else []),
    ]


class AutopilotCore(wiring.Component):
    """The autopilot with plain ports: ``rx``/``tx`` (the companion's link), ``rc`` (receiver inputs, channel 1
    at bit 0), ``enc_a``/``enc_b``, ``servo``/``esc`` (pulse outputs), ``led`` and ``clear_errors``.

    ``clk_hz`` is the clock the core gets; the tick, the baud divisor and the sample timer count its cycles.
    ``graph`` is the design's; the core runs its re-entrant form (:attr:`graph`, :meth:`Graph.reentrant`), which
    is the bit-true model of what the core computes.
    ``vehicle``, ``cycles_per_tick`` and ``sample_period_cycles`` override the design's (for simulation).
    ValueError for a design without ``vehicle:``, a throttle this top cannot drive, a receiver channel beyond
    ``n_rc``, or a tick, baud rate or sample period the clock cannot make.
    """

    strobe = "timer"

    def __init__(
        self,
        graph: Graph,
        *,
        clk_hz: float,
        n_rc: int = 4,
        n_leds: int = 4,
        vehicle: Vehicle | None = None,
        cycles_per_tick: int | None = None,
        sample_period_cycles: int | None = None,
        exact_sample_period: bool = True,
    ) -> None:
        self._MustUse__silence = True  # a refused core is not an unused one (Amaranth's check); set again below
        v = vehicle or graph.design.vehicle
        if v is None:
            raise ValueError(
                f"The design '{graph.design.name}' has no 'vehicle:' section; the autopilot top needs its servo, "
                "throttle and receiver (docs/design-format.md, Vehicle)."
            )
        #: An H-bridge's PWM step in cycles of this clock (its check is the spec's, at this clock).
        self.cycles_per_step = (
            pwm_cycles_per_step(clk_hz, v.throttle.frequency, v.throttle.steps)
            if isinstance(v.throttle, HBridge)
            else None
        )
        rx = v.receiver
        for role in ("steering", "throttle", "mode"):
            if getattr(rx, role) > n_rc:
                raise ValueError(
                    f"The board has {n_rc} receiver inputs, but 'vehicle.receiver.{role}' is channel "
                    f"{getattr(rx, role)}."
                )
        if cycles_per_tick is None:
            exact = clk_hz * v.tick
            cycles_per_tick = round(exact)
            if cycles_per_tick < 1 or abs(exact - cycles_per_tick) > 1e-6 * exact:
                raise ValueError(
                    f"The tick of {v.tick * 1e6:g} us is not a whole number of cycles of the {clk_hz:g} Hz clock."
                )
        enc = v.encoder
        if enc is not None:
            rate = enc.max_wheel_speed * enc.counts_per_rev / (2 * math.pi)
            if clk_hz / rate < DECODER_CYCLES_PER_COUNT:
                raise ValueError(
                    f"At {enc.max_wheel_speed:g} rad/s the encoder counts {rate:.0f} times a second, one every "
                    f"{clk_hz / rate:.3g} cycles of the {clk_hz:g} Hz clock; the decoder needs at least "
                    f"{DECODER_CYCLES_PER_COUNT}."
                )
        graph = graph.reentrant()
        self.graph, self.vehicle = graph, v
        #: The speed inputs the encoder supplies instead of the sensor frame (the frame's values are unused).
        self.encoder_inputs = [n for n in ENCODER_INPUTS if n in graph.design.inputs] if enc is not None else []
        #: Cycles from the timer's strobe to the core's start: the counts' latch, then their scaling.
        self.start_delay = 1 + ((enc.counter_bits + 3) if self.encoder_inputs else 0)
        self.clk_hz = float(clk_hz)
        self.baud = float(v.link.baud)
        self.divisor = baud_divisor(clk_hz, self.baud)
        self.cycles_per_tick = cycles_per_tick
        self.n_rc, self.n_leds = n_rc, n_leds
        self.sample_period_cycles = (
            sample_cycles(graph, clk_hz, exact=exact_sample_period)
            if sample_period_cycles is None
            else int(sample_period_cycles)
        )
        if self.sample_period_cycles < graph.cycles_to_done + 2 + self.start_delay:
            raise ValueError(
                f"A sample period of {self.sample_period_cycles} cycles is shorter than the controller's "
                f"latency ({graph.cycles_to_done} cycles)."
            )
        self.stale_ticks = max(1, round(v.link.stale_after / v.tick))
        self.rx_fields = sensor_fields(graph)
        self.tx_fields = telemetry_fields(graph, v)
        self.led_meaning = dict(zip(map(str, range(n_leds)), _LEDS, strict=False))
        self._MustUse__silence = False
        super().__init__(
            {
                "rx": In(1, init=1),
                "tx": Out(1, init=1),
                "rc": In(n_rc),
                "enc_a": In(1),
                "enc_b": In(1),
                "servo": Out(1),
                "esc": Out(1),
                "throttle_dir": Out(1),
                "led": Out(max(n_leds, 1)),
                "clear_errors": In(1),
            }
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        g, v, rx = self.graph, self.vehicle, self.vehicle.receiver
        ctrl = ControllerTop(g, expose_state=False)
        restart = Signal()
        reset = Signal()  # a restart, or a new mission in place (the loader's)
        m.submodules.controller = ResetInserter({"sync": reset})(ctrl)
        loaded = mission_link(g, ctrl)
        m.submodules.link = link = LinkEndpoint(
            self.rx_fields, self.tx_fields, clk_hz=self.clk_hz, baud=self.baud, mission=loaded
        )
        m.d.comb += reset.eq(restart)
        if loaded is not None:
            m.submodules.mission = loader = mission_loader(g, ctrl, link)
            m.d.comb += reset.eq(restart | loader.restart)
            m.d.comb += link.tx_data["mission_checksum"].eq(loader.checksum)
        m.d.comb += [link.rx.eq(self.rx), self.tx.eq(link.tx), link.clear_errors.eq(self.clear_errors)]
        latched = []  # (register, the link's value): the sensor frame's values, latched at the strobe (below)
        for (name,), member, port in ctrl.signature.flatten(ctrl):
            if name in ("start", "done", "reenter"):
                continue
            if member.flow is In:
                if name not in self.encoder_inputs:  # those come from the encoder, below
                    value = Value.cast(link.rx_data[name])
                    held = Signal(value.shape(), name=f"sensed_{name}")
                    m.d.comb += Value.cast(port).eq(held)
                    latched.append((held, value))
            else:
                m.d.comb += link.tx_data[name].eq(Value.cast(port))
        m.d.comb += link.tx_data["link_errors"].eq(link.error_count)
        m.d.comb += restart.eq(link.frame_valid & link.rx_data["flags"][0])

        m.submodules.tick = tick = TickGenerator(self.cycles_per_tick)
        caps = {}
        for role in ("steering", "throttle", "mode"):
            caps[role] = cap = PulseCapture(rx.pulse_min, rx.pulse_max, rx.lost_after)
            m.submodules[f"rc_{role}"] = cap
            m.d.comb += [cap.tick.eq(tick.tick), cap.pin.eq(self.rc[getattr(rx, role) - 1])]

        # Stale: no good sensor frame for stale_after (and none yet at power-on).
        age = Signal(range(self.stale_ticks + 1), init=self.stale_ticks)
        with m.If(link.frame_valid):
            m.d.sync += age.eq(0)
        with m.Elif(tick.tick & (age != self.stale_ticks)):
            m.d.sync += age.eq(age + 1)

        m.submodules.mode = mode = ModeLogic(rx, v.failsafe.until)
        if loaded is not None:
            m.d.comb += loader.refuse.eq(mode.mode == AUTO)  # no new mission under a truck that drives itself
        was_auto = Signal()  # the mode of the cycle before: entering AUTO re-enters the core
        m.d.sync += was_auto.eq(mode.mode == AUTO)
        mode_valid = Signal()  # the capture's width is there a cycle after its strobe
        m.d.sync += mode_valid.eq(caps["mode"].valid)
        rc_lost = caps["steering"].lost | caps["throttle"].lost | caps["mode"].lost
        m.d.comb += [
            mode.mode_pulse.eq(caps["mode"].width),
            mode.mode_valid.eq(mode_valid),
            mode.rc_lost.eq(rc_lost),
            mode.stale.eq(age == self.stale_ticks),
            mode.mission_done.eq(ctrl.arrived if "arrived" in ctrl.signature.members else 0),
        ]

        # The sample timer: a strobe every sample period; the controller starts on it only in AUTO, once the
        # encoder's counts of the period are latched and scaled (start_delay cycles later).
        timer = Signal(range(self.sample_period_cycles))
        strobe, go, frame_seq = Signal(), Signal(), Signal(8)
        launch = Signal(range(self.start_delay + 1))
        m.d.comb += [strobe.eq(timer == 0), go.eq(launch == 1)]
        m.d.sync += timer.eq(timer - 1)
        with m.If(launch != 0):
            m.d.sync += launch.eq(launch - 1)
        with m.If(strobe):
            m.d.sync += [
                timer.eq(self.sample_period_cycles - 1),
                launch.eq(Mux(mode.mode == AUTO, self.start_delay, 0)),
            ]
        with m.If(mode.mode != AUTO):  # a sample not yet started when AUTO ends is not started
            m.d.sync += launch.eq(0)
        m.d.comb += ctrl.start.eq(go)
        # The re-entry waits for a sample still in flight from before (AUTO left and entered within it): the
        # next sample's start is a sample period after that one's, so it always comes after the re-entry.
        busy, waiting, reenter = Signal(), Signal(), Signal()
        with m.If(go):
            m.d.sync += busy.eq(1)
        with m.Elif(ctrl.done | reset):  # a restart resets the core mid-sample: no done follows
            m.d.sync += busy.eq(0)
        m.d.comb += reenter.eq((((mode.mode == AUTO) & ~was_auto) | waiting) & ~busy)
        with m.If(reenter):
            m.d.sync += waiting.eq(0)
        with m.Elif((mode.mode == AUTO) & ~was_auto):
            m.d.sync += waiting.eq(1)
        m.d.comb += ctrl.reenter.eq(reenter)
        # The newest complete frame at the strobe, not at the start: a frame that completes in between waits for
        # the next sample, so which frame a sample uses is defined by the strobe alone.
        seq_at_strobe = Signal(8)
        with m.If(strobe):
            m.d.sync += [held.eq(value) for held, value in latched]
            m.d.sync += seq_at_strobe.eq(link.rx_seq)
        samples = Signal(8)
        with m.If(go):
            m.d.sync += frame_seq.eq(seq_at_strobe)  # the frame whose values the core computes from
        with m.If(ctrl.done):
            m.d.sync += samples.eq(samples + 1)
        with m.If(reset):
            m.d.sync += samples.eq(0)

        if v.encoder is not None:
            m.submodules.encoder = enc = EncoderDecoder(v.encoder.counter_bits, v.encoder.quadrature)
            m.d.comb += [enc.a.eq(self.enc_a), enc.b.eq(self.enc_b), enc.sample.eq(strobe)]  # synchronised inside
            m.d.comb += link.tx_data["encoder_count"].eq(enc.count)
            counted = Signal()  # the counts of the period are in enc.count a cycle after the strobe
            m.d.sync += counted.eq(strobe)
            for name in self.encoder_inputs:
                fmt = g.design.inputs[name].format
                scale = count_scale(name, v.encoder, g.design.sample_period, fmt)
                m.submodules[f"scale_{name}"] = scaler = CountScaler(
                    scale, v.encoder.counter_bits, v.encoder.quadrature
                )
                m.d.comb += [
                    scaler.counts.eq(enc.count),
                    scaler.start.eq(counted),
                    Value.cast(getattr(ctrl, name)).eq(scaler.raw),
                ]
        m.d.comb += [
            link.tx_data["version"].eq(TELEMETRY_VERSION),
            link.tx_data["mode"].eq(mode.mode),
            link.tx_data["cause"].eq(mode.cause),
            link.tx_data["frame_seq"].eq(frame_seq),
            link.tx_data["samples"].eq(samples),
        ]
        # Telemetry: after each sample in AUTO, at the sample strobe otherwise.
        pending = Signal()
        send = pending & ~link.tx_busy
        m.d.comb += link.send.eq(send)
        with m.If(send):
            m.d.sync += pending.eq(0)
        with m.If(ctrl.done | (strobe & (mode.mode != AUTO))):
            m.d.sync += pending.eq(1)

        outputs = g.design.outputs
        for role, port, name in (("steering", self.servo, "steering"), ("throttle", self.esc, "motor_voltage")):
            out = getattr(v, role)
            fmt = outputs[name].format
            if isinstance(out, HBridge):
                rc_valid = Signal()  # the capture's width is there a cycle after its strobe
                m.d.sync += rc_valid.eq(caps[role].valid)
                m.submodules.throttle_bridge = bridge = HBridgeOutput(out, fmt, rx.pulse_max, self.cycles_per_step)
                raw = Value.cast(getattr(ctrl, name))
                m.d.comb += [
                    bridge.raw.eq(raw.as_signed() if fmt.signed else raw),
                    bridge.start.eq(ctrl.done),
                    bridge.mode.eq(mode.mode),
                    bridge.rc.eq(caps[role].width),
                    bridge.rc_valid.eq(rc_valid),
                    port.eq(bridge.pwm),
                    self.throttle_dir.eq(bridge.dir),
                ]
                continue
            mapper = PulseMapper(pulse_map(out, fmt), fmt.width)
            select = PulseSelect(out, rx.pulse_max)
            gen = PulseGenerator(out.period, out.high.bit_length(), init=out.centre)
            # re-entering AUTO centres the map's result until the first sample, as at power-on (not the command
            # of before the takeover)
            m.submodules[f"{role}_map"], m.submodules[f"{role}_select"], m.submodules[f"{role}_pwm"] = (
                ResetInserter({"sync": reenter})(mapper),
                select,
                gen,
            )
            raw = Value.cast(getattr(ctrl, name))
            m.d.comb += [
                mapper.raw.eq(raw.as_signed() if fmt.signed else raw),
                mapper.start.eq(ctrl.done),  # the outputs of a new sample
                select.mode.eq(mode.mode),
                select.rc.eq(caps[role].width),
                select.auto.eq(mapper.ticks),
                gen.tick.eq(tick.tick),
                gen.width.eq(select.pulse),
                port.eq(gen.pin),
            ]

        shown = [mode.mode == AUTO, mode.mode == HOLD, rc_lost, link.link_error]
        for i in range(min(self.n_leds, len(shown))):
            m.d.comb += self.led[i].eq(shown[i])
        return m


def autopilot_pins(board: str, platform=None) -> dict[str, object]:
    """The autopilot's pins on ``board``: its row of :data:`AUTOPILOT_PINS`, else the ``autopilot:`` group of
    the platform's pin file (``platform.autopilot_pins``; the Xilinx boards). ValueError for a board without."""
    if board in AUTOPILOT_PINS:
        return AUTOPILOT_PINS[board]
    given = getattr(platform, "autopilot_pins", None)
    if given is not None:
        return given.table()
    if getattr(platform, "takes_autopilot_pins", False):
        where = getattr(platform, "pin_source", None)
        if where:
            raise ValueError(
                f"The pin file {where} has no 'autopilot:' group; the autopilot top takes its receiver, encoder, "
                "servo and throttle pins from there (docs/boards.md, 'Autopilot pins')."
            )
        raise ValueError(
            f"ugvhdl does not know the {board} board's expansion-header pins; give the autopilot top's receiver, "
            "encoder, servo and throttle pins in a pin file (--pins, its 'autopilot:' group; docs/boards.md, "
            "'Autopilot pins')."
        )
    raise ValueError(
        f"The {board} board has no autopilot pin table; the autopilot top is built for "
        f"{', '.join(sorted(AUTOPILOT_PINS))}, and for xup_v2p and ugv_autopilot with their pins in a pin file."
    )


class AutopilotTop(Elaboratable):
    """:class:`AutopilotCore` on a board with autopilot pins (:func:`autopilot_pins`): its default clock (or
    ``pll``'s), ``uart`` 0 to the companion, the pins of the table, its LEDs, and button 0 to clear the link
    error. ``pins`` overrides the board's table."""

    def __init__(
        self, graph: Graph, board: str, *, clk_hz: float, n_leds: int = 0, pll=None, pins: dict | None = None
    ) -> None:
        self._MustUse__silence = True  # as AutopilotCore: only a top that was made counts as unused
        pins = pins if pins is not None else autopilot_pins(board)
        self.graph, self.board, self.pll, self.pins = graph, board, pll, pins
        self.core = AutopilotCore(
            graph, clk_hz=clk_hz, n_rc=len(pins["rc"]), n_leds=min(n_leds, len(_LEDS)), exact_sample_period=pll is None
        )
        self.bridge = isinstance(self.core.vehicle.throttle, HBridge)
        if self.bridge and not pins.get("direction"):
            self.core._MustUse__silence = True  # refused, not unused
            raise ValueError(
                f"The throttle is an H-bridge, but the {board} board's autopilot pins have no 'direction' pin."
            )
        self._MustUse__silence = False

    @classmethod
    def for_platform(cls, graph: Graph, board: str, platform, *, pll=None) -> AutopilotTop:
        return cls(
            graph,
            board,
            clk_hz=platform.default_clk_frequency if pll is None else pll.f_out_hz,
            n_leds=_count(platform, "led"),
            pll=pll,
            pins=autopilot_pins(board, platform),
        )

    def resources(self) -> list[Resource]:
        """The autopilot's pins as platform resources (``rc`` 0.., ``encoder_a``/``_b``, ``servo``, ``esc``, and
        an H-bridge's ``direction``)."""
        p = self.pins
        attrs, pull = p["attrs"], {**p["attrs"], **p["pull_up"]}
        conn_in, conn_out = p["conn_in"], p["conn_out"]
        out = [Resource("rc", i, Pins(pin, dir="i", conn=conn_in), Attrs(**attrs)) for i, pin in enumerate(p["rc"])]
        out += [
            Resource("encoder_a", 0, Pins(p["enc_a"], dir="i", conn=conn_in), Attrs(**pull)),
            Resource("encoder_b", 0, Pins(p["enc_b"], dir="i", conn=conn_in), Attrs(**pull)),
            Resource("servo", 0, Pins(p["servo"], dir="o", conn=conn_out), Attrs(**attrs)),
            Resource("esc", 0, Pins(p["esc"], dir="o", conn=conn_out), Attrs(**attrs)),
        ]
        if self.bridge:
            out.append(Resource("direction", 0, Pins(p["direction"], dir="o", conn=conn_out), Attrs(**attrs)))
        return out

    def elaborate(self, platform) -> Module:
        m = Module()
        core = self.core
        if self.pll is not None:
            _pll_domain(m, platform, self.pll)
        if "servo" not in {name for name, _ in platform.resources}:
            platform.add_resources(self.resources())
        m.submodules.autopilot = core
        uart = platform.request("uart", 0, dir="-")
        m.submodules.uart_rx = urx = io.Buffer("i", uart.rx)
        m.submodules.uart_tx = utx = io.Buffer("o", uart.tx)
        m.d.comb += [core.rx.eq(urx.i), utx.o.eq(core.tx)]
        for i in range(core.n_rc):
            m.submodules[f"rc_{i}"] = buf = io.Buffer("i", platform.request("rc", i, dir="-"))
            m.d.comb += core.rc[i].eq(buf.i)  # each capture synchronises its own input
        for name, port in (("encoder_a", core.enc_a), ("encoder_b", core.enc_b)):
            m.submodules[name] = buf = io.Buffer("i", platform.request(name, 0, dir="-"))
            m.d.comb += port.eq(buf.i)
        outs = [("servo", core.servo), ("esc", core.esc)] + ([("direction", core.throttle_dir)] if self.bridge else [])
        for name, port in outs:
            m.submodules[name] = buf = io.Buffer("o", platform.request(name, 0, dir="-"))
            m.d.comb += buf.o.eq(port)
        for i in range(core.n_leds):
            m.submodules[f"led_{i}"] = led = io.Buffer("o", platform.request("led", i, dir="-"))
            m.d.comb += led.o.eq(core.led[i])
        if _count(platform, "button"):
            m.submodules.button_0 = button = io.Buffer("i", platform.request("button", 0, dir="-"))
            m.submodules.clear_sync = FFSynchronizer(button.i, core.clear_errors)
        return m
