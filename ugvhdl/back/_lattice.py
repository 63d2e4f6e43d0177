"""What the two open Lattice families (``ice40``, ``ecp5``) share: devices and delay tables kept as tables of
their module, and yosys' finishing checks without ``autoname``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

from .devices import DelayTable, Device
from .family import Family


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
