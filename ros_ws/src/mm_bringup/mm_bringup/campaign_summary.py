"""The campaign's summary and its tables (pure: recomputable from ``campaign.json``'s runs alone).

Definitions (docs/campaign.md); the *twin* of a run is the run of the same scenario with
``traditional``; a run is *crashed* when it has an ``error``:

- ``deadlocks``: runs (not crashed) with ``final_path_progress`` below ``PROGRESS_DONE`` (or
  none) whose twin (not crashed) reached it.
- ``incomplete``: runs (not crashed) that never completed their path (``completion_time_s`` null).
- ``violations``: runs with at least one violated invariant (``violations_by_name``: per name).
- ``supervisor_faults``: runs in which the controller's supervisor stopped the robot (the last line
  of safety acted: the laws needed it; not a violation by itself).
- ``completion_ok_pct``: of the runs whose twin completed (``completion_time_s`` not null), the
  percentage that completed within twin + the run's ``blocked_time_s`` + ``COMPLETION_SLACK_S``
  (a crashed or uncompleted run is not ok); over ``completion_ok_over`` runs.
- ``ratio_median``, ``ratio_p90``: RMS contour error over the twin's, on the runs where both
  completed (``ratio_over`` of them); p90 by linear interpolation (numpy's default).
- ``path_length_ratio_median``: the plan's path length over the twin's (not crashed): below 1 the
  plan took less of the operator's motion (a bounded backlog refuses input while the robot lags).
- ``blocks``: the blocked intervals that engaged (the obstacle stopped something); of them
  ``blocks_rest_ok_pct`` came to rest within ``BLOCK_REST_S``, ``blocks_growth_ok_pct`` kept the
  EE contour error growth within ``BLOCK_GROWTH_M``, ``blocks_resume_ok_pct`` moved again within
  ``BLOCK_RESUME_S`` of the removal (metrics.json's ``rest_latency_s``, ``error_growth_m``,
  ``resume_latency_s``; a missing figure is not ok).

A failing run (failure file) is a crashed run, a deadlock or a run with a violation; a completion
miss is listed in the tables but is not a failure (its time varies between graph runs).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mm_bringup.invariants import INVARIANTS

#: Targets of a blocked interval: at rest within this [s] ...
BLOCK_REST_S = 0.5
#: ... the EE contour error grown by at most this [m] ...
BLOCK_GROWTH_M = 0.002
#: ... and moving again within this of the removal [s].
BLOCK_RESUME_S = 0.3

__all__ = [
    "BASELINE",
    "COMPLETION_SLACK_S",
    "PROGRESS_DONE",
    "completion_allowed_s",
    "failure_kinds",
    "render_markdown",
    "summarize",
    "twins",
]

BASELINE = "traditional"
#: A run has reached the end of its path at this final progress [-].
PROGRESS_DONE = 0.99
#: Completion may exceed the twin's by the blocked time plus this [s].
COMPLETION_SLACK_S = 1.5


def _crashed(run: Mapping[str, Any]) -> bool:
    return bool(run.get("error"))


def _reached(run: Mapping[str, Any]) -> bool:
    progress = run.get("final_path_progress")
    return not _crashed(run) and progress is not None and progress >= PROGRESS_DONE


def _completed(run: Mapping[str, Any]) -> bool:
    return not _crashed(run) and run.get("completion_time_s") is not None


def twins(runs: Sequence[Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    """Scenario name -> its traditional run."""
    return {r["scenario"]: r for r in runs if r.get("method") == BASELINE}


def completion_allowed_s(run: Mapping[str, Any], twin: Mapping[str, Any] | None) -> float | None:
    """The latest completion that is ok [s] (null when the twin did not complete)."""
    if twin is None or not _completed(twin):
        return None
    return float(twin["completion_time_s"]) + float(run.get("blocked_time_s") or 0.0) + COMPLETION_SLACK_S


def is_deadlock(run: Mapping[str, Any], twin: Mapping[str, Any] | None) -> bool:
    """Below PROGRESS_DONE although the traditional twin reached it (neither crashed)."""
    return twin is not None and not _crashed(run) and not _reached(run) and _reached(twin)


def failure_kinds(run: Mapping[str, Any], twin: Mapping[str, Any] | None) -> list[str]:
    """Why a run fails: ``crash``, ``deadlock`` and its violation names (empty: it passes)."""
    if _crashed(run):
        return ["crash"]
    kinds = ["deadlock"] if is_deadlock(run, twin) else []
    return kinds + list(run.get("violations") or [])


def _ratio(run: Mapping[str, Any], twin: Mapping[str, Any] | None, key: str) -> float | None:
    if twin is None or _crashed(run) or _crashed(twin):
        return None
    a, b = run.get(key), twin.get(key)
    if a is None or b is None or not b > 0.0:
        return None
    return float(a) / float(b)


def contour_ratio(run: Mapping[str, Any], twin: Mapping[str, Any] | None) -> float | None:
    """RMS contour error over the twin's, only when both completed."""
    if twin is None or not (_completed(run) and _completed(twin)):
        return None
    return _ratio(run, twin, "rms_contour_error_m")


def _pct(hits: int, over: int) -> float | None:
    return 100.0 * hits / over if over else None


def _quantile(values: list[float], q: float) -> float | None:
    return float(np.quantile(np.asarray(values, dtype=float), q)) if values else None


def summarize(runs: Sequence[Mapping[str, Any]], methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The per-method summary of a campaign's runs (see the module docstring)."""
    twin_of = twins(runs)
    out: dict[str, dict[str, Any]] = {}
    for method in methods:
        mine = [r for r in runs if r.get("method") == method]
        ok_over = ok_hits = 0
        ratios: list[float] = []
        lengths: list[float] = []
        by_name = {name: 0 for name in INVARIANTS}
        for r in mine:
            twin = twin_of.get(r["scenario"])
            for name in r.get("violations") or []:
                by_name[name] = by_name.get(name, 0) + 1
            allowed = completion_allowed_s(r, twin)
            if allowed is not None:
                ok_over += 1
                ok_hits += int(_completed(r) and float(r["completion_time_s"]) <= allowed + 1e-9)
            ratio = contour_ratio(r, twin)
            if ratio is not None:
                ratios.append(ratio)
            length = _ratio(r, twin, "path_length_s")
            if length is not None:
                lengths.append(length)
        blocks = [b for r in mine for b, engaged in zip(r.get("blocked_intervals") or [],
                                                        r.get("blocks_engaged") or [])
                  if engaged]
        rest_ok = sum(b.get("rest_latency_s") is not None and b["rest_latency_s"] <= BLOCK_REST_S for b in blocks)
        growth_ok = sum(b.get("error_growth_m") is not None and b["error_growth_m"] <= BLOCK_GROWTH_M for b in blocks)
        resume_ok = sum(b.get("resume_latency_s") is not None and b["resume_latency_s"] <= BLOCK_RESUME_S
                        for b in blocks)
        out[method] = {
            "runs": len(mine),
            "crashed": sum(_crashed(r) for r in mine),
            "incomplete": sum(not _crashed(r) and not _completed(r) for r in mine),
            "deadlocks": sum(is_deadlock(r, twin_of.get(r["scenario"])) for r in mine),
            "violations": sum(bool(r.get("violations")) for r in mine),
            "violations_by_name": by_name,
            "supervisor_faults": sum(bool(r.get("supervisor_faults")) for r in mine),
            "completion_ok_pct": _pct(ok_hits, ok_over),
            "completion_ok_over": ok_over,
            "ratio_median": _quantile(ratios, 0.5),
            "ratio_p90": _quantile(ratios, 0.9),
            "ratio_over": len(ratios),
            "path_length_ratio_median": _quantile(lengths, 0.5),
            "blocks": len(blocks),
            "blocks_rest_ok_pct": _pct(rest_ok, len(blocks)),
            "blocks_growth_ok_pct": _pct(growth_ok, len(blocks)),
            "blocks_resume_ok_pct": _pct(resume_ok, len(blocks)),
        }
    return out


# --------------------------------------------------------------------------- markdown
def _f(value: Any, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{value:.{digits}g}"
    return str(value)


def _mm(value: Any) -> str:
    return "—" if value is None else f"{1e3 * float(value):.2f}"


def _progress(run: Mapping[str, Any]) -> str:
    """The run's final progress, marked INCOMPLETE when it never completed its path."""
    if _crashed(run):
        return "CRASHED"
    p = run.get("final_path_progress")
    text = "—" if p is None else f"{p:.3f}"
    return text if _completed(run) else f"**{text} INCOMPLETE**"


def _after_stop(run: Mapping[str, Any]) -> str:
    seconds = run.get("after_stop_s")
    if not seconds:
        return "—"
    return f"{seconds:.2f} ({run.get('after_stop_max_command') or 0.0:.2g})"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows]
    return lines + [""]


def render_markdown(campaign: Mapping[str, Any]) -> str:
    """``campaign.md``: the summary and the runs as tables, worst cases first."""
    runs = campaign["runs"]
    methods = list(campaign["methods"])
    summary = campaign["summary"]
    twin_of = twins(runs)
    n_scen = len({r["scenario"] for r in runs})
    lines = [f"# mm campaign: seed {campaign['seed']}, {n_scen} scenarios × {len(methods)} methods "
             f"({campaign['runner']})", "",
             "Definitions: docs/campaign.md. A run is INCOMPLETE when it never completed its path (no "
             f"completion time); a deadlock is a run below a final progress of {PROGRESS_DONE} whose "
             "traditional twin reached it. Every error figure stands beside the run's progress and completion "
             "time, and ratios to `traditional` are taken on runs where both completed only.", ""]
    timing = campaign.get("timing") or {}
    if timing:
        lines += [f"Speed: {timing.get('runs', 0)} runs in {_f(timing.get('wall_s'), 4)} s wall on {timing.get('jobs')} "
                  f"job(s): {_f(timing.get('runs_per_min_per_core'))} runs per minute per core "
                  f"({_f(timing.get('runs_per_cpu_min'))} per CPU-minute of the runs).", ""]
    lines += ["## Summary", ""]
    header = ["method", "runs", "crashed", "incomplete", "deadlocks", "runs with violations",
              "runs the supervisor stopped", "completion ok", "RMS contour ratio median / p90",
              "path length ratio median"]
    rows = []
    for m in methods:
        s = summary[m]
        ok = "—" if s["completion_ok_pct"] is None else f"{s['completion_ok_pct']:.0f} % of {s['completion_ok_over']}"
        ratio = ("—" if s["ratio_median"] is None
                 else f"{s['ratio_median']:.3g} / {s['ratio_p90']:.3g} over {s['ratio_over']}")
        rows.append([m, s["runs"], s["crashed"], s["incomplete"], s["deadlocks"], s["violations"],
                     s.get("supervisor_faults", 0), ok, ratio, _f(s["path_length_ratio_median"])])
    lines += _table(header, rows)
    lines += ["Deadlocks count the runs below the progress mark whose traditional twin reached it; completion "
              "ok and the ratios are over the runs named beside them (the twin completed; both completed).", ""]
    lines += ["### Blocked intervals that engaged", ""]
    lines += _table(["method", "blocks", f"at rest ≤ {BLOCK_REST_S} s", f"EE growth ≤ {1000 * BLOCK_GROWTH_M:g} mm",
                     f"resumed ≤ {BLOCK_RESUME_S} s"],
                    [[m, summary[m].get("blocks", 0)] + [
                        "—" if summary[m].get(k) is None else f"{summary[m][k]:.0f} %"
                        for k in ("blocks_rest_ok_pct", "blocks_growth_ok_pct", "blocks_resume_ok_pct")]
                     for m in methods])
    lines += ["### Violations by invariant (runs)", ""]
    lines += _table(["method", *INVARIANTS], [[m, *[summary[m]["violations_by_name"].get(n, 0) for n in INVARIANTS]]
                                              for m in methods])

    failing = []
    for r in runs:
        kinds = failure_kinds(r, twin_of.get(r["scenario"]))
        if kinds:
            failing.append((r, kinds))

    def severity(item: tuple[Mapping[str, Any], list[str]]) -> tuple:
        r, kinds = item
        return (-int("crash" in kinds), -len(kinds), r.get("final_path_progress") or 0.0, r["scenario"], r["method"])

    lines += [f"## Failing runs ({len(failing)}), worst first", ""]
    if failing:
        rows = []
        for r, kinds in sorted(failing, key=severity):
            twin = twin_of.get(r["scenario"])
            rows.append([r["scenario"], r["method"], ", ".join(kinds), _progress(r), _f(r.get("completion_time_s"), 4),
                         _f(None if twin is None else twin.get("completion_time_s"), 4),
                         _mm(r.get("rms_contour_error_m")), _mm(r.get("max_contour_error_m")),
                         ", ".join(f"{k} {v:.2f}" for k, v in (r.get("violation_first_s") or {}).items()) or "—",
                         _after_stop(r),
                         f"failures/{r['scenario']}__{r['method']}.yaml"])
        lines += _table(["scenario", "method", "failure", "progress", "completion [s]", "traditional completion [s]",
                         "RMS contour [mm]", "max contour [mm]", "first violation [s]",
                         "moving after stop [s] (max command)", "replay"], rows)
    else:
        lines += ["None.", ""]

    misses = []
    for r in runs:
        allowed = completion_allowed_s(r, twin_of.get(r["scenario"]))
        if allowed is None:
            continue
        done = r.get("completion_time_s")
        if done is None or done > allowed + 1e-9:
            misses.append((math.inf if done is None else done - allowed, r, allowed))
    lines += [f"## Completion misses ({len(misses)}), latest first", ""]
    if misses:
        rows = [[r["scenario"], r["method"], _progress(r), _f(r.get("completion_time_s"), 4), f"{allowed:.4g}",
                 "never" if excess == math.inf else f"+{excess:.3g}", _mm(r.get("rms_contour_error_m"))]
                for excess, r, allowed in sorted(misses, key=lambda x: (-x[0], x[1]["scenario"], x[1]["method"]))]
        lines += _table(["scenario", "method", "progress", "completion [s]", "allowed [s]", "late by [s]",
                         "RMS contour [mm]"], rows)
    else:
        lines += ["None.", ""]

    ratios = []
    for r in runs:
        if r["method"] == BASELINE:
            continue
        ratio = contour_ratio(r, twin_of.get(r["scenario"]))
        if ratio is not None:
            ratios.append((ratio, r))
    lines += ["## RMS contour ratio to traditional, highest first (completed pairs only)", ""]
    if ratios:
        rows = [[r["scenario"], r["method"], f"{ratio:.3g}", _mm(r.get("rms_contour_error_m")),
                 _mm(twin_of[r["scenario"]].get("rms_contour_error_m")), _f(r.get("completion_time_s"), 4),
                 _f(twin_of[r["scenario"]].get("completion_time_s"), 4)]
                for ratio, r in sorted(ratios, key=lambda x: (-x[0], x[1]["scenario"], x[1]["method"]))]
        lines += _table(["scenario", "method", "ratio", "RMS contour [mm]", "traditional RMS [mm]",
                         "completion [s]", "traditional completion [s]"], rows)
    else:
        lines += ["No completed pair.", ""]

    lines += ["## All runs", ""]
    rows = []
    for r in runs:
        engaged = r.get("blocks_engaged") or []
        blocks = ", ".join(f"{b['subsystem']} {b['start_s']:.1f}-{b['end_s']:.1f} s{'' if e else ' (blocked nothing)'}"
                           for b, e in zip(r.get("blocked_intervals") or [], engaged)) or "—"
        rows.append([r["scenario"], r["method"], _progress(r), _f(r.get("completion_time_s"), 4),
                     _mm(r.get("rms_contour_error_m")), _mm(r.get("max_contour_error_m")),
                     _f(r.get("path_length_s")), blocks, ", ".join(r.get("violations") or []) or "—",
                     (r.get("error") or "").splitlines()[0] if r.get("error") else ""])
    lines += _table(["scenario", "method", "progress", "completion [s]", "RMS contour [mm]", "max contour [mm]",
                     "path length [m of s]", "blocks", "violations", "error"], rows)
    return "\n".join(lines)
