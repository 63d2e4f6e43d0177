"""The ranges of the physical numbers ugvhdl accepts, in one place.

The design checker (``clock_hz``, ``sample_period``, ``time_limit``), the command-line options (``--baud``,
``--time-limit``, ``--timeout``, ...) and the library functions behind them (the UART divisor, the HIL host)
all read their bounds from here, so an option can never accept what the library then refuses. This module
imports nothing, so the command line can build its option types without loading Amaranth.
"""

from __future__ import annotations

__all__ = [
    "ARCHITECTURES",
    "DEFAULT_MAX_WAYPOINTS",
    "MAX_BAUD",
    "MAX_CAMPAIGN_RUNS",
    "MAX_CLOCK_HZ",
    "MAX_CYCLES_PER_SAMPLE",
    "MAX_FORMAT_WIDTH",
    "MAX_INPUT_BYTES",
    "MAX_PATHS",
    "MAX_PROVE_DEPTH",
    "MAX_PROVE_TIMEOUT_S",
    "MAX_RETRIES",
    "MAX_SAMPLE_PERIOD_S",
    "MAX_SENSOR_ERROR_SPAN",
    "MAX_TABLE_SEGMENTS",
    "MAX_TIMEOUT_S",
    "MAX_TIME_LIMIT_S",
    "MAX_WAYPOINTS",
    "MAX_WORDLENGTH_RUNS",
    "MAX_WORKERS",
    "MIN_BAUD",
    "MIN_CLOCK_HZ",
    "MIN_CORE_CLOCK_HZ",
]

#: The controller's clock: from a slow 1 kHz (a microcontroller-like test clock) to 1 GHz, beyond anything
#: the supported FPGA families reach.
MIN_CLOCK_HZ = 1e3
MAX_CLOCK_HZ = 1e9
#: Slowest core clock a board build's PLL is asked for (``--clock-hz``); every PLL here makes at least 10 MHz.
MIN_CORE_CLOCK_HZ = 1e6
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

# --- counts on the command line: each bounds the work (and memory) one option can ask for ----------------
#: Runs of one Monte Carlo campaign (``montecarlo --runs``). Its rows stream to disk, so memory does not bound
#: it; time does: ten million runs of the thesis' star mission are about a day on one core of the fixed model.
MAX_CAMPAIGN_RUNS = 10_000_000
#: Runs per mission of the word-length search's Monte Carlo criterion (``wordlength --runs``): every candidate
#: flies them as one numpy batch keeping every run's path (16 bytes per truck and sample, about 0.6 GB for ten
#: thousand runs of the thesis' 4000-sample missions), beside the float twins' paths.
MAX_WORDLENGTH_RUNS = 10_000
#: Local workers of a campaign or of the word-length sweep (processes or threads); the pool also refuses more
#: than the machine's cores where it starts processes.
MAX_WORKERS = 1024
#: Worst timing paths a build report lists (``build --paths``).
MAX_PATHS = 1000

# --- sensors -------------------------------------------------------------------------------------------------
#: Largest noise σ, bias or resolution of a sensor (``sensors:``), as a share of the full range (max − min) of
#: its input's format: a reading off by more than the whole format cannot fit it, and one of 1e308 leaves
#: float64 before it reaches the gateway.
MAX_SENSOR_ERROR_SPAN = 1.0

#: Most segments of a ``lookup`` table, whether given by ``segments`` (with a formula) or as ``points`` (one
#: more than the segments): the ROM's entries are checked, quantised and elaborated one by one.
MAX_TABLE_SEGMENTS = 4096

#: Most waypoints of a mission loaded at run time (``max_waypoints``): the depth of one iCE40 block RAM
#: (256 words of 16 bits, 4 kbit), the smallest block RAM of the supported boards; each coordinate column of
#: the planner's RAM then takes one block RAM per 16 bits of width and bank.
MAX_WAYPOINTS = 256
#: ``max_waypoints`` unless the design says otherwise.
DEFAULT_MAX_WAYPOINTS = 64

#: The values of ``architecture:`` (a design's, a block's, ``build --architecture``): the hardware form of
#: blocks that have several; ``shared`` (the design's only) joins the controller into one datapath on shared
#: units (``ops.share``). Here, beside the limits, because the CLI checks it without loading a design.
ARCHITECTURES = ("auto", "parallel", "serial", "shared")
