"""What the board-level simulation of the autopilot costs: cycles of the 12 MHz core per second at the pins, with
the truck in the loop (2 s of the star mission in AUTO), and how much of that is Python (CPU time outside
``ugv_board_run``). The build comes from the usual cache (``build/verilator-cache``).
"""

import time

from ugvhdl.sim.board_level import BoardLevel
from ugvhdl.spec import load_design

PERIODS = 20


def _receiver(f: int) -> dict[str, int]:
    return {"steering": 1500, "throttle": 1500, "mode": 1000 if f < 5 else 2000}


def run() -> dict[str, tuple[float, str]]:
    board = BoardLevel(load_design("examples/rc_truck_autopilot.yaml"), "star")
    board.fly(2, _receiver)  # to the first AUTO sample
    native = board._run
    inside = [0.0]

    def timed(*args):
        t = time.process_time()
        try:
            return native(*args)
        finally:
            inside[0] += time.process_time() - t

    board._run = timed
    c0, w0, cycles = time.process_time(), time.perf_counter(), board.cycle
    board.fly(PERIODS, _receiver)
    cpu, wall, cycles = time.process_time() - c0, time.perf_counter() - w0, board.cycle - cycles
    return {
        "board_level_cycles_per_cpu_s": (cycles / cpu, "cycles/s"),
        "board_level_cycles_per_wall_s": (cycles / wall, "cycles/s"),
        "board_level_python_share": (100 * (cpu - inside[0]) / cpu, "%"),
        "board_level_cpu_s_per_sim_s": (cpu / (PERIODS * board.design.sample_period), "s/s"),
    }


if __name__ == "__main__":
    for name, (value, unit) in run().items():
        print(f"{name}: {value:.4g} {unit}")
