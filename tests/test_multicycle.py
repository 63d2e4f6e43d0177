"""Multicycle paths between held registers: the timing estimate gives a path from a register loaded at the end of
sample cycle a to one loaded at the end of cycle b its b - a clock periods (b - a + S where b <= a)."""

from __future__ import annotations

import pytest

from ugvhdl.back import Cell, Netlist, analyze, delay_table, histogram_text
from ugvhdl.back.family import family

LUTS = 12  # a chain of LUT1s: about 12 * (net + LUT) ns, several clock periods at a short clock


def _cell(name: str, typ: str, conns: dict[str, list], outputs: tuple[str, ...]) -> Cell:
    dirs = {pin: ("output" if pin in outputs else "input") for pin in conns}
    return Cell(name, typ, {}, {}, dirs, conns)


def _ff(name: str, d: int, q: int, ce: int | str = "1") -> Cell:
    return _cell(name, "FDRE", {"C": [1], "CE": [ce], "D": [d], "Q": [q], "R": ["0"]}, ("Q",))


def _chain(src_cycle: int | None, end_cycle: int | None, fam: str = "xc2vp") -> Netlist:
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


def test_only_families_with_multicycle_signoff_use_it():
    assert family("xc2vp").multicycle and family("xc3sa").multicycle
    assert not family("ice40").multicycle and not family("ecp5").multicycle
