"""What a simulation writes: ``trace.csv``, ``summary.json`` and the plots (figures 14-17 of the thesis).

And what reads them back: :func:`load_run` checks a run folder once, so that ``compare`` works on clean,
typed data; a damaged file is reported at its line (``run/trace.csv:17: error: ...``).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..limits import MAX_FORMAT_WIDTH, MAX_INPUT_BYTES
from .loop import MissionRun

__all__ = ["Run", "RunError", "RunErrors", "design_fingerprint", "load_run", "write_run"]

#: The backends whose trace holds raw integers (``hil`` is the hardware on a board).
BIT_TRUE_BACKENDS = ("fixed", "amaranth", "verilator", "hil")
RAW_PREFIXES = ("in_", "out_", "state_", "io_")
#: The columns every trace has and ``compare`` needs; the rest depend on the design and the backend.
REQUIRED_COLUMNS = ("sample", "time", "x", "y", "waypoint")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def trace_csv(run: MissionRun) -> str:
    if not run.rows:
        return ""
    buf = io.StringIO()
    cols = list(run.rows[0])
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in run.rows:
        w.writerow([_fmt(r[c]) for c in cols])
    return buf.getvalue()


def design_fingerprint(design: Any) -> str:
    """A SHA-256 of the resolved design (what ``design.json`` holds), so that runs of two different designs
    with the same name are told apart; comments, the description and ``time_limit`` (when to give up, not
    what a sample computes) do not change it."""
    data = {k: v for k, v in design.to_json().items() if k not in ("ugvhdl", "time_limit")}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def run_summary(run: MissionRun) -> dict[str, Any]:
    """``summary.json``: the run's summary, with what ``compare`` needs to refuse runs of different designs."""
    s = run.summary()
    s["design_fingerprint"] = design_fingerprint(run.graph.design)
    s["sample_period_s"] = run.graph.design.sample_period
    return s


def write_run(run: MissionRun, out: Path, *, plots: bool = True) -> None:
    """Write a run into the folder ``out`` (which the caller makes atomic)."""
    from .plots import plot_run

    out.mkdir(parents=True, exist_ok=True)
    (out / "trace.csv").write_text(trace_csv(run))
    (out / "summary.json").write_text(json.dumps(run_summary(run), indent=2) + "\n")
    if plots:
        plot_run(run, out)


# --- reading a run back ----------------------------------------------------------------------------------


class RunError(Exception):
    """A damaged or unusable run folder, at the file and line where it shows."""

    def __init__(self, file: str, line: int | None, message: str) -> None:
        super().__init__(message)
        self.file, self.line, self.message = file, line, message

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{where}: error: {self.message}"


class RunErrors(Exception):
    """The mistakes found in one or more run folders (the first of each file: after it the file is not trusted)."""

    def __init__(self, errors: list[RunError]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors))


@dataclass(frozen=True)
class Run:
    """One run folder, checked: every value of the trace parsed, ints where the run wrote integers."""

    folder: Path
    backend: str
    mission: str
    design: str
    design_path: str | None
    #: ``None`` for a run written by an ugvhdl older than the fingerprint.
    design_fingerprint: str | None
    #: From ``summary.json``, or from the trace's ``time`` column for an older run (``None``: one sample).
    sample_period: float | None
    waypoints_total: int
    completed: bool
    overflow_events: dict[str, int]
    columns: tuple[str, ...]
    #: column name → one value per sample
    data: dict[str, list[int | float]]

    @property
    def samples(self) -> int:
        return len(self.data["sample"])

    @property
    def bit_true(self) -> bool:
        return self.backend in BIT_TRUE_BACKENDS

    @property
    def raw_columns(self) -> tuple[str, ...]:
        """The controller's inputs, outputs and state registers: raw integers in a bit-true run."""
        return tuple(c for c in self.columns if c.startswith(RAW_PREFIXES))


_INT = re.compile(r"-?[0-9]+")
_FLOAT = re.compile(r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")


#: A run's trace.csv of a day-long mission at 1 ms is about 30 GB; nothing larger is a run's file.
_MAX_RUN_FILE_BYTES = 1 << 36


def _text(path: Path, limit: int = _MAX_RUN_FILE_BYTES) -> str:
    """The file as UTF-8 text; a byte that is not UTF-8 is reported at its line."""
    from .._read import InputFileError, read_input_file

    try:  # a FIFO or a device in the place of a run's file is refused, not read (without end)
        data = read_input_file(path, f"run's {path.name}", limit=limit)
    except InputFileError as exc:
        raise RunError(str(path.parent), None, str(exc)) from None
    data = data.removeprefix(b"\xef\xbb\xbf")  # a BOM that an editor added
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise RunError(
            str(path), line, f"byte 0x{data[exc.start]:02x} at column {col} is not UTF-8 text; the file is damaged."
        ) from None


#: What identifies a run's design and clock in its summary (written together since they were added), and
#: the fields added after them: a summary with any of these was written by an ugvhdl that writes both.
_IDENTITY = ("design_fingerprint", "sample_period_s")
_LATER = ("cross_track_m", "waypoint_distance_m", "batch_diverged")


def _key_line(text: str, key: str) -> int:
    """The line of a top-level key in a ``summary.json`` (written with indent=2), or 1."""
    m = re.search(rf'^  "{re.escape(key)}"\s*:', text, re.MULTILINE) or re.search(rf'"{re.escape(key)}"\s*:', text)
    return text.count("\n", 0, m.start()) + 1 if m else 1


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _summary(path: Path) -> dict[str, Any]:
    """``summary.json``, with every field that ``compare`` reads checked (the others are not its business)."""
    from .._read import JSONTextError, parse_json

    text = _text(path, MAX_INPUT_BYTES)  # a few kB as ugvhdl writes it
    f = str(path)
    try:  # a key given twice (which would be read as its last value), deep nesting, absurd whole numbers
        s = parse_json(text)
    except JSONTextError as exc:
        raise RunError(f, exc.line, exc.message) from None
    if not isinstance(s, dict):
        raise RunError(f, 1, "the summary must be a JSON object, as ugvhdl simulate writes it.")

    def need(key: str, ok: Callable[[Any], bool], what: str, optional: bool = False) -> None:
        if key not in s:
            if optional:
                return
            raise RunError(f, 1, f'the summary has no "{key}"; it was not written by ugvhdl simulate or hil.')
        if not ok(s[key]):
            raise RunError(f, _key_line(text, key), f'"{key}" is {json.dumps(s[key])}; it must be {what}.')

    backends = ("float", *BIT_TRUE_BACKENDS)
    need("backend", lambda v: v in backends, "one of " + ", ".join(f'"{b}"' for b in backends))
    need("mission", lambda v: isinstance(v, str) and v != "", "the name of a mission")
    need("design", lambda v: isinstance(v, str) and v != "", "the name of a design")
    need(
        "design_path",
        lambda v: v is None or (isinstance(v, str) and v != "" and v.isprintable()),
        "the path of a design file or null",
        optional=True,
    )
    need("samples", lambda v: _is_int(v) and v >= 0, "a whole number of samples")
    need("waypoints_total", lambda v: _is_int(v) and v >= 1, "the number of waypoints of the mission")
    need("completed", lambda v: isinstance(v, bool), "true or false")
    need(
        "overflow_events",
        lambda v: isinstance(v, dict) and all(_is_int(n) and n >= 0 for n in v.values()),
        "an object of event counts",
        optional=True,
    )
    need(
        "design_fingerprint",
        lambda v: isinstance(v, str) and re.fullmatch("[0-9a-f]{64}", v) is not None,
        "a SHA-256 in hexadecimal",
        optional=True,
    )
    need(
        "sample_period_s",
        lambda v: isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0,
        "a positive number of seconds",
        optional=True,
    )
    # A run written before the design fingerprint has neither identity field nor any field added since; one
    # that has some of them but not both was edited or damaged, and would be compared by name alone.
    has = [k for k in (*_IDENTITY, *_LATER) if k in s]
    missing = [k for k in _IDENTITY if k not in s]
    if has and missing:
        raise RunError(
            f,
            1,
            f'the summary has no "{missing[0]}" but has "{has[0]}", which ugvhdl writes only beside it; '
            "the file is damaged.",
        )
    return s


def _trace(path: Path, summary: dict[str, Any]) -> tuple[dict[str, list[int | float]], float | None]:
    """The columns of ``trace.csv``, parsed and checked row by row against ``summary.json``, and the sample
    period (from the summary, or for an older run from the trace's first two times)."""
    f = str(path)
    bit_true = summary["backend"] in BIT_TRUE_BACKENDS
    samples, waypoints, mission = summary["samples"], summary["waypoints_total"], summary["mission"]
    period = summary.get("sample_period_s")
    text = _text(path)
    if text == "":
        raise RunError(f, 1, "the trace is empty: the run has no samples, so there is nothing to compare.")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        header = next(reader)
        for c in REQUIRED_COLUMNS:
            if c not in header:
                raise RunError(
                    f, 1, f"the header has no column '{c}'; every trace has the columns {', '.join(REQUIRED_COLUMNS)}."
                )
        seen: set[str] = set()
        for c in header:
            if c in seen:
                raise RunError(f, 1, f"the header names the column '{c}' twice.")
            seen.add(c)
        ints = {"sample", "waypoint"} | ({c for c in header if c.startswith(RAW_PREFIXES)} if bit_true else set())
        data: dict[str, list[int | float]] = {c: [] for c in header}
        cols = [(c, data[c], c in ints) for c in header]
        k = 0
        for row in reader:
            line = reader.line_num
            if len(row) != len(header):
                raise RunError(
                    f, line, f"the row has {len(row)} fields, the header {len(header)}; the file is damaged."
                )
            if k >= samples:
                raise RunError(f, line, f"the trace has more samples than the {samples} that summary.json records.")
            for (c, values, is_int), s in zip(cols, row, strict=True):
                values.append(_value(f, line, c, s, is_int))
            if data["sample"][-1] != k:
                raise RunError(
                    f, line, f"sample {data['sample'][-1]} where sample {k} was expected; samples count from 0 by 1."
                )
            w = data["waypoint"][-1]
            if not 0 <= w < waypoints:
                raise RunError(
                    f,
                    line,
                    f"waypoint {w} is not a waypoint of the mission '{mission}', which has {waypoints} "
                    f"(0 to {waypoints - 1}, as summary.json records).",
                )
            t = data["time"][-1]
            if period is None and k == 1:  # an older run: lenient, the trace's clock gives the period
                if not t > data["time"][0] == 0:
                    raise RunError(f, line, "the times of the first two samples are not 0 and a later time.")
                period = t
            if period is not None and abs(t - k * period) > 1e-6 * period * (k + 1):
                raise RunError(
                    f,
                    line,
                    f"sample {k} is at time {t:g} s, but the run samples every {period:g} s; the file is damaged.",
                )
            k += 1
    except csv.Error as exc:
        raise RunError(f, reader.line_num, f"the file is damaged: {exc}.") from None
    end = text.count("\n") + (0 if text.endswith("\n") else 1)
    if not text.endswith(("\n", "\r")):
        raise RunError(f, end, "the last line ends without a line break; the file is truncated.")
    if k == 0:
        raise RunError(f, end + 1, "the trace has no samples (only a header), so there is nothing to compare.")
    if k < samples:
        raise RunError(
            f, end + 1, f"the trace ends after {k} samples, but summary.json records {samples}; the file is truncated."
        )
    return data, period


#: A raw value is at most 64 bits wide: from -2**63 (signed) to 2**64 - 1 (unsigned).
_RAW_MIN, _RAW_END = -(2 ** (MAX_FORMAT_WIDTH - 1)), 2**MAX_FORMAT_WIDTH
_RAW_DIGITS = len(str(_RAW_END))


def _shown(text: str) -> str:
    """A field's text for a message: quoted, or described where it is too long to print."""
    return repr(text) if len(text) <= 40 else f"a text of {len(text)} characters"


def _value(file: str, line: int, column: str, text: str, is_int: bool) -> int | float:
    if is_int:
        if not _INT.fullmatch(text):
            raise RunError(file, line, f"column '{column}' holds {_shown(text)}, which is not a whole number.")
        # int() of more than 4300 digits is a ValueError; no raw value has more than 20
        if len(text.lstrip("-")) <= _RAW_DIGITS and _RAW_MIN <= (v := int(text)) < _RAW_END:
            return v
        what = repr(text) if len(text) <= 40 else f"a whole number of {len(text.lstrip('-'))} digits"
        raise RunError(
            file,
            line,
            f"column '{column}' holds {what}, wider than the {MAX_FORMAT_WIDTH} bits of any raw value; the file "
            "is damaged.",
        )
    if _FLOAT.fullmatch(text):
        v = float(text)
        if math.isfinite(v):
            return v
    elif text.lower().lstrip("+-") not in ("nan", "inf", "infinity"):
        raise RunError(file, line, f"column '{column}' holds {_shown(text)}, which is not a number.")
    raise RunError(file, line, f"column '{column}' holds {_shown(text)}; the values of a run must be finite numbers.")


def load_run(folder: Path | str) -> Run:
    """Read and check a run folder written by ``simulate`` or ``hil``; raise :class:`RunErrors`, located."""
    folder = Path(folder)
    summary_path, trace_path = folder / "summary.json", folder / "trace.csv"
    if not folder.is_dir():
        raise RunErrors([RunError(str(folder), None, "is not a folder.")])
    missing = [p.name for p in (summary_path, trace_path) if not os.path.lexists(p)]
    if missing:
        what = " and no file ".join(missing)
        raise RunErrors(
            [RunError(str(folder), None, f"the folder has no file {what}; it is not a run of ugvhdl simulate or hil.")]
        )
    try:
        s = _summary(summary_path)
    except RunError as exc:
        raise RunErrors([exc]) from None
    try:
        data, period = _trace(trace_path, s)
    except RunError as exc:
        raise RunErrors([exc]) from None
    return Run(
        folder=folder,
        backend=s["backend"],
        mission=s["mission"],
        design=s["design"],
        design_path=s.get("design_path"),
        design_fingerprint=s.get("design_fingerprint"),
        sample_period=period,
        waypoints_total=s["waypoints_total"],
        completed=s["completed"],
        overflow_events=dict(s.get("overflow_events") or {}),
        columns=tuple(data),
        data=data,
    )
