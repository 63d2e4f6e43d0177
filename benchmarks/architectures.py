"""The thesis design with its bearing CORDIC parallel (unrolled) and word-serial: resources and Fmax per target.

For each architecture of ``bearing`` (``designs/rc_truck.yaml``, block type ``atan2``) it runs the ``ugvhdl
build`` machinery (yosys per family, the timing estimate per target) on the whole controller, and the same
synthesis on the bearing block alone (its module with its ports, out of context), so that the block's share is
measured rather than estimated by difference. Run from the repository: ``python benchmarks/architectures.py``
(``--targets`` to choose, ``--block-only`` to skip the whole design); it takes minutes (yosys runs per family).

The serial CORDIC takes about 150 cycles instead of 18 (far inside a sample); registers hold for the sample, so
the other paths need no delay chains to wait for it.
"""

from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path
from typing import Any

from amaranth.back import verilog

from ugvhdl.back.build import DEFAULT_TARGETS, build, estimate
from ugvhdl.ir import build_graph
from ugvhdl.rtl.controller import BlockHardware
from ugvhdl.spec import load_design

DESIGN = Path(__file__).resolve().parent.parent / "designs" / "rc_truck.yaml"
ARCHITECTURES = ("parallel", "serial")


def design_with(architecture: str, folder: Path, block: str = "bearing") -> Path:
    """The thesis design with ``architecture:`` set on ``block`` (written into ``folder``)."""
    text = DESIGN.read_text()
    m = re.search(rf"  - name: {block}\b.*?\n(?=\n|  - name:)", text, re.S)
    if m is None:
        raise ValueError(f"The design has no block '{block}'.")
    head = m.group(0)
    head = re.sub(r"\n    architecture: \w+", "", head)
    path = folder / f"rc_truck_{block}_{architecture}.yaml"
    path.write_text(text.replace(m.group(0), head + f"    architecture: {architecture}\n"))
    return path


def block_verilog(graph: Any, name: str) -> str:
    """The block alone as a Verilog module: its inputs, ``valid``, its outputs and state as ports."""
    b = graph.blocks[name]
    hw = BlockHardware(b, dict(b.in_formats))
    ports = [hw.valid, *(s.as_value() for s in hw.ins.values()), *(s.as_value() for s in hw.outs.values())]
    ports += [s.as_value() for s in hw.state.values()]
    return verilog.convert(hw, name=name, ports=ports, emit_src=False)


def measure(architecture: str, targets: tuple[str, ...], whole: bool = True) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="ugvhdl-arch-") as tmp:
        g = build_graph(load_design(design_with(architecture, Path(tmp))), "star")
        period = 1e9 / g.design.clock_hz
        row: dict[str, Any] = {
            "latency": g.blocks["bearing"].latency,
            "cycles_to_done": g.cycles_to_done,
            "block": {},
            "design": {},
        }
        for t, _net, res, rep in estimate(block_verilog(g, "bearing"), "bearing", targets, period):
            row["block"][t.name] = (res["luts"], res["ffs"], rep.fmax_mhz)
        if whole:
            out = Path(tmp) / "build"
            out.mkdir()
            for tname, s in build(g, out, targets, explore=False)["targets"].items():
                row["design"][tname] = (s["luts"], s["ffs"], s["fmax_mhz"])
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", nargs="+", default=list(DEFAULT_TARGETS))
    ap.add_argument("--block-only", action="store_true", help="synthesise only the bearing block")
    args = ap.parse_args()
    targets = tuple(args.targets)
    rows = {a: measure(a, targets, not args.block_only) for a in ARCHITECTURES}
    print("bearing (atan2, 16 iterations, 24 bits) on the thesis design, mission ROM 'star'")
    print(f"{'architecture':12} {'target':14} {'what':8} {'LUTs':>6} {'FFs':>6} {'Fmax MHz':>9}  latency")
    for a, row in rows.items():
        for what in ("block", "design"):
            for tname, (luts, ffs, fmax) in row[what].items():
                lat = row["latency"] if what == "block" else row["cycles_to_done"]
                f = f"{fmax:9.1f}" if fmax else f"{'-':>9}"
                print(f"{a:12} {tname:14} {what:8} {luts:6d} {ffs:6d} {f}  {lat}")


if __name__ == "__main__":
    main()
