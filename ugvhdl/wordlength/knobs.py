"""What the word-length search may change: the design's format uses, grouped into knobs, and how to write a
candidate back into the design text.

A *use* is one place in the design file that names a format: an input or output port, a block's ``format``
(or another format parameter), a connection's resize. Uses that must stay equal (a block that requires its
input in its own format, an output port that must match its source) form one *component*; the search gives
each component one format — a *format knob* — and writes it under a format name: the design's own name when
the knob holds all of that name's uses, a new name (``angle_heading``) when the knob splits a named format.
Couplings are not hard-coded per block type: they are found by probing, i.e. by changing uses one at a time
and asking :func:`~ugvhdl.ir.build_graph` whether the design still holds together.

A few block parameters are word lengths too and become *parameter knobs*: those a block type names in its
``WORDLENGTH_PARAMS``, such as the CORDIC's datapath width and its number of iterations (the thesis' chapter 5:
"the number of processing elements, the input data word length"). Format parameters a design may leave out are
those a block type names in its ``IMPLICIT_FORMATS``. The gain formats (``kp_format`` …) stay as they are: by
default they are 18 bits, one hard multiplier input.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field

from ..blocks import BLOCK_TYPES
from ..errors import DesignError, DesignErrors
from ..fixed import Format
from ..ir import Graph, Ref, build_graph
from ..spec import Design, parse_design_text
from ..spec.schema import FormatRef, Integer
from .edit import YamlEditor

__all__ = [
    "Knob",
    "SearchSpace",
    "Use",
    "build_all",
    "design_errors",
]

YPath = tuple[str | int, ...]
Assignment = dict[str, int]


@dataclass(frozen=True)
class Use:
    """One place in the design file that names a format (or could: ``implicit`` ones are not written yet)."""

    path: YPath
    label: str
    format: Format
    ref: str | None  # the named format it references; None for an inline format or an implicit use
    implicit: bool = False
    follows: str | None = None  # implicit uses: the named format they follow while unwritten

    @property
    def block_path(self) -> YPath:
        return self.path[:-1]


@dataclass
class Knob:
    """One thing the search sets: a format (its fractional bits, integer bits from the ranges) or a parameter."""

    name: str
    kind: str  # "format" or "param"
    original: Format | int
    uses: tuple[Use, ...] = ()
    signals: tuple[str, ...] = ()  # graph signals (and ``block.state`` registers) that carry this format
    origin: str | None = None  # the named format of the design it came from
    block: str | None = None  # parameter knobs: the block and its parameter
    param: str | None = None
    signed: bool = True
    int_bits: int = 0
    levels: tuple[int, ...] = ()  # fractional bits or parameter values, cheapest first
    notes: list[str] = field(default_factory=list)

    def format(self, frac: int) -> Format:
        return Format(self.signed, self.int_bits + frac, frac)

    def describe(self, level: int) -> str:
        return str(self.format(level)) if self.kind == "format" else str(level)

    @property
    def original_level(self) -> int:
        return self.original.frac if isinstance(self.original, Format) else self.original

    def to_json(self) -> dict:
        d: dict = {"name": self.name, "kind": self.kind, "original": str(self.original)}
        if self.kind == "format":
            d.update(
                origin=self.origin,
                uses=[u.label for u in self.uses],
                signals=list(self.signals),
                int_bits=self.int_bits,
                frac_levels=[min(self.levels), max(self.levels)],
            )
        else:
            d.update(block=self.block, param=self.param, levels=[min(self.levels), max(self.levels)])
        return d


def design_errors(exc: BaseException) -> list[DesignError]:
    if isinstance(exc, DesignErrors):
        return list(exc.errors)
    if isinstance(exc, DesignError):
        return [exc]
    raise exc


def build_all(design: Design, missions: tuple[str, ...]) -> dict[str, Graph]:
    """The graph of every mission (raises DesignErrors like build_graph)."""
    return {m: build_graph(design, m) for m in missions}


def _perturbed(f: Format) -> Format:
    """A format with the same integer bits but another resolution (to see who follows a change)."""
    if f.width < 64:
        return Format(f.signed, f.width + 1, f.frac + 1)
    return Format(f.signed, f.width - 1, f.frac - 1)


class SearchSpace:
    """The uses and knobs of one design, and the text of any candidate (see the module docstring)."""

    def __init__(self, text: str, file: str, missions: tuple[str, ...] | None = None) -> None:
        self.text = text
        self.file = file
        self.design = parse_design_text(text, file)
        self.missions = tuple(missions or self.design.missions)
        self.editor = YamlEditor(text)
        self.uses = self._discover()
        self.base_graph = build_graph(self.design, self.missions[0])
        self._probe_cache: dict[tuple, tuple[list[DesignError], Design | None, Graph | None]] = {}

    # --- uses --------------------------------------------------------------------------------------------

    def _scalar(self, path: YPath) -> str | None:
        node = self.editor.find(path)
        return node.value if node is not None and isinstance(node.value, str) else None

    def _ref(self, path: YPath) -> str | None:
        v = self._scalar(path)
        return v if v in self.design.formats else None

    def _discover(self) -> list[Use]:
        d = self.design
        uses: list[Use] = []
        for section, ports in (("inputs", d.inputs), ("outputs", d.outputs)):
            for name, p in ports.items():
                path = (section, name, "format")
                uses.append(Use(path, f"{section[:-1]} {name}", p.format, self._ref(path)))
        for b in d.blocks:
            i = self._index(b.name)
            if i is None:
                continue
            cls = BLOCK_TYPES[b.type]
            for param, fld in cls.PARAMS.items():
                if not isinstance(fld, FormatRef) or param in cls.GAIN_FORMATS:
                    continue
                path = ("blocks", i, param)
                if self.editor.find(path) is not None and b.params.get(param) is not None:
                    uses.append(Use(path, f"{b.name}.{param}", b.params[param], self._ref(path)))
                elif param in cls.IMPLICIT_FORMATS:
                    parent = cls.IMPLICIT_FORMATS[param]
                    fmt, ref = b.params[parent], self._ref(("blocks", i, parent))
                    uses.append(Use(path, f"{b.name}.{param}", fmt, None, implicit=True, follows=ref))
            for port, c in b.inputs.items():
                if c.resize is not None:
                    path = ("blocks", i, "inputs", port, "format")
                    uses.append(Use(path, f"{b.name}.inputs.{port} (resize)", c.resize.format, self._ref(path)))
        return uses

    def param_knobs(self) -> list[Knob]:
        knobs = []
        for b in self.design.blocks:
            if self._index(b.name) is None:
                continue
            cls = BLOCK_TYPES[b.type]
            for param in cls.WORDLENGTH_PARAMS:
                fld = cls.PARAMS[param]
                lo = fld.minimum if isinstance(fld, Integer) and fld.minimum is not None else 1
                value = int(b.params[param])
                knobs.append(
                    Knob(
                        f"{b.name}.{param}",
                        "param",
                        value,
                        block=b.name,
                        param=param,
                        levels=tuple(range(lo, value + 1)),
                    )
                )
        return knobs

    # --- rendering ---------------------------------------------------------------------------------------

    def render(
        self,
        use_formats: Mapping[Use, tuple[str | None, Format]],
        params: Mapping[tuple[str, str], int] | None = None,
        *,
        notes: Mapping[str, str] | None = None,
        header: list[str] | None = None,
    ) -> str:
        """The design text with the given uses set to ``(name, format)`` (name None: written inline).

        ``notes`` (for the proposal) maps a format name, a use label or ``block.param`` to a comment.
        """
        d = self.design
        notes = notes or {}
        ed = YamlEditor(self.text)
        named: dict[str, Format] = {}
        for use, (name, fmt) in use_formats.items():
            value = str(fmt) if name is None else name
            if name is not None:
                if named.setdefault(name, fmt) != fmt:
                    raise ValueError(f"format name '{name}' given two formats, {named[name]} and {fmt}.")
            note = notes.get(use.label)
            if use.implicit:
                ed.add_key(use.block_path, str(use.path[-1]), value, note)
            elif self._scalar(use.path) != value:
                ed.replace(use.path, value)
                if note:
                    ed.comment(use.path, note)
        new_names = [n for n in named if n not in d.formats]
        for name, fmt in named.items():
            if name in d.formats and d.formats[name] != fmt:
                ed.replace(("formats", name), str(fmt))
                if notes.get(name):
                    ed.comment(("formats", name), notes[name])
        if new_names:
            if ed.find(("formats",)) is not None and self.design.formats:
                for name in new_names:
                    ed.add_key(("formats",), name, str(named[name]), notes.get(name))
            else:
                lines = [f"  {n}: {named[n]}" + (f"  # {notes[n]}" if notes.get(n) else "") for n in new_names]
                if ed.find(("formats",)) is not None:
                    raise ValueError("the design's 'formats:' is empty in flow style; write it as a block.")
                ed.append_text("formats:\n" + "\n".join(lines) + "\n")
        for (block, param), value in (params or {}).items():
            i = ed.block_index(block)
            path = ("blocks", i, param)
            key = f"{block}.{param}"
            if ed.find(path) is None:
                ed.add_key(("blocks", i), param, str(value), notes.get(key))
            elif self._scalar(path) != str(value) and ed.find(path).value != str(value):
                ed.replace(path, str(value))
                if notes.get(key):
                    ed.comment(path, notes[key])
        if header:
            ed.header(header)
        return ed.result()

    # --- probing couplings -------------------------------------------------------------------------------

    def _probe(self, changed: tuple[Use, ...]) -> tuple[list[DesignError], Design | None, Graph | None]:
        """The errors (none: valid), the design and the graph when the given uses get a perturbed format each."""
        key = tuple(sorted(u.path for u in changed))
        if key not in self._probe_cache:
            text = self.render({u: (None, _perturbed(u.format)) for u in changed})
            design = parse_design_text(text, self.file)
            try:
                self._probe_cache[key] = ([], design, build_graph(design, self.missions[0]))
            except (DesignError, DesignErrors) as exc:
                self._probe_cache[key] = (design_errors(exc), design, None)
        return self._probe_cache[key]

    def _index(self, name: str) -> int | None:
        """The position of block ``name`` in the design's ``blocks`` list; None for a block of a subsystem, whose
        formats and parameters are written in the subsystem (shared by its instances) and are left as they are."""
        return None if "." in name else self.editor.block_index(name)

    def _uses_of_block(self, name: str) -> list[Use]:
        i = self._index(name)
        if i is None:
            return []
        return [u for u in self.uses if u.path[:2] == ("blocks", i) and u.path[2] != "inputs" and not u.implicit]

    def _uses_of_source(self, src: str) -> list[Use]:
        if "." not in src:
            return [u for u in self.uses if u.path == ("inputs", src, "format")]
        return self._uses_of_block(Ref.parse(src).block)

    def _related(self, err: DesignError, design: Design) -> list[Use]:
        """The uses that an error of a probe is about: both ends of the connection it points at."""
        for b in design.blocks:
            i = self._index(b.name)
            if i is None:
                continue
            for port, c in b.inputs.items():
                if c.loc == err.loc:
                    resize = [u for u in self.uses if u.path == ("blocks", i, "inputs", port, "format")]
                    return self._uses_of_block(b.name) + self._uses_of_source(c.source) + resize
            if err.loc == b.loc or err.loc in b.param_locs.values():
                return self._uses_of_block(b.name)
        for name, p in design.outputs.items():
            if p.source is not None and p.source.loc == err.loc:
                own = [u for u in self.uses if u.path == ("outputs", name, "format")]
                return own + self._uses_of_source(p.source.source)
        return []

    def components(self) -> list[tuple[Use, ...]]:
        """Groups of uses that must change together, found by probing (file order, each use once).

        A group grows from one use: while the changed design has errors, the uses at both ends of each
        failing connection join it. If that stops helping, the group is every use of the same named format.
        """
        comps: list[list[Use]] = []
        seen: set[YPath] = set()
        for u in self.uses:
            if u.path in seen:
                continue
            group = [u]
            errors, design, _ = self._probe(tuple(group))
            while errors:
                new = [v for e in errors for v in self._related(e, design) if v not in group]  # type: ignore[arg-type]
                if not new:
                    group = [
                        v for v in self.uses if v.format == u.format and (v.ref or v.follows) == (u.ref or u.follows)
                    ]
                    break
                group.extend(dict.fromkeys(new))
                errors, design, _ = self._probe(tuple(group))
            # A use already placed elsewhere joins this group: merge the two.
            merged = [c for c in comps if any(v in c for v in group)]
            for c in merged:
                comps.remove(c)
                group = [*c, *(v for v in group if v not in c)]
            comps.append(sorted(group, key=self.uses.index))
            seen.update(v.path for v in group)
        comps.sort(key=lambda c: self.uses.index(c[0]))
        return [tuple(c) for c in comps]

    def valid_group(self, group: tuple[Use, ...]) -> bool:
        return not self._probe(group)[0]

    def signals_of(self, group: tuple[Use, ...]) -> tuple[str, ...]:
        """The signals and state registers whose format follows this group (by probing)."""
        errors, _, g = self._probe(group)
        if errors or g is None:
            return ()
        base = {**self.base_graph.formats, **self.base_graph.state_formats()}
        new = {**g.formats, **g.state_formats()}
        target = _perturbed(group[0].format)
        return tuple(s for s, f in new.items() if f == target and base.get(s) != f)

    # --- knobs ---------------------------------------------------------------------------------------------

    def format_knobs(self, split: bool = True) -> list[Knob]:
        """One knob per coupled group of uses (``split``), or per named format of the design."""
        comps = [c for c in self.components() if self.valid_group(c)]  # an unprobeable group stays as it is
        if not split:
            merged: dict[str, list[Use]] = {}
            singles: list[tuple[Use, ...]] = []
            for c in comps:
                refs = {u.ref for u in c if u.ref is not None}
                if all(u.implicit for u in c):
                    continue
                if refs:
                    key = sorted(refs)[0]
                    merged.setdefault(key, []).extend(c)
                else:
                    singles.append(c)
            comps = [tuple(sorted(v, key=self.uses.index)) for v in merged.values()] + singles
            comps.sort(key=lambda c: self.uses.index(c[0]))
        # Which component keeps a design's format name: the one with most of its uses (first on ties).
        keeper: dict[str, int] = {}
        for name in self.design.formats:
            counts = [sum(1 for u in c if u.ref == name) for c in comps]
            if any(counts):
                keeper[name] = max(range(len(comps)), key=lambda k: (counts[k], -k))
        taken = set(self.design.formats)
        # A signal that follows several groups (an unwritten acc_format follows its block's format) belongs to
        # the most specific one.
        sigs = [self.signals_of(c) for c in comps]
        owner: dict[str, int] = {}
        for k, ss in enumerate(sigs):
            for sig in ss:
                if sig not in owner or len(comps[k]) < len(comps[owner[sig]]):
                    owner[sig] = k
        knobs = []
        for k, c in enumerate(comps):
            refs = [u.ref for u in c if u.ref is not None] + [u.follows for u in c if u.follows is not None]
            origin = refs[0] if refs else None
            if origin is not None and keeper.get(origin) == k:
                name = origin
            else:
                base = origin or _name_from(str(c[0].format))
                name = _unique(f"{base}_{_slug(c[0].label)}", taken)
            taken.add(name)
            f = c[0].format
            knobs.append(
                Knob(
                    name,
                    "format",
                    f,
                    uses=c,
                    signals=tuple(sig for sig in sigs[k] if owner[sig] == k),
                    origin=origin,
                    signed=f.signed,
                    int_bits=f.int_bits,
                )
            )
        return knobs

    def text_for(
        self,
        knobs: list[Knob],
        assignment: Mapping[str, int],
        *,
        notes: Mapping[str, str] | None = None,
        header: list[str] | None = None,
        int_bits: Mapping[str, int] | None = None,
    ) -> str:
        """The design text for one candidate: knob name -> fractional bits (format) or value (parameter)."""
        use_formats: dict[Use, tuple[str | None, Format]] = {}
        params: dict[tuple[str, str], int] = {}
        final: dict[str, Format] = {}
        for kb in knobs:
            level = assignment.get(kb.name, kb.original_level)
            if kb.kind == "param":
                if level != kb.original:
                    params[(kb.block, kb.param)] = level  # type: ignore[index]
                continue
            ib = (int_bits or {}).get(kb.name, kb.int_bits)
            final[kb.name] = Format(kb.signed, ib + level, level)
        # The format each of the design's names ends up with: its keeper's, or unchanged.
        name_fmt = dict(self.design.formats)
        name_fmt.update({n: f for n, f in final.items() if n in self.design.formats})
        for kb in knobs:
            if kb.kind != "format":
                continue
            fmt = final[kb.name]
            if kb.origin is not None and name_fmt.get(kb.origin) == fmt:
                name: str | None = kb.origin  # a split that came back to its origin's format needs no name
            elif kb.origin is None:
                name = None
            else:
                name = kb.name
            for u in kb.uses:
                if u.implicit and name is not None and name == u.follows:
                    continue  # still follows its parent's format: nothing to write
                if name is None and fmt == u.format:
                    continue  # inline and unchanged
                use_formats[u] = (name, fmt)
        return self.render(use_formats, params, notes=notes, header=header)


def _slug(label: str) -> str:
    label = label.replace(".format", "").replace("input ", "").replace("output ", "").replace("_format", "")
    return re.sub(r"[^A-Za-z0-9]+", "_", label).strip("_")


def _name_from(fmt_text: str) -> str:
    return "fmt_" + re.sub(r"[^A-Za-z0-9]+", "_", fmt_text)


def _unique(name: str, taken: set[str]) -> str:
    out, k = name, 2
    while out in taken:
        out = f"{name}{k}"
        k += 1
    return out
