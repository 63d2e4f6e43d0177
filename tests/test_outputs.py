"""Output folders (ugvhdl/_files.py and the commands that write them): nothing of the user's is lost, nothing is
left half-written, no temporary folder is left behind (issue 11, items 1-6)."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from ugvhdl import _files
from ugvhdl._files import MANIFEST, OutputError, atomic_dir, remove_stale
from ugvhdl.cli import cli

ROOT = Path(__file__).resolve().parent.parent
RC_TRUCK = ROOT / "designs" / "rc_truck.yaml"
SIM = ["simulate", str(RC_TRUCK), "-b", "fixed", "--time-limit", "1", "--no-plots"]


def run(*args: str):
    return CliRunner().invoke(cli, list(args))


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes (hidden ones too)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def temporaries(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(".") and "ugvhdl" in p.name)


def build(out: Path, *extra: str):
    return run("build", str(RC_TRUCK), "--no-synth", "-o", str(out), *extra)


# -- item 1: only an earlier output of ugvhdl is replaced ------------------------------------------------------------


def test_a_folder_with_the_users_files_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    r = build(out)
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {out} already exists and was not written by ugvhdl (it has no .ugvhdl-output.json); replacing it "
        "would delete what it holds. Choose another folder, or give --force to replace it.\n"
    )
    assert snapshot(out) == {"notes.txt": b"my notes"}
    assert temporaries(tmp_path) == []


def test_a_file_added_to_an_output_is_refused_force_replaces(tmp_path):
    out = tmp_path / "b"
    assert build(out).exit_code == 0
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest == {"ugvhdl_output": 1, "command": "build", "files": ["design.json", "rc_truck.v"]}
    assert build(out).exit_code == 0  # an earlier output alone is replaced
    (out / "keep.txt").write_text("x")
    (out / "sub").mkdir()
    (out / "sub" / "more.txt").write_text("y")
    r = build(out)
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {out} holds keep.txt, sub/, which ugvhdl did not write; replacing the folder would delete them. "
        "Move them away, choose another folder, or give --force to replace it.\n"
    )
    assert (out / "keep.txt").read_text() == "x"
    r = build(out, "--force")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "design.json", "rc_truck.v"]


def test_an_empty_folder_is_filled_and_builds_stay_byte_identical(tmp_path):
    (tmp_path / "a").mkdir()
    assert build(tmp_path / "a").exit_code == 0
    assert build(tmp_path / "b").exit_code == 0
    assert snapshot(tmp_path / "a") == snapshot(tmp_path / "b")


def test_the_folder_of_the_design_is_refused_even_with_force(tmp_path):
    proj = tmp_path / "designs"
    proj.mkdir()
    design = proj / "rc.yaml"
    design.write_text(RC_TRUCK.read_text())
    for extra in ((), ("--force",)):
        r = run("build", str(design), "--no-synth", "-o", str(proj), *extra)
        assert r.exit_code == 1
        assert r.stderr == (
            f"Error: {proj} cannot be the output folder: it contains {design}, which this command reads, and "
            "replacing the folder would delete it; name another folder (--force does not override this).\n"
        )
    assert snapshot(proj) == {"rc.yaml": RC_TRUCK.read_bytes()}
    r = run("wordlength", str(design), "--out", str(proj), "--no-synth", "--no-amaranth", "--workers", "1")
    assert r.exit_code == 1
    assert f"Error: {proj} cannot be the output folder: it contains {design}" in r.stderr
    assert snapshot(proj) == {"rc.yaml": RC_TRUCK.read_bytes()}


def test_compare_never_replaces_a_run_it_compares_and_its_output_nests_in_a_run(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run(*SIM, "-o", str(a)).exit_code == 3  # 3: mission not completed in 1 s
    assert run(*SIM, "-o", str(b)).exit_code == 3
    before = snapshot(a)
    r = run("compare", str(a), str(b), "-o", str(a), "--force")
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {a} cannot be the output folder: it is {a}, which this command reads, and replacing the folder "
        "would delete it; name another folder (--force does not override this).\n"
    )
    assert snapshot(a) == before
    r = run("compare", str(a), str(b))  # writes b/compare, an output inside an output
    assert r.exit_code == 0, r.output
    assert (b / "compare" / "compare.json").is_file()
    assert run(*SIM, "-o", str(b)).exit_code == 3  # b holds only outputs of ugvhdl: replaced
    assert not (b / "compare").exists()


# -- item 2: a VCD inside the output folder --------------------------------------------------------------------------


def test_a_vcd_inside_the_output_folder_lands_in_the_new_folder(tmp_path):
    out = tmp_path / "out"
    for _ in range(2):  # into a new folder, then replacing the earlier output
        r = run(
            "simulate", str(RC_TRUCK), "-b", "amaranth", "--time-limit", "0.2", "--no-plots",
            "--vcd", str(out / "waves" / "w.vcd"), "-o", str(out),
        )  # fmt: skip
        assert r.exit_code == 3, r.output
        assert "$enddefinitions" in (out / "waves" / "w.vcd").read_text()
        assert "waves/w.vcd" in json.loads((out / MANIFEST).read_text())["files"]
    assert temporaries(tmp_path) == []


def test_a_vcd_elsewhere_still_works_and_never_overwrites_the_design(tmp_path):
    vcd = tmp_path / "elsewhere" / "w.vcd"
    args = ["simulate", str(RC_TRUCK), "-b", "amaranth", "--time-limit", "0.2", "--no-plots"]
    r = run(*args, "--vcd", str(vcd), "-o", str(tmp_path / "out"))
    assert r.exit_code == 3, r.output
    assert vcd.stat().st_size > 0
    r = run(*args, "--vcd", str(RC_TRUCK), "-o", str(tmp_path / "out2"))
    assert r.exit_code == 2
    assert r.stderr.endswith(
        f"Error: Invalid value for --vcd: cannot write {RC_TRUCK}: this command reads that file.\n"
    )
    assert not (tmp_path / "out2").exists()


# -- item 3: -o . and -o .., and a failing rename ---------------------------------------------------------------------


def test_the_current_folder_and_its_ancestors_are_refused(tmp_path, monkeypatch):
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    for out, why in ((".", "it is the current folder"), ("..", "it contains the current folder")):
        r = build(Path(out), "--force")
        assert r.exit_code == 1
        assert r.stderr == (
            f"Error: {out} cannot be the output folder: {why}, and replacing the folder would delete it; "
            "name another folder (--force does not override this).\n"
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here"]
    assert list(here.iterdir()) == []


def test_a_failing_swap_removes_its_temporary_folder_and_keeps_the_old_output(tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert build(out).exit_code == 0
    before = snapshot(out)
    real = os.rename

    def busy(src, dst, *a, **kw):
        if os.path.abspath(src) == str(out):
            raise OSError(errno.EBUSY, "Device or resource busy", str(src))
        return real(src, dst, *a, **kw)

    monkeypatch.setattr(os, "rename", busy)
    r = build(out)
    assert r.exit_code == 1
    assert r.stderr == f"Error: cannot replace the output folder {out}: Device or resource busy.\n"
    assert snapshot(out) == before
    assert temporaries(tmp_path) == []


# -- item 4: SIGTERM, SIGKILL and stale temporary folders ------------------------------------------------------------


def _start_long_run(out: Path) -> subprocess.Popen:
    """A whole amaranth mission (minutes) through ``python -m ugvhdl``, once its temporary folder exists."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen(
        [sys.executable, "-m", "ugvhdl", "simulate", str(RC_TRUCK), "-b", "amaranth", "--no-plots", "-o", str(out)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not temporaries(out.parent):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, "no temporary folder appeared"
        time.sleep(0.05)
    time.sleep(0.3)  # inside the simulation now
    return p


def test_sigterm_cleans_up_and_exits_143_without_traceback(tmp_path):
    out = tmp_path / "out"
    p = _start_long_run(out)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 143
    assert stderr == "ugvhdl: terminated by SIGTERM; the command's output was not written.\n"
    assert stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_after_sigkill_the_next_run_removes_the_stale_folder_and_nothing_else(tmp_path):
    p = _start_long_run(tmp_path / "out")
    p.kill()
    p.wait()
    (stale,) = temporaries(tmp_path)
    assert stale.startswith(f".out.ugvhdl-{p.pid}-")
    users = [tmp_path / ".mine.tmp", tmp_path / f".x.ugvhdl-{p.pid}-0123abcd.tmp"]  # the second has no marker
    for u in users:
        u.mkdir()
        (u / "data").write_text("keep")
    alive = tmp_path / f".y.ugvhdl-{os.getpid()}-0123abcd.tmp"  # marked, but its run is alive
    alive.mkdir()
    (alive / ".ugvhdl-partial.json").write_text(json.dumps({"host": os.uname().nodename, "pid": os.getpid()}))
    assert run(*SIM, "-o", str(tmp_path / "other")).exit_code == 3
    assert not (tmp_path / stale).exists()
    assert all((u / "data").read_text() == "keep" for u in users)
    assert alive.is_dir()


def test_ctrl_c_removes_the_temporary_folder_and_exits_130(tmp_path, monkeypatch):
    import ugvhdl.sim

    def interrupted(*a, **kw):
        assert temporaries(tmp_path)
        raise KeyboardInterrupt

    monkeypatch.setattr(ugvhdl.sim, "run_mission", interrupted)
    r = run(*SIM, "-o", str(tmp_path / "out"))
    assert r.exit_code == 130
    assert r.stderr == "ugvhdl: interrupted; the command's output was not written.\n"
    assert list(tmp_path.iterdir()) == []


def test_remove_stale_needs_pattern_marker_host_and_a_dead_pid(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = os.uname().nodename

    def folder(name: str, marker: dict | None) -> Path:
        f = tmp_path / name
        f.mkdir()
        if marker is not None:
            (f / ".ugvhdl-partial.json").write_text(json.dumps(marker))
        return f

    stale = folder(f".o.ugvhdl-{dead.pid}-00000000.tmp", {"host": host, "pid": dead.pid})
    keep = [
        folder(f".o.ugvhdl-{dead.pid}-00000001.tmp", {"host": "elsewhere", "pid": dead.pid}),
        folder(f".o.ugvhdl-{dead.pid}-00000002.tmp", {"host": host, "pid": dead.pid + 1}),
        folder(f".o.ugvhdl-{dead.pid}-00000003.tmp", None),
        folder(f"o.ugvhdl-{dead.pid}-00000004.tmp", {"host": host, "pid": dead.pid}),
        folder(".o.12345.tmp", {"host": host, "pid": dead.pid}),
    ]
    assert remove_stale(tmp_path) == [stale]
    assert all(k.is_dir() for k in keep)


# -- item 5: runs into one folder at once ----------------------------------------------------------------------------


def _racer(out: str, ident: int, barrier, results) -> None:
    try:
        with atomic_dir(Path(out), command="race") as tmp:
            for name in ("a.txt", "b.txt", "sub/c.txt"):
                (tmp / name).parent.mkdir(exist_ok=True)
                (tmp / name).write_text(f"{ident}\n" * 1000)
            barrier.wait()  # every run swaps its folder in at the same moment
        results.put((ident, "ok"))
    except OutputError as exc:
        results.put((ident, f"refused: {exc}"))
    except BaseException as exc:  # any other exception is what this test looks for
        results.put((ident, f"{type(exc).__name__}: {exc}"))


def test_many_runs_into_one_folder_at_once_leave_one_complete_output(tmp_path):
    n = 40
    ctx = multiprocessing.get_context("fork")
    barrier, results = ctx.Barrier(n), ctx.Queue()
    out = tmp_path / "out"
    procs = [ctx.Process(target=_racer, args=(str(out), i, barrier, results)) for i in range(n)]
    for p in procs:
        p.start()
    outcomes = dict(results.get(timeout=120) for _ in procs)
    for p in procs:
        p.join(timeout=60)
    assert outcomes == dict.fromkeys(range(n), "ok")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder, no lock file
    files = snapshot(out)
    assert sorted(files) == [MANIFEST, "a.txt", "b.txt", "sub/c.txt"]
    assert len({files[k] for k in ("a.txt", "b.txt", "sub/c.txt")}) == 1  # all three from one run


# -- item 6: file-system errors, names too long ------------------------------------------------------------------------


def test_an_output_below_a_file_is_a_clear_error(tmp_path):
    (tmp_path / "afile").write_text("x")
    r = build(tmp_path / "afile" / "sub")
    assert r.exit_code == 1
    assert (
        r.stderr == f"Error: cannot write {tmp_path / 'afile' / 'sub'}: {tmp_path / 'afile'} is a file, not a folder.\n"
    )
    assert (tmp_path / "afile").read_text() == "x"


def test_a_read_only_parent_is_a_clear_error(tmp_path, monkeypatch):
    real = os.mkdir
    parent = tmp_path / "ro"
    parent.mkdir()

    def read_only(path, *a, **kw):  # root ignores chmod, so the file system's answer is played here
        if os.path.dirname(os.path.abspath(path)) == str(parent):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, *a, **kw)

    monkeypatch.setattr(os, "mkdir", read_only)
    r = build(parent / "out")
    assert r.exit_code == 1
    assert r.stderr == f"Error: cannot write the output folder {parent / 'out'}: Permission denied.\n"
    assert list(parent.iterdir()) == []


def test_a_full_disk_is_a_clear_error_and_the_previous_output_stays(tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert build(out).exit_code == 0
    before = snapshot(out)
    real = Path.write_text

    def full(self, *a, **kw):
        if self.name == "design.json":
            raise OSError(errno.ENOSPC, "No space left on device")  # as write() raises it: no file name
        return real(self, *a, **kw)

    monkeypatch.setattr(Path, "write_text", full)
    r = build(out)
    assert r.exit_code == 1
    assert r.stderr == f"Error: cannot write the output folder {out}: No space left on device.\n"
    assert snapshot(out) == before
    assert temporaries(tmp_path) == []


def test_a_name_too_long_is_refused_before_any_work(tmp_path):
    out = tmp_path / ("x" * 300)
    r = build(out)
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: cannot write {out}: the name 'xxxxxxxxxxxxxxxxxxxxxxxx...' has 300 bytes; a file name may have at "
        "most 255.\n"
    )
    assert list(tmp_path.iterdir()) == []


def test_a_file_name_too_long_inside_the_output_names_the_output_path(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(OutputError) as exc, atomic_dir(out, command="test") as tmp:
        (tmp / ("y" * 300 + ".v")).write_text("module")
    assert str(exc.value) == f"cannot write {out / ('y' * 300 + '.v')}: File name too long."
    assert list(tmp_path.iterdir()) == [out] and list(out.iterdir()) == []


def test_a_design_name_that_cannot_be_a_file_name_is_a_check_error(tmp_path):
    text = RC_TRUCK.read_text()
    assert "\nname: rc_truck\n" in text
    path = tmp_path / "long.yaml"
    path.write_text(text.replace("\nname: rc_truck\n", "\nname: " + "a" * 300 + "\n"))
    line = text.splitlines().index("name: rc_truck") + 1
    r = run("check", str(path))
    assert r.exit_code == 1
    assert r.stderr == (
        f"{path}:{line}:7: error: 'name' has 300 characters, but it becomes part of file names (build/NAME/NAME.v), "
        "so it may have at most 64.\n1 error found.\n"
    )
    path.write_text(text.replace("\nname: rc_truck\n", "\nname: ../x\n"))
    r = run("check", str(path))
    assert r.exit_code == 1
    assert "error: 'name' must be a name (letters, digits and '_', not starting with a digit)" in r.stderr


def test_output_folders_get_the_users_permissions_not_mkdtemps_0700(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    assert build(tmp_path / "out").exit_code == 0
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o777 & ~umask


def test_write_atomic_refuses_a_folder_and_errors_name_the_file(tmp_path):
    with pytest.raises(OutputError, match=f"^cannot write {tmp_path}: it is a folder.$"):
        _files.write_atomic(tmp_path, "x")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        _files.write_atomic(tmp_path / "f" / "g.vcd", "x")


def test_a_mission_name_too_long_for_a_folder_name_is_a_check_error(tmp_path):
    text = RC_TRUCK.read_text()
    assert "\n  star:\n" in text
    path = tmp_path / "long.yaml"
    path.write_text(text.replace("\n  star:\n", "\n  " + "s" * 65 + ":\n"))
    line = text.splitlines().index("  star:") + 1
    r = run("check", str(path))
    assert r.exit_code == 1
    assert r.stderr == (
        f"{path}:{line}:3: error: the mission name '{'s' * 24}...' has 65 characters, but it becomes part of file "
        "names (build/sim/DESIGN-MISSION-BACKEND), so it may have at most 64.\n1 error found.\n"
    )


def test_a_vcd_below_a_file_and_a_symlinked_output_are_refused_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    args = ["simulate", str(RC_TRUCK), "-b", "amaranth", "--time-limit", "0.2", "--no-plots"]
    r = run(*args, "--vcd", str(tmp_path / "afile" / "w.vcd"), "-o", str(tmp_path / "out"))
    assert r.exit_code == 2
    assert r.stderr.endswith(
        f"Error: Invalid value for --vcd: cannot write {tmp_path / 'afile' / 'w.vcd'}: {tmp_path / 'afile'} is a "
        "file, not a folder.\n"
    )
    target = tmp_path / "target"
    target.mkdir()
    (target / "data").write_text("keep")
    (tmp_path / "link").symlink_to(target)
    r = build(tmp_path / "link")
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {tmp_path / 'link'} is a symbolic link, which ugvhdl never writes; replacing it would remove the "
        "link. Choose another folder, or give --force to replace it.\n"
    )
    assert build(tmp_path / "link", "--force").exit_code == 0
    assert (target / "data").read_text() == "keep"  # --force replaced the link, not what it points to
    assert (tmp_path / "link").is_dir() and not (tmp_path / "link").is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "link", "target"]


def test_simulate_reports_hardware_that_disagrees_with_the_bit_true_model(tmp_path, monkeypatch):
    from ugvhdl.sim.loop import MissionRun

    summary = MissionRun.summary

    def disagreeing(self):
        s = summary(self)
        bad = {"sample": 7, "column": "out_steering", "hardware": 5, "model": 6}
        return {**s, "bit_true_check": {"samples": s["samples"], "agree": False, "first_divergence": bad}}

    monkeypatch.setattr(MissionRun, "summary", disagreeing)
    r = run(*SIM, "-o", str(tmp_path / "o"))
    assert r.exit_code == 4
    assert r.stderr == (
        "error: the fixed hardware and the bit-true model disagree from sample 7 on: out_steering is 5 in the "
        "hardware and 6 in the model; this is a bug in ugvhdl (summary.json records it).\n"
    )


def test_a_signal_during_the_swap_waits_for_its_end_even_when_another_thread_receives_it():
    import os
    import signal
    import threading
    import time

    from ugvhdl import _files

    done, go = [], threading.Event()

    def sender() -> None:  # a thread started before the swap, as a pool's or a progress line's is
        go.wait()
        os.kill(os.getpid(), signal.SIGINT)

    t = threading.Thread(target=sender)
    t.start()
    with pytest.raises(KeyboardInterrupt):
        with _files._signals_deferred():
            go.set()
            t.join()
            time.sleep(0.05)  # the handler would run here, in the middle of the renames
            done.append("renames finished")
    assert done == ["renames finished"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# -- issue 22, items 1-2: no output replaces a file the command reads, however it is named ---------------------------

#: designs/lib/bearing.yaml one `use:` deeper: the design reads lib/bearing.yaml, which reads lib/deep/bearing.yaml.
WRAP = """\
ugvhdl: 1
subsystem: bearing_wrap
params: {fmt: , iterations: 16, width: 24}
inputs: [xs, ys, x, y]
outputs: {out: inner}
blocks:
  - name: inner
    use: deep/bearing.yaml
    inputs: {xs: xs, ys: ys, x: x, y: y}
    params: {fmt: $fmt, iterations: $iterations, width: $width}
"""
PINS = "clock: {pin: C13, frequency: 100e6}\nuart: {tx: A3, rx: B3}\n"


@pytest.fixture
def project(tmp_path, monkeypatch) -> Path:
    """rc_truck_expr.yaml as proj/design.yaml, its bearing two `use:` deep; the current folder is tmp_path."""
    proj = tmp_path / "proj"
    (proj / "lib" / "deep").mkdir(parents=True)
    (proj / "design.yaml").write_text((ROOT / "designs" / "rc_truck_expr.yaml").read_text())
    (proj / "lib" / "bearing.yaml").write_text(WRAP)
    (proj / "lib" / "deep" / "bearing.yaml").write_text((ROOT / "designs" / "lib" / "bearing.yaml").read_text())
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("UGVHDL_AUTOPILOT_PINS", raising=False)
    return proj


def test_a_vcd_never_replaces_a_subsystem_file_under_any_spelling(project, tmp_path):
    deep = project / "lib" / "deep" / "bearing.yaml"
    before = snapshot(project)
    (tmp_path / "link.yaml").symlink_to(deep)
    os.link(deep, tmp_path / "hard.yaml")
    args = ["simulate", "proj/design.yaml", "-b", "amaranth", "--time-limit", "0.2", "--no-plots", "-o", "out"]
    for vcd in ("proj/lib/deep/bearing.yaml", "proj/lib/../lib/deep/./bearing.yaml", "link.yaml", "hard.yaml"):
        r = run(*args, "--vcd", vcd)
        assert r.exit_code == 2, r.output
        shown = Path(vcd)  # as click's path names it: "./" dropped, ".." kept
        assert r.stderr.endswith(
            f"Error: Invalid value for --vcd: cannot write {shown}: this command reads that file.\n"
        )
    assert snapshot(project) == before
    assert not (tmp_path / "out").exists()
    r = run(*args, "--vcd", "w.vcd")  # the design runs: the refusals were not of a broken design
    assert r.exit_code == 3, r.output
    assert "$enddefinitions" in (tmp_path / "w.vcd").read_text()


@pytest.mark.parametrize("command", ["simulate", "build", "montecarlo", "wordlength", "hil", "compare"])
def test_no_command_replaces_the_folder_of_a_subsystem_file_two_uses_deep(project, tmp_path, command):
    design = "proj/design.yaml"
    if command == "compare":
        for o in ("a", "b"):
            assert run("simulate", design, "-b", "fixed", "--time-limit", "0.3", "--no-plots", "-o", o).exit_code == 3
    args = {
        "simulate": ["simulate", design, "-b", "fixed", "--time-limit", "0.3"],
        "build": ["build", design, "--no-synth"],
        "montecarlo": ["montecarlo", design, "-n", "2", "--time-limit", "0.3"],
        "wordlength": ["wordlength", design, "--no-synth", "--no-amaranth", "--workers", "1"],
        "hil": ["hil", design, "--simulate", "--time-limit", "0.3"],
        "compare": ["compare", "a", "b", "--design", "proj/./design.yaml"],
    }[command]
    before = snapshot(project)
    r = run(*args, "-o", "proj/lib/deep", "--force")
    assert r.exit_code == 1, r.output
    assert r.stderr == (
        "Error: proj/lib/deep cannot be the output folder: it contains proj/lib/deep/bearing.yaml, which this "
        "command reads, and replacing the folder would delete it; name another folder (--force does not override "
        "this).\n"
    )
    assert snapshot(project) == before
    assert temporaries(project / "lib") == []


@pytest.mark.parametrize("how", ["environment", "option"])
@pytest.mark.parametrize("command", ["build", "hil"])
def test_the_pin_file_is_never_replaced_whether_named_by_option_or_environment(tmp_path, monkeypatch, how, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "P").mkdir()
    (tmp_path / "P" / "pins.yaml").write_text(PINS)
    pins = "P/../P/pins.yaml"
    if how == "environment":
        monkeypatch.setenv("UGVHDL_AUTOPILOT_PINS", pins)
        extra = []
    else:
        monkeypatch.delenv("UGVHDL_AUTOPILOT_PINS", raising=False)
        extra = ["--pins", pins]
    args = ["build", "--no-synth"] if command == "build" else ["hil", "--simulate", "--time-limit", "0.3"]
    r = run(args[0], str(RC_TRUCK), *args[1:], "--board", "ugv_autopilot", *extra, "-o", "P", "--force")
    assert r.exit_code == 1, r.output
    assert r.stderr == (
        f"Error: P cannot be the output folder: it contains {pins}, which this command reads, and replacing the "
        "folder would delete it; name another folder (--force does not override this).\n"
    )
    assert snapshot(tmp_path / "P") == {"pins.yaml": PINS.encode()}
    assert temporaries(tmp_path) == []


def test_atomic_dir_refuses_what_was_read_while_recording_and_only_then(tmp_path):
    from ugvhdl._read import read_input_file, recording_inputs

    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "f.yaml").write_text("x")
    with recording_inputs():
        read_input_file(tmp_path / "in" / "f.yaml")
        with pytest.raises(OutputError) as exc, atomic_dir(tmp_path / "in", command="test", force=True):
            pass
        assert str(exc.value) == (
            f"{tmp_path / 'in'} cannot be the output folder: it contains {tmp_path / 'in' / 'f.yaml'}, which this "
            "command reads, and replacing the folder would delete it; name another folder (--force does not "
            "override this)."
        )
        with pytest.raises(OutputError) as exc:
            _files.write_atomic(tmp_path / "in" / "f.yaml", "y")
        assert str(exc.value) == f"cannot write {tmp_path / 'in' / 'f.yaml'}: this command reads that file."
    with atomic_dir(tmp_path / "in", command="test", force=True) as tmp:  # nothing recorded outside the block
        (tmp / "g").write_text("y")
    assert sorted(p.name for p in (tmp_path / "in").iterdir()) == [MANIFEST, "g"]
