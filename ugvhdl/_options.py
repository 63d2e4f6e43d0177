"""The types of the command line's numeric options: a value outside its range is a usage error (exit code 2)
before any work starts, with the accepted range in the message and in ``--help``.

click's own ``FloatRange`` lets ``nan`` through (every comparison with NaN is false, so no bound refuses it)
and ``inf`` through an end without a bound; :class:`Real` refuses both. Every numeric option of every command
takes one of the types below, so a new option gets the same checks by choosing its type.
"""

from __future__ import annotations

import math
import re
import urllib.parse
from typing import Any

import click

from . import limits

__all__ = [
    "BAUD",
    "CAMPAIGN_RUNS",
    "CLOCK_HZ",
    "MARGIN",
    "MAX_FRAC",
    "MULT_WEIGHT",
    "OUT_DIR",
    "PATHS",
    "PORT",
    "PROVE_DEPTH",
    "PROVE_TIMEOUT",
    "RETRIES",
    "SCHEDULER",
    "SHARE",
    "TIMEOUT",
    "TIME_LIMIT",
    "TOLERANCE",
    "WORDLENGTH_RUNS",
    "WORKERS",
    "Real",
    "serial_port_problem",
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
#: Core clock of a board build (Hz); whether the board's PLL can make it is the PLL's business.
CLOCK_HZ = Real(limits.MIN_CORE_CLOCK_HZ, limits.MAX_CLOCK_HZ)
#: A share of runs (the word-length search's least success rate).
SHARE = Real(0, 1, min_open=True)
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
PATHS = click.IntRange(0, limits.MAX_PATHS)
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
_LOG_LEVELS = ("debug", "info", "warning", "error")
#: The options of pyserial's network URLs (``serial/urlhandler/protocol_socket.py``, ``serial/rfc2217.py``),
#: as a message lists them.
_NETWORK_URLS = {
    "socket": {"logging": "logging=LEVEL"},
    "rfc2217": {
        "logging": "logging=LEVEL",
        "ign_set_control": "ign_set_control",
        "poll_modem": "poll_modem",
        "timeout": "timeout=SECONDS",
    },
}


def _url_schemes() -> tuple[str, ...]:
    """The URL schemes of the installed pyserial (its ``serial.urlhandler.protocol_*`` modules)."""
    import pkgutil

    import serial.urlhandler

    names = (m.name for m in pkgutil.iter_modules(serial.urlhandler.__path__))
    return tuple(sorted(n.removeprefix("protocol_") for n in names if n.startswith("protocol_")))


def serial_port_problem(port: str) -> str | None:
    """Why pyserial cannot be asked to open ``port`` (a sentence), or None.

    A device is left to the open. pyserial's network URLs are checked here: on a malformed one it reports a
    Python error's text instead (``'debug|info|warning|error'``, ``'<=' not supported between ...``).
    """
    if port == "":
        return "the port name is empty; name a serial device (/dev/ttyUSB0) or a URL such as socket://HOST:PORT."
    if "://" not in port:
        return None
    scheme = port.split("://", 1)[0].lower()  # as serial_for_url takes it
    schemes = _url_schemes()
    if scheme not in schemes:
        known = ", ".join(f"{s}://" for s in schemes)
        return f"'{port}' is not a serial port: pyserial has no URL scheme '{scheme}://' (it has {known})."
    if scheme not in _NETWORK_URLS:
        return None
    try:
        parts = urllib.parse.urlsplit(port)
        host, number = parts.hostname, parts.port
    except ValueError:  # a port that is no number or beyond 65535, an unclosed "[" of an IPv6 address
        host = number = None
    if not host or number is None or not 1 <= number <= 65535:
        return f"'{port}' is not a network port such as {scheme}://HOST:PORT (a host, and a port from 1 to 65535)."
    options = _NETWORK_URLS[scheme]
    for option, values in urllib.parse.parse_qs(parts.query, keep_blank_values=True).items():
        value = values[0]  # as pyserial reads it
        if option not in options:
            takes = ", ".join(options.values())
            return f"'{port}' has the option '{option}', which {scheme}:// does not take (it takes {takes})."
        if option == "logging" and value not in _LOG_LEVELS:
            return f"'{port}' asks for logging={value}; the level is one of {', '.join(_LOG_LEVELS)}."
        if option == "timeout":
            try:
                seconds = float(value)
            except ValueError:
                seconds = math.nan
            if not (math.isfinite(seconds) and seconds > 0):
                return f"'{port}' asks for timeout={value}; the network timeout is a finite number of seconds above 0."
    return None


class SerialPort(click.ParamType):
    """A serial port (``--port``): a device, or a pyserial URL checked by :func:`serial_port_problem`."""

    name = "port"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        problem = serial_port_problem(str(value))
        if problem is not None:
            self.fail(problem, param, ctx)
        return str(value)


#: The serial port of a board (``hil --port``).
PORT = SerialPort()
#: Local worker processes of the word-length sweep (the pool also refuses more than the machine's cores).
WORKERS = click.IntRange(1, limits.MAX_WORKERS)
#: Runs of a Monte Carlo campaign, and per mission of the word-length search's campaign criterion.
CAMPAIGN_RUNS = click.IntRange(1, limits.MAX_CAMPAIGN_RUNS)
WORDLENGTH_RUNS = click.IntRange(1, limits.MAX_WORDLENGTH_RUNS)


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
