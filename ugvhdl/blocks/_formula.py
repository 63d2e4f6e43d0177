"""A formula of one variable, for the ``lookup`` block: read with Python's ``ast``, restricted, never ``eval``.

The grammar is numbers, the variable ``x``, the constants ``pi`` and ``e``, ``+ - * / **`` (unary ``-`` and
``+`` too) and the functions ``sin cos sqrt exp atan`` of one argument. Anything else is refused at check time
with its line and column *inside the formula* (the YAML scalar's position plus the column in its text), and so
is a formula that is not finite somewhere on the table's grid. The formula is evaluated only at check time, in
float64 on numpy arrays, to fill the table.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import Location
from ..spec._yaml import Node
from ..spec.schema import Context, Field, describe, did_you_mean, one_of

__all__ = ["Formula", "FormulaField"]

FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "sqrt": np.sqrt,
    "exp": np.exp,
    "atan": np.arctan,
}
CONSTANTS = {"pi": np.pi, "e": np.e}
_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
    ast.Pow: np.power,
}
_UNARY: dict[type, Callable[[Any], Any]] = {ast.USub: np.negative, ast.UAdd: np.positive}
_OPERATOR_TEXT = {
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitAnd: "&",
    ast.BitOr: "|",
    ast.BitXor: "^",
}


class FormulaError(ValueError):
    """A mistake in a formula, at a column (from 0) of its text."""

    def __init__(self, message: str, col: int) -> None:
        super().__init__(message)
        self.col = col


class Formula(str):
    """A checked formula: its text (it is a ``str``, so a design's JSON shows it as written) and a function of
    numpy arrays (calling it)."""

    variable: str
    tree: ast.expr
    _lead: int

    def __new__(cls, text: str, variable: str = "x") -> Formula:
        self = super().__new__(cls, text)
        self.variable = variable
        self._lead = len(text) - len(text.lstrip())
        try:
            tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            msg = "a number has too many digits" if "digits" in exc.msg else exc.msg
            raise FormulaError(f"is not a formula: {msg}", self._lead + (exc.offset or 1) - 1) from None
        except (ValueError, RecursionError, MemoryError):  # a number of thousands of digits, absurd nesting
            raise FormulaError("is too long or too deeply nested to read", self._lead) from None
        self.tree = tree.body
        self._check(self.tree)
        return self

    def __repr__(self) -> str:
        return f"Formula({str(self)!r})"

    def _err(self, message: str, node: ast.AST) -> FormulaError:
        return FormulaError(message, self._lead + getattr(node, "col_offset", 0))

    def _check(self, n: ast.AST, depth: int = 0) -> None:
        if depth > 200:  # the evaluation recurses as deep
            raise self._err("is too deeply nested (more than 200 levels of operations)", n)
        if isinstance(n, ast.Constant):
            if isinstance(n.value, bool) or not isinstance(n.value, int | float):
                raise self._err(f"takes numbers, not {n.value!r}", n)
            try:
                finite = math.isfinite(float(n.value))
            except OverflowError:
                finite = False
            if not finite:
                raise self._err("has a number too large for a float", n)
        elif isinstance(n, ast.Name):
            known = [self.variable, *CONSTANTS]
            if n.id in FUNCTIONS:
                raise self._err(f"uses the function '{n.id}' without calling it; write {n.id}(x)", n)
            if n.id not in known:
                hint = did_you_mean(n.id, [*known, *FUNCTIONS])
                if hint == ".":
                    consts = one_of(list(CONSTANTS), word="and")
                    hint = f"; it knows the input '{self.variable}' and the constants {consts}."
                raise self._err(f"has the unknown name '{n.id}'{hint}", n)
        elif isinstance(n, ast.BinOp):
            if type(n.op) not in _BINARY:
                op = _OPERATOR_TEXT.get(type(n.op), type(n.op).__name__)
                raise FormulaError(f"has the operator '{op}'; a formula takes + - * / and **", self._op_col(n, op))
            self._check(n.left, depth + 1)
            self._check(n.right, depth + 1)
        elif isinstance(n, ast.UnaryOp):
            if type(n.op) not in _UNARY:
                raise self._err("takes the signs + and - only, no logic", n)
            self._check(n.operand, depth + 1)
        elif isinstance(n, ast.Call):
            if not isinstance(n.func, ast.Name) or n.func.id not in FUNCTIONS:
                name = n.func.id if isinstance(n.func, ast.Name) else ast.unparse(n.func)
                raise self._err(
                    f"calls '{name}', which is not one of its functions {one_of(list(FUNCTIONS))}"
                    + did_you_mean(name, list(FUNCTIONS)).rstrip("."),
                    n,
                )
            name = n.func.id
            if n.keywords or any(isinstance(a, ast.Starred) for a in n.args):
                raise self._err(
                    f"calls '{name}' with an argument by name or unpacked ('*'); it takes one argument, by "
                    f"position: {name}({self.variable})",
                    n,
                )
            if len(n.args) != 1:
                raise self._err(
                    f"calls '{name}' with {len(n.args)} arguments; it takes one: {name}({self.variable})", n
                )
            self._check(n.args[0], depth + 1)
        else:
            raise self._err(
                f"cannot contain {_describe(n)}; a formula takes numbers, '{self.variable}', "
                "+ - * / ** and the functions " + one_of(list(FUNCTIONS), word="and"),
                n,
            )

    def _op_col(self, n: ast.BinOp, op: str) -> int:
        """The column of a binary operator: after its left operand, at the operator's text."""
        end = getattr(n.left, "end_col_offset", n.col_offset)
        body = str(self).strip()
        at = body.find(op, end)
        return self._lead + (at if at >= 0 else n.col_offset)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return np.broadcast_to(np.asarray(self._eval(self.tree, np.asarray(x, dtype=float)), float), np.shape(x))

    def _eval(self, n: ast.AST, x: np.ndarray) -> Any:
        if isinstance(n, ast.Constant):
            return float(n.value)
        if isinstance(n, ast.Name):
            return x if n.id == self.variable else CONSTANTS[n.id]
        if isinstance(n, ast.BinOp):
            return _BINARY[type(n.op)](self._eval(n.left, x), self._eval(n.right, x))
        if isinstance(n, ast.UnaryOp):
            return _UNARY[type(n.op)](self._eval(n.operand, x))
        assert isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
        return FUNCTIONS[n.func.id](self._eval(n.args[0], x))


def _describe(n: ast.AST) -> str:
    names = {
        ast.Compare: "a comparison",
        ast.BoolOp: "'and'/'or'",
        ast.IfExp: "an 'if'",
        ast.Attribute: "an attribute",
        ast.Subscript: "an index",
        ast.Lambda: "a lambda",
        ast.Tuple: "a tuple",
        ast.List: "a list",
    }
    return names.get(type(n), f"a {type(n).__name__}")


class FormulaField(Field):
    """A formula of one variable: checked at its line and at the column of the mistake inside its text."""

    def __init__(self, variable: str = "x", **kw: Any) -> None:
        super().__init__(**kw)
        self.variable = variable

    def check(self, node: Node, ctx: Context, what: str) -> Any:
        if not isinstance(node.value, str):
            return ctx.error(
                f"{what} must be a formula of '{self.variable}' such as 'sin(x) / 2', not {describe(node)}.", node.loc
            )
        try:
            return Formula(node.value, self.variable)
        except FormulaError as exc:
            end = "" if str(exc).endswith((".", "?")) else "."
            return ctx.error(f"{what} {exc}{end}", inside(node, exc.col))


def inside(node: Node, col: int) -> Location:
    """The location of column ``col`` (from 0) of a scalar's text: exact for a one-line scalar, quoted or
    plain; the scalar's start for one written over several lines."""
    text = node.text if node.text is not None else str(node.value)
    if "\n" in text or "\n" in str(node.value):
        return node.loc
    return Location(node.loc.file, node.loc.line, node.loc.col + col + (1 if node.quoted else 0))
