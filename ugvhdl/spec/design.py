"""The design file format: its schema, and the typed :class:`Design` that the rest of ugvhdl works on.

The reference for users is docs/design-format.md. Block parameters are not listed here: each block type in
:mod:`ugvhdl.blocks` declares its own, and this module checks a block against the declaration of its type.

Checking goes on past every mistake, and one mistake is reported once: a block whose parameters are wrong
still defines its outputs, and a format whose definition is wrong still counts as defined, so that what
refers to them is not reported again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from ..errors import DesignError, DesignErrors, Location
from ..fixed import Format, Overflow, Rounding
from ..limits import (
    ARCHITECTURES,
    DEFAULT_MAX_WAYPOINTS,
    MAX_CLOCK_HZ,
    MAX_CYCLES_PER_SAMPLE,
    MAX_SAMPLE_PERIOD_S,
    MAX_TIME_LIMIT_S,
    MAX_WAYPOINTS,
    MIN_CLOCK_HZ,
)
from ..plant.model import PLANT_MODELS, Plant, RCTruckPlant
from ._yaml import Node, parse_yaml, read_design_text
from .rates import EVERY_SAMPLE, TRANSITIONS, Rate, check_rate
from .schema import (
    INVALID,
    NAME_PATTERN,
    NAME_RULE,
    Choice,
    Context,
    Field,
    FormatRef,
    Integer,
    ListOf,
    Number,
    Record,
    SignalRef,
    Text,
    check_format_text,
    child,
    closest,
    describe,
    did_you_mean,
    one_of,
)
from .sensing import VALID_SUFFIX, input_names
from .subsystem import UNRESOLVED, QualifiedName, expand_subsystems

__all__ = [
    "CORE_PORTS",
    "INPUT_PORTS",
    "OUTPUT_PORTS",
    "SCHEMA_VERSION",
    "AssertSpec",
    "BlockSpec",
    "Connection",
    "Design",
    "MissionSpec",
    "PlantSpec",
    "PortSpec",
    "Resize",
    "load_design",
    "parse_design",
    "parse_design_text",
]

SCHEMA_VERSION = 1
ROUNDINGS = [r.value for r in Rounding]
OVERFLOWS = [o.value for o in Overflow]
#: The signals the rc_truck plant senses (a design's inputs name some of them) and those that drive it (a design's
#: outputs name all of them). Each plant model declares its own (:mod:`ugvhdl.plant.model`); these are the default's.
INPUT_PORTS = RCTruckPlant.sensed_names()
OUTPUT_PORTS = RCTruckPlant.driven_names()
#: The controller core's own ports beside the gateways (``rtl.controller.controller_signature``): no input or
#: output may take these names, since every port is a member of one Amaranth signature and an attribute.
CORE_PORTS = ("start", "done", "waypoint", "arrived")


@dataclass(frozen=True)
class Resize:
    """An explicit change of format: the design's permission to lose information."""

    format: Format
    rounding: Rounding
    overflow: Overflow


@dataclass(frozen=True)
class Connection:
    source: str  # "input", "block.port" (resolved: never a bare block name)
    loc: Location
    resize: Resize | None = None
    #: An explicit rate transition (``hold`` or ``sample``, see :mod:`ugvhdl.spec.rates`), or None.
    transition: str | None = None


@dataclass
class BlockSpec:
    name: str
    type: str
    inputs: dict[str, Connection]
    params: dict[str, Any]
    loc: Location
    param_locs: dict[str, Location] = field(default_factory=dict)
    #: Each scalar parameter as written in the file (a format's name, say, where ``params`` has the Format).
    param_text: dict[str, str] = field(default_factory=dict)
    #: On which samples the block computes (``rate: 1/k``, ``phase``; :mod:`ugvhdl.spec.rates`).
    rate: Rate = EVERY_SAMPLE


@dataclass
class PortSpec:
    """A gateway: an input from the plant, or an output to it (then ``source`` says what drives it).

    Inputs are quantised into ``format`` with ``rounding`` and ``overflow``; an output must already be in
    its ``format`` (its rounding and overflow are unused).
    """

    name: str
    format: Format
    rounding: Rounding
    overflow: Overflow
    loc: Location
    source: Connection | None = None
    #: The format as written (a name from ``formats:`` or a text such as ``s12.4``).
    format_text: str = ""


@dataclass
class MissionSpec:
    name: str
    x: list[float]
    y: list[float]
    loc: Location
    #: Where each waypoint coordinate is written (empty for missions made in code).
    x_locs: list[Location] = field(default_factory=list)
    y_locs: list[Location] = field(default_factory=list)

    @property
    def waypoints(self) -> list[tuple[float, float]]:
        return list(zip(self.x, self.y, strict=True))

    def waypoint_loc(self, index: int, axis: str) -> Location:
        """Where coordinate ``axis`` ('x' or 'y') of waypoint ``index`` is written, else the mission's place."""
        locs = self.x_locs if axis == "x" else self.y_locs
        return locs[index] if 0 <= index < len(locs) else self.loc


@dataclass
class PlantSpec:
    model: str
    params: dict[str, float]
    initial: dict[str, float]
    loc: Location


@dataclass
class AssertSpec:
    """A named claim of the design file (``assert:``): an expression of the expr grammar over ``signals`` (its
    name -> a signal of the design, as written) and ``params``; checked by ``ir.assertions`` once the graph
    gives the signals' formats."""

    name: str
    expr: Any  # blocks.expr.Program: the expression as the assignment of its value to ``holds``
    signals: dict[str, Connection]
    params: dict[str, Any]  # name -> blocks.expr.ExprParam
    loc: Location


@dataclass
class Design:
    path: str
    name: str
    description: str
    clock_hz: float
    sample_period: float
    time_limit: float
    plant: PlantSpec
    missions: dict[str, MissionSpec]
    formats: dict[str, Format]
    inputs: dict[str, PortSpec]
    outputs: dict[str, PortSpec]
    blocks: list[BlockSpec]
    root: Node = field(repr=False)
    digest: str = ""
    #: ``sensors:`` (input name -> SensorSpec) and ``uncertainty:`` (name -> Distribution); see spec/sensing.py.
    sensors: dict[str, Any] = field(default_factory=dict)
    uncertainty: dict[str, Any] = field(default_factory=dict)
    #: ``architecture:``, the hardware form of blocks that have several (``ARCHITECTURES``): ``parallel``,
    #: ``serial`` or ``auto`` (the smallest whose cycles fit the budget; see ``ugvhdl.ir.graph``).
    architecture: str = "auto"
    #: The subsystem files the design uses (``use: lib/pid.yaml``), as messages name them: read like the design.
    files: tuple[str, ...] = ()
    #: ``vehicle:``, the truck's actuators, receiver and encoder (``ugvhdl.vehicle.Vehicle``), or None.
    vehicle: Any = None
    #: ``assert:``, the design's named claims, in file order.
    asserts: dict[str, AssertSpec] = field(default_factory=dict)
    #: ``max_waypoints``: the depth of the planner's waypoint RAM (a design with ``vehicle:``, whose missions
    #: are loaded at run time), and where it is written (the design's place when it is not).
    max_waypoints: int = 64
    max_waypoints_loc: Location | None = None

    @property
    def runtime_missions(self) -> bool:
        """True if the planner reads a RAM that the link loads (the autopilot's designs, with ``vehicle:``)."""
        return self.vehicle is not None

    @property
    def cycles_per_sample(self) -> int:
        return round(self.clock_hz * self.sample_period)

    def block(self, name: str) -> BlockSpec:
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(name)

    def format_name(self, fmt: Format, written: str | None = None) -> str:
        """The design's own name for a format, or its text form.

        Several names may stand for one format (``angle`` and ``control`` are both s32.16 in rc_truck);
        ``written``, the name the user wrote at the place a message is about, is preferred when it fits.
        """
        if written is not None and self.formats.get(written) == fmt:
            return written
        for name, f in self.formats.items():
            if f == fmt:
                return name
        return str(fmt)

    def to_json(self) -> dict[str, Any]:
        """The resolved design: every default filled in, every format explicit (for build outputs)."""

        def conn(c: Connection | None) -> Any:
            if c is None:
                return None
            out: dict[str, Any] = {"from": c.source}
            if c.transition is not None:
                out["transition"] = c.transition
            if c.resize is not None:
                out["resize"] = {
                    "format": str(c.resize.format),
                    "rounding": c.resize.rounding.value,
                    "overflow": c.resize.overflow.value,
                }
            return out

        def port(p: PortSpec) -> dict[str, Any]:
            if p.source is not None:
                return {"from": conn(p.source), "format": str(p.format)}
            return {"format": str(p.format), "rounding": p.rounding.value, "overflow": p.overflow.value}

        def value(v: Any) -> Any:
            if hasattr(v, "to_json"):  # the parts of an expr block
                return v.to_json()
            if isinstance(v, dict):
                return {k: value(x) for k, x in v.items()}
            if isinstance(v, Format):
                return str(v)
            if isinstance(v, Rounding | Overflow):
                return v.value
            return v

        extra: dict[str, Any] = {}
        if self.sensors:
            extra["sensors"] = {k: v.to_json() for k, v in self.sensors.items()}
        if self.uncertainty:
            extra["uncertainty"] = {k: v.text for k, v in self.uncertainty.items()}
        if self.vehicle is not None:
            extra["vehicle"] = self.vehicle.to_json()
            extra["max_waypoints"] = self.max_waypoints
        return {
            "ugvhdl": SCHEMA_VERSION,
            "name": self.name,
            "clock_hz": self.clock_hz,
            "sample_period": self.sample_period,
            "time_limit": self.time_limit,
            "architecture": self.architecture,
            "plant": {"model": self.plant.model, "params": self.plant.params, "initial": self.plant.initial},
            "missions": {m.name: {"x": m.x, "y": m.y} for m in self.missions.values()},
            "formats": {k: str(v) for k, v in self.formats.items()},
            "inputs": {k: port(p) for k, p in self.inputs.items()},
            "outputs": {k: port(p) for k, p in self.outputs.items()},
            "blocks": [
                {
                    "name": b.name,
                    "type": b.type,
                    "inputs": {k: conn(c) for k, c in b.inputs.items()},
                    **({"rate": b.rate.to_json()} if b.rate.multirate else {}),
                    **{k: value(v) for k, v in b.params.items()},
                }
                for b in self.blocks
            ],
            **extra,
        }


# --- the schema -------------------------------------------------------------------------------------------


class _Pass(Field):
    """A key whose value is checked by hand elsewhere."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        return node


_PORT_FIELDS: dict[str, Field] = {
    "format": FormatRef(),
    "rounding": Choice(*ROUNDINGS, default="round"),
    "overflow": Choice(*OVERFLOWS, default="saturate"),
}
_NO_OUTPUT_RESIZE = (
    "an output takes no '{key}': it must already be in its format; resize in the block that drives it "
    "(with the block's 'format', 'rounding' and 'overflow')."
)
_INPUT = Record(_PORT_FIELDS, expected="a mapping with its 'format' (and 'rounding', 'overflow')")
_TRANSITION = Choice(*TRANSITIONS, default=None)
_OUTPUT = Record(
    {"from": SignalRef(), "format": FormatRef(), "transition": _TRANSITION},
    expected="a mapping with 'from' and 'format'",
    refuse={k: _NO_OUTPUT_RESIZE.format(key=k) for k in ("rounding", "overflow")},
)
_RESIZE_CONN = Record(
    {
        "from": SignalRef(),
        "format": FormatRef(),
        "rounding": Choice(*ROUNDINGS, default="truncate"),
        "overflow": Choice(*OVERFLOWS, default="wrap"),
        "transition": _TRANSITION,
    }
)
#: A connection that only says how it crosses rates: ``{from: slow, transition: hold}``.
_TRANSITION_CONN = Record({"from": SignalRef(), "transition": Choice(*TRANSITIONS)})


def _plant_class(plant_node: Node | None) -> type[Plant]:
    """The plant model the design names, for checking its inputs and outputs (the default one when its name is
    missing or wrong: that mistake is reported at the name)."""
    if plant_node is not None and isinstance(plant_node.value, dict):
        m = plant_node.value.get("model")
        if m is not None and isinstance(m.value, str) and m.value in PLANT_MODELS:
            return PLANT_MODELS[m.value]
    return RCTruckPlant


def _plant_fields(model: str) -> dict[str, Field]:
    return PLANT_MODELS[model].param_fields()


def _check_plant_integrable(
    plant: PlantSpec | None, node: Node | None, period: Any, period_node: Any, ctx: Context
) -> None:
    """The plant model must integrate the parameters at the sample period: each value in range does not make
    the combination so (a motor resonance far beyond float64's resolution of a sample, say)."""
    if plant is None or node is None or not isinstance(period, float) or not isinstance(period_node, Node):
        return
    if any(e.loc == period_node.loc for e in ctx.errors):
        return  # a sample period already reported (not a whole number of cycles) is no basis for more
    msg = PLANT_MODELS[plant.model].integration_problem(plant.params, period)
    if msg is not None:
        ctx.error(msg[0].lower() + msg[1:], node.key_locs.get("params", node.loc))


_MISSION = Record(
    {"x": ListOf(Number()), "y": ListOf(Number())}, expected="a mapping with the waypoint lists 'x' and 'y'"
)


def _check_version(root: Node, ctx: Context) -> bool:
    """False if the file is for another schema version (then nothing else in it is checked)."""
    v = root.value.get("ugvhdl")
    if v is None:
        ctx.error(f"the design has no schema version; begin it with 'ugvhdl: {SCHEMA_VERSION}'.", root.loc)
        return True
    if isinstance(v.value, bool) or not isinstance(v.value, int):
        ctx.error(f"'ugvhdl' must be the schema version {SCHEMA_VERSION}, not {describe(v)}.", v.loc)
        return True
    if v.value != SCHEMA_VERSION:
        ctx.error(
            f"the design is written for schema version {v.value}, but this ugvhdl reads version {SCHEMA_VERSION}.",
            v.loc,
        )
        return False
    return True


#: The longest design or mission name: both become file and folder names (build/sim/DESIGN-MISSION-BACKEND and
#: the temporary folder beside it must stay within a file name's 255 bytes); the name rule keeps them ASCII.
NAME_MAX_CHARS = 64


def _check_name_length(name: str, loc: Location, what: str, becomes: str, ctx: Context) -> bool:
    if len(name) <= NAME_MAX_CHARS:
        return True
    ctx.error(
        f"{what} has {len(name)} characters, but it becomes part of file names ({becomes}), so it may have at "
        f"most {NAME_MAX_CHARS}.",
        loc,
    )
    return False


def _check_asserts(node: Node, ctx: Context) -> dict[str, AssertSpec]:
    """``assert:``: name -> {expr, signals, params}. The expression is read by the expr block's reader (its
    names and formats are checked with the graph, ``ugvhdl.ir.assertions``)."""
    from ..blocks.expr import _Code, _entries, _Params

    if not isinstance(node.value, dict):
        ctx.error(
            f"'assert' must be a mapping of assertion names to {{expr, signals, params}}, not {describe(node)}.",
            node.loc,
        )
        return {}
    fields: dict[str, Field] = {"expr": _Code(result="holds"), "signals": _Pass(), "params": _Params(default={})}
    record = Record(fields, expected="a mapping with its 'expr', 'signals' and 'params'")
    out: dict[str, AssertSpec] = {}
    for name, sub in node.value.items():
        if not _check_name(name, node.key_locs[name], "assertion", ctx):
            continue
        what = f"assertion '{name}'"
        checked = record.check(sub, ctx, what)
        if checked is INVALID:
            continue
        signals: dict[str, Connection] = {}
        snode = checked["signals"]
        entries = _entries(
            snode, ctx, f"the signals of {what}", "a mapping of names to signals (such as {s: steering})"
        )
        if entries is None:
            continue
        bad = False
        for local, ref in entries.items():
            src = SignalRef().check(ref, ctx, f"signal '{local}' of {what}")
            if src is INVALID:
                bad = True
            elif local in checked["params"]:
                bad = True
                ctx.error(f"'{local}' is both a signal and a parameter of {what}; give them two names.", ref.loc)
            else:
                signals[local] = Connection(src, ref.loc)
        if not bad:
            out[name] = AssertSpec(name, checked["expr"], signals, checked["params"], node.key_locs[name])
    return out


def _check_name(name: str, loc: Location, noun: str, ctx: Context) -> bool:
    if NAME_PATTERN.fullmatch(name):
        return True
    ctx.error(f"the {noun} name '{name}' is not a name; use {NAME_RULE}.", loc)
    return False


def _check_formats(node: Node, ctx: Context, what: str) -> dict[str, Any]:
    """The named formats; a rejected definition maps to INVALID (so that uses of it stay quiet)."""
    if not isinstance(node.value, dict):
        ctx.error(
            f"{what} must be a mapping of format names to formats such as 's12.4', not {describe(node)}.", node.loc
        )
        return {}
    out: dict[str, Any] = {}
    for name, fnode in node.value.items():
        if not _check_name(name, node.key_locs[name], "format", ctx):
            out[name] = INVALID
            continue
        if not isinstance(fnode.value, str):
            out[name] = ctx.error(
                f"format '{name}' must be a fixed-point format such as 's12.4', not {describe(fnode)}.", fnode.loc
            )
            continue
        out[name] = check_format_text(fnode.value, ctx, f"format '{name}'", fnode.loc)
    return out


def _check_plant(node: Node, ctx: Context, what: str) -> PlantSpec | None:
    if not isinstance(node.value, dict):
        ctx.error(f"{what} must be a mapping with 'model', 'params' and 'initial', not {describe(node)}.", node.loc)
        return None
    model_field = Choice(*PLANT_MODELS)  # at call time: a model registered later counts
    model = model_field.check(node.value["model"], ctx, child(what, "model")) if "model" in node.value else None
    fields: dict[str, Field] = {"model": _Pass(), "params": _Pass(), "initial": _Pass(default=None)}
    entries, _ = Record(fields).check_entries(node, ctx, what, fields)
    if model is None or model is INVALID:
        return None  # missing (reported) or unknown: its parameters cannot be checked
    params_node = entries.get("params")
    params = (
        Record(_plant_fields(model), key_noun="parameter").check(params_node, ctx, child(what, "params"))
        if isinstance(params_node, Node)
        else INVALID
    )
    initial_node = entries.get("initial") or Node({}, node.loc)
    initial = Record(PLANT_MODELS[model].initial_fields()).check(initial_node, ctx, child(what, "initial"))
    if params is INVALID or initial is INVALID:
        return None
    return PlantSpec(model, params, initial, node.where)


def _check_missions(node: Node, ctx: Context, what: str) -> dict[str, MissionSpec]:
    if not isinstance(node.value, dict):
        ctx.error(
            f"{what} must be a mapping of mission names to their waypoint lists 'x' and 'y', not {describe(node)}.",
            node.loc,
        )
        return {}
    if not node.value:
        ctx.error(f"{what} is empty; give at least one mission, a name with its waypoint lists 'x' and 'y'.", node.loc)
        return {}
    out: dict[str, MissionSpec] = {}
    for name, mnode in node.value.items():
        if not _check_name(name, node.key_locs[name], "mission", ctx):
            continue
        short = name if len(name) <= 24 else name[:24] + "..."
        if not _check_name_length(
            name, node.key_locs[name], f"the mission name '{short}'", "build/sim/DESIGN-MISSION-BACKEND", ctx
        ):
            continue
        mission = _check_mission(name, mnode, ctx, f"mission '{name}'")
        if mission is not None:
            out[name] = mission
    return out


def _check_mission(name: str, mnode: Node, ctx: Context, label: str) -> MissionSpec | None:
    """One mission's waypoint lists ``{x: [...], y: [...]}`` (metres), or None after its errors."""
    m = _MISSION.check(mnode, ctx, label)
    if m is INVALID:
        return None
    xs, ys = mnode.value["x"], mnode.value["y"]
    if not m["x"] and not m["y"]:
        ctx.error(f"{label} has no waypoints; give its lists 'x' and 'y' one value per waypoint.", xs.loc)
    elif len(m["x"]) != len(m["y"]):
        ctx.error(
            f"{label} has {len(m['x'])} x values but {len(m['y'])} y values; every waypoint needs both.",
            mnode.where,
        )
    else:
        return MissionSpec(name, m["x"], m["y"], mnode.where, [n.loc for n in xs.value], [n.loc for n in ys.value])
    return None


def load_mission_file(path: Path | str) -> MissionSpec:
    """A mission file, YAML ``{x: [...], y: [...]}`` in metres (a design's ``missions:`` entry), named after
    the file; :class:`DesignErrors` with every mistake, located in the file."""
    root = parse_yaml(read_design_text(path), str(path), what="mission file")
    ctx = Context()
    mission = _check_mission(Path(path).stem, root, ctx, f"the mission file '{path}'")
    if ctx.errors or mission is None:
        raise DesignErrors(ctx.errors)
    return mission


def _check_ports(node: Node, ctx: Context, what: str, plant: type[Plant], record: Record) -> dict[str, PortSpec]:
    """The inputs (``what`` is 'inputs': any of the signals the plant senses) or the outputs (every signal that
    drives the plant)."""
    section = what.strip("'")
    noun = section[:-1]  # 'input' or 'output'
    sensed = section == "inputs"
    names = input_names(plant.sensed_names()) if sensed else plant.driven_names()
    shown = plant.sensed_names() if sensed else names
    plant_says = (
        f"the plant '{plant.MODEL}' senses {one_of(shown, word='and')}"
        if sensed
        else f"the plant '{plant.MODEL}' is driven by {one_of(names, word='and')}"
    )
    if not isinstance(node.value, dict):
        ctx.error(
            f"{what} must be a mapping of the {section} {one_of(names, word='and')} to their formats, "
            f"not {describe(node)}.",
            node.loc,
        )
        return {}
    fields = {name: _Pass(default=None) if sensed else _Pass() for name in names}
    # A gateway named like a port of the core itself, or with a leading '_' (Amaranth's signatures refuse
    # it), would clash in the core's ports; say so rather than only 'unknown'.
    refuse = {
        key: (
            f"the {noun} name '{key}' is reserved: no input or output may be named {one_of(CORE_PORTS)} (the "
            f"controller core's own ports) or start with '_'; {plant_says}."
        )
        for key in node.value
        if key in CORE_PORTS or (isinstance(key, str) and key.startswith("_"))
    }
    if sensed:  # an input is a signal of the plant: say which ones it has
        for key in node.value:
            if key not in fields and key not in refuse:
                guess = closest(str(key), list(names))
                hint = f" (did you mean '{guess}'?)" if guess is not None else ""
                flags = ", and their validity flags (such as 'x_valid')" if str(key).endswith(VALID_SUFFIX) else ""
                refuse[key] = (
                    f"'inputs' names '{key}', which the plant '{plant.MODEL}' does not sense{hint}; it senses "
                    f"{one_of(shown, word='and')}{flags}."
                )
    entries, _ = Record(fields, key_noun=noun, refuse=refuse).check_entries(node, ctx, what, fields)
    out = {}
    for name in names:
        pnode = entries.get(name)
        if not isinstance(pnode, Node):
            continue
        v = record.check(pnode, ctx, child(what, name))
        if v is INVALID:
            continue
        src = Connection(v["from"], pnode.value["from"].loc, None, v.get("transition")) if "from" in v else None
        rounding = Rounding(v.get("rounding", "round"))
        overflow = Overflow(v.get("overflow", "saturate"))
        text = pnode.value["format"].value
        out[name] = PortSpec(name, v["format"], rounding, overflow, pnode.where, src, text)
    return out


def _declared_inputs(node: Node | None, plant: type[Plant]) -> tuple[str, ...]:
    """The sensed signals the design declares in 'inputs' (checked or not: a wrong format is reported once, and
    the input still counts as declared), in the plant's order, the validity flags after the signals; every
    sensed signal if 'inputs' is no mapping."""
    names = plant.sensed_names()
    if node is not None and isinstance(node.value, dict):
        names = input_names(names)
    if node is None or not isinstance(node.value, dict):
        return names
    return tuple(n for n in names if n in node.value)


def _check_connection(node: Node, ctx: Context, what: str) -> Connection | None:
    if isinstance(node.value, dict):
        if "transition" in node.value and not {"format", "rounding", "overflow"} & set(node.value):
            v = _TRANSITION_CONN.check(node, ctx, f"the connection of {what}")
            return None if v is INVALID else Connection(v["from"], node.value["from"].loc, None, v["transition"])
        v = _RESIZE_CONN.check(node, ctx, f"the connection of {what}")
        if v is INVALID:
            return None
        resize = Resize(v["format"], Rounding(v["rounding"]), Overflow(v["overflow"]))
        return Connection(v["from"], node.value["from"].loc, resize, v["transition"])
    v = SignalRef().check(node, ctx, what)
    return None if v is INVALID else Connection(v, node.loc)


@dataclass
class _Block:
    """A block as far as it checked out: enough to resolve what connects to it, even if it is wrong."""

    name: Any  # str, or INVALID
    label: str  # how messages name it: "block 'dx'", or "'blocks[3]'" when its name is wrong
    cls: Any
    node: Node
    inputs: dict[str, Connection]
    params: Any  # dict, or INVALID
    rate: Rate = EVERY_SAMPLE


def _check_blocks(
    node: Node, ctx: Context, what: str, design_inputs: tuple[str, ...] = INPUT_PORTS
) -> tuple[list[_Block], dict[str, Any]]:
    """The blocks that have a valid type, and every valid block name mapped to its type's class (``None``
    when its type is wrong: connections to it are then not checked)."""
    from ..blocks import BLOCK_TYPES

    if not isinstance(node.value, list):
        ctx.error(f"{what} must be a list of blocks, not {describe(node)}.", node.loc)
        return [], {}
    if not node.value:
        ctx.error(f"{what} is empty; a design needs at least one block.", node.loc)
        return [], {}
    types = sorted(BLOCK_TYPES)
    blocks: list[_Block] = []
    declared: dict[str, Any] = {}
    first: dict[str, Location] = {}
    for i, bnode in enumerate(node.value):
        where = f"'blocks[{i}]'"
        if not isinstance(bnode.value, dict):
            ctx.error(
                f"{where} must be a block, a mapping with 'name', 'type' and its parameters, not {describe(bnode)}.",
                bnode.loc,
            )
            continue
        b = bnode.value
        name: Any = INVALID
        if "name" in b:
            qualified = isinstance(b["name"], QualifiedName)  # a block of a subsystem, named by its path
            name = b["name"].value if qualified else Text(name=True).check(b["name"], ctx, child(where, "name"))
        else:
            ctx.error(f"{where} is missing the required key 'name'.", bnode.loc)
        label = f"block '{name}'" if name is not INVALID else where
        unique = name is not INVALID
        if name is not INVALID:
            if name in first:
                ctx.error(
                    f"duplicate block name '{name}'; the first block of that name is at line {first[name].line}.",
                    b["name"].loc,
                )
                unique = False
            elif name in design_inputs:
                ctx.error(
                    f"block name '{name}' is taken by the design's input '{name}'; choose another.", b["name"].loc
                )
                unique = False
            else:
                first[name] = b["name"].loc
        if unique:
            declared[name] = None  # known to exist; its outputs are known once its type is
        if "type" not in b:
            ctx.error(f"{label} is missing the required key 'type'.", bnode.loc)
            continue
        tnode = b["type"]
        if not isinstance(tnode.value, str):
            ctx.error(f"'type' of {label} must be a block type ({one_of(types)}), not {describe(tnode)}.", tnode.loc)
            continue
        if tnode.value not in BLOCK_TYPES:
            hint = did_you_mean(tnode.value, types)
            if hint == ".":
                hint = f"; the block types are {one_of(types, word='and')}."
            ctx.error(f"{label} has the unknown type '{tnode.value}'{hint}", tnode.loc)
            continue
        cls = BLOCK_TYPES[tnode.value]
        if unique:
            declared[name] = cls
        typed = f"{label} ({cls.TYPE})"
        fields: dict[str, Field] = {"name": _Pass(default=None), "type": _Pass()}  # 'name' is checked above
        fields |= {"rate": _Pass(default=None), "phase": _Pass(default=None)}  # checked by check_rate
        refuse = {}
        if cls.INPUTS or cls.VARIABLE_PORTS:
            fields["inputs"] = _Pass(default=None)
        else:
            refuse["inputs"] = f"{typed} has no inputs; remove 'inputs'."
        fields |= dict(cls.PARAMS)
        rate = check_rate(b.get("rate"), b.get("phase"), ctx, label)
        design_period = ctx.sample_period
        if design_period is not None:  # a gain per second is per sample of the block: k samples at 1/k
            ctx.sample_period = design_period * rate.every
        params = Record(fields, key_noun="parameter", refuse=refuse).check_keys(bnode, ctx, label, fields)
        ctx.sample_period = design_period
        cls.check_spec(bnode, params, ctx, label)
        ports = cls.ports(bnode, params)
        if ports is None:
            if unique:
                declared[name] = None  # its outputs are unknown: connections to it are not checked
            continue
        in_ports, out_ports = ports
        if unique and cls.VARIABLE_PORTS:
            declared[name] = SimpleNamespace(TYPE=cls.TYPE, OUTPUTS=out_ports)
        inputs: dict[str, Connection] = {}
        if in_ports:
            inode = b.get("inputs")
            ports = one_of(in_ports, word="and")
            if inode is None:
                ctx.error(f"{typed} has no 'inputs'; connect its inputs {ports}.", bnode.loc)
            elif not isinstance(inode.value, dict):
                ctx.error(
                    f"'inputs' of {label} must map its inputs {ports} to signals, not {describe(inode)}.", inode.loc
                )
            else:
                missing = [p for p in in_ports if p not in inode.value and p not in cls.OPTIONAL_INPUTS]
                suggested = set()
                for port in inode.value:
                    if port not in in_ports:
                        guess = closest(port, list(in_ports), prefer=missing)
                        hint = f"; did you mean '{guess}'?" if guess is not None else f"; its inputs are {ports}."
                        if guess is not None:
                            suggested.add(guess)
                        ctx.error(f"{typed} has no input '{port}'{hint}", inode.key_locs[port])
                for port in in_ports:
                    if port not in inode.value:
                        if port not in suggested and port not in cls.OPTIONAL_INPUTS:
                            ctx.error(f"input '{port}' of {typed} is not connected.", inode.where)
                        continue
                    c = _check_connection(inode.value[port], ctx, f"input '{port}' of {label}")
                    if c is not None:
                        inputs[port] = c
        blocks.append(_Block(name, label, cls, bnode, inputs, params, rate))
    return blocks, declared


def _split_source(src: str, declared: dict[str, Any]) -> tuple[str, str]:
    """A source's block and port: the block is the longest declared prefix (a block of a subsystem has dots in
    its name), else the part before the first dot."""
    if src in declared:
        return src, ""
    head, _, port = src.rpartition(".")
    if head in declared:
        return head, port
    head, _, port = src.partition(".")
    return head, port


def _resolve(
    blocks: list[_Block],
    declared: dict[str, Any],
    outputs: dict[str, PortSpec],
    ctx: Context,
    inputs: tuple[str, ...] = INPUT_PORTS,
    plant: type[Plant] = RCTruckPlant,
) -> None:
    """Turn every connection's source into 'input' or 'block.port' (in place), reporting those that name
    nothing (or a signal of the plant that the design does not declare as an input)."""
    signals: dict[str, str] = {name: name for name in inputs}
    outputs_of = {name: cls.OUTPUTS for name, cls in declared.items() if cls is not None}
    for name, outs in outputs_of.items():
        for o in outs:
            signals[f"{name}.{o}"] = f"{name}.{o}"
        if len(outs) == 1:
            signals[name] = f"{name}.{outs[0]}"

    def resolve(c: Connection, what: str) -> Connection | None:
        src = c.source
        if src in signals:
            return dataclasses.replace(c, source=signals[src])
        if src == UNRESOLVED:
            return None  # a reference into a subsystem that is wrong: reported when it was expanded
        head, port = _split_source(src, declared)
        if head in declared and (declared[head] is None or not outputs_of.get(head, True)):
            return None  # a block of a wrong type or without valid outputs: its mistake is reported
        if head in declared:
            cls = declared[head]
            outs = [f"{head}.{o}" for o in outputs_of[head]]
            if not port:
                ctx.error(
                    f"{what} is connected to block '{head}', which has several outputs; name one: {one_of(outs)}.",
                    c.loc,
                )
            else:
                guess = closest(port, list(outputs_of[head]))
                if guess is not None:
                    hint = f"; did you mean '{head}.{guess}'?"
                else:
                    hint = (
                        f"; its output is '{outs[0]}'."
                        if len(outs) == 1
                        else f"; its outputs are {one_of(outs, word='and')}."
                    )
                ctx.error(
                    f"{what} is connected to '{src}', but block '{head}' ({cls.TYPE}) has no output '{port}'{hint}",
                    c.loc,
                )
            return None
        if not port and src in plant.sensed_names():
            ctx.error(
                f"{what} is connected to '{src}', which the plant '{plant.MODEL}' senses but the design does not "
                f"read; declare it under 'inputs' with its format.",
                c.loc,
            )
            return None
        if port and head in inputs:
            ctx.error(
                f"{what} is connected to '{src}', but '{head}' is an input of the design; connect it as '{head}'.",
                c.loc,
            )
            return None
        hint = did_you_mean(src, sorted(signals))
        if hint == ".":
            hint = (
                f"; a signal is one of the inputs {one_of(inputs, word='and')}, a block's name "
                "(a block with one output) or 'block.output'."
            )
        ctx.error(f"{what} is connected to an undefined signal '{src}'{hint}", c.loc)
        return None

    for b in blocks:
        for port, c in b.inputs.items():
            r = resolve(c, f"input '{port}' of {b.label}")
            if r is not None:
                b.inputs[port] = r
    for p in outputs.values():
        if p.source is not None:
            p.source = resolve(p.source, f"output '{p.name}'")


def _check_timing(top: dict[str, Any], root: Node, ctx: Context) -> None:
    clock, period = top.get("clock_hz"), top.get("sample_period")
    if not isinstance(clock, float) or not isinstance(period, float):
        return
    cycles = clock * period
    if not math.isfinite(cycles) or cycles < 1 or abs(cycles - round(cycles)) > 1e-9 * cycles:
        ctx.error(
            f"'sample_period' must be a whole number of clock cycles, but {period:g} s at {clock:g} Hz is "
            f"{cycles:.6g} cycles.",
            root.value["sample_period"].loc,
        )
    elif cycles > MAX_CYCLES_PER_SAMPLE:
        ctx.error(
            f"'sample_period' must be at most {MAX_CYCLES_PER_SAMPLE} clock cycles (the board's sample timer has "
            f"32 bits), but {period:g} s at {clock:g} Hz is {cycles:.6g} cycles.",
            root.value["sample_period"].loc,
        )


def _check_design_name(top: dict[str, Any], root: Node, ctx: Context) -> None:
    """The design's name is its Verilog top module's: it must not be a cell of an FPGA library."""
    from .library_cells import FAMILY_NAMES, library_of

    name = top.get("name")
    family = library_of(name) if isinstance(name, str) else None
    if family is not None:
        ctx.error(
            f"the design name '{name}' is taken by a cell of the {FAMILY_NAMES[family]} library: the Verilog top "
            "module is named after the design, and yosys would take the library cell in its place; choose another "
            "name.",
            root.value["name"].loc,
        )


def parse_design(root: Node, path: str, text: str = "") -> Design:
    """Check a parsed design file completely and return the typed design, or raise every error at once."""
    ctx = Context()
    if not isinstance(root.value, dict):
        raise DesignErrors(
            [
                DesignError(
                    f"a design file must be a mapping of keys such as 'ugvhdl', 'name' and 'blocks', "
                    f"not {describe(root)}.",
                    root.loc,
                )
            ]
        )
    if not _check_version(root, ctx):
        raise DesignErrors(ctx.errors)
    expansion = expand_subsystems(root, path)
    root = expansion.root
    text = "\n".join([text, *expansion.texts])  # the digest covers the subsystem files too
    fields: dict[str, Field] = {
        "ugvhdl": _Pass(default=None),  # checked above
        "name": Text(name=True),
        "description": Text(default=""),
        "clock_hz": Number(minimum=MIN_CLOCK_HZ, maximum=MAX_CLOCK_HZ),
        "sample_period": Number(positive=True, maximum=MAX_SAMPLE_PERIOD_S),
        "time_limit": Number(positive=True, maximum=MAX_TIME_LIMIT_S, default=600.0),
        "architecture": Choice(*ARCHITECTURES, default="auto"),
        "max_waypoints": Integer(minimum=1, maximum=MAX_WAYPOINTS, default=DEFAULT_MAX_WAYPOINTS),
        "plant": _Pass(),
        "missions": _Pass(),
        "formats": _Pass(default=None),
        "inputs": _Pass(),
        "outputs": _Pass(),
        "blocks": _Pass(),
        "sensors": _Pass(default=None),
        "uncertainty": _Pass(default=None),
        "vehicle": _Pass(default=None),
        "assert": _Pass(default=None),
    }
    top, _ = Record(fields).check_entries(root, ctx, "the design", fields)
    if isinstance(top.get("name"), str):
        _check_name_length(top["name"], root.value["name"].loc, "'name'", "build/NAME/NAME.v", ctx)
    _check_timing(top, root, ctx)
    _check_design_name(top, root, ctx)
    period = top.get("sample_period")
    ctx.sample_period = period if isinstance(period, float) else None  # for gains given per second

    def section(key: str) -> Node | None:
        v = top.get(key)
        return v if isinstance(v, Node) else None

    formats_node = section("formats")
    formats = _check_formats(formats_node, ctx, "'formats'") if formats_node is not None else {}
    ctx.formats = formats
    plant_node, missions_node = section("plant"), section("missions")
    plant = _check_plant(plant_node, ctx, "'plant'") if plant_node is not None else None
    _check_plant_integrable(plant, plant_node, top.get("sample_period"), root.value.get("sample_period"), ctx)
    missions = _check_missions(missions_node, ctx, "'missions'") if missions_node is not None else {}
    inputs_node, outputs_node, blocks_node = section("inputs"), section("outputs"), section("blocks")
    model = _plant_class(plant_node)
    inputs = _check_ports(inputs_node, ctx, "'inputs'", model, _INPUT) if inputs_node is not None else {}
    outputs = _check_ports(outputs_node, ctx, "'outputs'", model, _OUTPUT) if outputs_node is not None else {}
    read = _declared_inputs(inputs_node, model)
    pending, declared = _check_blocks(blocks_node, ctx, "'blocks'", read) if blocks_node is not None else ([], {})
    if blocks_node is None or not isinstance(blocks_node.value, list):
        outputs = {k: dataclasses.replace(p, source=None) for k, p in outputs.items()}  # nothing to resolve to
    _resolve(pending, declared, outputs, ctx, read, model)
    from .sensing import check_sensors, check_uncertainty

    sensors_node, uncertainty_node = section("sensors"), section("uncertainty")
    sensors = (
        check_sensors(sensors_node, ctx, read, top.get("sample_period"), model, inputs)
        if sensors_node is not None
        else {}
    )
    uncertainty = check_uncertainty(uncertainty_node, ctx, plant, inputs) if uncertainty_node is not None else {}
    vehicle_node = section("vehicle")
    if vehicle_node is not None:
        from ..vehicle.spec import check_vehicle

        vehicle = check_vehicle(vehicle_node, ctx, top.get("clock_hz"), period, plant)
        if vehicle is not None and vehicle.encoder is not None:
            from ..vehicle.model import ENCODER_INPUTS

            for name in (n for n in ENCODER_INPUTS if n in sensors):
                ctx.error(
                    f"'sensors.{name}' describes a sensor of '{name}', but the wheel encoder ('vehicle.encoder') "
                    f"supplies '{name}' from its counts; remove one of them.",
                    sensors[name].loc,
                )
    assert_node = section("assert")
    asserts = _check_asserts(assert_node, ctx) if assert_node is not None else {}
    ctx.errors = [e for e in ctx.errors if e.loc not in expansion.repeated] + expansion.errors
    if ctx.errors:
        raise DesignErrors(ctx.errors)
    assert plant is not None
    blocks = []
    for b in pending:
        plist = {k: v for k, v in b.params.items() if k not in ("name", "type", "inputs", "rate", "phase")}
        raw = b.node.value
        blocks.append(
            BlockSpec(
                b.name,
                b.cls.TYPE,
                b.inputs,
                plist,
                b.node.loc,
                {k: raw[k].loc for k in plist if k in raw},
                {k: raw[k].text for k in plist if k in raw and raw[k].text is not None},
                b.rate,
            )
        )
    return Design(
        path=path,
        name=top["name"],
        description=top["description"].strip(),
        clock_hz=top["clock_hz"],
        sample_period=top["sample_period"],
        time_limit=top["time_limit"],
        plant=plant,
        missions=missions,
        formats=formats,
        inputs=inputs,
        outputs=outputs,
        blocks=blocks,
        root=root,
        digest=hashlib.sha256(text.encode()).hexdigest(),
        sensors=sensors,
        uncertainty=uncertainty,
        architecture=top["architecture"],
        files=tuple(expansion.files),
        vehicle=vehicle if vehicle_node is not None else None,
        asserts=asserts,
        max_waypoints=top["max_waypoints"],
        max_waypoints_loc=root.value["max_waypoints"].loc if "max_waypoints" in root.value else root.loc,
    )


def load_design(path: Path | str) -> Design:
    """Load and check a design file (structure and references; formats and the graph: :mod:`ugvhdl.ir`)."""
    text = read_design_text(path)
    return parse_design(parse_yaml(text, str(path)), str(path), text)


def parse_design_text(text: str, file: str = "design.yaml") -> Design:
    """Check a design given as text (``file`` names it in messages): for tests and tools."""
    return parse_design(parse_yaml(text, file), file, text)
