"""Hardware cost: a fast model for the search, calibrated against (and checked by) real synthesis.

Synthesis takes seconds to tens of seconds per design, too slow for the inner loop of a search. The model
reads the design's RTL as Amaranth elaborates it (RTLIL, before any optimisation, about half a second) and
counts, per cell kind, the bits that cost LUTs on a 4-input-LUT Xilinx part: adders and subtractors (one LUT
per bit on the carry chain), comparisons, multiplexers, logic, and the adders that join the partial products
of a multiplier wider than one MULT18X18. Flip-flops are the register bits; multipliers are counted the way
yosys' ``mul2dsp`` splits them (18-bit signed slices, a constant power of two is a shift). The LUT estimate
is a linear function of these counts whose coefficients are fitted (least squares, non-negative) to real
syntheses; :func:`calibrate` does that and reports the fit's error on designs it did not see.

The before/after numbers of a proposal never come from the model: :func:`synthesis_figures` runs yosys.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..ir import Graph

__all__ = [
    "FEATURES",
    "CostEstimate",
    "CostModel",
    "calibrate",
    "default_model",
    "rtl_features",
    "synthesis_figures",
]

#: The counts the LUT estimate is linear in (plus a constant).
FEATURES = ("addsub", "add", "sub", "cmp", "cmp_const", "mux", "logic", "mult_join")

_CELL = re.compile(r"^\s*cell \\?(\$\w+) \S+\n((?:\s+(?:parameter|connect) .*\n)*)\s*end", re.M)
_PARAM = re.compile(r"parameter \\(\w+) (-?\d+)")
_CONNECT = re.compile(r"connect \\(\w+) (.*)")
_ALIAS = re.compile(r"^connect (\\\S+|\$\d+) (.*)$", re.M)
_WIRE = re.compile(r"(\$\d+|\\[\w.$]+)(?=\s|\[|$|\})")
_CONST = re.compile(r"^(\d+)'([01xz]+)$")
_DFF = ("$dff", "$adff", "$sdff", "$dffe", "$adffe", "$sdffe", "$sdffce", "$dffsr", "$dffsre", "$aldff")

_CALIBRATION = Path(__file__).with_name("calibration.json")


def _const(text: str) -> int | None:
    m = _CONST.match(text.strip())
    if m is None or set(m.group(2)) - {"0", "1"}:
        return None
    return int(m.group(2), 2)


def _slices(width: int) -> int:
    """MULT18X18 slices along one operand: 18 bits signed in the first, 17 more in each further one."""
    return 1 if width <= 18 else 1 + math.ceil((width - 18) / 17)


def _wires(value: str) -> set[str]:
    return set(_WIRE.findall(value))


def rtl_features(graph: Graph) -> dict[str, float]:
    """Bit counts of the design's RTL per cell kind, and the register bits and multipliers it needs.

    A multiplexer choosing between a sum and a difference (``Mux(up, x + y, x - y)``, each CORDIC stage) is
    one add/sub per bit after synthesis; it is counted as ``addsub`` once, not as an adder, a subtractor and a
    multiplexer (so is the emitter's own one-chain form of it, an ``$add`` of an operand XOR the mode bit, and
    of a conditional negation). A comparison with zero that only tests the sign costs nothing.

    Each block is converted on its own and remembered by what determines its hardware (type, parameters,
    formats, the contents of its ROMs such as the waypoints), so that a search, which changes a few blocks per
    candidate, converts only those; the top level (input, valid and output registers) is counted from the
    graph.
    """
    from ..rtl.controller import block_hardware

    f = dict.fromkeys((*FEATURES, "ffs", "mults"), 0.0)
    for name in graph.blocks:
        expose = name == graph.planner  # the controller exposes only the planner's state (its status ports)
        key = _signature(graph, name, expose)
        feats = _BLOCK_FEATURES.get(key)
        if feats is None:  # only a block that is converted is built (an unused Elaboratable would be warned of)
            feats = _block_features(block_hardware(graph, name, expose))
            if len(_BLOCK_FEATURES) > 4096:
                _BLOCK_FEATURES.clear()
            _BLOCK_FEATURES[key] = feats
        for k, v in feats.items():
            f[k] += v
    d = graph.design
    f["ffs"] += sum(p.format.width for p in d.inputs.values()) + sum(p.format.width for p in d.outputs.values())
    f["ffs"] += graph.latency + 2  # the valid chain and done
    for e in graph.edges:
        if e.conn.resize is not None:  # a resize at the top: rounding adder and saturation compare
            f["add"] += e.conn.resize.format.width
            f["cmp_const"] += graph.formats[e.src].width
    return f


_BLOCK_FEATURES: dict[str, dict[str, float]] = {}


def _signature(graph: Graph, name: str, expose_state: bool) -> str:
    b = graph.blocks[name]
    params = sorted((k, str(v)) for k, v in b.p.items())
    # The contents of the block's ROMs (the planner's waypoints) come from the mission, not from its parameters.
    rom = tuple(op.attrs["table"] for op in b.datapath.ops if op.kind == "rom")
    ins = sorted((p, str(f)) for p, f in graph.blocks[name].in_formats.items())
    return repr((b.TYPE, params, ins, rom, expose_state))


def _block_features(hw: Any) -> dict[str, float]:
    from amaranth.back import rtlil

    ports = [hw.valid, *(s.as_value() for s in hw.ins.values()), *(s.as_value() for s in hw.outs.values())]
    if hw.expose_state:
        ports += [s.as_value() for s in hw.state.values()]
    return _text_features(rtlil.convert(hw, name="block", ports=ports, emit_src=False))


def _aliases(text: str) -> dict[str, str]:
    """Module-level ``connect \\dst src`` whose source is (bits of) one wire: each op's value gets a named wire,
    so a cell may read its operand through such an alias rather than from the producing cell's output."""
    out: dict[str, str] = {}
    for m in _ALIAS.finditer(text):
        src = _wires(m.group(2))
        if len(src) == 1:
            out[m.group(1)] = next(iter(src))
    return out


def _resolve(wire: str, aliases: dict[str, str]) -> str:
    seen = set()
    while wire in aliases and wire not in seen:
        seen.add(wire)
        wire = aliases[wire]
    return wire


def _text_features(text: str) -> dict[str, float]:
    cells = []
    for m in _CELL.finditer(text):
        p = {k: int(v) for k, v in _PARAM.findall(m.group(2))}
        cells.append((m.group(1), p, dict(_CONNECT.findall(m.group(2)))))
    aliases = _aliases(text)
    producer: dict[str, int] = {}
    for i, (kind, _, conn) in enumerate(cells):
        if kind in ("$add", "$sub", "$neg") and "Y" in conn:
            for w in _wires(conn["Y"]):
                producer[w] = i

    def operands(i: int) -> tuple[str, ...]:
        conn = cells[i][2]
        return tuple(" ".join(sorted(_resolve(w, aliases) for w in _wires(conn.get(x, "")))) for x in ("A", "B"))

    merged: set[int] = set()
    addsub: dict[int, int] = {}
    for i, (kind, p, conn) in enumerate(cells):
        if kind != "$mux":
            continue
        a = {_resolve(w, aliases) for w in _wires(conn.get("A", ""))}
        b = {_resolve(w, aliases) for w in _wires(conn.get("B", ""))}
        if len(a) == 1 and len(b) == 1 and a <= producer.keys() and b <= producer.keys():
            pa, pb = producer[next(iter(a))], producer[next(iter(b))]
            kinds = {cells[pa][0], cells[pb][0]}
            # x + y against x - y (or -x against x + 0 ...): one add/sub; a choice between unrelated sums is not.
            same = kinds == {"$add", "$sub"} and operands(pa) in (operands(pb), operands(pb)[::-1])
            if kinds & {"$sub", "$neg"} and pa != pb and (same or "$neg" in kinds):
                addsub[i] = p.get("WIDTH", 0)
                merged.update((pa, pb))
    _one_chain_addsub(cells, aliases, addsub, merged)
    f = dict.fromkeys((*FEATURES, "ffs", "mults"), 0.0)
    for i, (kind, p, conn) in enumerate(cells):
        y = p.get("Y_WIDTH", 0)
        if i in addsub:
            f["addsub"] += addsub[i]
        elif i in merged:
            continue
        elif kind in _DFF:
            f["ffs"] += p.get("WIDTH", 0)
        elif kind in ("$add", "$alu"):
            f["add"] += y
        elif kind in ("$sub", "$neg"):
            f["sub"] += y
        elif kind in ("$lt", "$le", "$gt", "$ge", "$eq", "$ne"):
            consts = [_const(conn.get("A", "")), _const(conn.get("B", ""))]
            width = max(p.get("A_WIDTH", 0), p.get("B_WIDTH", 0))
            if 0 in consts and kind in ("$lt", "$ge"):
                continue  # a sign test: one bit, no logic
            f["cmp_const" if any(c is not None for c in consts) else "cmp"] += width
        elif kind == "$mux":
            f["mux"] += p.get("WIDTH", 0)
        elif kind == "$pmux":
            f["mux"] += p.get("WIDTH", 0) * p.get("S_WIDTH", 1)
        elif kind in ("$and", "$or", "$xor", "$xnor", "$not", "$logic_not", "$logic_and", "$logic_or"):
            f["logic"] += max(y, 1)
        elif kind.startswith("$reduce_"):
            f["logic"] += p.get("A_WIDTH", 0) / 3
        elif kind == "$mul":
            a_w, b_w = p.get("A_WIDTH", 0), p.get("B_WIDTH", 0)
            consts = [c for c in (_const(conn.get("A", "")), _const(conn.get("B", ""))) if c is not None]
            if any(c & (c - 1) == 0 for c in consts):
                continue  # times zero or a power of two: wiring
            n = _slices(a_w) * _slices(b_w)
            f["mults"] += n
            f["mult_join"] += (n - 1) * y
    return f


_BIT = re.compile(r"(\S+) \[(\d+)\]")


def _one_chain_addsub(
    cells: list[tuple[str, dict[str, int], dict[str, str]]],
    aliases: dict[str, str],
    addsub: dict[int, int],
    merged: set[int],
) -> None:
    """The emitter's one-chain adder-subtractor and conditional negation (``fixed.hdl.add_or_sub``,
    ``negate_if``): an ``$add`` of an operand XOR one repeated mode bit is one add/sub of the XOR's width, as
    the multiplexer of a sum and a difference was; the XOR and the sign extensions into it (``$or`` with zero)
    are part of it."""

    def repeated(spec: str) -> bool:
        bits = _BIT.findall(spec)
        return len(bits) > 1 and len(set(bits)) == 1

    made: dict[str, int] = {}
    for i, (kind, _, conn) in enumerate(cells):
        if kind in ("$xor", "$or") and "Y" in conn:
            for w in _wires(conn["Y"]):
                made[w] = i

    def feeding(i: int) -> set[int]:
        conn = cells[i][2]
        return {made[r] for x in ("A", "B") for w in _wires(conn.get(x, "")) if (r := _resolve(w, aliases)) in made}

    for i, (kind, _, _conn) in enumerate(cells):
        if kind != "$add" or i in merged:
            continue
        xors = [j for j in feeding(i) if cells[j][0] == "$xor" and any(repeated(cells[j][2].get(x, "")) for x in "AB")]
        if not xors:
            continue
        j = xors[0]
        addsub[i] = cells[j][1].get("Y_WIDTH", 0)
        merged.add(j)
        for k in feeding(i) | feeding(j):
            if cells[k][0] == "$or" and 0 in (_const(cells[k][2].get("A", "")), _const(cells[k][2].get("B", ""))):
                merged.add(k)


@dataclass
class CostEstimate:
    luts: float
    ffs: float
    mults: float
    cost: float

    def to_json(self) -> dict[str, float]:
        return {"luts": round(self.luts, 1), "ffs": self.ffs, "mults": self.mults, "cost": round(self.cost, 1)}


@dataclass
class CostModel:
    """``luts = const + sum(coef[k] * feature[k])``; ``cost = luts + mult_weight * mults``."""

    coef: dict[str, float]
    const: float = 0.0
    mult_weight: float = 64.0
    calibration: dict[str, Any] = field(default_factory=dict)

    def estimate(self, graph: Graph) -> CostEstimate:
        return self.from_features(rtl_features(graph))

    def from_features(self, f: dict[str, float]) -> CostEstimate:
        luts = self.const + sum(self.coef.get(k, 0.0) * f.get(k, 0.0) for k in FEATURES)
        return CostEstimate(luts, f["ffs"], f["mults"], luts + self.mult_weight * f["mults"])

    def to_json(self) -> dict[str, Any]:
        return {
            "coefficients": {k: round(v, 6) for k, v in self.coef.items()},
            "const": round(self.const, 3),
            "mult_weight": self.mult_weight,
            "calibration": self.calibration,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> CostModel:
        return cls(dict(d["coefficients"]), d.get("const", 0.0), d.get("mult_weight", 64.0), d.get("calibration", {}))


def default_model(mult_weight: float | None = None) -> CostModel:
    """The model calibrated on rc_truck variants and stored beside this module (see docs/wordlength.md)."""
    m = CostModel.from_json(json.loads(_CALIBRATION.read_text()))
    if mult_weight is not None:
        m.mult_weight = mult_weight
    return m


def _nnls(a: np.ndarray, b: np.ndarray, iters: int = 500) -> np.ndarray:
    """Non-negative least squares (Lawson-Hanson active set); small problems only."""
    n = a.shape[1]
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    for _ in range(iters):
        w = a.T @ (b - a @ x)
        if passive.all() or np.max(np.where(passive, -np.inf, w)) <= 1e-9:
            break
        passive[int(np.argmax(np.where(passive, -np.inf, w)))] = True
        while True:
            z = np.zeros(n)
            z[passive] = np.linalg.lstsq(a[:, passive], b, rcond=None)[0]
            if np.all(z[passive] > 0):
                x = z
                break
            mask = passive & (z <= 0)
            alpha = np.min(x[mask] / (x[mask] - z[mask]))
            x = x + alpha * (z - x)
            passive &= x > 1e-12
    return x


def calibrate(
    samples: list[tuple[dict[str, float], float]], *, holdout: int = 0, mult_weight: float = 64.0
) -> CostModel:
    """Fit the LUT coefficients to ``(features, measured LUTs)`` pairs.

    The fit's error is reported two ways: on the samples it was fitted to, and leave-one-out (each sample
    predicted by a fit to all the others), the honest figure for designs the model has not seen.
    """
    if len(samples) < len(FEATURES) + 2:
        raise ValueError(f"a calibration needs at least {len(FEATURES) + 2} syntheses, got {len(samples)}.")
    a = np.array([[f[k] for k in FEATURES] + [1.0] for f, _ in samples])
    b = np.array([luts for _, luts in samples], dtype=float)
    x = _nnls(a, b)
    fit = a @ x
    loo = []
    for i in range(len(samples)):
        keep = np.arange(len(samples)) != i
        xi = _nnls(a[keep], b[keep])
        loo.append(float(a[i] @ xi))
    rel_fit = np.abs(fit - b) / b
    rel_loo = np.abs(np.array(loo) - b) / b
    calib = {
        "samples": len(samples),
        "fit_max_rel_error": round(float(rel_fit.max()), 4),
        "fit_mean_rel_error": round(float(rel_fit.mean()), 4),
        "leave_one_out_max_rel_error": round(float(rel_loo.max()), 4),
        "leave_one_out_mean_rel_error": round(float(rel_loo.mean()), 4),
    }
    return CostModel({k: float(v) for k, v in zip(FEATURES, x[:-1], strict=True)}, float(x[-1]), mult_weight, calib)


def synthesis_figures(graph: Graph, targets: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Real figures per target (``xc3s1400an-4`` …): yosys synth_xilinx once per family, resources and the
    timing estimate per speed grade, as ``ugvhdl build`` reports them."""
    from ..back.build import estimate, resource_summary
    from ..back.verilog import controller_verilog

    out: dict[str, dict[str, Any]] = {}
    period = 1e9 / graph.clock_hz
    for t, _net, res, rep in estimate(controller_verilog(graph), graph.design.name, targets, period, 1):
        used = resource_summary(res)  # hard multipliers and packed units in any family's terms
        out[t.name] = {
            "luts": used["luts"],
            "ffs": used["ffs"],
            "mults": used["mults"],
            "slices_est": used["slices_est"],
            "fmax_mhz": round(rep.fmax_mhz, 1) if rep.fmax_mhz is not None else None,
            "worst_slack_ns": round(rep.worst_slack_ns, 3) if rep.worst_slack_ns is not None else None,
        }
    return out
