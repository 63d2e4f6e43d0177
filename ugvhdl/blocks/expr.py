"""``expr`` blocks: a controller written as assignments over named inputs, parameters and state.

The assignments (``do:``, a literal block ``|`` of lines ``name = expression``) are read with Python's ``ast``
and translated into ops of the block's :class:`~ugvhdl.ops.Datapath`, never evaluated, so the float model, the
bit-true model and the hardware all follow from them as from any block. The grammar (docs/design-format.md):

* names: the block's inputs, its ``params`` (constants, each quantised into its format), its ``state``
  registers (their value at the start of the sample) and the results of earlier lines;
* literals: numbers that are exact in binary (``3``, ``0.5``, ``-0.25``); any other constant (``0.1``) must be
  a named parameter, so that its format and quantisation are written down;
* ``+ - *`` and unary minus at full precision (an add is one bit wider, a product the sum of the widths);
  ``x << n`` and ``x >> n`` by a whole-number literal are ``x * 2**n`` and ``x * 2**-n`` exactly (the binary
  point moves; no bit is lost);
* comparisons ``< <= == != > >=`` (one-bit results; not chained), ``and``, ``or``, ``not`` on one-bit values;
* ``select(c, a, b)`` and ``a if c else b``, ``abs(x)``, ``min(a, b)``, ``max(a, b)``, ``clamp(x, lo, hi)``:
  values of different formats are first widened, without loss, to the smallest format that holds them all;
* ``resize(x, FORMAT, rounding, overflow)``: the only loss of information besides the outputs' formats.
  FORMAT is a name from ``formats:`` or written out (``s32.16``); rounding is ``truncate`` (default),
  ``round`` or ``convergent``, overflow ``wrap`` (default) or ``saturate``.

An assignment to a state is its next value (written once per sample); the state's name then reads the value
at the start of the sample everywhere, so reading it after its update is refused as ambiguous. Resizes, clamps
and output formats that can overflow count overflow events under ``block.name`` (the assigned name).
"""

from __future__ import annotations

import ast
import dataclasses
import keyword
import re
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from ..errors import DesignError, DesignErrors, DesignNote, DesignWarning, Location
from ..fixed import Format, Overflow, Rounding
from ..ops import BIT, Datapath, Val, clamp, select
from ..ops.graph import SOURCES
from ..spec._yaml import Node
from ..spec.design import BlockSpec, Design, MissionSpec
from ..spec.schema import (
    INVALID,
    NAME_PATTERN,
    Choice,
    Context,
    Field,
    FormatRef,
    Integer,
    Number,
    Record,
    check_format_text,
    closest,
    describe,
    did_you_mean,
    one_of,
    short,
)
from ._base import Block, auto_gain_format
from ._kalman import steady_state_gain

__all__ = ["ExprBlock", "Program"]

#: The functions of the grammar and their numbers of arguments.
FUNCTIONS: dict[str, tuple[int, int, str]] = {
    "abs": (1, 1, "a value"),
    "clamp": (3, 3, "a value, its lower and its upper limit"),
    "max": (2, 2, "two values"),
    "min": (2, 2, "two values"),
    "resize": (2, 4, "a value, a format, and optionally the rounding and the overflow mode"),
    "select": (3, 3, "a one-bit condition and two values"),
}
#: Deepest nesting of an expression, and the widest value it may grow to before a resize (bits): beyond them a
#: design is a mistake or an attack, not a controller.
MAX_NESTING = 100
MAX_RESULT_WIDTH = 256
ROUNDINGS = [r.value for r in Rounding]
OVERFLOWS = [o.value for o in Overflow]
#: Names that a port, parameter or state may not take: they mean something in the expressions.
RESERVED = frozenset(FUNCTIONS) | frozenset(ROUNDINGS) | frozenset(OVERFLOWS)

# A format written out (s32.16) is not Python: before parsing, its '.' becomes this letter (one character, a
# valid identifier letter), so the format reads as one name and every column stays where it was.
_MARK = "ǂ"
_FORMAT_LITERAL = re.compile(r"(?<![A-Za-z0-9_.])([su][0-9]+)\.([0-9]+)(?![A-Za-z0-9_.])", re.ASCII)

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*"}
_CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Eq: "==", ast.NotEq: "!=", ast.Gt: ">", ast.GtE: ">="}
_REFUSED_BINOPS = {
    ast.Div: "'/' is not supported: a quotient has no exact fixed-point format; multiply by a parameter "
    "(x * k with k: 0.1 in 'params') or shift by a constant (x >> 3)",
    ast.FloorDiv: "'//' is not supported; shift by a constant (x >> 3) or multiply by a parameter",
    ast.Mod: "'%' is not supported in an expression",
    ast.Pow: "'**' is not supported; write the product out (x * x)",
    ast.MatMult: "'@' is not supported in an expression",
    ast.BitAnd: "'&' is not supported; use 'and' on one-bit values",
    ast.BitOr: "'|' is not supported; use 'or' on one-bit values",
    ast.BitXor: "'^' is not supported; use 'select', 'and', 'or' and 'not'",
}
_SYNTAX_NAMES = {
    ast.Attribute: "attribute access ('a.b') is",
    ast.Subscript: "subscripts ('a[i]') are",
    ast.Lambda: "lambda is",
    ast.Dict: "dictionaries are",
    ast.Set: "sets are",
    ast.List: "lists are",
    ast.Tuple: "tuples are",
    ast.ListComp: "comprehensions are",
    ast.SetComp: "comprehensions are",
    ast.DictComp: "comprehensions are",
    ast.GeneratorExp: "comprehensions are",
    ast.JoinedStr: "text is",
    ast.NamedExpr: "':=' is",
    ast.Starred: "'*' is",
    ast.Slice: "slices are",
}


def widen(v: Val, fmt: Format) -> Val:
    """``v`` in ``fmt``, which holds it exactly (no rounding, no overflow)."""
    if v.op.kind == "const" and fmt != v.format:
        return v.dp.const(v.op.attrs["raw"] << (fmt.frac - v.format.frac), fmt, real=v.op.attrs["real"])
    return v.resize(fmt, Rounding.TRUNCATE, Overflow.WRAP)


def _consts(*vals: Val) -> bool:
    return all(v.op.kind == "const" for v in vals)


def arith(kind: str, a: Val, b: Val | None = None, n: int = 0) -> Val:
    """``a + b``, ``a - b``, ``a * b``, ``-a`` or ``a * 2**n`` at full precision; of constants, the constant
    itself (in the same format, so nothing changes but that no hardware computes it: ``-(pi << 1)``)."""
    if kind == "neg":
        if not _consts(a):
            return -a
        return a.dp.const(-a.op.attrs["raw"], a.format.neg_result(), real=-a.op.attrs["real"])
    if kind == "shift":
        if not _consts(a):
            return a.shift(n)
        return a.dp.const(a.op.attrs["raw"], a.format.shift_result(n), real=a.op.attrs["real"] * 2.0**n)
    assert b is not None
    if not _consts(a, b):
        return a + b if kind == "add" else a - b if kind == "sub" else a * b
    ra, rb, xa, xb = a.op.attrs["raw"], b.op.attrs["raw"], a.op.attrs["real"], b.op.attrs["real"]
    if kind == "mul":
        return a.dp.const(ra * rb, a.format.mul_result(b.format), real=xa * xb)
    fmt = a.format.add_result(b.format) if kind == "add" else a.format.sub_result(b.format)
    ra, rb = ra << (fmt.frac - a.format.frac), rb << (fmt.frac - b.format.frac)
    if kind == "add":
        return a.dp.const(ra + rb, fmt, real=xa + xb)
    return a.dp.const(ra - rb, fmt, real=xa - xb)


def holds(dst: Format, src: Format) -> bool:
    """Every value of ``src`` is exactly a value of ``dst``."""
    return dst.union(src) == dst


def _char_col(line: str, byte_col: int) -> int:
    """An ``ast`` column (UTF-8 bytes) as characters."""
    return len(line.encode("utf-8")[:byte_col].decode("utf-8", errors="ignore"))


# --- the parts of an expr block, as the design file gives them ------------------------------------------------


@dataclass
class ExprParam:
    name: str
    value: float
    format: Format | None
    loc: Location
    text: str | None = None
    #: How the value was derived at check time (a Kalman gain), for the note ``check`` prints; None if written.
    derived: str | None = None

    def to_json(self) -> Any:
        return {"value": self.value, "format": None if self.format is None else str(self.format)}


@dataclass
class ExprOutput:
    name: str
    format: Format | None
    rounding: Rounding
    overflow: Overflow
    loc: Location

    def to_json(self) -> Any:
        fmt = None if self.format is None else str(self.format)
        return {"format": fmt, "rounding": self.rounding.value, "overflow": self.overflow.value}


@dataclass
class ExprState:
    name: str
    format: Format
    init: float
    loc: Location

    def to_json(self) -> Any:
        return {"format": str(self.format), "init": self.init}


@dataclass
class Program:
    """The assignments of an expr block: the parsed text and where each of its characters is in the file."""

    source: str
    tree: ast.Module
    node: Node
    lines: list[str]

    def loc(self, n: ast.AST) -> Location:
        line, col = n.lineno, n.col_offset  # type: ignore[attr-defined]
        text = self.lines[line - 1] if 0 < line <= len(self.lines) else ""
        return self.node.text_loc(line, _char_col(text, col))

    def text(self, n: ast.AST) -> str:
        seg = ast.get_source_segment("\n".join(self.lines), n) or ""
        return seg.replace(_MARK, ".")

    def to_json(self) -> Any:
        return self.source


def _entries(node: Node, ctx: Context, what: str, expected: str) -> dict[str, Node] | None:
    if not isinstance(node.value, dict):
        ctx.error(f"{what} must be {expected}, not {describe(node)}.", node.loc)
        return None
    ok = {}
    for name, sub in node.value.items():
        if not NAME_PATTERN.fullmatch(name) or keyword.iskeyword(name) or _MARK in name:
            ctx.error(
                f"'{name}' in {what} is not a name an expression can use; use letters, digits and '_', not "
                "starting with a digit, and no Python keyword.",
                node.key_locs[name],
            )
        elif name in RESERVED:
            ctx.error(
                f"'{name}' in {what} is a word of the expressions (a function, a rounding or an overflow mode); "
                "choose another name.",
                node.key_locs[name],
            )
        else:
            ok[name] = sub
    return ok


class _Params(Field):
    """``params:``: name -> a number (per sample, or per second ``0.02 /s``) or {value, format}."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        entries = _entries(node, ctx, what, "a mapping of parameter names to numbers (or to {value, format})")
        if entries is None:
            return INVALID
        out, bad = {}, False
        for name, sub in entries.items():
            pwhat = f"parameter '{name}'"
            vnode, fnode = sub, None
            if isinstance(sub.value, dict) and "kalman" in sub.value:
                kalman = _kalman_param(name, sub, ctx, pwhat)
                if kalman is INVALID:
                    bad = True
                else:
                    out[name] = kalman
                continue
            if isinstance(sub.value, dict):
                extra = [k for k in sub.value if k not in ("value", "format")]
                for k in extra:
                    keys = "did you mean 'kalman'?" if closest(k, ["kalman"]) else "its keys are 'value' and 'format'."
                    ctx.error(f"unknown key '{k}' in {pwhat}; {keys}", sub.key_locs[k])
                if "value" not in sub.value:
                    if not any(closest(k, ["kalman"]) for k in extra):  # one typo, one error
                        ctx.error(f"{pwhat} is missing the required key 'value'.", sub.where)
                    bad = True
                    continue
                bad |= bool(extra)
                vnode, fnode = sub.value["value"], sub.value.get("format")
            angle = isinstance(vnode.value, str) and vnode.value.strip().endswith(("deg", "rad", "°"))
            value = (Number(angle=True) if angle else Number(rate=True)).check(vnode, ctx, pwhat)
            fmt = FormatRef().check(fnode, ctx, f"the format of {pwhat}") if fnode is not None else None
            if value is INVALID or fmt is INVALID:
                bad = True
                continue
            out[name] = ExprParam(name, value, fmt, vnode.loc, vnode.text)
        return INVALID if bad else out


_KALMAN_FIELDS = {
    "process": Number(minimum=0.0, maximum=1e6),
    "measurement": Number(positive=True, maximum=1e6),
    "every": Integer(minimum=1, maximum=1_000_000, default=1),
}


def _kalman_param(name: str, sub: Node, ctx: Context, pwhat: str) -> Any:
    """``{kalman: {process, measurement, every}, format}``: the steady-state Kalman gain (``blocks._kalman``)."""
    extra = [k for k in sub.value if k not in ("kalman", "format")]
    for k in extra:
        ctx.error(f"unknown key '{k}' in {pwhat}; with 'kalman' its keys are 'kalman' and 'format'.", sub.key_locs[k])
    knode = sub.value["kalman"]
    noise = Record(_KALMAN_FIELDS).check(knode, ctx, f"the Kalman filter of {pwhat}")
    fnode = sub.value.get("format")
    fmt = FormatRef().check(fnode, ctx, f"the format of {pwhat}") if fnode is not None else None
    if extra or noise is INVALID or fmt is INVALID:
        return INVALID
    gain = steady_state_gain(noise["process"], noise["measurement"], noise["every"])
    how = (
        f"the steady-state Kalman gain {gain:.6g} for a random walk of {noise['process']:g} per sample measured "
        f"with {noise['measurement']:g} every {noise['every']} sample{'s' if noise['every'] != 1 else ''}"
    )
    return ExprParam(name, gain, fmt, knode.loc, None, how)


class _Outputs(Field):
    """``outputs:``: name -> a format, or {format, rounding, overflow}; nothing for the exact format."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        entries = _entries(node, ctx, what, "a mapping of output names to formats")
        if entries is None:
            return INVALID
        if not entries and not node.value:
            return ctx.error(f"{what} is empty; an expr block needs at least one output.", node.loc)
        out, bad = {}, False
        for name, sub in entries.items():
            owhat = f"output '{name}'"
            fmt: Any = None
            rnd, ovf = "truncate", "wrap"
            if isinstance(sub.value, dict):
                for k in sub.value:
                    if k not in ("format", "rounding", "overflow"):
                        hint = did_you_mean(k, ["format", "rounding", "overflow"])
                        ctx.error(f"unknown key '{k}' in {owhat}{hint}", sub.key_locs[k])
                        bad = True
                if "format" in sub.value:
                    fmt = FormatRef().check(sub.value["format"], ctx, f"the format of {owhat}")
                if "rounding" in sub.value:
                    rnd = Choice(*ROUNDINGS).check(sub.value["rounding"], ctx, f"the rounding of {owhat}")
                if "overflow" in sub.value:
                    ovf = Choice(*OVERFLOWS).check(sub.value["overflow"], ctx, f"the overflow of {owhat}")
            elif sub.value is not None:
                fmt = FormatRef().check(sub, ctx, f"the format of {owhat}")
            if INVALID in (fmt, rnd, ovf):
                bad = True
                continue
            out[name] = ExprOutput(name, fmt, Rounding(rnd), Overflow(ovf), node.key_locs[name])
        return INVALID if bad else out


class _States(Field):
    """``state:``: name -> ``FORMAT = init`` (or ``FORMAT``, init 0), or {format, init}."""

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        entries = _entries(node, ctx, what, "a mapping of state names to 'FORMAT = init'")
        if entries is None:
            return INVALID
        out, bad = {}, False
        for name, sub in entries.items():
            swhat = f"state '{name}'"
            if isinstance(sub.value, dict):
                for k in sub.value:
                    if k not in ("format", "init"):
                        ctx.error(f"unknown key '{k}' in {swhat}; its keys are 'format' and 'init'.", sub.key_locs[k])
                        bad = True
                if "format" not in sub.value:
                    ctx.error(f"{swhat} is missing the required key 'format'.", sub.where)
                    bad = True
                    continue
                fmt = FormatRef().check(sub.value["format"], ctx, f"the format of {swhat}")
                init = (
                    Number().check(sub.value["init"], ctx, f"the initial value of {swhat}")
                    if "init" in sub.value
                    else 0.0
                )
            elif isinstance(sub.value, str):
                ftext, eq, itext = sub.value.partition("=")
                fmt = FormatRef().check(dataclasses.replace(sub, value=ftext.strip()), ctx, f"the format of {swhat}")
                init = 0.0
                if eq:
                    try:
                        init = float(itext.strip().replace("_", ""))
                    except ValueError:
                        init = ctx.error(
                            f"the initial value of {swhat} must be a number, not the text '{itext.strip()}'.", sub.loc
                        )
            else:
                ctx.error(f"{swhat} must be 'FORMAT = init' (such as 'control = 0'), not {describe(sub)}.", sub.loc)
                bad = True
                continue
            if fmt is INVALID or init is INVALID:
                bad = True
                continue
            out[name] = ExprState(name, fmt, init, node.key_locs[name])
        return INVALID if bad else out


class _Code(Field):
    """``do:``: the assignments, as a literal block (``|``) or one line; a Python syntax error is located.

    With ``result`` (a design file's assertion), the text is one expression, read as the assignment of its value
    to ``result``: the same translation then types it, and every column stays the file's."""

    def __init__(self, *, result: str | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.result = result

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, str):
            expected = "an expression as text" if self.result else "the assignments as text ('do: |')"
            return ctx.error(f"{what} must be {expected}, not {describe(node)}.", node.loc)
        if node.line_starts is None:
            return ctx.error(
                f"{what} must be a literal block ('do: |', one assignment per line) or a single line, so that "
                "its lines are the file's lines.",
                node.loc,
            )
        if "\0" in node.value:
            return ctx.error(f"{what} cannot be read: it contains a NUL character ('\\0').", node.loc)
        source = _FORMAT_LITERAL.sub(lambda m: f"{m.group(1)}{_MARK}{m.group(2)}", node.value)
        lines = source.split("\n")
        try:
            tree = ast.parse(source, mode="exec") if self.result is None else _as_assignment(source, self.result)
        except SyntaxError as exc:
            line = exc.lineno or 1
            col = max(0, (exc.offset or 1) - 1)
            return ctx.error(f"{what} cannot be read: {exc.msg.rstrip('.')}.", node.text_loc(line, col))
        except (RecursionError, MemoryError):
            return ctx.error(
                f"{what} cannot be read: an expression is too long or nests too deeply for Python's parser; split "
                "it into assignments.",
                node.text_loc(_deepest_line(lines), 0),
            )
        if not tree.body:
            return ctx.error(f"{what} has no assignments.", node.loc)
        prog = Program(node.value, tree, node, lines)
        bad = False
        for stmt in tree.body:
            deep = _too_deep(stmt)
            if deep is not None:
                bad = True
                ctx.error(
                    f"{what} nests an expression more than {MAX_NESTING} levels deep; split it into assignments.",
                    prog.loc(deep),
                )
        if not source.isascii():
            names = sorted(
                (n for n in ast.walk(tree) if isinstance(n, ast.Name)), key=lambda n: (n.lineno, n.col_offset)
            )
            for n in names:
                if (written := _written_name(n, lines)) != n.id:
                    bad = True
                    ctx.error(
                        f"the name '{written}' in {what} is read by Python as '{n.id}' (it folds such letters, "
                        f"NFKC); write '{n.id}', or another name.",
                        prog.loc(n),
                    )
        return INVALID if bad else prog


def _as_assignment(source: str, result: str) -> ast.Module:
    """``result = EXPRESSION`` for the one expression ``source``, at the expression's own lines and columns."""
    value = ast.parse(source, mode="eval").body
    target = ast.Name(result, ast.Store())
    stmt = ast.Assign([target], value)
    for n in (target, stmt):
        ast.copy_location(n, value)
    return ast.Module([stmt], [])


#: The arithmetic that a flat chain (``a + b - c + ...``, left-nested in ``ast``) is made of: the translation
#: and the nesting check walk down its left operands in a loop, so only the chain's width limits it.
_CHAINED = (ast.Add, ast.Sub, ast.Mult)


def _chained(n: ast.AST) -> bool:
    return isinstance(n, ast.BinOp) and isinstance(n.op, _CHAINED)


def _too_deep(stmt: ast.stmt) -> ast.AST | None:
    """The first expression nested deeper than MAX_NESTING in ``stmt`` (the translation recurses over the
    tree; the left operand of a chained operator is no deeper than the operator)."""
    stack: list[tuple[ast.AST, int]] = [(stmt, 0)]
    while stack:
        n, depth = stack.pop()
        if depth > MAX_NESTING:
            return n
        for c in ast.iter_child_nodes(n):
            if isinstance(c, ast.expr):  # not a context (Load) or an operator: they have no place
                same = _chained(n) and c is n.left and _chained(c)  # type: ignore[attr-defined]
                stack.append((c, depth if same else depth + 1))
    return None


def _deepest_line(lines: list[str]) -> int:
    """The line (from 1) that Python's parser cannot read on its own for its depth, else 1."""
    for i, line in enumerate(lines, start=1):
        try:
            ast.parse(line.strip(), mode="exec")
        except (RecursionError, MemoryError):
            return i
        except SyntaxError:  # a line of a longer statement
            continue
    return 1


def _written_name(n: ast.Name, lines: list[str]) -> str:
    """The text of a name as written: Python folds names to their NFKC form (``ｖ`` is ``v``)."""
    if n.lineno != n.end_lineno or n.end_col_offset is None or not 0 < n.lineno <= len(lines):
        return n.id
    return lines[n.lineno - 1].encode("utf-8")[n.col_offset : n.end_col_offset].decode("utf-8", errors="replace")


# --- the translation into ops -----------------------------------------------------------------------------


class _Translate:
    """One pass over the assignments, appending ops to ``dp``; every mistake goes to ``errors``."""

    def __init__(self, block: ExprBlock, dp: Datapath, ins: Mapping[str, Val]) -> None:
        self.b = block
        self.dp = dp
        self.errors: list[DesignError] = []
        self.prog: Program = block.program
        self.env: dict[str, Val] = dict(ins)
        self.kind: dict[str, str] = {n: "input" for n in ins}
        for name in block.params_:
            self.env[name] = block.const(dp, name)
            self.kind[name] = "parameter"
        for name, st in block.states.items():
            raw = block.state_inits[name]
            self.env[name] = dp.state(name, st.format, raw)
            self.kind[name] = "state"
        self.read: set[str] = set()
        self.assigned: dict[str, Location] = {}
        self.updated: dict[str, Location] = {}
        self.target = ""
        self.later = self._later_names()

    def _later_names(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for stmt in self.prog.tree.body:
            if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name):
                out.setdefault(stmt.targets[0].id, self.prog.loc(stmt).line)
        return out

    def err(self, n: ast.AST, message: str) -> None:
        self.errors.append(DesignError(message, self.prog.loc(n)))

    @property
    def of(self) -> str:
        return self.b.label

    # statements ----------------------------------------------------------------------------------------------

    def run(self) -> dict[str, Val]:
        for stmt in self.prog.tree.body:
            self.statement(stmt)
        results = {}
        for name, o in self.b.outputs.items():
            if self.kind.get(name) == "broken":
                continue  # its line's mistake is reported
            if self.kind.get(name) != "result":
                self.errors.append(DesignError(f"output '{name}' of {self.of} is never assigned.", o.loc))
                continue
            results[name] = self.env[name]
        for name, st in self.b.states.items():
            if name not in self.updated:
                self.errors.append(
                    DesignError(
                        f"state '{name}' of {self.of} is never updated; assign its next value in 'do' "
                        f"('{name} = ...').",
                        st.loc,
                    )
                )
        return results

    def statement(self, stmt: ast.stmt) -> None:
        if isinstance(stmt, ast.AugAssign):
            return self.err(
                stmt, f"augmented assignments ('x += ...') are not supported in {self.of}; write 'y = x + ...'."
            )
        if not isinstance(stmt, ast.Assign):
            return self.err(stmt, f"each line of {self.of} must be an assignment 'name = expression'.")
        if len(stmt.targets) != 1 or not isinstance(stmt.targets[0], ast.Name):
            return self.err(stmt, f"an assignment in {self.of} gives one name a value ('name = expression').")
        t = stmt.targets[0]
        name = t.id
        self.target = name
        value = self.expr(stmt.value)
        kind = self.kind.get(name)
        if kind in ("input", "parameter"):
            return self.err(
                t, f"'{name}' is {'an' if kind == 'input' else 'a'} {kind} of {self.of}; it cannot be assigned."
            )
        if _MARK in name or name in RESERVED:
            return self.err(t, f"'{name.replace(_MARK, '.')}' cannot be assigned; it is a word of the expressions.")
        if kind == "state":
            if name in self.updated:
                return self.err(
                    t,
                    f"state '{name}' of {self.of} is updated twice; it was first updated at line "
                    f"{self.updated[name].line}.",
                )
            self.updated[name] = self.prog.loc(t)
            if value is None:
                return
            fmt = self.b.states[name].format
            if not holds(fmt, value.format):
                fname = self.b.design.format_name(fmt)
                shown = fname if fname == str(fmt) else f"{fname} ({fmt})"
                return self.err(
                    stmt.value,
                    f"the next value of state '{name}' is {value.format}, which its format {shown} does not hold; "
                    f"resize it: resize(..., {fname}, truncate, saturate).",
                )
            self.dp.update(name, widen(value, fmt))
            return
        if name in self.assigned:
            return self.err(
                t, f"'{name}' is assigned twice in {self.of}; it was first assigned at line {self.assigned[name].line}."
            )
        self.assigned[name] = self.prog.loc(t)
        self.kind[name] = "result"
        if value is not None:
            self.env[name] = value if value.op.kind in SOURCES else value.named(name)
        else:
            self.kind[name] = "broken"

    # expressions ---------------------------------------------------------------------------------------------

    def expr(self, n: ast.expr) -> Val | None:
        method = getattr(self, f"e_{type(n).__name__}", None)
        if method is not None:
            v = method(n)
            if v is not None and v.format.width > MAX_RESULT_WIDTH:
                self.err(n, self.too_wide(n, v))
                return None
            return v
        what = _SYNTAX_NAMES.get(type(n), f"'{self.prog.text(n)}' is")
        self.err(n, f"{what} not supported in an expression.")
        return None

    def e_Name(self, n: ast.Name) -> Val | None:
        name = n.id
        if _MARK in name:
            self.err(n, f"the format {name.replace(_MARK, '.')} is only an argument of resize().")
            return None
        if name in self.env:
            if self.kind.get(name) == "state" and name in self.updated:
                self.err(
                    n,
                    f"state '{name}' is read after its update at line {self.updated[name].line}, where it is "
                    "ambiguous; "
                    f"name the new value (such as '{name}_next = ...'), read that and assign it to '{name}'.",
                )
                return None
            self.read.add(name)
            return self.env[name]
        if self.kind.get(name) == "broken":
            return None  # its own line's mistake is reported
        if name in self.later and self.target != name:
            self.err(n, f"'{name}' is used before it is assigned at line {self.later[name]}.")
            return None
        if name in FUNCTIONS:
            self.err(n, f"'{name}' is a function; call it as {name}(...).")
            return None
        if name in self.b.design.formats:
            self.err(n, f"'{name}' is a format; only resize() takes one.")
            return None
        if name in RESERVED:
            self.err(n, f"'{name}' is a rounding or overflow mode; only resize() takes one.")
            return None
        hint = did_you_mean(name, sorted(self.env))
        self.err(n, f"'{name}' is not {self.b.NAME_KINDS} of {self.of}{hint}")
        return None

    def e_Constant(self, n: ast.Constant, negative: bool = False) -> Val | None:
        v = n.value
        text = self.prog.text(n)
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.err(n, f"the literal {text} is not a number; an expression takes numbers and names only.")
            return None
        exact = Fraction(v) if isinstance(v, int) else Fraction(text.replace("_", ""))
        if exact.denominator & (exact.denominator - 1):
            self.err(
                n,
                f"the literal {text} is not exact in binary; make it a parameter of {self.of} ('params:'), "
                "which is quantised into a format that the design states.",
            )
            return None
        frac = exact.denominator.bit_length() - 1
        num = exact.numerator
        width = (num - 1).bit_length() + 1 if negative else max(1, num.bit_length())
        if width > 64 or frac > 64:
            self.err(n, f"the literal {text} needs more than 64 bits; make it a parameter of {self.of}.")
            return None
        fmt = Format(negative, width, frac)
        return self.dp.const(-num if negative else num, fmt, real=float(-exact if negative else exact))

    def e_UnaryOp(self, n: ast.UnaryOp) -> Val | None:
        if isinstance(n.op, ast.USub) and isinstance(n.operand, ast.Constant):
            return self.e_Constant(n.operand, negative=True)
        if isinstance(n.op, ast.Invert):
            self.err(n, "'~' is not supported; use 'not' on one-bit values.")
            return None
        v = self.expr(n.operand)
        if v is None:
            return None
        if isinstance(n.op, ast.USub):
            raw = v.op.attrs.get("raw")
            if v.op.kind == "const" and v.format.contains_raw(-raw):  # a parameter's negative, in its format
                return self.dp.const(-raw, v.format, real=-v.op.attrs["real"])
            return arith("neg", v)
        if isinstance(n.op, ast.UAdd):
            return v
        if not self.bit(n.operand, v, "'not'"):
            return None
        return ~v

    def bit(self, n: ast.AST, v: Val, what: str) -> bool:
        if v.format == BIT:
            return True
        self.err(n, f"{what} needs a one-bit value (a comparison), not a {v.format} value.")
        return False

    def e_BoolOp(self, n: ast.BoolOp) -> Val | None:
        word = "'and'" if isinstance(n.op, ast.And) else "'or'"
        vals = [self.expr(x) for x in n.values]
        ok = all(v is not None and self.bit(x, v, word) for x, v in zip(n.values, vals, strict=True))
        if not ok:
            return None
        out = vals[0]
        for v in vals[1:]:
            out = (out & v) if isinstance(n.op, ast.And) else (out | v)  # type: ignore[operator]
        return out

    def e_BinOp(self, n: ast.BinOp) -> Val | None:
        if type(n.op) in _REFUSED_BINOPS:
            self.err(n, _REFUSED_BINOPS[type(n.op)] + ".")
            self.expr(n.left)
            self.expr(n.right)
            return None
        if isinstance(n.op, ast.LShift | ast.RShift):
            return self.shift(n)
        chain = [n]  # a flat chain a + b - c ...: its left operands, outermost first, in a loop (no recursion)
        while _chained(chain[-1].left):
            chain.append(chain[-1].left)  # type: ignore[arg-type]
        acc = self.expr(chain[-1].left)
        for i, op in enumerate(reversed(chain)):
            b = self.expr(op.right)
            if acc is None or b is None:
                acc = None
                continue
            kind = "add" if isinstance(op.op, ast.Add) else "sub" if isinstance(op.op, ast.Sub) else "mul"
            acc = arith(kind, acc, b)
            if op is not n and acc.format.width > MAX_RESULT_WIDTH:  # as expr() checks every other node
                self.err(op, self.too_wide(op, acc))
                for rest in list(reversed(chain))[i + 1 :]:
                    self.expr(rest.right)  # the mistakes in the operands that follow
                return None
        return acc

    def too_wide(self, n: ast.AST, v: Val) -> str:
        return (
            f"'{short(self.prog.text(n))}' grows to {v.format} ({v.format.width} bits), more than the "
            f"{MAX_RESULT_WIDTH} bits an expression may have; resize a part of it."
        )

    def shift(self, n: ast.BinOp) -> Val | None:
        word = "<<" if isinstance(n.op, ast.LShift) else ">>"
        a = self.expr(n.left)
        amount = n.right
        if not (
            isinstance(amount, ast.Constant) and isinstance(amount.value, int) and not isinstance(amount.value, bool)
        ):
            self.err(
                amount,
                f"a shift ('{word}') is by a whole-number literal such as 'x {word} 3', not "
                f"'{self.prog.text(amount)}'.",
            )
            return None
        if amount.value > 64:
            self.err(amount, f"a shift by {amount.value} is more than 64 bits.")
            return None
        if a is None:
            return None
        return arith("shift", a, n=amount.value if word == "<<" else -amount.value)

    def e_Compare(self, n: ast.Compare) -> Val | None:
        if len(n.ops) > 1:
            self.err(n, "chained comparisons ('a < b < c') are not supported; write 'a < b and b < c'.")
            return None
        op = _CMPOPS.get(type(n.ops[0]))
        if op is None:
            word = {ast.Is: "is", ast.IsNot: "is not", ast.In: "in", ast.NotIn: "not in"}[type(n.ops[0])]
            self.err(n, f"'{word}' is not supported; compare with < <= == != > >=.")
            return None
        a, b = self.expr(n.left), self.expr(n.comparators[0])
        if a is None or b is None:
            return None
        return a._cmp(b, op)

    def e_IfExp(self, n: ast.IfExp) -> Val | None:
        return self.select(n, n.test, n.body, n.orelse)

    def select(self, n: ast.AST, cn: ast.expr, an: ast.expr, bn: ast.expr) -> Val | None:
        c, a, b = self.expr(cn), self.expr(an), self.expr(bn)
        if c is not None and not self.bit(cn, c, "the condition of a select"):
            return None
        if c is None or a is None or b is None:
            return None
        fmt = a.format.union(b.format)
        return select(c, widen(a, fmt), widen(b, fmt))

    def e_Call(self, n: ast.Call) -> Val | None:
        f = n.func
        if not isinstance(f, ast.Name):
            self.err(n, f"only the functions {one_of(sorted(FUNCTIONS), word='and')} can be called.")
            return None
        name = f.id
        if name not in FUNCTIONS:
            guess = closest(name, sorted(FUNCTIONS))
            hint = (
                f"; did you mean '{guess}'?"
                if guess
                else f"; the functions are {one_of(sorted(FUNCTIONS), word='and')}."
            )
            self.err(f, f"'{name}' is not a function of expressions{hint}")
            return None
        lo, hi, what = FUNCTIONS[name]
        if any(isinstance(a, ast.Starred) for a in n.args) or (n.keywords and name != "resize"):
            self.err(n, f"{name}() takes its arguments by position: {what}.")
            return None
        count = len(n.args) + len(n.keywords)
        if not lo <= count <= hi:
            takes = f"{lo}" if lo == hi else f"{lo} to {hi}"
            noun = "argument" if hi == 1 else "arguments"
            self.err(n, f"{name}() takes {takes} {noun} ({what}), not {count}.")
            return None
        if name == "resize":
            return self.resize(n)
        if name == "select":
            return self.select(n, *n.args)
        vals = [self.expr(a) for a in n.args]
        if any(v is None for v in vals):
            return None
        fmt = Format.union(*(v.format for v in vals))  # type: ignore[union-attr]
        vs = [widen(v, fmt) for v in vals]  # type: ignore[arg-type]
        if name == "abs":
            x = vals[0]
            assert x is not None
            if not x.format.signed:
                return x
            neg = -x
            return select(x < self.dp.const(0, x.format), neg, widen(x, neg.format))
        if name == "min":
            return select(vs[0] < vs[1], vs[0], vs[1])
        if name == "max":
            return select(vs[0] > vs[1], vs[0], vs[1])
        out, hit = clamp(vs[0], vs[1], vs[2])
        self.dp.count(f"{self.b.name}.{self.target}", hit)
        return out

    def resize(self, n: ast.Call) -> Val | None:
        x = self.expr(n.args[0])
        fmt = self.format_arg(n.args[1])
        modes: dict[str, ast.expr] = {}
        for key, a in zip(("rounding", "overflow"), n.args[2:], strict=False):
            modes[key] = a
        for kw in n.keywords:
            if kw.arg is None:
                self.err(kw.value, "resize() takes no '**' arguments; name the rounding and the overflow mode.")
                return None
            if kw.arg not in ("rounding", "overflow"):
                self.err(kw.value, f"resize() has no argument '{kw.arg}'; it takes 'rounding' and 'overflow'.")
                return None
            if kw.arg in modes:
                self.err(kw.value, f"resize() is given its {kw.arg} twice.")
                return None
            modes[kw.arg] = kw.value
        rnd = self.mode_arg(modes.get("rounding"), ROUNDINGS, "rounding", "truncate")
        ovf = self.mode_arg(modes.get("overflow"), OVERFLOWS, "overflow mode", "wrap")
        if x is None or fmt is None or rnd is None or ovf is None:
            return None
        r, o = Rounding(rnd), Overflow(ovf)
        if x.format != fmt:
            self.dp.count(f"{self.b.name}.{self.target}", x.overflows(fmt, r))
        return x.resize(fmt, r, o)

    def format_arg(self, a: ast.expr) -> Format | None:
        if isinstance(a, ast.Name) and _MARK in a.id:
            ctx = Context()
            fmt = check_format_text(a.id.replace(_MARK, "."), ctx, "the format of resize()", self.prog.loc(a))
            self.errors.extend(ctx.errors)
            return None if fmt is INVALID else fmt
        formats = self.b.design.formats
        if isinstance(a, ast.Name) and a.id in formats:
            return formats[a.id]
        if isinstance(a, ast.Name):
            names = sorted(formats)
            hint = did_you_mean(a.id, names)
            if hint == ".":
                hint = f"; the design defines {one_of(names, word='and')}, or write one such as s32.16."
            self.err(a, f"the format '{a.id}' of resize() does not exist{hint}")
            return None
        self.err(
            a,
            "the second argument of resize() is a format (a name from 'formats:' or such as s32.16), not "
            f"'{self.prog.text(a)}'.",
        )
        return None

    def mode_arg(self, a: ast.expr | None, options: list[str], what: str, default: str) -> str | None:
        if a is None:
            return default
        word = (
            a.id
            if isinstance(a, ast.Name)
            else a.value
            if isinstance(a, ast.Constant) and isinstance(a.value, str)
            else None
        )
        if word in options:
            return word
        shown = word if word is not None else self.prog.text(a)
        self.err(
            a, f"the {what} of resize() must be {one_of(options)}, not '{shown}'{did_you_mean(str(shown), options)}"
        )
        return None


# --- the block ------------------------------------------------------------------------------------------------


class ExprBlock(Block):
    """A block whose ports, constants, state and arithmetic are written in the design (see the module)."""

    TYPE = "expr"
    VARIABLE_PORTS = True
    PARAMS = {
        "params": _Params(default={}),
        "state": _States(default={}),
        "outputs": _Outputs(),
        "do": _Code(default=None),
        "expr": _Code(default=None),
    }

    @classmethod
    def ports(cls, node: Node | None, params: Any) -> tuple[tuple[str, ...], tuple[str, ...]] | None:
        if node is None:  # a loaded block: its connections name its inputs (see __init__)
            return (), tuple(params["outputs"])

        def names(key: str) -> tuple[str, ...]:
            sub = node.value.get(key) if isinstance(node.value, dict) else None
            return tuple(sub.value) if sub is not None and isinstance(sub.value, dict) else ()

        return names("inputs"), names("outputs")

    @classmethod
    def check_spec(cls, node: Node, params: Any, ctx: Context, label: str) -> None:
        if params is not INVALID and (params["do"] is None) == (params["expr"] is None):
            if params["do"] is None:
                ctx.error(f"{label} (expr) has no 'do'; write its assignments there ('do: |').", node.loc)
            else:
                ctx.error(
                    f"{label} (expr) has both 'do' and 'expr'; they are one key, give one.", node.key_locs["expr"]
                )
        # Names across inputs, parameters, states and outputs, as written (also where an entry is wrong).
        groups: list[tuple[str, dict[str, Location]]] = []
        for key, noun in (("inputs", "input"), ("params", "parameter"), ("state", "state"), ("outputs", "output")):
            sub = node.value.get(key)
            if sub is not None and isinstance(sub.value, dict):
                groups.append((noun, dict(sub.key_locs)))
        seen: dict[str, str] = {}
        for noun, names in groups:
            for name, loc in names.items():
                if noun == "input" and not NAME_PATTERN.fullmatch(name):
                    ctx.error(
                        f"'{name}' cannot be an input of {label}: an expression names its inputs, so use letters, "
                        "digits and '_', not starting with a digit.",
                        loc,
                    )
                elif noun == "input" and (keyword.iskeyword(name) or name in RESERVED or _MARK in name):
                    ctx.error(
                        f"'{name}' cannot be an input of {label}: it is a word of the expressions; choose another "
                        "name.",
                        loc,
                    )
                elif name in seen:
                    ctx.error(f"'{name}' is both {_a(seen[name])} and {_a(noun)} of {label}; give them two names.", loc)
                else:
                    seen.setdefault(name, noun)

    def __init__(
        self,
        spec: BlockSpec,
        design: Design,
        mission: MissionSpec,
        gain_width: int | None = None,
        family: str | None = None,
        **timing: Any,
    ) -> None:
        # Each parameter's and state's place in the file, for the quantisation warnings of Block.constant.
        params = spec.params
        locs = dict(spec.param_locs)
        texts = dict(spec.param_text)
        for name, p in params["params"].items():
            locs[f"params.{name}"] = p.loc
            if p.text is not None:
                texts[f"params.{name}"] = p.text
        for name, s in params["state"].items():
            locs[f"state.{name}"] = s.loc
        spec = dataclasses.replace(spec, param_locs=locs, param_text=texts)
        super().__init__(spec, design, mission, gain_width, family, **timing)
        self.params_: dict[str, ExprParam] = params["params"]
        self.states: dict[str, ExprState] = params["state"]
        self.outputs: dict[str, ExprOutput] = params["outputs"]
        self.program: Program = params["do"] if params["do"] is not None else params["expr"]
        self.INPUTS = tuple(spec.inputs)  # type: ignore[misc]
        self.OUTPUTS = tuple(self.outputs)  # type: ignore[misc]
        self.state_inits: dict[str, int] = {}

    #: What the block's inputs are called in its messages (an assertion's are its signals).
    INPUT_NOUN = "input"
    #: What a name in the expressions may be.
    NAME_KINDS = "an input, parameter, state or earlier result"

    @property
    def label(self) -> str:
        """The block as messages name it."""
        return f"block '{self.name}'"

    @property
    def subject(self) -> str:
        """The block as the head of a warning."""
        return f"block '{self.name}' (expr)"

    def infer(self, in_formats):
        self.in_formats = dict(in_formats)
        errors: list[DesignError] = []
        for name, p in self.params_.items():
            fmt = p.format or auto_gain_format(p.value, self.gain_width)
            try:
                self.constant(name, p.value, fmt, f"params.{name}")
            except DesignError as exc:
                errors.append(exc)
                continue
            if p.derived is not None:
                q = self.constants[name][1]
                self.remarks.append(
                    DesignNote(
                        f"{self.subject}: its {name} is {p.derived}, quantised to {q:.6g} in {fmt}.",
                        self.loc(f"params.{name}"),
                    )
                )
        for name, s in self.states.items():
            try:
                self.state_inits[name] = self.constant(f"initial value of {name}", s.init, s.format, f"state.{name}")
            except DesignError as exc:
                errors.append(exc)
        if errors:
            raise DesignErrors(errors)
        dp = Datapath(self.name)
        tr = _Translate(self, dp, {p: dp.input(p, f) for p, f in self.in_formats.items()})
        results = tr.run()
        if tr.errors:
            raise DesignErrors(tr.errors)
        for name in [*self.in_formats, *self.params_]:
            if name not in tr.read:
                if name in self.in_formats:
                    loc = self.spec.inputs[name].loc if name in self.spec.inputs else self.loc()
                    self.remarks.append(
                        DesignWarning(f"{self.subject}: its {self.INPUT_NOUN} '{name}' is never used.", loc)
                    )
                else:
                    self.warn(f"its parameter '{name}' is never used.", f"params.{name}")
        self.out_formats = {n: self.outputs[n].format or v.format for n, v in results.items()}
        return self.out_formats

    def build(self, dp, ins):
        tr = _Translate(self, dp, ins)
        results = tr.run()
        assert not tr.errors, tr.errors
        for name, v in results.items():
            o = self.outputs[name]
            dst = self.out_formats[name]
            if dst != v.format:
                dp.count(f"{self.name}.{name}", v.overflows(dst, o.rounding))
                v = v.resize(dst, o.rounding, o.overflow).named(name)
            dp.output(name, v)


def _a(noun: str) -> str:
    return f"an {noun}" if noun[0] in "aeiou" else f"a {noun}"
