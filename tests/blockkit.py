"""Test helpers: single blocks outside a design, driven through their bit-true model and their hardware."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import yaml
from amaranth.hdl import Module, Signal
from amaranth.sim import Simulator

from ugvhdl.blocks import BLOCK_TYPES, Block, Events
from ugvhdl.errors import Location
from ugvhdl.fixed import Fixed, Format
from ugvhdl.ops import Datapath, Schedule, emit
from ugvhdl.rtl.controller import BlockHardware
from ugvhdl.spec import MissionSpec, load_design, parse_yaml
from ugvhdl.spec.schema import Context, Record

DESIGN = load_design("designs/rc_truck.yaml")


def make_block(
    type_: str, params: Mapping[str, Any], in_formats: Mapping[str, Format], mission: MissionSpec | None = None
) -> Block:
    """A block of ``type_`` with checked parameters and inferred formats."""
    from ugvhdl.spec.design import BlockSpec

    cls = BLOCK_TYPES[type_]
    node = parse_yaml(yaml.safe_dump(dict(params)), "test.yaml")
    ctx = Context(formats=DESIGN.formats)
    checked = Record(cls.PARAMS).check(node, ctx, f"block {type_}")
    assert not ctx.errors, [str(e) for e in ctx.errors]
    spec = BlockSpec(type_, type_, {}, checked, Location("test.yaml", 1, 1))
    block = cls(spec, DESIGN, mission or DESIGN.missions["star"])
    block.infer(dict(in_formats))
    return block


def fixed_sequence(block: Block, vectors: Mapping[str, np.ndarray]) -> dict[str, list[int]]:
    """Run the bit-true model one sample at a time (state carried over), truck batch of one."""
    n = len(next(iter(vectors.values())))
    state = block.fixed_state(1)
    outs: dict[str, list[int]] = {p: [] for p in block.OUTPUTS}
    for p in block.state_formats:
        outs[f"state.{p}"] = []
    ev = Events()
    for k in range(n):
        ins = {p: np.array([int(v[k])], dtype=np.int64) for p, v in vectors.items()}
        o, state = block.fixed_step(ins, state, ev)
        for p in block.OUTPUTS:
            outs[p].append(int(np.asarray(o[p]).reshape(-1)[0]))
        for p in block.state_formats:
            outs[f"state.{p}"].append(int(np.asarray(state[p]).reshape(-1)[0]))
    return outs


def hardware_sequence(block: Block, vectors: Mapping[str, np.ndarray], spacing: int | None = None):
    """Drive the block's hardware with one sample every ``spacing`` cycles (default: one sample in flight at a
    time, as the controller does: latency + update delay + 1) and read each output after ``latency``."""
    hw = BlockHardware(block, dict(block.in_formats))
    sim = Simulator(hw)
    sim.add_clock(1e-8)
    n = len(next(iter(vectors.values())))
    if spacing is None:
        spacing = block.latency + block.update_delay + 1
    outs: dict[str, list[int]] = {p: [] for p in block.OUTPUTS}
    for p in block.state_formats:
        outs[f"state.{p}"] = []
    lat = block.latency

    async def bench(ctx):
        state_sigs = hw.state
        total = (n - 1) * spacing + lat + block.update_delay + 1
        for cyc in range(total + 1):
            k, r = divmod(cyc, spacing)
            if r == 0 and k < n:
                for p, v in vectors.items():
                    ctx.set(hw.ins[p].as_value(), int(v[k]))
                ctx.set(hw.valid, 1)
            else:
                ctx.set(hw.valid, 0)
            # outputs of sample j appear `lat` cycles after it was applied
            j, rj = divmod(cyc - lat, spacing)
            if cyc >= lat and rj == 0 and j < n:
                for p in block.OUTPUTS:
                    outs[p].append(ctx.get(hw.outs[p].as_value()))
            js, rs = divmod(cyc - block.update_delay, spacing)
            if cyc >= block.update_delay and rs == 0 and js < n:
                for p, s in state_sigs.items():
                    outs[f"state.{p}"].append(ctx.get(s.as_value() if hasattr(s, "as_value") else s))
            await ctx.tick()

    sim.add_testbench(bench)
    sim.run()
    return outs


def random_raw(rng: np.random.Generator, fmt: Format, n: int) -> np.ndarray:
    return rng.integers(fmt.min_raw, fmt.max_raw, size=n, endpoint=True, dtype=np.int64)


def datapath_sequence(dp: Datapath, sched: Schedule, vectors: Mapping[str, Sequence[int]], port: str = "out"):
    """Emit ``dp`` with ``sched`` and drive it one sample at a time, as the controller runs a block (``valid``
    for one cycle, the output read once the latency and the state updates have passed): the raw values of
    output ``port``, one per sample."""
    m = Module()
    ins = {p: Signal(Fixed(o.fmt), name=f"in_{p}") for p, o in dp.inputs.items()}
    valid = Signal()
    outs, _ = emit(m, dp, sched, ins, valid)
    sim = Simulator(m)
    sim.add_clock(1e-8)
    n = len(next(iter(vectors.values())))
    got: list[int] = []

    async def bench(ctx):
        for k in range(n):
            for p, v in vectors.items():
                ctx.set(ins[p].as_value(), int(v[k]))
            ctx.set(valid, 1)
            await ctx.tick()
            ctx.set(valid, 0)
            for _ in range(max(sched.latency, sched.update_delay) - 1):
                await ctx.tick()
            got.append(ctx.get(outs[port].as_value()))
            await ctx.tick()

    sim.add_testbench(bench)
    sim.run()
    return got
