"""Radiona ULX3S with the ECP5 LFE5U-85F-6BG381C, a 25 MHz oscillator and an FTDI FT231X UART.

The board is amaranth-boards' ``ULX3S_85F_Platform`` (pins, I/O types, pull modes): eight LEDs, the six
buttons (``button`` 0 is FIRE1), the FTDI UART (``uart`` 0, the board is the DCE). The open tool chain
builds it: yosys ``synth_ecp5``, nextpnr-ecp5, ecppack; the board is programmed with
``openFPGALoader -b ulx3s top.bit``.
"""

from __future__ import annotations

from amaranth_boards.ulx3s import ULX3S_85F_Platform

__all__ = ["Ulx3sPlatform"]


class Ulx3sPlatform(ULX3S_85F_Platform):
    """ULX3S 85F: ``clk25``, ``uart`` (FTDI), ``led`` 0-7, ``button`` 0-5 (1 = lit / pressed)."""

    yosys_family = "ecp5"
    ugvhdl_target = "lfe5u-85f-6"
    bitstream = "top.bit"
    program_command = "openFPGALoader -b ulx3s top.bit"
    needs_pin_file = False
