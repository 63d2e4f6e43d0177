"""Lattice iCE40 UltraPlus (``ice40``): ``synth_ice40 -dsp``, logic cells, SB_MAC16, and nextpnr-ice40.

yosys maps to SB_LUT4, SB_CARRY, SB_DFF* flip-flops, SB_MAC16 (16 x 16 multiplier/accumulator) and
SB_RAM40_4K. One logic cell (LC) holds one LUT4, one flip-flop fed by that LUT and one carry bit; the
resource report counts the cells and estimates the LCs, and the timing estimate uses the delays of the
open timing data that nextpnr-ice40 itself is built from (Project IceStorm's ``icefuzz/timings_up5k.txt``,
extracted from the vendor's timing library), taken as nextpnr's chip database does: the slow corner
(third value of ``min:typ:max``), the worse of the rising and falling edge.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._lattice import LatticeFamily, _lattice_op_delay
from .devices import Capacity, DelayParam, DelayTable, Device
from .family import CellTiming, OpDelays, RoutedRun, drivers, inputs, outputs, param_int, register_family

if TYPE_CHECKING:
    from .synth import Cell, Netlist

__all__ = ["ICE40", "Ice40Family"]

_TIMINGS = (
    "Project IceStorm icefuzz/timings_up5k.txt (github.com/YosysHQ/icestorm, commit 3cdcf4b0), the file "
    "nextpnr-ice40's chip database reads (ice40/chipdb.py read_timings: third value of min:typ:max, worse of "
    "rise and fall)"
)
_DS = (
    "iCE40 UltraPlus Family Data Sheet (Lattice FPGA-DS-02008) Table 1.1, iCE40UP5K column, not reachable "
    "here; the same totals are the 'available' counts of nextpnr-ice40 --up5k's utilisation report "
    "(checked in this project's routed builds)"
)


def _p(value: float, where: str, meaning: str, assumption: bool = False) -> DelayParam:
    return DelayParam(value_ns=value, source=f"{_TIMINGS}: {where}", assumption=assumption, meaning=meaning)


def _up5k() -> DelayTable:
    net = (
        "; ugvhdl net-delay model (docs/timing-model.md): a connection to a neighbouring tile leaves the LC "
        "through an Odrv4 and enters through a LocalMux and an InMux"
    )
    p = {
        "Tlut0": _p(1.285, "CELL LogicCell40 IOPATH in0 lcout", "LUT4 input I0 to its output"),
        "Tlut1": _p(1.232, "CELL LogicCell40 IOPATH in1 lcout", "LUT4 input I1 to its output"),
        "Tlut2": _p(1.205, "CELL LogicCell40 IOPATH in2 lcout", "LUT4 input I2 to its output"),
        "Tlut3": _p(0.874, "CELL LogicCell40 IOPATH in3 lcout", "LUT4 input I3 to its output"),
        "Tcarry_i0": _p(
            0.675, "CELL LogicCell40 IOPATH in1 carryout (SB_CARRY I0 is the LC's in1)", "SB_CARRY I0 to CO"
        ),
        "Tcarry_i1": _p(
            0.609, "CELL LogicCell40 IOPATH in2 carryout (SB_CARRY I1 is the LC's in2)", "SB_CARRY I1 to CO"
        ),
        "Tcarry_ci": _p(0.278, "CELL LogicCell40 IOPATH carryin carryout", "carry in to carry out, one bit"),
        "Tcko": _p(1.391, "CELL LogicCell40 IOPATH posedge:clk lcout", "flip-flop clock to LC output"),
        "Tsu": _p(
            0.0,
            "CELL LogicCell40 SETUP posedge:inN minus IOPATH inN lcout (largest: in0 1.232 - 1.285 < 0)",
            "setup of the flip-flop after its own LUT's output (the setup at each LUT input is shorter than "
            "that input's LUT delay)",
        ),
        "Tce": _p(0.702, "CELL CEMux IOPATH I O (SETUP posedge:ce is 0)", "clock enable into the LC"),
        "Tsr": _p(0.530, "CELL LogicCell40 SETUP posedge:sr", "synchronous set/reset setup"),
        "Tmac": _p(
            9.050,
            "CELL SB_MAC16_MUL_S_16X16_BYPASS, worst IOPATH B[i] O[j]",
            "SB_MAC16 16 x 16 multiply, combinational",
        ),
        "Tmac_su": _p(
            0.014,
            "CELL SB_MAC16_MUL_U_16X16_ALL_PIPELINE, worst SETUP A[i]/B[i]",
            "setup into the MAC's input registers",
        ),
        "Tmac_cko": _p(
            2.009,
            "CELL SB_MAC16_MUL_U_16X16_ALL_PIPELINE, worst IOPATH posedge:CLK O[j]",
            "MAC output register clock to O",
        ),
        "Tram_cko": _p(1.179, "CELL SB_RAM40_4K IOPATH posedge:RCLK RDATA", "block RAM read clock to data out"),
        "Tram_su": _p(0.517, "CELL SB_RAM40_4K, worst SETUP (MASK)", "block RAM input setup"),
        "net_base": _p(
            2.410, "CELL Odrv4 0.649 + LocalMux 1.099 + InMux 0.662" + net, "general-interconnect net, fanout 1", True
        ),
        "net_log2fo": _p(
            0.344,
            "CELL Span4Mux_v1 IOPATH I O; assumption: one more span-4 segment per doubling of the fanout",
            "additional net delay per doubling of the fanout",
            True,
        ),
    }
    return DelayTable("ice40", "up5k", p)


_TABLES = {"up5k": _up5k()}

_DEVICES = {
    "ice40up5k": Device(
        name="ice40up5k",
        family="ice40",
        family_name="iCE40 UltraPlus",
        speeds=("up5k",),
        capacity={
            "lcs": Capacity(5280, _DS + " (logic cells: LUT4 + flip-flop + carry)", False),
            "luts": Capacity(5280, _DS + " (one LUT4 per logic cell)", False),
            "ffs": Capacity(5280, _DS + " (one flip-flop per logic cell)", False),
            "dsps": Capacity(8, _DS + " (SB_MAC16 16 x 16 DSP blocks)", False),
            "ebrs": Capacity(30, _DS + " (SB_RAM40_4K 4 Kbit block RAM, 120 Kbit)", False),
        },
        note="iCEBreaker board: iCE40UP5K-SG48, 12 MHz oscillator.",
    )
}

_LUTS = ("SB_LUT4",)
_SYNC_SR = ("SB_DFFSR", "SB_DFFSS", "SB_DFFESR", "SB_DFFESS", "SB_DFFNSR", "SB_DFFNSS", "SB_DFFNESR", "SB_DFFNESS")
_CLOCK_PINS = frozenset({"C", "CLK", "RCLK", "WCLK", "INPUT_CLK", "OUTPUT_CLK"})
_LUT_ARC = {"I0": "Tlut0", "I1": "Tlut1", "I2": "Tlut2", "I3": "Tlut3"}


class Ice40Family(LatticeFamily):
    """iCE40 UltraPlus as ``synth_ice40 -device u -dsp`` maps it."""

    name = "ice40"
    title = "iCE40 UltraPlus"
    lut_inputs = 4
    mult_width = 16
    carry_cells = ("SB_CARRY",)
    mult_cells = ("SB_MAC16",)
    bram_cells = ("SB_RAM40_4K",)
    synth_pass = "synth_ice40"
    first_label = "flatten"
    register_prefixes = ("SB_DFF",)
    clock_pins = _CLOCK_PINS
    packable_into_ff = _LUTS
    label_pins = ("Q", "O", "RDATA")
    resource_keys = ("luts", "ffs", "carries", "lcs_est", "dsps", "ebrs")
    mult_key = "dsps"
    packed_key = "lcs_est"
    mult_unit = "SB_MAC16"
    packed_unit = "LCs"
    _devices = _DEVICES
    _tables = _TABLES
    pnr_tool = "nextpnr-ice40"
    pnr_untimed_through = "Tmac"

    def synth_command(self, top: str, run: str) -> str:
        return f"synth_ice40 -top {top} -device u -dsp -run {run}"

    def norm_speed(self, speed: str | int) -> str:
        return str(speed).strip().lstrip("-") or "up5k"

    # -- resources ---------------------------------------------------------------------------------------

    def resources(self, netlist: Netlist, device: Device) -> dict[str, Any]:
        """``luts`` SB_LUT4, ``ffs`` SB_DFF*, ``carries`` SB_CARRY, ``dsps`` SB_MAC16, ``ebrs`` SB_RAM40_4K;
        ``lcs_est`` packs a LUT with the one flip-flop it feeds and with the carry bit of the same adder bit
        (yosys' adder: SB_CARRY I0/I1 are the LUT's I1/I2) into one logic cell, as nextpnr's packer does."""
        counts = netlist.cell_counts()
        drv = drivers(netlist)
        cells = list(netlist.cells.values())
        luts = [c for c in cells if c.type in _LUTS]
        ffs = [c for c in cells if self.is_register(c.type)]
        carries = [c for c in cells if c.type == "SB_CARRY"]
        lut_inputs = {(tuple(c.connections.get("I1", [])), tuple(c.connections.get("I2", []))) for c in luts}
        lone_carries = sum(
            1
            for c in carries
            if (tuple(c.connections.get("I0", [])), tuple(c.connections.get("I1", []))) not in lut_inputs
        )
        paired, used = 0, set()
        for ff in sorted(ffs, key=lambda c: c.name):
            d = ff.connections.get("D", [])
            if d and isinstance(d[0], int) and d[0] not in used and d[0] in drv and drv[d[0]][0].type in _LUTS:
                paired += 1
                used.add(d[0])
        lcs = len(luts) + len(ffs) - paired + lone_carries
        dsps = counts.get("SB_MAC16", 0)
        ebrs = sum(n for t, n in counts.items() if t.startswith("SB_RAM40_4K"))
        used_units = {"luts": len(luts), "ffs": len(ffs), "lcs_est": lcs, "dsps": dsps, "ebrs": ebrs}
        capacity = {k: device.capacity[k].value for k in ("luts", "ffs", "lcs", "dsps", "ebrs")}
        cap_of = {"luts": "luts", "ffs": "ffs", "lcs_est": "lcs", "dsps": "dsps", "ebrs": "ebrs"}
        return {
            "device": device.name,
            "family": device.family,
            "cells": counts,
            "luts": len(luts),
            "ffs": len(ffs),
            "carries": len(carries),
            "lcs_est": lcs,
            "dsps": dsps,
            "ebrs": ebrs,
            "lcs_est_method": (
                "SB_LUT4 + flip-flops - flip-flops fed by their own LUT + carries without the LUT of their adder "
                "bit: one LUT, the flip-flop it drives and the carry of the same bit share a logic cell"
            ),
            "capacity": dict(sorted(capacity.items())),
            "utilization": {k: round(v / capacity[cap_of[k]], 6) for k, v in sorted(used_units.items())},
        }

    # -- timing ------------------------------------------------------------------------------------------

    def op_delays(self, speed: str) -> OpDelays:
        """Operations as ``synth_ice40`` maps them, from the same IceStorm delays the estimate walks: an add,
        subtract or comparison is a carry chain (``Tcarry_i0`` into the chain, ``Tcarry_ci`` per further bit,
        the last sum LUT through its carry input ``Tlut3``), a multiplexer or a gate one LUT4 (its slowest
        input, ``Tlut0``), a product the SB_MAC16 (``Tmac``, plus the adder that joins partial products when an
        operand is wider than 16 bits), a saturation two LUT levels and a multiplexer, a table two LUT levels
        (iCE40 has no wide-function multiplexers); every op output drives one net. Shifts, truncations that
        cannot overflow and constants are wires."""
        from ..ops.schedule import is_addsub

        t = self.delay_table(self.norm_speed(speed))
        net = t.ns("net_base") + t.ns("net_log2fo")
        lut = t.ns("Tlut0") + net

        def carry(width: int) -> float:
            return t.ns("Tcarry_i0") + max(width - 1, 0) * t.ns("Tcarry_ci") + t.ns("Tlut3") + net

        return OpDelays(
            _lattice_op_delay(carry, lut, t.ns("Tmac") + net, 2 * lut, self.mult_width, is_addsub),
            t.ns("Tcko") + t.ns("Tsu") + net,
            name=f"{self.name}{speed}",  # the corner as build reports name it (ice40up5k, ecp5-6)
        )

    def cell_timing(self, cell: Cell, table: DelayTable) -> CellTiming:
        t = table
        typ = cell.type
        m = CellTiming()
        ins = inputs(cell, _CLOCK_PINS)
        if typ in ("SB_GB", "SB_GB_IO", "SB_PLL40_CORE", "SB_PLL40_PAD", "SB_PLL40_2F_PAD", "SB_HFOSC", "SB_LFOSC"):
            m.constant = True  # clocks and their buffers: not data paths
        elif typ in _LUTS:
            m.arcs = [(p, "O", t.ns(_LUT_ARC[p]), _LUT_ARC[p], "logic") for p in ins if p in _LUT_ARC]
        elif typ == "SB_CARRY":
            m.arcs = [
                ("CI", "CO", t.ns("Tcarry_ci"), "Tcarry_ci", "carry"),
                ("I0", "CO", t.ns("Tcarry_i0"), "Tcarry_i0", "carry"),
                ("I1", "CO", t.ns("Tcarry_i1"), "Tcarry_i1", "carry"),
            ]
        elif self.is_register(typ):
            m.launches["Q"] = (t.ns("Tcko"), "Tcko", "launch")
            for pin in ins:
                if pin == "D":
                    m.captures[pin] = (t.ns("Tsu"), "Tsu")
                elif pin == "E":
                    m.captures[pin] = (t.ns("Tce"), "Tce")
                elif pin in ("R", "S") and typ in _SYNC_SR:
                    m.captures[pin] = (t.ns("Tsr"), "Tsr")
        elif typ == "SB_MAC16":
            out_reg = param_int(cell, "PIPELINE_16x16_MULT_REG2") or "01" in (
                cell.parameters.get("TOPOUTPUT_SELECT", ""),
                cell.parameters.get("BOTOUTPUT_SELECT", ""),
            )
            for pin, reg in (("A", param_int(cell, "A_REG")), ("B", param_int(cell, "B_REG"))):
                if reg or out_reg:
                    m.captures[pin] = (t.ns("Tmac_su") if reg else t.ns("Tmac"), "Tmac_su" if reg else "Tmac")
                else:
                    m.arcs.append((pin, "O", t.ns("Tmac"), "Tmac", "mult"))
            if out_reg:
                m.launches["O"] = (t.ns("Tmac_cko"), "Tmac_cko", "mult")
            elif param_int(cell, "A_REG") or param_int(cell, "B_REG"):
                m.launches["O"] = (t.ns("Tmac"), "Tmac", "mult")
        elif typ.startswith("SB_RAM40_4K"):
            for out in outputs(cell):
                m.launches[out] = (t.ns("Tram_cko"), "Tram_cko", "memory")
            for pin in ins:
                m.captures[pin] = (t.ns("Tram_su"), "Tram_su")
        elif typ == "SB_IO":
            # The pad side is the board; the estimate times up to the I/O cell (out of context).
            for out in outputs(cell):
                m.launches[out] = (0.0, "pad", "input")
            for pin in ins:
                if pin.startswith(("D_OUT", "OUTPUT_ENABLE")):
                    m.captures[pin] = (0.0, "pad")
        else:
            m.unknown = True
            m.arcs = [(i, o, t.ns("Tlut0"), "Tlut0 (unknown cell)", "logic") for i in ins for o in outputs(cell)]
        return m

    def dedicated(self, drv: Cell, drv_pin: str, load: Cell, load_pin: str) -> bool:
        """The carry chain: CO to the next bit's CI and to the sum LUT's I3 (the LC's carry-in)."""
        return drv.type == "SB_CARRY" and (
            (load.type == "SB_CARRY" and load_pin == "CI") or (load.type in _LUTS and load_pin == "I3")
        )

    # -- place and route ---------------------------------------------------------------------------------

    def place_and_route(self, workdir: Path, device: Device, package: str, constraints: str) -> RoutedRun:
        """nextpnr-ice40 (``--up5k --package sg48 --pcf top.pcf --asc top.asc``), then ``icepack`` to top.bin."""
        from ._yowasp import ICEPACK, NEXTPNR_ICE40
        from .pnr import nextpnr, run_tool

        pnr = NEXTPNR_ICE40
        pack = ICEPACK
        argv = [_NEXTPNR_DEVICE[device.name], "--package", package.lower(), "--json", "netlist.json"]
        argv += ["--pcf", constraints, "--asc", "top.asc"]
        report, log = nextpnr(pnr, argv, workdir, device.name)
        run_tool(pack, ["top.asc", "top.bin"], workdir)
        return RoutedRun(report, log, "top.bin", (pnr.name, pack.name))


_NEXTPNR_DEVICE = {"ice40up5k": "--up5k"}

ICE40 = register_family(Ice40Family())
