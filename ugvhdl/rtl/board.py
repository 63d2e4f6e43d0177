"""The board top-level: the controller core behind the serial link, with a sample strobe and status LEDs.

One sensor frame in, one response frame out, per sample (the frame format is :mod:`ugvhdl.link.frame`)::

    sensor frame    SEQ | the gateway inputs (raw, in design order) | flags        | CRC-16
    response frame  SEQ | the gateway outputs (raw, in design order) | waypoint | arrived | link_errors | CRC-16

:func:`sensor_fields` and :func:`response_fields` are the one definition of both payloads, used by this
top and by the host (:mod:`ugvhdl.hil`). ``flags`` bit 0 (:data:`FLAG_RESTART`) resets the controller's
state (PI integrator, planner index) before the sample is computed: the host sets it on the first sample
of a run, so a mission always starts from the state the simulation starts from. ``waypoint``/``arrived``
are the planner's state after the sample, ``link_errors`` the board's count of dropped frames.

Sample strobe (``strobe``):

* ``"frame"`` (hardware in the loop, single step): a good sensor frame starts one sample, the response
  goes out when ``done`` comes. Cycle for cycle this is what the simulation backends do (start, the
  static latency, done). A frame that repeats the sequence number of the sample just computed is a retry
  of the host, whose response was lost: it is answered with the held outputs and is **not** computed again,
  so no sample is ever applied twice. (A restart frame is always computed: restarting and computing the
  first sample again gives the same state, and a new run must not be mistaken for the retry of an old one.)
* ``"timer"`` (stand-alone autopilot): a free-running divider starts a sample every ``sample_period`` of
  the *board's* clock; sensor frames only update the held inputs, and every sample's result is sent back
  as a telemetry frame echoing the last sensor frame's sequence number.

The controller's timing is in clock cycles, so it runs unchanged at any board clock; the UART divisor and
the sample divider are computed from the board's clock (``clk_hz``), not from the design's ``clock_hz``.

A core whose planner reads a RAM (a design with ``vehicle:``) also takes the mission frames of
:mod:`ugvhdl.link.mission` on the same link (:func:`mission_loader`): a new mission in place restarts the
controller as a restart flag does.

LEDs: the top LED shows the sticky link error (a frame was dropped), the others the waypoint index
(bit 0 on LED 0). ``clear_errors`` (button 0 on the boards) clears the error.
"""

from __future__ import annotations

from amaranth.hdl import ClockDomain, ClockSignal, Const, Elaboratable, Instance, Module, ResetInserter, Signal, Value
from amaranth.lib import io, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

from ..back.pll import Pll
from ..ir import Graph
from ..link.frame import Field, FrameCodec
from .controller import ControllerTop, controller_signature, signature_ports
from .link import ERROR_COUNT_WIDTH, LinkEndpoint
from .uart import baud_divisor

__all__ = [
    "DEFAULT_BAUD",
    "FLAG_RESTART",
    "STROBES",
    "BoardCore",
    "BoardTop",
    "response_fields",
    "sample_cycles",
    "sensor_fields",
]

#: Baud rate of the link unless a build or HIL option says otherwise.
DEFAULT_BAUD = 115_200
#: Bit 0 of the sensor frame's ``flags``: reset the controller state before this sample.
FLAG_RESTART = 0x01
#: The sample strobes: ``frame`` (single step, hardware in the loop) or ``timer`` (stand-alone).
STROBES = ("frame", "timer")


def _core_fields(graph: Graph, direction: str, strobe: str) -> list[Field]:
    """The core's ports of one direction but its strobe (and the autopilot's ``reenter``), raw, in the order
    of its signature."""
    ports = signature_ports(controller_signature(graph))
    return [Field(n, w, s) for n, w, d, s in ports if d == direction and n not in (strobe, "reenter")]


def sensor_fields(graph: Graph) -> list[Field]:
    """Payload of a sensor frame: every gateway input as its raw integer, then ``flags``."""
    return [*_core_fields(graph, "in", "start"), Field("flags", 8)]


def response_fields(graph: Graph) -> list[Field]:
    """Payload of a response frame: every gateway output raw, the planner status, the link error count."""
    return [*_core_fields(graph, "out", "done"), Field("link_errors", ERROR_COUNT_WIDTH)]


def mission_link(graph: Graph, ctrl: ControllerTop) -> tuple[FrameCodec, FrameCodec] | None:
    """The mission frames' codecs (requests, replies) of a core whose planner reads a RAM, else None."""
    if ctrl.mission_ram is None:
        return None
    from ..link.mission import MissionLink

    ml = MissionLink.of(graph)
    return ml.request, ml.reply


def mission_loader(graph: Graph, ctrl: ControllerTop, link: LinkEndpoint) -> Elaboratable:
    """The loader of the core's planner RAM (:class:`~ugvhdl.rtl.mission.MissionLoader`), its power-on
    mission the compiled one."""
    from ..blocks.mission_planner import RAM_COLUMNS
    from ..link.mission import MissionLink
    from ..ops.emit import ram_columns
    from .mission import MissionLoader

    p = graph.blocks[graph.planner]
    cols = [o.name for o in ram_columns(p.datapath)[ctrl.mission_ram_name]]
    if tuple(cols) != RAM_COLUMNS:
        raise AssertionError(f"The planner's RAM has the columns {cols}, not {list(RAM_COLUMNS)}.")
    ml = MissionLink.of(graph)
    raws = list(zip(p.wx, p.wy, strict=True))
    assert ctrl.mission_ram is not None
    return MissionLoader(ml, ctrl.mission_ram, link, ml.checksum(raws), len(raws))


def sample_cycles(graph: Graph, clk_hz: float, *, exact: bool = True) -> int:
    """Clock cycles of one sample period at ``clk_hz`` (the clock the core gets, not the design's).

    ``exact``: the period must be a whole number of cycles (an oscillator's clock); without it the count is
    rounded (a PLL's clock, whose frequency is a ratio of the oscillator's: the board notes say the rounding).
    """
    n = round(graph.design.sample_period * clk_hz)
    if n < 1 or (exact and abs(n - graph.design.sample_period * clk_hz) > 1e-6 * n):
        raise ValueError(
            f"The sample period {graph.design.sample_period:g} s is not a whole number of cycles of a "
            f"{clk_hz:g} Hz clock."
        )
    return n


class BoardCore(wiring.Component):
    """Controller core + link endpoint + strobe logic, with plain ports (simulation and the board top).

    Ports: ``rx``/``tx`` (serial lines), ``led`` (``n_leds`` bits, 1 = lit), ``clear_errors`` (in) and
    ``idle`` (out: no sample is being computed and no response is due or on the line; for simulators that
    want to know when the board waits for the host).

    ``sample_period_cycles`` overrides the timer strobe's divider (for simulation; default: the design's
    sample period at ``clk_hz``). ``baud_divisor`` rejects a baud rate the clock cannot make within 2 %.
    """

    def __init__(
        self,
        graph: Graph,
        *,
        clk_hz: float,
        baud: float = DEFAULT_BAUD,
        strobe: str = "frame",
        n_leds: int = 4,
        sample_period_cycles: int | None = None,
        exact_sample_period: bool = True,
    ) -> None:
        if strobe not in STROBES:
            raise ValueError(f"The sample strobe must be one of {', '.join(STROBES)}, not {strobe!r}.")
        if not isinstance(n_leds, int) or n_leds < 0:
            raise ValueError(f"n_leds must be a non-negative int, not {n_leds!r}.")
        self.graph = graph
        self.clk_hz = float(clk_hz)
        self.baud = float(baud)
        self.divisor = baud_divisor(clk_hz, baud)
        self.strobe = strobe
        self.n_leds = n_leds
        self.sample_period_cycles = (
            sample_cycles(graph, clk_hz, exact=exact_sample_period)
            if sample_period_cycles is None
            else int(sample_period_cycles)
        )
        # Two cycles beyond start to done: ``go`` registers the strobe a cycle before ``start``, and
        # ``computing`` clears a cycle after ``done``; the next strobe must come after both.
        if self.sample_period_cycles < graph.cycles_to_done + 2:
            raise ValueError(
                f"A sample period of {self.sample_period_cycles} cycles is shorter than the controller's "
                f"latency ({graph.cycles_to_done} cycles)."
            )
        self.rx_fields = sensor_fields(graph)
        self.tx_fields = response_fields(graph)
        super().__init__(
            {
                "rx": In(1, init=1),
                "tx": Out(1, init=1),
                "led": Out(max(n_leds, 1)),
                "clear_errors": In(1),
                "idle": Out(1),
            }
        )

    def elaborate(self, platform: object) -> Module:
        m = Module()
        g = self.graph
        ctrl = ControllerTop(g, expose_state=False)
        loaded = mission_link(g, ctrl)
        link = LinkEndpoint(self.rx_fields, self.tx_fields, clk_hz=self.clk_hz, baud=self.baud, mission=loaded)
        restart = Signal()  # resets the controller's registers in this cycle
        if loaded is None:
            m.submodules.controller = ResetInserter({"sync": restart})(ctrl)
        else:
            reset = Signal()  # a restart, or a new mission in place
            m.submodules.controller = ResetInserter({"sync": reset})(ctrl)
            m.submodules.mission = loader = mission_loader(g, ctrl, link)
            m.d.comb += reset.eq(restart | loader.restart)
        m.submodules.link = link
        m.d.comb += [link.rx.eq(self.rx), self.tx.eq(link.tx), link.clear_errors.eq(self.clear_errors)]

        # Every port of the core but start and done is a field of a frame (sensor_fields, response_fields).
        for (name,), member, port in ctrl.signature.flatten(ctrl):
            if name in ("start", "done"):
                continue
            raw = Value.cast(port)
            if member.flow is In:
                m.d.comb += raw.eq(link.rx_data[name])
            else:
                m.d.comb += link.tx_data[name].eq(raw)
        m.d.comb += link.tx_data["link_errors"].eq(link.error_count)

        go = Signal()  # start the controller (one cycle after the frame, so a restart lands first)
        computing = Signal()  # from start until done
        pending = Signal()  # a response is due, waiting for the transmitter
        resend = Signal()
        wants_restart = link.frame_valid & link.rx_data["flags"][0]
        m.d.sync += go.eq(0)
        if self.strobe == "frame":
            last_seq = Signal(8)
            have_last = Signal()
            retry = have_last & (link.rx_seq == last_seq) & ~link.rx_data["flags"][0]
            with m.If(link.frame_valid):
                with m.If(retry):
                    m.d.comb += resend.eq(~computing & ~go)  # while computing, the response is coming
                with m.Else():
                    m.d.comb += restart.eq(wants_restart)
                    m.d.sync += [last_seq.eq(link.rx_seq), have_last.eq(1), go.eq(1)]
        else:
            timer = Signal(range(self.sample_period_cycles))
            m.d.comb += restart.eq(wants_restart)
            with m.If(timer == 0):
                m.d.sync += [timer.eq(self.sample_period_cycles - 1), go.eq(1)]
            with m.Else():
                m.d.sync += timer.eq(timer - 1)
        m.d.comb += ctrl.start.eq(go)

        with m.If(go):
            m.d.sync += computing.eq(1)
        with m.Elif(ctrl.done | restart):  # a restart also ends a sample in flight (timer strobe)
            m.d.sync += computing.eq(0)
        send = pending & ~link.tx_busy
        m.d.comb += link.send.eq(send)
        with m.If(send):
            m.d.sync += pending.eq(0)
        with m.If(ctrl.done | resend):
            m.d.sync += pending.eq(1)
        idle = ~go & ~computing & ~pending & ~link.tx_busy
        m.d.comb += self.idle.eq(idle if loaded is None else idle & ~loader.busy)

        if self.n_leds:
            shown = self.n_leds - 1
            if shown and "waypoint" in ctrl.signature.members:
                m.d.comb += self.led[:shown].eq(ctrl.waypoint)
            m.d.comb += self.led[shown].eq(link.link_error)
        return m


class BoardTop(Elaboratable):
    """:class:`BoardCore` on a board: its default clock, ``uart`` 0, every ``led`` it has, ``button`` 0
    (if any) to clear the link error. ``clk_hz`` must be the platform's default clock frequency, or, with
    ``pll`` (:mod:`ugvhdl.back.pll`), the PLL's output: the top then clocks the core from the PLL, fed by the
    oscillator's pad, and holds the core in reset until the PLL has locked (and 15 us more, as Amaranth's own
    iCE40 reset does for the block RAMs)."""

    def __init__(
        self,
        graph: Graph,
        *,
        clk_hz: float,
        baud: float = DEFAULT_BAUD,
        strobe: str = "frame",
        n_leds: int = 0,
        pll: Pll | None = None,
    ) -> None:
        self.graph = graph
        self.pll = pll
        if pll is not None and pll.f_out_hz != float(clk_hz):
            raise ValueError(f"The PLL makes {pll.f_out_hz:g} Hz, but the top was asked for {clk_hz:g} Hz.")
        self.core = BoardCore(
            graph, clk_hz=clk_hz, baud=baud, strobe=strobe, n_leds=n_leds, exact_sample_period=pll is None
        )

    @classmethod
    def for_platform(
        cls, graph: Graph, platform, *, baud: float = DEFAULT_BAUD, strobe: str = "frame", pll: Pll | None = None
    ) -> BoardTop:
        """The top for ``platform``: its clock frequency (or the PLL's) and its number of LEDs."""
        return cls(
            graph,
            clk_hz=platform.default_clk_frequency if pll is None else pll.f_out_hz,
            baud=baud,
            strobe=strobe,
            n_leds=_count(platform, "led"),
            pll=pll,
        )

    def elaborate(self, platform) -> Module:
        m = Module()
        core = self.core
        board_hz = core.clk_hz if self.pll is None else self.pll.f_in_hz
        if platform is not None and platform.default_clk_frequency != board_hz:
            raise ValueError(
                f"The board clock is {platform.default_clk_frequency:g} Hz, but the top was made for "
                f"{board_hz:g} Hz; use BoardTop.for_platform()."
            )
        if self.pll is not None:
            _pll_domain(m, platform, self.pll)
        m.submodules.board = core
        uart = platform.request("uart", 0, dir="-")
        m.submodules.uart_rx = rx = io.Buffer("i", uart.rx)
        m.submodules.uart_tx = tx = io.Buffer("o", uart.tx)
        m.d.comb += [core.rx.eq(rx.i), tx.o.eq(core.tx)]
        for i in range(core.n_leds):
            m.submodules[f"led_{i}"] = led = io.Buffer("o", platform.request("led", i, dir="-"))
            m.d.comb += led.o.eq(core.led[i])
        if _count(platform, "button"):  # asynchronous to the clock: two flip-flops against metastability
            m.submodules.button_0 = button = io.Buffer("i", platform.request("button", 0, dir="-"))
            m.submodules.clear_sync = FFSynchronizer(button.i, core.clear_errors)
        return m


def _pll_domain(m: Module, platform, pll: Pll) -> None:
    """The ``sync`` domain from ``pll``, fed by the pad of the platform's default clock, in reset until the
    PLL has locked and 15 us have passed (a reset-less counter in the PLL's clock)."""
    pad = platform.request(platform.default_clk, dir="-")
    m.domains.sync = sync = ClockDomain("sync")
    m.domains.por = ClockDomain("por", reset_less=True)
    core_clk = Signal()  # the PLL's output
    locked = Signal()
    p = pll.params
    if pll.primitive == "SB_PLL40_PAD":
        m.submodules.pll = Instance(
            "SB_PLL40_PAD",
            p_FEEDBACK_PATH=p["FEEDBACK_PATH"],
            p_DIVR=Const(p["DIVR"], 4),
            p_DIVF=Const(p["DIVF"], 7),
            p_DIVQ=Const(p["DIVQ"], 3),
            p_FILTER_RANGE=Const(p["FILTER_RANGE"], 3),
            io_PACKAGEPIN=pad.io,
            i_RESETB=Const(1),
            i_BYPASS=Const(0),
            o_PLLOUTGLOBAL=core_clk,
            o_LOCK=locked,
        )
    elif pll.primitive == "EHXPLLL":
        m.submodules.clk_buf = clk_buf = io.Buffer("i", pad)
        mhz = {"FREQUENCY_PIN_CLKI": f"{pll.f_in_hz / 1e6:g}", "FREQUENCY_PIN_CLKOP": f"{pll.f_out_hz / 1e6:g}"}
        # The analogue settings ecppll writes (and Lattice's tools choose) for every configuration.
        analog = {"ICP_CURRENT": "12", "LPF_RESISTOR": "8", "MFG_ENABLE_FILTEROPAMP": "1", "MFG_GMCREF_SEL": "2"}
        m.submodules.pll = Instance(
            "EHXPLLL",
            *(("a", k, v) for k, v in {**mhz, **analog}.items()),
            p_PLLRST_ENA="DISABLED",
            p_INTFB_WAKE="DISABLED",
            p_STDBY_ENABLE="DISABLED",
            p_DPHASE_SOURCE="DISABLED",
            p_OUTDIVIDER_MUXA="DIVA",
            p_OUTDIVIDER_MUXB="DIVB",
            p_OUTDIVIDER_MUXC="DIVC",
            p_OUTDIVIDER_MUXD="DIVD",
            p_CLKI_DIV=p["CLKI_DIV"],
            p_CLKOP_ENABLE="ENABLED",
            p_CLKOP_DIV=p["CLKOP_DIV"],
            p_CLKOP_CPHASE=p["CLKOP_CPHASE"],
            p_CLKOP_FPHASE=p["CLKOP_FPHASE"],
            p_FEEDBK_PATH=p["FEEDBK_PATH"],
            p_CLKFB_DIV=p["CLKFB_DIV"],
            i_RST=Const(0),
            i_STDBY=Const(0),
            i_CLKI=clk_buf.i,
            o_CLKOP=core_clk,
            i_CLKFB=core_clk,
            i_PHASESEL0=Const(0),
            i_PHASESEL1=Const(0),
            i_PHASEDIR=Const(1),
            i_PHASESTEP=Const(1),
            i_PHASELOADREG=Const(1),
            i_PLLWAKESYNC=Const(0),
            i_ENCLKOP=Const(0),
            o_LOCK=locked,
        )
    else:
        raise ValueError(f"The board top has no {pll.primitive} PLL.")
    m.d.comb += [ClockSignal("sync").eq(core_clk), ClockSignal("por").eq(core_clk)]
    # No constraint of its own on the PLL's output: nextpnr derives it from the oscillator pin's and the PLL's
    # dividers (its net is renamed by synthesis, so a constraint by name would miss it); the board build checks
    # that nextpnr's constraint is the core clock.
    delay = int(15e-6 * pll.f_out_hz)
    timer = Signal(range(delay + 1))
    with m.If(~locked):
        m.d.por += timer.eq(0)
    with m.Elif(timer != delay):
        m.d.por += timer.eq(timer + 1)
    m.d.comb += sync.rst.eq(timer != delay)


def _count(platform, name: str) -> int:
    """How many resources ``name`` 0, 1, … the platform defines."""
    return sum(1 for (n, _num) in platform.resources if n == name)
