"""The thesis' design method (chapters 5 and 6.2) as located warnings on a built graph.

The thesis converts its Simulink controller to hardware by a few rules that this module checks, each a
:class:`~ugvhdl.errors.DesignWarning` at the place to change:

1. **No costly math in a feedback loop within one sample** (chapter 5.1, 6.2): a division, a square root, a
   CORDIC or any other serial loop on the path from a state register back to its own next value. Every sample
   waits for it before the state can be updated, so no pipelining hides its cycles. The path is followed
   through the op graphs of the blocks and across the connections, so a loop closed outside a block (through
   a ``delay``) is seen as well as one inside it.
2. **A product or quotient by a power of two is a shift** (chapter 5.2, "whenever a divide by can be replaced
   by a divide by 2^n, this should be considered"): a ``gain`` of ±2^n, a ``mul`` or a ``divide`` by a
   constant ±2^n, an ``expr`` product by a literal or parameter ±2^n. A shift moves the binary point: it is
   exact for every n and keeps the value's width, where the product quantises the constant into a gain format
   and grows by its width, and a division runs its iterations.
3. **A square root that only feeds comparisons is not needed** (chapter 6.2, equation 6.1): the root is
   monotonic, so the comparison of the squares gives the same answer (the planner compares ``dx² + dy²`` with
   ``threshold²``).

A named value of exactly ±1 (a gain, a parameter, a constant block) is not warned about as a power of two: it
is the neutral value of a knob that is tuned (the thesis' heading gain ``kp: 1.0``); a literal ``x * 1`` is.
"""

from __future__ import annotations

import ast
import math
from collections import defaultdict
from collections.abc import Iterator
from typing import TYPE_CHECKING

from ..errors import DesignWarning, Location
from ..fixed import Format
from ..ops.graph import Loop, Op

if TYPE_CHECKING:
    from ..blocks import Block
    from .graph import Graph

__all__ = ["COSTLY", "method_warnings"]

#: The block types that are costly math in the thesis' sense (its "CORDIC block set", chapter 5.2), as named in
#: a message. Any op of kind ``loop`` (a serial iteration, in any block) is costly too.
COSTLY: dict[str, str] = {
    "divide": "a division",
    "sqrt": "a square root",
    "atan2": "a CORDIC",
    "sin_cos": "a CORDIC",
}

Node = tuple[str, int]  # (block name, op index in its datapath)


def method_warnings(graph: Graph) -> list[DesignWarning]:
    """Every warning of the thesis' design method on ``graph`` (see the module)."""
    return [*_costly_in_loops(graph), *_power_of_two_products(graph), *_compared_roots(graph)]


# --- 1. costly math on a state's path within one sample -------------------------------------------------------


def _args(o: Op) -> tuple[Op, ...]:
    """The arguments the hardware uses: an ``ideal`` op passes on its first, the others are the float model's."""
    return o.args[:1] if o.kind == "ideal" else o.args


class _Flow:
    """The data flow of one sample across the whole graph: each op's hardware arguments and readers, with a
    block's input op joined to the output op of the block that drives it. State registers are where a sample
    begins (their read) and ends (their next value); nothing flows through them within the sample."""

    def __init__(self, graph: Graph) -> None:
        self.graph = graph
        self.ops: dict[Node, Op] = {}
        self.readers: defaultdict[Node, list[Node]] = defaultdict(list)
        self.sources: defaultdict[Node, list[Node]] = defaultdict(list)
        for name, b in graph.blocks.items():
            for o in b.datapath.live():
                self.ops[(name, o.index)] = o
                for a in _args(o):
                    self.readers[(name, a.index)].append((name, o.index))
                    self.sources[(name, o.index)].append((name, a.index))
        for e in graph.edges:
            if e.src.block is None or e.dst.block is None:
                continue
            out = graph.blocks[e.src.block].datapath.outputs.get(e.src.port)
            inp = graph.blocks[e.dst.block].datapath.inputs.get(e.dst.port)
            if out is None or inp is None:
                continue
            src, dst = (e.src.block, out.index), (e.dst.block, inp.index)
            self.ops.setdefault(dst, inp)
            self.readers[src].append(dst)
            self.sources[dst].append(src)

    @staticmethod
    def _closure(start: Node, step: defaultdict[Node, list[Node]]) -> set[Node]:
        seen, stack = {start}, [start]
        while stack:
            for n in step[stack.pop()]:
                if n not in seen:
                    seen.add(n)
                    stack.append(n)
        return seen

    def on_loop(self, block: str, state: str) -> set[Node]:
        """The ops on a path from ``state``'s read to its next value within one sample (empty: no such path)."""
        st = self.graph.blocks[block].datapath.states[state]
        if st.next is None or st.next is st.read:
            return set()
        ahead = self._closure((block, st.read.index), self.readers)
        end = (block, st.next.index)
        if end not in ahead:
            return set()
        return ahead & self._closure(end, self.sources)


def _costly_in_loops(graph: Graph) -> list[DesignWarning]:
    flow = _Flow(graph)
    # what is costly (a block of a costly type, or a serial loop of another block) -> the states it delays
    found: dict[tuple[str, Loop | None], list[tuple[str, str]]] = {}
    for name, b in graph.blocks.items():
        for state in b.datapath.states:
            for blk, idx in sorted(flow.on_loop(name, state)):
                o = flow.ops[(blk, idx)]
                if graph.blocks[blk].TYPE in COSTLY:
                    key: tuple[str, Loop | None] = (blk, None)
                elif o.kind == "loop":
                    key = (blk, o.attrs["loop"])
                else:
                    continue
                if (name, state) not in found.setdefault(key, []):
                    found[key].append((name, state))
    out = []
    for (blk, lp), states in found.items():
        c = graph.blocks[blk]
        if lp is None:
            n = c.p.get("iterations")
            what = f"{COSTLY[c.TYPE]} of {n} iterations" if n is not None else COSTLY[c.TYPE]
            cycles = c.latency
        else:
            what = f"a serial loop of {lp.n} iterations ({', '.join(repr(s) for s in lp.names)})"
            cycles = c.schedule.loops[lp].cycles if lp in c.schedule.loops else c.latency
        out.append(
            DesignWarning(
                f"block '{blk}' ({c.TYPE}): {what} inside a feedback loop within one sample: "
                f"{_states(blk, states)} back to its next value through it, so every sample waits its {cycles} "
                "cycles before the state is updated, and no pipelining can hide them; compute it from values "
                "outside the loop, or with fewer iterations (thesis, chapters 5.1 and 6.2).",
                c.loc(),
            )
        )
    return out


def _and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _states(owner: str, states: list[tuple[str, str]]) -> str:
    """``state 'y' leads``, ``the states 'index' and 'arrived' of block 'planner' lead``: the states, by block,
    the block named where it is not ``owner``."""
    by_block: dict[str, list[str]] = {}
    for b, s in states:
        by_block.setdefault(b, []).append(f"'{s}'")
    listed = _and([_and(names) + ("" if b == owner else f" of block '{b}'") for b, names in by_block.items()])
    return f"state {listed} leads" if len(states) == 1 else f"the states {listed} lead"


def _warn(b: Block, message: str, param: str | None = None, *, loc: Location | None = None) -> DesignWarning:
    """A warning on block ``b`` in the words of ``Block.warn``, at ``loc`` or ``param``'s line."""
    return DesignWarning(f"block '{b.name}' ({b.TYPE}): {message}", loc or b.loc(param))


# --- 2. a product or quotient by a power of two ---------------------------------------------------------------


def _power(value: float) -> int | None:
    """n where ``|value|`` is exactly 2^n, else None."""
    if value == 0 or not math.isfinite(value):
        return None
    m, e = math.frexp(abs(value))
    return e - 1 if m == 0.5 else None


def _pow_text(value: float, n: int) -> str:
    return f"{'-' if value < 0 else ''}2^{n}"


def _shift_text(x: str, value: float, n: int) -> str:
    """``x`` times ``value`` = ±2^n as a shift: ``x << 2``, ``x >> 1``, ``-(x << 3)``, ``x``, ``-x``."""
    s = x if n == 0 else f"{x} << {n}" if n > 0 else f"{x} >> {-n}"
    if value > 0:
        return s
    return f"-{x}" if n == 0 else f"-({s})"


def _shifted(fmt: Format, value: float, n: int) -> Format:
    """The exact format of a value of ``fmt`` times ``value`` = ±2^n."""
    f = fmt.shift_result(n)
    return f if value > 0 else f.neg_result()


def _constant_source(graph: Graph, b: Block, port: str) -> tuple[float, str] | None:
    """The value of a constant that drives ``port`` of ``b`` (a block whose output is a constant op, such as a
    ``constant`` block), if it is exact in its format, and the block's name."""
    e = next((e for e in graph.inputs_of(b.name) if e.dst.port == port), None)
    if e is None or e.src.block is None or e.conn.resize is not None:
        return None
    o = graph.blocks[e.src.block].datapath.outputs.get(e.src.port)
    if o is None or o.kind != "const":
        return None
    q = o.attrs["raw"] * 2.0**-o.fmt.frac
    return (q, e.src.block) if q == o.attrs["real"] else None


def _power_of_two_products(graph: Graph) -> list[DesignWarning]:
    out = []
    for b in graph.blocks.values():
        if b.TYPE == "gain":
            value, _q, fmt = b.constants["gain"]
            n = _power(value)
            if n is not None and n != 0:
                exact = _shifted(b.in_formats["in"], value, n)
                out.append(
                    _warn(
                        b,
                        f"its gain {value:g} is {_pow_text(value, n)}, a shift written as a general product; write "
                        f"it as the shift '{_shift_text('x', value, n)}' in an expr block, which moves the binary "
                        f"point exactly for any power of two ({exact}), where the product quantises the gain into "
                        f"{fmt} and grows to {b.product_format} (thesis, chapter 5.2).",
                        "gain",
                    )
                )
        elif b.TYPE in ("mul", "divide"):
            for port, other in (("a", "b"), ("b", "a")) if b.TYPE == "mul" else (("b", "a"),):
                found = _constant_source(graph, b, port)
                if found is None:
                    continue
                value, src = found
                n = _power(value)
                if n is None or n == 0:
                    continue
                if b.TYPE == "mul":
                    exact = _shifted(b.in_formats[other], value, n)
                    message = (
                        f"its input '{port}' is {value:g} ({_pow_text(value, n)}, block '{src}'), so the product "
                        f"is a shift written as a general product; write it as the shift "
                        f"'{_shift_text(other, value, n)}' in an expr block, which is exact ({exact}), where the "
                        f"product grows to {b.product_format} (thesis, chapter 5.2)."
                    )
                else:
                    message = (
                        f"its divisor 'b' is {value:g} ({_pow_text(value, n)}, block '{src}'), so the division is "
                        f"a shift: '{_shift_text('a', 1 / value, -n)}' in an expr block is exact and takes no "
                        f"cycle, where the division takes {b.p['iterations']} iterations and {b.latency} cycles "
                        "(thesis, chapter 5.2)."
                    )
                out.append(_warn(b, message, loc=b.spec.inputs[port].loc))
                break
        elif b.TYPE == "expr":
            out += _expr_products(b)
    return out


def _literal(n: ast.AST) -> float | None:
    """The value of a number literal (``4``, ``0.25``, ``-2``), exactly."""
    neg = isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub)
    c = n.operand if neg else n  # type: ignore[attr-defined]
    if not isinstance(c, ast.Constant) or isinstance(c.value, bool) or not isinstance(c.value, int | float):
        return None
    v = float(c.value)  # exact: a literal of an expression has at most 64 bits
    return -v if neg else v


def _walk(n: ast.AST, parent: ast.AST | None = None) -> Iterator[tuple[ast.AST, ast.AST | None]]:
    yield n, parent
    for c in ast.iter_child_nodes(n):
        yield from _walk(c, n)


def _expr_products(b: Block) -> list[DesignWarning]:
    """``x * c`` in an expr block's assignments, c a power of two: a literal, or a parameter exact in its
    format; a product of constants (folded when the design is checked) is none."""
    prog = b.program  # type: ignore[attr-defined]
    params = {name: b.constants[name] for name in b.params_}  # type: ignore[attr-defined]
    constant = set(params)  # names whose value is a constant: parameters, and results of constants only

    def is_constant(n: ast.AST) -> bool:
        return all(x.id in constant for x in ast.walk(n) if isinstance(x, ast.Name))

    out = []
    for stmt in prog.tree.body:
        if not isinstance(stmt, ast.Assign) or len(stmt.targets) != 1 or not isinstance(stmt.targets[0], ast.Name):
            continue
        for node, parent in _walk(stmt.value):
            if not (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult)):
                continue
            for side, other in ((node.right, node.left), (node.left, node.right)):
                value = _literal(side)
                name = side.id if isinstance(side, ast.Name) and side.id in params else None
                if name is not None:
                    wanted, q, _fmt = params[name]
                    value = q if q == wanted else None
                n = None if value is None else _power(value)
                if value is None or n is None or (name is not None and n == 0) or is_constant(other):
                    continue
                x = prog.text(other)
                if not isinstance(other, ast.Name | ast.Call | ast.Constant):
                    x = f"({x})"
                shift = _shift_text(x, value, n)
                if n != 0 and value > 0 and isinstance(parent, ast.BinOp | ast.UnaryOp):
                    shift = f"({shift})"  # a shift binds less tightly than + - * and unary minus
                what = f"its parameter '{name}' = {value:g}" if name is not None else f"{value:g}"
                out.append(
                    DesignWarning(
                        f"block '{b.name}' (expr): '{prog.text(node)}' multiplies by {what} "
                        f"({_pow_text(value, n)}), a shift written as a general product; write '{shift}', which "
                        "moves the binary point exactly for any power of two (thesis, chapter 5.2).",
                        prog.loc(side),
                    )
                )
                break
        if is_constant(stmt.value) and stmt.targets[0].id not in b.states:  # type: ignore[attr-defined]
            constant.add(stmt.targets[0].id)
    return out


# --- 3. a square root that only feeds comparisons -------------------------------------------------------------


def _only_compared(b: Block, port: str) -> bool:
    """The input ``port`` of ``b`` is read by comparisons only (through resizes and shifts, which keep the
    order), at least one, and is not itself an output or a state's next value (an input read by nothing, a
    matvec column of zeros, is not compared)."""
    dp = b.datapath
    start = dp.inputs.get(port)
    if start is None:
        return False
    ends = {o.index for o in dp.outputs.values()} | {s.next.index for s in dp.states.values() if s.next is not None}
    live = dp.live()
    readers: defaultdict[int, list[Op]] = defaultdict(list)
    for o in live:
        for a in _args(o):
            readers[a.index].append(o)
    stack, seen, compared = [start], set(), False
    while stack:
        o = stack.pop()
        if o.index in seen:
            continue
        seen.add(o.index)
        if o.index in ends:
            return False
        for r in readers[o.index]:
            if r.kind == "compare":
                compared = True
            elif r.kind in ("resize", "shift"):
                stack.append(r)
            else:
                return False
    return compared


def _compared_roots(graph: Graph) -> list[DesignWarning]:
    out = []
    for b in graph.blocks.values():
        if b.TYPE != "sqrt":
            continue
        sinks = [e for e in graph.edges if e.src.block == b.name]
        if not sinks or any(e.dst.block is None for e in sinks):
            continue
        readers = []
        for e in sinks:
            r = graph.blocks[e.dst.block]  # type: ignore[index]
            if not _only_compared(r, e.dst.port):
                break
            label = f"block '{r.name}' ({r.TYPE})"
            if label not in readers:
                readers.append(label)
        else:
            listed = _and(readers)
            out.append(
                _warn(
                    b,
                    f"its root only feeds comparisons, in {listed}; a square root is monotonic, so compare its "
                    "input with the square of the other side instead (the planner compares dx² + dy² with "
                    f"threshold², equation 6.1), which saves its {b.p['iterations']} iterations and "
                    f"{b.latency} cycles (thesis, chapter 6.2).",
                )
            )
    return out
