"""Re-entering AUTO (issue 24, modes and state): the core's ``reenter`` against the bit-true model's
:func:`ugvhdl.vehicle.model.reenter`, sample by sample, on the pure-pursuit design (whose path follower reads
where the planner's segment starts). The autopilot top's take-over and hand-back is in test_autopilot_top.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from amaranth.sim import Simulator

from ugvhdl.ir import build_graph
from ugvhdl.rtl.controller import ControllerTop, controller_signature
from ugvhdl.sim.backends import FixedBackend
from ugvhdl.spec import load_design
from ugvhdl.vehicle.model import reenter

DESIGN = load_design("designs/pure_pursuit.yaml")
# Star mission, waypoint 0 at (-70, -75): the truck starts on it, drives towards waypoint 1 (0, 30), and the
# pilot then carries it to (10, 20) and hands back.
BEFORE = [(-70.0, -75.0 + 0.5 * k, 1.2, 1.0) for k in range(6)]
AFTER = [(10.0, 20.0 + 0.25 * k, -0.5, 0.8) for k in range(6)]


def _real(sample):
    return {n: np.array([v]) for n, v in zip(("x", "y", "heading", "velocity"), sample, strict=True)}


def _hardware(graph, samples, reenter_before):
    """Outputs and state after each sample of the core in Amaranth's simulator, ``reenter`` pulsed once
    before sample ``reenter_before``."""
    core = ControllerTop(graph)
    model = FixedBackend(graph)
    got = []

    async def bench(ctx):
        states = core.state_signals()
        for k, sample in enumerate(samples):
            if k == reenter_before:
                ctx.set(core.reenter, 1)
                await ctx.tick()
                ctx.set(core.reenter, 0)
            raw = model.gateway_in(_real(sample))
            for name, sig in core.inputs.items():
                ctx.set(sig.as_value(), int(raw[name][0]))
            ctx.set(core.start, 1)
            await ctx.tick()
            ctx.set(core.start, 0)
            while not ctx.get(core.done):
                await ctx.tick()
            await ctx.tick()
            out = {n: ctx.get(s.as_value()) for n, s in core.outputs.items()}
            got.append((out, {n: ctx.get(v) for n, v in states.items()}))

    sim = Simulator(core)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return got


def _model(graph, samples, reenter_before):
    backend = FixedBackend(graph)
    out = []
    for k, sample in enumerate(samples):
        if k == reenter_before:
            backend.states = reenter(graph, backend.states)
        res = backend.compute(_real(sample))
        out.append(({n: int(v[0]) for n, v in res.outputs_raw.items()}, {n: int(v[0]) for n, v in res.state.items()}))
    return out


@pytest.fixture(scope="module")
def graph():
    return build_graph(DESIGN).reentrant()


def test_the_core_re_enters_as_the_model_sample_by_sample(graph):
    samples, at = BEFORE + AFTER, len(BEFORE)
    hw, model = _hardware(graph, samples, at), _model(graph, samples, at)
    for k, ((hw_out, hw_state), (m_out, m_state)) in enumerate(zip(hw, model, strict=True)):
        assert hw_out == m_out, k
        assert hw_state == {n: m_state[n] for n in hw_state}, k
    # the waypoint index is kept (the truck passed waypoint 0 before), the segment starts where it was handed
    # back: (10, 20) in s12.4, and the PI controller's integral started again from 0
    before, after = model[at - 1][1], model[at][1]
    assert before["planner.index"] == after["planner.index"] == 1
    assert (after["planner.x_start"], after["planner.y_start"], after["planner.rejoined"]) == (160, 320, 1)
    continued = _model(graph, samples, None)
    assert [o for o, _ in model[at:]] != [o for o, _ in continued[at:]]
    assert [o for o, _ in model[:at]] == [o for o, _ in continued[:at]]


def test_the_first_sample_after_power_on_starts_the_segment_where_the_truck_is(graph):
    first = _model(graph, AFTER[:1], None)[0][1]
    assert (first["planner.index"], first["planner.x_start"], first["planner.y_start"]) == (0, 160, 320)
    assert first["planner.fresh"] == 0 and first["planner.rejoined"] == 1


def test_only_a_graph_built_to_re_enter_has_the_port_and_the_segment_state():
    plain = build_graph(DESIGN)
    assert "reenter" not in controller_signature(plain).members
    assert plain.blocks["planner"].state_formats.keys() == {"index", "arrived"}
    again = plain.reentrant()
    assert again.reentrant() is again and "reenter" in controller_signature(again).members
    assert again.blocks["planner"].state_formats.keys() == {
        "index",
        "arrived",
        "fresh",
        "rejoined",
        "x_start",
        "y_start",
    }
    with pytest.raises(ValueError, match=r"^The graph is not built to re-enter AUTO; use graph\.reentrant\(\)\.$"):
        reenter(plain, FixedBackend(plain).states)


@pytest.mark.parametrize("at", [4, 7])
def test_a_re_entry_restarts_a_lower_rate_block_in_its_phase_as_the_model(at):
    # a PI controller at rate 1/3 (its held output, its sample counter): re-entered between its samples
    graph = build_graph(load_design("tests/data/multirate_held.yaml")).reentrant()
    samples = BEFORE + AFTER
    hw, model = _hardware(graph, samples, at), _model(graph, samples, at)
    for k, ((hw_out, hw_state), (m_out, m_state)) in enumerate(zip(hw, model, strict=True)):
        assert hw_out == m_out and hw_state == {n: m_state[n] for n in hw_state}, k
    assert [o for o, _ in model[at:]] != [o for o, _ in _model(graph, samples, None)[at:]]
