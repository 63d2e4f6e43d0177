"""The Xilinx families of the thesis: Virtex-II Pro (``xc2vp``) and Spartan-3A/3AN (``xc3sa``).

yosys ``synth_xilinx -family xc2vp|xc3sa`` maps to LUT1-4, MUXCY/XORCY carry chains, MUXF5-8, FD*/LD*
flip-flops, MULT18X18/MULT18X18S/MULT18X18SIO (18 x 18 signed) and RAMB16. Both families have the same
slice (2 LUT4 + 2 flip-flops, one carry chain), so they share one implementation; their capacities and
delay tables (with the source of every number) are in ``devices.py``. There is no open place and route for
these parts: the board builds write the ISE project instead.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from .devices import _TABLES, DEVICES, DelayTable, Device
from .family import CellTiming, Family, OpDelays, drivers, inputs, outputs, param_int, register_family

if TYPE_CHECKING:
    from ..ops import Op
    from .synth import Cell, Netlist

__all__ = ["ELEMENTS_PER_SLICE", "XilinxFamily"]

# LUT sites taken by LUT RAM and shift registers (a RAM32X1S needs two LUTs, a RAM16X1D two, …).
_LUT_SITE_TYPES = {
    "SRL16": 1,
    "SRL16E": 1,
    "SRLC16": 1,
    "SRLC16E": 1,
    "ROM16X1": 1,
    "ROM32X1": 2,
    "ROM64X1": 4,
    "ROM128X1": 8,
    "ROM256X1": 16,
    "RAM16X1S": 1,
    "RAM16X1D": 2,
    "RAM32X1S": 2,
    "RAM32X1D": 4,
    "RAM64X1S": 4,
    "RAM64X1D": 8,
    "RAM128X1S": 8,
    "RAM16X2S": 2,
    "RAM16X4S": 4,
    "RAM16X8S": 8,
    "RAM32X2S": 4,
    "RAM32X4S": 8,
    "RAM32X8S": 16,
    "RAM64X2S": 8,
}
# yosys leaves operand inversions (a - b = a + ~b + 1) as INV cells; in a slice they can only be LUT1s.
_LOGIC_LUTS = ("LUT1", "LUT2", "LUT3", "LUT4", "INV")
_PACKABLE_INTO_FF = (*_LOGIC_LUTS, "XORCY", "MUXF5", "MUXF6", "MUXF7", "MUXF8")
_SYNC_SR_FFS = ("FDR", "FDRE", "FDS", "FDSE", "FDRS", "FDRSE", "FDR_1", "FDRE_1", "FDS_1", "FDSE_1")
_CLOCK_PINS = frozenset({"C", "CLK", "WCLK", "CLKA", "CLKB", "G"})

#: Logic elements (one LUT site + its flip-flop) per slice in Virtex-II Pro and Spartan-3A.
ELEMENTS_PER_SLICE = 2


class XilinxFamily(Family):
    """A Virtex-II / Spartan-3 generation family as ``synth_xilinx -family NAME`` maps it."""

    lut_inputs = 4
    mult_width = 18
    carry_cells = ("MUXCY", "XORCY")
    mult_cells = ("MULT18X18", "MULT18X18S", "MULT18X18SIO")
    bram_cells = ("RAMB16_S*", "RAMB16BWE*")
    synth_pass = "synth_xilinx"
    first_label = "prepare"
    register_prefixes = ("FD", "LD")
    clock_pins = _CLOCK_PINS
    packable_into_ff = _PACKABLE_INTO_FF
    resource_keys = ("luts", "ffs", "slices_est", "mults", "brams")
    multicycle = True  # ISE's trce times FROM:TO TIMESPECs (the build's UCF)

    def __init__(self, name: str, title: str) -> None:
        self.name = name
        self.title = title

    def synth_command(self, top: str, run: str) -> str:
        return f"synth_xilinx -top {top} -family {self.name} -flatten -noiopad -noclkbuf -run {run}"

    @property
    def devices(self) -> Mapping[str, Device]:
        return {n: d for n, d in DEVICES.items() if d.family == self.name}

    # -- resources ---------------------------------------------------------------------------------------

    def _slice_estimate(self, netlist: Netlist) -> dict[str, int]:
        """LUT sites, flip-flops, and how many flip-flops can share a logic element with the LUT that feeds them."""
        drv = drivers(netlist)
        lut_sites = 0
        route_through: set[int | str] = set()
        for cell in netlist.cells.values():
            if cell.type in _LOGIC_LUTS:
                lut_sites += 1
            elif cell.type in _LUT_SITE_TYPES:
                lut_sites += _LUT_SITE_TYPES[cell.type]
            elif cell.type in ("MUXCY", "XORCY"):
                # A carry bit whose select (MUXCY.S = XORCY.LI of the same bit) is not driven by a LUT still
                # occupies a LUT site as a route-through; count each such select signal once.
                sel = cell.connections.get("S" if cell.type == "MUXCY" else "LI", [])
                if not sel:
                    continue
                src = drv.get(sel[0]) if isinstance(sel[0], int) else None
                if src is None or src[0].type not in _LOGIC_LUTS:
                    route_through.add(f"{cell.name}" if not isinstance(sel[0], int) else sel[0])
        lut_sites += len(route_through)
        ffs = sum(1 for c in netlist.cells.values() if self.is_register(c.type))
        paired = 0
        used_sources: set[int] = set()
        for cell in sorted(netlist.cells.values(), key=lambda c: c.name):
            if not self.is_register(cell.type):
                continue
            d = cell.connections.get("D", [])
            if not d or not isinstance(d[0], int) or d[0] in used_sources:
                continue
            src = drv.get(d[0])
            if src is not None and src[0].type in _PACKABLE_INTO_FF:
                paired += 1
                used_sources.add(d[0])
        elements = lut_sites + ffs - paired
        return {"lut_sites": lut_sites, "ffs": ffs, "paired": paired, "elements": elements}

    def resources(self, netlist: Netlist, device: Device) -> dict[str, Any]:
        """``luts`` counts occupied LUT sites (logic LUTs and INVs, LUT RAM/shift registers, carry
        route-throughs), as ISE's map report does; ``ffs`` counts flip-flops and latches; ``mults``
        MULT18X18*; ``brams`` RAMB16*. ``slices_est`` packs one LUT site and the flip-flop it feeds into a
        logic element and two logic elements into a slice (unrelated LUTs and flip-flops are not merged, like
        ISE map without ``-c``); it is a pre-place estimate, see docs/timing-model.md."""
        dev = device
        counts = netlist.cell_counts()
        est = self._slice_estimate(netlist)
        mults = sum(n for t, n in counts.items() if t.startswith("MULT18X18"))
        brams = sum(n for t, n in counts.items() if t.startswith("RAMB16"))
        slices_est = math.ceil(est["elements"] / ELEMENTS_PER_SLICE)
        used = {
            "luts": est["lut_sites"],
            "ffs": est["ffs"],
            "mults": mults,
            "brams": brams,
            "slices": slices_est,
        }
        capacity = {
            "luts": dev.luts.value,
            "ffs": dev.ffs.value,
            "mults": dev.mults.value,
            "brams": dev.brams.value,
            "slices": dev.slices.value,
        }
        # Keyed like the counts (report.json: "each as a share of the device").
        utilization = {("slices_est" if k == "slices" else k): round(used[k] / capacity[k], 6) for k in sorted(used)}
        return {
            "device": dev.name,
            "family": dev.family,
            "cells": counts,
            "luts": est["lut_sites"],
            "ffs": est["ffs"],
            "mults": mults,
            "brams": brams,
            "slices_est": slices_est,
            "slices_est_method": (
                "ceil((LUT sites + flip-flops - flip-flops fed by their own LUT/XORCY/MUXF) / 2): one LUT site and "
                "the flip-flop it drives share a logic element, two logic elements per slice, unrelated logic not "
                "packed together"
            ),
            "capacity": dict(sorted(capacity.items())),
            "utilization": utilization,
        }

    # -- timing ------------------------------------------------------------------------------------------

    def speed_grades(self) -> tuple[str, ...]:
        return tuple(sorted(speed for fam, speed in _TABLES if fam == self.name))

    def delay_table(self, speed: str) -> DelayTable:
        return _TABLES[(self.name, speed)]

    def op_delays(self, speed: str) -> OpDelays:
        """Operations as yosys maps them and as the netlist estimate times them (``timing.py``, the same delay
        table): an add, subtract or comparison is a carry chain (``Topcyf`` for the LUT and carry mux of its
        first bit, ``Tbyp/2`` per bit it ripples through, ``Txor_ci`` into the top sum bit), a multiplexer or a
        gate one LUT, a product the MULT18X18 (plus the carry chain that joins the partial products when an
        operand is wider than 18 bits and the product was not split before scheduling), a saturation a LUT
        that detects the overflow, the net to every bit and a LUT per bit, an adder-subtractor (the CORDIC's
        micro-rotation) and a select of a value and its negation one carry chain with the mode in its LUTs.
        Shifts, truncations that cannot overflow, sign tests and constants are wires. The net an op's result
        drives is the estimate's net model of its fanout (``net``); the overhead is clock to out and setup."""
        from ..ops.lower import is_shift_product
        from ..ops.schedule import is_addsub, negated_arm

        t = self.delay_table(self.norm_speed(speed))
        lut = t.ns("Tilo")

        def net(fanout: int) -> float:
            return t.ns("net_base") + t.ns("net_log2fo") * math.log2(max(1, fanout))

        def carry(width: int) -> float:
            return t.ns("Topcyf") + max(0, width - 2) * t.ns("Tbyp") / 2 + t.ns("Txor_ci")

        def lut_tree(inputs: int) -> float:
            """A function of ``inputs`` bits in LUT4 levels, with a routed net between two levels."""
            levels = max(1, math.ceil(math.log(max(2, inputs), 4)))
            return levels * lut + (levels - 1) * net(1)

        def enable(loads: int) -> float:
            """A strobe register with ``loads`` loads, a LUT that combines it with a comparison (``step & (i ==
            n - 1)``), the LUT of an enable (``start | step``, ``valid & enable``) and its net to the CE pins of
            ``loads`` flip-flops (clock to setup). XC3S1400AN-4, pure_pursuit: 5.8 ns, the estimate's worst
            such path 6.0 ns (``step -> busy``)."""
            return t.ns("Tcko") + net(loads) + lut + net(4) + lut + net(loads) + t.ns("Tceck")

        def count(width: int, loads: int) -> float:
            """A counter of ``width`` bits compared with a constant (a LUT tree) or a strobe, either with
            ``loads`` loads, then three LUTs (the loop's next ``busy``, ``shifting`` and ``step``) into a strobe
            register (clock to setup). XC3S1400AN-4, pure_pursuit: 8.5 ns, the estimate's worst such path
            7.5 ns (``start -> step``)."""
            return t.ns("Tcko") + net(loads) + lut_tree(width) + 3 * (net(4) + lut) + t.ns("Tdick")

        def delay(o: Op) -> float | tuple[float, ...]:
            k = o.kind
            if k in ("add", "sub", "neg"):
                return carry(o.fmt.width)
            if k == "compare":
                a, b = o.args
                width = max(a.fmt.width, b.fmt.width)
                if o.is_wiring:
                    return 0.0  # the sign bit
                if o.attrs["op"] in ("==", "!="):
                    return lut_tree(width if "const" in (a.kind, b.kind) else 2 * width)
                if "const" in (a.kind, b.kind):
                    # yosys compares a LUT's worth of bits against the constant per carry mux: a short chain
                    return lut + net(2) + t.ns("Topcyf") + math.ceil(width / 4) * t.ns("Tbyp") / 2
                return carry(width)
            if k == "resize":
                src, dst = o.args[0].fmt, o.fmt
                rounds = src.frac > dst.frac and o.attrs["rounding"] != "truncate"
                d = carry(src.width - (src.frac - dst.frac) + 1) if rounds else 0.0
                if o.attrs["overflow"] == "saturate" and dst.int_bits < src.int_bits + rounds:
                    # the dropped integer bits and the sign into an overflow flag, its net to every bit, a mux
                    checked = src.int_bits + rounds - dst.int_bits + 1
                    d += (net(1) if rounds else 0.0) + lut_tree(checked) + net(dst.width) + lut
                return d
            if k == "select" and is_addsub(o):
                # One adder-subtractor (the emitter's ``add_or_sub``): the mode enters the LUT of every bit of
                # the one carry chain, the sum and the difference are that chain (their own carry delay): nothing
                # more from them. Assumption: their net to the select, which the schedule adds, is not in the
                # netlist (the estimate is pessimistic by one net there).
                return (carry(o.fmt.width), 0.0, 0.0)
            if k == "select" and negated_arm(o) is not None:
                # One conditional negation (the emitter's ``negate_if``): the condition and the plain value
                # enter the LUTs of the negation's carry chain; the negation is that chain (as above).
                arm = negated_arm(o)
                return (carry(o.fmt.width), *(0.0 if a == arm else carry(o.fmt.width) for a in (1, 2)))
            if k in ("select", "and", "or", "not"):
                return lut
            if k == "mul":
                if is_shift_product(o):
                    return 0.0  # a product by a power of two is a shift
                wide = max(a.fmt.width for a in o.args) > self.mult_width
                # the multiplier's output is not packed with a flip-flop: its net is there even when registered
                join = net(1) + carry(o.fmt.width - self.mult_width + 1) if wide else 0.0
                return t.ns("Tmult") + net(1) + join
            if k == "rom":
                return lut + t.ns("Tif5") + t.ns("Tifx")
            if k == "vshift":
                # A barrel shifter: one level of 2:1 multiplexers per amount bit, as yosys builds it before
                # mapping (the mapped trees of MUXF5..MUXF8 are no faster: every level's select is a net with a
                # fan-out of the whole width).
                return o.args[1].fmt.width * lut
            if k == "loop":  # the multiplexer that loads a carried register with its start or the body's result
                return lut
            return 0.0  # inputs, state, constants, shifts, pass-throughs

        return OpDelays(
            delay,
            t.ns("Tcko") + t.ns("Tdick"),
            net=net,
            name=f"{self.name}{self.norm_speed(speed)}",
            enable=enable,
            count=count,
        )

    def cell_timing(self, cell: Cell, table: DelayTable) -> CellTiming:
        """The timing arcs of one primitive (pin names as in yosys' Xilinx cell library)."""
        t = table
        typ = cell.type
        m = CellTiming()
        if typ in ("GND", "VCC"):
            m.constant = True
        elif typ in _LOGIC_LUTS:
            m.arcs = [(p, "O", t.ns("Tilo"), "Tilo", "logic") for p in inputs(cell, _CLOCK_PINS)]
        elif typ == "BUF":
            m.arcs = [("I", "O", 0.0, "0", "logic")]
        elif typ == "MUXF5":
            m.arcs = [(p, "O", t.ns("Tif5"), "Tif5", "logic") for p in ("I0", "I1", "S")]
        elif typ in ("MUXF6", "MUXF7", "MUXF8"):
            m.arcs = [(p, "O", t.ns("Tifx"), "Tifx", "logic") for p in ("I0", "I1", "S")]
        elif typ == "MUXCY":
            op = t.ns("Topcyf") - t.ns("Tilo")
            m.arcs = [
                ("CI", "O", t.ns("Tbyp") / 2, "Tbyp/2", "carry"),
                ("S", "O", op, "Topcyf-Tilo", "carry"),
                ("DI", "O", op, "Topcyf-Tilo", "carry"),
            ]
        elif typ == "XORCY":
            m.arcs = [
                ("CI", "O", t.ns("Txor_ci"), "Txor_ci", "carry"),
                ("LI", "O", t.ns("Txor_li"), "Txor_li", "carry"),
            ]
        elif typ == "MULT_AND":
            m.arcs = [(p, "LO", t.ns("Tilo"), "Tilo", "logic") for p in ("I0", "I1")]
        elif typ.startswith(("FD", "LD")):
            for out in outputs(cell):
                m.launches[out] = (t.ns("Tcko"), "Tcko", "launch")
            for pin in inputs(cell, _CLOCK_PINS):
                if pin == "D":
                    m.captures[pin] = (t.ns("Tdick"), "Tdick")
                elif pin in ("CE", "GE"):
                    m.captures[pin] = (t.ns("Tceck"), "Tceck")
                elif pin in ("R", "S") and typ in _SYNC_SR_FFS:
                    m.captures[pin] = (t.ns("Tsrck"), "Tsrck")
                # CLR/PRE are asynchronous: not timed (recovery/removal are out of scope).
        elif typ == "MULT18X18":
            m.arcs = [(p, "P", t.ns("Tmult"), "Tmult", "mult") for p in ("A", "B")]
        elif typ == "MULT18X18S":
            m.launches["P"] = (t.ns("Tmult_cko_p"), "Tmult_cko_p", "mult")
            for pin in ("A", "B"):
                m.captures[pin] = (t.ns("Tmult_su_p"), "Tmult_su_p")
            m.captures["CE"] = (t.ns("Tceck"), "Tceck")
            m.captures["R"] = (t.ns("Tsrck"), "Tsrck")
        elif typ == "MULT18X18SIO":
            preg = param_int(cell, "PREG", 1)
            for pin, reg in (("A", param_int(cell, "AREG", 1)), ("B", param_int(cell, "BREG", 1))):
                if reg:
                    m.captures[pin] = (t.ns("Tmult_su_in"), "Tmult_su_in")
                    if not preg:
                        m.launches["P"] = (t.ns("Tmult_cko_in"), "Tmult_cko_in", "mult")
                elif preg:
                    m.captures[pin] = (t.ns("Tmult_su_p"), "Tmult_su_p")
                else:
                    m.arcs.append((pin, "P", t.ns("Tmult"), "Tmult", "mult"))
            if preg:
                m.launches["P"] = (t.ns("Tmult_cko_p"), "Tmult_cko_p", "mult")
            for pin in inputs(cell, _CLOCK_PINS):
                if pin.startswith("CE"):
                    m.captures[pin] = (t.ns("Tceck"), "Tceck")
                elif pin.startswith("RST"):
                    m.captures[pin] = (t.ns("Tsrck"), "Tsrck")
        elif typ.startswith("RAMB16"):
            for out in outputs(cell):
                m.launches[out] = (t.ns("Tbcko"), "Tbcko", "memory")
            for pin in inputs(cell, _CLOCK_PINS):
                m.captures[pin] = (t.ns("Tbdck"), "Tbdck")
        elif typ.startswith(("SRL16", "SRLC16")):
            for out in outputs(cell):
                m.launches[out] = (t.ns("Tshcko"), "Tshcko", "memory")
            for pin in inputs(cell, _CLOCK_PINS):
                if re.fullmatch(r"A\d", pin):
                    m.arcs += [(pin, out, t.ns("Tilo"), "Tilo", "memory") for out in outputs(cell)]
                elif pin == "CE":
                    m.captures[pin] = (t.ns("Tceck"), "Tceck")
                else:
                    m.captures[pin] = (t.ns("Tdick"), "Tdick")
        elif re.fullmatch(r"(RAM|ROM)\d+X\d+[SD]?(_1)?", typ):
            for out in outputs(cell):
                if typ.startswith("RAM"):
                    m.launches[out] = (t.ns("Tshcko"), "Tshcko", "memory")
            for pin in inputs(cell, _CLOCK_PINS):
                if re.fullmatch(r"(A|DPRA)\d*", pin):
                    m.arcs += [(pin, out, t.ns("Tilo"), "Tilo", "memory") for out in outputs(cell)]
                else:
                    m.captures[pin] = (t.ns("Tdick"), "Tdick")
        else:
            m.unknown = True
            m.arcs = [
                (i, o, t.ns("Tilo"), "Tilo (unknown cell)", "logic")
                for i in inputs(cell, _CLOCK_PINS)
                for o in outputs(cell)
            ]
        return m

    def dedicated(self, drv: Cell, drv_pin: str, load: Cell, load_pin: str) -> bool:
        """Dedicated wires inside a slice or along the carry/F5/FX chains."""
        dt, lt = drv.type, load.type
        if dt == "MUXCY" and lt in ("MUXCY", "XORCY") and load_pin == "CI":
            return True
        if dt in _LOGIC_LUTS and ((lt == "MUXCY" and load_pin == "S") or (lt == "XORCY" and load_pin == "LI")):
            return True
        if dt in _LOGIC_LUTS and lt == "MUXF5" and load_pin in ("I0", "I1"):
            return True
        chain = {"MUXF5": "MUXF6", "MUXF6": "MUXF7", "MUXF7": "MUXF8"}
        return chain.get(dt) == lt and load_pin in ("I0", "I1")


XC2VP = register_family(XilinxFamily("xc2vp", "Virtex-II Pro"))
XC3SA = register_family(XilinxFamily("xc3sa", "Spartan-3A/3AN"))
