"""YAML loading that keeps the file:line:col of every value.

PyYAML's safe composer gives a node tree with positions; we turn it into :class:`Node` objects so that every
later check can point back at the user's text. Only plain data comes out: mappings, lists, text, numbers,
booleans and nothing. Tags that would make anything else (``!!python/object``, ``!!binary``, ``!!set``, local
``!tags``) are errors, and so are aliases (``*name``), which would let a small file expand into a huge one.
The events come from libyaml when it is there and reads the text as PyYAML does (the same nodes, several times
faster); otherwise, and for every mistake, from PyYAML's own parser, whose messages are the ones reported.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .._read import InputFileError, read_input_file
from ..errors import DesignError, DesignErrors, Location

__all__ = ["Node", "load_yaml", "parse_yaml"]


@dataclass
class Node:
    """A YAML value with its location.

    ``loc`` is where the value starts; ``key_loc`` is where the key that holds it starts (``None`` for the
    document and for list items), so that a missing entry can be reported at the key of its mapping.
    Mappings keep the location of each of their keys in ``key_locs``. ``text`` is the source text of a
    scalar as written (without quotes), for messages that quote the user; ``quoted`` says it had quotes.
    """

    value: Any  # dict[str, Node] | list[Node] | str | int | float | bool | None
    loc: Location
    key_locs: dict[str, Location] = field(default_factory=dict)
    key_loc: Location | None = None
    text: str | None = None
    quoted: bool = False
    #: For text: where each of its lines starts in the file, (line, column) counting from 1, so that a
    #: position inside the text (an expression of an ``expr`` block) can be reported; ``None`` where the
    #: text's lines do not map onto the file's (a folded or a multi-line flow scalar).
    line_starts: list[tuple[int, int]] | None = None

    def text_loc(self, line: int, col: int) -> Location:
        """The file position of line ``line`` (from 1), column ``col`` (from 0, in characters) of the text."""
        if self.line_starts is None or not 1 <= line <= len(self.line_starts):
            return self.loc
        fline, fcol = self.line_starts[line - 1]
        return Location(self.loc.file, fline, fcol + col)

    @property
    def kind(self) -> str:
        if isinstance(self.value, dict):
            return "mapping"
        if isinstance(self.value, list):
            return "list"
        return "scalar"

    @property
    def where(self) -> Location:
        """The place to report a mistake in this value as a whole: its key if it has one, else itself."""
        return self.key_loc or self.loc

    def plain(self) -> Any:
        """The value without locations (for JSON dumps and comparisons)."""
        if isinstance(self.value, dict):
            return {k: v.plain() for k, v in self.value.items()}
        if isinstance(self.value, list):
            return [v.plain() for v in self.value]
        return self.value


def _loc(mark: yaml.Mark, file: str) -> Location:
    return Location(file, mark.line + 1, mark.column + 1)


_CORE = "tag:yaml.org,2002:"
#: Tags whose values are plain data.
_PLAIN_TAGS = {_CORE + t for t in ("str", "int", "float", "bool", "null")}
#: Tags that PyYAML's YAML 1.1 resolver gives to some plain scalars by itself; such values stay text.
_IMPLICIT_TEXT_TAGS = {_CORE + t for t in ("timestamp", "merge", "value")}
#: YAML 1.1 reads these plain scalars as numbers that few people mean: 017 is octal 15, 1:30 is 90.
_SURPRISING_NUMBER = re.compile(r"[-+]?(0[0-7_]*[0-7]|[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?)")


class _AliasError(Exception):
    def __init__(self, mark: yaml.Mark) -> None:
        self.mark = mark


class _NoAliases(yaml.composer.Composer):
    """PyYAML's composer, refusing aliases before they are composed (so no expansion ever happens)."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            raise _AliasError(self.peek_event().start_mark)
        return super().compose_node(parent, index)


class _Loader(_NoAliases, yaml.SafeLoader):
    """The safe loader of PyYAML, all in Python: its messages are the ones reported."""


try:
    from yaml._yaml import CParser as _CParser
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    _CParser = None

if _CParser is not None:

    class _FastLoader(_NoAliases, yaml.resolver.Resolver, _CParser):  # type: ignore[misc, valid-type]
        """The same composer and resolver on the events of libyaml's parser: the same nodes and marks, about six
        times faster (a design of thousands of numbers took seconds)."""

        def __init__(self, text: str) -> None:
            _CParser.__init__(self, text)
            yaml.composer.Composer.__init__(self)
            yaml.resolver.Resolver.__init__(self)


#: Characters that libyaml reads otherwise than PyYAML: it takes tabs where PyYAML refuses them and 'a?b' in a
#: flow as one scalar, and counts columns otherwise after a byte order mark or a Unicode line break.
_NOT_FAST = re.compile("[\t?\x85\u2028\u2029\ufeff]")


def _fast_compose(text: str) -> tuple[bool, Any]:
    """(True, the node tree) if libyaml reads ``text``; (False, None) if it is not there or finds a mistake,
    which PyYAML's own parser then reports in its words."""
    if _CParser is None or _NOT_FAST.search(text) or yaml.reader.Reader.NON_PRINTABLE.search(text):
        return False, None
    loader = _FastLoader(text)
    try:
        root = loader.get_single_node()
    except (yaml.YAMLError, _AliasError, RecursionError, UnicodeError):
        return False, None
    finally:
        loader.dispose()
    stack = [root] if root is not None else []
    while stack:  # libyaml places an empty value ('{a: , b: 1}') at the next token, PyYAML after the ':'
        n = stack.pop()
        if isinstance(n, yaml.ScalarNode):
            if n.value == "" and not n.style:
                return False, None
        elif isinstance(n, yaml.SequenceNode):
            stack.extend(n.value)
        else:
            stack.extend(v for kv in n.value for v in kv)
    return True, root


def _tag_text(tag: str) -> str:
    return "!!" + tag.removeprefix(_CORE) if tag.startswith(_CORE) else tag


class _Converter:
    def __init__(self, file: str, lines: list[str] | None = None) -> None:
        self.file = file
        self.lines = lines or []
        self.errors: list[DesignError] = []
        self.resolver = yaml.resolver.Resolver()
        self.constructor = yaml.constructor.SafeConstructor()

    def error(self, message: str, loc: Location) -> None:
        self.errors.append(DesignError(message, loc))

    def _implicit_tag(self, node: yaml.ScalarNode) -> str:
        return self.resolver.resolve(yaml.ScalarNode, node.value, (True, False))

    def scalar(self, node: yaml.ScalarNode, loc: Location) -> Node:
        text, quoted = node.value, bool(node.style)  # plain: None from PyYAML, "" from libyaml
        tag = node.tag
        if tag in _IMPLICIT_TEXT_TAGS and not quoted and self._implicit_tag(node) == tag:
            return Node(text, loc, text=text)  # a date, '<<' or '=' written as plain text is just text
        if tag not in _PLAIN_TAGS:
            self.error(f"the tag '{_tag_text(tag)}' is not allowed; a design file holds plain data only.", loc)
            return Node(None, loc, text=text)
        if not quoted and tag in (_CORE + "int", _CORE + "float") and _SURPRISING_NUMBER.fullmatch(text):
            self.error(
                f"YAML 1.1 reads {text} as a number other than the one it seems to say; write it without "
                "leading zeros or colons, or quote it if it is text.",
                loc,
            )
            return Node(None, loc, text=text)
        try:
            value = self.constructor.construct_object(node, deep=True)
        except (ValueError, KeyError, yaml.YAMLError):  # PyYAML raises ValueError/KeyError for e.g. '!!float abc'
            self.error(f"'{text}' cannot be read as {_tag_text(tag)}.", loc)
            return Node(None, loc, text=text)
        out = Node(value, loc, text=text, quoted=quoted)
        if isinstance(value, str):
            out.line_starts = self._line_starts(node, value)
        return out

    def _line_starts(self, node: yaml.ScalarNode, value: str) -> list[tuple[int, int]] | None:
        """Where each line of a text starts in the file: a literal block (``|``) keeps its lines, each
        indented; a one-line scalar starts at its node (after the quote)."""
        start = node.start_mark
        if node.style == "|":
            out = []
            for i, vline in enumerate(value.split("\n")):
                row = start.line + 1 + i
                fline = self.lines[row] if row < len(self.lines) else ""
                indent = len(fline) - len(vline) if vline and fline.endswith(vline) else len(fline)
                out.append((row + 1, indent + 1))
            return out
        if "\n" in value or node.end_mark.line != start.line:
            return None
        return [(start.line + 1, start.column + 1 + (1 if node.style in ("'", '"') else 0))]

    def convert(self, node: yaml.Node) -> Node:
        loc = _loc(node.start_mark, self.file)
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node, loc)
        if isinstance(node, yaml.SequenceNode):
            if node.tag != _CORE + "seq":
                self.error(f"the tag '{_tag_text(node.tag)}' is not allowed; a design file holds plain data only.", loc)
            return Node([self.convert(item) for item in node.value], loc)
        assert isinstance(node, yaml.MappingNode)
        if node.tag != _CORE + "map":
            self.error(f"the tag '{_tag_text(node.tag)}' is not allowed; a design file holds plain data only.", loc)
        out: dict[str, Node] = {}
        key_locs: dict[str, Location] = {}
        for key_node, value_node in node.value:
            kloc = _loc(key_node.start_mark, self.file)
            if not isinstance(key_node, yaml.ScalarNode):
                self.error("a key must be a plain name, not a list or a mapping.", kloc)
                continue
            key = key_node.value  # the key as written: 'yes' stays 'yes', '~' stays '~'
            if key in out:
                self.error(f"duplicate key '{key}'; it was first given at line {key_locs[key].line}.", kloc)
                continue
            child = self.convert(value_node)
            child.key_loc = kloc
            out[key] = child
            key_locs[key] = kloc
        return Node(out, loc, key_locs)


def _syntax_error(exc: yaml.MarkedYAMLError, file: str) -> DesignError:
    mark = exc.problem_mark or exc.context_mark
    loc = _loc(mark, file) if mark is not None else Location(file, 1, 1)
    problem = (exc.problem or "it cannot be parsed").rstrip(".")
    if "'\\t'" in problem:
        return DesignError("invalid YAML: a tab character; YAML indents with spaces only.", loc)
    if "another document" in problem:
        return DesignError("invalid YAML: a second document ('---'); a design file holds one.", loc)
    context = ""
    if exc.context and exc.context_mark is not None and exc.context_mark is not mark:
        cm = exc.context_mark
        context = f" ({exc.context} at line {cm.line + 1}, column {cm.column + 1})"
    return DesignError(f"invalid YAML: {problem}{context}.", loc)


def parse_yaml(text: str, file: str, what: str = "design file") -> Node:
    """Parse YAML text into located nodes, raising :class:`DesignErrors` for any mistake in it (``what``
    names the file in messages: "the subsystem file is empty.")."""
    loader = None
    try:
        fast, root = _fast_compose(text)
        if not fast:
            loader = _Loader(text)  # the reader checks every character here
            root = loader.get_single_node()
    except _AliasError as exc:
        raise DesignErrors(
            [
                DesignError(
                    "aliases ('*name') are not allowed in a design file; write the value out.", _loc(exc.mark, file)
                )
            ]
        ) from None
    except yaml.MarkedYAMLError as exc:
        raise DesignErrors([_syntax_error(exc, file)]) from None
    except yaml.reader.ReaderError as exc:
        before = text[: exc.position]
        loc = Location(file, before.count("\n") + 1, exc.position - (before.rfind("\n") + 1) + 1)
        raise DesignErrors(
            [DesignError(f"the character U+{exc.character:04X} is not allowed in a YAML file.", loc)]
        ) from None
    except yaml.YAMLError as exc:  # pragma: no cover - PyYAML marks its other errors
        raise DesignErrors([DesignError(f"invalid YAML: {exc}.", Location(file, 1, 1))]) from None
    except RecursionError:
        raise DesignErrors(
            [DesignError(f"the {what} nests lists or mappings too deeply.", Location(file, 1, 1))]
        ) from None
    finally:
        if loader is not None:
            loader.dispose()
    if root is None:
        raise DesignErrors([DesignError(f"the {what} is empty.", Location(file, 1, 1))])
    conv = _Converter(file, text.splitlines())
    try:
        tree = conv.convert(root)
    except RecursionError:
        raise DesignErrors(
            [DesignError(f"the {what} nests lists or mappings too deeply.", Location(file, 1, 1))]
        ) from None
    if conv.errors:
        raise DesignErrors(conv.errors)
    return tree


def read_design_text(path: Path | str) -> str:
    """The text of a design file, or :class:`DesignErrors` saying why it cannot be read."""
    p = Path(path)
    try:
        data = read_input_file(p, "design file")  # a regular file of at most 10 MB (not a FIFO, not /dev/zero)
    except InputFileError as exc:
        raise DesignErrors([DesignError(str(exc), None)]) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[: exc.start]
        line = before.count(b"\n") + 1
        col = exc.start - (before.rfind(b"\n") + 1) + 1
        raise DesignErrors(
            [DesignError("the design file is not UTF-8 text: this byte cannot be read.", Location(str(p), line, col))]
        ) from None


def load_yaml(path: Path | str) -> Node:
    """Read and parse a design file; locations name the file as the user gave it."""
    return parse_yaml(read_design_text(path), str(path))
