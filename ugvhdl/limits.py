"""The ranges of the physical numbers ugvhdl accepts, in one place.

The design checker (``clock_hz``, ``sample_period``, ``time_limit``), the command-line options (``--baud``,
``--time-limit``, ``--timeout``, ...) and the library functions behind them (the UART divisor, the HIL host)
all read their bounds from here, so an option can never accept what the library then refuses. This module
imports nothing, so the command line can build its option types without loading Amaranth.
"""

from __future__ import annotations

__all__ = [
    "ARCHITECTURES",
    "MAX_BAUD",
    "MAX_CLOCK_HZ",
    "MAX_CYCLES_PER_SAMPLE",
    "MAX_FORMAT_WIDTH",
    "MAX_INPUT_BYTES",
    "MAX_PROVE_DEPTH",
    "MAX_PROVE_TIMEOUT_S",
    "MAX_RETRIES",
    "MAX_SAMPLE_PERIOD_S",
    "MAX_TIMEOUT_S",
    "MAX_TIME_LIMIT_S",
    "MIN_BAUD",
    "MIN_CLOCK_HZ",
]

#: The controller's clock: from a slow 1 kHz (a microcontroller-like test clock) to 1 GHz, beyond anything
#: the supported FPGA families reach.
MIN_CLOCK_HZ = 1e3
MAX_CLOCK_HZ = 1e9
#: Longest sample period: a controller that looks at the truck less often than every 10 s cannot steer it.
MAX_SAMPLE_PERIOD_S = 10.0
#: Most clock cycles in one sample period: the board top's sample timer is at most 32 bits.
MAX_CYCLES_PER_SAMPLE = 2**32
#: Longest simulated mission (the design's ``time_limit`` and ``--time-limit``): one day.
MAX_TIME_LIMIT_S = 86_400.0
#: Baud rates of the serial link: 300 baud (the slowest standard rate) to 12 Mbaud (the fastest USB serial
#: adapters, FT232H). Whether a rate can be made from a board's clock is checked by the UART divisor.
MIN_BAUD = 300.0
MAX_BAUD = 12_000_000.0
#: Longest wait for one HIL response, and most resends of one frame.
MAX_TIMEOUT_S = 60.0
#: ``prove``: the most steps of an induction or a bounded check (beyond any sample of a design: 2^16 cycles),
#: and the longest time given to one property (a day).
MAX_PROVE_DEPTH = 65_536
MAX_PROVE_TIMEOUT_S = 86_400.0
MAX_RETRIES = 1000
#: Widest fixed-point format a user may write (bits).
MAX_FORMAT_WIDTH = 64
#: Largest input file (design, pin file) that ugvhdl reads; the real ones are a few kB.
MAX_INPUT_BYTES = 10_000_000

#: The values of ``architecture:`` (a design's, a block's, ``build --architecture``): the hardware form of
#: blocks that have several. Here, beside the limits, because the CLI checks it without loading a design.
ARCHITECTURES = ("auto", "parallel", "serial")
