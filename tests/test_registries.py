"""What the rest of ugvhdl learns from a block class or the backend registry, instead of tables of its own.

A block type is one file: the word-length search, the error budget, the cost model's cache and the plots read
its class attributes and its datapath. A backend is one entry in ``ugvhdl._backends``: the command line offers
exactly those names.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import pytest

from ugvhdl._backends import BACKEND_NAMES, BACKENDS
from ugvhdl.blocks import BLOCK_TYPES
from ugvhdl.blocks.atan2 import Atan2
from ugvhdl.cli import cli
from ugvhdl.fixed import Rounding
from ugvhdl.ir import build_graph
from ugvhdl.sim import get_backend
from ugvhdl.sim.plots import speed_setpoint
from ugvhdl.spec import parse_design_text
from ugvhdl.wordlength import SearchSpace
from ugvhdl.wordlength.budget import _rounding_of
from ugvhdl.wordlength.cost import _signature

RC_TRUCK = Path("designs/rc_truck.yaml")


@pytest.fixture
def narrow_atan2() -> Iterator[str]:
    """A block type defined here, in one class: an atan2 whose only searched word length is its iteration
    count, and whose output the error budget rounds to nearest. Unregistered afterwards."""

    class NarrowAtan2(Atan2):
        TYPE = "narrow_atan2"
        WORDLENGTH_PARAMS = ("iterations",)
        BUDGET_ROUNDING = Rounding.ROUND

    try:
        yield NarrowAtan2.TYPE
    finally:
        del BLOCK_TYPES[NarrowAtan2.TYPE]


def _with_bearing_type(type_: str) -> str:
    text = RC_TRUCK.read_text()
    new = re.sub(r"(- name: bearing[^\n]*\n\s*type: )atan2", rf"\g<1>{type_}", text)
    assert new != text
    return new


def test_knobs_and_budget_rounding_come_from_the_block_class(narrow_atan2):
    base = SearchSpace(RC_TRUCK.read_text(), str(RC_TRUCK))
    assert [k.name for k in base.param_knobs()] == ["bearing.iterations", "bearing.width"]
    text = _with_bearing_type(narrow_atan2)
    sp = SearchSpace(text, "narrow.yaml")
    assert [(k.name, k.levels) for k in sp.param_knobs()] == [("bearing.iterations", tuple(range(1, 17)))]
    g = build_graph(parse_design_text(text, "narrow.yaml"))
    assert _rounding_of(g, "bearing.out") is Rounding.ROUND
    g0 = build_graph(parse_design_text(RC_TRUCK.read_text(), str(RC_TRUCK)))
    assert _rounding_of(g0, "bearing.out") is Rounding.TRUNCATE  # atan2 has no rounding parameter


def test_implicit_formats_come_from_the_block_class(monkeypatch):
    labels = [u.label for u in SearchSpace(RC_TRUCK.read_text(), str(RC_TRUCK)).uses if u.implicit]
    assert labels == ["speed_ctl.acc_format"]
    monkeypatch.setattr(BLOCK_TYPES["pi_controller"], "IMPLICIT_FORMATS", {})
    assert not [u for u in SearchSpace(RC_TRUCK.read_text(), str(RC_TRUCK)).uses if u.implicit]


def test_cost_cache_key_holds_the_rom_contents_of_any_block():
    design = parse_design_text(RC_TRUCK.read_text(), str(RC_TRUCK))
    a, b = (build_graph(design, m) for m in list(design.missions)[:2])
    planner = a.planner
    assert planner is not None
    assert _signature(a, planner, True) != _signature(b, planner, True)  # other waypoints, other ROM
    others = [n for n in a.blocks if n != planner]
    assert all(_signature(a, n, False) == _signature(b, n, False) for n in others)


def test_the_speed_set_point_is_any_constant_output_compared_with_the_velocity():
    g = build_graph(parse_design_text(RC_TRUCK.read_text(), str(RC_TRUCK)))
    assert speed_setpoint(SimpleNamespace(graph=g)) == 5.0  # type: ignore[arg-type]


def test_the_cli_offers_exactly_the_registered_backends():
    option = next(p for p in cli.commands["simulate"].params if p.name == "backend")
    assert tuple(option.type.choices) == BACKEND_NAMES == tuple(BACKENDS)
    for name in BACKEND_NAMES:
        assert get_backend(name).name == name
        assert BACKENDS[name].help in option.help
    with pytest.raises(ValueError, match="There is no backend 'spice'; choose float, fixed, amaranth or verilator"):
        get_backend("spice")
