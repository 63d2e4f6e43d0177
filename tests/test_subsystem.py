"""Subsystems: expansion into blocks named by their instance path, located mistakes, and bit-true equality with
the flat design they stand for."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli
from ugvhdl.errors import DesignErrors
from ugvhdl.ir import build_graph
from ugvhdl.spec import load_design

ROOT = Path(__file__).resolve().parents[1]
RC_TRUCK = (ROOT / "designs" / "rc_truck.yaml").read_text(encoding="utf-8")
HEAD = RC_TRUCK[: RC_TRUCK.index("\noutputs:") + 1]  # the timing, the plant, the missions, formats and inputs
QUOTE = '"'  # where a quoted value starts

#: rc_truck's speed loop as a subsystem of its own file.
PI_LIB = """\
ugvhdl: 1
subsystem: pi_speed
params:
  setpoint:
  kp: 0.15
  ki: 0.002
inputs: [v]
outputs:
  out: ctl
blocks:
  - name: setpoint
    type: constant
    format: control
    value: $setpoint
  - name: error
    type: sub
    inputs: {a: setpoint, b: v}
    format: control
    overflow: saturate
  - name: ctl
    type: pi_controller
    inputs: {in: error}
    format: control
    kp: $kp
    ki: $ki
    integration: trapezoidal
"""

#: rc_truck with its heading loop as a subsystem of the design that holds another one (wrap and P controller),
#: and its speed loop as an instance of lib/pi.yaml.
DESIGN = (
    HEAD
    + """\
outputs:
  steering: {from: nav, format: angle}
  motor_voltage: {from: speed.out, format: control}

subsystems:
  heading_loop:
    params:
      kp: 1.0
    inputs: [xs, ys, px, py, h]
    outputs: {steering: ctl.out}
    blocks:
      - name: dx
        type: sub
        inputs: {a: xs, b: px}
      - name: dy
        type: sub
        inputs: {a: ys, b: py}
      - name: bearing
        type: atan2
        inputs: {y: dy, x: dx}
        format: angle
        iterations: 16
        width: 24
      - name: heading_error
        type: sub
        inputs: {a: bearing, b: h}
      - name: ctl
        use: wrap_p
        inputs: {e: heading_error}
        params: {kp: $kp, limit: 30 deg}
  wrap_p:
    params: {kp: , limit: }
    inputs: [e]
    outputs: {out: p}
    blocks:
      - name: wrap
        type: wrap_angle
        inputs: {in: e}
        format: angle
      - name: p
        type: p_controller
        inputs: {in: wrap}
        format: angle
        kp: $kp
        limit: $limit

blocks:
  - name: planner
    type: mission_planner
    inputs: {x: x, y: y}
    format: position
    threshold: 1.0
  - name: nav
    use: heading_loop
    inputs: {xs: planner.x_sp, ys: planner.y_sp, px: x, py: y, h: heading}
  - name: speed
    use: lib/pi.yaml
    inputs: {v: velocity}
    params: {setpoint: 5.0}
"""
)


def write(tmp_path: Path, design: str = DESIGN, lib: str = PI_LIB, **files: str) -> Path:
    (tmp_path / "lib").mkdir(exist_ok=True)
    (tmp_path / "lib" / "pi.yaml").write_text(lib, encoding="utf-8")
    for name, text in files.items():
        (tmp_path / "lib" / f"{name}.yaml").write_text(text, encoding="utf-8")
    path = tmp_path / "design.yaml"
    path.write_text(design, encoding="utf-8")
    return path


def at(path: Path, text: str, needle: str, col: str | None = None) -> str:
    """``path:line:col`` of ``col`` (default ``needle``) on the first line of ``text`` that holds ``needle``."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if needle in line)
    return f"{path}:{i + 1}:{lines[i].index(col or needle) + 1}"


def errors_of(path: Path) -> list[str]:
    with pytest.raises(DesignErrors) as info:
        load_design(path)
    return [str(e) for e in info.value.errors]


def test_blocks_are_named_by_their_instance_path(tmp_path):
    d = load_design(write(tmp_path))
    assert [b.name for b in d.blocks] == [
        "planner",
        "nav.dx",
        "nav.dy",
        "nav.bearing",
        "nav.heading_error",
        "nav.ctl.wrap",
        "nav.ctl.p",
        "speed.setpoint",
        "speed.error",
        "speed.ctl",
    ]
    conns = {f"{b.name}.{p}": c.source for b in d.blocks for p, c in b.inputs.items()}
    assert conns["nav.dx.a"] == "planner.x_sp" and conns["nav.dx.b"] == "x"
    assert conns["nav.ctl.wrap.in"] == "nav.heading_error.out"  # a subsystem input bound two levels up
    assert conns["nav.ctl.p.in"] == "nav.ctl.wrap.out"
    assert d.outputs["steering"].source.source == "nav.ctl.p.out"  # an output through two subsystems
    assert d.outputs["motor_voltage"].source.source == "speed.ctl.out"
    # parameters: the default of heading_loop's kp passed down as wrap_p's, a required one given, a default
    p, setpoint = d.block("nav.ctl.p"), d.block("speed.setpoint")
    assert (p.params["kp"], p.params["limit"], setpoint.params["value"]) == (
        1.0,
        pytest.approx(0.5235987755982988),
        5.0,
    )
    assert d.block("speed.ctl").params["ki"] == 0.002
    # each block is located where it is written, in its own file
    lib = str(tmp_path / "lib" / "pi.yaml")
    assert (d.block("speed.ctl").loc.file, d.block("speed.ctl").loc.line) == (
        lib,
        PI_LIB.splitlines().index("  - name: ctl") + 1,
    )
    assert d.block("nav.ctl.p").loc.file == str(tmp_path / "design.yaml")
    # a parameter's value is located where the instance gives it
    assert d.block("speed.setpoint").param_locs["value"].line == DESIGN.count("\n")


def test_a_design_without_subsystems_is_unchanged():
    plain = load_design(ROOT / "designs" / "rc_truck.yaml")
    assert [b.name for b in plain.blocks][:3] == ["planner", "dx", "dy"]


# --- mistakes: (design edit, lib edit, expected messages as functions of the paths) -------------------------


def _case(design=(), lib=(), files=None):
    d, p = DESIGN, PI_LIB
    for a, b in design:
        assert a in d, a
        d = d.replace(a, b, 1)
    for a, b in lib:
        assert a in p, a
        p = p.replace(a, b, 1)
    return d, p, files or {}


CASES = {
    "missing file": (
        _case(design=[("use: lib/pi.yaml", "use: lib/nope.yaml")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'lib/nope.yaml')}: error: 'use' names a file that cannot be read: the subsystem file "
            f"'{D.parent / 'lib' / 'nope.yaml'}' does not exist."
        ],
    ),
    "a NUL character in a file name": (
        _case(design=[("use: lib/pi.yaml", 'use: "lib/p\\0i.yaml"')]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'lib/p', QUOTE)}: error: 'use' names the file 'lib/p\\x00i.yaml', whose name has a NUL "
            "character ('\\0'); a file name cannot contain one."
        ],
    ),
    "an empty subsystem file": (
        _case(files={"empty": "# nothing yet\n"}, design=[("use: lib/pi.yaml", "use: lib/empty.yaml")]),
        lambda D, d, L, lt: [f"{L.parent / 'empty.yaml'}:1:1: error: the subsystem file is empty."],
    ),
    "use cycle through files": (
        _case(
            lib=[("  - name: ctl\n", "  - name: again\n    use: loop.yaml\n    inputs: {v: v}\n  - name: ctl\n")],
            files={
                "loop": "subsystem: loop\ninputs: [v]\noutputs: {out: back}\nblocks:\n  - name: back\n"
                "    use: pi.yaml\n    inputs: {v: v}\n"
            },
        ),
        lambda D, d, L, lt: [
            f"{L.parent / 'loop.yaml'}:6:10: error: subsystem 'pi_speed' contains itself (pi_speed -> loop -> "
            "pi_speed); a subsystem cannot be used inside itself."
        ],
    ),
    "use cycle in the design": (
        _case(design=[("        use: wrap_p\n", "        use: heading_loop\n")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'use: heading_loop', 'heading_loop')}: error: subsystem 'heading_loop' contains itself "
            "(heading_loop -> heading_loop); a subsystem cannot be used inside itself."
        ],
    ),
    "unknown parameter at the instance": (
        _case(design=[("params: {setpoint: 5.0}", "params: {setpoint: 5.0, kq: 0.1}")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'kq: 0.1', 'kq')}: error: subsystem 'pi_speed' has no parameter 'kq'; its parameters are "
            "'setpoint', 'kp' and 'ki'."
        ],
    ),
    "undeclared parameter in the subsystem's file": (
        _case(lib=[("ki: $ki", "ki: $k_i")]),
        lambda D, d, L, lt: [
            f"{at(L, lt, '$k_i')}: error: '$k_i' is not a parameter of subsystem 'pi_speed'; did you mean 'ki'?"
        ],
    ),
    "required parameter not given": (
        _case(design=[("    params: {setpoint: 5.0}\n", "")]),
        lambda D, d, L, lt: [
            f"{at(D, d, '- name: speed', 'name')}: error: instance 'speed' of subsystem 'pi_speed' does not give the "
            "parameter 'setpoint', which has no default; set it under 'params'."
        ],
    ),
    "unconnected subsystem input": (
        _case(
            design=[
                (
                    "inputs: {xs: planner.x_sp, ys: planner.y_sp, px: x, py: y, h: heading}",
                    "inputs: {xs: planner.x_sp, ys: planner.y_sp, px: x, py: y}",
                )
            ]
        ),
        lambda D, d, L, lt: [
            f"{at(D, d, 'xs: planner.x_sp', 'inputs')}: error: input 'h' of instance 'nav' of subsystem "
            "'heading_loop' is not connected."
        ],
    ),
    "unknown subsystem input": (
        _case(design=[("inputs: {v: velocity}", "inputs: {v: velocity, w: x}")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'w: x', 'w')}: error: subsystem 'pi_speed' has no input 'w'; its input is 'v'."
        ],
    ),
    "a resized binding without 'from'": (
        _case(design=[("inputs: {v: velocity}", "inputs: {v: {format: control}}")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'v: {format', '{format')}: error: the connection of input 'v' of subsystem 'pi_speed' is "
            "missing the required key 'from'."
        ],
    ),
    "a resize without 'from' inside the subsystem's file": (
        _case(lib=[("b: v}", "b: {format: control}}")]),
        lambda D, d, L, lt: [
            f"{at(L, lt, 'b: {format')}: error: the connection of input 'b' of block 'speed.error' is missing the "
            "required key 'from'."
        ],
    ),
    "a signal resized twice": (
        _case(
            design=[("inputs: {v: velocity}", "inputs: {v: {from: velocity, format: s16.8}}")],
            lib=[("b: v}", "b: {from: v, format: control}}")],
        ),
        lambda D, d, L, lt: [
            f"{at(L, lt, 'b: {from: v', '{from')}: error: input 'b' of block 'speed.error' resizes a signal that is "
            f"resized already where it is bound (line {d.splitlines().index('    use: lib/pi.yaml') + 2} of '{D}'); "
            "resize it in one place."
        ],
    ),
    "a signal given a transition twice": (
        # said "resizes a signal that is resized already", though neither mapping resizes anything
        _case(
            design=[
                ("    use: lib/pi.yaml\n", "    use: lib/pi.yaml\n    rate: 1/2\n"),
                ("inputs: {v: velocity}", "inputs: {v: {from: velocity, transition: sample}}"),
            ],
            lib=[
                ("name: error\n    type: sub\n", "name: error\n    type: sub\n    rate: 1/3\n"),
                ("b: v}", "b: {from: v, transition: sample}}"),
            ],
        ),
        lambda D, d, L, lt: [
            f"{at(L, lt, 'b: {from: v', '{from')}: error: input 'b' of block 'speed.error' gives a transition to a "
            f"signal that is given a transition already where it is bound (line "
            f"{d.splitlines().index('    use: lib/pi.yaml') + 3} of '{D}'); write one mapping."
        ],
    ),
    "instance name clashes with another": (
        _case(
            design=[
                (
                    "  - name: speed\n",
                    "  - name: speed\n    use: lib/pi.yaml\n    inputs: {v: x}\n    "
                    "params: {setpoint: 1.0}\n  - name: speed\n",
                )
            ]
        ),
        lambda D, d, L, lt: [
            f"{D}:{d.splitlines().index('  - name: speed') + 5}:11: error: duplicate block name 'speed'; the first "
            f"block of that name is at line {d.splitlines().index('  - name: speed') + 1}."
        ],
    ),
    "instance name clashes with a block": (
        _case(
            design=[
                ("  - name: nav\n", "  - name: dx\n    type: sub\n    inputs: {a: x, b: y}\n  - name: nav\n"),
                ("  - name: speed\n", "  - name: dx\n"),
                ("from: speed.out", "from: dx.out"),
            ]
        ),
        lambda D, d, L, lt: [
            f"{D}:{d.splitlines().index('    use: lib/pi.yaml')}:11: error: duplicate block name 'dx'; the first "
            f"block of that name is at line {d.splitlines().index('    type: sub', 80)}."
        ],
    ),
    "instance name clashes with an input of the design": (
        _case(design=[("  - name: speed\n", "  - name: velocity\n"), ("from: speed.out", "from: velocity.out")]),
        lambda D, d, L, lt: [
            f"{at(D, d, '  - name: velocity', 'velocity')}: error: instance name 'velocity' is taken by the "
            "design's input 'velocity'; choose another.",
        ],
    ),
    "block name clashes with a subsystem input": (
        _case(lib=[("  - name: error\n", "  - name: v\n"), ("inputs: {in: error}", "inputs: {in: v}")]),
        lambda D, d, L, lt: [
            f"{at(L, lt, '  - name: v', 'v')}: error: the name 'v' is taken by the input 'v' of subsystem "
            "'pi_speed'; choose another."
        ],
    ),
    "design input read inside a subsystem": (
        _case(lib=[("b: v}", "b: velocity}")]),
        lambda D, d, L, lt: [
            f"{at(L, lt, 'b: velocity', 'velocity')}: error: input 'b' of block 'speed.error' is connected to "
            "'velocity', which is not a signal of subsystem 'pi_speed'; a subsystem sees only its own inputs: add "
            "'velocity' to the 'inputs' of subsystem 'pi_speed' and connect it where the subsystem is used."
        ],
    ),
    "unknown output of an instance": (
        _case(design=[("from: speed.out,", "from: speed.outt,")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'speed.outt')}: error: output 'motor_voltage' is connected to 'speed.outt', but subsystem "
            "'pi_speed' has no output 'outt'; did you mean 'speed.out'?"
        ],
    ),
    "a block inside an instance reached from outside": (
        _case(design=[("from: speed.out,", "from: speed.ctl.out,")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'speed.ctl.out')}: error: output 'motor_voltage' is connected to 'speed.ctl.out', which is "
            "inside the instance 'speed'; a signal of the design is one of its inputs, a block's name (a block with "
            "one output), 'block.output' or 'instance.output'."
        ],
    ),
    "a loop of wires through instances": (
        _case(
            design=[
                (
                    "subsystems:\n",
                    "subsystems:\n  wire:\n    inputs: [u]\n    outputs: {out: u}\n    blocks:\n"
                    "      - {name: g, type: gain, inputs: {in: u}, gain: 1.0}\n",
                ),
                (
                    "  - name: speed\n",
                    "  - {name: w1, use: wire, inputs: {u: w2}}\n  - {name: w2, use: wire, inputs: {u: w1}}\n"
                    "  - name: speed\n",
                ),
            ]
        ),
        lambda D, d, L, lt: [
            f"{at(D, d, 'outputs: {out: u}', 'u}')}: error: input 'u' of subsystem 'wire' is connected to itself, "
            "through outputs that pass inputs on with no block between."
        ],
    ),
    "unknown subsystem": (
        _case(design=[("use: wrap_p", "use: wrap_pp")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'use: wrap_pp', 'wrap_pp')}: error: 'use' names the unknown subsystem 'wrap_pp'; did you "
            "mean 'wrap_p'?"
        ],
    ),
    "a block's mistake inside the subsystem's file": (
        _case(lib=[("type: pi_controller", "type: pi_controler")]),
        lambda D, d, L, lt: [
            f"{at(L, lt, 'pi_controler')}: error: block 'speed.ctl' has the unknown type 'pi_controler'; did you "
            "mean 'pi_controller'?"
        ],
    ),
    "a wrong parameter value is located at the instance": (
        _case(design=[("params: {setpoint: 5.0}", "params: {setpoint: 5.0, kp: fast}")]),
        lambda D, d, L, lt: [
            f"{at(D, d, 'kp: fast', 'fast')}: error: 'kp' of block 'speed.ctl' must be a number, not the text 'fast'."
        ],
    ),
    "invalid YAML in the subsystem's file": (
        _case(lib=[("inputs: [v]", "inputs: [v")]),
        lambda D, d, L, lt: [
            f"{L}:8:8: error: invalid YAML: expected ',' or ']', but got ':' (while parsing a flow sequence at "
            "line 7, column 9)."
        ],
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_mistakes_are_located_in_the_file_they_are_in(tmp_path, case):
    (design, lib, files), expected = CASES[case]
    path = write(tmp_path, design, lib, **files)
    assert errors_of(path) == expected(path, design, tmp_path / "lib" / "pi.yaml", lib)


def test_an_exponential_nest_of_instances_is_stopped(tmp_path):
    """Fifteen subsystems that each use the one below twice would make 65536 blocks; expansion stops at the
    limit with one located error, quickly."""
    import time

    from ugvhdl.spec.subsystem import MAX_EXPANDED_BLOCKS

    defs = [
        "  s0:\n    inputs: [u]\n    outputs: {out: g}\n    blocks:\n"
        "      - {name: g, type: gain, inputs: {in: u}, gain: 1.0}\n"
    ]
    for k in range(1, 16):
        defs.append(
            f"  s{k}:\n    inputs: [u]\n    outputs: {{out: b}}\n    blocks:\n"
            f"      - {{name: a, use: s{k - 1}, inputs: {{u: u}}}}\n"
            f"      - {{name: b, use: s{k - 1}, inputs: {{u: a}}}}\n"
        )
    design = DESIGN.replace("subsystems:\n", "subsystems:\n" + "".join(defs)).replace(
        "    use: lib/pi.yaml\n    inputs: {v: velocity}\n    params: {setpoint: 5.0}\n",
        "    use: lib/pi.yaml\n    inputs: {v: velocity}\n    params: {setpoint: 5.0}\n  - name: big\n    use: s15\n"
        "    inputs: {u: velocity}\n",
    )
    path = write(tmp_path, design)
    start = time.monotonic()
    errors = errors_of(path)
    assert time.monotonic() - start < 20
    assert len(errors) == 1
    assert errors[0].endswith(
        f"error: the design has more than {MAX_EXPANDED_BLOCKS} blocks once its subsystems are expanded; this instance "
        "is one too many."
    )


def test_check_reports_every_mistake_at_once_and_exits_1(tmp_path):
    design = DESIGN.replace("params: {setpoint: 5.0}", "params: {setpoint: 5.0, kq: 0.1}").replace(
        "use: wrap_p", "use: wrap_pp"
    )
    lib = PI_LIB.replace("ki: $ki", "ki: $k_i").replace("type: pi_controller", "type: pi_controler")
    path = write(tmp_path, design, lib)
    libpath = tmp_path / "lib" / "pi.yaml"
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 1
    assert "Traceback" not in result.output
    assert result.stderr.splitlines() == [
        f"{at(path, design, 'use: wrap_pp', 'wrap_pp')}: error: 'use' names the unknown subsystem 'wrap_pp'; did you "
        "mean 'wrap_p'?",
        f"{at(path, design, 'kq: 0.1', 'kq')}: error: subsystem 'pi_speed' has no parameter 'kq'; its parameters "
        "are 'setpoint', 'kp' and 'ki'.",
        f"{at(libpath, lib, 'pi_controler')}: error: block 'speed.ctl' has the unknown type 'pi_controler'; did you "
        "mean 'pi_controller'?",
        f"{at(libpath, lib, '$k_i')}: error: '$k_i' is not a parameter of subsystem 'pi_speed'; did you mean 'ki'?",
        "4 errors found.",
    ]


# --- names in the hardware and its outputs ----------------------------------------------------------------


def test_verilog_vcd_and_timing_names_show_the_instance_path(tmp_path):
    from test_vcd import _scopes_and_vars

    from ugvhdl.back.build import owner_of
    from ugvhdl.back.verilog import controller_netlist
    from ugvhdl.sim import run_mission

    d = load_design(write(tmp_path))
    g = build_graph(d, "star")
    text, where = controller_netlist(g)
    assert "\\rc_truck.nav.ctl.p " in text  # the submodule of block nav.ctl.p, an escaped Verilog name
    assert "\\nav.ctl.p  (" in text  # its instance in the core
    assert where["speed.ctl.acc"][:2] == ("rc_truck", "speed.ctl")
    # a register in a flattened netlist or a timing path, named by yosys as instance.register
    assert owner_of(g, "nav.ctl.p.out_reg[3]") == ("nav.ctl.p", d.block("nav.ctl.p").loc.line)
    assert owner_of(g, "speed.ctl.acc[0]") == ("speed.ctl", PI_LIB.splitlines().index("  - name: ctl") + 1)
    vcd = tmp_path / "star.vcd"
    run_mission(g, "amaranth", time_limit=0.2, vcd=vcd)
    names = _scopes_and_vars(vcd.read_text())
    for want in ("controller.nav.ctl.p.out", "controller.speed.ctl.acc", "controller.nav.bearing.out"):
        assert any(n.endswith(want) for n in names), want


# --- the same controller, bit for bit ----------------------------------------------------------------------


@pytest.mark.parametrize("mission", ["star", "double_loop"])
def test_subsystem_design_flies_exactly_as_the_flat_one(tmp_path, mission):
    from ugvhdl.sim import run_mission

    flat = build_graph(load_design(ROOT / "designs" / "rc_truck.yaml"), mission)
    ours = build_graph(load_design(write(tmp_path)), mission)
    ref, run = (run_mission(g, "fixed", time_limit=40.0) for g in (flat, ours))
    assert len(run.rows) == len(ref.rows) == 400
    for k, (a, b) in enumerate(zip(ref.rows, run.rows, strict=True)):
        # the same values in every column; the state of the speed loop is named by its path
        assert {c.replace("state_speed_ctl.", "state_speed.ctl."): v for c, v in a.items()} == b, f"sample {k}"
    rename = {"heading_ctl": "nav.ctl.p", "speed_ctl": "speed.ctl", "speed_error": "speed.error"}
    events = {}
    for name, count in ref.summary()["overflow_events"].items():
        block, _, rest = name.partition(".")
        events[f"{rename.get(block, block)}.{rest}" if rest else rename.get(block, block)] = count
    assert events and run.summary()["overflow_events"] == events


def _doc_examples() -> tuple[str, str]:
    """The two examples of docs/design-format.md's section on subsystems: a design's part and a subsystem file."""
    doc = (ROOT / "docs" / "design-format.md").read_text(encoding="utf-8")
    section = doc[doc.index("## Subsystems") : doc.index("## Block types")]
    blocks = section.split("```yaml\n")[1:3]
    return blocks[0].split("```")[0], blocks[1].split("```")[0]


def test_the_documented_example_is_rc_truck_bit_for_bit(tmp_path, monkeypatch):
    from ugvhdl.sim import run_mission

    part, lib = _doc_examples()
    # the blocks that give the example its bearing: rc_truck's planner and bearing
    feed = RC_TRUCK[RC_TRUCK.index("  - name: planner") : RC_TRUCK.index("  - name: heading_error")]
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "pi_speed.yaml").write_text(lib, encoding="utf-8")
    (tmp_path / "design.yaml").write_text(HEAD + part.replace("\nblocks:\n", "\nblocks:\n" + feed), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    ours = build_graph(load_design("design.yaml"), "star")
    flat = build_graph(load_design(ROOT / "designs" / "rc_truck.yaml"), "star")
    ref, run = (run_mission(g, "fixed", time_limit=20.0) for g in (flat, ours))
    assert len(run.rows) == 200
    for a, b in zip(ref.rows, run.rows, strict=True):
        assert {c.replace("state_speed_ctl.", "state_speed.ctl."): v for c, v in a.items()} == b
    # the message the section quotes
    (tmp_path / "lib" / "pi_speed.yaml").write_text(lib.replace("pi_controller", "pi_controler"), encoding="utf-8")
    assert errors_of(Path("design.yaml")) == [
        "lib/pi_speed.yaml:17:11: error: block 'speed.ctl' has the unknown type 'pi_controler'; did you mean "
        "'pi_controller'?"
    ]


@pytest.mark.slow(minutes=1)
def test_timing_paths_name_the_blocks_of_subsystems_and_their_files(tmp_path):
    """A synthesised netlist's timing paths run between registers named by the instance path, and the report
    places a block of a subsystem file in that file."""
    from ugvhdl.back.build import timing_json, timing_lines
    from ugvhdl.back.synth import synthesize
    from ugvhdl.back.timing import analyze
    from ugvhdl.back.verilog import controller_verilog

    d = load_design(write(tmp_path))
    g = build_graph(d, "star")
    net = synthesize(controller_verilog(g), d.name, "xc2vp")
    timing = timing_json(g, analyze(net, "xc2vp", "-7", 10.0, n_paths=200), net)
    by_block = {}
    for p in timing["paths"]:
        by_block.setdefault(p["block"], p)
    assert {"nav.bearing", "speed.ctl"} <= set(by_block)
    assert by_block["nav.bearing"]["end"].startswith("nav.bearing.")  # yosys: instance path, then the register
    assert "file" not in by_block["nav.bearing"]  # written in the design itself
    lib, line = str(tmp_path / "lib" / "pi.yaml"), PI_LIB.splitlines().index("  - name: ctl") + 1
    speed = by_block["speed.ctl"]
    assert (speed["file"], speed["line"]) == (lib, line) and speed["end"].startswith("speed.ctl.")
    text = "\n".join(timing_lines({**timing, "paths": [speed]}, d.clock_hz))
    assert f"[speed.ctl ({lib}:{line}); " in text


def test_wordlength_search_space_leaves_the_blocks_of_subsystems_as_written(tmp_path):
    """The formats and parameters of a subsystem's blocks are written in the subsystem (shared by its
    instances), so the word-length search tunes the design's own blocks and gateways only."""
    from ugvhdl.wordlength.knobs import SearchSpace

    path = write(tmp_path)
    sp = SearchSpace(DESIGN, str(path))
    labels = {u.label for u in sp.uses}
    assert "planner.format" in labels and not any(label.startswith(("nav.", "speed.")) for label in labels)
    assert sp.param_knobs() == []  # the atan2's iterations and width are nav.bearing's
    knobs = sp.format_knobs()
    assert sp.text_for(knobs, {k.name: k.original_level for k in knobs}) == DESIGN


@pytest.mark.slow(minutes=1)
def test_verilator_reads_the_state_of_subsystem_blocks_and_names_them_in_its_vcd(tmp_path):
    """The Verilated core is the Verilog as built: the state registers of `speed.ctl` (an escaped name) are read
    by their hierarchical names, sample for sample as the bit-true model has them."""
    from test_vcd import _scopes_and_vars

    from ugvhdl.sim import run_mission

    g = build_graph(load_design(write(tmp_path)), "star")
    vcd = tmp_path / "star.vcd"
    hw = run_mission(g, "verilator", time_limit=2.0, vcd=vcd)
    model = run_mission(g, "fixed", time_limit=2.0)
    assert len(hw.rows) == 20 and hw.rows == model.rows
    assert any(v != 0 for v in (r["state_speed.ctl.acc"] for r in hw.rows))
    names = _scopes_and_vars(vcd.read_text())
    assert any(n.endswith("core.speed.ctl.acc") for n in names)


def test_a_resize_at_the_binding_lands_on_the_block_input_inside(tmp_path):
    from ugvhdl.fixed import Format, Overflow, Rounding

    design = DESIGN.replace("inputs: {v: velocity}", "inputs: {v: {from: velocity, format: s16.8, overflow: saturate}}")
    d = load_design(write(tmp_path, design))
    c = d.block("speed.error").inputs["b"]
    assert c.source == "velocity"
    assert (c.resize.format, c.resize.rounding, c.resize.overflow) == (
        Format(True, 16, 8),
        Rounding.TRUNCATE,
        Overflow.SATURATE,
    )
    assert str(c.loc) == at(tmp_path / "lib" / "pi.yaml", PI_LIB, "b: v}", "v}")  # where the block connects it


def test_the_graph_locates_its_mistakes_inside_the_subsystem_file(tmp_path):
    lib = PI_LIB.replace("    format: control\n    overflow: saturate", "    format: s16.8\n    overflow: saturate")
    path = write(tmp_path, DESIGN, lib)
    with pytest.raises(DesignErrors) as info:
        build_graph(load_design(path), "star")
    assert [str(e) for e in info.value.errors] == [
        f"{at(tmp_path / 'lib' / 'pi.yaml', lib, 'inputs: {in: error}', 'error')}: error: input 'in' of block "
        "'speed.ctl' needs the format 'control' (s32.16), but 'speed.error.out' is s16.8; resize it in the "
        "connection, e.g. {from: speed.error.out, format: control, rounding: truncate, overflow: saturate}."
    ]


def test_a_command_does_not_replace_the_folder_of_a_subsystem_file_it_reads(tmp_path):
    path = write(tmp_path)
    assert load_design(path).files == (str(tmp_path / "lib" / "pi.yaml"),)
    result = CliRunner().invoke(cli, ["build", str(path), "--no-synth", "-o", str(tmp_path / "lib"), "--force"])
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {tmp_path / 'lib'} cannot be the output folder: it contains {tmp_path / 'lib' / 'pi.yaml'}, which "
        "this command reads, and replacing the folder would delete it; name another folder (--force does not "
        "override this).\n"
    )
    assert (tmp_path / "lib" / "pi.yaml").read_text(encoding="utf-8") == PI_LIB


def test_the_digest_covers_the_subsystem_files(tmp_path):
    first = load_design(write(tmp_path)).digest
    assert load_design(write(tmp_path, lib=PI_LIB.replace("kp: 0.15", "kp: 0.16"))).digest != first


def test_a_subsystem_file_has_subsystems_of_its_own_and_names_files_relative_to_itself(tmp_path):
    outer = """\
subsystem: speed_loop
params: {setpoint: }
inputs: [v]
outputs: {out: pi.out}
subsystems:
  through:
    inputs: [u]
    outputs: {out: g}
    blocks:
      - {name: g, type: gain, inputs: {in: u}, gain: 1.0, format: control}
blocks:
  - name: meas
    use: through
    inputs: {u: v}
  - name: pi
    use: pi.yaml
    inputs: {v: meas}
    params: {setpoint: $setpoint}
"""
    design = DESIGN.replace("use: lib/pi.yaml", "use: lib/outer.yaml")
    d = load_design(write(tmp_path, design, outer=outer))
    names = [b.name for b in d.blocks]
    assert names[-4:] == ["speed.meas.g", "speed.pi.setpoint", "speed.pi.error", "speed.pi.ctl"]
    assert d.block("speed.pi.error").inputs["b"].source == "speed.meas.g.out"
    assert d.block("speed.pi.setpoint").params["value"] == 5.0
    assert d.files == (str(tmp_path / "lib" / "outer.yaml"), str(tmp_path / "lib" / "pi.yaml"))
    assert d.block("speed.meas.g").loc.file == str(tmp_path / "lib" / "outer.yaml")


def test_an_instance_runs_its_blocks_at_its_rate_nested_within_theirs(tmp_path):
    from ugvhdl.spec.rates import Rate

    design = DESIGN.replace("    use: lib/pi.yaml\n", "    use: lib/pi.yaml\n    rate: 1/2\n")
    trapezoidal = "    integration: trapezoidal\n"
    lib = PI_LIB.replace(trapezoidal, trapezoidal + "    rate: 1/3\n    phase: 1\n")
    d = load_design(write(tmp_path, design, lib))
    assert d.block("speed.error").rate == Rate(2, 0)
    # the ctl block's own 1/3 (phase 1) within its instance's 1/2: the j-th sample of the instance is 2j, and
    # the block computes on j = 1, 4, 7, ...: samples 2, 8, 14, ... = 1/6, phase 2
    assert d.block("speed.ctl").rate == Rate(6, 2)
    assert d.block("nav.ctl.p").rate == Rate()


def test_a_wrong_instance_rate_is_located_at_the_instance(tmp_path):
    design = DESIGN.replace("    use: lib/pi.yaml\n", "    use: lib/pi.yaml\n    rate: 3\n")
    path = write(tmp_path, design)
    assert errors_of(path) == [
        f"{at(path, design, 'rate: 3', '3')}: error: 'rate' of instance 'speed' of subsystem 'pi_speed' is 3, but "
        "a block computes at most once per sample; for every third sample write 1/3."
    ]


def test_an_instance_within_an_instance_computes_on_the_samples_of_both(tmp_path):
    """nav at 1/2, phase 1 computes on the samples 1, 3, 5, ...; its instance ctl at 1/3 on every third of those,
    j = 0, 3, 6, ...: the samples 1, 7, 13, ... = 1/6, phase 1 (the outer instance's rate was nested within the
    inner one's: phase 3)."""
    from ugvhdl.spec.rates import Rate

    nav = "    inputs: {xs: planner.x_sp, ys: planner.y_sp, px: x, py: y, h: heading}\n"
    ctl = "        inputs: {e: heading_error}\n"
    design = DESIGN.replace(nav, nav + "    rate: 1/2\n    phase: 1\n").replace(ctl, ctl + "        rate: 1/3\n")
    d = load_design(write(tmp_path, design))
    assert d.block("nav.dx").rate == Rate(2, 1)
    assert d.block("nav.ctl.p").rate == Rate(6, 1)
    assert [n for n in range(20) if d.block("nav.ctl.wrap").rate.runs_on(n)] == [1, 7, 13, 19]


def test_rates_whose_product_is_beyond_the_sample_counter_are_located(tmp_path):
    design = DESIGN.replace("    use: lib/pi.yaml\n", "    use: lib/pi.yaml\n    rate: 1/2\n")
    trapezoidal = "    integration: trapezoidal\n"
    lib = PI_LIB.replace(trapezoidal, trapezoidal + "    rate: 1/65536\n    phase: 65535\n")
    path = write(tmp_path, design, lib)
    assert errors_of(path) == [
        f"{at(tmp_path / 'lib' / 'pi.yaml', lib, 'rate: 1/65536', '1/65536')}: error: block 'speed.ctl' at rate "
        "1/65536, phase 65535 within instance 'speed' at rate 1/2 would compute at rate 1/131072, but k may be at "
        "most 65536 (the hardware's sample counter has at most 16 bits)."
    ]


def test_instances_whose_rates_multiply_beyond_the_sample_counter_are_reported_once(tmp_path):
    nav = "    inputs: {xs: planner.x_sp, ys: planner.y_sp, px: x, py: y, h: heading}\n"
    ctl = "        inputs: {e: heading_error}\n"
    design = DESIGN.replace(nav, nav + "    rate: 1/256\n").replace(ctl, ctl + "        rate: 1/512\n")
    path = write(tmp_path, design)
    assert errors_of(path) == [
        f"{at(path, design, 'rate: 1/512', '1/512')}: error: instance 'nav.ctl' at rate 1/512 within instance "
        "'nav' at rate 1/256 would compute at rate 1/131072, but k may be at most 65536 (the hardware's sample "
        "counter has at most 16 bits)."
    ]
