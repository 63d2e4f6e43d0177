"""Multicycle paths between held registers: the timing estimate gives a path from a register loaded at the end of
sample cycle a to one loaded at the end of cycle b its b - a clock periods (b - a + S where b <= a)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from amaranth.back import rtlil
from amaranth.hdl import Module, Signal
from blockkit import datapath_sequence, random_raw

from ugvhdl.back import Cell, Netlist, analyze, delay_table, histogram_text
from ugvhdl.back.constraints import multicycle_ucf, period_spec
from ugvhdl.back.family import family
from ugvhdl.back.targets import DEFAULT_TARGETS, corners
from ugvhdl.fixed import Fixed
from ugvhdl.ir import build_graph
from ugvhdl.ops import emit, schedule
from ugvhdl.ops.schedule import arrivals
from ugvhdl.spec import load_design

LUTS = 12  # a chain of LUT1s: about 12 * (net + LUT) ns, several clock periods at a short clock


def _cell(name: str, typ: str, conns: dict[str, list], outputs: tuple[str, ...]) -> Cell:
    dirs = {pin: ("output" if pin in outputs else "input") for pin in conns}
    return Cell(name, typ, {}, {}, dirs, conns)


def _ff(name: str, d: int, q: int, ce: int | str = "1") -> Cell:
    return _cell(name, "FDRE", {"C": [1], "CE": [ce], "D": [d], "Q": [q], "R": ["0"]}, ("Q",))


def _chain(src_cycle: int | str | None, end_cycle: int | str | None, fam: str = "xc2vp") -> Netlist:
    """Register ``a`` (cycle ``src_cycle``) -> LUTS LUT1s -> register ``b`` (cycle ``end_cycle``); ``a``'s D and
    the enable of both come from input ports (single-cycle paths)."""
    cells = [_ff("a", 2, 10, ce=3), _ff("b", 10 + LUTS, 100, ce=3)]
    cells += [_cell(f"l{i}", "LUT1", {"I0": [10 + i], "O": [11 + i]}, ("O",)) for i in range(LUTS)]
    ports = {
        "clk": {"direction": "input", "bits": [1]},
        "d": {"direction": "input", "bits": [2]},
        "en": {"direction": "input", "bits": [3]},
    }
    owners = {q: {"ugvhdl_cycle": str(c)} for q, c in ((10, src_cycle), (100, end_cycle)) if c is not None}
    return Netlist("top", fam, ports, {c.name: c for c in cells}, {}, "", "", {10: "a", 100: "b"}, owners)


def _delay() -> float:
    """The single-cycle delay of the chain a -> b."""
    rep = analyze(_chain(None, None), "xc2vp", "-7", 100.0)
    return next(p.delay_ns for p in rep.paths if (p.start, p.end) == ("a", "b"))


def test_a_k_cycle_path_meets_k_periods_and_fails_below():
    d = _delay()
    net = _chain(1, 4)  # k = 3
    ok = analyze(net, "xc2vp", "-7", d / 3 + 0.01, n_paths=20, sample_interval=10)
    path = next(p for p in ok.paths if (p.start, p.end) == ("a", "b"))
    assert (path.cycles, path.start_cycle, path.end_cycle) == (3, 1, 4)
    assert path.delay_ns == pytest.approx(d)
    assert path.slack_ns == pytest.approx(3 * (d / 3 + 0.01) - d)
    assert ok.worst_slack_ns >= 0 and ok.failing_endpoints == 0
    bad = analyze(net, "xc2vp", "-7", d / 3 - 0.01, n_paths=20, sample_interval=10)
    assert bad.worst_slack_ns < 0 and bad.failing_endpoints == 1
    assert bad.fmax_mhz == pytest.approx(1000 * 3 / d)  # the chain limits the clock at d / 3 per period
    assert bad.worst_cycles == 3 and bad.worst_delay_ns == pytest.approx(d)
    assert "over 3 cycles" in histogram_text(bad)
    assert bad.to_json()["paths"][0]["cycles"] == 3


def test_a_wrap_around_path_gets_the_sample_interval():
    d = _delay()
    rep = analyze(_chain(5, 2), "xc2vp", "-7", 10.0, n_paths=20, sample_interval=10)
    path = next(p for p in rep.paths if (p.start, p.end) == ("a", "b"))
    assert path.cycles == 2 - 5 + 10
    assert path.slack_ns == pytest.approx(7 * 10.0 - d)
    same = analyze(_chain(4, 4), "xc2vp", "-7", 10.0, n_paths=20, sample_interval=10)
    assert next(p for p in same.paths if (p.start, p.end) == ("a", "b")).cycles == 10


@pytest.mark.parametrize(("src", "end", "interval"), [(1, None, 10), (None, 4, 10), (1, 4, None)])
def test_single_cycle_without_both_cycles_or_an_interval(src, end, interval):
    d = _delay()
    rep = analyze(_chain(src, end), "xc2vp", "-7", 100.0, n_paths=20, sample_interval=interval)
    path = next(p for p in rep.paths if (p.start, p.end) == ("a", "b"))
    assert path.cycles == 1 and path.slack_ns == pytest.approx(100.0 - d)
    assert rep.fmax_mhz == pytest.approx(1000 / d)


def test_enable_pins_and_other_classes_stay_single_cycle():
    # b's data also comes from a register without a cycle (c, one LUT away): that class keeps one period, and
    # the enable (from a port) is single-cycle; the long chain from a still gets its three.
    net = _chain(1, 4)
    cells = dict(net.cells)
    cells["c"] = _ff("c", 2, 200, ce=3)
    cells["l_or"] = _cell("l_or", "LUT2", {"I0": [10 + LUTS], "I1": [200], "O": [300]}, ("O",))
    cells["b"] = _ff("b", 300, 100, ce=3)
    multi = Netlist("top", "xc2vp", net.ports, cells, {}, "", "", {10: "a", 100: "b", 200: "c"}, net.register_owners)
    t = delay_table("xc2vp", "-7")
    rep = analyze(multi, "xc2vp", "-7", 3.0, n_paths=50, sample_interval=10)
    by_pair = {(p.start, p.end): p for p in rep.paths}
    assert by_pair[("c", "b")].cycles == 1
    assert by_pair[("a", "b")].cycles == 3
    assert by_pair[("c", "b")].delay_ns < by_pair[("a", "b")].delay_ns
    assert by_pair[("c", "b")].delay_ns > t.ns("Tcko")
    assert all(p.cycles == 1 for p in rep.paths if p.end_pin == "CE")  # from the port: a strobe


def test_data_folded_into_an_enable_is_multicycle_the_strobe_is_not():
    # b's enable is LUT2(a's chain, en): the data class gets a's three periods, the port's one.
    net = _chain(1, 4)
    cells = dict(net.cells)
    cells["l_ce"] = _cell("l_ce", "LUT2", {"I0": [10 + LUTS], "I1": [3], "O": [400]}, ("O",))
    cells["b"] = _ff("b", 2, 100, ce=400)
    multi = Netlist("top", "xc2vp", net.ports, cells, {}, "", "", {10: "a", 100: "b"}, net.register_owners)
    rep = analyze(multi, "xc2vp", "-7", 3.0, n_paths=50, sample_interval=10)
    ends = {(p.start, p.end, p.end_pin): p.cycles for p in rep.paths}
    assert ends[("a", "b", "CE")] == 3 and ends[("en", "b", "CE")] == 1


@pytest.mark.parametrize(("loads", "k"), [("1,6", 3), ("1,3", 1), ("5,8", 6)])
def test_a_register_loaded_in_several_cycles_counts_from_its_last_load_before_the_end(loads: str, k: int):
    """A register of values bound by lifetime (``ops.share.bind``): the end (cycle 4) takes the value of its
    last load before cycle 4, or of its last load in the previous sample (S = 10)."""
    rep = analyze(_chain(loads, 4), "xc2vp", "-7", 100.0, n_paths=20, sample_interval=10)
    path = next(p for p in rep.paths if (p.start, p.end) == ("a", "b"))
    start = tuple(int(c) for c in loads.split(","))
    assert (path.cycles, path.start_cycle, path.end_cycle) == (k, start, 4)
    if k > 1:
        assert rep.multicycle_pairs == [(start, 4, k)]
        net = _chain(loads, 4)
        net.register_names.update({10: "core.mult0_dx2[0]", 100: "core.pi.out"})
        text = multicycle_ucf(net, analyze(net, "xc2vp", "-7", 10.0, n_paths=5, sample_interval=10), "TSclk")
        group = loads.replace(",", "x")
        insts = [f'INST "core/mult0_dx2_0" TNM = "UGV_C{group}";', 'INST "core/pi/out" TNM = "UGV_C4";']
        assert text.splitlines()[2:] == [
            *(insts if start[0] < 4 else insts[::-1]),  # the groups by their first cycle
            f'TIMESPEC "TS_UGV_{group}_4" = FROM "UGV_C{group}" TO "UGV_C4" TSclk * {k};',
        ]


def test_only_families_with_multicycle_signoff_use_it():
    assert family("xc2vp").multicycle and family("xc3sa").multicycle
    assert not family("ice40").multicycle and not family("ecp5").multicycle


def test_the_ucf_groups_held_registers_by_cycle_and_scales_the_clock_spec():
    net = _chain(1, 4)
    net.register_names.update({10: "core.pi.acc[3]", 100: "core.pi.out"})
    rep = analyze(net, "xc2vp", "-7", 10.0, n_paths=5, sample_interval=10)
    assert rep.multicycle_pairs == [(1, 4, 3)]
    ucf = 'NET "clk_0__io" TNM_NET="PRDclk_0__io";\nTIMESPEC "TSclk_0__io"=PERIOD "PRDclk_0__io" 10.0 ns HIGH 50%;\n'
    text = multicycle_ucf(net, rep, period_spec(ucf))
    assert text.splitlines()[2:] == [
        'INST "core/pi/acc_3" TNM = "UGV_C1";',
        'INST "core/pi/out" TNM = "UGV_C4";',
        'TIMESPEC "TS_UGV_1_4" = FROM "UGV_C1" TO "UGV_C4" TSclk_0__io * 3;',
    ]
    assert multicycle_ucf(net, analyze(net, "xc2vp", "-7", 10.0), "TSclk") == ""  # single-cycle: nothing


# ---------------------------------------------------------------------------------------------------------
# The schedule's multicycle mode
# ---------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def graph():
    return build_graph(load_design("designs/rc_truck.yaml"), "star")


def _corners(multicycle: bool) -> list:
    period = 10.0
    return [family(f).op_delays(s).corner(period, multicycle) for f, s in corners(DEFAULT_TARGETS)]


def _comb_reads(dp, s):
    """(reader cycle, argument) of every read that is not from a held register, with the outputs' and the
    state updates' reads."""
    reads = []
    for o in dp.live():
        if o.kind in ("input", "const", "state"):
            continue
        c = s.read_cycle(o)
        for a in o.args[:1] if o.kind == "ideal" else o.args:
            if a.kind != "const" and (not s.registered(a) or c <= s.cycle[a.index]):
                reads.append((c, a))
    for o in dp.outputs.values():
        if o.kind != "const" and (not s.registered(o) or s.latency - 1 <= s.cycle[o.index]):
            reads.append((s.latency - 1, o))
    for st in dp.states.values():
        if st.next is not None and (not s.registered(st.next) or s.update[st.name] <= s.cycle[st.next.index]):
            reads.append((s.update[st.name], st.next))
    return reads


def test_the_default_schedule_is_multicycle_and_reads_no_value_after_its_state_changed(graph):
    """Every combinational read of a value happens no later than the update of each state whose old value it
    depends on (through reads that are not from held registers): the held values hold what they must."""
    for b in graph.blocks.values():
        dp, s = b.datapath, b.schedule
        assert s.multicycle
        deps: dict[int, set[str]] = {}
        for o in dp.live():
            if o.kind == "state":
                deps[o.index] = {o.attrs["state"]}
            elif o.kind in ("input", "const", "loop"):
                deps[o.index] = set()
            else:
                c = s.cycle[o.index]
                deps[o.index] = set().union(
                    *(
                        deps[a.index]
                        for a in o.args
                        if a.kind != "const" and (not s.registered(a) or c <= s.cycle[a.index])
                    )
                )
        for c, a in _comb_reads(dp, s):
            for name in deps[a.index]:
                assert c <= s.update[name], (b.name, a.name, c, name)


def test_every_multicycle_path_fits_its_cycles_by_the_model(graph):
    """The absolute arrival of every op is within its cycle's end at every corner: t <= c * P + budget."""
    found = _corners(True)
    for b in graph.blocks.values():
        dp, s = b.datapath, b.schedule
        for corner in found:
            arr = arrivals(dp, s.cycle, corner, s)
            for o in dp.live():
                assert arr[o.index] <= corner.budget_ns + 1e-9, (b.name, o.name, corner.name)


def _ffs(dp, sched) -> int:
    """Flip-flop bits of the emitted block (Amaranth's RTLIL: one ``$dff`` cell per register)."""
    m = Module()
    ins = {p: Signal(Fixed(o.fmt), name=f"in_{p}") for p, o in dp.inputs.items()}
    valid = Signal(name="valid")
    outs, states = emit(m, dp, sched, ins, valid)
    ports = [valid, *(v.as_value() for v in ins.values()), *(v.as_value() for v in outs.values())]
    text = rtlil.convert(m, name="blk", ports=[*ports, *states.values()], emit_src=False)
    cells = re.findall(r"cell \$(\w+) \S+\n((?:\s+parameter .*\n)+)", text)
    return sum(int(re.search(r"WIDTH (\d+)", params).group(1)) for kind, params in cells if "dff" in kind)


def test_multicycle_mode_drops_pipeline_registers(graph):
    dp = graph.blocks["speed_ctl"].datapath
    piped, multi = schedule(dp, _corners(False)), schedule(dp, _corners(True))
    assert not piped.multicycle and multi.multicycle and multi.held < set(piped.cycle)
    # speed_ctl: the old value of ``prev`` and the partial products of the integrator's product lose their
    # registers (the states load as late as their old values are used)
    assert _ffs(dp, multi) <= _ffs(dp, piped) - 64


@pytest.mark.parametrize("block", ["speed_ctl", "planner"])
def test_multicycle_mode_keeps_the_results(graph, block):
    dp = graph.blocks[block].datapath
    piped, multi = schedule(dp, _corners(False)), schedule(dp, _corners(True))
    rng = np.random.default_rng(7)
    vectors = {p: random_raw(rng, o.fmt, 6) for p, o in dp.inputs.items()}
    for port in dp.outputs:
        if dp.outputs[port].kind != "const":
            assert datapath_sequence(dp, multi, vectors, port) == datapath_sequence(dp, piped, vectors, port)
