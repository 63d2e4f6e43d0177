"""What ``ugvhdl wordlength`` writes: ``proposed.yaml``, ``wordlength.json`` and ``report.md``.

Everything but the ``timing`` object of wordlength.json is deterministic: the same design and options give the
same files (evaluations are listed in a fixed order, not in the order the workers finished them).

``proposed.yaml`` must load where it is written, so the subsystem files the design reads are copied beside it
as they lie beside the design (``lib/bearing.yaml``): its ``use:`` lines stay as the user wrote them, and the
proposal can be copied back over the design. Only if a subsystem file lies outside the design's folder
(``use: ../shared/x.yaml``) or is itself called proposed.yaml do the copies go into ``subsystems/``, laid out as
from the nearest folder that holds them all and the design, and the design's own ``use:`` lines are rewritten.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path, PurePosixPath
from typing import Any

import yaml

from ..ir import Ref
from .evaluate import CampaignOutcome, MissionResult
from .proposal import Proposal

__all__ = ["before_after_table", "budget_table", "report_json", "report_markdown", "write_outputs"]

_PHASES = ("high", "floor", "combine", "descend")


def _mission_json(r: MissionResult) -> dict[str, Any]:
    return {
        "completed": r.completed,
        "waypoints_reached": r.waypoints_reached,
        "waypoints_total": r.waypoints_total,
        "samples": r.samples,
        "reference_samples": r.reference_samples,
        "max_deviation_m": round(r.max_deviation_m, 6),
        "within_tolerance": r.stopped_at is None,
        "first_sample_beyond_tolerance": r.stopped_at,
        "overflow_events": r.overflow_events,
        "ok": r.ok,
    }


def _campaign_json(c: CampaignOutcome) -> dict[str, Any]:
    return {
        "runs": c.runs,
        "completed": c.completed,
        "succeeded": c.succeeded,
        "required": c.required,
        "success_rate": round(c.success_rate, 6),
        "diverged": c.diverged,
        "failed": c.failed,
        "max_deviation_m": c.max_deviation_m,
        "max_xtrack_p95_m": c.max_xtrack_p95_m,
        "ok": c.ok,
    }


def _shares(entries) -> dict[str, float]:
    total = sum(e.worst_m for e in entries)
    return {e.name: (e.worst_m / total if total > 0 else 0.0) for e in entries}


def report_json(p: Proposal) -> dict[str, Any]:
    s = p.search
    knobs = s.knobs
    a = p.assignment
    signals: dict[str, Any] = {}
    for k in knobs:
        if k.kind != "format":
            continue
        for sig in k.signals:
            r = s.log.ranges.get(sig)
            signals[sig] = {
                "knob": k.name,
                "old": str(k.original),
                "new": str(k.format(a[k.name])) if a else None,
                "range": [r.lo, r.hi] if r else None,
            }
    shares = _shares(p.budget)
    order = {ph: i for i, ph in enumerate(_PHASES)}
    evals = sorted(s.evaluations, key=lambda e: (order.get(e.phase, 9), sorted(e.assignment.items())))
    out: dict[str, Any] = {
        "design": p.path,
        "config": s.config.to_json(),
        "pool": p.pool,
        "feasible": s.feasible,
        "interrupted": p.interrupted,
        "message": s.message,
        "skipped": p.skipped,
        "ok": p.ok,
        "knobs": [
            {
                **k.to_json(),
                "old": str(k.original),
                "new": k.describe(a[k.name]) if a else None,
                "int_bits_before": s.original_int_bits.get(k.name),
                "notes": k.notes,
            }
            for k in knobs
        ],
        "signals": signals,
        "ranges": s.log.to_json(),
        "overflow_risks": {
            "original": [o.to_json() for o in p.overflow_original],
            "proposal": [o.to_json() for o in p.overflow_proposal],
        },
        "deviation": {
            "original_fixed": {m: _mission_json(r) for m, r in p.original_runs.items()},
            "proposal": {b: {m: _mission_json(r) for m, r in ms.items()} for b, ms in p.verification.items()},
            "amaranth_equals_fixed": p.bit_exact,
        },
        "montecarlo": {w: {m: _campaign_json(c) for m, c in cs.items()} for w, cs in p.campaigns.items()} or None,
        "error_budget": {
            "method": "float64 run with only this format quantised (its block run bit-true if its word-length "
            "parameters were searched); error = largest distance from the float path; share = error / sum",
            "entries": [
                {
                    "knob": e.name,
                    **e.to_json(),
                    "old": next((str(k.original) for k in knobs if k.name == e.name), None),
                    "new": next((k.describe(a[k.name]) for k in knobs if k.name == e.name), None) if a else None,
                    "share": round(shares[e.name], 4),
                }
                for e in p.budget
            ],
            "original_entries": [{"knob": e.name, **e.to_json()} for e in p.budget_original],
            "all_quantised_m": {m: r.max_deviation_m for m, r in p.verification.get("fixed", {}).items()},
        },
        "cost": {
            "model": p.model.to_json(),
            "estimate": p.estimates,
            "synthesis": p.synthesis,
            "finalists": p.refinement,
            "model_check": _model_check(p),
        },
        "evaluations": [e.to_json(knobs) for e in evals],
        "timing": {"wall_s": round(s.wall_s, 3), "phases_s": {k: round(v, 3) for k, v in s.phases.items()}, **p.timing},
    }
    return out


def _model_check(p: Proposal) -> list[dict[str, Any]]:
    """The cost model's LUT estimate against synthesis, wherever both exist."""
    rows = []
    for which in ("before", "after"):
        est = p.estimates.get(which)
        syn = p.synthesis.get(which, {})
        if est and syn:
            real = next(iter(syn.values()))["luts"]
            rows.append(
                {
                    "design": which,
                    "estimate_luts": est["luts"],
                    "synthesis_luts": real,
                    "rel_error": round((est["luts"] - real) / real, 4),
                }
            )
    for f in p.refinement:
        if f.get("estimate"):
            real = f["synthesis"]["luts"]
            rows.append(
                {
                    "design": "finalist",
                    "estimate_luts": f["estimate"]["luts"],
                    "synthesis_luts": real,
                    "rel_error": round((f["estimate"]["luts"] - real) / real, 4),
                }
            )
    return rows


def _fmt_dev(runs: dict[str, MissionResult]) -> str:
    return ", ".join(f"{m} {r.max_deviation_m:.3f}" for m, r in runs.items())


def _fmt_reached(runs: dict[str, MissionResult]) -> str:
    return ", ".join(f"{m} {r.waypoints_reached}/{r.waypoints_total}" for m, r in runs.items())


def _fmt_campaigns(cs: dict[str, CampaignOutcome]) -> str:
    return ", ".join(f"{m} {c.succeeded}/{c.runs} ({c.completed} completed)" for m, c in cs.items()) or "-"


def before_after_table(p: Proposal) -> str:
    """The before/after table in Markdown (real synthesis figures, whole-mission runs)."""
    knobs = p.knobs
    a = p.assignment or {}
    before = ", ".join(f"{n} {f}" for n, f in p.original_formats.items())
    after = ", ".join(f"{k.name} {k.describe(a[k.name])}" for k in knobs) if a else "-"
    rows = [("word lengths", before, after)]
    for t in p.synthesis.get("before", {}):
        b, f = p.synthesis["before"][t], p.synthesis["after"][t]
        rows += [
            (f"LUTs ({t})", str(b["luts"]), str(f["luts"])),
            (f"FFs ({t})", str(b["ffs"]), str(f["ffs"])),
            (f"MULT18X18 ({t})", str(b["mults"]), str(f["mults"])),
            (f"slices, est. ({t})", str(b["slices_est"]), str(f["slices_est"])),
            (f"Fmax MHz ({t})", f"{b['fmax_mhz']:.1f}", f"{f['fmax_mhz']:.1f}"),
        ]
    fixed = p.verification.get("fixed", {})
    rows.append(("waypoints reached (fixed)", _fmt_reached(p.original_runs), _fmt_reached(fixed)))
    if "amaranth" in p.verification:
        rows.append(("waypoints reached (amaranth)", "-", _fmt_reached(p.verification["amaranth"])))
    rows.append(("max deviation from float, m", _fmt_dev(p.original_runs), _fmt_dev(fixed)))
    if p.campaigns:
        flt = p.campaigns.get("float", {})
        ref = " (float: " + ", ".join(f"{m} {c.completed}/{c.runs}" for m, c in flt.items()) + ")" if flt else ""
        rows.append(
            (
                f"Monte Carlo runs completed within the tolerance (fixed){ref}",
                _fmt_campaigns(p.campaigns.get("original", {})),
                _fmt_campaigns(p.campaigns.get("proposal", {})),
            )
        )
    lines = ["| | design as given | proposal |", "|---|---|---|"]
    lines += [f"| {r[0]} | {r[1]} | {r[2]} |" for r in rows]
    return "\n".join(lines) + "\n"


def budget_table(p: Proposal) -> str:
    """Per format: its signals, old and new format, its error alone per mission and its share."""
    knobs = {k.name: k for k in p.knobs}
    a = p.assignment or {}
    shares = _shares(p.budget)
    missions = list(p.budget[0].error_m) if p.budget else []
    head = "| format | signals | old | new | " + " | ".join(f"alone, {m} (m)" for m in missions) + " | share |"
    lines = [head, "|" + "---|" * (5 + len(missions))]
    for e in p.budget:
        k = knobs[e.name]
        extra = [kk for kk in p.knobs if kk.kind == "param" and any(Ref.parse(s).block == kk.block for s in e.signals)]
        old = str(k.original) + "".join(f", {kk.param} {kk.original}" for kk in extra)
        new = (k.describe(a[k.name]) + "".join(f", {kk.param} {a[kk.name]}" for kk in extra)) if a else "-"
        errs = " | ".join(f"{e.error_m[m]:.4f}" for m in missions)
        lines.append(f"| {e.name} | {', '.join(e.signals)} | {old} | {new} | {errs} | {100 * shares[e.name]:.1f} % |")
    fixed = p.verification.get("fixed", {})
    if fixed:
        errs = " | ".join(f"{fixed[m].max_deviation_m:.4f}" for m in missions if m in fixed)
        lines.append(f"| all quantised (fixed backend) | | | | {errs} | |")
    return "\n".join(lines) + "\n"


def report_markdown(p: Proposal) -> str:
    s = p.search
    cfg = s.config
    mc = cfg.campaign
    criterion = (
        f"Monte Carlo criterion: at least {mc.required} of {mc.runs} runs per mission (seed {mc.seed}) completed"
        + (f" and within {cfg.tolerance:g} m of their float twins" if math.isfinite(cfg.tolerance) else "")
        if mc
        else f"tolerance {cfg.tolerance:g} m from the float path"
    )
    out = [
        f"# Word lengths of {p.path}",
        "",
        f"Missions {', '.join(cfg.missions or ())}; {criterion}; integer bits from the float ranges "
        f"x{cfg.margin:g}; {len(s.evaluations)} bit-true evaluations on {p.pool}.",
        "",
    ]
    if p.interrupted:
        out += [f"**Interrupted**: {s.message}. Skipped: {', '.join(p.skipped) or 'nothing'}.", ""]
    if not s.feasible:
        out += [f"**No proposal**: {s.message}.", ""]
    verdict = "passes" if p.ok else "does NOT pass"
    if p.text is not None:
        checks = "Monte Carlo campaign" if mc else "waypoints, tolerance"
        out += [f"The proposal {verdict} every check that ran ({checks}, amaranth = fixed).", ""]
    out += ["## Before and after", "", before_after_table(p)]
    if p.budget:
        out += ["## Quantisation error budget", "", "Error with only that format quantised (float64 elsewhere).", ""]
        out += [budget_table(p)]
    risks = p.overflow_original
    out += ["## Overflow risks of the design as given", ""]
    out += [f"- {o.message()}" for o in risks] or ["- none: every signal stayed inside its format in the float runs"]
    if p.text is not None:
        out += ["", "## Overflow risks of the proposal", ""]
        out += [f"- {o.message()}" for o in p.overflow_proposal] or ["- none"]
    check = _model_check(p)
    if check:
        cal = p.model.calibration
        out += [
            "",
            "## Cost model",
            "",
            f"Calibrated on {cal.get('samples')} syntheses: mean error {100 * cal.get('fit_mean_rel_error', 0):.1f} % "
            f"on them, {100 * cal.get('leave_one_out_mean_rel_error', 0):.1f} % leave-one-out (worst "
            f"{100 * cal.get('leave_one_out_max_rel_error', 0):.1f} %). On this run:",
            "",
            "| design | estimate | synthesis | error |",
            "|---|---|---|---|",
        ]
        out += [
            f"| {r['design']} | {r['estimate_luts']:.0f} | {r['synthesis_luts']} | {100 * r['rel_error']:+.1f} % |"
            for r in check
        ]
    out.append("")
    return "\n".join(out)


def _file_uses(node: yaml.Node, path: tuple[str | int, ...] = ()) -> list[tuple[tuple[str | int, ...], str]]:
    """The ``use:`` of a subsystem file in the design text: (its path for YamlEditor, the file named)."""
    found: list[tuple[tuple[str | int, ...], str]] = []
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if not isinstance(k, yaml.ScalarNode):
                continue
            if k.value == "use" and isinstance(v, yaml.ScalarNode) and v.value.endswith((".yaml", ".yml")):
                found.append(((*path, "use"), v.value))
            else:
                found += _file_uses(v, (*path, k.value))
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            found += _file_uses(v, (*path, i))
    return found


def relocated(p: Proposal) -> tuple[str, dict[str, bytes]]:
    """proposed.yaml's text as written into the output folder, and the subsystem files to copy beside it
    (path inside the folder -> bytes): see the module docstring."""
    from .edit import YamlEditor

    assert p.text is not None
    home = os.path.abspath(os.path.dirname(p.path))
    files = {os.path.abspath(f): data for f, data in p.files.items()}
    top = os.path.commonpath([home, *files]) if files else home

    def inside(a: str) -> str:
        return PurePosixPath(*Path(os.path.relpath(a, top)).parts).as_posix()

    copies = {inside(a): data for a, data in sorted(files.items())}
    if top == home and "proposed.yaml" not in copies:
        return p.text, copies
    ed = YamlEditor(p.text)
    for path, name in _file_uses(ed.root):
        ed.replace(path, "subsystems/" + inside(os.path.normpath(os.path.join(home, name))))
    return ed.result(), {f"subsystems/{rel}": data for rel, data in copies.items()}


def write_outputs(p: Proposal, folder: Path) -> None:
    """Write the three files into ``folder`` (an empty temporary folder; the caller renames it), and the copies
    of the design's subsystem files that proposed.yaml uses."""
    folder = Path(folder)
    if p.text is not None:
        text, copies = relocated(p)
        (folder / "proposed.yaml").write_text(text, encoding="utf-8")
        for rel, data in copies.items():
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder / rel).write_bytes(data)
    (folder / "wordlength.json").write_text(json.dumps(report_json(p), indent=2, sort_keys=True) + "\n")
    (folder / "report.md").write_text(report_markdown(p), encoding="utf-8")
