"""Two interpreters of a datapath over a batch of trucks: the float64 reference and the bit-true model.

Each compiles the op list once into one Python function of numpy expressions, one line per op (the source
is kept on the model for reading: ``FixedModel(dp).source``), so a sample costs the numpy operations and
nothing per op besides. The bit-true model decides per op, from the formats alone, whether the exact result
can be computed in ``int64`` (every intermediate inside 63 bits) and then writes plain numpy operators;
otherwise it calls :mod:`ugvhdl.fixed.model`, which is exact for any width (Python ints). Both paths give
the same integers; the tests compare them against APyTypes and against the hardware.

The float model reads the ops as real arithmetic: a resize is the identity, a constant is the value the design
asked for, a shift is a multiplication by a power of two, and an ``ideal`` op evaluates its reference function.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from ..fixed import Format, Overflow, Rounding
from ..fixed import model as fx
from .graph import BIT, Datapath, Loop, Op

__all__ = ["FixedModel", "FloatModel"]

_CMP = {"<": "<", "<=": "<=", "==": "==", "!=": "!=", ">": ">", ">=": ">="}


def _mag(fmt: Format) -> int:
    """Every raw of ``fmt`` lies in [-2**b, 2**b)."""
    return fmt.width - 1 if fmt.signed else fmt.width


def _int64(*mags: int) -> bool:
    return max(mags) <= 62


def _raw(x: Any) -> Any:
    """A one-bit value as an integer raw (comparisons give booleans)."""
    if isinstance(x, np.ndarray) and x.dtype == bool:
        return x.astype(np.int64)
    if isinstance(x, (bool, np.bool_)):
        return int(x)
    return x


def _batch(v: Any, n: int, wide: bool) -> Any:
    """A result for every truck (a constant is a Python int, a comparison a boolean)."""
    v = _raw(v)
    if isinstance(v, np.ndarray) and v.shape == (n,):
        return v
    return np.full(n, v, dtype=object if wide else np.int64)


def _float_batch(v: Any, n: int) -> Any:
    if isinstance(v, np.ndarray) and v.shape == (n,):
        return v
    return np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()


class _Compiled(ABC):
    """One generated function ``step(ins, state, n)`` and the names it uses."""

    model: str

    def __init__(self, dp: Datapath) -> None:
        self.dp = dp
        self.ns: dict[str, Any] = {"np": np, "fx": fx, "_raw": _raw, "_batch": _batch, "_fb": _float_batch}
        self._loops: dict[Loop, str] = {}  # a loop -> the variable of its results (the first result computes)
        live = dp.live(self.model)
        scalar: set[int] = set()  # ops whose value may be a Python scalar (computed from constants only)
        lines = ["def step(ins, state, n):"]
        for o in live:
            if o.kind == "input":
                lines.append(f"    v{o.index} = ins[{o.attrs['port']!r}]")
            elif o.kind == "state":
                lines.append(f"    v{o.index} = state[{o.attrs['state']!r}]")
            else:
                if o.kind == "const" or all(a.index in scalar for a in o.args if a.kind != "const"):
                    scalar.add(o.index)
                lines.append(f"    v{o.index} = {self.expr(o)}")
        outs = ", ".join(f"{p!r}: {self.result(o, scalar)}" for p, o in dp.outputs.items())
        new = ", ".join(
            f"{s.name!r}: "
            + (self.state_result(s.next, s.discrete, scalar) if s.next is not None else f"state[{s.name!r}]")
            for s in dp.states.values()
        )
        lines.append(f"    return {{{outs}}}, {{{new}}}{self.extra()}")
        self.source = "\n".join(lines) + "\n"
        code = compile(self.source, f"<{self.model} model of block '{dp.owner}'>", "exec")
        exec(code, self.ns)  # the source is generated above from the op list, never from user text
        self.step: Callable[..., Any] = self.ns["step"]

    def loop_expr(self, o: Op, a: list[str]) -> str:
        """A ``loop`` result: the first result of a loop runs its body ``n`` times (into a tuple ``L<index>``
        of all its results), the others read that tuple."""
        lp: Loop = o.attrs["loop"]
        if lp in self._loops:
            return f"{self._loops[lp]}[{o.attrs['j']}]"
        self._loops[lp] = name = f"L{o.index}"
        run = self.bind(o, "LOOP", self.loop_runner(lp))
        return f"({name} := {run}(({', '.join(a)},), n))[{o.attrs['j']}]"

    @abstractmethod
    def loop_runner(self, lp: Loop) -> Callable[[tuple[Any, ...], int], tuple[Any, ...]]:
        """A function of the carried values' start and the batch size that runs the loop's body ``n`` times."""

    def bind(self, o: Op, key: str, value: Any) -> str:
        name = f"{key}{o.index}"
        self.ns[name] = value
        return name

    @abstractmethod
    def expr(self, o: Op) -> str:
        """The numpy expression of one op, over the variables ``v<index>`` of its arguments."""

    @abstractmethod
    def result(self, o: Op, scalar: set[int]) -> str:
        """The expression of an output: a value for every truck of the batch."""

    def state_result(self, o: Op, discrete: bool, scalar: set[int]) -> str:
        return self.result(o, scalar)

    def extra(self) -> str:
        return ""


class FixedModel(_Compiled):
    """The bit-true model of a datapath: raw integers in, raw integers and overflow flags out."""

    model = "fixed"

    def run(self, ins: dict[str, Any], state: dict[str, Any], n: int) -> tuple[dict[str, Any], dict[str, Any], dict]:
        """One sample: outputs, the new state and the overflow masks per signal."""
        return self.step(ins, state, n)

    def extra(self) -> str:
        masks = []
        for signal, flags in self.dp.events.items():
            e = f"v{flags[0].index}"
            for f in flags[1:]:
                e = f"np.logical_or({e}, v{f.index})"
            masks.append(f"{signal!r}: {e}")
        return f", {{{', '.join(masks)}}}"

    def result(self, o: Op, scalar: set[int]) -> str:
        if o.index in scalar or o.fmt == BIT:
            return f"_batch(v{o.index}, n, {not _int64(_mag(o.fmt))})"
        return f"v{o.index}"

    def expr(self, o: Op) -> str:
        k = o.kind
        a = [
            f"_raw(v{x.index})" if x.fmt == BIT and k not in ("and", "or", "not", "select") else f"v{x.index}"
            for x in o.args
        ]
        fa = [x.fmt for x in o.args]
        if k == "const":
            return repr(o.attrs["raw"])
        if k in ("add", "sub"):
            r = o.fmt
            sa, sb = r.frac - fa[0].frac, r.frac - fa[1].frac
            if _int64(_mag(r) + 1, _mag(fa[0]) + sa, _mag(fa[1]) + sb):
                sign = "+" if k == "add" else "-"
                return f"{_shl(a[0], sa)} {sign} {_shl(a[1], sb)}"
            return f"fx.{k}({a[0]}, {self.bind(o, 'A', fa[0])}, {a[1]}, {self.bind(o, 'B', fa[1])})[0]"
        if k == "mul":
            if _int64(_mag(o.fmt)):
                return f"{a[0]} * {a[1]}"
            return f"fx.mul({a[0]}, {self.bind(o, 'A', fa[0])}, {a[1]}, {self.bind(o, 'B', fa[1])})[0]"
        if k == "neg":
            if _int64(_mag(o.fmt)):
                return f"-{a[0]}"
            return f"fx.neg({a[0]}, {self.bind(o, 'A', fa[0])})[0]"
        if k in ("shift", "ideal"):
            return a[0]
        if k == "vshift":  # floor(x / 2**i): numpy's and Python's >> shift arithmetically
            return f"{a[0]} >> {a[1]}"
        if k == "loop":
            return self.loop_expr(o, a)
        if k == "resize":
            return self._resize(o, a[0], fa[0], o.fmt, o.attrs["rounding"], o.attrs["overflow"])
        if k == "overflows":
            src, dst = self.bind(o, "A", fa[0]), self.bind(o, "D", o.attrs["to"])
            return f"fx.overflows({a[0]}, {src}, {dst}, {self.bind(o, 'R', o.attrs['rounding'])})"
        if k == "compare":
            f = max(fa[0].frac, fa[1].frac)
            sa, sb = f - fa[0].frac, f - fa[1].frac
            if _int64(_mag(fa[0]) + sa, _mag(fa[1]) + sb):
                return f"{_shl(a[0], sa)} {_CMP[o.attrs['op']]} {_shl(a[1], sb)}"
            return (
                f"fx.compare({o.attrs['op']!r}, {a[0]}, {self.bind(o, 'A', fa[0])}, {a[1]}, {self.bind(o, 'B', fa[1])})"
            )
        if k in ("and", "or", "not"):
            return f"np.logical_{k}({', '.join(a)})"
        if k == "select":
            x, y = (f"_raw({v})" if f == BIT else v for v, f in zip(a[1:], fa[1:], strict=True))
            if not _int64(_mag(o.fmt)):
                return f"np.where({a[0]}, np.asarray({x}, dtype=object), np.asarray({y}, dtype=object))"
            return f"np.where({a[0]}, {x}, {y})"
        if k == "rom":
            table = np.asarray(o.attrs["table"], dtype=np.int64 if _int64(_mag(o.fmt)) else object)
            return f"{self.bind(o, 'T', table)}[{a[0]}]"
        raise ValueError(f"The bit-true model has no rule for the op kind '{k}'.")

    def loop_runner(self, lp: Loop) -> Callable[[tuple[Any, ...], int], tuple[Any, ...]]:
        body = FixedModel(lp.body)
        wide = [not _int64(_mag(o.fmt)) for o in lp.body.outputs.values()]
        keys = list(lp.body.outputs)

        def run(start: tuple[Any, ...], n: int) -> tuple[Any, ...]:
            c = {k: _batch(v, n, w) for k, v, w in zip(keys, start, wide, strict=True)}
            for it in range(lp.n):
                c, _, _ = body.step({"i": it, **c}, {}, n)
            return tuple(_batch(c[k], n, w) for k, w in zip(keys, wide, strict=True))

        return run

    def _resize(self, o: Op, x: str, src: Format, dst: Format, rnd: Rounding, ovf: Overflow) -> str:
        d = src.frac - dst.frac
        holds = (src.signed == dst.signed or dst.signed) and dst.int_bits - (
            0 if dst.signed == src.signed else 1
        ) >= src.int_bits
        if _int64(_mag(src) + max(0, -d), _mag(dst)) and d <= 62:
            if holds and (d <= 0 or rnd is Rounding.TRUNCATE):  # no carry, every value fits: no overflow
                return f"{x} >> {d}" if d > 0 else _shl(x, -d)
            if d <= 0:
                q = _shl(x, -d)
            elif rnd is Rounding.TRUNCATE:
                q = f"({x} >> {d})"
            elif rnd is Rounding.ROUND:  # fixed.model._quantize_raw, on int64
                q = f"(({x} >> {d}) + ((({x} & {(1 << d) - 1}) + {1 << (d - 1)} + ({x} >> {_mag(src)})) >> {d}))"
            else:
                q = f"(({x} >> {d}) + ((({x} & {(1 << d) - 1}) + {(1 << (d - 1)) - 1} + (({x} >> {d}) & 1)) >> {d}))"
            if ovf is Overflow.SATURATE:
                return f"np.clip({q}, {dst.min_raw}, {dst.max_raw})"
            mask = (1 << dst.width) - 1
            if dst.signed:
                off = 1 << (dst.width - 1)
                return f"(({q} + {off}) & {mask}) - {off}"
            return f"{q} & {mask}"
        names = [self.bind(o, key, v) for key, v in (("A", src), ("D", dst), ("R", rnd), ("O", ovf))]
        return f"fx.resize({x}, {', '.join(names)})"


def _shl(x: str, s: int) -> str:
    return f"({x} << {s})" if s else x


class FloatModel(_Compiled):
    """The float64 reference of a datapath: real arithmetic, no quantisation anywhere."""

    model = "float"

    def run(self, ins: dict[str, Any], state: dict[str, Any], n: int) -> tuple[dict[str, Any], dict[str, Any]]:
        return self.step(ins, state, n)

    def result(self, o: Op, scalar: set[int]) -> str:
        return f"_fb(v{o.index}, n)" if o.index in scalar else f"v{o.index}"

    def state_result(self, o: Op, discrete: bool, scalar: set[int]) -> str:
        # A discrete state (a waypoint index, a flag) holds integers in the float model too.
        return f"np.asarray(v{o.index}).astype(np.int64)" if discrete else self.result(o, scalar)

    def loop_runner(self, lp: Loop) -> Callable[[tuple[Any, ...], int], tuple[Any, ...]]:
        body = FloatModel(lp.body)
        keys = list(lp.body.outputs)

        def run(start: tuple[Any, ...], n: int) -> tuple[Any, ...]:
            c = {k: _float_batch(v, n) for k, v in zip(keys, start, strict=True)}
            for it in range(lp.n):
                c, _ = body.step({"i": it, **c}, {}, n)
            return tuple(_float_batch(c[k], n) for k in keys)

        return run

    def expr(self, o: Op) -> str:
        k = o.kind
        a = [f"v{x.index}" for x in o.args]
        if k == "const":
            return repr(o.attrs["real"])
        if k == "resize":
            return a[0]
        if k == "shift":
            return f"{a[0]} * {2.0 ** o.attrs['n']!r}"
        if k == "vshift":
            return f"np.ldexp({a[0]}, -np.asarray({a[1]}, dtype=np.int64))"
        if k == "loop":
            return self.loop_expr(o, a)
        ops = {"add": "+", "sub": "-", "mul": "*"}
        if k in ops:
            return f"{a[0]} {ops[k]} {a[1]}"
        if k == "neg":
            return f"np.negative({a[0]})"
        if k in ("and", "or", "not"):
            return f"np.logical_{k}({', '.join(a)})"
        if k == "compare":
            return f"{a[0]} {_CMP[o.attrs['op']]} {a[1]}"
        if k == "select":
            return f"np.where({a[0]}, {a[1]}, {a[2]})"
        if k == "rom":
            table = self.bind(o, "T", np.asarray(o.attrs["reals"], dtype=float))
            return f"{table}[np.asarray({a[0]}).astype(np.int64)]"
        if k == "ideal":
            return f"{self.bind(o, 'F', o.attrs['fn'])}({', '.join(a[1:])})"
        raise ValueError(f"The float model has no rule for the op kind '{k}'.")
