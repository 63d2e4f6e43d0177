"""Feedback loops between blocks (issue 13): a loop through an output read straight from a state register (a
delay, a forward integrator) is ordered with that output read first; a loop through none is a combinational
loop, an error.

The thesis controller with its velocity low-pass filtered by ``y[n] = 0.7·y[n−1] + 0.3·v[n]`` built from gain,
add and delay blocks runs bit-exactly on fixed, amaranth and verilator, and gives the same bits as that filter
written as one ``discrete_tf`` in direct form I.
"""

from __future__ import annotations

import functools

import pytest
from test_spec import BASE, FILE, edit, errors

from ugvhdl.ir import build_graph
from ugvhdl.sim import run_mission
from ugvhdl.spec import parse_design_text

SPEED_ERROR = "    inputs: {a: speed_setpoint, b: velocity}\n"
ANCHOR = "  - name: speed_setpoint"

#: The low-pass of the velocity from blocks: the loop z -> fb -> lp -> z.
IIR_BLOCKS = """  - name: ff
    type: gain
    inputs: {in: velocity}
    gain: 0.3
  - name: fb
    type: gain
    inputs: {in: z}
    gain: 0.7
  - name: lp
    type: add
    inputs: {a: ff, b: fb}
    format: control
    overflow: saturate
  - name: z
    type: delay
    inputs: {in: lp}
"""

#: The same filter as one block.
IIR_TF = """  - name: lp
    type: discrete_tf
    inputs: {in: velocity}
    format: control
    num: [0.3]
    den: [1, -0.7]
    form: df1
"""

#: A low-pass by a forward integrator: i[n+1] = i[n] + 0.3·(v[n] − i[n]), the loop i -> d -> i.
IIR_INTEGRATOR = """  - name: d
    type: sub
    inputs: {a: velocity, b: lp}
  - name: lp
    type: integrator
    inputs: {in: d}
    format: control
    gain: 0.3
    integration: forward
"""


def _design(blocks: str, *changes: tuple[str, str]) -> tuple[str, list[str]]:
    return edit(
        (SPEED_ERROR, "    inputs: {a: speed_setpoint, b: lp}\n"), (ANCHOR, blocks + ANCHOR), *changes, base=BASE
    )


@functools.cache
def _graph(blocks: str):
    return build_graph(parse_design_text(_design(blocks)[0], FILE), "star")


def _raw_rows(run) -> list[dict[str, int]]:
    return [{k: v for k, v in r.items() if k.startswith(("in_", "out_", "state_"))} for r in run.rows]


def test_a_loop_through_a_delay_is_ordered_with_the_delay_read_first():
    g = _graph(IIR_BLOCKS)
    assert g.registered >= {"z.out"}
    order = list(g.blocks)
    assert order.index("fb") < order.index("lp") < order.index("z") < order.index("speed_error")
    assert g.ready("z.out") == 0 and g.start["fb"] == 0  # the delay's output comes from state
    assert g.start["z"] == g.ready("lp.out") > 0
    assert str(g.formats["z.out"]) == "s32.16"  # the add's output format, once around the loop


def test_the_loop_of_blocks_equals_the_transfer_function_in_direct_form_one():
    """The same bits, sample for sample: one rounding of ``0.3·v + 0.7·y`` into s32.16 per sample in both."""
    limit = 150 * 0.1
    blocks = run_mission(_graph(IIR_BLOCKS), "fixed", time_limit=limit)
    tf = run_mission(_graph(IIR_TF), "fixed", time_limit=limit)
    y_blocks = [r["state_z.d1"] for r in blocks.rows]
    y_tf = [r["state_lp.y1"] for r in tf.rows]
    assert y_blocks == y_tf
    assert [r["out_motor_voltage"] for r in blocks.rows] == [r["out_motor_voltage"] for r in tf.rows]
    assert len(set(y_blocks)) > 100  # the filter moves
    # the same filter in direct form II transposed rounds twice per sample: close, not equal
    df2t = run_mission(
        build_graph(parse_design_text(_design(IIR_TF.replace("form: df1", "form: df2t"))[0], FILE), "star"),
        "fixed",
        time_limit=limit,
    )
    y_df2t = [r["out_motor_voltage"] for r in df2t.rows]
    assert y_df2t != [r["out_motor_voltage"] for r in tf.rows]


@pytest.mark.parametrize("blocks", [IIR_BLOCKS, IIR_INTEGRATOR], ids=["delay", "integrator"])
def test_a_feedback_loop_on_amaranth_equals_fixed(blocks):
    g = _graph(blocks)
    limit = 25 * g.design.sample_period
    hw, ref = run_mission(g, "amaranth", time_limit=limit), run_mission(g, "fixed", time_limit=limit)
    assert hw.samples == ref.samples == 25
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.summary()["bit_true_check"] == {"samples": 25, "agree": True, "first_divergence": None}


@pytest.mark.slow(minutes=3)  # measured: 1.5 to 3 min each with the Verilator build
@pytest.mark.parametrize("blocks", [IIR_BLOCKS, IIR_INTEGRATOR], ids=["delay", "integrator"])
def test_a_feedback_loop_on_verilator_equals_fixed_and_flies_the_mission(blocks):
    g = _graph(blocks)
    hw, ref = run_mission(g, "verilator"), run_mission(g, "fixed")
    assert hw.summary()["completed"] and ref.summary()["completed"]
    assert hw.samples == ref.samples
    assert _raw_rows(hw) == _raw_rows(ref)
    assert hw.summary()["bit_true_check"]["agree"]


def test_an_algebraic_loop_through_a_backward_integrator_is_a_combinational_loop():
    text, locs = _design(
        IIR_INTEGRATOR.replace("integration: forward", "integration: backward"),
        ("{a: velocity, b: lp}", "{a: velocity, b: §lp}"),
    )
    assert errors(text, graph=True) == [
        f"{locs[0]}: error: combinational loop through the blocks lp -> d -> lp; connections may form a loop only "
        "through an output that holds state from the previous sample (a delay, an integrator with integration: "
        "forward), and this one passes through none."
    ]


def test_a_loop_whose_format_grows_with_every_pass_is_an_error():
    text, locs = _design(
        IIR_BLOCKS.replace("    format: control\n    overflow: saturate\n", "").replace(
            "  - name: z\n", "  - §name: z\n"
        )
    )
    assert errors(text, graph=True) == [
        f"{locs[0]}: error: the format of 'z.out', which feeds back into 'fb.in', does not settle: every pass around "
        "its loop changes it (assumed s32.16, it comes back as s51.33, then s70.50, ...); give the loop a format: "
        "resize a connection on it, or give a block on it an output format."
    ]


def test_a_delay_that_feeds_itself_has_no_format_of_its_own():
    text, locs = edit((ANCHOR, "  - §name: ring\n    type: delay\n    inputs: {in: ring}\n" + ANCHOR), base=BASE)
    assert errors(text, graph=True) == [
        f"{locs[0]}: error: the format of 'ring.out' is not set by its loop: it comes back in whatever format it is "
        "assumed in; give the loop a format: resize a connection on it, or give a block on it an output format."
    ]


def test_a_delay_that_feeds_itself_through_a_resize_holds_its_init():
    ring = "  - name: ring\n    type: delay\n    inputs: {in: {from: ring, format: s8.4}}\n    init: 1.5\n"
    g = build_graph(parse_design_text(edit((ANCHOR, ring + ANCHOR), base=BASE)[0], FILE), "star")
    assert str(g.formats["ring.out"]) == "s8.4" and g.ready("ring.out") == 0
    run = run_mission(g, "fixed", time_limit=1.0)
    assert {r["state_ring.d1"] for r in run.rows} == {24}  # 1.5 in s8.4, forever


def test_a_delay_on_a_loop_whose_init_does_not_fit_reports_its_init():
    """The init 100000 fits neither the loop's format nor the probe's s32.16: that is the mistake, not a
    combinational loop (the delay rejected the probe that finds the registered outputs)."""
    text, locs = _design(IIR_BLOCKS.replace("    inputs: {in: lp}\n", "    inputs: {in: lp}\n    init: §100000\n"))
    assert errors(text, graph=True) == [
        f"{locs[0]}: error: block 'z' (delay): its init: Constant 100000.0 does not fit format s32.16: "
        "it quantises to raw 6553600000, outside -2147483648..2147483647 (reals -32768.0 .. "
        "32767.99998474121)."
    ]


def test_a_combinational_loop_through_a_block_that_rejects_the_probe_is_still_one():
    """The saturation's limit 50000 does not fit the probe's s32.16 but fits the loop's s40.4: no state on the
    loop, so it is a combinational loop."""
    loop = (
        "  - name: sat\n    type: saturate\n    inputs: {in: lp}\n    limit: 50000\n"
        "  - name: lp\n    type: gain\n    inputs: {in: §sat}\n    gain: 0.5\n    format: s40.4\n"
    )
    text, locs = _design(loop)
    assert errors(text, graph=True) == [
        f"{locs[0]}: error: combinational loop through the blocks sat -> lp -> sat; connections may form a loop "
        "only through an output that holds state from the previous sample (a delay, an integrator with "
        "integration: forward), and this one passes through none."
    ]
