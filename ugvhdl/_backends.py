"""The controller backends a mission can be flown on, by name: where each one's class lives and what it is.

This is the one list of them. The command line offers its names (``--backend``) without importing numpy,
Amaranth or the Verilator harness at startup, so the classes are named by module and attribute and imported
only when a run asks for one (:func:`ugvhdl.sim.get_backend`). A new backend is its class (whose ``name`` is
its key here) and one entry below.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BACKENDS", "BACKEND_NAMES", "BackendEntry", "backend_help"]


@dataclass(frozen=True)
class BackendEntry:
    """Where a backend's class is (``module:attribute``) and one line on what it simulates, for ``--help``."""

    target: str
    help: str

    @property
    def module(self) -> str:
        return self.target.partition(":")[0]

    @property
    def attribute(self) -> str:
        return self.target.partition(":")[2]


BACKENDS: dict[str, BackendEntry] = {
    "float": BackendEntry("ugvhdl.sim.backends:FloatBackend", "float64 reference"),
    "fixed": BackendEntry("ugvhdl.sim.backends:FixedBackend", "bit-true integer model"),
    "amaranth": BackendEntry("ugvhdl.sim.amaranth:AmaranthBackend", "the RTL in Amaranth's simulator, cycle by cycle"),
    "verilator": BackendEntry("ugvhdl.sim.verilated:VerilatorBackend", "the generated Verilog compiled with Verilator"),
}

#: The names, in the order the command line lists them.
BACKEND_NAMES: tuple[str, ...] = tuple(BACKENDS)


def backend_help(names: tuple[str, ...] = BACKEND_NAMES) -> str:
    """The ``--backend`` help: each name with what it simulates."""
    return "; ".join(f"{n}: {BACKENDS[n].help}" for n in names) + "."
