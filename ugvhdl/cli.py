"""The ``ugvhdl`` command line.

Every user mistake (in a design file or on the command line) ends with a message and exit code 1 or 2,
never a traceback; a traceback means a bug in ugvhdl.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from click.core import ParameterSource

from . import __version__
from . import _options as opt
from ._backends import BACKEND_NAMES, backend_help
from ._progress import StatusLine, bar
from ._properties import DEFAULT_DEPTH, PROPERTIES
from .errors import DesignError, DesignErrors, DesignNote, DesignWarning
from .limits import ARCHITECTURES

if TYPE_CHECKING:
    from .ir import Graph


def _fail(errors: DesignErrors) -> None:
    for e in errors.errors:
        click.echo(str(e), err=True)
    n = len(errors.errors)
    click.echo(f"{n} error{'s' if n != 1 else ''} found.", err=True)
    raise SystemExit(1)


def _load(path: str):
    from .spec import load_design

    try:
        return load_design(path)
    except DesignErrors as exc:
        _fail(exc)


def _graph(
    design,
    mission: str | None,
    board: str | None = None,
    pins: str | None = None,
    clock_hz=None,
    targets: tuple[str, ...] | None = None,
    architecture: str | None = None,
):
    """The controller graph of ``mission``; with ``board``, as that board's build makes it (its family, speed
    grade and core clock: ``ugvhdl.back.board_build.board_graph``), else scheduled for ``targets`` (the
    default targets if None)."""
    from .ir import build_graph

    try:
        if board is None:
            graph = build_graph(design, mission, targets=targets, architecture=architecture)
        else:
            from .back.board_build import board_graph

            try:
                graph = board_graph(design, mission, board, pins=pins, clock_hz=clock_hz, architecture=architecture)
            except (DesignError, DesignErrors):
                raise
            except ValueError as exc:
                raise click.BadParameter(str(exc), param_hint="--clock-hz") from None
    except DesignErrors as exc:
        _fail(exc)
    except DesignError as exc:
        _fail(DesignErrors([exc]))
    for w in _new_remarks(graph, DesignWarning):
        click.echo(str(w), err=True)
    return graph


def _new_remarks(graph, kind: type[DesignWarning]) -> list[DesignWarning]:
    """The graph's warnings (or notes) not yet shown by this command: a command that builds the graph of
    every mission shows each once."""
    shown = click.get_current_context().meta.setdefault(f"ugvhdl.shown.{kind.KIND}", set())
    new = [r for r in graph.remarks if type(r) is kind and r not in shown]
    shown.update(new)
    return new


@contextlib.contextmanager
def _tool_errors() -> Iterator[None]:
    """A failing external tool (yosys) ends the command with its message, not a traceback."""
    from .back.pnr import PlaceRouteError
    from .back.synth import SynthesisError

    try:
        yield
    except SynthesisError as exc:
        raise click.ClickException(f"synthesis failed: {exc}") from None
    except PlaceRouteError as exc:
        raise click.ClickException(f"place and route failed: {exc}") from None


@contextlib.contextmanager
def _output(folder: Path, command: str, force: bool, reads: tuple[str | Path | None, ...] = ()) -> Iterator[Path]:
    """The one way a command writes its output folder (see ugvhdl/_files.py): a folder that holds anything but
    an earlier output is not replaced without --force, nor one that holds a file the command read (``reads``: the
    folders it reads; the files are recorded as they are read), and a file-system error ends the command with a
    message that names the path (exit 1), the previous output left as it was."""
    from ._files import OutputError, atomic_dir

    try:
        with atomic_dir(folder, command=command, force=force, inputs=[p for p in reads if p is not None]) as tmp:
            yield tmp
    except OutputError as exc:
        raise click.ClickException(str(exc)) from None


def _check_output(folder: Path, force: bool) -> None:
    """Refuse an output folder that ``_output`` would refuse, before a long preparation (touches nothing)."""
    from ._files import OutputError, check_folder_target

    try:
        check_folder_target(folder, force)
    except OutputError as exc:
        raise click.ClickException(str(exc)) from None


_force = click.option(
    "--force", is_flag=True, help="Replace OUT even if it holds files that ugvhdl did not write (they are deleted)."
)


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that everything a Ctrl-C cleans up is cleaned up too."""


_MAIN_PID = os.getpid()


_SIGTERM_SEEN = False


def _interrupted_code() -> int:
    """The exit code of an interrupted command: 143 after SIGTERM, 130 after Ctrl-C, also where the command
    caught the interruption to write what it had (montecarlo, wordlength)."""
    _silence_unused_hardware()
    return 143 if _SIGTERM_SEEN else 130


def _on_sigterm(signum: int, frame: object) -> None:
    global _SIGTERM_SEEN
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process at once
    _SIGTERM_SEEN = True
    if os.getpid() != _MAIN_PID:  # a forked child: die as it would have without us
        os.kill(os.getpid(), signal.SIGTERM)
        return
    raise _Terminated()


def _silence_unused_hardware() -> None:
    """An interrupted command may have built hardware it never elaborated; Amaranth would warn of every such
    object when it is collected at exit, after our message."""
    import warnings

    from amaranth.hdl import UnusedElaboratable

    warnings.filterwarnings("ignore", category=UnusedElaboratable)


class _Cli(click.Group):
    """The group: an interrupted command (Ctrl-C, or SIGTERM from ``timeout`` or a service manager) ends with a
    message and exit code 130 or 143, after its temporary output is removed, instead of click's "Aborted!". Every
    input file a command reads is recorded, so that none of its outputs replaces one."""

    def invoke(self, ctx: click.Context):
        from ._read import recording_inputs

        try:
            with recording_inputs():  # no output may replace a file the command read (ugvhdl/_files.py)
                return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            term = isinstance(exc, _Terminated)
            _silence_unused_hardware()
            how = "terminated by SIGTERM" if term else "interrupted"
            click.echo(f"ugvhdl: {how}; the command's output was not written.", err=True)
            raise SystemExit(143 if term else 130) from None


def _bit_true_verdict(summary: dict, what: str, meaning: str) -> None:
    """Exit 4 when the hardware and the bit-true model run beside it disagreed on a sample (summary.json keeps
    the first divergence): the outputs are written, but the run does not stand for the design."""
    check = summary.get("bit_true_check")
    if check is not None and not check["agree"]:
        d = check["first_divergence"]
        where = f" in run {d['run']}" if "run" in d else ""  # a campaign's
        click.echo(
            f"error: {what} and the bit-true model disagree{where} from sample {d['sample']} on: {d['column']} is "
            f"{d['hardware']} in the hardware and {d['model']} in the model; {meaning} (summary.json records it).",
            err=True,
        )
        raise SystemExit(4)


class _Progress:
    """The mission's status line on a terminal; silent in logs (CI), where only the result line is printed."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.status = StatusLine()

    def __call__(self, reached: int, total: int, t: float) -> None:
        self.status.show(f"{self.label} {bar(reached, total, 24)} waypoint {reached}/{total}, t = {t:7.1f} s")

    def close(self) -> None:
        self.status.close()


def _say():
    """Step messages of a long command, on a terminal only."""
    tty = sys.stderr is not None and sys.stderr.isatty()  # None: started with stderr closed
    return (lambda msg: click.echo(f"  {msg} ...", err=True)) if tty else None


@click.group(cls=_Cli, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ugvhdl")
def cli() -> None:
    """ugvhdl: a YAML controller design for an unmanned ground vehicle, compiled to verified fixed-point
    FPGA hardware.

    \b
    Typical flow:
      ugvhdl check designs/rc_truck.yaml
      ugvhdl simulate designs/rc_truck.yaml --mission star --backend float
      ugvhdl simulate designs/rc_truck.yaml --mission star --backend amaranth --vcd star.vcd
      ugvhdl compare build/sim/rc_truck-star-float build/sim/rc_truck-star-amaranth
      ugvhdl build designs/rc_truck.yaml --board xup_v2p
      ugvhdl prove designs/rc_truck.yaml
      ugvhdl hil designs/rc_truck.yaml --mission star --port /dev/ttyUSB0
    """


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
def check(design: str) -> None:
    """Validate DESIGN: its structure, every connection and every format, for every mission.

    Prints every mistake as FILE:LINE:COL: error: MESSAGE and exits with 1, or prints a summary and exits 0.
    Warnings (FILE:LINE:COL: warning: MESSAGE, such as a constant that quantises to 0) do not change the exit
    code; notes after the summary say what a gain given per second became per sample.
    """
    d = _load(design)
    lines = []
    notes = []
    for name in d.missions:
        g = _graph(d, name)
        lines.append(f"  mission {name}: {len(d.missions[name].x)} waypoints")
        notes += _new_remarks(g, DesignNote)
    click.echo(
        f"{design}: ok: {len(d.blocks)} blocks, static latency {g.cycles_to_done} cycles from start to done "
        f"({g.cycles_to_done / d.clock_hz * 1e9:.0f} ns at {d.clock_hz / 1e6:g} MHz)"
    )
    slower = [
        f"{b.name} 1/{b.rate.every}" + (f" (phase {b.rate.phase})" if b.rate.phase else "")
        for b in d.blocks
        if b.rate.multirate
    ]
    if slower:
        click.echo(f"  rates: every sample but {', '.join(slower)}")
    for line in lines:
        click.echo(line)
    for line in d.vehicle.summary() if d.vehicle is not None else []:
        click.echo(f"  {line}")
    for note in notes:
        click.echo(str(note))


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
@click.option("--mission", "-m", help="Mission to fly (default: the design's first).")
@click.option(
    "--backend",
    "-b",
    type=click.Choice(BACKEND_NAMES),
    default="float",
    show_default=True,
    help=backend_help(),
)
@click.option("--out", "-o", type=opt.OUT_DIR, help="Output folder [build/sim/DESIGN-MISSION-BACKEND].")
@click.option(
    "--vcd", type=click.Path(dir_okay=False), help="Write the waveform of every simulated cycle (amaranth, verilator)."
)
@click.option("--time-limit", type=opt.TIME_LIMIT, help="Give up after this much simulated time (s) [from the design].")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option(
    "--replay",
    type=click.Path(dir_okay=False),
    help="Play this replay file open loop (no truck): the core's inputs per sample, as prove writes them.",
)
@_force
def simulate(
    design: str,
    mission: str | None,
    backend: str,
    out: str | None,
    vcd: str | None,
    time_limit: float | None,
    no_plots: bool,
    replay: str | None,
    force: bool,
) -> None:
    """Fly a mission in closed loop: the truck model against the controller on one backend.

    Writes OUT/trace.csv (one row per sample: plant state, controller inputs, outputs and state registers, raw
    integers for the bit-true backends), OUT/summary.json and plots of the path and the speed. A --vcd path inside
    OUT is written into the new OUT.

    With --replay FILE the inputs of each sample come from FILE (docs/prove.md: a counterexample of prove), with
    no truck and no plots, into OUT [build/sim/DESIGN-replay-BACKEND].

    The design's assertions ('assert:') are checked on every sample of the bit-true backends; one that fails
    is reported at its line with its sample. Exits with 3 when the mission is not completed or an assertion
    failed, 1 for a mistake in the design or the replay file.
    """
    import json

    from ._files import MANIFEST, OutputError, check_file_target, write_atomic
    from .sim import get_backend, run_mission, write_run
    from .sim.output import trace_csv
    from .sim.replay import replay_summary, run_replay
    from .sim.verilator import VerilatorError

    d = _load(design)
    g = _graph(d, mission)
    if vcd is not None and not get_backend(backend).supports_vcd:
        raise click.BadParameter(
            f"the '{backend}' backend simulates no clock cycles; use amaranth.", param_hint="--vcd"
        )
    samples = _replay_samples(g, replay) if replay is not None else None
    name = g.mission.name if replay is None else "replay"
    folder = Path(out) if out else Path("build") / "sim" / f"{d.name}-{name}-{backend}"
    vcd_in = None  # the VCD's place inside the output folder, if it is there
    if vcd is not None:
        real_vcd, real_folder = Path(os.path.realpath(vcd)), Path(os.path.realpath(folder))
        if real_vcd == real_folder:
            raise click.BadParameter(f"'{vcd}' is the output folder itself; name a file.", param_hint="--vcd")
        if real_folder in real_vcd.parents:
            vcd_in = real_vcd.relative_to(real_folder)
            if vcd_in.as_posix() == MANIFEST:
                raise click.BadParameter(
                    f"'{vcd}' is the output folder's manifest; name another file.", param_hint="--vcd"
                )
        else:
            try:
                check_file_target(Path(vcd))
            except OutputError as exc:
                raise click.BadParameter(str(exc), param_hint="--vcd") from None
    progress = _Progress(f"{g.mission.name} [{backend}]")
    with _output(folder, "simulate", force, reads=(replay,)) as tmp:
        tmp_vcd = None if vcd is None else tmp / ".ugvhdl-wave.vcd"  # moved into place after the run's files
        try:
            if samples is None:
                run = run_mission(g, backend, time_limit=time_limit, vcd=tmp_vcd, progress=progress)
            else:
                run = run_replay(g, backend, samples, vcd=tmp_vcd)
        except VerilatorError as exc:
            raise click.ClickException(f"the Verilog could not be compiled or run: {exc}") from None
        finally:
            progress.close()
        if samples is None:
            write_run(run, tmp, plots=not no_plots)
        else:
            (tmp / "trace.csv").write_text(trace_csv(run))
            (tmp / "summary.json").write_text(json.dumps(replay_summary(run, Path(replay).name), indent=2) + "\n")
        if tmp_vcd is not None and vcd_in is None:
            write_atomic(Path(vcd), tmp_vcd.read_bytes())
            tmp_vcd.unlink()
        elif tmp_vcd is not None:
            if os.path.lexists(tmp / vcd_in):  # the run wrote a file of that name: neither may replace the other
                raise click.BadParameter(
                    f"'{vcd}' is the place of the run's own {vcd_in.as_posix()}; name another file.", param_hint="--vcd"
                )
            (tmp / vcd_in).parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp_vcd, tmp / vcd_in)
    if replay is not None:
        return _replay_verdict(run, replay, backend, folder)
    s = run.summary()
    status = "completed" if s["completed"] else "NOT completed"
    if s["diverged_at_s"] is not None:
        status += f" (the closed loop diverged out of float64's range at {s['diverged_at_s']:g} s)"
    click.echo(
        f"{g.mission.name} [{backend}]: {status}: {s['waypoints_reached']}/{s['waypoints_total']} waypoints in "
        f"{s['sim_time_s']:.1f} s simulated ({s['samples']} samples, {s['cycles']} cycles) in {s['wall_s']:.2f} s; "
        f"wrote {folder}"
    )
    _bit_true_verdict(s, f"the {backend} hardware", "this is a bug in ugvhdl")
    for failure in run.assertion_failures:  # a claim of the design that the run refutes: a result, not a crash
        click.echo(failure.message(), err=True)
    if not s["completed"] or run.assertion_failures:
        raise SystemExit(3)


def _replay_samples(g: Graph, replay: str) -> list[dict[str, int]]:
    """The samples of ``simulate --replay FILE``, or every mistake of the file (exit 1)."""
    from .sim.replay import read_replay

    try:
        return read_replay(replay, g)
    except DesignErrors as exc:
        _fail(exc)
        raise  # not reached: _fail exits


def _replay_verdict(run: Any, replay: str, backend: str, folder: Path) -> None:
    """What a replay showed: the hardware against the model, the assertions that failed (exit 3)."""
    from .sim.replay import replay_summary

    n = run.samples
    click.echo(
        f"replay [{backend}]: {n} sample{'s' if n != 1 else ''} ({run.cycles} cycles) of {replay}; wrote {folder}"
    )
    _bit_true_verdict(replay_summary(run, replay), f"the {backend} hardware", "this is a bug in ugvhdl")
    for failure in run.assertion_failures:
        click.echo(failure.message(), err=True)
    if run.assertion_failures:
        raise SystemExit(3)


@cli.command()
@click.argument("run_a", type=click.Path(file_okay=False, exists=True))
@click.argument("run_b", type=click.Path(file_okay=False, exists=True))
@click.option("--design", "design_path", type=click.Path(dir_okay=False), help="Design of the runs (for waypoints).")
@click.option("--out", "-o", type=opt.OUT_DIR, help="Folder for compare.json and plots [RUN_B/compare].")
@_force
def compare(run_a: str, run_b: str, design_path: str | None, out: str | None, force: bool) -> None:
    """Compare two simulation folders: bit-exactness, first divergent sample, path deviation, error plots.

    Writes compare.json and the plots of the thesis' figures 31-40: the distance to the current waypoint
    against X and against Y for both runs, and those errors sorted in descending order.

    Both runs must fly the same mission of the same design (summary.json records its fingerprint); they are
    compared bit for bit on the raw columns both traces have, with the same answer in either order. A damaged
    run is reported at its file and line.
    """
    from .sim.compare import CompareError, check_comparable, check_design, compare_runs, load_runs
    from .sim.output import RunErrors

    try:
        ra, rb = load_runs(run_a, run_b)
    except RunErrors as exc:
        for e in exc.errors:
            click.echo(str(e), err=True)
        raise SystemExit(1) from None
    folder = Path(out) if out else Path(run_b) / "compare"
    try:
        check_comparable(ra, rb)
        path = design_path or ra.design_path or rb.design_path
        if path is None:
            raise click.UsageError("give --design: the runs do not say which design they came from.")
        if design_path is None and not os.path.isfile(path):  # False, not an OSError, for a name too long
            raise click.ClickException(
                f"the runs were made from the design file {path}, which is not there (any more); give the "
                "design with --design."
            )
        mission = check_design([ra, rb], _load(path), given=design_path is not None)
        with _output(folder, "compare", force, reads=(run_a, run_b)) as tmp:
            result = compare_runs(ra, rb, tmp, mission)
    except CompareError as exc:
        raise click.ClickException(str(exc)) from None
    dv = result["deviation_m"]
    n = len(result["columns_compared"])
    if result["bit_exact"]:
        exact = f"bit-exact on {n} raw column{'s' if n != 1 else ''}"
    elif result["first_divergent_sample"] is not None:
        exact = f"first divergent sample {result['first_divergent_sample']} ({n} raw columns compared)"
    else:
        exact = "not comparable bit for bit (" + result["bit_exact_note"].split(";")[0] + ")"
    only = "".join(
        f"; only in {result[side]['folder']}: {', '.join(result['columns_only_in_' + side])}"
        for side in ("a", "b")
        if result["columns_only_in_" + side]
    )
    click.echo(
        f"{result['a']['backend']} vs {result['b']['backend']} on '{result['mission']}': {exact}{only}; path "
        f"deviation max {dv['max']:.3f} m, rms {dv['rms']:.3f} m; wrote {folder}"
    )
    ws = result["waypoint_error_before_switch_m"]
    click.echo(
        f"  largest distance to a waypoint just before the planner moved on: {result['a']['backend']} "
        f"{ws['a']:.3f} m, {result['b']['backend']} {ws['b']:.3f} m (the thesis' figures 31-38 show < 2 m)"
    )
    xt = result["cross_track_m"]
    click.echo(
        f"  cross-track error to the mission path, max (rms): {result['a']['backend']} {xt['a']['max']:.3f} m "
        f"({xt['a']['rms']:.3f} m), {result['b']['backend']} {xt['b']['max']:.3f} m ({xt['b']['rms']:.3f} m)"
    )
    older = list(dict.fromkeys(str(r.folder) for r in (ra, rb) if r.design_fingerprint is None))
    if older:
        click.echo(
            f"  note: {' and '.join(older)} record{'s' if len(older) == 1 else ''} no design fingerprint (written by "
            "an older ugvhdl); the design was matched by name only."
        )


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
@click.option(
    "--target",
    "-t",
    "targets",
    multiple=True,
    help="Device and speed grade (repeatable): xc2vp30-7 (XUP board), xc3s1400an-4/-5 (autopilot), "
    "xc3s700an-4 (Spartan-3AN Starter Kit), ice40up5k-sg48 (iCEBreaker), lfe5u-85f-6 (ULX3S) "
    "[xc2vp30-7, xc3s1400an-4, xc3s1400an-5].",
)
@click.option("--mission", "-m", help="Mission whose waypoints fill the planner's ROM [the design's first].")
@click.option("--out", "-o", type=opt.OUT_DIR, help="Output folder [build/DESIGN].")
@click.option("--no-synth", is_flag=True, help="Write the Verilog and the resolved design only (no yosys run).")
@click.option("--paths", type=opt.PATHS, default=10, show_default=True, help="How many worst timing paths to report.")
@click.option(
    "--board",
    help="Also build a board: the ISE project of xup_v2p, s3an_starter, ugv_autopilot; the routed bitstream of "
    "icebreaker, ulx3s.",
)
@click.option(
    "--pins",
    type=click.Path(dir_okay=False),
    help="Pin file of the board (ugv_autopilot), or of the autopilot top's pins on xup_v2p (docs/boards.md).",
)
@click.option(
    "--baud",
    type=opt.BAUD,
    default=115200,
    show_default=True,
    help="Baud rate of the board's link; the board's clock must make it within 2 %.",
)
@click.option(
    "--clock-hz",
    type=opt.CLOCK_HZ,
    help="Core clock of the board build: the board's PLL makes the nearest frequency it can (icebreaker, ulx3s) "
    "[the board's oscillator].",
)
@click.option(
    "--strobe",
    type=click.Choice(("frame", "timer")),
    default="frame",
    show_default=True,
    help="frame: a sample per sensor frame (hardware in the loop); timer: every sample period (stand-alone).",
)
@click.option(
    "--top",
    type=click.Choice(("link", "autopilot")),
    default="link",
    show_default=True,
    help="The board top: link (the core behind the serial link) or autopilot (the core driving the truck's servo "
    "and ESC from the design's vehicle: section, its link at vehicle.link.baud, not --baud; icebreaker, ulx3s, and "
    "xup_v2p, ugv_autopilot with the pins in --pins).",
)
@click.option(
    "--architecture",
    type=click.Choice(ARCHITECTURES),
    help="Hardware form of the blocks that have several (the CORDIC): serial (one stage reused), parallel "
    "(unrolled, pipelined), auto (the smallest that finishes within 1 % of a sample period) or shared (the "
    "whole controller one datapath on one multiplier) [the design's 'architecture:', auto by default].",
)
@click.option(
    "--no-explore",
    is_flag=True,
    help="Synthesise only the chosen architecture; by default every report also tables the others "
    "(parallel, serial), each synthesised and timed: for the thesis design more than twice the synthesis work.",
)
@_force
def build(
    design: str,
    targets: tuple[str, ...],
    mission: str | None,
    out: str | None,
    no_synth: bool,
    paths: int,
    board: str | None,
    pins: str | None,
    baud: float,
    strobe: str,
    clock_hz: float | None,
    top: str,
    architecture: str | None,
    no_explore: bool,
    force: bool,
) -> None:
    """Compile DESIGN: the controller core as Verilog, and per target a resource and timing report.

    \b
    OUT/DESIGN.v            the core (ports: clk, rst, start, inputs, outputs, done, waypoint, arrived)
    OUT/design.json         the resolved design: every format, the schedule, the quantised constants
    OUT/TARGET/report.json  resources (cells per primitive, LUTs, FFs, multipliers, slices, utilisation) and
                            timing (Fmax, worst slack, worst paths mapped to design blocks and lines),
                            and the design space: the architectures tried, their figures, the one chosen, why
    OUT/TARGET/report.txt   the same for people, with guidance for the worst path and a delay histogram
    OUT/BOARD/              with --board: the ISE project of the board top (top.v, top.ucf, top.prj, top.xst,
                            build_top.sh), board.json, and report.json/.txt of the whole top on that device;
                            for icebreaker/ulx3s the routed bitstream (top.bin/top.bit), program.sh and the
                            routed timing (nextpnr) beside the estimate in report.json

    With --board, the whole build is of the controller as that board runs it: made for the board's family and
    speed grade (gain widths, schedule) at its core clock (the oscillator, or the PLL's with --clock-hz). A
    routed build whose Fmax misses the core clock exits with 1 (the reports are written).
    """
    from .back.build import DEFAULT_TARGETS, TARGETS
    from .back.build import build as run_build

    for t in targets:
        if t not in TARGETS:
            raise click.BadParameter(f"unknown target '{t}'; known: {', '.join(TARGETS)}.", param_hint="--target")
    if pins is not None and board is None:
        raise click.UsageError("--pins needs --board ugv_autopilot (or xup_v2p with --top autopilot).")
    if clock_hz is not None and board is None:
        raise click.UsageError("--clock-hz is the core clock of a board build; it needs --board.")
    if pins is not None and board == "xup_v2p" and top != "autopilot":
        raise click.UsageError("--pins on xup_v2p gives the autopilot top's pins; it needs --top autopilot.")
    if top != "link" and board is None:
        raise click.UsageError(
            "--top autopilot is a board top; it needs --board icebreaker or ulx3s (or xup_v2p, ugv_autopilot with "
            "--pins)."
        )
    d = _load(design)
    g = _graph(d, mission, board, pins, clock_hz, architecture=architecture)
    targets = tuple(dict.fromkeys(targets)) or DEFAULT_TARGETS
    if board is not None:
        from .back.board_build import check_board

        check = functools.partial(check_board, clock_hz=clock_hz, top=top)
        hint = "--top" if top == "autopilot" else "--baud"
        targets = tuple(dict.fromkeys((*targets, _board_check(check, g, board, pins, baud, strobe, hint))))
    elif targets != g.targets:
        g = _graph(
            d, mission, targets=targets, architecture=architecture
        )  # one Verilog for all the targets: scheduled for every one of them
    folder = Path(out) if out else Path("build") / d.name
    say = _say()
    with _output(folder, "build", force) as tmp, _tool_errors():
        summary = run_build(
            g,
            tmp,
            targets,
            synth=not no_synth,
            n_paths=paths,
            progress=say,
            architecture=architecture,
            explore=not no_explore,
        )
        if board is not None:
            from .back.board_build import board_build

            bsum = board_build(
                g,
                tmp / board,
                board,
                pins=pins,
                baud=baud,
                strobe=strobe,
                synth=not no_synth,
                n_paths=paths,
                progress=say,
                clock_hz=clock_hz,
                top=top,
            )
    click.echo(f"wrote {folder}: {summary['verilog']}, design.json")
    if board is not None:
        _echo_board(folder, bsum)
    for name, t in summary["targets"].items():
        verdict = "meets" if t["meets_clock"] else "FAILS"
        timing = (
            f"Fmax {t['fmax_mhz']:.1f} MHz ({verdict} {g.clock_hz / 1e6:g} MHz, slack {t['worst_slack_ns']:+.3f} ns)"
            if t["fmax_mhz"] is not None
            else "no timed path"
        )
        others = "".join(
            f"; {a['architecture']}: {a['luts']} LUTs, {a['cycles_to_done']} cycles"
            + (f", {a['fmax_mhz']:.1f} MHz" if a["fmax_mhz"] is not None else "")
            for a in t["alternatives"]
            if a["luts"] is not None
        )
        click.echo(
            f"  {name}: {timing}, {t['luts']} LUTs, {t['ffs']} FFs, {t['mults']} {t['mult_unit']}, "
            f"~{t['slices_est']} {t['packed_unit']}" + (f" [{t['architecture']}{others}]" if others else "")
        )
    missed = [n for n, t in summary["targets"].items() if _no_candidate_meets(t)]
    for name in missed:
        t = summary["targets"][name]
        p = t["worst_path"]
        where = f"block '{p['block']}'" if p["block"] in g.blocks else p["block"]
        where += f" (line {p['line']})" if p["line"] else ""
        click.echo(
            f"error: no architecture of the design meets the {g.clock_hz / 1e6:g} MHz clock on {name} by the "
            f"estimate; the one built reaches {t['fmax_mhz']:.1f} MHz. {t['guidance'].rstrip('.')}; the path "
            f"ends in {where}. The reports are in {folder / name}.",
            err=True,
        )
    routed_short = board is not None and bsum.get("routed") and "bitstream" in bsum and not bsum["meets_clock"]
    if routed_short:  # said beside the estimate's verdict: the routed top is what goes on the board
        click.echo(
            f"error: the routed board top reaches {bsum['fmax_mhz']:.1f} MHz, short of its "
            f"{bsum['core_clock_hz'] / 1e6:.6g} MHz core clock: the bitstream would not work reliably. Ask for a "
            "slower clock (--clock-hz) or a smaller design; the reports are in "
            f"{folder / bsum['folder']}.",
            err=True,
        )
    if missed or routed_short:
        raise SystemExit(1)


def _no_candidate_meets(target: dict) -> bool:
    """A target of a build on which neither the controller built nor any other architecture synthesised for
    the table meets the clock by the estimate (one with a timed path: a core without one cannot miss it)."""
    if target["meets_clock"] or target["fmax_mhz"] is None or target["worst_path"] is None:
        return False
    return not any(a["meets_clock"] for a in target["alternatives"])


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
@click.option("--mission", "-m", help="Mission whose waypoints fill the planner's ROM [the design's first].")
@click.option("--out", "-o", type=opt.OUT_DIR, help="Output folder [build/prove/DESIGN].")
@click.option(
    "--target",
    "-t",
    "targets",
    multiple=True,
    help="Targets the core is scheduled for, as `build --target` (repeatable) [build's default targets].",
)
@click.option(
    "--architecture",
    type=click.Choice(ARCHITECTURES),
    help="Hardware form of the blocks that have several, as `build --architecture` [the design's, else auto].",
)
@click.option(
    "--property",
    "properties",
    multiple=True,
    type=click.Choice(tuple(PROPERTIES)),
    help="Property to prove (repeatable) [all].",
)
@click.option(
    "--depth",
    type=opt.PROVE_DEPTH,
    default=DEFAULT_DEPTH,
    show_default=True,
    help="Steps of the induction and of the bounded check from reset (cycles; link: at least one whole frame).",
)
@click.option(
    "--timeout",
    type=opt.PROVE_TIMEOUT,
    default=600,
    show_default=True,
    help="Seconds one property may take; then its result is 'timeout'.",
)
@_force
def prove(
    design: str,
    mission: str | None,
    out: str | None,
    targets: tuple[str, ...],
    architecture: str | None,
    properties: tuple[str, ...],
    depth: int,
    timeout: float,
    force: bool,
) -> None:
    """Prove what DESIGN's core promises, for all inputs and every reachable state, on the Verilog that
    `build` writes (SymbiYosys, smtbmc and boolector, all from pip).

    \b
    handshake  after start, done rises exactly the scheduled cycles later (the design's cycles from start
               to done), never earlier or later, whatever the inputs
    hold       outputs and state registers change only in a sample's cycles: from done to the next start
               they are constant
    ranges     every output that its block saturates or clamps stays within the bound a static interval
               analysis of the block derives (the steering within its limit), also asserted on the block's
               output register
    assert     each assertion of the design file ('assert:') holds whenever a sample is done, checked on
               what the core holds then (prove.json: one row 'assert.NAME' each; none without the section)
    pulses     the autopilot top's servo and ESC pulses (a design with 'vehicle:'): with the core cut away, for
               any controller output, in any mode, each pulse is within its low..high ticks
    failsafe   the autopilot top is in HOLD the cycle after a receiver channel has had no valid pulse for
               its lost_after ticks
    mission    the planner's waypoint RAM (a design with 'vehicle:'): the bank the planner reads is never
               written, and the bank switch and the loader's restart happen only outside AUTO
    link       the board's frame receiver (its UART cut away: any byte in any cycle) accepts exactly the
               frames whose CRC is right, from any state, and drives the core only from them

    The environment is the core's contract: start only when no sample is in flight; reset is free.
    The control properties and ranges are checked on the core, link on the frame receiver of the boards.

    \b
    OUT/prove.json       per property: name, kind, result (proved: k-induction; bounded: held for --depth
                         cycles from reset, the induction inconclusive; failed; timeout), depth, seconds,
                         and for a failed one the counterexample VCD and the assertion that failed
    OUT/DESIGN.v         the core, as build writes it (ugvhdl_link.v: the frame receiver, for link)
    OUT/PROPERTY.sv/.sby the generated check, to rerun with sby; OUT/PROPERTY.vcd the counterexample
    OUT/PROPERTY.replay.csv  a counterexample's inputs per sample, for `simulate DESIGN --replay FILE`

    Exits with 0 when every property asked for is proved or bounded, with 3 when one failed or timed out
    (prove.json is written), 1 for a mistake in the design, 2 for one on the command line.
    """
    from .back._yowasp import ToolFailure
    from .back.build import TARGETS
    from .back.prove import ProveError
    from .back.prove import prove as run_prove

    for t in targets:
        if t not in TARGETS:
            raise click.BadParameter(f"unknown target '{t}'; known: {', '.join(TARGETS)}.", param_hint="--target")
    d = _load(design)
    # the graph build makes with the same options (see build), so the Verilog is the one it writes
    g = _graph(d, mission, architecture=architecture)
    targets = tuple(dict.fromkeys(targets))
    if targets and targets != g.targets:
        g = _graph(d, mission, targets=targets, architecture=architecture)
    folder = Path(out) if out else Path("build") / "prove" / d.name
    asked = tuple(dict.fromkeys(properties)) or tuple(PROPERTIES)
    if "assert" in properties and not g.assertions:
        raise click.BadParameter(f"{design} has no assertions ('assert:') to prove.", param_hint="--property")
    if any(PROPERTIES[p][0] == "autopilot" for p in properties) and d.vehicle is None:
        raise click.BadParameter(
            f"{design} has no 'vehicle:' section, so no autopilot top to prove pulses, failsafe or mission of.",
            param_hint="--property",
        )

    def say(msg: str) -> None:
        click.echo(f"  {msg}", err=True)

    try:
        with _output(folder, "prove", force) as tmp:
            results = run_prove(g, tmp, asked, depth=depth, timeout=timeout, progress=say)
    except (ProveError, ToolFailure) as exc:
        raise click.ClickException(f"prove could not run: {exc}") from None
    except DesignErrors as exc:  # an assertion that reads what the core's Verilog does not hold
        _fail(exc)
    click.echo(f"wrote {folder}: prove.json")
    for r in results:
        extra = f", counterexample {folder / r.vcd} ({r.failed_assertion})" if r.vcd else ""
        if r.trace:
            extra += f", replay {folder / r.trace}"
        if r.induction_vcd:
            extra += f", induction step {folder / r.induction_vcd} ({r.failed_assertion})"
        if r.bounds:
            extra += "; " + ", ".join(f"{b['output']} within [{b['low']:.6g}, {b['high']:.6g}]" for b in r.bounds)
        click.echo(f"  {r.name}: {r.result} (depth {r.depth}, {r.seconds:.1f} s){extra}")
    if any(r.result in ("failed", "timeout") for r in results):
        raise SystemExit(3)


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
@click.option("--mission", "-m", help="Mission to fly; the board must be built with its waypoint ROM [the first].")
@click.option(
    "--port",
    "-p",
    type=opt.PORT,
    help="Serial port of the board: a device (/dev/ttyUSB0, COM3) or a pyserial URL (socket://HOST:PORT).",
)
@click.option(
    "--baud",
    type=opt.BAUD,
    default=115200,
    show_default=True,
    help="Baud rate the board was built for. With --simulate, the simulated board's UART runs at this rate if "
    "given (slow to simulate: give a longer --timeout), else at 8 clock cycles per bit.",
)
@click.option("--timeout", type=opt.TIMEOUT, default=0.25, show_default=True, help="Seconds to wait for a response.")
@click.option("--retries", type=opt.RETRIES, default=8, show_default=True, help="Resends of a frame before giving up.")
@click.option("--out", "-o", type=opt.OUT_DIR, help="Output folder [build/sim/DESIGN-MISSION-hil].")
@click.option("--time-limit", type=opt.TIME_LIMIT, help="Give up after this much simulated time (s) [from the design].")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option(
    "--simulate",
    is_flag=True,
    help="No board: serve the board top's Verilog (Verilator) on a pseudo-terminal and fly against it.",
)
@click.option(
    "--board",
    help="The board the controller was built for (as in `ugvhdl build --board`): the host's bit-true model and "
    "the simulated board are then made for its family and core clock [the design's own].",
)
@click.option("--pins", type=click.Path(dir_okay=False), help="Pin file of the board (ugv_autopilot only).")
@click.option(
    "--clock-hz",
    type=opt.CLOCK_HZ,
    help="The --clock-hz the board was built with [the board's oscillator].",
)
@_force
def hil(
    design: str,
    mission: str | None,
    port: str | None,
    baud: float,
    timeout: float,
    retries: int,
    out: str | None,
    time_limit: float | None,
    no_plots: bool,
    simulate: bool,
    board: str | None,
    pins: str | None,
    clock_hz: float | None,
    force: bool,
) -> None:
    """Hardware in the loop: the truck on this PC, the controller on the board, one frame per sample.

    Writes the same OUT/trace.csv, OUT/summary.json and plots as `ugvhdl simulate` (backend 'hil'; the raw
    inputs, outputs and waypoint columns are comparable bit for bit with the 'fixed' backend), and
    OUT/hil.json with the link statistics. The board must run this design's board build
    (`ugvhdl build DESIGN --board NAME --mission MISSION --baud BAUD`, strobe 'frame'); give the same --board
    (and --clock-hz), so that the host's bit-true model is the graph the board was built from (an iCE40 board's
    gains are 16 bits wide where the design leaves their format open).
    """
    import contextlib
    import json

    from .hil import HilBackend, HilError, serve_simulated
    from .sim import run_mission, write_run
    from .sim.verilator import VerilatorError

    if (port is None) == (not simulate):
        raise click.UsageError("give the board's serial port with --port, or --simulate to fly without a board.")
    if (pins is not None or clock_hz is not None) and board is None:
        raise click.UsageError("--pins and --clock-hz describe a board build; they need --board.")
    if pins is not None and board == "xup_v2p":
        raise click.UsageError(
            "--pins on xup_v2p gives the autopilot top's pins; hil flies the link top, which has none."
        )
    d = _load(design)
    g = _graph(d, mission, board, pins, clock_hz)
    board_kw = {}
    if simulate and click.get_current_context().get_parameter_source("baud") is not ParameterSource.DEFAULT:
        board_kw["divisor"] = _divisor(g.clock_hz, baud)  # the simulated board runs at the given rate
    folder = Path(out) if out else Path("build") / "sim" / f"{d.name}-{g.mission.name}-hil"
    _check_output(folder, force)  # before a board is compiled or opened
    progress = _Progress(f"{g.mission.name} [hil]")
    server = None
    try:
        with contextlib.ExitStack() as stack:
            if simulate:
                say = _say()
                server = stack.enter_context(serve_simulated(g, "pty", progress=say, **board_kw))
                port = server.port
            backend = stack.enter_context(HilBackend(g, port=port, baud=baud, timeout=timeout, retries=retries))
            with _output(folder, "hil", force) as tmp:
                try:
                    run = run_mission(g, backend, time_limit=time_limit, progress=progress)
                finally:
                    progress.close()
                write_run(run, tmp, plots=not no_plots)
                link = backend.link_report(run.wall_s)
                (tmp / "hil.json").write_text(json.dumps(link, indent=2, sort_keys=True) + "\n")
    except HilError as exc:
        why = f" The simulated board stopped: {server.error!r}" if server is not None and server.error else ""
        raise click.ClickException(f"{exc}{why}") from None
    except VerilatorError as exc:
        raise click.ClickException(f"the simulated board could not be compiled: {exc}") from None
    s = run.summary()
    status = "completed" if s["completed"] else "NOT completed"
    click.echo(
        f"{g.mission.name} [hil on {'a simulated board' if simulate else port}]: {status}: "
        f"{s['waypoints_reached']}/{s['waypoints_total']} waypoints in {s['sim_time_s']:.1f} s simulated "
        f"({s['samples']} samples) in {s['wall_s']:.2f} s ({link.get('samples_per_s', 0):g} samples/s); "
        f"wrote {folder}"
    )
    click.echo(
        f"  link: {link['frames_sent']} frames sent, {link['resends']} resent, {link['damaged_responses']} damaged "
        f"responses, {link['board_link_errors']} frames dropped by the board"
    )
    _bit_true_verdict(s, "the board", "the board runs another design or word lengths, or its hardware is faulty")
    if not s["completed"]:
        raise SystemExit(3)


def _divisor(clk_hz: float, baud: float) -> int:
    """The UART divisor of ``baud`` at ``clk_hz``, or a usage error saying why the clock cannot make it."""
    from .rtl.uart import baud_divisor

    try:
        return baud_divisor(clk_hz, baud)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--baud") from None


def _board_check(check, graph, board: str, pins: str | None, baud: float, strobe: str, hint: str = "--baud") -> str:
    """The board's target, or the user's mistake (unknown board, pin file, baud rate) as a message."""
    try:
        return check(graph, board, pins=pins, baud=baud, strobe=strobe)
    except DesignErrors as exc:
        _fail(exc)
    except DesignError as exc:
        _fail(DesignErrors([exc]))
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint=hint) from None


def _echo_board(folder: Path, b: dict) -> None:
    if b.get("routed"):
        _echo_open_board(folder, b)
        return
    click.echo(
        f"  board {b['board']} ({b['part']}): {folder / b['folder']}: ISE project (top.v, top.ucf, top.prj, "
        f"top.xst, build_top.sh), board.json; {b['board_clock_hz'] / 1e6:g} MHz board clock, "
        f"{b['baud']:g} baud (divisor {b['uart_divisor']}), strobe '{b['strobe']}'"
    )
    for note in b["notes"]:
        click.echo(f"  note: {note}")
    if "luts" in b:
        verdict = "meets" if b["meets_clock"] else "FAILS"
        click.echo(
            f"  board top on {b['target']}: Fmax {b['fmax_mhz']:.1f} MHz ({verdict} {b['board_clock_hz'] / 1e6:g} "
            f"MHz, slack {b['worst_slack_ns']:+.3f} ns), {b['luts']} LUTs, {b['ffs']} FFs, {b['mults']} MULT18X18, "
            f"~{b['slices_est']} slices"
        )


def _echo_open_board(folder: Path, b: dict) -> None:
    """The summary of a board placed and routed with the open tool chain."""
    files = f"{b['bitstream']}, program.sh, report.json" if "bitstream" in b else "the Amaranth build plan"
    click.echo(
        f"  board {b['board']} ({b['part']}): {folder / b['folder']}: {files}, board.json; "
        f"{b['board_clock_hz'] / 1e6:g} MHz board clock"
        + (f" -> {b['pll']['primitive']} PLL -> {b['core_clock_hz'] / 1e6:.6g} MHz core clock" if b["pll"] else "")
        + ", "
        f"{b['baud']:g} baud (divisor {b['uart_divisor']}), strobe '{b['strobe']}'"
    )
    for note in b["notes"]:
        click.echo(f"  note: {note}")
    if "bitstream" in b:
        verdict = "meets" if b["meets_clock"] else "FAILS"
        used = ", ".join(f"{k} {v['used']}/{v['available']}" for k, v in b["routed_utilization"].items())
        click.echo(
            f"  board top on {b['target']}, routed: Fmax {b['fmax_mhz']:.1f} MHz ({verdict} "
            f"{b['core_clock_hz'] / 1e6:.6g} MHz, slack {b['worst_slack_ns']:+.3f} ns; estimate "
            f"{b['fmax_estimate_mhz']:.1f} MHz); {used}"
        )
        if b["meets_clock"]:  # a top that misses its clock is kept for its reports, not offered for the board
            click.echo(f"  program the board with: sh {folder / b['folder'] / 'program.sh'}  ({b['program']})")


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
@click.option("--mission", "-m", "missions", multiple=True, help="Mission to fly (repeatable) [every mission].")
@click.option(
    "--tolerance", type=opt.TOLERANCE, default=0.5, show_default=True, help="Largest distance (m) from the float path."
)
@click.option("--out", "-o", required=True, type=opt.OUT_DIR, help="Output folder.")
@click.option(
    "--margin", type=opt.MARGIN, default=1.25, show_default=True, help="Integer bits hold this many times the range."
)
@click.option(
    "--scheduler", type=opt.SCHEDULER, help="Address of a Dask scheduler (tcp://HOST:8786) [local worker processes]."
)
@click.option("--workers", type=opt.WORKERS, default=2, show_default=True, help="Local worker processes (1: no extra).")
@click.option("--no-split", is_flag=True, help="Keep the design's format names; never give a use its own format.")
@click.option("--no-params", is_flag=True, help="Keep block word-length parameters (CORDIC width, iterations).")
@click.option("--no-synth", is_flag=True, help="No synthesis (no finalists, no before/after resources).")
@click.option("--no-amaranth", is_flag=True, help="Verify the proposal on the fixed backend only.")
@click.option(
    "--mult-weight",
    type=opt.MULT_WEIGHT,
    default=64.0,
    show_default=True,
    help="LUTs one MULT18X18 is worth in the cost.",
)
@click.option(
    "--max-frac", type=opt.MAX_FRAC, default=16, show_default=True, help="Fractional bits of the high-precision start."
)
@click.option(
    "--runs",
    "mc_runs",
    type=opt.WORDLENGTH_RUNS,
    help="Judge candidates by a Monte Carlo campaign instead: this many runs per mission with the design's sensors "
    "and uncertainty on the fixed backend, each to complete within TOLERANCE of its float twin.",
)
@click.option("--min-success", type=opt.SHARE, help="With --runs: the least share of runs to complete [0.99].")
@click.option("--seed", type=click.IntRange(min=0), help="With --runs: the seed of every candidate's campaign [0].")
@_force
def wordlength(
    design: str,
    missions: tuple[str, ...],
    tolerance: float,
    out: str,
    margin: float,
    scheduler: str | None,
    workers: int,
    no_split: bool,
    no_params: bool,
    no_synth: bool,
    no_amaranth: bool,
    mult_weight: float,
    max_frac: int,
    mc_runs: int | None,
    min_success: float | None,
    seed: int | None,
    force: bool,
) -> None:
    """Search the fixed-point formats of DESIGN: the cheapest word lengths with which the truck still reaches
    every waypoint and stays within TOLERANCE of the float path (chapter 7's missing tool), or with --runs:
    with which at least MIN_SUCCESS of a Monte Carlo campaign's runs do so (docs/wordlength.md).

    \b
    OUT/proposed.yaml    the design with the new formats, each change commented
    OUT/lib/...          copies of the design's subsystem files, so that proposed.yaml loads where it is
    OUT/wordlength.json  ranges, overflow risks, formats old/new, error budget, cost before/after, every run
    OUT/report.md        the same for people: before/after table, error budget, overflow risks

    Ctrl-C stops the sweep and writes the best proposal found so far (exit code 130; 143 after SIGTERM).
    """
    from .wordlength import SearchConfig, SweepProgress, default_model, propose, write_outputs

    criterion = None
    if mc_runs is None and (min_success is not None or seed is not None):
        raise click.UsageError("--min-success and --seed need --runs (the Monte Carlo criterion's runs per mission).")
    if mc_runs is not None:
        from .wordlength.evaluate import CampaignCriterion

        criterion = CampaignCriterion(mc_runs, 0.99 if min_success is None else min_success, seed or 0)
    d = _load(design)
    for m in missions:
        if m not in d.missions:
            _fail(DesignErrors([DesignError(f"the design has no mission '{m}'; it has {', '.join(d.missions)}.")]))
    _graph(d, missions[0] if missions else None)  # its mistakes and warnings, before the search starts
    config = SearchConfig(
        missions=tuple(dict.fromkeys(missions)) or None,
        tolerance=tolerance,
        margin=margin,
        max_frac=max_frac,
        split=not no_split,
        params=not no_params,
        campaign=criterion,
    )
    progress = SweepProgress()
    try:
        with _tool_errors(), _output(Path(out), "wordlength", force) as tmp:
            try:
                prop = propose(
                    design,
                    config,
                    workers=workers,
                    scheduler=scheduler,
                    model=default_model(mult_weight),
                    synth=not no_synth,
                    verify=("fixed",) if no_amaranth else ("fixed", "amaranth"),
                    progress=progress,
                )
            except DesignErrors as exc:
                progress.close()
                _fail(exc)
            except ValueError as exc:  # e.g. too many workers
                raise click.UsageError(str(exc)) from None
            except OSError as exc:  # the Dask scheduler cannot be reached
                raise click.ClickException(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
            progress.close()
            write_outputs(prop, tmp)
    except KeyboardInterrupt:
        progress.close()
        click.echo("wordlength: interrupted before any candidate was evaluated; nothing written.", err=True)
        raise SystemExit(_interrupted_code()) from None
    for o in prop.overflow_original:
        click.echo(f"overflow risk in {design}: {o.message()}")
    s = prop.search
    if prop.text is None:
        click.echo(f"wordlength: no proposal: {s.message}; wrote {out}")
        raise SystemExit(_interrupted_code() if prop.interrupted else 3)
    syn = prop.synthesis
    if syn.get("before") and syn.get("after"):
        t = next(iter(syn["before"]))
        b, a = syn["before"][t], syn["after"][t]
        cost = f"{b['luts']} -> {a['luts']} LUTs, {b['mults']} -> {a['mults']} MULT18X18 on {t}"
    else:
        cost = f"~{prop.estimates['before']['luts']:.0f} -> ~{prop.estimates['after']['luts']:.0f} LUTs (model)"
    dev = max((r.max_deviation_m for ms in prop.verification.values() for r in ms.values()), default=float("nan"))
    verdict = "passes" if prop.ok else "does NOT pass"
    if criterion is not None:
        flt = prop.campaigns.get("float", {})
        done = ", ".join(
            f"{m} {c.succeeded}/{c.runs}" + (f" (float {flt[m].completed} completed)" if m in flt else "")
            for m, c in prop.campaigns.get("proposal", {}).items()
        )
        twins = f" within {tolerance:g} m of their float twins" if tolerance < float("inf") else ""
        judged = f"Monte Carlo runs completed{twins}: {done} (at least {criterion.required} needed)"
    else:
        judged = f"largest deviation {dev:.3f} m (tolerance {tolerance:g} m)"
    click.echo(
        f"wordlength: proposal {verdict}: {cost}; {judged}; {len(s.evaluations)} evaluations on {prop.pool}; "
        f"wrote {out}"
    )
    if prop.interrupted:
        click.echo(f"wordlength: interrupted; skipped: {', '.join(prop.skipped) or 'nothing'}", err=True)
        raise SystemExit(_interrupted_code())
    if not prop.ok:
        raise SystemExit(3)


@cli.command()
@click.argument("design", type=click.Path(dir_okay=False))
@click.option("--mission", "-m", help="Mission to fly (default: the design's first).")
@click.option("--runs", "-n", type=opt.CAMPAIGN_RUNS, default=100, show_default=True, help="Missions to fly.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of every random draw.")
@click.option(
    "--backend",
    "-b",
    type=click.Choice(("float", "fixed", "verilator")),
    default="fixed",
    show_default=True,
    help="float and fixed fly all trucks as numpy batches; verilator as batches of Verilated models, each "
    "stepped from start to done inside the C++ harness, one call per sample for the whole batch.",
)
@click.option(
    "--vary",
    multiple=True,
    metavar="NAME=DIST",
    help="Vary a truck parameter or the initial pose (x0, y0, heading0, velocity0), repeatable: M=±20%, "
    "R=U(0.4,0.6), x0=N(0,1), heading0=±5deg; replaces the design's 'uncertainty' entry of that name.",
)
@click.option("--out", "-o", type=opt.OUT_DIR, help="Output folder [build/mc/DESIGN-MISSION-BACKEND].")
@click.option(
    "--time-limit", type=opt.TIME_LIMIT, help="Give up a run after this much simulated time (s) [from the design]."
)
@click.option(
    "--workers",
    type=opt.WORKERS,
    default=1,
    show_default=True,
    help="Local workers: processes for float and fixed; threads of this process for verilator (its models step "
    "in C++ outside Python's lock, and no process has to start and build the design first).",
)
@click.option(
    "--scheduler", type=opt.SCHEDULER, help="Address of a Dask scheduler (tcp://HOST:8786) instead of local workers."
)
@click.option(
    "--architecture",
    type=click.Choice(ARCHITECTURES),
    help="Hardware form of the CORDIC blocks to fly: serial, parallel or auto [the design's 'architecture:']. "
    "Both forms compute the same integers (the fixed rows do not change); the parallel one takes far fewer "
    "clock cycles per sample, so a verilator campaign runs several times faster.",
)
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@_force
def montecarlo(
    design: str,
    mission: str | None,
    runs: int,
    seed: int,
    backend: str,
    vary: tuple[str, ...],
    out: str | None,
    time_limit: float | None,
    workers: int,
    scheduler: str | None,
    architecture: str | None,
    no_plots: bool,
    force: bool,
) -> None:
    """Fly a mission RUNS times with sampled trucks and sensors: will the controller still complete it?

    \b
    OUT/runs.csv          one row per run: the sampled values, completed, diverged, waypoints reached, samples,
                          max/rms distance to the waypoint and cross-track error, saturation counts
    OUT/summary.json      runs, completed, success_rate with its 95 % Wilson interval, error percentiles
    OUT/paths.png, OUT/histograms.png, OUT/success_vs_NAME.png

    Run r depends on the seed and r only, so fixed and verilator give identical rows. On verilator the bit-true
    model runs beside the hardware on every sample of every run: a disagreement stops the campaign with the
    run, the sample and the column (exit code 4; the runs finished before it are written). Ctrl-C writes the
    runs finished so far (exit code 130; 143 after SIGTERM).
    """
    from .montecarlo import merge_vary, parse_vary, run_campaign, write_campaign
    from .sim.verilator import VerilatorError
    from .wordlength.pool import check_local_workers

    if backend != "verilator" and scheduler is None:  # worker processes (verilator's are threads)
        try:
            check_local_workers(workers)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--workers") from None
    d = _load(design)
    g = _graph(d, mission, architecture=architecture)
    try:
        dists = merge_vary(d, parse_vary(vary, d))
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--vary") from None
    folder = Path(out) if out else Path("build") / "mc" / f"{d.name}-{g.mission.name}-{backend}"
    status = StatusLine()
    label = f"montecarlo {g.mission.name} [{backend}]"

    def progress(done: int, total: int, failed: int, eta: float) -> None:
        left = f", ~{eta:.0f} s left" if eta == eta else ""
        status.show(f"{label} {bar(done, total, 24)} {done}/{total} runs, {failed} failed{left}   ")

    with _output(folder, "montecarlo", force) as tmp:
        try:
            res = run_campaign(
                g,
                backend,
                runs,
                seed,
                dists,
                time_limit=time_limit,
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                architecture=architecture,
                spool=tmp,  # the rows wait on disk, in a file without a name that goes with the folder
            )
        except KeyboardInterrupt:  # before the flying started (while compiling, say)
            res = None
        except VerilatorError as exc:
            raise click.ClickException(f"the Verilog could not be compiled or run: {exc}") from None
        except OSError as exc:
            raise click.ClickException(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        finally:
            status.close()
        if res is None or (res.interrupted and not len(res.table)):
            click.echo("montecarlo: interrupted before any run finished; nothing written.", err=True)
            raise SystemExit(_interrupted_code())
        texts = {k: v.text for k, v in dists.items()}
        s = write_campaign(res, g, tmp, backend, seed, texts, plots=not no_plots)
        res.table.close()
    lo, hi = s["success_rate_ci95"]
    rate = "none" if s["success_rate"] is None else f"{s['success_rate']:.3f}"  # no run finished (a mismatch)
    click.echo(
        f"{label}: {s['completed']}/{s['runs']} runs completed, success rate {rate} "
        f"(95 % interval {lo:.3f}-{hi:.3f}) in {s['wall_s']:.1f} s ({s['truck_samples_per_s']} truck-samples/s, "
        f"{res.pool}); wrote {folder}"
    )
    stopped = f"the campaign stopped there with {s['runs']} of {runs} runs written; this is a bug in ugvhdl"
    _bit_true_verdict(s, f"the {backend} hardware", stopped)
    if res.interrupted:
        click.echo(f"montecarlo: interrupted; {s['runs']} of {runs} runs written.", err=True)
        raise SystemExit(_interrupted_code())


# --- mission: run-time missions over the link (ugvhdl/link/mission.py) ------------------------------------------

#: Exit codes of ``mission``: the board refused the request (its reason is printed), or gave no answer.
MISSION_REFUSED, MISSION_NO_ANSWER = 3, 5


@cli.group()
def mission() -> None:
    """Missions loaded at run time: upload a mission to the board's planner RAM, or read back what it holds.

    The board must run a build of DESIGN (a design with 'vehicle:'); the simulated board of `hil --simulate`
    (ugvhdl.hil.simboard) takes the same frames. Exit codes: 1 a mistake in the design or mission file, 2 a usage
    error, 3 the board refused (the reason is printed; it keeps its old mission), 5 no answer from the board.
    """


def _mission_design(design: str):
    """The design, its graph and its mission frames; the design's mistakes exit 1."""
    from .link.mission import MissionLink

    d = _load(design)
    if not d.runtime_missions or not any(b.type == "mission_planner" for b in d.blocks):
        _fail(
            DesignErrors(
                [
                    DesignError(
                        f"the design '{d.name}' loads no missions at run time: that takes a 'mission_planner' block "
                        "and a 'vehicle:' section (the autopilot's designs).",
                        d.max_waypoints_loc,
                    )
                ]
            )
        )
    g = _graph(d, None)
    return d, g, MissionLink.of(g)


def _open_port(port: str, baud: float):
    import serial

    try:
        return serial.serial_for_url(port, baudrate=round(baud))
    except (serial.SerialException, OSError, ValueError) as exc:
        click.echo(f"error: cannot open the serial port {port!r}: {exc}.", err=True)
        raise SystemExit(MISSION_NO_ANSWER) from None


def _mission_failed(exc) -> None:
    click.echo(f"error: {exc}", err=True)
    raise SystemExit(MISSION_NO_ANSWER if exc.status is None else MISSION_REFUSED)


_MISSION_PORT = click.option(
    "--port", "-p", type=opt.PORT, required=True, help="Serial port of the board: a device or a pyserial URL."
)
_MISSION_BAUD = click.option("--baud", type=opt.BAUD, default=115200, show_default=True, help="The link's baud rate.")
_MISSION_TIMEOUT = click.option(
    "--timeout", type=opt.TIMEOUT, default=0.5, show_default=True, help="Seconds to wait for each reply."
)
_MISSION_RETRIES = click.option(
    "--retries", type=opt.RETRIES, default=4, show_default=True, help="Resends of a frame before giving up."
)


@mission.command("upload")
@click.argument("design", type=click.Path(dir_okay=False))
@_MISSION_PORT
@click.option(
    "--mission",
    "-m",
    "name",
    required=True,
    help="A mission of the design by name, or a mission file: YAML {x: [...], y: [...]} in metres.",
)
@_MISSION_BAUD
@_MISSION_TIMEOUT
@_MISSION_RETRIES
def mission_upload(design: str, port: str, name: str, baud: float, timeout: float, retries: int) -> None:
    """Upload a mission to the board: checked against the design's max_waypoints and the planner's format
    before anything is sent, then sent in chunks, each acknowledged, and the whole mission's checksum
    acknowledged at the end. The board then starts the new mission at waypoint 0."""
    from .link.mission import MissionError, upload
    from .spec.design import load_mission_file

    d, g, link = _mission_design(design)
    if name in d.missions:
        spec = d.missions[name]
    elif Path(name).is_file():
        try:
            spec = load_mission_file(name)
        except DesignErrors as exc:
            _fail(exc)
    else:
        raise click.BadParameter(
            f"the design has no mission '{name}' (it has {', '.join(d.missions)}) and there is no such file.",
            param_hint="--mission",
        )
    try:
        raws = link.raws(spec, g.blocks[g.planner].p["format"], d.path)
    except DesignErrors as exc:
        _fail(exc)
    with _open_port(port, baud) as p:
        try:
            checksum = upload(p, link, raws, timeout=timeout, retries=retries, name=port)
        except MissionError as exc:
            _mission_failed(exc)
    click.echo(f"uploaded mission '{spec.name}' ({len(raws)} waypoints) to {port}: checksum 0x{checksum:04x}")


@mission.command("download")
@click.argument("design", type=click.Path(dir_okay=False))
@_MISSION_PORT
@click.option("--out", "-o", type=click.Path(dir_okay=False), help="Write the mission file here [print it].")
@_MISSION_BAUD
@_MISSION_TIMEOUT
@_MISSION_RETRIES
def mission_download(design: str, port: str, out: str | None, baud: float, timeout: float, retries: int) -> None:
    """Read back the mission the board's planner holds, as a mission file (x and y in metres)."""
    from ._files import OutputError, check_file_target, write_atomic
    from .link.mission import MissionError, download

    if out is not None:
        try:
            check_file_target(Path(out), [design])
        except OutputError as exc:
            raise click.BadParameter(str(exc), param_hint="--out") from None
    _, g, link = _mission_design(design)
    with _open_port(port, baud) as p:
        try:
            raws, checksum = download(p, link, timeout=timeout, retries=retries, name=port)
        except MissionError as exc:
            _mission_failed(exc)
    scale = 2.0 ** -g.blocks[g.planner].p["format"].frac
    text = (
        f"# read from {port}: {len(raws)} waypoints, checksum 0x{checksum:04x}\n"
        f"x: [{', '.join(f'{x * scale:g}' for x, _ in raws)}]\n"
        f"y: [{', '.join(f'{y * scale:g}' for _, y in raws)}]\n"
    )
    if out is None:
        click.echo(text, nl=False)
        return
    try:
        write_atomic(Path(out), text, inputs=[design])
    except OutputError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"downloaded {len(raws)} waypoints (checksum 0x{checksum:04x}) from {port}; wrote {out}")


def main() -> None:
    """The entry point: SIGTERM is handled here, like Ctrl-C (library code installs no handlers)."""
    signal.signal(signal.SIGTERM, _on_sigterm)
    cli(prog_name="ugvhdl")


if __name__ == "__main__":  # pragma: no cover
    main()
