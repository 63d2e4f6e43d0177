"""Xilinx Spartan-3AN Starter Kit (UG334, "Spartan-3A/3AN FPGA Starter Kit Board User Guide").

Device XC3S700AN-4FGG484 with a 50 MHz oscillator. The 3A and 3AN kits share the board and its
UCF; only the FPGA differs.

Pin source: the UCF listings of UG334 (https://docs.amd.com/v/u/en-US/ug334), read through copies
of that UCF rather than the PDF itself: a board database that reproduces the UG334 listings in
full, a student project quoting "the UCF from the board documentation" (clock, RS-232 DCE,
switches, LEDs agree), and Ken Chapman's Spartan-3A Starter Kit reference-design UCF (clock E12,
BTN_EAST T16, BTN_WEST U15, LED 0 R20 agree). BTN_NORTH T14 and BTN_SOUTH T15 come from the board
database only. The buttons are active high with pull-downs; the slide switches read 1 when up.
"""

from __future__ import annotations

from amaranth.build import Attrs, Clock, Pins, Resource, Subsignal
from amaranth_boards.resources import ButtonResources, LEDResources, SwitchResources

from ._common import UgvhdlXilinxPlatform

__all__ = ["S3ANStarterPlatform"]

_OUT = dict(IOSTANDARD="LVCMOS33", SLEW="SLOW", DRIVE="8")


class S3ANStarterPlatform(UgvhdlXilinxPlatform):
    """Spartan-3AN Starter Kit: ``clk50``, ``uart`` (the DCE DB9 port), ``led`` 0-7,
    ``switch`` 0-3, ``button`` 0-3 (north, east, south, west)."""

    device = "xc3s700an"
    package = "fgg484"
    speed = "4"
    default_clk = "clk50"
    yosys_family = "xc3sa"
    # DS557 (Spartan-3AN data sheet), XC3S700AN: 5,888 slices (2 LUT4 + 2 FF each), 20 18x18
    # multipliers, 20 18 Kb block RAMs.

    resources = [
        Resource("clk50", 0, Pins("E12", dir="i"), Attrs(IOSTANDARD="LVCMOS33"), Clock(50e6)),
        Resource(
            "uart",
            0,
            Subsignal("rx", Pins("E16", dir="i"), Attrs(IOSTANDARD="LVCMOS33")),
            Subsignal("tx", Pins("F15", dir="o"), Attrs(**_OUT)),
        ),
        *LEDResources(pins="R20 T19 U20 U19 V19 V20 Y22 W21", attrs=Attrs(**_OUT)),
        *SwitchResources(pins="V8 U10 U8 T9", attrs=Attrs(IOSTANDARD="LVCMOS33")),
        *ButtonResources(pins="T14 T16 T15 U15", attrs=Attrs(IOSTANDARD="LVCMOS33", PULLDOWN="TRUE")),
    ]
    connectors = []
