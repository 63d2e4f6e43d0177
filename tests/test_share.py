"""``architecture: shared`` (issue 23 item 3): the joined controller list-scheduled onto a budget of shared
multipliers. Properties, not counts: every op reads its arguments after they are computed (a shared unit's
from registers), no unit is used twice in a cycle, and the hardware equals the bit-true model on every sample.
"""

from __future__ import annotations

import functools
import itertools
import json
from pathlib import Path

import pytest

from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.ops.share import lifetimes, plan, violations
from ugvhdl.sim.loop import run_mission
from ugvhdl.spec import load_design, parse_design_text

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = sorted(p.name for p in (ROOT / "designs").glob("*.yaml"))


@functools.cache
def _graph(name: str, architecture: str | None = None):
    return build_graph(load_design(str(ROOT / "designs" / name)), architecture=architecture)


def _shared_text(name: str) -> str:
    text = (ROOT / "designs" / name).read_text()
    assert text.count("\nclock_hz:") == 1
    return text.replace("\nclock_hz:", "\narchitecture: shared\nclock_hz:", 1)


@pytest.mark.parametrize("name", DESIGNS)
@pytest.mark.parametrize("mults", [1, 2])
def test_schedule_under_a_budget_keeps_its_promises(name: str, mults: int) -> None:
    p = plan(_graph(name), {"mult": mults})
    assert violations(p) == []
    products = [o for o in p.joined.dp.live() if o.kind == "mul" and o.index in p.schedule.shared]
    assert products, "every design has hard products"
    used = {(u, p.schedule.cycle[o.index]) for o in products for _, u in [p.schedule.shared[o.index]]}
    assert len(used) == len(products)  # one product per unit and cycle
    assert {u for u, _ in used} <= set(range(mults))


def test_two_multipliers_are_never_slower_than_one() -> None:
    for name in DESIGNS:
        one, two = plan(_graph(name), {"mult": 1}), plan(_graph(name), {"mult": 2})
        assert two.latency <= one.latency, name


def test_violations_see_a_unit_used_twice_and_an_argument_read_too_early() -> None:
    p = plan(_graph("rc_truck.yaml"))
    s = p.schedule
    a, b = sorted(s.shared, key=lambda i: s.cycle[i])[:2]
    s.cycle[b] = s.cycle[a]
    found = violations(p)
    assert (
        f"mult0 is used twice in cycle {s.cycle[a]}, by {p.joined.dp.ops[a].name} and {p.joined.dp.ops[b].name}."
        in (found)
    )
    p = plan(_graph("rc_truck.yaml"))
    s = p.schedule
    first = min(s.shared, key=lambda i: s.cycle[i])
    o = p.joined.dp.ops[first]
    late = max((x for x in o.args if x.kind != "const"), key=lambda x: s.cycle[x.index])
    s.cycle[first] = 1
    assert any(v.startswith(f"{o.name} loads {late.name} into its unit") for v in violations(p))


def test_violations_see_a_unit_result_read_later_without_its_register() -> None:
    p = plan(_graph("rc_truck.yaml"))
    s = p.schedule
    assert s.multicycle  # the default targets' sign-off takes multicycle paths
    later = [
        (o, a)
        for o in p.joined.dp.live()
        for a in o.args
        if a.index in s.shared and s.cycle[o.index] > s.cycle[a.index]
    ]
    assert later
    o, a = later[0]
    s.held = s.held - {a.index}
    assert f"{o.name} reads {a.name} in cycle {s.read_cycle(o)} without its register." in violations(p)


@pytest.mark.parametrize("name", DESIGNS)
def test_unit_results_share_registers_by_lifetime(name: str) -> None:
    p = plan(_graph(name))
    s, life = p.schedule, lifetimes(p)
    results = [i for i in s.shared if i in life]  # the unit results read in a later cycle
    owners = {s.registers.get(i, i) for i in results}
    assert len(owners) < len(results)
    assert all(s.shared[i] == s.shared[o] for i, o in s.registers.items())  # one unit's product bits
    for o in owners:  # left edge: each register's values one after the other
        spans = sorted(life[i] for i, k in s.registers.items() if k == o)
        assert all(b[0] >= a[1] for a, b in itertools.pairwise(spans))


def test_a_bound_register_names_every_cycle_it_loads_in() -> None:
    """For the multicycle timing and the UCF (``back.timing``): sample cycles, the core's cycle 0 being 1."""
    from amaranth.back import rtlil

    from ugvhdl.rtl.controller import ControllerTop

    g = _graph("rc_truck.yaml", "shared")
    s = g.shared.schedule
    text = rtlil.convert(ControllerTop(g))
    for owner in set(s.registers.values()):
        cycles = sorted(1 + s.cycle[i] for i, o in s.registers.items() if o == owner)
        assert len(cycles) > 1 and f'attribute \\ugvhdl_cycle "{",".join(map(str, cycles))}"' in text


def test_violations_see_two_values_live_in_one_register() -> None:
    p = plan(_graph("rc_truck.yaml"))
    s, ops, life = p.schedule, p.joined.dp.ops, lifetimes(p)
    a, b = next(
        (a, b) for a in s.shared for b in s.shared if a in life and b in life and life[a][0] < life[b][0] < life[a][1]
    )
    s.registers = {a: a, b: a}
    assert violations(p) == [
        f"{ops[b].name} is loaded into the register of {ops[a].name} in cycle {life[b][0]}, "
        f"while {ops[a].name} is still read in cycle {life[a][1]}."
    ]


def test_dump_shows_cycles_and_units() -> None:
    p = plan(_graph("rc_truck_proposed.yaml"))
    text = p.dump()
    assert text.startswith(f"# shared: units {{'mult': 1}}, latency {p.latency} cycles\n")
    on_unit = [line for line in text.splitlines() if " mult0  [" in line]
    assert len(on_unit) == len(p.schedule.shared) > 0 and all(" = mul " in line for line in on_unit)
    assert "state speed_ctl.acc" in text and "output steering <- %" in text


def test_shared_is_chosen_design_wide_and_counts_its_cycles() -> None:
    g = build_graph(parse_design_text(_shared_text("rc_truck.yaml"), "rc.yaml"))
    assert g.shared is not None and g.cycles_to_done == g.shared.latency + 2
    assert all(b.architecture in (None, "serial") for b in g.blocks.values())
    same = _graph("rc_truck.yaml", "shared")
    assert same.shared is not None and same.cycles_to_done == g.cycles_to_done
    s = g.shared.schedule
    shared = json.loads(json.dumps(g.summary()))["shared"]
    assert shared["products"] == len(s.shared) and shared["units"] == {"mult": 1}
    results = shared["result_registers"]
    assert results["registers"] == results["results"] - len(s.registers) + len(set(s.registers.values())) > 0
    assert results["registers"] < results["results"] <= len(s.shared)


def test_shared_on_one_block_is_a_located_error() -> None:
    text = (
        (ROOT / "designs" / "rc_truck.yaml")
        .read_text()
        .replace("    width: 24 ", "    width: 24\n    architecture: shared ", 1)
    )
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("    architecture: shared"))
    with pytest.raises(DesignErrors) as exc:
        build_graph(parse_design_text(text, "rc.yaml"))
    assert [str(e) for e in exc.value.errors] == [
        f"rc.yaml:{line}:19: error: block 'bearing' (atan2): architecture: shared is a form of the whole controller, "
        "not of one block; write it at the design's top level (or build with --architecture shared)."
    ]


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_verilator_equals_fixed_on_every_sample(name: str, tmp_path: Path) -> None:
    g = _graph(name, "shared")
    run = run_mission(g, "verilator")
    s = run.summary()
    assert s["completed"] and s["bit_true_check"]["agree"], s["bit_true_check"]
    assert s["bit_true_check"]["samples"] == s["samples"] > 1000
    assert s["cycles"] == s["samples"] * g.cycles_to_done


@pytest.mark.slow
def test_amaranth_equals_fixed_on_every_sample() -> None:
    g = _graph("rc_truck_proposed.yaml", "shared")
    s = run_mission(g, "amaranth", time_limit=60 * g.design.sample_period).summary()
    assert s["bit_true_check"]["agree"] and s["bit_true_check"]["samples"] == s["samples"] == 60
    assert s["cycles"] == 60 * g.cycles_to_done
    json.dumps(s)


@pytest.mark.slow
def test_the_shared_core_keeps_the_cores_promises(tmp_path: Path) -> None:
    """handshake (done exactly cycles_to_done after start), hold and ranges, proved on the shared core's Verilog
    (the steering's bound checked on the joined datapath's output register)."""
    from ugvhdl.back.prove import prove

    g = _graph("rc_truck_proposed.yaml", "shared")
    results = prove(g, tmp_path, ["handshake", "hold", "ranges"])
    assert [(r.name, r.result) for r in results] == [("handshake", "proved"), ("hold", "proved"), ("ranges", "proved")]
    assert [b["output"] for b in results[2].bounds] == ["steering"]


@pytest.mark.slow
def test_hil_on_a_simulated_board_equals_the_model(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from ugvhdl.cli import cli

    design = tmp_path / "rc_truck_proposed.yaml"
    design.write_text(_shared_text("rc_truck_proposed.yaml"))
    out = tmp_path / "hil"
    res = CliRunner().invoke(cli, ["hil", str(design), "--simulate", "--time-limit", "5", "--no-plots", "-o", str(out)])
    assert res.exit_code == 3, res.output  # the mission is not over in 5 s
    s = json.loads((out / "summary.json").read_text())
    g = build_graph(parse_design_text(design.read_text(), str(design)))
    assert s["bit_true_check"] == {"samples": 50, "agree": True, "first_divergence": None}
    assert s["cycles"] == 50 * g.cycles_to_done


@pytest.mark.slow
def test_slower_blocks_in_the_shared_core_equal_fixed() -> None:
    """Rates 1/2 and 1/3 (sample counters, held outputs and states as ops of the joined graph) in hardware."""
    g = build_graph(load_design(str(ROOT / "tests" / "data" / "multirate.yaml")), architecture="shared")
    assert {"_sample_mod2", "_sample_mod3"} <= set(g.shared.joined.dp.states)
    s = run_mission(g, "verilator").summary()
    assert s["completed"] and s["bit_true_check"]["agree"], s["bit_true_check"]
    assert s["bit_true_check"]["samples"] == s["samples"] > 100
