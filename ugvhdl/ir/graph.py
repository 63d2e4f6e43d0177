"""The block graph of one design and mission: a format on every edge, latencies, and the schedule.

Passes, in order (each reports every error it finds before the next runs):

1. ``instantiate`` — one :class:`~ugvhdl.blocks.Block` per block of the design;
2. ``order`` — a topological order of the blocks, in which a connection from a *registered output* (one read
   straight from a state register, :attr:`Block.registered_outputs`: a delay line's end, a forward
   integrator) counts as a source, since it holds the previous sample's state at the start of a sample. So
   a feedback loop through such an output is ordered with the output read first and its block's update after;
   a loop through none (every block needs the other's output of the same sample) is a combinational loop and
   an error. The formats around a feedback loop are found by iterating the next pass until they settle;
3. ``formats`` — the format of every signal, from the gateways through each block's ``infer``; an edge that
   arrives in another format than its block requires is an error unless the connection says how to resize;
4. ``schedule`` — each block starts when its last input arrives, and the outputs are taken when the last one
   is ready: the design's static latency. (The thesis balanced the X and Y paths by hand, chapter 6.3; here
   one sample is in flight at a time and every register holds its value for the rest of the sample, so a
   shorter path needs no delay registers.)
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..blocks import BLOCK_TYPES, Block
from ..errors import DesignError, DesignErrors, DesignWarning, Location
from ..fixed import Format, Overflow
from ..spec.design import Connection, Design, MissionSpec
from .method import method_warnings

if TYPE_CHECKING:
    from ..ops.share import SharedPlan

__all__ = ["Edge", "Graph", "Ref", "Sink", "build_graph"]


class _ByText:
    """Equality and hash by the text form, so a reference indexes the maps keyed by signal name."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self)!r})"

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (type(self), str)):
            return str(self) == str(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(str(self))


@dataclass(frozen=True, eq=False, repr=False)
class Ref(_ByText):
    """A signal of the graph: a design input (``block`` is None, text ``x``) or a block output (``planner.x_sp``).

    The text is the contract (traces, reports and JSON name signals by it, and the signal maps such as
    ``Graph.formats`` are keyed by it), so a ``Ref`` equals and hashes as its text: it indexes those maps
    directly, and ``str()`` gives the name to write out.
    """

    block: str | None
    port: str

    @classmethod
    def parse(cls, text: str) -> Ref:
        """``x`` is a design input, ``planner.x_sp`` the output ``x_sp`` of block ``planner`` (and
        ``nav.kf.x_hat.out`` the output ``out`` of block ``nav.kf.x_hat``, a block of a subsystem)."""
        block, dot, port = text.rpartition(".")
        return cls(block, port) if dot else cls(None, text)

    @property
    def is_input(self) -> bool:
        """A design input (a gateway), valid from cycle 0."""
        return self.block is None

    def __str__(self) -> str:
        return self.port if self.block is None else f"{self.block}.{self.port}"


@dataclass(frozen=True, eq=False, repr=False)
class Sink(_ByText):
    """Where an edge ends: an input port of a block (text ``block.port``) or a design output (``block`` is None,
    text ``output:name``). Like :class:`Ref`, it equals and hashes as its text."""

    block: str | None
    port: str

    @classmethod
    def parse(cls, text: str) -> Sink:
        if text.startswith("output:"):
            return cls(None, text.removeprefix("output:"))
        block, dot, port = text.rpartition(".")  # a port has no dot; a block of a subsystem has several
        if not dot:
            raise ValueError(f"'{text}' is neither a block input ('block.port') nor an output ('output:name').")
        return cls(block, port)

    @property
    def is_output(self) -> bool:
        """A design output rather than a block input."""
        return self.block is None

    def __str__(self) -> str:
        return f"output:{self.port}" if self.block is None else f"{self.block}.{self.port}"


@dataclass(frozen=True)
class Edge:
    """A connection from a signal (a design input or a block output) into a block input or a design output."""

    src: Ref
    dst: Sink
    conn: Connection


@dataclass
class Graph:
    design: Design
    mission: MissionSpec
    blocks: dict[str, Block]  # in topological order
    edges: list[Edge]
    formats: dict[str, Format]  # every signal, before any connection resize
    start: dict[str, int]  # cycle at which each block's inputs are valid
    latency: int  # cycles from the input registers to the output registers
    #: Warnings and notes of the blocks (constants that lost their value, gains given per second), in file order.
    remarks: list[DesignWarning] = field(default_factory=list)
    #: The family the gain widths are made for (None: the thesis' family).
    family: str | None = None
    #: The clock the core runs at: the design's ``clock_hz`` unless a board build gives its own.
    clock_hz: float = 0.0
    #: The build targets whose clock the blocks' schedules meet (``ugvhdl.back.targets``).
    targets: tuple[str, ...] = ()
    #: The registered outputs (``block.port``, :attr:`Block.registered_outputs`): valid from cycle 0 of a
    #: sample, since the controller latches them from their state before it.
    registered: frozenset[str] = frozenset()
    #: The blocks ``auto`` gave a larger form than their smallest because the smaller one misses the clock by
    #: the schedule's model: block -> (the form it did not get, its slowest path, corner, delay ns, period ns).
    clock_misses: dict[str, tuple[str, str, str, float, float]] = field(default_factory=dict)
    #: The ``architecture`` that ``build_graph`` was given (None: each block's and the design's own choice).
    architecture: str | None = None
    #: Built for a controller that re-enters AUTO (``build_graph(reenter=True)``, :meth:`reentrant`).
    reenter: bool = False
    #: The design's ``assert:`` claims, typed (``ugvhdl.ir.assertions``).
    assertions: list[Any] = field(default_factory=list)
    #: ``architecture: shared``: the joined controller scheduled on shared units (``ops.share``), whose latency
    #: is the graph's; None: every block its own hardware.
    shared: SharedPlan | None = None

    def __post_init__(self) -> None:
        if not self.clock_hz:
            self.clock_hz = self.design.clock_hz

    @property
    def cycles_per_sample(self) -> int:
        """Clock cycles of one sample period at the core's clock."""
        return round(self.clock_hz * self.design.sample_period)

    @property
    def cycles_to_done(self) -> int:
        """Clock cycles from the start strobe to ``done``: the input registers, the datapath's latency, and the
        output registers (which raise ``done``)."""
        return self.latency + 2

    @property
    def min_interval(self) -> int:
        """Cycles from one start strobe to the earliest next one: the controller takes no new sample before done."""
        return self.cycles_to_done

    @functools.cached_property
    def planner(self) -> str | None:
        """The mission planner block, whose state says which waypoint the truck is heading for."""
        return next((n for n, b in self.blocks.items() if b.ROLE == "planner"), None)

    def reentrant(self) -> Graph:
        """This graph built for a controller that can be told to re-enter AUTO (the autopilot top): the same
        mission, family, targets, clock and forms, with the planner's segment start as state
        (:mod:`ugvhdl.blocks.mission_planner`). Itself if it is one already."""
        if self.reenter:
            return self
        return build_graph(
            self.design, self.mission.name, family=self.family, targets=self.targets, clock_hz=self.clock_hz,
            architecture=self.architecture, reenter=True,
        )  # fmt: skip

    def edge_format(self, e: Edge) -> Format:
        return e.conn.resize.format if e.conn.resize is not None else self.formats[e.src]

    def inputs_of(self, block: str) -> list[Edge]:
        return [e for e in self.edges if e.dst.block == block]

    def output_edges(self) -> dict[str, Edge]:
        return {e.dst.port: e for e in self.edges if e.dst.is_output}

    def ready(self, src: Ref | str) -> int:
        """The cycle at which a signal is valid."""
        ref = src if isinstance(src, Ref) else Ref.parse(src)
        if ref.block is None or str(ref) in self.registered:
            return 0
        return self.start[ref.block] + self.blocks[ref.block].latency

    def schedule_misses(self) -> list[tuple[str, str, float, float]]:
        """(path, corner, delay ns, period ns) of every path the schedules' timing model says misses the clock:
        the shared datapath's, else every block's (``Schedule.clock_misses``)."""
        if self.shared is not None:
            return self.shared.schedule.clock_misses(self.shared.joined.dp)
        return [m for b in self.blocks.values() for m in b.schedule.clock_misses(b.datapath)]

    def state_formats(self) -> dict[str, Format]:
        return {f"{b.name}.{k}": f for b in self.blocks.values() for k, f in b.state_formats.items()}

    def summary(self) -> dict[str, Any]:
        built_for = (
            {"built_for": {"family": self.family, "clock_hz": self.clock_hz}}  # the targets: scheduled_for
            if self.family is not None or self.clock_hz != self.design.clock_hz
            else {}
        )
        return {
            **built_for,
            "mission": self.mission.name,
            "latency_cycles": self.latency,
            "min_sample_interval_cycles": self.min_interval,
            "scheduled_for": list(self.targets),
            **(
                {
                    "shared": {
                        "units": dict(self.shared.units),
                        "products": len(self.shared.schedule.shared),
                        "result_registers": self.shared.result_registers(),
                    }
                }
                if self.shared is not None
                else {}
            ),
            "blocks": {
                name: {
                    "type": b.TYPE,
                    "start": self.start[name],
                    "latency": b.latency,
                    **({"rate": b.rate.to_json()} if b.rate.multirate else {}),
                    **({"architecture": b.architecture} if b.architecture is not None else {}),
                    "over_budget": _over_budget(b),
                    "outputs": {k: str(v) for k, v in b.out_formats.items()},
                    "constants": {
                        k: {"value": v[0], "quantised": v[1], "error": v[1] - v[0], "format": str(v[2])}
                        for k, v in b.constants.items()
                    },
                }
                for name, b in self.blocks.items()
            },
        }


def _edges(design: Design) -> list[Edge]:
    edges = []
    for b in design.blocks:
        for port, c in b.inputs.items():
            edges.append(Edge(Ref.parse(c.source), Sink(b.name, port), c))
    for name, p in design.outputs.items():
        assert p.source is not None
        edges.append(Edge(Ref.parse(p.source.source), Sink(None, name), p.source))
    return edges


def _order(design: Design, edges: list[Edge], registered: frozenset[str] = frozenset()) -> list[str]:
    """The blocks in an order in which each comes after the blocks it reads, but for the ``registered``
    outputs it reads (they come from state); a loop that remains is a combinational loop, an error."""
    deps: dict[str, set[str]] = {b.name: set() for b in design.blocks}
    for e in edges:
        if e.src.block is not None and e.dst.block is not None and str(e.src) not in registered:
            deps[e.dst.block].add(e.src.block)
    order: list[str] = []
    done: set[str] = set()
    pending = [b.name for b in design.blocks]
    while pending:
        ready = [n for n in pending if deps[n] <= done]
        if not ready:
            cycle = _find_cycle(deps, set(pending))
            first = design.block(cycle[0])
            # cycle[k] reads cycle[k + 1] (and the last reads the first): report where cycle[0] reads cycle[1].
            feeder = cycle[1 % len(cycle)]
            link = next(
                c for c in first.inputs.values() if Ref.parse(c.source).block == feeder and c.source not in registered
            )
            path = " -> ".join([*reversed(cycle), cycle[-1]])
            raise DesignErrors(
                [
                    DesignError(
                        f"combinational loop through the blocks {path}; connections may form a loop only "
                        "through an output that holds state from the previous sample (a delay, an integrator "
                        "with integration: forward), and this one passes through none.",
                        link.loc,
                    )
                ]
            )
        for n in ready:
            order.append(n)
            done.add(n)
        pending = [n for n in pending if n not in done]
    return order


def _find_cycle(deps: dict[str, set[str]], nodes: set[str]) -> list[str]:
    start = min(nodes)
    path, seen = [start], {start}
    while True:
        nxt = min(d for d in deps[path[-1]] if d in nodes)
        if nxt in seen:
            return path[path.index(nxt) :]
        path.append(nxt)
        seen.add(nxt)


def _format_label(design: Design, fmt: Format, written: str | None) -> str:
    """A format for a message: ``'angle' (s32.16)`` when it has a name in the design, else ``s32.16``."""
    name = design.format_name(fmt, written)
    return f"'{name}' ({fmt})" if name != str(fmt) else str(fmt)


def _unused(design: Design, edges: list[Edge]) -> list[DesignWarning]:
    """An input that no block reads, or a block whose outputs go nowhere, is most likely a wrong connection
    (``dy = y_sp - x``): the design still works, so a warning."""
    read = {e.src.block if e.src.block is not None else e.src.port for e in edges}
    out = [
        DesignWarning(f"input '{name}' is read by no block or output; the controller ignores it.", p.loc)
        for name, p in design.inputs.items()
        if name not in read
    ]
    out += [
        DesignWarning(f"block '{b.name}' drives no block and no output; its result is not used.", b.loc)
        for b in design.blocks
        if b.name not in read
    ]
    return out


def _initial_outside(design: Design) -> list[DesignWarning]:
    """A truck that starts where its position or speed does not fit the input's format is sensed at the end of
    the format (the gateway saturates, or wraps) until it is back in range: a warning at the initial value."""
    out = []
    plant = design.root.value.get("plant")
    initial = plant.value.get("initial") if plant is not None and isinstance(plant.value, dict) else None
    for name in ("x", "y", "velocity"):  # the heading is wrapped to (-pi, pi] before its gateway
        port, v = design.inputs.get(name), design.plant.initial.get(name)
        if port is None or v is None or port.format.min_real <= v <= port.format.max_real:
            continue
        node = initial.value.get(name) if initial is not None and isinstance(initial.value, dict) else None
        fmt = port.format
        if port.overflow is Overflow.SATURATE:
            reads = f"reads {fmt.min_real if v < fmt.min_real else fmt.max_real:g}"
        else:
            reads = "reads a wrapped value"
        out.append(
            DesignWarning(
                f"the truck starts at {name} = {v:g}, outside the format of input '{name}', "
                f"{_format_label(design, fmt, port.format_text)}: {fmt.min_real:g} to {fmt.max_real:g}; the "
                f"controller {reads} until the truck is back in range.",
                node.loc if node is not None else (plant.loc if plant is not None else None),
            )
        )
    return out


def _over_budget(block: Block) -> dict[str, dict[str, Any]]:
    """Per corner: how many of the block's ops exceed the schedule's budget on their own, and the worst."""
    out: dict[str, dict[str, Any]] = {}
    for op, corner, t, budget in block.schedule.over_budget(block.datapath):
        cur = out.setdefault(corner, {"ops": 0, "worst_op": op, "arrival_ns": t, "budget_ns": round(budget, 3)})
        cur["ops"] += 1
        if t > cur["arrival_ns"]:
            cur["worst_op"], cur["arrival_ns"] = op, t
    for cur in out.values():
        cur["arrival_ns"] = round(cur["arrival_ns"], 3)
    return dict(sorted(out.items()))


#: The format a feedback signal is first assumed in, when nothing on its loop says otherwise: only the start of
#: the iteration (:func:`_settle`), which ends when a pass around the loop gives back the format it assumed.
FEEDBACK_GUESS = Format(True, 32, 16)
#: Passes around the feedback loops before their formats are given up as not settling (growing every pass).
FEEDBACK_PASSES = 4


def _probe_registered(blocks: dict[str, Block]) -> tuple[frozenset[str], frozenset[str]]:
    """The registered outputs (``block.port``) of the blocks, found before the formats are: each block is
    inferred on probe formats (a resized connection's format, the block's required format, else
    :data:`FEEDBACK_GUESS`) and its datapath asked which outputs are read straight from a state register. The
    structure does not depend on the formats. Second, the outputs of the blocks that reject the probe (a delay
    whose init does not fit the guess): whether they are registered is not known."""
    out: set[str] = set()
    unknown: set[str] = set()
    for name, b in blocks.items():
        try:
            required = b.required_input_formats()
            fmts = {
                p: c.resize.format if c.resize is not None else required.get(p, FEEDBACK_GUESS)
                for p, c in b.spec.inputs.items()
            }
            b.infer(fmts)
            out |= {f"{name}.{p}" for p in b.probe_registered_outputs()}
        except Exception:  # a probe only: the real formats report what is wrong
            unknown |= {f"{name}.{p}" for p in b.OUTPUTS}
    return frozenset(out), frozenset(unknown)


def _fed_back(edges: list[Edge], order: list[str], registered: frozenset[str]) -> dict[str, list[Edge]]:
    """The registered outputs read by a block that comes before (or is) their own in ``order``: their formats
    are needed before their block is inferred. Signal -> the connections that read it so."""
    pos = {n: i for i, n in enumerate(order)}
    out: dict[str, list[Edge]] = {}
    for e in edges:
        if str(e.src) in registered and e.dst.block is not None and pos[e.dst.block] <= pos[e.src.block]:
            out.setdefault(str(e.src), []).append(e)
    return out


def _settle(
    design: Design,
    fed_back: dict[str, list[Edge]],
    guess: dict[str, Format],
    infer_formats: Callable[[dict[str, Format]], tuple[dict[str, Block], dict[str, Format], list[DesignError]]],
    free: frozenset[str] = frozenset(),
) -> tuple[dict[str, Block], dict[str, Format], list[DesignError]]:
    """Infer the formats until every fed-back signal is read in the format its block gives it: each pass
    assumes the formats the last one gave. A loop with a format of its own (a resized connection, a block's
    output format) settles in one or two passes; one whose formats grow with every pass (an add widening by a
    bit around the loop) never does, and is an error at the block that closes it. A signal of ``free`` (its
    first guess was no reader's requirement) must not come back in whatever format it is assumed in (a delay
    that feeds itself): that would make its format the guess's, so one more pass with it a bit wider checks."""
    assumed = dict(guess)
    history = [assumed]
    for _ in range(FEEDBACK_PASSES):
        blocks, formats, errors = infer_formats(assumed)
        got = {ref: formats.get(ref) for ref in assumed}
        if any(f is None for f in got.values()) or (got == assumed and errors):
            return blocks, formats, errors  # a block on the loop failed: its errors say why
        if got == assumed:
            wider = {r: Format(f.signed, f.width + 1, f.frac) if r in free else f for r, f in assumed.items()}
            _, again, _ = infer_formats(wider)
            loose = [r for r in sorted(free) if again.get(r) == wider[r]]
            if loose:
                block = Ref.parse(loose[0]).block
                assert block is not None
                raise DesignErrors(
                    [
                        DesignError(
                            f"the format of '{loose[0]}' is not set by its loop: it comes back in whatever format "
                            "it is assumed in; give the loop a format: resize a connection on it, or give a block "
                            "on it an output format.",
                            design.block(block).loc,
                        )
                    ]
                )
            return blocks, formats, errors
        assumed = {ref: f for ref, f in got.items() if f is not None}
        history.append(assumed)
    ref = next(r for r in assumed if history[-2][r] != assumed[r])
    seq = f"assumed {history[0][ref]}, it comes back as {history[1][ref]}, then {history[2][ref]}"
    block = Ref.parse(ref).block
    assert block is not None
    readers = ", ".join(f"'{e.dst}'" for e in fed_back[ref])
    raise DesignErrors(
        [
            DesignError(
                f"the format of '{ref}', which feeds back into {readers}, does not settle: every pass around its "
                f"loop changes it ({seq}, ...); give the loop a format: resize a connection on it, or give a block "
                "on it an output format.",
                design.block(block).loc,
            )
        ]
    )


#: The share of a sample period that ``architecture: auto`` lets the controller take from start to done: the
#: rest keeps free-running operation and hardware in the loop far from the next sample.
AUTO_CYCLE_SHARE = 0.01


def _slowest_miss(block: Block) -> tuple[str, str, float, float] | None:
    """The block's path that misses the clock by the most by its schedule's model (the schedule's corners are
    the build's targets), or None if every path meets it."""
    misses = block.schedule.clock_misses(block.datapath)
    return max(misses, key=lambda m: m[2] - m[3]) if misses else None


def build_graph(
    design: Design,
    mission: str | None = None,
    *,
    family: str | None = None,
    targets: tuple[str, ...] | None = None,
    clock_hz: float | None = None,
    architecture: str | None = None,
    reenter: bool = False,
    _smallest: bool = True,
    _forms: dict[str, tuple[str, tuple[str, str, float, float]]] | None = None,
) -> Graph:
    """Run the passes for one mission (the planner's waypoint ROM); the default is the design's first mission.

    ``family`` (``ugvhdl.back.family``) sets the width of the gains whose format the design leaves open to
    that family's multiplier operand (iCE40: 16 bits); the default is the thesis' family (18 bits).
    ``targets`` (``ugvhdl.back.targets``) are the devices whose clock every block's schedule meets at once;
    the default targets when it is None (what simulation and HIL use, so they match the default build).
    ``clock_hz`` is the clock the core runs at (a board's oscillator or PLL), for the schedule and the
    cycles of a sample period; the design's ``clock_hz`` by default.
    ``architecture`` (``auto``, ``parallel``, ``serial``) overrides the design's and its blocks' choice of
    hardware form (``Block.choose_architecture``). ``auto`` gives each block its smallest form that meets the
    clock at every target by the schedule's timing model (``Schedule.clock_misses``; no synthesis), unless the
    controller then takes more than :data:`AUTO_CYCLE_SHARE` of a sample period: then every such block gets
    its fastest form. ``_forms``: the blocks whose smaller forms missed the clock, with their next form and
    the slowest path of the form they did not get.
    hardware form (``Block.choose_architecture``: ``auto`` is the smallest form, unless the controller then
    takes more than :data:`AUTO_CYCLE_SHARE` of a sample period).
    ``reenter`` builds the blocks for a controller that can be told to re-enter AUTO (:meth:`Graph.reentrant`).
    """
    forced = _forms or {}
    if mission is None:
        mission = next(iter(design.missions))
    if mission not in design.missions:
        known = ", ".join(design.missions)
        raise DesignErrors([DesignError(f"the design has no mission '{mission}'; it has {known}.", None)])
    ms = design.missions[mission]
    edges = _edges(design)
    specs = {b.name: b for b in design.blocks}
    gain_width = None
    if family is not None:
        from ..back.family import family as get_family

        gain_width = get_family(family).mult_width
    clock = design.clock_hz if clock_hz is None else float(clock_hz)
    if targets is not None:
        from ..back.targets import corners

        corners(targets)  # unknown names are the caller's mistake: say so here, not in a block
        targets = tuple(targets)

    def instantiate(names: list[str]) -> dict[str, Block]:
        made = {
            name: BLOCK_TYPES[specs[name].type](
                specs[name], design, ms, gain_width, family, targets=targets, clock_hz=clock
            )
            for name in names
        }
        for b in made.values():
            b.chosen_architecture = (
                forced[b.name][0] if b.name in forced and _smallest else b.choose_architecture(architecture, _smallest)
            )
            b.reenter = reenter
        return made

    def infer_formats(assumed: dict[str, Format]) -> tuple[dict[str, Block], dict[str, Format], list[DesignError]]:
        """Instantiate the blocks in ``order`` and infer their formats, the signals in ``assumed`` taken as
        given until their block is reached."""
        blocks = instantiate(order)
        formats: dict[str, Format] = {name: p.format for name, p in design.inputs.items()}
        formats |= assumed  # the feedback signals read before their block: the current guess
        errors: list[DesignError] = []
        for name, block in blocks.items():
            spec = specs[name]
            if any(p not in spec.inputs for p in block.INPUTS if p not in block.OPTIONAL_INPUTS):
                continue  # an unresolved input was reported by the loader
            got: dict[str, Format] = {}
            for port, c in spec.inputs.items():
                if c.source not in formats:  # its source block failed; that error is reported already
                    break
                got[port] = c.resize.format if c.resize is not None else formats[c.source]
            else:
                required = block.required_input_formats()
                written = spec.param_text.get(block.INPUT_FORMAT_PARAM) if block.INPUT_FORMAT_PARAM else None
                bad = False
                for port, want in required.items():
                    c = spec.inputs[port]
                    if got[port] == want:
                        continue
                    want_name = _format_label(design, want, written)
                    if c.resize is None:
                        message = (
                            f"input '{port}' of block '{name}' needs the format {want_name}, but '{c.source}' is "
                            f"{got[port]}; resize it in the connection, e.g. {{from: {c.source}, "
                            f"format: {design.format_name(want, written)}, rounding: truncate, overflow: saturate}}."
                        )
                    else:
                        message = (
                            f"input '{port}' of block '{name}' needs the format {want_name}, but its connection "
                            f"resizes to {got[port]}; resize to {design.format_name(want, written)} instead."
                        )
                    errors.append(DesignError(message, c.loc))
                    bad = True
                if bad:
                    continue
                try:
                    outs = block.infer(got)
                except DesignError as exc:
                    errors.append(exc)
                    continue
                except DesignErrors as exc:
                    errors.extend(exc.errors)
                    continue
                for port, f in outs.items():
                    formats[f"{name}.{port}"] = f
        return blocks, formats, errors

    loop_error: DesignErrors | None = None  # a combinational loop, unless a block that rejected the probe breaks it
    try:
        order = _order(design, edges)
        looped: frozenset[str] = frozenset()
    except DesignErrors:
        # A loop: the outputs that come from state break it (or it is a combinational loop, an error).
        probes = instantiate([b.name for b in design.blocks])
        looped, unknown = _probe_registered(probes)
        try:
            order = _order(design, edges, looped)
        except DesignErrors as exc:
            if not unknown:
                raise
            # Assume them registered: the real formats then say what is wrong with such a block.
            loop_error, looped = exc, looped | unknown
            try:
                order = _order(design, edges, looped)
            except DesignErrors:
                raise exc from None  # a loop through none of them
    fed_back = _fed_back(edges, order, looped)
    if fed_back:
        guess = {
            ref: next(
                (w for e in readers if (w := probes[e.dst.block].required_input_formats().get(e.dst.port))),
                FEEDBACK_GUESS,
            )
            for ref, readers in fed_back.items()
        }
        free = frozenset(
            ref
            for ref, readers in fed_back.items()
            if not any(e.dst.port in probes[e.dst.block].required_input_formats() for e in readers)
        )
        try:
            blocks, formats, errors = _settle(design, fed_back, guess, infer_formats, free)
        except DesignErrors:
            if loop_error is not None:
                raise loop_error from None
            raise
    else:
        blocks, formats, errors = infer_formats({})
    for name, p in design.outputs.items():
        assert p.source is not None
        src = p.source.source
        if src in formats and formats[src] != p.format:
            errors.append(
                DesignError(
                    f"output '{name}' has the format {_format_label(design, p.format, p.format_text)}, but "
                    f"'{src}', which drives it, is {formats[src]}; an output is not resized, so make them equal.",
                    p.source.loc,
                )
            )
    errors += [
        DesignError(
            f"block '{b.name}' ({b.type}): architecture: shared is a form of the whole controller, not of one "
            "block; write it at the design's top level (or build with --architecture shared).",
            b.param_locs.get("architecture", b.loc),
        )
        for b in design.blocks
        if b.params.get("architecture") == "shared"
    ]
    if errors:
        raise DesignErrors(errors)
    from .rates import check_rates

    rate_errors, rate_warnings = check_rates(design, blocks, edges)
    if rate_errors:
        raise DesignErrors(rate_errors)

    registered = frozenset(f"{n}.{p}" for n, b in blocks.items() for p in b.registered_outputs)
    if loop_error is not None and not looped <= registered:
        raise loop_error
    if not looped <= registered:
        raise AssertionError(f"The outputs {sorted(looped - registered)} came from state with other formats only.")
    start: dict[str, int] = {}

    def ready(src: Ref) -> int:
        if src.block is None or str(src) in registered:
            return 0
        return start[src.block] + blocks[src.block].latency

    for name in order:
        start[name] = max((ready(e.src) for e in edges if e.dst.block == name), default=0)
    latency = max(ready(e.src) for e in edges if e.dst.is_output)
    # Every state register must hold its new value by the time ``done`` is raised.
    latency = max([latency, 1] + [start[n] + b.update_delay - 1 for n, b in blocks.items()])
    if targets is None:
        from ..back.targets import DEFAULT_TARGETS

        targets = DEFAULT_TARGETS
    graph = Graph(
        design, ms, blocks, edges, formats, start, latency, family=family, clock_hz=clock, targets=targets,
        registered=registered, architecture=architecture, reenter=reenter,
    )  # fmt: skip
    if (architecture or design.architecture) == "shared":
        from ..ops.share import plan

        graph.shared = plan(graph)
        graph.latency = graph.shared.latency
    auto = [b for b in blocks.values() if b.ARCHITECTURES and b.asked_architecture(architecture) == "auto"]
    if _smallest:
        slow = {
            b.name: (b.ARCHITECTURES[b.ARCHITECTURES.index(b.architecture) + 1], miss)
            for b in auto
            if b.architecture != b.ARCHITECTURES[-1] and (miss := _slowest_miss(b)) is not None
        }
        if slow:  # a form that misses the clock: the block's next larger one (its schedule is its own)
            return build_graph(
                design, mission, family=family, targets=targets, clock_hz=clock_hz, architecture=architecture,
                reenter=reenter, _forms={**forced, **slow},
            )  # fmt: skip
        graph.clock_misses = {
            n: (b.ARCHITECTURES[b.ARCHITECTURES.index(forced[n][0]) - 1], *forced[n][1])
            for n, b in blocks.items()
            if n in forced
        }
    need = graph.cycles_to_done
    if (
        _smallest
        and need > AUTO_CYCLE_SHARE * graph.cycles_per_sample
        and any(b.architecture != b.ARCHITECTURES[-1] for b in auto)
    ):
        # The smallest forms take too many cycles: ``auto`` takes the fastest ones instead.
        return build_graph(
            design, mission, family=family, targets=targets, clock_hz=clock_hz, architecture=architecture,
            reenter=reenter, _smallest=False,
        )  # fmt: skip
    if graph.cycles_per_sample < need:
        node = design.root.value.get("sample_period")
        raise DesignErrors(
            [
                DesignError(
                    f"the controller needs {need} clock cycles from start to done, but a sample period of "
                    f"{design.sample_period:g} s at {clock:g} Hz has only {graph.cycles_per_sample}.",
                    node.loc if node is not None else None,
                )
            ]
        )
    remarks = sorted(
        [
            *(r for b in blocks.values() for r in b.remarks),
            *_initial_outside(design),
            *_unused(design, edges),
            *method_warnings(graph),  # the thesis' design method (chapters 5 and 6.2)
            *rate_warnings,
        ],
        key=lambda r: (r.loc or Location("", 0, 0), r.message),
    )
    graph.remarks = remarks
    from .assertions import build_assertions

    graph.assertions = build_assertions(graph)
    return graph
