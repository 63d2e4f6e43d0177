"""The types of the command line's numeric options: a value outside its range is a usage error (exit code 2)
before any work starts, with the accepted range in the message and in ``--help``.

click's own ``FloatRange`` lets ``nan`` through (every comparison with NaN is false, so no bound refuses it)
and ``inf`` through an end without a bound; :class:`Real` refuses both. Every numeric option of every command
takes one of the types below, so a new option gets the same checks by choosing its type.
"""

from __future__ import annotations

import math
import re
from typing import Any

import click

from . import limits

__all__ = [
    "BAUD",
    "MARGIN",
    "MAX_FRAC",
    "MULT_WEIGHT",
    "OUT_DIR",
    "PATHS",
    "PROVE_DEPTH",
    "PROVE_TIMEOUT",
    "RETRIES",
    "SCHEDULER",
    "TIMEOUT",
    "TIME_LIMIT",
    "TOLERANCE",
    "WORKERS",
    "Real",
]


class Real(click.FloatRange):
    """A finite real number in a range (``min_open``/``max_open`` exclude an end, as in ``click.FloatRange``)."""

    name = "number"

    def __init__(self, min: float | None = None, max: float | None = None, **kw: Any) -> None:
        def whole(v: float | None) -> float | None:  # so that --help and messages say 300, not 300.0
            return int(v) if isinstance(v, float) and v.is_integer() else v

        super().__init__(whole(min), whole(max), **kw)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value} is not a finite number in the range {self._describe_range()}.", param, ctx)
        return super().convert(number, param, ctx)


#: Baud rate of the serial link (one source: :mod:`ugvhdl.limits`, also checked by the UART divisor).
BAUD = Real(limits.MIN_BAUD, limits.MAX_BAUD)
#: Simulated time of a mission (s), as the design's own ``time_limit``.
TIME_LIMIT = Real(0, limits.MAX_TIME_LIMIT_S, min_open=True)
#: Wait for one HIL response (s).
TIMEOUT = Real(0, limits.MAX_TIMEOUT_S, min_open=True)
#: Resends of one HIL frame.
RETRIES = click.IntRange(0, limits.MAX_RETRIES)
#: Steps of a formal check, and the time one property may take (s).
PROVE_DEPTH = click.IntRange(1, limits.MAX_PROVE_DEPTH)
PROVE_TIMEOUT = Real(0, limits.MAX_PROVE_TIMEOUT_S, min_open=True)
#: Worst timing paths in a build report.
PATHS = click.IntRange(0, 1000)
#: Largest distance (m) of a word-length candidate's path from the float path.
TOLERANCE = Real(0, 1000, min_open=True)
#: Integer-bit headroom of the word-length search: the format holds this many times the float range.
MARGIN = Real(1, 1000)
#: LUTs one multiplier is worth in the word-length cost.
MULT_WEIGHT = Real(0, 1e6)
#: Fractional bits of the word-length search's high-precision start: a format has at most 64 bits.
MAX_FRAC = click.IntRange(0, limits.MAX_FORMAT_WIDTH)


class Address(click.ParamType):
    """A network address ``[SCHEME://]HOST:PORT`` (a Dask scheduler): checked before a client tries it, which
    would wait for a minute on a malformed one."""

    name = "address"
    _ADDRESS = re.compile(r"((tcp|tls|ws|wss|ucx)://)?([A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+\]):([0-9]{1,5})", re.ASCII)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        m = self._ADDRESS.fullmatch(str(value))
        if m is None or not 1 <= int(m.group(4)) <= 65535:
            self.fail(f"'{value}' is not an address such as tcp://HOST:8786 (a port from 1 to 65535).", param, ctx)
        return str(value)


#: Address of a Dask scheduler.
SCHEDULER = Address()
#: Local worker processes of the word-length sweep (the pool also refuses more than the machine's cores).
WORKERS = click.IntRange(1, 1024)


class OutFolder(click.Path):
    """An output folder (``--out``): an empty name is refused, not taken for the default folder (an empty
    shell variable, ``-o "$OUT"``, would otherwise write somewhere the user did not name)."""

    def __init__(self) -> None:
        super().__init__(file_okay=False)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, str | bytes) and not value:
            self.fail("the folder name is empty; name a folder.", param, ctx)
        return super().convert(value, param, ctx)


#: The output folder of every command that writes one.
OUT_DIR = OutFolder()
