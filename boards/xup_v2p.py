"""Digilent XUP Virtex-II Pro Development System (the thesis' co-simulation board, chapter 3.1).

Device XC2VP30-7FF896 with a 100 MHz system clock.

Pin sources (the Xilinx/Digilent user guide UG069 itself was not available to check against):

* [GRLIB] ``designs/leon3-digilent-xup/leon3mp.ucf`` of GRLIB (Gaisler), mirrored e.g. at
  github.com/TUT-ASI/leon3-grlib-gpl-mirror: clock AJ15 (LVCMOS25, 10 ns PERIOD), reset AH5,
  RS-232 TXD AE7 / RXD AJ8 (LVCMOS25), DIP switches SW_0..3 AC11 AD11 AF8 AF9 (LVCMOS25),
  push buttons PB_ENTER AG5, PB_UP AH4, PB_DOWN AG3, PB_LEFT AH1, PB_RIGHT AH2,
  LEDs LED_0..3 AC4 AC3 AA6 AA5 (LVTTL).
* [MyHDL] the xupv2p board of C. Felton's MyHDL board library: clock AJ15 at 100 MHz,
  reset AH5 active low, LEDs AC4 AC3 AA6 AA5, part XC2VP30 FF896 -7.
* [pippo] ``demo_top.v`` of the pippo PowerPC core, quoting the XUP user guide: the LEDs light
  when the FPGA drives 0; a DIP switch that is on and a pressed button read as 0.

Cross-checked by two sources: clock, reset, LEDs. One source only ([GRLIB]): RS-232, DIP switches,
push buttons. The RS-232 port's flow-control lines are left out on purpose (not needed, not
confirmed).
"""

from __future__ import annotations

import os
from pathlib import Path

from amaranth.build import Attrs, Clock, Pins, PinsN, Resource
from amaranth_boards.resources import ButtonResources, LEDResources, SwitchResources, UARTResource

from ._common import UgvhdlXilinxPlatform
from .ugv_autopilot import load_autopilot_pins

__all__ = ["XupV2PPlatform"]


def _balls(io) -> list[str]:
    """The balls of a resource or subsignal, however nested."""
    names = getattr(io, "names", None)
    return list(names) if names is not None else [b for sub in io.ios for b in _balls(sub)]


class XupV2PPlatform(UgvhdlXilinxPlatform):
    """XUP Virtex-II Pro: ``clk100``, ``rst`` (active low), ``uart``, ``led`` 0-3, ``switch`` 0-3,
    ``button`` 0-4 (enter, up, down, left, right). LEDs, switches and buttons are active low on the
    board; the resources invert them, so 1 means lit / on / pressed.

    ``pin_file`` gives the autopilot top's pins (an ``autopilot:`` group, docs/boards.md): the expansion
    header's FPGA pins are in the XUP user guide (UG069), which could not be read here, so ugvhdl does not
    guess them."""

    device = "xc2vp30"
    package = "ff896"
    speed = "7"
    default_clk = "clk100"
    default_rst = "rst"
    yosys_family = "xc2vp"
    # DS083 (Virtex-II Pro data sheet), XC2VP30: 13,696 slices (2 LUT4 + 2 FF each), 136 18x18
    # multipliers, 136 18 Kb block RAMs. (The thesis prints 13,969 slices, a digit swap.)

    resources = [
        Resource("clk100", 0, Pins("AJ15", dir="i"), Attrs(IOSTANDARD="LVCMOS25"), Clock(100e6)),
        Resource("rst", 0, PinsN("AH5", dir="i"), Attrs(IOSTANDARD="LVTTL")),
        UARTResource(0, rx="AJ8", tx="AE7", attrs=Attrs(IOSTANDARD="LVCMOS25")),
        *LEDResources(pins="AC4 AC3 AA6 AA5", invert=True, attrs=Attrs(IOSTANDARD="LVTTL")),
        *SwitchResources(pins="AC11 AD11 AF8 AF9", invert=True, attrs=Attrs(IOSTANDARD="LVCMOS25")),
        *ButtonResources(pins="AG5 AH4 AG3 AH1 AH2", invert=True, attrs=Attrs(IOSTANDARD="LVTTL")),
    ]
    connectors = []
    takes_autopilot_pins = True

    def __init__(self, pin_file: str | os.PathLike | None = None, *, toolchain: str = "ISE") -> None:
        super().__init__(toolchain=toolchain)
        taken = {pin: f"the board's {res.name}" for res in self.resources.values() for pin in _balls(res)}
        #: The autopilot top's pins, from ``pin_file`` (None without one).
        self.autopilot_pins = None if pin_file is None else load_autopilot_pins(pin_file, taken)
        self.pin_source = None if pin_file is None else Path(pin_file).name
