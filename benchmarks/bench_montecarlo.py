"""Monte Carlo campaigns: 1000 star missions with the mass ±20 % and the start x ~ N(0, 1 m), one batch each on
the bit-true ``fixed`` model and on Verilator (a batch of model instances stepped inside the C++ harness).

Truck-samples/s counts the samples of every run up to its own arrival (what the campaign needs), divided by
the campaign's whole wall time (drawing the trucks, loading the models, flying, the metrics). The Verilog is
generated and the Verilator model compiled beforehand, outside the timing (a campaign does both once, a few
seconds, whatever its size). Verilator runs the design's own hardware (the serial CORDIC: 181 cycles per sample)
on one thread and on two (``--workers 2``: threads of this process, the models step in C++ without the GIL), and
the parallel CORDIC (``--architecture parallel``: the same integers in 28 cycles) on two threads. The machine
is shared, so the figures per CPU second are given too (user + system time of this process: the campaign runs
in it). The fixed rows and every Verilator campaign's rows must be identical.

A campaign on Verilator runs the bit-true model beside the hardware on every sample of every run (the check
``simulate`` makes); ``verilator_unchecked`` is the one-thread campaign without it, so
``montecarlo_bit_true_check_cpu_cost`` is what the check costs: the CPU seconds with it over those without
(the wall-time ratio is given too, but on a shared machine it measures the neighbours as much).
"""

from __future__ import annotations

import resource
import time
from pathlib import Path

from ugvhdl.back.verilog import controller_verilog
from ugvhdl.ir import build_graph
from ugvhdl.montecarlo import parse_vary, run_campaign
from ugvhdl.sim.verilated_batch import VerilatorBatchBackend
from ugvhdl.spec import load_design

DESIGN = Path(__file__).resolve().parent.parent / "designs" / "rc_truck.yaml"
RUNS = 1000
#: (name, backend, architecture override, workers, the bit-true check beside the hardware)
CAMPAIGNS = (
    ("fixed", "fixed", None, 1, False),
    ("verilator", "verilator", None, 1, True),
    ("verilator_unchecked", "verilator", None, 1, False),
    ("verilator_2_threads", "verilator", None, 2, True),
    ("verilator_parallel_2_threads", "verilator", "parallel", 2, True),
)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run() -> dict[str, tuple[float, str]]:
    d = load_design(DESIGN)
    vary = parse_vary(["M=±20%", "x0=N(0,1)"], d)
    out: dict[str, tuple[float, str]] = {}
    rows = {}
    cpus: dict[str, tuple[float, float]] = {}  # name -> (wall, CPU seconds)
    for name, backend, arch, workers, checked in CAMPAIGNS:
        g = build_graph(d, "star", architecture=arch)
        text = None
        if backend == "verilator":
            text = controller_verilog(g, d.name)
            VerilatorBatchBackend(g, 1, verilog=text)  # compile (or find in the cache) before timing
        t0, c0 = time.perf_counter(), _cpu()
        VerilatorBatchBackend.hardware = checked  # off: no bit-true model beside it (only to measure its cost)
        try:
            res = run_campaign(g, backend, RUNS, 0, vary, workers=workers, architecture=arch, verilog=text)
        finally:
            VerilatorBatchBackend.hardware = True
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        cpus[name] = (wall, cpu)
        if backend == "verilator":
            assert (res.bit_true_check["truck_samples"] > 0) == checked and res.bit_true_check["agree"]
        samples = sum(r.samples for r in res.rows)
        assert len(res.rows) == RUNS and not res.interrupted
        out[f"montecarlo_{name}_truck_samples_per_s"] = (samples / wall, "truck-samples/s")
        out[f"montecarlo_{name}_truck_samples_per_cpu_s"] = (samples / cpu, "truck-samples/s")
        out[f"montecarlo_{name}_1000_star_wall_s"] = (wall, "s")
        out[f"montecarlo_{name}_success_rate"] = (sum(r.completed for r in res.rows) / RUNS, "")
        if backend == "verilator":
            out[f"montecarlo_{name}_cycles_per_sample"] = (g.cycles_to_done, "cycles")
        rows[name] = [(r.samples, r.max_xtrack_m, r.waypoints_reached) for r in res.rows]
    for name in rows:
        assert rows[name] == rows["fixed"], f"the fixed and {name} campaigns differ"
    checked, unchecked = cpus["verilator"], cpus["verilator_unchecked"]
    out["montecarlo_bit_true_check_cpu_cost"] = (checked[1] / unchecked[1], "x CPU time")
    out["montecarlo_bit_true_check_wall_cost"] = (checked[0] / unchecked[0], "x wall time")
    return out


if __name__ == "__main__":
    for k, (v, u) in run().items():
        print(f"{k} = {v:.6g} {u}")
