"""The whole controller as one op graph (``ugvhdl.ops.join``, issue 23 item 2): its bit-true model equals the
block-by-block model on every sample of whole missions, integers compared, for every design in designs/ and
the multirate test design (rates, held outputs, registered outputs read before their block)."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ugvhdl.ir import build_graph
from ugvhdl.ops.join import join
from ugvhdl.sim.backends import FixedBackend
from ugvhdl.sim.loop import run_mission
from ugvhdl.spec import load_design

ROOT = Path(__file__).resolve().parent.parent


def _cases() -> list[tuple[str, str]]:
    spec = importlib.util.spec_from_file_location("_record_bittrue", ROOT / "benchmarks" / "record_bittrue.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    multirate = "tests/data/multirate.yaml"
    return [*module.cases(), (multirate, next(iter(load_design(multirate).missions)))]


CASES = _cases()


class JoinedBeside(FixedBackend):
    """The per-block bit-true backend, with the joined graph's model stepped beside it on the same raw inputs;
    every sample's outputs and state are compared, and the overflow events summed."""

    def __init__(self, graph, n: int = 1, vcd=None) -> None:
        super().__init__(graph, n, vcd)
        self.joined = join(graph)
        self.model = self.joined.model()
        self.state = self.joined.fixed_state(n)
        self.samples = 0
        self.mismatches: list[str] = []
        self.joined_events: dict[str, int] = {}

    def compute(self, inputs):
        res = super().compute(inputs)
        outs, self.state, masks = self.model.run(res.inputs_raw, self.state, self.n)
        for signal, mask in masks.items():
            if np.count_nonzero(mask):
                self.joined_events[signal] = self.joined_events.get(signal, 0) + int(np.count_nonzero(mask))
        got = {f"out_{k}": v for k, v in outs.items()}
        got |= {f"state_{k}": v for k, v in self.state.items() if not k.startswith("_")}
        want = {f"out_{k}": v for k, v in res.outputs_raw.items()} | {f"state_{k}": v for k, v in res.state.items()}
        assert sorted(got) == sorted(want), f"The joined graph has the columns {sorted(got)}, not {sorted(want)}."
        bad = [c for c in want if [int(x) for x in np.atleast_1d(got[c])] != [int(x) for x in np.atleast_1d(want[c])]]
        if bad and len(self.mismatches) < 5:
            self.mismatches.append(f"sample {self.samples}: {bad}")
        self.samples += 1
        return res


@functools.cache
def _graph(design: str, mission: str):
    return build_graph(load_design(str(ROOT / design)), mission)


@pytest.mark.slow
@pytest.mark.parametrize(("design", "mission"), CASES, ids=[f"{Path(d).stem}/{m}" for d, m in CASES])
def test_joined_graph_equals_the_blocks_on_whole_missions(design: str, mission: str) -> None:
    backend = JoinedBeside(_graph(design, mission))
    run = run_mission(backend.graph, backend)
    assert run.summary()["completed"] and backend.samples == len(run.rows) > 100
    assert backend.mismatches == []
    per_block = {k: v for k, v in backend.events.counts.items() if not k.startswith("in.")}
    assert backend.joined_events == per_block


def test_joined_graph_keeps_block_and_location_on_every_op() -> None:
    g = _graph("designs/pure_pursuit.yaml", "star")
    j = join(g)
    blocks = {o.attrs["block"] for o in j.dp.ops}
    assert blocks == {*g.blocks, "_controller"}
    assert all(o.attrs["loc"] is not None and o.attrs["loc"].file.endswith("pure_pursuit.yaml") for o in j.dp.ops)
    # every connection resize of the design is one op of the block it feeds, at the connection's line
    resized = [e for e in g.edges if e.conn.resize is not None and e.conn.resize.format != g.formats[e.src]]
    ops = [o for o in j.dp.ops if o.kind == "resize" and o.name.endswith("_resized")]
    assert sorted((o.attrs["block"], o.attrs["loc"]) for o in ops) == sorted((e.dst.block, e.conn.loc) for e in resized)
    assert set(j.dp.states) == {f"{b}.{k}" for b, blk in g.blocks.items() for k in blk.state_formats}


def test_slower_block_holds_through_ops() -> None:
    """A block at rate 1/k: its state and held outputs are selected by the sample counter, an op of the graph."""
    g = build_graph(load_design("tests/data/multirate.yaml"))
    j = join(g)
    assert {"_sample_mod2", "_sample_mod3"} <= set(j.dp.states)
    held = {n for n in j.dp.states if ".held_" in n}
    assert held == {f"{b}.held_{p}" for b, blk in g.blocks.items() for p in blk.held_ports} != set()
    for name in held:
        nxt = j.dp.states[name].next
        assert nxt.kind == "select" and nxt.args[0].kind == "compare", f"{name} is not held by its rate's enable."
