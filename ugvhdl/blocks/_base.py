"""What every block type provides: its parameters, its formats, and one datapath.

A block type is one class: its parameters (schema fields), its format rules and constants (``infer``) and its
arithmetic, written once as a :class:`~ugvhdl.ops.Datapath` of fixed-point operations (``build``). The three
faces every backend uses come from that one description, here and nowhere else:

* ``float_step`` — the float64 reference (the thesis' Simulink level), :class:`~ugvhdl.ops.FloatModel`;
* ``fixed_step`` — the bit-true model on raw integers, :class:`~ugvhdl.ops.FixedModel`;
* ``elaborate`` — the Amaranth hardware, scheduled for the clock by :func:`~ugvhdl.ops.schedule` (its
  outputs appear ``latency`` cycles after its inputs) and built by :func:`~ugvhdl.ops.emit`.

All work on one sample at a time for a batch of trucks (numpy arrays of shape ``(n,)``). State (integrators,
the waypoint index) is updated once per sample; in hardware, in the cycle where the block's ``valid`` strobe
(delayed to the cycle its next value is ready) is high. A block type registers itself by subclassing.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import defaultdict
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from amaranth.hdl import Module, Value

from ..errors import DesignError, DesignNote, DesignWarning, Location
from ..fixed import FixedValue, Format, FormatError, Overflow, Rounding, quantize_constant
from ..ops import Datapath, FixedModel, FloatModel, Schedule, Val, emit, lower, schedule
from ..spec._yaml import Node
from ..spec.design import BlockSpec, Design, MissionSpec
from ..spec.rates import Rate
from ..spec.schema import Choice, Context, Field, FormatRef, gain_unit

__all__ = [
    "BLOCK_TYPES",
    "HELD",
    "QUANTISATION_WARNING",
    "Block",
    "Events",
    "Signals",
    "auto_gain_format",
    "default_gain_width",
    "output_resize_params",
]

Signals = dict[str, Any]  # port name -> numpy array (float or raw integers)

#: The prefix of the state entry that holds an output of a block at a lower rate between its samples
#: (``held_out``): the block's output register, which the hardware does not load on the samples it skips.
HELD = "held_"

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


#: Every block type by its ``type:`` in the design; a subclass with a ``TYPE`` registers itself.
BLOCK_TYPES: dict[str, type[Block]] = {}


class Block(ABC):
    TYPE: ClassVar[str]
    INPUTS: ClassVar[tuple[str, ...]] = ()
    OUTPUTS: ClassVar[tuple[str, ...]] = ("out",)
    #: Inputs of ``INPUTS`` that a design may leave unconnected (an integrator's ``reset``): the block then
    #: sees no such input in ``infer`` and ``build``.
    OPTIONAL_INPUTS: ClassVar[tuple[str, ...]] = ()
    PARAMS: ClassVar[Mapping[str, Field]] = {}
    #: Inputs that must arrive in the format named by this parameter (a mismatch needs an explicit resize).
    INPUT_FORMAT_PARAM: ClassVar[str | None] = None
    #: What the controller top and the loop need to find: ``"planner"`` for the block whose state says which
    #: waypoint the truck is heading for (``index``, ``arrived``).
    ROLE: ClassVar[str | None] = None
    #: The state registers that keep their value when the controller re-enters AUTO (the autopilot top); every
    #: other state goes back to its init value (``Graph.reentrant``, ``ugvhdl.vehicle.model.reenter``).
    REENTER_KEEPS: ClassVar[tuple[str, ...]] = ()
    #: Integer parameters that are word lengths, searched downward by ``ugvhdl wordlength``.
    WORDLENGTH_PARAMS: ClassVar[tuple[str, ...]] = ()
    #: Format parameters the design may leave out, and the parameter whose format they then follow; the
    #: word-length search may write them out to give such a register its own format.
    IMPLICIT_FORMATS: ClassVar[Mapping[str, str]] = {}
    #: Format parameters of constant gains: by default they fill one hard multiplier input, and the word-length
    #: search leaves them as they are.
    GAIN_FORMATS: ClassVar[tuple[str, ...]] = ()
    #: How a signal of this block is quantised when the error budget measures it alone (``rounding`` param
    #: by default; constants and tables are rounded to nearest).
    BUDGET_ROUNDING: ClassVar[Rounding | None] = None
    #: The hardware forms the block type offers for one arithmetic (``architecture:``), smallest first; the
    #: graph picks one per block (``Block.architecture``). Empty: one form only.
    ARCHITECTURES: ClassVar[tuple[str, ...]] = ()
    #: The block's ports follow the design's text, not only its type (an ``expr`` block names them in its
    #: ``inputs:`` and ``outputs:``, a ``matvec`` has one per matrix column and row); :meth:`ports` tells them.
    VARIABLE_PORTS: ClassVar[bool] = False

    @classmethod
    def ports(cls, node: Node | None, params: Any) -> tuple[tuple[str, ...], tuple[str, ...]] | None:
        """The input and output ports of a block of this type written as ``node`` (None once loaded) with its
        checked ``params`` (INVALID if one was wrong): the type's ``INPUTS`` and ``OUTPUTS`` by default, None
        where a wrong parameter leaves them unknown."""
        return cls.INPUTS, cls.OUTPUTS

    @classmethod
    def check_spec(cls, node: Node, params: Any, ctx: Context, label: str) -> None:
        """Checks across the block's checked parameters (INVALID if any was wrong), at load time; record
        mistakes in ``ctx``."""
        return None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "TYPE" in cls.__dict__:
            if cls.TYPE in BLOCK_TYPES:
                raise TypeError(f"Two block classes have the type '{cls.TYPE}'.")
            BLOCK_TYPES[cls.TYPE] = cls

    def __init__(
        self,
        spec: BlockSpec,
        design: Design,
        mission: MissionSpec,
        gain_width: int | None = None,
        family: str | None = None,
        *,
        targets: tuple[str, ...] | None = None,
        clock_hz: float | None = None,
    ) -> None:
        self.spec = spec
        #: Bits of a gain whose format the design leaves open (the family's multiplier operand width).
        self.gain_width = default_gain_width() if gain_width is None else gain_width
        #: The family the block is built for (its gain width), if not the thesis' family.
        self.family = family
        #: The build targets whose clock the schedule meets at once (``ugvhdl.back.targets``); the default
        #: targets when the block is not built for a given set (simulation, HIL, reports).
        self.targets = targets
        #: The clock the schedule is made for: the design's ``clock_hz``, or the clock a board gives its core.
        self.clock_hz = design.clock_hz if clock_hz is None else float(clock_hz)
        self.name = spec.name
        self.p = spec.params
        #: The hardware form, once the graph has chosen it (see :attr:`architecture`).
        self.chosen_architecture: str | None = None
        #: Built for a controller that re-enters AUTO (``build_graph(reenter=True)``): the planner then holds
        #: where its segment starts as state, so that a re-entry can start it where the truck is.
        self.reenter = False
        self.design = design
        self.mission = mission
        self.in_formats: dict[str, Format] = {}
        self.out_formats: dict[str, Format] = {}
        #: Quantised constants for the report: name -> (wanted, quantised value, format).
        self.constants: dict[str, tuple[float, float, Format]] = {}
        #: Warnings and notes on the block's parameters, for the user (they do not stop the design).
        self.remarks: list[DesignWarning] = []
        self._raws: dict[str, int] = {}
        self._built: tuple[Any, ...] | None = None
        if self.VARIABLE_PORTS:  # this block's own ports
            ports = self.ports(None, spec.params)
            assert ports is not None, "a loaded block has valid parameters"
            self.INPUTS, self.OUTPUTS = ports  # type: ignore[misc]

    # --- the hardware form -----------------------------------------------------------------------------------

    def asked_architecture(self, override: str | None = None) -> str:
        """The architecture asked for: ``override`` (``build --architecture``), else the block's own, else the
        design's (``auto`` by default)."""
        return override or self.p.get("architecture") or self.design.architecture

    def choose_architecture(self, override: str | None = None, smallest: bool = True) -> str | None:
        """The hardware form for what is asked (None for a type with one form): ``auto`` is the type's
        smallest form (the first of its ``ARCHITECTURES``), or its fastest (the last) when ``smallest`` is
        false; the graph decides that from the cycles the controller would take. In a ``shared`` controller
        a block is its smallest form."""
        if not self.ARCHITECTURES:
            return None
        asked = self.asked_architecture(override)
        if asked == "shared":
            return self.ARCHITECTURES[0]
        if asked == "auto":
            return self.ARCHITECTURES[0 if smallest else -1]
        return asked if asked in self.ARCHITECTURES else self.ARCHITECTURES[-1]

    @property
    def architecture(self) -> str | None:
        """The hardware form the block is built in: the graph's choice, else what the block asks for."""
        return self.chosen_architecture if self.chosen_architecture is not None else self.choose_architecture()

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
        note with the per-sample value it became (as does a derivative gain given in seconds).
        """
        param = param or name
        try:
            raw, _err = quantize_constant(value, fmt, Rounding.ROUND)
        except FormatError as exc:
            raise self.error(f"its {name}: {exc}", param) from None
        q = raw * 2.0**-fmt.frac
        self.constants[name] = (value, q, fmt)
        self._raws[name] = raw
        written = self.spec.param_text.get(param)
        unit = gain_unit(written) if written is not None else None
        if written is not None and unit is not None:
            how = "times" if unit == "/s" else "divided by"
            self.remarks.append(
                DesignNote(
                    f"block '{self.name}' ({self.TYPE}): its {name} {written.strip()} is {value:.6g} per sample "
                    f"({how} the sample period of {self.sample_period:g} s), quantised to {q:.6g} in {fmt}.",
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

    def const(self, dp: Datapath, name: str) -> Val:
        """The constant ``name`` quantised by :meth:`constant`, as an op (its float value: the one asked for)."""
        value, _q, fmt = self.constants[name]
        return dp.const(self._raws[name], fmt, real=value, name=name)

    # --- formats ---------------------------------------------------------------------------------------------

    def required_input_formats(self) -> dict[str, Format]:
        if self.INPUT_FORMAT_PARAM is None:
            return {}
        return {port: self.p[self.INPUT_FORMAT_PARAM] for port in self.INPUTS if port not in self.OPTIONAL_INPUTS}

    @abstractmethod
    def infer(self, in_formats: Mapping[str, Format]) -> dict[str, Format]:
        """Record the input formats and return the output formats; raise :class:`DesignError` if they don't suit."""

    # --- the one description ---------------------------------------------------------------------------------

    @abstractmethod
    def build(self, dp: Datapath, ins: dict[str, Val]) -> None:
        """Build the block's arithmetic into ``dp`` from its inputs: ``dp.output``, ``dp.state``/``dp.update``,
        ``dp.count`` for overflow events. Called once, after :meth:`infer`."""

    def resize_out(self, dp: Datapath, v: Val, port: str = "out") -> Val:
        """Apply the block's own output resize (``format``/``rounding``/``overflow``), counting its overflows."""
        dst = self.out_formats[port]
        if dst == v.format:
            return v
        rnd, ovf = Rounding(self.p["rounding"]), Overflow(self.p["overflow"])
        dp.count(f"{self.name}.{port}", v.overflows(dst, rnd))
        return v.resize(dst, rnd, ovf).named(port)

    def _faces(self) -> tuple[Datapath, Schedule, FloatModel, FixedModel]:
        key = tuple(sorted(self.in_formats.items()))
        if self._built is None or self._built[0] != key:
            dp = Datapath(self.name)
            self.build(dp, {p: dp.input(p, f) for p, f in self.in_formats.items()})
            # The hardware's graph: products wider than the multipliers of every target split into partial
            # products (bit-exact), so that the schedule can put registers between them. All three faces run
            # it, so simulation, HIL and the Verilog agree on every bit and every cycle.
            dp = lower(dp, _mult_width(self))
            self._built = (key, dp, _schedule(self, dp), FloatModel(dp), FixedModel(dp))
        return self._built[1:]

    @property
    def datapath(self) -> Datapath:
        return self._faces()[0]

    @property
    def schedule(self) -> Schedule:
        return self._faces()[1]

    @property
    def state_formats(self) -> dict[str, Format]:
        """The block's state registers (those its datapath declares) and their formats; a block at a lower rate
        adds the output registers that hold its outputs between its samples (``held_out``)."""
        held = {f"{HELD}{p}": self.datapath.outputs[p].fmt for p in self.held_ports}
        return {s.name: s.fmt for s in self.datapath.states.values()} | held

    # --- several rates ---------------------------------------------------------------------------------------

    @property
    def rate(self) -> Rate:
        """On which samples the block computes (``rate: 1/k``; every sample by default)."""
        return self.spec.rate

    @property
    def sample_period(self) -> float:
        """Seconds between two samples the block computes on: the design's sample period, times k at rate 1/k
        (gains per second and transfer functions are discretised with it)."""
        return self.design.sample_period * self.rate.every

    @property
    def held_ports(self) -> tuple[str, ...]:
        """The outputs that a block at a lower rate holds between its samples: all but constants (wires)."""
        if not self.rate.multirate:
            return ()
        return tuple(p for p, o in self.datapath.outputs.items() if o.kind != "const")

    def computes(self, state: Signals) -> Any:
        """Whether the block computes in the sample that ``state`` is the state before (per truck, or for all):
        True for a block on every sample, else where its sample count n has n mod k = phase."""
        if not self.rate.multirate:
            return True
        return np.asarray(state.get("_sample", 0), dtype=np.int64) % self.rate.every == self.rate.phase

    def _rate_state(self, st: Signals, n: int, zero: Any) -> Signals:
        """The initial state of a block at a lower rate: the sample count and its output registers at reset
        (0: the hardware's output registers start at 0, so a block that has not computed yet reads 0)."""
        if self.rate.multirate:
            st["_sample"] = np.zeros(n, dtype=np.int64)
            for p in self.held_ports:
                st[f"{HELD}{p}"] = zero(n, self.datapath.outputs[p].fmt)
        return st

    def _rate_step(
        self, outs: Signals, new: Signals, state: Signals, events: Events | None, masks: Mapping[str, Any]
    ) -> tuple[Signals, Signals]:
        """The outputs and new state of one sample: those just computed on the block's own samples, the held
        outputs and the old state on the others (per truck: a bit-true check evaluates a run of samples as one
        batch). Overflow events count only where the block computed."""
        if not self.rate.multirate:
            if events is not None:
                for signal, mask in masks.items():
                    events.count(signal, mask)
            return outs, new
        active = self.computes(state)
        new["_sample"] = np.asarray(state.get("_sample", 0), dtype=np.int64) + 1
        if events is not None:
            for signal, mask in masks.items():
                events.count(signal, np.logical_and(mask, active))
        if active.all():
            pass
        elif not active.any():
            outs = {p: state[f"{HELD}{p}"] if p in self.held_ports else v for p, v in outs.items()}
            new.update({k: state[k] for k in self.datapath.states})
        else:
            outs = {p: np.where(active, v, state[f"{HELD}{p}"]) if p in self.held_ports else v for p, v in outs.items()}
            new.update({k: np.where(active, new[k], state[k]) for k in self.datapath.states})
        new.update({f"{HELD}{p}": outs[p] for p in self.held_ports})
        return outs, new

    @property
    def registered_outputs(self) -> dict[str, str]:
        """Outputs read straight from a state register (port -> state): they depend on no input of the same
        sample, so they are known at its start (a delay line's end, a forward integrator's sum). A connection
        from one is a source for the block order and the schedule, so a feedback loop may pass through it; the
        controller latches them from the state at ``start`` (:func:`~ugvhdl.ops.emit`'s ``begin``)."""
        return _registered(self.datapath)

    def registered_value(self, port: str, state: Signals) -> Any:
        """The value of the registered output ``port`` in the sample that ``state`` is the state before: the
        state register, but at a lower rate on the samples the block skips its held output (what it output
        last; the hardware latches the register only before the block's own samples)."""
        value = state[self.registered_outputs[port]]
        if not self.rate.multirate:
            return value
        return np.where(self.computes(state), value, state[f"{HELD}{port}"])

    def probe_registered_outputs(self) -> dict[str, str]:
        """:attr:`registered_outputs` from the block's datapath as built, without the schedule and the models
        (after :meth:`infer`): what the graph asks before the formats are known."""
        dp = Datapath(self.name)
        self.build(dp, {p: dp.input(p, f) for p, f in self.in_formats.items()})
        return _registered(dp)

    @property
    def latency(self) -> int:
        """Cycles from the block's (registered) inputs to its registered outputs."""
        return self.schedule.latency

    @property
    def update_delay(self) -> int:
        """Cycles from the block's start until its state registers hold the new state."""
        return self.schedule.update_delay

    # --- the three faces -----------------------------------------------------------------------------------

    def float_state(self, n: int) -> Signals:
        st: Signals = {"_n": n}
        for s in self.datapath.states.values():
            # a real quantity starts at its raw initial value's real value (a delay line's initial output)
            st[s.name] = np.full(n, s.init, dtype=np.int64) if s.discrete else np.full(n, s.init * s.fmt.resolution)
        return self._rate_state(st, n, lambda n, fmt: np.zeros(n))

    def float_step(self, ins: Signals, state: Signals) -> tuple[Signals, Signals]:
        """The reference behaviour of one sample: outputs and the new state, in float64."""
        n = _batch_size(ins, state)
        outs, new = self._faces()[2].run(ins, state, n)
        return self._rate_step(outs, {"_n": n, **new}, state, None, {})

    def fixed_state(self, n: int) -> Signals:
        st: Signals = {"_n": n}
        for s in self.datapath.states.values():
            st[s.name] = np.full(n, s.init, dtype=np.int64 if s.fmt.width <= 62 else object)
        return self._rate_state(st, n, lambda n, fmt: np.full(n, 0, dtype=np.int64 if fmt.width <= 62 else object))

    def fixed_step(self, ins: Signals, state: Signals, events: Events) -> tuple[Signals, Signals]:
        """The bit-true behaviour of one sample on raw integers; overflow events go to ``events``."""
        n = _batch_size(ins, state)
        outs, new, masks = self._faces()[3].run(ins, state, n)
        return self._rate_step(outs, {"_n": n, **new}, state, events, masks)

    def elaborate(
        self,
        m: Module,
        ins: Mapping[str, FixedValue],
        valid: Value,
        ready: Value | None = None,
        enable: Value | None = None,
        begin: Value | None = None,
        origin: int | None = None,
        clear: Value | None = None,
        rams: Mapping[str, Any] | None = None,
    ) -> tuple[dict[str, FixedValue], dict[str, Value]]:
        """Build the hardware; returns the outputs (``latency`` cycles after ``ins``) and the state registers.
        ``ready`` is driven high in the cycle the outputs are there; ``enable`` (a block at a lower rate) is high
        in the samples in which its state and output registers load. With ``begin`` (high in the cycle before a
        sample's first), the :attr:`registered_outputs` are loaded from their state then and hold for the sample.
        ``origin`` is the controller's sample cycle of the block's cycle 0 (for the held registers'
        ``ugvhdl_cycle``, see ``ops.emit``). ``clear`` puts the state but :attr:`REENTER_KEEPS` back to its init.
        ``rams``: the outside ports of the block's RAMs (``ops.emit.RamPort``, the planner's waypoints)."""
        keep = frozenset(self.REENTER_KEEPS)
        return emit(m, self.datapath, self.schedule, ins, valid, ready, enable, begin, origin, clear, keep, rams)


def _registered(dp: Datapath) -> dict[str, str]:
    """The outputs of ``dp`` that are a state register read (port -> state)."""
    return {p: o.attrs["state"] for p, o in dp.outputs.items() if o.kind == "state"}


def _batch_size(ins: Signals, state: Signals) -> int:
    """Trucks in the batch: the state says so (a block without inputs), else the inputs do."""
    if "_n" in state:
        return state["_n"]
    return len(np.asarray(next(iter(ins.values())))) if ins else 1


def _corners(block: Block) -> list[Any]:
    """The scheduler's timing corners of the block's targets at the block's clock: one per distinct family and
    speed grade, each in multicycle mode where its family's sign-off takes multicycle paths (the schedule uses
    that mode only where every corner does: one Verilog serves them all)."""
    from ..back.family import family
    from ..back.targets import DEFAULT_TARGETS, corners

    period = 1e9 / block.clock_hz
    return [
        family(fam).op_delays(speed).corner(period, family(fam).multicycle)
        for fam, speed in corners(block.targets or DEFAULT_TARGETS)
    ]


def _mult_width(block: Block) -> int:
    """The narrowest hard-multiplier operand of the block's targets' families."""
    from ..back.family import family
    from ..back.targets import DEFAULT_TARGETS, TARGETS

    return min(family(TARGETS[t].family).mult_width for t in (block.targets or DEFAULT_TARGETS))


def _schedule(block: Block, dp: Datapath) -> Schedule:
    """The schedule that meets the design's clock at every corner of the block's targets."""
    return schedule(dp, _corners(block))
