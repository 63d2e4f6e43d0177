"""1BitSquared iCEBreaker: iCE40UP5K-SG48 with a 12 MHz oscillator and an FTDI FT2232H (UART on channel B).

The board is amaranth-boards' ``ICEBreakerPlatform`` (its pins, I/O standards and polarities) with the
LEDs and buttons of the break-off PMOD section, which ships attached: seven LEDs (the red and green LED of
the main board, then the five of the break-off part) and four buttons (the user button, then the three of
the break-off part). The open tool chain builds it: yosys ``synth_ice40``, nextpnr-ice40, icepack; the
board is programmed with ``iceprog top.bin``.
"""

from __future__ import annotations

from amaranth_boards.icebreaker import ICEBreakerPlatform

__all__ = ["IcebreakerPlatform"]


class IcebreakerPlatform(ICEBreakerPlatform):
    """iCEBreaker: ``clk12``, ``uart`` (FTDI), ``led`` 0-6, ``button`` 0-3 (1 = lit / pressed)."""

    #: The ugvhdl device family and build target of the board's part.
    yosys_family = "ice40"
    ugvhdl_target = "ice40up5k-sg48"
    #: The file nextpnr writes and the command that loads it (written into the build, never run).
    bitstream = "top.bin"
    program_command = "iceprog top.bin"
    needs_pin_file = False

    def __init__(self) -> None:
        super().__init__()
        self.add_resources(self.break_off_pmod)
