"""What every block type provides: its parameters, its formats, and its three faces.

A block is written once per type and gives

* ``float_step`` — the reference behaviour in float64 (the thesis' Simulink level);
* ``fixed_step`` — the bit-true behaviour on raw integers (:mod:`ugvhdl.fixed`'s model);
* ``elaborate`` — the Amaranth hardware, whose outputs appear ``latency`` cycles after its inputs.

All three work on one sample at a time for a batch of trucks (numpy arrays of shape ``(n,)``). State
(integrators, the waypoint index) is updated once per sample; in hardware, in the cycle where ``valid`` is high.
The hardware is a pipeline: every value at cycle *t* is computed from register values of earlier cycles, so
a block never needs its inputs held, and stateful blocks only act on ``valid``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import defaultdict
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from amaranth.hdl import Const, Module, Signal, Value, signed, unsigned

from ..errors import DesignError, DesignNote, DesignWarning, Location
from ..fixed import (
    Fixed,
    FixedValue,
    Format,
    FormatError,
    Overflow,
    Rounding,
    overflows,
    quantize_constant,
    resize,
)
from ..spec.design import BlockSpec, Design, MissionSpec
from ..spec.schema import Choice, Field, FormatRef, rate_text

__all__ = [
    "QUANTISATION_WARNING",
    "Block",
    "Events",
    "Signals",
    "auto_gain_format",
    "const_raw",
    "default_gain_width",
    "output_resize_params",
    "register",
]

Signals = dict[str, Any]  # port name -> numpy array (float or raw integers)

#: A constant whose quantised value is further than this (relative) from the value written gets a warning.
QUANTISATION_WARNING = 0.10


class Events:
    """Counts of overflow events (a resize that wrapped or saturated) per signal, summed over the batch."""

    def __init__(self) -> None:
        self.counts: defaultdict[str, int] = defaultdict(int)

    def count(self, signal: str, mask: Any) -> None:
        n = int(np.count_nonzero(mask))
        if n:
            self.counts[signal] += n


def output_resize_params(default_overflow: str = "wrap") -> dict[str, Field]:
    """The parameters of a block whose output may be resized: a format and how to get there."""
    return {
        "format": FormatRef(required=False, default=None),
        "rounding": Choice(*(r.value for r in Rounding), default="truncate"),
        "overflow": Choice(*(o.value for o in Overflow), default=default_overflow),
    }


def default_gain_width() -> int:
    """The width of a gain whose format the design leaves open: one operand of the hard multiplier of the
    thesis' family (Virtex-II Pro, MULT18X18: 18 bits); the family table in ``ugvhdl.back.family`` owns it."""
    from ..back.family import DEFAULT_FAMILY, family

    return family(DEFAULT_FAMILY).mult_width


def auto_gain_format(value: float, width: int) -> Format:
    """The signed ``width``-bit format with the most fractional bits that holds ``value``.

    ``width`` is the operand width of the target family's hard multiplier (``Block.gain_width``), so that a
    gain fills one multiplier input: 18 bits on Virtex-II Pro, Spartan-3 and ECP5, 16 on iCE40's SB_MAC16.
    """
    frac = width - 1
    while frac > 0:
        f = Format(True, width, frac)
        if f.min_real <= value <= f.max_real:
            return f
        frac -= 1
    return Format(True, width, 0)


class Block(ABC):
    TYPE: ClassVar[str]
    INPUTS: ClassVar[tuple[str, ...]] = ()
    OUTPUTS: ClassVar[tuple[str, ...]] = ("out",)
    STATE: ClassVar[tuple[str, ...]] = ()
    PARAMS: ClassVar[Mapping[str, Field]] = {}
    #: Inputs that must arrive in the format named by this parameter (a mismatch needs an explicit resize).
    INPUT_FORMAT_PARAM: ClassVar[str | None] = None
    #: Short words for the timing guidance: what the block's hardware is made of.

    def __init__(self, spec: BlockSpec, design: Design, mission: MissionSpec, gain_width: int | None = None) -> None:
        self.spec = spec
        #: Bits of a gain whose format the design leaves open (the family's multiplier operand width).
        self.gain_width = default_gain_width() if gain_width is None else gain_width
        self.name = spec.name
        self.p = spec.params
        self.design = design
        self.mission = mission
        self.in_formats: dict[str, Format] = {}
        self.out_formats: dict[str, Format] = {}
        self.state_formats: dict[str, Format] = {}
        #: Quantised constants for the report: name -> (wanted, quantised value, format).
        self.constants: dict[str, tuple[float, float, Format]] = {}
        #: Warnings and notes on the block's parameters, for the user (they do not stop the design).
        self.remarks: list[DesignWarning] = []

    # --- locations and errors -----------------------------------------------------------------------------

    def loc(self, param: str | None = None) -> Location:
        if param is not None and param in self.spec.param_locs:
            return self.spec.param_locs[param]
        return self.spec.loc

    def error(self, message: str, param: str | None = None) -> DesignError:
        return DesignError(f"block '{self.name}' ({self.TYPE}): {message}", self.loc(param))

    def warn(self, message: str, param: str | None = None) -> None:
        """Record a warning on the block, at ``param``'s line (the design still works)."""
        self.remarks.append(DesignWarning(f"block '{self.name}' ({self.TYPE}): {message}", self.loc(param)))

    def constant(
        self, name: str, value: float, fmt: Format, param: str | None = None, *, zero_means: str | None = None
    ) -> int:
        """Quantise a parameter into ``fmt`` (round to nearest), remembering the error for the report.

        A value that is lost in quantisation is reported at its line: when it becomes 0, an error if
        ``zero_means`` says why the block cannot work with 0 (a threshold, a limit), else a warning; when it
        moves by more than :data:`QUANTISATION_WARNING` of itself, a warning. A value given per second gets a
        note with the per-sample value it became.
        """
        param = param or name
        try:
            raw, _err = quantize_constant(value, fmt, Rounding.ROUND)
        except FormatError as exc:
            raise self.error(f"its {name}: {exc}", param) from None
        q = raw * 2.0**-fmt.frac
        self.constants[name] = (value, q, fmt)
        written = self.spec.param_text.get(param)
        if written is not None and rate_text(written):
            self.remarks.append(
                DesignNote(
                    f"block '{self.name}' ({self.TYPE}): its {name} {written.strip()} is {value:.6g} per sample "
                    f"(times the sample period of {self.design.sample_period:g} s), quantised to {q:.6g} in {fmt}.",
                    self.loc(param),
                )
            )
        if value == 0:
            return raw
        lost = f"its {name} {value:.6g} quantises to {q:.6g} in {fmt} (steps of {fmt.resolution:.6g})"
        if raw == 0 and zero_means is not None:
            raise self.error(f"{lost}, so {zero_means}.", param)
        if raw == 0:
            self.warn(f"{lost}: none of it is left.", param)
        elif abs(q - value) > QUANTISATION_WARNING * abs(value):
            self.warn(f"{lost}, {abs(q - value) / abs(value):.1%} off.", param)
        return raw

    # --- formats and timing --------------------------------------------------------------------------------

    def required_input_formats(self) -> dict[str, Format]:
        if self.INPUT_FORMAT_PARAM is None:
            return {}
        return {port: self.p[self.INPUT_FORMAT_PARAM] for port in self.INPUTS}

    @abstractmethod
    def infer(self, in_formats: Mapping[str, Format]) -> dict[str, Format]:
        """Record the input formats and return the output formats; raise :class:`DesignError` if they don't suit."""

    @property
    def latency(self) -> int:
        return 1

    @property
    def update_delay(self) -> int:
        """Cycles from the block's start until its state registers hold the new state."""
        return 1

    # --- the three faces -----------------------------------------------------------------------------------

    def float_state(self, n: int) -> Signals:
        return {}

    @abstractmethod
    def float_step(self, ins: Signals, state: Signals) -> tuple[Signals, Signals]:
        """The reference behaviour of one sample: outputs and the new state, in float64."""

    def fixed_state(self, n: int) -> Signals:
        return {}

    @abstractmethod
    def fixed_step(self, ins: Signals, state: Signals, events: Events) -> tuple[Signals, Signals]:
        """The bit-true behaviour of one sample on raw integers; overflow events go to ``events``."""

    @abstractmethod
    def elaborate(
        self, m: Module, ins: Mapping[str, FixedValue], valid: Value
    ) -> tuple[dict[str, FixedValue], dict[str, Value]]:
        """Build the hardware; returns the outputs (``latency`` cycles after ``ins``) and the state registers."""

    # --- helpers shared by the block types ------------------------------------------------------------------

    def resize_out(self, raw: Any, src: Format, events: Events, port: str = "out") -> Any:
        """Apply the block's own output resize (``format``/``rounding``/``overflow``), if it has one."""
        dst = self.out_formats[port]
        if dst == src:
            return raw
        rnd, ovf = Rounding(self.p["rounding"]), Overflow(self.p["overflow"])
        events.count(f"{self.name}.{port}", overflows(raw, src, dst, rnd))
        return resize(raw, src, dst, rnd, ovf)

    def hw_resize_out(self, v: FixedValue, port: str = "out") -> FixedValue:
        dst = self.out_formats[port]
        if dst == v.format:
            return v
        return v.resize(dst, Rounding(self.p["rounding"]), Overflow(self.p["overflow"]))


def register(m: Module, v: FixedValue, name: str, init: int = 0) -> FixedValue:
    """A pipeline register of a fixed-point value."""
    s = Signal(Fixed(v.format), name=name, init=init)
    m.d.sync += s.eq(v)
    return s


def const_raw(fmt: Format, raw: int) -> FixedValue:
    """A constant given by its raw integer (exact at any width, unlike a float)."""
    return FixedValue(fmt, Const(raw, signed(fmt.width) if fmt.signed else unsigned(fmt.width)))
