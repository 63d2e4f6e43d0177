"""The properties ``ugvhdl prove`` checks, by name: their kind and what each says.

The one list of them, without Amaranth, so the command line offers them (``--property``) and prints them in
``--help`` at startup; ``ugvhdl/back/prove.py`` generates each one's check.
"""

from __future__ import annotations

__all__ = ["DEFAULT_DEPTH", "PROPERTIES"]

#: name -> (kind, what it says), in the order they run.
PROPERTIES: dict[str, tuple[str, str]] = {
    "handshake": ("control", "after start, done rises exactly the scheduled cycles later and not before"),
    "hold": ("control", "outputs and state change only in a sample's cycles: constant from done to the next start"),
    "ranges": ("range", "every output the design saturates or clamps stays within its static interval bound"),
    "assert": ("assert", "each assertion of the design file ('assert:') holds whenever a sample is done"),
    "pulses": (
        "autopilot",
        "the autopilot top's servo and ESC pulses stay within their configured widths for any controller output",
    ),
    "failsafe": (
        "autopilot",
        "the autopilot top holds (HOLD) the cycle after its receiver has been lost for the configured time",
    ),
    "mission": (
        "autopilot",
        "the autopilot top's mission loader never writes the bank the planner reads, and switches banks only "
        "outside AUTO",
    ),
    "link": (
        "link",
        "the frame receiver accepts exactly the frames whose CRC is right, from any state, and "
        "drives the core only from them",
    ),
}
#: Steps of the induction and of the bounded check from reset: the generated lemma makes the control
#: properties 1-inductive, so a few steps prove them.
DEFAULT_DEPTH = 4
