"""``ugvhdl compare``: runs of one mission and one design only, bit for bit on the columns both traces have,
the same answer in both orders, and a damaged run reported at its file and line (exit 1, no traceback).

Small real runs (3 s of each mission, ``fixed`` and ``float``) are made once per module; each case damages a
copy of one of them.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl.cli import cli

DESIGN = Path("designs/rc_truck.yaml")


def _simulate(design: Path, mission: str, backend: str, out: Path) -> Path:
    res = CliRunner().invoke(
        cli, ["simulate", str(design), "-m", mission, "-b", backend, "--time-limit", "3", "--no-plots", "-o", str(out)]
    )
    assert res.exit_code == 3, res.output  # 3 s are not a whole mission: "NOT completed"
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("runs")
    return {
        f"{m}-{b}": _simulate(DESIGN, m, b, base / f"{m}-{b}")
        for m in ("star", "double_loop")
        for b in ("fixed", "float")
    }


@pytest.fixture(scope="module")
def other_designs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Star runs of designs that are named rc_truck but are not rc_truck.yaml: another gain, another period."""
    base = tmp_path_factory.mktemp("other")
    text = DESIGN.read_text(encoding="utf-8")
    out = {}
    for name, old, new in (
        ("kp", "    kp: 0.15", "    kp: 0.25"),
        ("period", "sample_period: 0.1 ", "sample_period: 0.05"),
    ):
        assert old in text
        design = base / f"{name}.yaml"
        design.write_text(text.replace(old, new), encoding="utf-8")
        out[name] = design
        out[f"{name}-run"] = _simulate(design, "star", "fixed", base / f"{name}-star-fixed")
    return out


def _copy(src: Path, tmp_path: Path, name: str | None = None) -> Path:
    dst = tmp_path / (name or src.name)
    shutil.copytree(src, dst)
    return dst


def _compare(a: Path, b: Path, *extra: str):
    return CliRunner().invoke(cli, ["compare", str(a), str(b), *extra])


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines(keepends=True)


def _set_field(run: Path, line: int, column: str, value: str) -> None:
    """Write ``value`` into ``column`` of the trace's line ``line`` (1 is the header)."""
    lines = _lines(run / "trace.csv")
    header = lines[0].rstrip("\n").split(",")
    fields = lines[line - 1].rstrip("\n").split(",")
    fields[header.index(column)] = value
    lines[line - 1] = ",".join(fields) + "\n"
    (run / "trace.csv").write_text("".join(lines), encoding="utf-8")


def _edit_summary(run: Path, **changes) -> None:
    s = json.loads((run / "summary.json").read_text(encoding="utf-8"))
    for k, v in changes.items():
        if v is None:
            s.pop(k, None)
        else:
            s[k] = v
    (run / "summary.json").write_text(json.dumps(s, indent=2) + "\n", encoding="utf-8")


def _as_older(run: Path) -> None:
    """Make ``run`` what an ugvhdl older than the design fingerprint wrote: no identity, nor the fields added since."""
    _edit_summary(
        run,
        design_fingerprint=None,
        sample_period_s=None,
        cross_track_m=None,
        waypoint_distance_m=None,
        batch_diverged=None,
    )


def _drop_columns(run: Path, prefix: str) -> list[str]:
    """Remove the trace's columns whose names start with ``prefix`` (as an incomplete backend writes it)."""
    with open(run / "trace.csv", newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, c in enumerate(rows[0]) if not c.startswith(prefix)]
    dropped = [c for c in rows[0] if c.startswith(prefix)]
    with open(run / "trace.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([[r[i] for i in keep] for r in rows])
    return dropped


def _result(out: Path) -> dict:
    return json.loads((out / "compare.json").read_text(encoding="utf-8"))


def _swapped(result: dict) -> dict:
    """The result of the other order: a and b exchanged, everything else the same."""
    r = dict(result)
    for key in ("a", "b"):
        r[key] = result["b" if key == "a" else "a"]
    r["columns_only_in_a"], r["columns_only_in_b"] = result["columns_only_in_b"], result["columns_only_in_a"]
    for key in ("waypoint_error_before_switch_m", "cross_track_m", "waypoint_distance_m"):
        r[key] = {"a": result[key]["b"], "b": result[key]["a"]}
    r["overflow_events"] = {"a": result["overflow_events"]["b"], "b": result["overflow_events"]["a"]}
    return r


# --- item 14: the columns both runs have, in both orders ---------------------------------------------------


def test_a_trace_without_some_state_columns_gives_the_same_answer_in_both_orders(runs, tmp_path):
    fixed = runs["star-fixed"]
    partial = _copy(fixed, tmp_path, "star-partial")  # what the verilator backend wrote before its state was public
    assert _drop_columns(partial, "state_speed_ctl.") == ["state_speed_ctl.acc", "state_speed_ctl.prev"]
    _edit_summary(partial, backend="verilator")
    ab, ba = _compare(fixed, partial, "-o", str(tmp_path / "ab")), _compare(partial, fixed, "-o", str(tmp_path / "ba"))
    assert ab.exit_code == 0 and ba.exit_code == 0, ab.output + ba.output
    assert ab.stdout.splitlines()[0] == (
        f"fixed vs verilator on 'star': bit-exact on 8 raw columns; only in {fixed}: state_speed_ctl.acc, "
        f"state_speed_ctl.prev; path deviation max 0.000 m, rms 0.000 m; wrote {tmp_path / 'ab'}"
    )
    assert ba.stdout.splitlines()[0] == (
        f"verilator vs fixed on 'star': bit-exact on 8 raw columns; only in {fixed}: state_speed_ctl.acc, "
        f"state_speed_ctl.prev; path deviation max 0.000 m, rms 0.000 m; wrote {tmp_path / 'ba'}"
    )
    rab, rba = _result(tmp_path / "ab"), _result(tmp_path / "ba")
    assert rab["bit_exact"] is True and rab["first_divergent_sample"] is None
    assert rab["columns_compared"] == [
        "in_heading",
        "in_velocity",
        "in_x",
        "in_y",
        "out_motor_voltage",
        "out_steering",
        "state_planner.arrived",
        "state_planner.index",
    ]
    assert rab["columns_only_in_a"] == ["state_speed_ctl.acc", "state_speed_ctl.prev"]
    assert rab["columns_only_in_b"] == []
    assert rba == _swapped(rab)


def test_a_divergence_in_a_shared_column_is_found_in_both_orders(runs, tmp_path):
    fixed = runs["star-fixed"]
    partial = _copy(fixed, tmp_path, "star-partial")
    _drop_columns(partial, "state_speed_ctl.")
    _set_field(partial, 9, "out_steering", "1234")  # line 9 is sample 7
    ab, ba = _compare(fixed, partial, "-o", str(tmp_path / "ab")), _compare(partial, fixed, "-o", str(tmp_path / "ba"))
    assert ab.exit_code == 0 and ba.exit_code == 0, ab.output + ba.output
    assert "fixed vs fixed on 'star': first divergent sample 7 (8 raw columns compared); only in" in ab.stdout
    assert _result(tmp_path / "ab")["first_divergent_sample"] == 7
    assert _result(tmp_path / "ba") == _swapped(_result(tmp_path / "ab"))


def test_columns_in_another_order_and_a_shorter_run_give_the_same_answer_in_both_orders(runs, tmp_path):
    fixed = runs["star-fixed"]
    other = _copy(fixed, tmp_path, "other")
    with open(other / "trace.csv", newline="") as f:
        rows = list(csv.reader(f))
    order = list(reversed(range(len(rows[0]))))
    with open(other / "trace.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([[r[i] for i in order] for r in rows[:21]])  # 20 samples
    _edit_summary(other, samples=20)
    ab, ba = _compare(fixed, other, "-o", str(tmp_path / "ab")), _compare(other, fixed, "-o", str(tmp_path / "ba"))
    assert ab.exit_code == 0 and ba.exit_code == 0, ab.output + ba.output
    rab, rba = _result(tmp_path / "ab"), _result(tmp_path / "ba")
    assert rab["first_divergent_sample"] == 20 and rab["bit_exact"] is False and rab["samples_compared"] == 20
    assert len(rab["columns_compared"]) == 10 and rab["columns_only_in_a"] == rab["columns_only_in_b"] == []
    assert rba == _swapped(rab)
    assert "on 'star': first divergent sample 20 (10 raw columns compared); path deviation max 0.000 m" in ab.stdout


def test_a_run_compared_with_itself_is_bit_exact_on_every_raw_column(runs, tmp_path):
    fixed = runs["star-fixed"]
    res = _compare(fixed, fixed, "-o", str(tmp_path / "self"))
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[0] == (
        f"fixed vs fixed on 'star': bit-exact on 10 raw columns; path deviation max 0.000 m, rms 0.000 m; "
        f"wrote {tmp_path / 'self'}"
    )
    r = _result(tmp_path / "self")
    assert len(r["columns_compared"]) == 10 and r["columns_only_in_a"] == r["columns_only_in_b"] == []
    assert r["design_check"] == "fingerprint"


def test_float_against_fixed_compares_the_paths_only(runs, tmp_path):
    res = _compare(runs["star-float"], runs["star-fixed"], "-o", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("float vs fixed on 'star': not comparable bit for bit (a float run has no raw ")
    r = _result(tmp_path / "o")
    assert r["bit_exact"] is False and r["columns_compared"] == [] and r["first_divergent_sample"] is None
    assert r["columns_only_in_a"] == r["columns_only_in_b"] == []
    assert 0 < r["deviation_m"]["max"] < 0.01  # 3 s of the star: float and fixed point still close


# --- item 16: runs of different missions or designs are refused --------------------------------------------


@pytest.mark.parametrize("order", [0, 1])
def test_runs_of_different_missions_are_refused(runs, tmp_path, order):
    a, b = runs["star-fixed"], runs["double_loop-fixed"]
    if order:
        a, b = b, a
    res = _compare(a, b, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    ma, mb = ("star", "double_loop") if not order else ("double_loop", "star")
    assert res.stderr == (
        f"Error: {a} flies the mission '{ma}' and {b} the mission '{mb}'; only runs of the same mission can be "
        "compared.\n"
    )
    assert not (tmp_path / "o").exists()


def test_runs_of_two_designs_with_the_same_name_are_refused(runs, other_designs, tmp_path):
    a, b = runs["star-fixed"], other_designs["kp-run"]
    fa = json.loads((a / "summary.json").read_text())["design_fingerprint"]
    fb = json.loads((b / "summary.json").read_text())["design_fingerprint"]
    assert fa != fb
    res = _compare(a, b, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    assert res.stderr == (
        f"Error: {a} and {b} are runs of two different designs named 'rc_truck' (design fingerprints {fa[:12]} and "
        f"{fb[:12]}); only runs of the same design can be compared.\n"
    )


def test_runs_of_differently_named_designs_are_refused(runs, tmp_path):
    b = _copy(runs["star-fixed"], tmp_path, "renamed")
    _edit_summary(b, design="other_truck")
    res = _compare(runs["star-fixed"], b, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    assert res.stderr == (
        f"Error: {runs['star-fixed']} is a run of the design 'rc_truck' and {b} of the design 'other_truck'; "
        "only runs of the same design can be compared.\n"
    )


def test_a_design_option_of_another_design_is_refused(runs, other_designs, tmp_path):
    a = runs["star-fixed"]
    fp = json.loads((a / "summary.json").read_text())["design_fingerprint"]
    other = other_designs["kp"]
    res = _compare(a, a, "--design", str(other), "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    from ugvhdl.sim.output import design_fingerprint
    from ugvhdl.spec import load_design

    fo = design_fingerprint(load_design(other))
    assert res.stderr == (
        f"Error: {other} (the design given with --design) is not the design of the run {a} (design fingerprint "
        f"{fo[:12]}, the run records {fp[:12]}); give the design they were made from.\n"
    )
    ok = _compare(a, a, "--design", str(DESIGN), "-o", str(tmp_path / "o"))
    assert ok.exit_code == 0, ok.output


def test_a_design_file_changed_since_the_runs_is_refused(other_designs, tmp_path):
    design = tmp_path / "d.yaml"
    shutil.copy(other_designs["kp"], design)
    run = _simulate(design, "star", "fixed", tmp_path / "run")
    design.write_text(design.read_text().replace("    kp: 0.25", "    kp: 0.35"))
    res = _compare(run, run, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    assert res.stderr.startswith(
        f"Error: {design} (the design file the runs were made from) is not the design of the run {run} (design "
        "fingerprint "
    )
    assert res.stderr.endswith("; it has changed since; give the design they were made from with --design.\n")


def test_a_design_file_that_is_gone_asks_for_the_design_option(runs, tmp_path):
    a = _copy(runs["star-fixed"], tmp_path, "a")
    _edit_summary(a, design_path="nowhere/rc.yaml")
    res = _compare(a, a, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    assert res.stderr == (
        "Error: the runs were made from the design file nowhere/rc.yaml, which is not there (any more); give the "
        "design with --design.\n"
    )
    assert _compare(a, a, "--design", str(DESIGN), "-o", str(tmp_path / "o")).exit_code == 0


def test_a_design_path_too_long_for_the_file_system_asks_for_the_design_option(runs, tmp_path):
    a = _copy(runs["star-fixed"], tmp_path, "a")
    _edit_summary(a, design_path="x" * 5000)  # was an OSError (File name too long) from Path.is_file
    res = _compare(a, a, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1 and (res.exception is None or isinstance(res.exception, SystemExit))
    assert res.stderr == (
        f"Error: the runs were made from the design file {'x' * 5000}, which is not there (any more); give the "
        "design with --design.\n"
    )


def test_the_fingerprint_ignores_comments_and_is_deterministic(tmp_path):
    from ugvhdl.sim.output import design_fingerprint
    from ugvhdl.spec import load_design

    commented = tmp_path / "c.yaml"
    commented.write_text("# a comment\n" + DESIGN.read_text(), encoding="utf-8")
    fp = design_fingerprint(load_design(DESIGN))
    assert fp == design_fingerprint(load_design(DESIGN)) == design_fingerprint(load_design(commented))
    assert len(fp) == 64


def test_older_runs_without_a_fingerprint_are_compared_by_name_and_say_so(runs, tmp_path):
    a, b = _copy(runs["star-fixed"], tmp_path, "a"), _copy(runs["star-float"], tmp_path, "b")
    for r in (a, b):
        _as_older(r)
    res = _compare(a, b, "-o", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[-1] == (
        f"  note: {a} and {b} record no design fingerprint (written by an older ugvhdl); the design was matched by "
        "name only."
    )
    r = _result(tmp_path / "o")
    assert r["design_check"] == "name only: a run written by an older ugvhdl records no design fingerprint"
    assert r["a"]["sample_period_s"] == r["b"]["sample_period_s"] == 0.1  # from the trace's time column


def test_an_older_run_takes_its_sample_period_from_the_trace(runs, tmp_path):
    a = _copy(runs["star-fixed"], tmp_path, "a")
    _as_older(a)
    _set_field(a, 10, "time", "0.9")  # sample 8 at 0.9 s: the first two times say 0.1 s
    res = _compare(a, a, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    assert res.stderr == (
        f"{a}/trace.csv:10: error: sample 8 is at time 0.9 s, but the run samples every 0.1 s; the file is damaged.\n"
    )
    _set_field(a, 3, "time", "0.0")
    res = _compare(a, a, "-o", str(tmp_path / "o"))
    assert res.stderr == f"{a}/trace.csv:3: error: the times of the first two samples are not 0 and a later time.\n"


def test_older_runs_with_different_sample_periods_are_refused(runs, other_designs, tmp_path):
    a, b = _copy(runs["star-fixed"], tmp_path, "a"), _copy(other_designs["period-run"], tmp_path, "b")
    for r in (a, b):
        _as_older(r)
    res = _compare(a, b, "-o", str(tmp_path / "o"))
    assert res.exit_code == 1
    assert res.stderr == (
        f"Error: {a} samples every 0.1 s and {b} every 0.05 s; only runs with the same sample period can be compared.\n"
    )


def test_the_output_folder_may_not_replace_a_run(runs, tmp_path):
    a, b = _copy(runs["star-fixed"], tmp_path, "a"), _copy(runs["star-float"], tmp_path, "b")
    for out in (a, tmp_path):
        res = _compare(a, b, "-o", str(out))
        assert res.exit_code == 1
        what = "is" if out == a else "contains"
        assert (
            f"Error: {out} cannot be the output folder: it {what} {a}, which this command reads, and replacing the "
            "folder would delete it; name another folder (--force does not override this)." in res.stderr
        )
    assert sorted(p.name for p in a.iterdir()) == [".ugvhdl-output.json", "summary.json", "trace.csv"]


# --- item 16: a damaged run is reported at its file and line -----------------------------------------------


def _truncate_inside_line_17(run: Path) -> str:
    lines = _lines(run / "trace.csv")
    cut = lines[16][:25]
    (run / "trace.csv").write_text("".join(lines[:16]) + cut, encoding="utf-8")
    n = len(cut.split(","))
    return f"trace.csv:17: error: the row has {n} fields, the header {{fields}}; the file is damaged."


def _write(name: str, text: str | bytes):
    def damage(run: Path) -> None:
        p = run / name
        p.write_bytes(text.encode() if isinstance(text, str) else text)

    return damage


def _lines_kept(n: int):
    def damage(run: Path) -> None:
        (run / "trace.csv").write_text("".join(_lines(run / "trace.csv")[:n]), encoding="utf-8")

    return damage


def _replace_bytes(name: str, line: int, old: bytes, new: bytes):
    def damage(run: Path) -> None:
        p = run / name
        lines = p.read_bytes().split(b"\n")
        assert old in lines[line - 1], lines[line - 1]
        lines[line - 1] = lines[line - 1].replace(old, new, 1)
        p.write_bytes(b"\n".join(lines))

    return damage


def _field(line: int, column: str, value: str):
    return lambda run: _set_field(run, line, column, value)


def _summary(**changes):
    return lambda run: _edit_summary(run, **changes)


def _delete_line(n: int):
    def damage(run: Path) -> None:
        lines = _lines(run / "trace.csv")
        del lines[n - 1]
        (run / "trace.csv").write_text("".join(lines), encoding="utf-8")

    return damage


DAMAGE = {
    "truncated inside a row": (_truncate_inside_line_17, None),
    "truncated after a row": (
        _lines_kept(17),
        "trace.csv:18: error: the trace ends after 16 samples, but summary.json records 30; the file is truncated.",
    ),
    "no final line break": (
        lambda run: (run / "trace.csv").write_text((run / "trace.csv").read_text().rstrip("\n")),
        "trace.csv:31: error: the last line ends without a line break; the file is truncated.",
    ),
    "x=abc": (_field(17, "x", "abc"), "trace.csv:17: error: column 'x' holds 'abc', which is not a number."),
    "x=nan": (
        _field(17, "x", "nan"),
        "trace.csv:17: error: column 'x' holds 'nan'; the values of a run must be finite numbers.",
    ),
    "y=1e999": (
        _field(5, "y", "1e999"),
        "trace.csv:5: error: column 'y' holds '1e999'; the values of a run must be finite numbers.",
    ),
    "raw value not an integer": (
        _field(17, "in_x", "2.5"),
        "trace.csv:17: error: column 'in_x' holds '2.5', which is not a whole number.",
    ),
    "raw value in Unicode digits": (
        _field(17, "in_x", "\u0661\u0662"),
        "trace.csv:17: error: column 'in_x' holds '\u0661\u0662', which is not a whole number.",
    ),
    "a time out of step": (
        _field(17, "time", "9.9"),
        "trace.csv:17: error: sample 15 is at time 9.9 s, but the run samples every 0.1 s; the file is damaged.",
    ),
    "waypoint=-1": (
        _field(17, "waypoint", "-1"),
        "trace.csv:17: error: waypoint -1 is not a waypoint of the mission 'star', which has 6 (0 to 5, as "
        "summary.json records).",
    ),
    "waypoint beyond the mission": (
        _field(12, "waypoint", "6"),
        "trace.csv:12: error: waypoint 6 is not a waypoint of the mission 'star', which has 6 (0 to 5, as "
        "summary.json records).",
    ),
    "a row missing": (
        _delete_line(17),
        "trace.csv:17: error: sample 16 where sample 15 was expected; samples count from 0 by 1.",
    ),
    "a row with an extra field": (
        _field(17, "x", "1.0,2.0"),
        "trace.csv:17: error: the row has {fields_plus_one} fields, the header {fields}; the file is damaged.",
    ),
    "a blank line": (
        _replace_bytes("trace.csv", 10, b"8,", b"\n8,"),
        "trace.csv:10: error: the row has 0 fields, the header {fields}; the file is damaged.",
    ),
    "a missing column": (
        _replace_bytes("trace.csv", 1, b",x,", b",xx,"),
        "trace.csv:1: error: the header has no column 'x'; every trace has the columns sample, time, x, y, waypoint.",
    ),
    "a column named twice": (
        _replace_bytes("trace.csv", 1, b",psi,", b",x,"),
        "trace.csv:1: error: the header names the column 'x' twice.",
    ),
    "a 0xFF byte": (
        _replace_bytes("trace.csv", 17, b"15,", b"15,\xff"),
        "trace.csv:17: error: byte 0xff at column 4 is not UTF-8 text; the file is damaged.",
    ),
    "a NUL byte": (
        _replace_bytes("trace.csv", 17, b"15,", b"15,\x00"),
        "trace.csv:17: error: column 'time' holds '\\x001.5', which is not a number.",
    ),
    "an empty trace": (
        _write("trace.csv", ""),
        "trace.csv:1: error: the trace is empty: the run has no samples, so there is nothing to compare.",
    ),
    "a header only": (
        _lines_kept(1),
        "trace.csv:2: error: the trace has no samples (only a header), so there is nothing to compare.",
    ),
    "a corrupt summary": (
        _replace_bytes("summary.json", 5, b",", b""),
        "summary.json:6: error: the file is not valid JSON (Expecting ',' delimiter); it is damaged.",
    ),
    "a truncated summary": (
        lambda run: (run / "summary.json").write_text((run / "summary.json").read_text()[:40]),
        "summary.json:3: error: the file is not valid JSON (Unterminated string starting at); it is damaged.",
    ),
    "a 0xFF byte in the summary": (
        _replace_bytes("summary.json", 3, b'"star"', b'"st\xffar"'),
        "summary.json:3: error: byte 0xff at column 17 is not UTF-8 text; the file is damaged.",
    ),
    "a summary that is a list": (
        _write("summary.json", "[1, 2]\n"),
        "summary.json:1: error: the summary must be a JSON object, as ugvhdl simulate writes it.",
    ),
    "samples not a number": (
        _summary(samples="abc"),
        'summary.json:6: error: "samples" is "abc"; it must be a whole number of samples.',
    ),
    "no mission": (
        _summary(mission=None),
        'summary.json:1: error: the summary has no "mission"; it was not written by ugvhdl simulate or hil.',
    ),
    "an unknown backend": (
        _summary(backend="spice"),
        'summary.json:2: error: "backend" is "spice"; it must be one of "float", "fixed", "amaranth", "verilator", '
        '"hil".',
    ),
    "a negative sample period": (
        _summary(sample_period_s=-0.1),
        'summary.json:{period_line}: error: "sample_period_s" is -0.1; it must be a positive number of seconds.',
    ),
    # issue 22, item 15: an ambiguous or tampered summary (the last "backend" won: a fixed run taken for float)
    '"backend" given twice': (
        _replace_bytes("summary.json", 2, b'"backend": "fixed",', b'"backend": "fixed",\n  "backend": "float",'),
        'summary.json:3: error: the key "backend" is given twice in one object (first at line 2); the file is '
        "ambiguous, so it is damaged.",
    ),
    "a key given twice inside an object": (
        _replace_bytes("summary.json", 18, b'"max": ', b'"max": 1.0, "max": '),
        'summary.json:18: error: the key "max" is given twice in one object (first at line 18); the file is '
        "ambiguous, so it is damaged.",
    ),
    # the design-identity check was skipped without a word
    "no design fingerprint": (
        _summary(design_fingerprint=None),
        'summary.json:1: error: the summary has no "design_fingerprint" but has "sample_period_s", which ugvhdl '
        "writes only beside it; the file is damaged.",
    ),
    "no design fingerprint nor sample period, but the fields written since": (
        _summary(design_fingerprint=None, sample_period_s=None),
        'summary.json:1: error: the summary has no "design_fingerprint" but has "cross_track_m", which ugvhdl '
        "writes only beside it; the file is damaged.",
    ),
    "no sample period": (
        _summary(sample_period_s=None),
        'summary.json:1: error: the summary has no "sample_period_s" but has "design_fingerprint", which ugvhdl '
        "writes only beside it; the file is damaged.",
    ),
    # issue 22, item 11: a RecursionError and a ValueError (Exceeds the limit (4300 digits))
    "a summary of 100 000 nested lists": (
        _write("summary.json", "[" * 100_000),
        "summary.json:1: error: the file nests objects and lists more than 32 deep; it is damaged.",
    ),
    "a 5000-digit number of samples": (
        _replace_bytes("summary.json", 6, b'"samples": 30', b'"samples": ' + b"9" * 5000),
        "summary.json:6: error: a whole number of 5000 digits; none that ugvhdl writes has more than 20 (64 bits), "
        "so the file is damaged.",
    ),
    "a 5000-digit raw value": (
        _field(17, "in_x", "9" * 5000),
        "trace.csv:17: error: column 'in_x' holds a whole number of 5000 digits, wider than the 64 bits of any raw "
        "value; the file is damaged.",
    ),
    "a raw value of 65 bits": (
        _field(17, "in_x", str(2**64)),
        "trace.csv:17: error: column 'in_x' holds '18446744073709551616', wider than the 64 bits of any raw value; "
        "the file is damaged.",
    ),
    "a 5000-digit sample number": (
        _field(17, "sample", "-" + "1" * 5000),
        "trace.csv:17: error: column 'sample' holds a whole number of 5000 digits, wider than the 64 bits of any raw "
        "value; the file is damaged.",
    ),
    "a 5000-digit position": (
        _field(17, "x", "1" * 5000),
        "trace.csv:17: error: column 'x' holds a text of 5000 characters; the values of a run must be finite numbers.",
    ),
    "a design path with a NUL": (
        _summary(design_path="designs/rc\u0000truck.yaml"),
        'summary.json:5: error: "design_path" is "designs/rc\\u0000truck.yaml"; it must be the path of a design '
        "file or null.",
    ),
    "a summary of 11 MB (a few kB as ugvhdl writes it)": (
        lambda run: os.truncate(run / "summary.json", 11 * 1024 * 1024),
        "{run}: error: the run's summary.json '{run}/summary.json' is 11.5 MB; a run's summary.json may be at most "
        "10 MB.",
    ),
    "more samples than the summary says": (
        _summary(samples=12),
        "trace.csv:14: error: the trace has more samples than the 12 that summary.json records.",
    ),
    "no trace": (
        lambda run: (run / "trace.csv").unlink(),
        "{run}: error: the folder has no file trace.csv; it is not a run of ugvhdl simulate or hil.",
    ),
    "a trace that is a named pipe (it was read without end)": (
        lambda run: ((run / "trace.csv").unlink(), os.mkfifo(run / "trace.csv")),
        "{run}: error: '{run}/trace.csv' is a named pipe (FIFO), not a run's trace.csv.",
    ),
    "a trace that is /dev/zero (it was read without end)": (
        lambda run: ((run / "trace.csv").unlink(), (run / "trace.csv").symlink_to("/dev/zero")),
        "{run}: error: '{run}/trace.csv' is a character device, not a run's trace.csv.",
    ),
    "a trace that is a folder": (
        lambda run: ((run / "trace.csv").unlink(), (run / "trace.csv").mkdir()),
        "{run}: error: '{run}/trace.csv' is a folder, not a run's trace.csv.",
    ),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_a_damaged_run_is_reported_at_its_file_and_line(runs, tmp_path, case):
    damage, expected = DAMAGE[case]
    bad = _copy(runs["star-fixed"], tmp_path, "bad")
    fields = len(_lines(bad / "trace.csv")[0].split(","))  # 22 columns for rc_truck
    got = damage(bad)
    summary = (bad / "summary.json").read_bytes().split(b"\n")
    period_line = next((i + 1 for i, line in enumerate(summary) if b'"sample_period_s"' in line), 0)
    message = (expected or got).format(run=bad, fields=fields, fields_plus_one=fields + 1, period_line=period_line)
    for a, b in ((runs["star-fixed"], bad), (bad, runs["star-fixed"])):
        res = _compare(a, b, "-o", str(tmp_path / "o"))
        assert res.exit_code == 1, res.output
        assert res.exception is None or isinstance(res.exception, SystemExit)
        loc = "" if message.startswith(str(bad)) else f"{bad}/"
        assert res.stderr == f"{loc}{message}\n"
        assert res.stdout == ""
        assert not (tmp_path / "o").exists()


def test_every_damaged_run_is_reported_at_once(runs, tmp_path):
    a, b = _copy(runs["star-fixed"], tmp_path, "a"), _copy(runs["star-float"], tmp_path, "b")
    _set_field(a, 4, "waypoint", "-1")
    _set_field(b, 9, "y", "abc")
    res = _compare(a, b)
    assert res.exit_code == 1
    assert res.stderr == (
        f"{a}/trace.csv:4: error: waypoint -1 is not a waypoint of the mission 'star', which has 6 (0 to 5, as "
        f"summary.json records).\n{b}/trace.csv:9: error: column 'y' holds 'abc', which is not a number.\n"
    )


def test_load_run_gives_typed_values(runs):
    from ugvhdl.sim.output import load_run

    fixed, flt = load_run(runs["double_loop-fixed"]), load_run(runs["double_loop-float"])
    assert fixed.samples == flt.samples == 30 and fixed.mission == "double_loop" and fixed.bit_true
    assert all(type(v) is int for c in fixed.raw_columns for v in fixed.data[c])
    assert all(type(v) is float for v in flt.data["in_x"]) and not flt.bit_true
    assert all(type(v) is int for v in flt.data["waypoint"])
    assert fixed.design_fingerprint == flt.design_fingerprint and fixed.sample_period == 0.1


def test_the_json_reader_tells_keys_and_strings_apart():
    from ugvhdl._read import JSONTextError, parse_json

    # the same key in sibling objects, brackets and quotes inside strings, deep but not too deep: all fine
    text = '{"a": {"max": 1}, "b": {"max": 2}, "s": "[{\\"k\\": 1, ", "n": ' + "[" * 31 + "]" * 31 + "}"
    assert parse_json(text)["s"] == '[{"k": 1, '
    assert parse_json('{"x": 1.' + "5" * 5000 + "}")["x"] == 1.5555555555555556  # a real number has no limit
    for text, line, message in (
        ('{"ab": 1,\n "a\\u0062": 2}', 2, 'the key "ab" is given twice in one object (first at line 1)'),
        ("[" * 33 + "]" * 33, 1, "the file nests objects and lists more than 32 deep"),
        ('{"a":\n[1, ' + "2" * 21 + "]}", 2, "a whole number of 21 digits"),
    ):
        with pytest.raises(JSONTextError) as info:
            parse_json(text)
        assert info.value.line == line and info.value.message.startswith(message), info.value.message
