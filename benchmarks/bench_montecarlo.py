"""Monte Carlo campaigns: 1000 star missions with the mass ±20 % and the start x ~ N(0, 1 m), one batch each on
the bit-true ``fixed`` model and on Verilator (a batch of model instances stepped inside the C++ harness).

Truck-samples/s counts the samples of every run up to its own arrival (what the campaign needs), divided by
the campaign's whole wall time (drawing the trucks, building the backend from a warm Verilator cache, flying,
the metrics). The Verilator model is compiled beforehand, outside the timing. The machine is shared, so the
figures per CPU second of this process are given too (the campaign runs in this one process).
"""

from __future__ import annotations

import time
from pathlib import Path

from ugvhdl.ir import build_graph
from ugvhdl.montecarlo import parse_vary, run_campaign
from ugvhdl.sim.verilated_batch import VerilatorBatchBackend
from ugvhdl.spec import load_design

DESIGN = Path(__file__).resolve().parent.parent / "designs" / "rc_truck.yaml"
RUNS = 1000


def run() -> dict[str, tuple[float, str]]:
    d = load_design(DESIGN)
    g = build_graph(d, "star")
    vary = parse_vary(["M=±20%", "x0=N(0,1)"], d)
    VerilatorBatchBackend(g, 1)  # compile (or find in the cache) before timing
    out: dict[str, tuple[float, str]] = {}
    rows = {}
    for backend in ("fixed", "verilator"):
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_campaign(g, backend, RUNS, 0, vary)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        samples = sum(r.samples for r in res.rows)
        assert len(res.rows) == RUNS and not res.interrupted
        out[f"montecarlo_{backend}_truck_samples_per_s"] = (samples / wall, "truck-samples/s")
        out[f"montecarlo_{backend}_truck_samples_per_cpu_s"] = (samples / cpu, "truck-samples/s")
        out[f"montecarlo_{backend}_1000_star_wall_s"] = (wall, "s")
        out[f"montecarlo_{backend}_success_rate"] = (sum(r.completed for r in res.rows) / RUNS, "")
        rows[backend] = [(r.samples, r.max_xtrack_m, r.waypoints_reached) for r in res.rows]
    assert rows["fixed"] == rows["verilator"], "fixed and verilator campaigns differ"
    return out


if __name__ == "__main__":
    for k, (v, u) in run().items():
        print(f"{k} = {v:.6g} {u}")
