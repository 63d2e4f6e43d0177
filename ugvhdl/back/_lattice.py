"""What the two open Lattice families (``ice40``, ``ecp5``) share: devices and delay tables kept as tables of
their module, and yosys' finishing checks without ``autoname``."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, ClassVar

from .devices import DelayTable, Device
from .family import Family

if TYPE_CHECKING:
    from ..ops import Op


class LatticeFamily(Family):
    _devices: ClassVar[Mapping[str, Device]]
    _tables: ClassVar[Mapping[str, DelayTable]]  # by normalised speed grade

    def finish_commands(self, top: str) -> list[str]:
        """The pass up to its ``check`` label, then its checks without ``autoname``: autoname would rename
        the flip-flop cells after their nets, and the register names are matched by cell name."""
        return [self.synth_command(top, "map_luts:check"), "hierarchy -check", "check -noinit", "blackbox =A:whitebox"]

    @property
    def devices(self) -> Mapping[str, Device]:
        return self._devices

    def speed_grades(self) -> tuple[str, ...]:
        return tuple(sorted(self._tables))

    def delay_table(self, speed: str) -> DelayTable:
        return self._tables[self.norm_speed(speed)]


def _lattice_op_delay(
    carry: Callable[[int], float],
    lut: float,
    mult: float,
    rom: float,
    mult_width: int,
    is_addsub: Callable[[Op], bool],
) -> Callable[[Op], float | tuple[float, ...]]:
    """The delay of one datapath op on a LUT4 family with a carry chain and hard multipliers, from the
    family's ``carry(width)``, one LUT level with its net, a multiplier with its net and a table lookup (the
    same rules as the Xilinx families' ``op_delays``)."""

    def delay(o: Op) -> float | tuple[float, ...]:
        k = o.kind
        if k in ("add", "sub", "neg"):
            return carry(o.fmt.width)
        if k == "compare":
            a, b = o.args
            if b.kind == "const" and b.attrs["raw"] == 0 and o.attrs["op"] in ("<", ">="):
                return 0.0  # the sign bit
            return carry(max(a.fmt.width, b.fmt.width))
        if k == "resize":
            src, dst = o.args[0].fmt, o.fmt
            d = carry(src.width) if src.frac > dst.frac and o.attrs["rounding"] != "truncate" else 0.0
            if o.attrs["overflow"] == "saturate" and dst.int_bits < src.int_bits + (d > 0):
                d += 3 * lut
            return d
        if k == "select" and is_addsub(o):  # one adder-subtractor: its mode enters the carry chain
            return (carry(o.fmt.width) + lut, lut, lut)
        if k in ("select", "and", "or", "not"):
            return lut
        if k == "mul":
            wide = max(a.fmt.width for a in o.args) > mult_width
            return mult + (carry(o.fmt.width) if wide else 0.0)
        if k == "rom":
            return rom
        return 0.0  # inputs, state, constants, shifts, pass-throughs

    return delay
