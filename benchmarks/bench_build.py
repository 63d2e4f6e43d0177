"""How long ``ugvhdl build`` takes on the thesis design: the core only, and with synthesis and timing.

The full build synthesises once per family (xc2vp, xc3sa) and runs the timing estimate for each of the three
default targets, for the chosen architecture and (the default, the design-space report) the others too;
``--no-explore`` the chosen one only; the ``--no-synth`` build only elaborates the design and writes the Verilog.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from ugvhdl.back.build import DEFAULT_TARGETS, build
from ugvhdl.ir import build_graph
from ugvhdl.spec import load_design

DESIGN = Path(__file__).resolve().parent.parent / "designs" / "rc_truck.yaml"


def run() -> dict[str, tuple[float, str]]:
    out: dict[str, tuple[float, str]] = {}
    runs = (("build_no_synth_s", False, False), ("build_with_synth_s", True, True))
    runs += (("build_with_synth_no_explore_s", True, False),)
    for label, synth, explore in runs:
        with tempfile.TemporaryDirectory(prefix="ugvhdl-bench-build-") as tmp:
            t0 = time.perf_counter()
            g = build_graph(load_design(DESIGN), "star")
            build(g, Path(tmp), DEFAULT_TARGETS, synth=synth, explore=explore)
            out[label] = (time.perf_counter() - t0, "s")
    out["ratio_build_synth_over_no_synth"] = (out["build_with_synth_s"][0] / out["build_no_synth_s"][0], "x")
    return out
