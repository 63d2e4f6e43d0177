"""The thesis' UGV autopilot board (chapter 3.2): a Spartan-3 1400AN at 100 MHz with RS-232 ports.

Its pin-out is not public, so this board takes its pins from a user-supplied YAML pin file and
refuses to guess: without one, constructing the platform stops with a :class:`BoardError`.

Assumptions (the thesis gives neither): package FGG676 (the XC3S1400AN's FGG484 option is
discontinued) and speed grade -4; a pin file can set ``package`` and ``speed``. Pin-file format
(see docs/boards.md)::

    package: fgg676          # optional (fgg676 | fgg484)
    speed: 4                 # optional (4 | 5)
    iostandard: LVCMOS33     # optional default for every pin below
    clock: {pin: C13, frequency: 100e6}       # frequency in Hz, optional (100 MHz)
    uart: {tx: A3, rx: B3}
    reset: {pin: D7, active_low: true}        # optional
    leds: {pins: [E1, E2], active_low: false} # optional; likewise switches, buttons
    autopilot: {rc: [H1, H2, H3, H4], encoder_a: J1, encoder_b: J2, servo: K1, esc: K2, direction: K3}

Every group may also have its own ``iostandard``. ``autopilot`` (optional) holds the pins of the autopilot top
(``--top autopilot``): receiver channels from 1, the encoder's phases, the servo, the ESC (or an H-bridge's
PWM) and, for an H-bridge, its direction pin. The XUP board takes the same group from a pin file of its own
(:func:`load_autopilot_pins`), its expansion header's pins not being public here.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from amaranth.build import Attrs, Clock, Pins, PinsN, Resource, Subsignal
from amaranth_boards.resources import ButtonResources, LEDResources, SwitchResources

from ugvhdl._read import InputFileError, read_input_file
from ugvhdl.errors import DesignError, DesignErrors, Location

from ._common import BoardError, UgvhdlXilinxPlatform

__all__ = [
    "PIN_FILE_ENV",
    "AutopilotIO",
    "AutopilotPins",
    "UgvAutopilotPlatform",
    "load_autopilot_pins",
    "load_pin_file",
]

#: Environment variable naming the pin file when none is passed to the constructor.
PIN_FILE_ENV = "UGVHDL_AUTOPILOT_PINS"

_PIN_RE = re.compile(r"^[A-Z]{1,2}[0-9]{1,2}$")
_PACKAGES = ("fgg676", "fgg484")
_SPEEDS = ("4", "5")
# Single-ended Spartan-3A standards (DS529); enough for clock, UART, LEDs, switches and buttons.
_IOSTANDARDS = ("LVCMOS33", "LVCMOS25", "LVCMOS18", "LVCMOS15", "LVCMOS12", "LVTTL", "PCI33_3", "PCI66_3")


@dataclass(frozen=True)
class PinGroup:
    """Pins of one kind of resource (LEDs, switches, buttons), bit 0 first."""

    pins: tuple[str, ...]
    active_low: bool
    iostandard: str


@dataclass(frozen=True)
class AutopilotIO:
    """The autopilot top's pins from a pin file's ``autopilot:`` group (BGA balls)."""

    rc: tuple[str, ...]
    encoder_a: str
    encoder_b: str
    servo: str
    esc: str
    direction: str | None
    iostandard: str

    def table(self) -> dict[str, object]:
        """The pins in the form of ``ugvhdl.rtl.autopilot.top.AUTOPILOT_PINS`` (balls, no connector); the encoder
        inputs get the FPGA's pull-up, as on the Lattice boards."""
        return {
            "conn_in": None,
            "rc": self.rc,
            "enc_a": self.encoder_a,
            "enc_b": self.encoder_b,
            "conn_out": None,
            "servo": self.servo,
            "esc": self.esc,
            "direction": self.direction,
            "attrs": {"IOSTANDARD": self.iostandard},
            "pull_up": {"PULLUP": "TRUE"},
        }


@dataclass(frozen=True)
class AutopilotPins:
    """The contents of a checked pin file."""

    source: str
    package: str
    speed: str
    clock_pin: str
    clock_hz: float
    clock_iostandard: str
    uart_tx: str
    uart_rx: str
    uart_iostandard: str
    reset: PinGroup | None = None
    groups: dict[str, PinGroup] = field(default_factory=dict)
    autopilot: AutopilotIO | None = None

    def resources(self) -> list[Resource]:
        res = [
            Resource(
                "clk100",
                0,
                Pins(self.clock_pin, dir="i"),
                Attrs(IOSTANDARD=self.clock_iostandard),
                Clock(self.clock_hz),
            ),
            Resource(
                "uart",
                0,
                Subsignal("rx", Pins(self.uart_rx, dir="i")),
                Subsignal("tx", Pins(self.uart_tx, dir="o")),
                Attrs(IOSTANDARD=self.uart_iostandard),
            ),
        ]
        if self.reset is not None:
            pins = (PinsN if self.reset.active_low else Pins)(self.reset.pins[0], dir="i")
            res.append(Resource("rst", 0, pins, Attrs(IOSTANDARD=self.reset.iostandard)))
        makers = {"leds": LEDResources, "switches": SwitchResources, "buttons": ButtonResources}
        for key, group in self.groups.items():
            res += makers[key](pins=list(group.pins), invert=group.active_low, attrs=Attrs(IOSTANDARD=group.iostandard))
        return res


class _Checker:
    """Walks the composed YAML tree, collecting every mistake with its location."""

    def __init__(self, source: str, taken: dict[str, str] | None = None) -> None:
        self.source = source
        self.errors: list[DesignError] = []
        self.pins_seen: dict[str, str] = dict(taken or {})

    def error(self, node: yaml.Node | None, message: str) -> None:
        loc = None
        if node is not None:
            loc = Location(self.source, node.start_mark.line + 1, node.start_mark.column + 1)
        self.errors.append(DesignError(message, loc))

    def mapping(self, node: yaml.Node, what: str, allowed: tuple[str, ...]) -> dict[str, yaml.Node] | None:
        if not isinstance(node, yaml.MappingNode):
            self.error(node, f"{what} must be a mapping.")
            return None
        out: dict[str, yaml.Node] = {}
        for key, value in node.value:
            name = key.value if isinstance(key, yaml.ScalarNode) else None
            if name not in allowed:
                self.error(key, f"Unknown key {name!r} in {what}; expected one of: {', '.join(allowed)}.")
            elif name in out:
                self.error(key, f"Key {name!r} is given twice in {what}.")
            else:
                out[name] = value
        return out

    def scalar(self, node: yaml.Node, what: str) -> str | None:
        if not isinstance(node, yaml.ScalarNode) or node.tag == "tag:yaml.org,2002:null":
            self.error(node, f"{what} must be a single value.")
            return None
        return str(node.value)

    def choice(self, node: yaml.Node | None, what: str, options: tuple[str, ...], default: str) -> str:
        if node is None:
            return default
        value = self.scalar(node, what)
        if value is None:
            return default
        norm = next((o for o in options if o.lower() == value.strip().lower()), None)
        if norm is None:
            self.error(node, f"{what} {value!r} is not one of: {', '.join(options)}.")
            return default
        return norm

    def boolean(self, node: yaml.Node | None, what: str, default: bool) -> bool:
        if node is None:
            return default
        if isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:bool":
            return yaml.safe_load(node.value) is True
        self.error(node, f"{what} must be true or false.")
        return default

    def pin(self, node: yaml.Node | None, what: str, parent: yaml.Node) -> str:
        if node is None:
            self.error(parent, f"{what} is missing.")
            return "?"
        value = self.scalar(node, what)
        if value is None:
            return "?"
        pin = value.strip().upper()
        if not _PIN_RE.match(pin):
            self.error(node, f"{what} {value!r} is not a BGA ball name such as 'C13' or 'AB7'.")
        elif pin in self.pins_seen:
            self.error(node, f"{what} uses pin {pin}, already used by {self.pins_seen[pin]}.")
        else:
            self.pins_seen[pin] = what
        return pin

    def autopilot(self, node: yaml.Node, default_std: str) -> AutopilotIO | None:
        """The ``autopilot:`` group: ``rc`` (1 to 8 pins, channel 1 first), the encoder, servo and ESC pins, an
        optional ``direction`` and ``iostandard``."""
        keys = ("rc", "encoder_a", "encoder_b", "servo", "esc", "direction", "iostandard")
        g = self.mapping(node, "autopilot", keys)
        if g is None:
            return None
        rc_node = g.get("rc")
        if not isinstance(rc_node, yaml.SequenceNode) or not 1 <= len(rc_node.value) <= 8:
            self.error(rc_node or node, "autopilot.rc must be a list of 1 to 8 pins, receiver channel 1 first.")
            rc: tuple[str, ...] = ()
        else:
            rc = tuple(self.pin(p, f"autopilot.rc[{i}]", rc_node) for i, p in enumerate(rc_node.value))
        one = {k: self.pin(g.get(k), f"autopilot.{k}", node) for k in ("encoder_a", "encoder_b", "servo", "esc")}
        direction = self.pin(g["direction"], "autopilot.direction", node) if "direction" in g else None
        std = self.choice(g.get("iostandard"), "autopilot.iostandard", _IOSTANDARDS, default_std)
        return AutopilotIO(rc, one["encoder_a"], one["encoder_b"], one["servo"], one["esc"], direction, std)

    def frequency(self, node: yaml.Node | None) -> float:
        if node is None:
            return 100e6
        value = self.scalar(node, "clock.frequency")
        try:  # ASCII only: float() would also read other scripts' digits ('١٠٠e6')
            hz = float(value) if value is not None and value.isascii() else 0.0
        except ValueError:
            hz = 0.0
        if not 1e6 <= hz <= 500e6:
            self.error(node, f"clock.frequency {value!r} must be a number of Hz from 1e6 to 500e6.")
            return 100e6
        return hz


def _compose(text: str, source: str, empty: str) -> yaml.Node:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        loc = Location(source, mark.line + 1, mark.column + 1) if mark is not None else None
        raise DesignErrors([DesignError(f"The pin file is not valid YAML: {exc}", loc)]) from None
    if root is None:
        raise DesignErrors([DesignError(f"The pin file is empty; it needs {empty}.", Location(source, 1, 1))])
    return root


def _parse(text: str, source: str) -> AutopilotPins:
    c = _Checker(source)
    root = _compose(text, source, "at least 'clock' and 'uart'")
    top = c.mapping(
        root,
        "the pin file",
        ("package", "speed", "iostandard", "clock", "uart", "reset", "leds", "switches", "buttons", "autopilot"),
    )
    if top is None:
        raise DesignErrors(c.errors)
    package = c.choice(top.get("package"), "package", _PACKAGES, "fgg676")
    speed = c.choice(top.get("speed"), "speed", _SPEEDS, "4")
    default_std = c.choice(top.get("iostandard"), "iostandard", _IOSTANDARDS, "LVCMOS33")

    def std(group: dict[str, yaml.Node], what: str) -> str:
        return c.choice(group.get("iostandard"), f"{what}.iostandard", _IOSTANDARDS, default_std)

    clock_pin, clock_hz, clock_std = "?", 100e6, default_std
    if "clock" not in top:
        c.error(root, "The pin file needs a 'clock' entry with the 100 MHz clock pin.")
    elif (clock := c.mapping(top["clock"], "clock", ("pin", "frequency", "iostandard"))) is not None:
        clock_pin = c.pin(clock.get("pin"), "clock.pin", top["clock"])
        clock_hz = c.frequency(clock.get("frequency"))
        clock_std = std(clock, "clock")

    tx = rx = "?"
    uart_std = default_std
    if "uart" not in top:
        c.error(root, "The pin file needs a 'uart' entry with the RS-232 'tx' and 'rx' pins.")
    elif (uart := c.mapping(top["uart"], "uart", ("tx", "rx", "iostandard"))) is not None:
        tx = c.pin(uart.get("tx"), "uart.tx", top["uart"])
        rx = c.pin(uart.get("rx"), "uart.rx", top["uart"])
        uart_std = std(uart, "uart")

    reset = None
    if "reset" in top and (r := c.mapping(top["reset"], "reset", ("pin", "active_low", "iostandard"))):
        reset = PinGroup(
            (c.pin(r.get("pin"), "reset.pin", top["reset"]),),
            c.boolean(r.get("active_low"), "reset.active_low", True),
            std(r, "reset"),
        )

    groups: dict[str, PinGroup] = {}
    for key in ("leds", "switches", "buttons"):
        if key not in top:
            continue
        g = c.mapping(top[key], key, ("pins", "active_low", "iostandard"))
        if g is None:
            continue
        pins_node = g.get("pins")
        if not isinstance(pins_node, yaml.SequenceNode) or not pins_node.value:
            c.error(pins_node or top[key], f"{key}.pins must be a non-empty list of pins, bit 0 first.")
            continue
        pins = tuple(c.pin(p, f"{key}.pins[{i}]", pins_node) for i, p in enumerate(pins_node.value))
        groups[key] = PinGroup(pins, c.boolean(g.get("active_low"), f"{key}.active_low", False), std(g, key))

    autopilot = c.autopilot(top["autopilot"], default_std) if "autopilot" in top else None
    if c.errors:
        raise DesignErrors(c.errors)
    return AutopilotPins(
        source, package, speed, clock_pin, clock_hz, clock_std, tx, rx, uart_std, reset, groups, autopilot
    )


def _read(path: str | os.PathLike, what: str) -> str:
    p = Path(path)
    try:
        data = read_input_file(p, what)  # a regular file of at most 10 MB
        return data.decode("utf-8")
    except InputFileError as exc:
        msg = str(exc)
        raise BoardError(msg[0].upper() + msg[1:]) from None
    except UnicodeDecodeError:
        raise BoardError(f"The {what} {str(p)!r} is not UTF-8 text.") from None


def load_autopilot_pins(path: str | os.PathLike, taken: dict[str, str] | None = None) -> AutopilotIO:
    """The ``autopilot:`` group of a pin file for a board whose other pins are built in (the XUP board): the file
    holds only ``iostandard`` (optional) and ``autopilot``; ``taken`` maps the board's own pins to their use, so
    that a pin used twice is reported. Every mistake at once, as :class:`DesignErrors`."""
    source = str(path)
    text = _read(path, "autopilot pin file")
    c = _Checker(source, taken)
    root = _compose(text, source, "an 'autopilot' group")
    top = c.mapping(root, "the pin file", ("iostandard", "autopilot"))
    if top is None:
        raise DesignErrors(c.errors)
    default_std = c.choice(top.get("iostandard"), "iostandard", _IOSTANDARDS, "LVCMOS33")
    autopilot = None
    if "autopilot" not in top:
        c.error(root, "The pin file needs an 'autopilot' group with the autopilot top's pins.")
    else:
        autopilot = c.autopilot(top["autopilot"], default_std)
    if c.errors or autopilot is None:
        raise DesignErrors(c.errors)
    return autopilot


def load_pin_file(path: str | os.PathLike) -> AutopilotPins:
    """Read and check a pin file; every mistake is reported at once as :class:`DesignErrors`."""
    return _parse(_read(path, "ugv_autopilot pin file"), str(path))


class UgvAutopilotPlatform(UgvhdlXilinxPlatform):
    """The UGV autopilot, pins from a pin file: ``clk100``, ``uart``, optional ``rst``, ``led``,
    ``switch``, ``button`` (active-low groups are inverted, so 1 means lit / on / pressed)."""

    device = "xc3s1400an"
    package = "fgg676"  # assumed, see the module docstring
    speed = "4"  # assumed
    default_clk = "clk100"
    yosys_family = "xc3sa"
    needs_pin_file = True
    takes_autopilot_pins = True
    # DS557 (Spartan-3AN data sheet), XC3S1400AN: 11,264 slices (2 LUT4 + 2 FF each), 32 18x18
    # multipliers, 32 18 Kb block RAMs (the thesis: 11,264 slices, 32 multipliers, 576K block RAM).
    resources = []
    connectors = []

    def __init__(self, pin_file: str | os.PathLike | None = None, *, toolchain: str = "ISE") -> None:
        path = pin_file if pin_file is not None else os.environ.get(PIN_FILE_ENV)
        if not path:
            raise BoardError(
                "The ugv_autopilot board has no public pin-out, so ugvhdl will not guess its pins: give a "
                f"pin file (YAML with at least 'clock' and 'uart'; format in docs/boards.md) as pin_file= "
                f"or in the environment variable {PIN_FILE_ENV}."
            )
        self.pins = load_pin_file(path)
        #: The autopilot top's pins (the file's ``autopilot:`` group), and where they were to come from.
        self.autopilot_pins = self.pins.autopilot
        self.pin_source = Path(path).name
        self.package = self.pins.package
        self.speed = self.pins.speed
        self.resources = self.pins.resources()
        if self.pins.reset is not None:
            self.default_rst = "rst"
        super().__init__(toolchain=toolchain)
