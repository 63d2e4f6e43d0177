"""Lattice ECP5 (``ecp5``): ``synth_ecp5``, slices, MULT18X18D, DP16KD, and nextpnr-ecp5.

yosys maps to LUT4, PFUMX/L6MUX21 (wide functions), CCU2C (two carry bits in one slice), TRELLIS_FF,
MULT18X18D (18 x 18 signed) and DP16KD (18 Kbit block RAM). A slice holds two LUT4s (or one CCU2C) and
two flip-flops; the resource report counts the cells and estimates the slices. The delays of the estimate
are those of Project Trellis' timing database (``ECP5/timing/speed_N/cells.json`` of
github.com/YosysHQ/prjtrellis-db, the data nextpnr-ecp5 imports; values in ps as ``[min, typ, max]``, of
which the estimate takes the max).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._lattice import LatticeFamily, _lattice_op_delay
from .devices import Capacity, DelayParam, DelayTable, Device
from .family import CellTiming, OpDelays, RoutedRun, drivers, inputs, outputs, param_str, pin_bus, register_family

if TYPE_CHECKING:
    from .synth import Cell, Netlist

__all__ = ["ECP5", "Ecp5Family"]

_DB = "Project Trellis database prjtrellis-db (commit 4dda149b) ECP5/timing/speed_6"
_DS = (
    "ECP5 and ECP5-5G Family Data Sheet (Lattice FPGA-DS-02012) Table 1.1, LFE5U-85 column, not reachable "
    "here; the same totals are the 'available' counts of nextpnr-ecp5 --85k's utilisation report (checked "
    "in this project's routed builds)"
)


def _p(value: float, where: str, meaning: str, assumption: bool = False) -> DelayParam:
    return DelayParam(value_ns=value, source=f"{_DB}/{where}", assumption=assumption, meaning=meaning)


def _speed6() -> DelayTable:
    c = "cells.json"
    i = "interconnect.json"
    p = {
        "Tlut": _p(0.236, f"{c} SLOGICB IOPath A0..D1 -> F0/F1 (max)", "LUT4 input to output"),
        "Tpfumx": _p(
            0.165, f"{c} SLOGICB IOPath A0 -> OFX0 0.401 minus A0 -> F0 0.236", "PFUMX: LUT output through the F5 mux"
        ),
        "Tpfumx_sel": _p(0.256, f"{c} SLOGICB IOPath M0 -> OFX0", "PFUMX select to output"),
        "Tl6mux": _p(0.242, f"{c} SLOGICB IOPath FXB -> OFX1", "L6MUX21 data input to output"),
        "Tl6mux_sel": _p(0.252, f"{c} SLOGICB IOPath M1 -> OFX1", "L6MUX21 select to output"),
        "Tccu_co": _p(0.447, f"{c} SCCU2C IOPath A0..D1 -> FCO", "CCU2C operand input to carry out"),
        "Tccu_ci_co": _p(0.071, f"{c} SCCU2C IOPath FCI -> FCO", "carry in to carry out through one CCU2C (2 bits)"),
        "Tccu_ci_s0": _p(0.443, f"{c} SCCU2C IOPath FCI -> F0", "carry in to the first sum bit"),
        "Tccu_ci_s1": _p(0.474, f"{c} SCCU2C IOPath FCI -> F1", "carry in to the second sum bit"),
        "Tccu_a_s1": _p(0.714, f"{c} SCCU2C IOPath A0..D0 -> F1", "first bit's operand to the second sum bit"),
        "Tcko": _p(0.525, f"{c} SLOGICB IOPath CLK -> Q0", "flip-flop clock to Q"),
        "Tsu": _p(0.0, f"{c} SLOGICB SetupHold DI0/DI1 (setup 0)", "flip-flop data setup"),
        "Tce": _p(0.0, f"{c} SLOGICB SetupHold CE (setup 0)", "flip-flop clock enable setup"),
        "Tlsr": _p(0.424, f"{c} SLOGICB SetupHold LSR", "flip-flop synchronous set/reset setup"),
        "Tmult": _p(3.927, f"{c} MULT18X18D:REGS=NONE IOPath A/B -> P", "MULT18X18D 18 x 18, combinational"),
        "Tmult_su_in": _p(0.084, f"{c} MULT18X18D:REGS=INPUT SetupHold A/B", "setup into the input registers"),
        "Tmult_cko_in": _p(3.864, f"{c} MULT18X18D:REGS=INPUT IOPath CLK -> P", "input registers clock to P"),
        "Tmult_su_out": _p(
            3.486, f"{c} MULT18X18D:REGS=OUTPUT SetupHold A/B", "setup through the multiplier into the output register"
        ),
        "Tmult_cko_out": _p(0.735, f"{c} MULT18X18D:REGS=OUTPUT IOPath CLK -> P", "output register clock to P"),
        "Tebr_cko": _p(
            5.830, f"{c} DP16KD:REGMODE_A=NOREG,REGMODE_B=NOREG IOPath CLKB -> DOB", "block RAM clock to data out"
        ),
        "Tebr_su": _p(
            0.585, f"{c} DP16KD:REGMODE_A=NOREG,REGMODE_B=NOREG worst SetupHold (RSTB)", "block RAM input setup"
        ),
        "Tdpr_cko": _p(0.929, f"{c} SDPRAME IOPath WCK -> F1", "LUT RAM write clock to output"),
        "Tdpr_su": _p(0.392, f"{c} SDPRAME SetupHold WRE", "LUT RAM write setup"),
        "net_base": _p(
            0.814,
            f"{i} f_to_span2vs_s1 0.328 + f_to_a 0.486 (max): out of a slice onto a span-2 wire and into a LUT "
            "input; ugvhdl net-delay model (docs/timing-model.md)",
            "general-interconnect net, fanout 1",
            True,
        ),
        "net_log2fo": _p(
            0.286,
            f"{i} f_to_span6vs_s3 (max); assumption: one more span segment per doubling of the fanout",
            "additional net delay per doubling of the fanout",
            True,
        ),
    }
    return DelayTable("ecp5", "-6", p)


_TABLES = {"-6": _speed6()}

_DEVICES = {
    "lfe5u-85f": Device(
        name="lfe5u-85f",
        family="ecp5",
        family_name="ECP5",
        speeds=("-6",),
        capacity={
            "slices": Capacity(41_820, _DS + " (slices: 2 LUT4 + 2 flip-flops)", False),
            "luts": Capacity(83_640, _DS + " (LUT4s, 84K)", False),
            "ffs": Capacity(83_640, _DS + " (flip-flops, two per slice)", False),
            "dsps": Capacity(156, _DS + " (18 x 18 multipliers, MULT18X18D)", False),
            "ebrs": Capacity(208, _DS + " (18 Kbit sysMEM block RAM, DP16KD)", False),
        },
        note="ULX3S board: LFE5U-85F-6BG381C, 25 MHz oscillator.",
    )
}

_LUTS = ("LUT4",)
_PACKABLE = ("LUT4", "CCU2C", "PFUMX", "L6MUX21")
_CLOCK_PINS = frozenset({"CLK", "WCK", "CLKA", "CLKB", "CLK0", "CLK1", "CLK2", "CLK3"})
# A slice's two LUT4 sites: a CCU2C takes both, a 16 x 4 LUT RAM the LUTs of two slices.
_LUT_UNITS = {"LUT4": 1, "CCU2C": 2, "TRELLIS_DPR16X4": 4}


class Ecp5Family(LatticeFamily):
    """ECP5 as ``synth_ecp5`` maps it."""

    name = "ecp5"
    title = "ECP5"
    lut_inputs = 4
    mult_width = 18
    carry_cells = ("CCU2C",)
    mult_cells = ("MULT18X18D",)
    bram_cells = ("DP16KD",)
    synth_pass = "synth_ecp5"
    first_label = "coarse"
    register_prefixes = ("TRELLIS_FF",)
    clock_pins = _CLOCK_PINS
    packable_into_ff = _PACKABLE
    ff_data_pins = ("DI",)
    label_pins = ("Q", "P0", "Z", "DOA0", "DOB0")
    resource_keys = ("luts", "ffs", "slices_est", "dsps", "ebrs")
    mult_key = "dsps"
    mult_unit = "MULT18X18D"
    _devices = _DEVICES
    _tables = _TABLES
    pnr_tool = "nextpnr-ecp5"

    def synth_command(self, top: str, run: str) -> str:
        return f"synth_ecp5 -top {top} -run {run}"

    # -- resources ---------------------------------------------------------------------------------------

    def resources(self, netlist: Netlist, device: Device) -> dict[str, Any]:
        """``luts`` LUT4 sites (LUT4, two per CCU2C, four per LUT RAM: nextpnr's TRELLIS_COMB count),
        ``ffs`` TRELLIS_FF, ``dsps`` MULT18X18D, ``ebrs`` DP16KD; ``slices_est`` packs each LUT site with
        one flip-flop it feeds, two per slice."""
        counts = netlist.cell_counts()
        drv = drivers(netlist)
        luts = sum(_LUT_UNITS.get(t, 0) * n for t, n in counts.items())
        ffs = [c for c in netlist.cells.values() if self.is_register(c.type)]
        paired, used = 0, set()
        for ff in sorted(ffs, key=lambda c: c.name):
            d = ff.connections.get("DI", [])
            if d and isinstance(d[0], int) and d[0] not in used and d[0] in drv and drv[d[0]][0].type in _PACKABLE:
                paired += 1
                used.add(d[0])
        slices = -(-(luts + len(ffs) - paired) // 2)
        dsps = counts.get("MULT18X18D", 0)
        ebrs = counts.get("DP16KD", 0)
        used_units = {"luts": luts, "ffs": len(ffs), "slices_est": slices, "dsps": dsps, "ebrs": ebrs}
        capacity = {k: device.capacity[k].value for k in ("luts", "ffs", "slices", "dsps", "ebrs")}
        cap_of = {"luts": "luts", "ffs": "ffs", "slices_est": "slices", "dsps": "dsps", "ebrs": "ebrs"}
        return {
            "device": device.name,
            "family": device.family,
            "cells": counts,
            "luts": luts,
            "ffs": len(ffs),
            "slices_est": slices,
            "dsps": dsps,
            "ebrs": ebrs,
            "slices_est_method": (
                "ceil((LUT4 sites + flip-flops - flip-flops fed by their own LUT/CCU2C/PFUMX) / 2): a LUT site and "
                "the flip-flop it drives share half a slice, unrelated logic not packed together"
            ),
            "capacity": dict(sorted(capacity.items())),
            "utilization": {k: round(v / capacity[cap_of[k]], 6) for k, v in sorted(used_units.items())},
        }

    # -- timing ------------------------------------------------------------------------------------------

    def op_delays(self, speed: str) -> OpDelays:
        """Operations as ``synth_ecp5`` maps them, from the same Trellis delays the estimate walks: an add,
        subtract or comparison is a CCU2C chain (``Tccu_co`` into the chain, ``Tccu_ci_co`` per further CCU2C
        of two bits, ``Tccu_ci_s1`` out to the last sum bit), a multiplexer or a gate one LUT4, a product the
        MULT18X18D (``Tmult``, plus the adder that joins partial products when an operand is wider than 18
        bits), a saturation two LUT levels and a multiplexer, a table a LUT with the PFUMX and L6MUX21 of its
        slice; every op output drives one net. Shifts, truncations that cannot overflow and constants are
        wires."""
        from ..ops.schedule import is_addsub

        t = self.delay_table(self.norm_speed(speed))
        net = t.ns("net_base") + t.ns("net_log2fo")
        lut = t.ns("Tlut") + net

        def carry(width: int) -> float:
            return t.ns("Tccu_co") + max(-(-width // 2) - 1, 0) * t.ns("Tccu_ci_co") + t.ns("Tccu_ci_s1") + net

        return OpDelays(
            _lattice_op_delay(
                carry, lut, t.ns("Tmult") + net, lut + t.ns("Tpfumx") + t.ns("Tl6mux"), self.mult_width, is_addsub
            ),
            t.ns("Tcko") + t.ns("Tsu") + net,
            name=f"{self.name}{speed}",  # the corner as build reports name it (ice40up5k, ecp5-6)
        )

    def cell_timing(self, cell: Cell, table: DelayTable) -> CellTiming:
        t = table
        typ = cell.type
        m = CellTiming()
        ins = inputs(cell, _CLOCK_PINS)
        outs = outputs(cell)
        if typ in ("EHXPLLL", "DCCA", "OSCG", "VHI", "VLO", "GSR", "SGSR"):
            m.constant = True
        elif typ == "LUT4":
            m.arcs = [(p, "Z", t.ns("Tlut"), "Tlut", "logic") for p in ins]
        elif typ == "PFUMX":
            m.arcs = [
                ("ALUT", "Z", t.ns("Tpfumx"), "Tpfumx", "logic"),
                ("BLUT", "Z", t.ns("Tpfumx"), "Tpfumx", "logic"),
                ("C0", "Z", t.ns("Tpfumx_sel"), "Tpfumx_sel", "logic"),
            ]
        elif typ == "L6MUX21":
            m.arcs = [
                ("D0", "Z", t.ns("Tl6mux"), "Tl6mux", "logic"),
                ("D1", "Z", t.ns("Tl6mux"), "Tl6mux", "logic"),
                ("SD", "Z", t.ns("Tl6mux_sel"), "Tl6mux_sel", "logic"),
            ]
        elif typ == "CCU2C":
            for pin in ins:
                bus, bit = pin_bus(pin)
                if pin == "CIN":
                    m.arcs += [
                        ("CIN", "COUT", t.ns("Tccu_ci_co"), "Tccu_ci_co", "carry"),
                        ("CIN", "S0", t.ns("Tccu_ci_s0"), "Tccu_ci_s0", "carry"),
                        ("CIN", "S1", t.ns("Tccu_ci_s1"), "Tccu_ci_s1", "carry"),
                    ]
                elif bus in ("A", "B", "C", "D"):
                    m.arcs.append((pin, "COUT", t.ns("Tccu_co"), "Tccu_co", "carry"))
                    m.arcs.append((pin, f"S{bit}", t.ns("Tlut"), "Tlut", "carry"))
                    if bit == 0:
                        m.arcs.append((pin, "S1", t.ns("Tccu_a_s1"), "Tccu_a_s1", "carry"))
        elif typ == "TRELLIS_FF":
            m.launches["Q"] = (t.ns("Tcko"), "Tcko", "launch")
            sync = param_str(cell, "SRMODE", "LSR_OVER_CE") != "ASYNC"
            for pin in ins:
                if pin == "DI":
                    m.captures[pin] = (t.ns("Tsu"), "Tsu")
                elif pin == "CE":
                    m.captures[pin] = (t.ns("Tce"), "Tce")
                elif pin == "LSR" and sync:
                    m.captures[pin] = (t.ns("Tlsr"), "Tlsr")
        elif typ == "MULT18X18D":
            in_reg = {b: param_str(cell, f"REG_INPUT{b}_CLK", "NONE") != "NONE" for b in ("A", "B")}
            out_reg = param_str(cell, "REG_OUTPUT_CLK", "NONE") != "NONE" or (
                param_str(cell, "REG_PIPELINE_CLK", "NONE") != "NONE"
            )
            products = [o for o in outs if pin_bus(o)[0] == "P"]
            for pin in ins:
                bus = pin_bus(pin)[0]
                if bus not in ("A", "B", "SIGNEDA", "SIGNEDB"):
                    continue
                reg = in_reg.get(bus[-1] if bus.startswith("SIGNED") else bus, False)
                if reg:
                    m.captures[pin] = (t.ns("Tmult_su_in"), "Tmult_su_in")
                elif out_reg:
                    m.captures[pin] = (t.ns("Tmult_su_out"), "Tmult_su_out")
                else:
                    m.arcs += [(pin, o, t.ns("Tmult"), "Tmult", "mult") for o in products]
            for o in products:
                if out_reg:
                    m.launches[o] = (t.ns("Tmult_cko_out"), "Tmult_cko_out", "mult")
                elif any(in_reg.values()):
                    m.launches[o] = (t.ns("Tmult_cko_in"), "Tmult_cko_in", "mult")
        elif typ == "DP16KD":
            for out in outs:
                m.launches[out] = (t.ns("Tebr_cko"), "Tebr_cko", "memory")
            for pin in ins:
                m.captures[pin] = (t.ns("Tebr_su"), "Tebr_su")
        elif typ == "TRELLIS_DPR16X4":
            for pin in ins:
                if pin_bus(pin)[0] == "RAD":
                    m.arcs += [(pin, o, t.ns("Tlut"), "Tlut", "memory") for o in outs]
                else:
                    m.captures[pin] = (t.ns("Tdpr_su"), "Tdpr_su")
            for out in outs:
                m.launches[out] = (t.ns("Tdpr_cko"), "Tdpr_cko", "memory")
        elif typ in ("TRELLIS_IO", "IB", "OB", "BB", "OBZ"):
            for out in outs:
                if out != "B":
                    m.launches[out] = (0.0, "pad", "input")
            for pin in ins:
                if pin in ("I", "T"):
                    m.captures[pin] = (0.0, "pad")
        else:
            m.unknown = True
            m.arcs = [(i, o, t.ns("Tlut"), "Tlut (unknown cell)", "logic") for i in ins for o in outs]
        return m

    def dedicated(self, drv: Cell, drv_pin: str, load: Cell, load_pin: str) -> bool:
        """The carry chain (COUT -> CIN) and the slice's wide-function muxes (LUT -> PFUMX -> L6MUX21)."""
        if drv.type == "CCU2C" and load.type == "CCU2C" and load_pin == "CIN":
            return True
        if drv.type == "LUT4" and load.type == "PFUMX" and load_pin in ("ALUT", "BLUT"):
            return True
        return drv.type == "PFUMX" and load.type == "L6MUX21" and load_pin in ("D0", "D1")

    # -- place and route ---------------------------------------------------------------------------------

    def place_and_route(self, workdir: Path, device: Device, package: str, constraints: str) -> RoutedRun:
        """nextpnr-ecp5 (``--85k --package CABGA381 --speed 6 --lpf top.lpf --textcfg top.config``), then
        ``ecppack --compress`` to top.bit."""
        from ._yowasp import ECPPACK, NEXTPNR_ECP5
        from .pnr import nextpnr, run_tool

        pnr = NEXTPNR_ECP5
        pack = ECPPACK
        size, speed = _NEXTPNR_DEVICE[device.name], device.speeds[0].lstrip("-")
        argv = [size, "--package", _PACKAGES[package.upper()], "--speed", speed, "--json", "netlist.json"]
        argv += ["--lpf", constraints, "--textcfg", "top.config"]
        report, log = nextpnr(pnr, argv, workdir, device.name)
        run_tool(pack, ["--compress", "--input", "top.config", "--bit", "top.bit"], workdir)
        return RoutedRun(report, log, "top.bit", (pnr.name, pack.name))


_NEXTPNR_DEVICE = {"lfe5u-85f": "--85k"}
_PACKAGES = {"BG381": "CABGA381", "BG256": "CABGA256", "BG554": "CABGA554", "BG756": "CABGA756"}

ECP5 = register_family(Ecp5Family())
