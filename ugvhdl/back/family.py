"""Device families: everything the back end knows about one FPGA architecture, behind one interface.

A :class:`Family` holds what synthesis, the resource report and the timing estimate need to know about an
architecture: the yosys synthesis command, the primitive tables (LUT size, carry cells, multiplier cells
and their operand width, block RAM), how flip-flops are recognised, how the mapped cells are counted and
packed into the family's logic units, the delay tables of the estimate with each cell's timing arcs, the
devices of the family, and (where an open tool exists) the place-and-route step. ``synth.py``,
``timing.py``, ``build.py`` and ``board_build.py`` only talk to this interface; the families themselves are
in ``xilinx.py`` (``xc2vp``, ``xc3sa``), ``ice40.py`` and ``ecp5.py``.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from ..ops import Op
    from ..ops.schedule import Corner
    from .devices import DelayTable, Device
    from .synth import Cell, Netlist

__all__ = [
    "DEFAULT_FAMILY",
    "DEFAULT_SPEED",
    "CellTiming",
    "Family",
    "OpDelays",
    "RoutedRun",
    "family",
    "family_names",
    "register_family",
]

#: The family of the thesis' part (XC2VP30): the defaults that depend on a family (the gain width) are its.
DEFAULT_FAMILY = "xc2vp"
#: Its speed grade on the XUP board: the default schedule is made for it.
DEFAULT_SPEED = "-7"


@dataclass(frozen=True)
class RoutedRun:
    """What a place-and-route step leaves: nextpnr's report, its log (without run times), the name of the
    bitstream file in the work folder, and the tools that ran."""

    report: dict[str, Any]
    log: str
    bitstream: str
    tools: tuple[str, ...]


@dataclass(frozen=True)
class OpDelays:
    """What the scheduler needs to know of a family's timing at one speed grade: the logic delay of one
    operation (without the net its result drives), the delay of a net by its fanout, and the budget of logic
    delay in one clock period after the register overheads (clock to out, setup)."""

    delay: Callable[[Op], float | tuple[float, ...]]
    overhead_ns: float
    #: Share of the clock period the modelled path may fill: the rest is the margin for what the op model
    #: does not see of the netlist estimate (how synthesis maps and merges the ops); an assumption.
    fill: float = 0.9
    net: Callable[[int], float] | None = None
    name: str = ""
    #: The strobes' paths, clock to setup (see :class:`ugvhdl.ops.schedule.Corner`); None: not modelled.
    enable: Callable[[int], float] | None = None
    count: Callable[[int, int], float] | None = None

    def budget_ns(self, period_ns: float) -> float:
        return period_ns * self.fill - self.overhead_ns

    def corner(self, period_ns: float, multicycle: bool = False) -> Corner:
        """This speed grade as a timing corner of the scheduler at the clock period ``period_ns``;
        ``multicycle`` where the family's sign-off times multicycle paths (``Family.multicycle``)."""
        from ..ops.schedule import Corner

        return Corner(
            self.delay,
            self.budget_ns(period_ns),
            self.net,
            self.name,
            period_ns * self.fill,
            multicycle,
            period_ns=period_ns,
            overhead_ns=self.overhead_ns,
            enable=self.enable,
            count=self.count,
        )


@dataclass
class CellTiming:
    """The timing arcs of one mapped primitive, as the estimate walks them.

    ``arcs``: (input pin, output pin, ns, delay-table symbol, step kind) of the combinational arcs;
    ``launches``: output pin -> (clock-to-out ns, symbol, kind); ``captures``: input pin -> (setup ns,
    symbol). A ``constant`` cell drives no timed path; an ``unknown`` one is timed as one LUT per arc.
    """

    arcs: list[tuple[str, str, float, str, str]] = field(default_factory=list)
    launches: dict[str, tuple[float, str, str]] = field(default_factory=dict)
    captures: dict[str, tuple[float, str]] = field(default_factory=dict)
    constant: bool = False
    unknown: bool = False


class Family(ABC):
    """One device family (``xc2vp``, ``xc3sa``, ``ice40``, ``ecp5``)."""

    #: Short name: the ``family`` of targets, netlists and reports.
    name: ClassVar[str]
    #: The family as its vendor calls it.
    title: ClassVar[str]
    #: Inputs of one LUT.
    lut_inputs: ClassVar[int] = 4
    #: Signed operand width of one hard multiplier: the width a gain may have and still use one.
    mult_width: ClassVar[int]
    #: The primitives of the family's carry chain, multipliers and block RAM (for the docs and reports).
    carry_cells: ClassVar[tuple[str, ...]]
    mult_cells: ClassVar[tuple[str, ...]]
    bram_cells: ClassVar[tuple[str, ...]]
    #: The yosys pass that maps to this family (for messages).
    synth_pass: ClassVar[str]
    #: The label of the synthesis script at which the design has been read and ``proc`` can run.
    first_label: ClassVar[str]
    #: Cell-type prefixes of flip-flops and latches.
    register_prefixes: ClassVar[tuple[str, ...]]
    #: Pins that carry a clock (not timed as data).
    clock_pins: ClassVar[frozenset[str]]
    #: Cell types whose output can share a logic element with the flip-flop it feeds.
    packable_into_ff: ClassVar[tuple[str, ...]]
    #: The data input pins of the flip-flops.
    ff_data_pins: ClassVar[tuple[str, ...]] = ("D",)
    #: Output pins whose first bit names a timing endpoint cell (register Q, product P …).
    label_pins: ClassVar[tuple[str, ...]] = ("Q", "P", "O")
    #: Keys of the resource report, in the order report.txt lists them.
    resource_keys: ClassVar[tuple[str, ...]]
    #: The resource key of the hard multipliers and of the packed logic units, and their names for people.
    mult_key: ClassVar[str] = "mults"
    packed_key: ClassVar[str] = "slices_est"
    mult_unit: ClassVar[str] = "MULT18X18"
    packed_unit: ClassVar[str] = "slices"
    #: The place-and-route tool of the family, or None where there is no open one.
    pnr_tool: ClassVar[str | None] = None
    #: The delay-table symbol of a cell the place-and-route tool does not time through (or None).
    pnr_untimed_through: ClassVar[str | None] = None
    #: True where the timing sign-off takes multicycle constraints (the vendor tool reads the build's
    #: TIMESPECs; the estimate times held registers' paths over their cycles): the scheduler then lets values
    #: cross cycle boundaries without pipeline registers. False where the sign-off checks one clock period
    #: on every path (nextpnr), so the schedule registers every crossing.
    multicycle: ClassVar[bool] = False

    # -- synthesis ---------------------------------------------------------------------------------------

    @abstractmethod
    def synth_command(self, top: str, run: str) -> str:
        """The yosys synthesis command for ``top`` restricted to the labels ``run`` (``from:to``)."""

    def finish_commands(self, top: str) -> list[str]:
        """The yosys commands after the snapshot before LUT mapping: the rest of the synthesis pass."""
        return [self.synth_command(top, "map_luts:")]

    def is_register(self, cell_type: str) -> bool:
        """True for the family's flip-flops and latches."""
        return cell_type.startswith(self.register_prefixes)

    # -- devices and resources ---------------------------------------------------------------------------

    @property
    @abstractmethod
    def devices(self) -> Mapping[str, Device]:
        """The devices of the family by name."""

    @abstractmethod
    def resources(self, netlist: Netlist, device: Device) -> dict[str, Any]:
        """The ``resources`` object of report.json for ``netlist`` on ``device``."""

    # -- timing ------------------------------------------------------------------------------------------

    def norm_speed(self, speed: str | int) -> str:
        """A speed grade as the delay tables name it (``7`` -> ``-7``)."""
        return norm_speed(speed)

    @abstractmethod
    def speed_grades(self) -> tuple[str, ...]:
        """The speed grades with a delay table."""

    @abstractmethod
    def delay_table(self, speed: str) -> DelayTable:
        """The delay table at speed grade ``speed`` (normalised, e.g. ``-6``)."""

    @abstractmethod
    def cell_timing(self, cell: Cell, table: DelayTable) -> CellTiming:
        """The timing arcs of one primitive."""

    def dedicated(self, drv: Cell, drv_pin: str, load: Cell, load_pin: str) -> bool:
        """True for a connection on a dedicated wire (inside a logic element or along a chain): no net delay."""
        return False

    @abstractmethod
    def op_delays(self, speed: str) -> OpDelays:
        """The delay of each datapath operation before mapping, for the scheduling pass (``ugvhdl.ops``)."""

    # -- place and route ---------------------------------------------------------------------------------

    def place_and_route(self, workdir: Path, device: Device, package: str, constraints: str) -> RoutedRun:
        """Place and route ``workdir/netlist.json`` (yosys' JSON of the top) with the pin ``constraints``
        file in ``workdir``, and pack the bitstream. Families without an open tool raise ``NotImplementedError``."""
        raise NotImplementedError(f"There is no open place and route for {self.title} ({self.name}).")

    def __repr__(self) -> str:
        return f"<family {self.name}>"


# ---------------------------------------------------------------------------------------------------------
# Shared helpers of the family modules
# ---------------------------------------------------------------------------------------------------------


def param_int(cell: Cell, name: str, default: int = 0) -> int:
    """A cell parameter as an integer (yosys writes binary strings for wide parameters)."""
    text = cell.parameters.get(name)
    if text is None:
        return default
    text = text.strip()
    try:
        return int(text, 2) if text and set(text) <= {"0", "1"} and len(text) > 1 else int(text)
    except ValueError:
        return default


def param_str(cell: Cell, name: str, default: str = "") -> str:
    """A string cell parameter (yosys may write strings as their bits; those are decoded)."""
    text = cell.parameters.get(name)
    if text is None:
        return default
    if text and set(text) <= {"0", "1"} and len(text) % 8 == 0 and len(text) > 8:
        raw = int(text, 2).to_bytes(len(text) // 8, "big")
        try:
            return raw.decode("ascii").lstrip("\0").strip()
        except UnicodeDecodeError:
            return text
    return text.strip()


def inputs(cell: Cell, clock_pins: frozenset[str]) -> list[str]:
    """The data input pins of ``cell`` (clock pins left out)."""
    return [p for p, d in cell.port_directions.items() if d == "input" and p not in clock_pins]


def outputs(cell: Cell) -> list[str]:
    """The output pins of ``cell``."""
    return [p for p, d in cell.port_directions.items() if d == "output"]


def norm_speed(speed: str | int) -> str:
    """A speed grade as ``-N`` (``7``, ``"-7"`` and ``" 7"`` are the same grade)."""
    text = str(speed).strip()
    if not text.startswith("-"):
        text = "-" + text
    return text


def drivers(netlist: Netlist) -> dict[int, tuple[Cell, str]]:
    """The driving cell and pin of every net bit."""
    found: dict[int, tuple[Cell, str]] = {}
    for cell in netlist.cells.values():
        for port, bits in cell.connections.items():
            if cell.port_directions.get(port) == "output":
                for bit in bits:
                    if isinstance(bit, int):
                        found[bit] = (cell, port)
    return found


_PIN_BIT = re.compile(r"^([A-Za-z_]+?)(\d+)$")


def pin_bus(pin: str) -> tuple[str, int | None]:
    """``P17`` -> (``P``, 17): the bus and bit of a one-bit pin of a primitive with numbered pins."""
    m = _PIN_BIT.match(pin)
    return (m.group(1), int(m.group(2))) if m else (pin, None)


# ---------------------------------------------------------------------------------------------------------
# The registry
# ---------------------------------------------------------------------------------------------------------

_FAMILIES: dict[str, Family] = {}


def register_family(fam: Family) -> Family:
    """Add ``fam`` to the families :func:`family` knows."""
    _FAMILIES[fam.name] = fam
    return fam


def _load() -> None:
    if not _FAMILIES:
        # Each module registers its families; the thesis' Xilinx families first, then the open ones.
        import_module(f"{__package__}.xilinx")
        import_module(f"{__package__}.ice40")
        import_module(f"{__package__}.ecp5")


def family(name: str) -> Family:
    """The family named ``name`` (``xc2vp``, ``xc3sa``, ``ice40``, ``ecp5``)."""
    _load()
    key = str(name).strip().lower()
    if key not in _FAMILIES:
        raise ValueError(f"Unsupported family {name!r}; use one of: {', '.join(family_names())}.")
    return _FAMILIES[key]


def family_names() -> tuple[str, ...]:
    """The known families, Xilinx first (the order they were added)."""
    _load()
    return tuple(_FAMILIES)
