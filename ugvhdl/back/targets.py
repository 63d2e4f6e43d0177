"""The build targets (a device at a speed grade) and the timing corners a schedule must meet.

One Verilog serves every target of a build, so the scheduling pass (``ugvhdl.ops.schedule``) places its
registers for all of the targets' families and speed grades at once: a chain of operations shares a cycle only
where it fits the clock on each of them. The target set comes from the build (``ugvhdl build -t``); a graph
built for simulation, HIL or a report without a build uses :data:`DEFAULT_TARGETS`, so that the default
build's Verilog and every simulation of the design have the same schedule and the same cycles to ``done``.
This module has no dependencies on the rest of the back end, so the design graph can import it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["DEFAULT_TARGETS", "TARGETS", "Target", "corners"]


@dataclass(frozen=True)
class Target:
    name: str
    device: str
    family: str  # the device family (ugvhdl.back.family): xc2vp, xc3sa, ice40, ecp5
    speed: str
    board: str  # where this part sits in the thesis

    def to_json(self) -> dict[str, str]:
        return {
            "name": self.name,
            "device": self.device,
            "family": self.family,
            "speed": self.speed,
            "board": self.board,
        }


TARGETS: dict[str, Target] = {
    t.name: t
    for t in (
        Target("xc2vp30-7", "xc2vp30", "xc2vp", "-7", "XUP Virtex-II Pro board (the thesis' co-simulation)"),
        Target("xc3s1400an-4", "xc3s1400an", "xc3sa", "-4", "UGV autopilot, Spartan-3AN XC3S1400AN (the target)"),
        Target("xc3s1400an-5", "xc3s1400an", "xc3sa", "-5", "UGV autopilot, faster speed grade"),
        Target("xc3s700an-4", "xc3s700an", "xc3sa", "-4", "Spartan-3AN Starter Kit"),
        Target("ice40up5k-sg48", "ice40up5k", "ice40", "up5k", "iCEBreaker, iCE40UP5K-SG48 (open tool chain)"),
        Target("lfe5u-85f-6", "lfe5u-85f", "ecp5", "-6", "ULX3S, ECP5 LFE5U-85F-6BG381C (open tool chain)"),
    )
}
DEFAULT_TARGETS = ("xc2vp30-7", "xc3s1400an-4", "xc3s1400an-5")


def corners(targets: Iterable[str] = DEFAULT_TARGETS) -> tuple[tuple[str, str], ...]:
    """The distinct (family, speed grade) pairs of ``targets``, in their order: the timing corners."""
    out: dict[tuple[str, str], None] = {}
    for name in targets:
        if name not in TARGETS:
            raise ValueError(f"Unknown target '{name}'; known: {', '.join(TARGETS)}.")
        t = TARGETS[name]
        out[(t.family, t.speed)] = None
    return tuple(out)
