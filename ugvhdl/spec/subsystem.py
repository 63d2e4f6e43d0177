"""Subsystems: named, parameterised groups of blocks, expanded into ordinary blocks when a design is loaded.

A design may define subsystems under ``subsystems:`` (or in a file of their own) and instantiate them in its
``blocks:`` list with ``use:``. Expansion happens on the located YAML tree, before the design is checked: each
instance's blocks become blocks of the design named by their instance path (``nav.kf.x_hat``), its inputs are
bound to the connections of the instance, its outputs to the signals they name, and every ``$name`` in a block's
parameters is replaced by the value the instance gives (or the subsystem's default). So the graph, the schedule,
the models, the Verilog, the VCD and the reports see plain blocks and need nothing of their own, while every
node keeps the file and line it was written at: a mistake inside a subsystem is reported in the subsystem's file.

Only the scoping is checked here (names, inputs, outputs, parameters, ``use:``); the blocks themselves are
checked by :mod:`ugvhdl.spec.design` like any other. The reference for users is docs/design-format.md.
"""

from __future__ import annotations

import copy
import os
import re
from dataclasses import dataclass, field
from typing import Any

from .._read import InputFileError, read_input_file
from ..errors import DesignError, DesignErrors, Location
from ._yaml import Node, parse_yaml
from .rates import EVERY_SAMPLE, MAX_RATE_DIVISOR, Rate, check_rate
from .schema import NAME_PATTERN, NAME_RULE, Context, closest, describe, did_you_mean, one_of, short

__all__ = ["MAX_EXPANDED_BLOCKS", "MAX_NESTING", "UNRESOLVED", "Expansion", "QualifiedName", "expand_subsystems"]

#: The most blocks a design may have once its subsystems are expanded (a few lines of nested instances could
#: otherwise make millions).
MAX_EXPANDED_BLOCKS = 10_000
#: The deepest nesting of instances.
MAX_NESTING = 16
#: The source given to a connection whose subsystem reference is wrong: the mistake is reported already, so the
#: design's own check of connections passes over it.
UNRESOLVED = "__ugvhdl_unresolved__"
_PARAM_REF = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_LOCAL_REF = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)?")
_DOTTED_REF = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_INSTANCE_KEYS = ("name", "use", "inputs", "params", "rate", "phase", "description")
_DEFINITION_KEYS = ("description", "params", "inputs", "outputs", "blocks")
_FILE_KEYS = ("ugvhdl", "subsystem", "subsystems", *_DEFINITION_KEYS)


def _its(noun: str, names: list[str]) -> str:
    """``its input is 'v'`` or ``its inputs are 'a' and 'b'``."""
    return f"its {noun} is '{names[0]}'" if len(names) == 1 else f"its {noun}s are {one_of(names, word='and')}"


class QualifiedName(Node):
    """The name of a block inside a subsystem: its instance path and its own name (``nav.kf.x_hat``), each part
    already checked as a name where it was written (so the design's name rule, which refuses dots, is not
    applied again)."""


@dataclass
class _Definition:
    """A subsystem as written: its mapping, and the file it is in (whose other subsystems ``use:`` can name)."""

    name: str
    node: Node
    file: str  # the file name as messages show it
    library: dict[str, Node]  # the ``subsystems:`` of that file
    key: tuple[str, str]  # (real path of the file, name): for finding a subsystem that contains itself


@dataclass
class _Scope:
    """The design itself (``parent`` None), or one instance of a subsystem."""

    prefix: str  # "" for the design, "nav." or "nav.kf." for an instance
    label: str  # "the design" or "subsystem 'pi'"
    parent: _Scope | None = None
    #: An instance's inputs: name -> the connection bound to it in the parent scope (None: not connected).
    inputs: dict[str, Node | None] = field(default_factory=dict)
    #: Names of this scope's blocks and instances.
    blocks: set[str] = field(default_factory=set)
    instances: dict[str, _Scope] = field(default_factory=dict)
    #: Names that are taken but whose definition failed: references to them are not reported again.
    failed: set[str] = field(default_factory=set)
    #: An instance's outputs: name -> the text node naming the signal inside it.
    outputs: dict[str, Node] = field(default_factory=dict)
    #: In order: ("block", node) for a block of this scope, ("instance", scope) for an instance.
    items: list[tuple[str, Any]] = field(default_factory=list)
    #: Resolved inputs, so that each binding is resolved (and its mistakes reported) once.
    bound: dict[str, tuple[str, Node | None] | None] = field(default_factory=dict)
    #: Inputs whose binding is being resolved (for a loop of connections that never reaches a block).
    pending: set[str] = field(default_factory=set)
    #: The instance's own ``rate``/``phase`` (every sample by default), and where it is written.
    rate: Rate = EVERY_SAMPLE


class _Expander:
    def __init__(self, file: str) -> None:
        self.file = file
        self.errors: list[DesignError] = []
        self.texts: list[str] = []
        self.files: list[str] = []
        self.loaded: dict[str, _Definition | None] = {}  # real path of a subsystem file -> its subsystem
        self.count = 0
        self.too_many = False
        self.design_inputs: set[str] = set()
        self.realpaths: dict[str, str] = {}
        #: The places of the ``$name`` left in place (a parameter unknown or not given): the design's check of
        #: the block would only repeat the mistake there.
        self.quiet: set[Location | None] = set()
        #: The places of the rates whose nesting is reported as too slow (once, not for each block inside).
        self.rates_reported: set[Location | None] = set()

    def error(self, message: str, loc: Location | None) -> None:
        self.errors.append(DesignError(message, loc))

    # --- definitions ----------------------------------------------------------------------------------

    def library(self, node: Node | None, what: str) -> dict[str, Node]:
        """The subsystems defined in a ``subsystems:`` mapping (those with a valid name)."""
        if node is None:
            return {}
        if not isinstance(node.value, dict):
            self.error(f"{what} must be a mapping of subsystem names to subsystems, not {describe(node)}.", node.loc)
            return {}
        out = {}
        for name, dnode in node.value.items():
            if not NAME_PATTERN.fullmatch(name):
                self.error(f"the subsystem name '{name}' is not a name; use {NAME_RULE}.", node.key_locs[name])
                continue
            out[name] = dnode
        return out

    def realpath(self, file: str) -> str:
        if file not in self.realpaths:
            self.realpaths[file] = os.path.realpath(file)
        return self.realpaths[file]

    def load_file(self, use: Node, base: str) -> _Definition | None:
        """The subsystem of the file ``use`` names, relative to the folder of the file ``base`` (read once)."""
        label = os.path.normpath(os.path.join(os.path.dirname(base), use.value))
        real = self.realpath(label)
        if real not in self.loaded:
            self.loaded[real] = self.read_file(use, label, real)
        return self.loaded[real]

    def read_file(self, use: Node, label: str, real: str) -> _Definition | None:
        try:
            text = read_input_file(label, "subsystem file").decode("utf-8")
        except InputFileError as exc:
            self.error(f"'use' names a file that cannot be read: {exc}", use.loc)
            return None
        except UnicodeDecodeError:
            self.error(f"'use' names the file '{label}', which is not UTF-8 text.", use.loc)
            return None
        self.texts.append(text)
        self.files.append(label)
        try:
            root = parse_yaml(text, label, "subsystem file")
        except DesignErrors as exc:
            self.errors += exc.errors
            return None
        if not self.check_file(root, label):
            return None
        lib = self.library(root.value.get("subsystems"), f"'subsystems' of '{label}'")
        return _Definition(root.value["subsystem"].value, root, label, lib, (real, ""))

    def check_file(self, root: Node, label: str) -> bool:
        if not isinstance(root.value, dict):
            self.error(
                f"a subsystem file must be a mapping with 'subsystem' (its name), 'inputs', 'outputs' and "
                f"'blocks', not {describe(root)}.",
                root.loc,
            )
            return False
        ok = True
        version = root.value.get("ugvhdl")
        if version is not None and (isinstance(version.value, bool) or version.value != 1):
            self.error(f"'ugvhdl' must be the schema version 1, not {describe(version)}.", version.loc)
        name = root.value.get("subsystem")
        if name is None:
            self.error("a subsystem file must name its subsystem with 'subsystem: NAME'.", root.loc)
            ok = False
        elif not isinstance(name.value, str) or not NAME_PATTERN.fullmatch(name.value):
            self.error(f"'subsystem' must be a name ({NAME_RULE}), not {describe(name)}.", name.loc)
            ok = False
        self.unknown_keys(root, _FILE_KEYS, "a subsystem file")
        return ok

    def unknown_keys(self, node: Node, keys: tuple[str, ...], what: str) -> None:
        for key in node.value:
            if key not in keys:
                hint = did_you_mean(key, list(keys))
                if hint == ".":
                    hint = f"; its keys are {one_of(list(keys), word='and')}."
                self.error(f"{what} has no key '{key}'{hint}", node.key_locs[key])

    def definition_parts(self, d: _Definition) -> tuple[dict[str, Node | None], list[str], dict[str, Node], Node]:
        """The parameters (name -> default, None when required), inputs, outputs and blocks of a subsystem,
        with the mistakes in them reported (once per definition)."""
        node = d.node
        what = f"subsystem '{d.name}'"
        params: dict[str, Node | None] = {}
        inputs: list[str] = []
        outputs: dict[str, Node] = {}
        blocks = Node([], node.loc)
        if not isinstance(node.value, dict):
            self.error(
                f"{what} must be a mapping with 'inputs', 'outputs' and 'blocks' (and 'params'), not {describe(node)}.",
                node.loc,
            )
            return params, inputs, outputs, blocks
        if d.key[1]:
            self.unknown_keys(node, _DEFINITION_KEYS, what)
        pnode = node.value.get("params")
        if pnode is not None:
            if not isinstance(pnode.value, dict):
                self.error(
                    f"'params' of {what} must map its parameter names to their defaults (nothing for a parameter "
                    f"every instance must give), not {describe(pnode)}.",
                    pnode.loc,
                )
            else:
                for k, v in pnode.value.items():
                    if not NAME_PATTERN.fullmatch(k):
                        self.error(
                            f"the parameter name '{k}' of {what} is not a name; use {NAME_RULE}.", pnode.key_locs[k]
                        )
                        continue
                    params[k] = None if v.value is None else v
        inode = node.value.get("inputs")
        if inode is not None:
            if not isinstance(inode.value, list):
                self.error(f"'inputs' of {what} must be a list of input names, not {describe(inode)}.", inode.loc)
            else:
                for item in inode.value:
                    if not isinstance(item.value, str) or not NAME_PATTERN.fullmatch(item.value):
                        self.error(f"an input of {what} must be a name ({NAME_RULE}), not {describe(item)}.", item.loc)
                    elif item.value in inputs:
                        self.error(f"{what} has the input '{item.value}' twice.", item.loc)
                    else:
                        inputs.append(item.value)
        onode = node.value.get("outputs")
        if onode is None:
            self.error(f"{what} has no 'outputs'; map each output's name to the signal inside it.", node.loc)
        elif isinstance(onode.value, dict) and not onode.value:
            self.error(f"'outputs' of {what} is empty; map each output's name to a signal inside it.", onode.loc)
        elif not isinstance(onode.value, dict):
            self.error(
                f"'outputs' of {what} must map its output names to signals inside it (`out: ctl`), not "
                f"{describe(onode)}.",
                onode.loc,
            )
        else:
            for k, v in onode.value.items():
                if not NAME_PATTERN.fullmatch(k):
                    self.error(f"the output name '{k}' of {what} is not a name; use {NAME_RULE}.", onode.key_locs[k])
                elif not isinstance(v.value, str) or not _LOCAL_REF.fullmatch(v.value):
                    self.error(
                        f"output '{k}' of {what} must name a signal inside it: one of its inputs, a block with one "
                        f"output, or 'block.output'; not {describe(v)}.",
                        v.loc,
                    )
                else:
                    outputs[k] = v
        bnode = node.value.get("blocks")
        if bnode is None:
            self.error(f"{what} has no 'blocks'; give it at least one block.", node.loc)
        elif isinstance(bnode.value, list) and not bnode.value:
            self.error(f"'blocks' of {what} is empty; give it at least one block.", bnode.loc)
        elif not isinstance(bnode.value, list):
            self.error(f"'blocks' of {what} must be a list of blocks, not {describe(bnode)}.", bnode.loc)
        else:
            blocks = bnode
        return params, inputs, outputs, blocks

    # --- scopes -----------------------------------------------------------------------------------------

    def build(self, scope: _Scope, blocks: Node, library: dict[str, Node], file: str, stack: list[_Definition]) -> None:
        """Fill ``scope`` with the blocks and the instances of the list ``blocks``."""
        taken: dict[str, Location] = {}
        for bnode in blocks.value:
            if not isinstance(bnode.value, dict):
                scope.items.append(("block", bnode))
                continue
            nnode = bnode.value.get("name")
            name = nnode.value if nnode is not None and isinstance(nnode.value, str) else None
            if name is not None and NAME_PATTERN.fullmatch(name):
                if scope.parent is None and name in self.design_inputs and "use" in bnode.value:
                    self.error(
                        f"instance name '{name}' is taken by the design's input '{name}'; choose another.", nnode.loc
                    )
                    name = None
                elif name in scope.inputs:
                    self.error(
                        f"the name '{name}' is taken by the input '{name}' of {scope.label}; choose another.",
                        nnode.loc,
                    )
                    name = None
                elif name in taken and ("use" in bnode.value or name in scope.instances):
                    self.error(
                        f"duplicate block name '{name}'; the first block of that name is at line {taken[name].line}.",
                        nnode.loc,
                    )
                    name = None
                else:
                    taken.setdefault(name, nnode.loc)
            elif "use" in bnode.value and nnode is not None:
                self.error(f"the instance name {describe(nnode)} is not a name; use {NAME_RULE}.", nnode.loc)
                name = None
            if "use" not in bnode.value:
                if name is not None:
                    scope.blocks.add(name)
                scope.items.append(("block", bnode))
                self.count += 1
                continue
            self.count += 1  # an instance counts as a block: instances of instances of nothing could be millions too
            if self.count > MAX_EXPANDED_BLOCKS:  # stop expanding: a few nested instances could make millions
                if not self.too_many:
                    self.error(
                        f"the design has more than {MAX_EXPANDED_BLOCKS} blocks once its subsystems are expanded; "
                        "this instance is one too many.",
                        bnode.value["use"].loc,
                    )
                self.too_many = True
                if name is not None:
                    scope.failed.add(name)
                continue
            if nnode is None:
                self.error("an instance of a subsystem is missing the required key 'name'.", bnode.loc)
            child = self.instantiate(scope, bnode, name, library, file, stack)
            if name is None:
                if nnode is not None and isinstance(nnode.value, str) and nnode.value not in scope.blocks:
                    scope.failed.add(nnode.value)  # a name that was refused: what refers to it is not reported
                continue
            if child is None:
                scope.failed.add(name)
            else:
                scope.instances[name] = child
                scope.items.append(("instance", child))

    def instantiate(
        self, scope: _Scope, node: Node, name: str | None, library: dict[str, Node], file: str, stack: list[_Definition]
    ) -> _Scope | None:
        """The scope of one instance (``node`` has ``use:``), its blocks with their parameters substituted."""
        self.unknown_keys(node, _INSTANCE_KEYS, f"instance '{name}'" if name else "an instance")
        use = node.value["use"]
        if not isinstance(use.value, str) or not use.value:
            self.error(
                f"'use' must name a subsystem of this file or a subsystem file such as 'lib/pid.yaml', not "
                f"{describe(use)}.",
                use.loc,
            )
            return None
        if "\0" in use.value:  # no file system takes it (os.path.realpath raised ValueError)
            self.error(
                f"'use' names the file {short(repr(use.value))}, whose name has a NUL character ('\\0'); a file "
                "name cannot contain one.",
                use.loc,
            )
            return None
        if use.value.endswith((".yaml", ".yml")):
            d = self.load_file(use, file)
        elif use.value in library:
            d = _Definition(use.value, library[use.value], file, library, (self.realpath(file), use.value))
        else:
            names = sorted(library)
            hint = did_you_mean(use.value, names)
            if hint == ".":
                hint = (
                    f"; the subsystems of this file are {one_of(names, word='and')}."
                    if names
                    else "; this file defines no subsystems (under 'subsystems:'), and a file name ends in '.yaml'."
                )
            self.error(f"'use' names the unknown subsystem '{use.value}'{hint}", use.loc)
            return None
        if d is None:
            return None
        chain = [s for s in stack if s.key == d.key]
        if chain:
            names = " -> ".join([s.name for s in stack[stack.index(chain[0]) :]] + [d.name])
            self.error(
                f"subsystem '{d.name}' contains itself ({names}); a subsystem cannot be used inside itself.", use.loc
            )
            return None
        if len(stack) >= MAX_NESTING:
            self.error(f"instances nest more than {MAX_NESTING} deep here; flatten some subsystems.", use.loc)
            return None
        params, inputs, outputs, blocks = self.definition_parts(d)
        if name is None:
            return None
        path = scope.prefix + name
        child = _Scope(f"{path}.", f"subsystem '{d.name}'", scope, outputs=outputs)
        label = f"instance '{path}' of subsystem '{d.name}'"
        ctx = Context()
        child.rate = check_rate(node.value.get("rate"), node.value.get("phase"), ctx, label)
        self.errors += ctx.errors
        # the parameters
        values: dict[str, Node] = {}
        pnode = node.value.get("params")
        if pnode is not None and not isinstance(pnode.value, dict):
            self.error(f"'params' of {label} must map parameter names to values, not {describe(pnode)}.", pnode.loc)
            pnode = None
        given = pnode.value if pnode is not None else {}
        for k, v in given.items():
            if k not in params:
                hint = did_you_mean(k, list(params))
                if hint == ".":
                    hint = f"; {_its('parameter', list(params))}." if params else "; it has none."
                self.error(f"subsystem '{d.name}' has no parameter '{k}'{hint}", pnode.key_locs[k])  # type: ignore[union-attr]
            else:
                values[k] = v
        missing = [k for k, default in params.items() if default is None and k not in values]
        for k in missing:
            self.error(
                f"{label} does not give the parameter '{k}', which has no default; set it under 'params'.",
                (pnode.where if pnode is not None else node.loc),
            )
        values = {k: values[k] if k in values else default for k, default in params.items()}  # declared order
        values = {k: v for k, v in values.items() if v is not None}
        declared = list(params)
        # the inputs
        inode = node.value.get("inputs")
        bindings: dict[str, Node] = {}
        if inode is None:
            if inputs:
                self.error(f"{label} has no 'inputs'; connect its inputs {one_of(inputs, word='and')}.", node.loc)
        elif not isinstance(inode.value, dict):
            self.error(f"'inputs' of {label} must map its inputs to signals, not {describe(inode)}.", inode.loc)
        else:
            for k, v in inode.value.items():
                if k not in inputs:
                    guess = closest(k, inputs)
                    hint = (
                        f"; did you mean '{guess}'?"
                        if guess
                        else (f"; {_its('input', inputs)}." if inputs else "; it has none.")
                    )
                    self.error(f"subsystem '{d.name}' has no input '{k}'{hint}", inode.key_locs[k])
                else:
                    bindings[k] = v
            for k in inputs:
                if k not in bindings:
                    self.error(f"input '{k}' of {label} is not connected.", inode.where)
        child.inputs = {k: bindings.get(k) for k in inputs}
        # the blocks, each a copy with its parameters substituted
        body = Node([self.substitute(b, values, declared, d) for b in blocks.value], blocks.loc)
        self.build(child, body, d.library, d.file, [*stack, d])
        return child

    def substitute(
        self, node: Node, values: dict[str, Node], declared: list[str], d: _Definition, top: bool = True
    ) -> Node:
        """A copy of a block's node with each ``$name`` parameter replaced by its value (the value keeps the
        place it was written, so that a wrong value is reported where it was given)."""
        if isinstance(node.value, dict):
            out = copy.copy(node)
            out.value = {
                k: (v if top and k in ("name", "inputs", "use") else self.substitute(v, values, declared, d, False))
                for k, v in node.value.items()
            }
            return out
        if isinstance(node.value, list):
            out = copy.copy(node)
            out.value = [self.substitute(v, values, declared, d, False) for v in node.value]
            return out
        if isinstance(node.value, str):
            m = _PARAM_REF.fullmatch(node.value)
            if m is not None:
                name = m.group(1)
                if name not in declared:
                    hint = did_you_mean(name, declared)
                    if hint == ".":
                        hint = (
                            f"; {_its('parameter', declared)}."
                            if declared
                            else "; declare it under 'params' of the subsystem."
                        )
                    self.error(f"'${name}' is not a parameter of subsystem '{d.name}'{hint}", node.loc)
                    self.quiet |= {node.loc, node.key_loc}
                    return node
                if name not in values:
                    self.quiet |= {node.loc, node.key_loc}  # a parameter without a value: reported at the instance
                    return node
                value = copy.deepcopy(values[name])
                value.key_loc = node.key_loc
                return value
        return node

    # --- references -----------------------------------------------------------------------------------

    def resolve(
        self, scope: _Scope, ref: Node, what: str, seen: frozenset = frozenset()
    ) -> tuple[str, Node | None] | None:
        """The design-wide source of the signal ``ref`` names in ``scope`` and the connection that resizes it,
        if any (None: a mistake, reported)."""
        text = ref.value
        if not isinstance(text, str) or not _DOTTED_REF.fullmatch(text):
            return (text, None)  # a misspelt signal: the design's check reports it
        head, dot, port = text.partition(".")
        if not _LOCAL_REF.fullmatch(text) and (scope.parent is not None or head in scope.instances):
            inside = f", which is inside the instance '{head}'" if head in scope.instances else ""
            self.error(
                f"{what} is connected to '{text}'{inside}; a signal of {scope.label} is one of its "
                "inputs, a block's name (a block with one output), 'block.output' or 'instance.output'.",
                ref.loc,
            )
            return None
        if scope.parent is not None and head in scope.inputs:
            if dot:
                self.error(
                    f"{what} is connected to '{text}', but '{head}' is an input of {scope.label}; connect it as "
                    f"'{head}'.",
                    ref.loc,
                )
                return None
            if head in scope.pending:  # back where it started, through outputs of instances that pass inputs on
                self.error(
                    f"input '{head}' of {scope.label} is connected to itself, through outputs that pass inputs "
                    "on with no block between.",
                    ref.loc,
                )
                return None
            if head not in scope.bound:
                binding = scope.inputs[head]
                scope.bound[head] = None
                scope.pending.add(head)
                if binding is not None and isinstance(binding.value, dict) and "from" not in binding.value:
                    self.error(
                        f"the connection of input '{head}' of {scope.label} is missing the required key 'from'.",
                        binding.loc,
                    )
                elif binding is not None:
                    scope.bound[head] = self.connection(scope.parent, binding, f"input '{head}' of {scope.label}", seen)
                scope.pending.discard(head)
            return scope.bound[head]
        if head in scope.blocks:
            return (scope.prefix + text, None)
        if head in scope.instances:
            inst = scope.instances[head]
            outs = list(inst.outputs)
            shown = [f"{head}.{o}" for o in outs]
            if not dot:
                if len(outs) != 1:
                    self.error(
                        f"{what} is connected to the instance '{head}' of {inst.label}, which has several outputs; "
                        f"name one: {one_of(shown)}.",
                        ref.loc,
                    )
                    return None
                port = outs[0]
            if port not in inst.outputs:
                guess = closest(port, outs)
                hint = (
                    f"; did you mean '{head}.{guess}'?" if guess else (f"; {_its('output', shown)}." if outs else ".")
                )
                self.error(f"{what} is connected to '{text}', but {inst.label} has no output '{port}'{hint}", ref.loc)
                return None
            key = (id(inst), port)
            if key in seen:
                self.error(
                    f"output '{port}' of {inst.label} passes its own value back to itself.", inst.outputs[port].loc
                )
                return None
            return self.resolve(inst, inst.outputs[port], f"output '{port}' of {inst.label}", seen | {key})
        if head in scope.failed:
            return None
        if scope.parent is None:
            return (text, None)  # a design input, or a mistake that the design's check reports
        names = sorted(set(scope.inputs) | scope.blocks | set(scope.instances))
        hint = did_you_mean(text, names)
        if head in self.design_inputs:
            hint = (
                f"; a subsystem sees only its own inputs: add '{head}' to the 'inputs' of {scope.label} and connect "
                "it where the subsystem is used."
            )
        elif hint == ".":
            hint = (
                f"; inside {scope.label} a signal is one of its inputs {one_of(list(scope.inputs), word='and')}, "
                "a block's name (a block with one output) or 'block.output'."
                if scope.inputs
                else f"; inside {scope.label} a signal is a block's name (a block with one output) or 'block.output'."
            )
        self.error(f"{what} is connected to '{text}', which is not a signal of {scope.label}{hint}", ref.loc)
        return None

    def connection(
        self, scope: _Scope, node: Node, what: str, seen: frozenset = frozenset()
    ) -> tuple[str, Node | None] | None:
        """Resolve a connection (a signal's name, or a mapping with 'from' and a resize)."""
        if isinstance(node.value, dict):
            src = node.value.get("from")
            if src is None:
                return ("", node)  # the design's check reports the missing 'from' at the block's connection
            r = self.resolve(scope, src, what, seen)
            if r is None:
                return None
            if r[1] is not None:
                verb, done = _mapping_words(node), _mapping_words(r[1], past=True)
                advice = "resize it in one place" if (verb, done) == ("resizes", "resized") else "write one mapping"
                self.error(
                    f"{what} {verb} a signal that is {done} already where it is bound (line {r[1].loc.line} of "
                    f"'{r[1].loc.file}'); {advice}.",
                    node.loc,
                )
                return None
            return (r[0], node)
        return self.resolve(scope, node, what, seen)

    def rewrite(self, scope: _Scope, node: Node, what: str) -> Node:
        """The connection ``node`` of ``scope`` with its source made design-wide."""
        r = self.connection(scope, node, what)
        if r is None:
            return Node(UNRESOLVED, node.loc, key_loc=node.key_loc, text=UNRESOLVED)
        source, resize = r
        src_loc = node.value["from"].loc if isinstance(node.value, dict) and "from" in node.value else node.loc
        src = Node(source, src_loc, text=source)
        if resize is None:
            src.key_loc = node.key_loc
            return src
        if not source:
            return node  # a resize without 'from': the design's check reports it
        out = copy.copy(resize)
        out.value = {**resize.value, "from": src}
        out.loc, out.key_loc = node.loc, node.key_loc
        src.key_loc = resize.value["from"].key_loc if "from" in resize.value else None
        return out

    def flatten(self, scope: _Scope) -> list[Node]:
        """The blocks of ``scope`` and its instances, in order, named by their paths and connected design-wide."""
        out: list[Node] = []
        for kind, item in scope.items:
            if kind == "instance":
                out += self.flatten(item)
                continue
            bnode: Node = item
            if not isinstance(bnode.value, dict):
                out.append(bnode)
                continue
            b = dict(bnode.value)
            nnode = b.get("name")
            name = nnode.value if nnode is not None and isinstance(nnode.value, str) else "?"
            if scope.parent is not None and nnode is not None and isinstance(nnode.value, str):
                if NAME_PATTERN.fullmatch(nnode.value):  # else the design's check reports it at its place
                    b["name"] = QualifiedName(
                        scope.prefix + nnode.value, nnode.loc, key_loc=nnode.key_loc, text=scope.prefix + nnode.value
                    )
                    name = scope.prefix + name
            self.nest_rate(scope, b, name)
            inode = b.get("inputs")
            if inode is not None and isinstance(inode.value, dict):
                new = copy.copy(inode)
                new.value = {
                    k: self.rewrite(scope, v, f"input '{k}' of block '{name}'") for k, v in inode.value.items()
                }
                b["inputs"] = new
            copied = copy.copy(bnode)
            copied.value = b
            out.append(copied)
        return out

    def nest_rate(self, scope: _Scope, b: dict[str, Node], name: str) -> None:
        """Write the rate a block of an instance computes at into the block: its own (if any) within its
        instances' (``Rate.within``, the outermost first), located at the innermost instance's ``rate``. A
        block's own rate that is wrong is left for the design's check to report."""
        chain: list[_Scope] = []
        s: _Scope | None = scope
        while s is not None:
            chain.append(s)
            s = s.parent
        outer, where = EVERY_SAMPLE, ""
        for s in reversed(chain):
            if s.rate.multirate:
                what = f"instance '{s.prefix[:-1]}'"
                nested = self.nested_rate(s.rate, outer, what, where)
                if nested is None:
                    return
                outer, where = nested, what
        if not outer.multirate:
            return
        ctx = Context()
        own = check_rate(b.get("rate"), b.get("phase"), ctx, f"block '{name}'")
        if ctx.errors:
            return
        rate = self.nested_rate(own, outer, f"block '{name}'", where) if own.multirate else outer
        if rate is None:
            return
        loc = own.loc if own.multirate and own.loc is not None else outer.loc
        assert loc is not None
        b["rate"] = Node(f"1/{rate.every}", loc)
        b["phase"] = Node(rate.phase, loc)

    def nested_rate(self, inner: Rate, outer: Rate, what: str, where: str) -> Rate | None:
        """``inner`` (the rate of ``what``) within ``outer`` (the rate of the instance ``where``), or None after
        reporting (once, at ``inner``'s place) a product beyond the hardware's sample counter."""
        if not outer.multirate:
            return inner
        every = inner.every * outer.every
        if every <= MAX_RATE_DIVISOR:
            return inner.within(outer)
        if inner.loc not in self.rates_reported:
            self.rates_reported.add(inner.loc)
            self.error(
                f"{what} at {inner.text()} within {where} at {outer.text()} would compute at rate 1/{every}, but "
                f"k may be at most {MAX_RATE_DIVISOR} (the hardware's sample counter has at most 16 bits).",
                inner.loc,
            )
        return None


@dataclass
class Expansion:
    """A design with its subsystems expanded, and what the expansion found."""

    root: Node
    errors: list[DesignError] = field(default_factory=list)
    #: The subsystem files read, as messages name them, and their texts (for the design's digest).
    files: list[str] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    #: Places where the design's own checks would only repeat a mistake reported here (a ``$name`` that is no
    #: parameter, or one without a value).
    repeated: set[Location] = field(default_factory=set)


def expand_subsystems(root: Node, file: str) -> Expansion:
    """The design ``root`` (read from ``file``) with its subsystems expanded into blocks.

    A design without ``subsystems:`` and without ``use:`` comes back as it is. A connection whose reference is
    wrong gets the source :data:`UNRESOLVED`, which the design's check passes over (its mistake is reported).
    """
    if not isinstance(root.value, dict):
        return Expansion(root)
    blocks = root.value.get("blocks")
    defs = root.value.get("subsystems")
    uses = (
        isinstance(blocks.value, list) and any(isinstance(b.value, dict) and "use" in b.value for b in blocks.value)
        if blocks is not None
        else False
    )
    if defs is None and not uses:
        return Expansion(root)
    ex = _Expander(file)
    inputs = root.value.get("inputs")
    ex.design_inputs = set(inputs.value) if inputs is not None and isinstance(inputs.value, dict) else set()
    library = ex.library(defs, "'subsystems'")
    top = _Scope("", "the design")
    if blocks is not None and isinstance(blocks.value, list):
        ex.build(top, blocks, library, file, [])
    # a definition that no instance uses is still checked
    for name, dnode in library.items():
        d = _Definition(name, dnode, file, library, (os.path.realpath(file), name))
        ex.definition_parts(d)
    new = dict(root.value)
    new.pop("subsystems", None)
    if blocks is not None and isinstance(blocks.value, list):
        new["blocks"] = Node(ex.flatten(top), blocks.loc, key_loc=blocks.key_loc)
    outputs = new.get("outputs")
    if outputs is not None and isinstance(outputs.value, dict):
        onew = copy.copy(outputs)
        onew.value = {}
        for k, p in outputs.value.items():
            if isinstance(p.value, dict) and "from" in p.value:
                pn = copy.copy(p)
                pn.value = {**p.value, "from": ex.rewrite(top, p.value["from"], f"output '{k}'")}
                onew.value[k] = pn
            else:
                onew.value[k] = p
        new["outputs"] = onew
    out = copy.copy(root)
    out.value = new
    out.key_locs = {k: v for k, v in root.key_locs.items() if k != "subsystems"}
    unique: dict[tuple[Any, str], DesignError] = {}
    for e in ex.errors:
        unique.setdefault((e.loc, e.message), e)
    return Expansion(out, list(unique.values()), ex.files, ex.texts, {loc for loc in ex.quiet if loc is not None})


def _mapping_words(node: Node, past: bool = False) -> str:
    """What a connection's mapping does to its signal: 'resizes', 'gives a transition to', or both (past:
    'resized', 'given a transition')."""
    keys = set(node.value) if isinstance(node.value, dict) else set()
    words = []
    if keys & {"format", "rounding", "overflow"}:
        words.append("resized" if past else "resizes")
    if "transition" in keys:
        words.append("given a transition" if past else "gives a transition to")
    return " and ".join(words) or ("resized" if past else "resizes")
