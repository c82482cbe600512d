"""``scripts/mm compare DIR_A DIR_B ... --out REPORT_DIR``: the side-by-side report of several runs.

Each run directory holds ``metrics.json`` and a run log (``runlog.npz`` + ``runlog.json``), as
written by the runners or by ``mm analyze``. The report directory receives:

- ``report.md``: per scenario, the metrics table side by side (progress and completion first, so
  they stand beside every error figure; a run that never completed its path is marked
  INCOMPLETE), the ratios of every method to ``traditional`` (on completed runs only: a robot
  that stalls early has small errors for nothing), the blocked-interval table, the issue-6 target checks (for scenarios named
  ``e1_*`` / ``e2_*``) and the figures;
- the PNG figures, per scenario (``<scenario>/errors.png`` etc., runs overlaid);
- ``report.html``: the same content as plain HTML.

A run directory without a run log still enters the tables (its figures are skipped, with a note).
"""

from __future__ import annotations

import argparse
import html
import json
import os
import sys
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mm_bringup.metrics import is_complete
from mm_bringup.plots import write_plots
from mm_bringup.replay import REPLAY_FILE
from mm_bringup.runlog import RunLog, RunLogError

__all__ = [
    "RATIO_KEYS",
    "ReportError",
    "RunResult",
    "TABLE_KEYS",
    "add_arguments",
    "load_run",
    "render_report",
    "run",
    "target_checks",
]

#: Rows of the metrics table, in order.
TABLE_KEYS: tuple[str, ...] = (
    "final_path_progress", "completion_time_s", "duration_s", "rms_contour_error_m", "max_contour_error_m",
    "rms_time_error_m", "max_time_error_m", "rms_yaw_error_rad", "max_yaw_error_rad", "rms_time_yaw_error_rad",
    "max_cmd_linear_mps", "max_cmd_angular_radps", "max_cmd_joint_radps", "blocked_time_s",
)
#: Metrics whose ratio to the traditional run is reported.
RATIO_KEYS: tuple[str, ...] = (
    "rms_contour_error_m", "max_contour_error_m", "rms_time_error_m", "rms_yaw_error_rad", "max_yaw_error_rad",
    "completion_time_s",
)
BASELINE = "traditional"
#: Rows shown in millimetres (stored in metres in metrics.json).
_MM_KEYS: frozenset[str] = frozenset(k for k in TABLE_KEYS if k.endswith("_error_m"))
#: issue 6 targets: RMS contour ratio perceptive / traditional, by scenario prefix.
CONTOUR_RATIO_TARGETS: dict[str, float] = {"e1": 0.3, "e2": 0.5}
BLOCK_GROWTH_TARGET_M = 0.001
BLOCK_REST_TARGET_S = 0.5
BLOCK_RESUME_TARGET_S = 0.3
COMPLETION_SLACK_S = 1.5


class ReportError(Exception):
    """A run directory cannot be used (the message names it)."""


@dataclass(frozen=True)
class RunResult:
    """One run directory.

    Attributes:
        path: The directory.
        metrics: Its metrics.json.
        log: Its run log, or None if it has none.
        label: Column label (method, made unique).
    """

    path: Path
    metrics: dict[str, Any]
    log: RunLog | None
    label: str


def _find_runlog(directory: Path) -> Path | None:
    preferred = directory / "runlog.npz"
    if preferred.is_file():
        return preferred
    candidates = sorted(p for p in directory.glob("*.npz") if p.with_suffix(".json").is_file())
    return candidates[0] if candidates else None


def load_run(directory: Path | str, label: str | None = None) -> RunResult:
    """Read one run directory.

    Args:
        directory: Holds metrics.json and (optionally) a run log.
        label: Column label; the run's method (else the directory name) when None.

    Raises:
        ReportError: No readable metrics.json, or an unreadable run log.
    """
    path = Path(directory)
    metrics_path = path / "metrics.json"
    if not metrics_path.is_file():
        raise ReportError(f"{path}: no metrics.json (run `mm experiment` or `mm analyze` into it first)")
    try:
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise ReportError(f"{metrics_path}: not readable JSON ({error})") from error
    runlog = _find_runlog(path)
    log = None
    if runlog is not None:
        try:
            log = RunLog.load(runlog)
        except RunLogError as error:
            raise ReportError(str(error)) from error
    return RunResult(path, metrics, log, label or metrics.get("method") or path.name)


def _unique_labels(runs: list[RunResult]) -> list[RunResult]:
    """Labels unique within each scenario (the tables and figures are per scenario): the method, and
    where two runs of one scenario share it, the shortest tail of their paths that tells them apart."""
    by_scenario: dict[str, list[int]] = {}
    for i, r in enumerate(runs):
        by_scenario.setdefault(str(r.metrics.get("scenario") or "unnamed"), []).append(i)
    labels = [r.label for r in runs]
    for indices in by_scenario.values():
        for label in {labels[i] for i in indices}:
            same = [i for i in indices if labels[i] == label]
            if len(same) < 2:
                continue
            for depth in range(1, 20):
                tails = ["/".join(runs[i].path.resolve().parts[-depth:]) for i in same]
                if len(set(tails)) == len(tails):
                    break
            for i, tail in zip(same, tails):
                labels[i] = f"{label} ({tail})"
    return [RunResult(r.path, r.metrics, r.log, label) for r, label in zip(runs, labels)]


def _key_label(key: str) -> str:
    """A table row's name with its unit: errors in mm (as the README quotes them)."""
    if key in _MM_KEYS:
        return key[:-2] + " [mm]"
    return key


def _cell(key: str, value: Any) -> str:
    if key in _MM_KEYS and isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{1e3 * value:.4g}"
    return _fmt(value)


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:.4g}"
    return str(value)


def _ratio(a: Any, b: Any) -> float | None:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b != 0:
        return float(a) / float(b)
    return None


def _base_blocks(metrics: dict[str, Any]) -> list[dict[str, Any]]:
    return [b for b in metrics.get("blocked_intervals", []) if b.get("subsystem") == "base"]


def target_checks(scenario: str, runs: Sequence[RunResult]) -> list[tuple[str, str, str, str]]:
    """issue 6 targets, ``perceptive`` vs ``traditional``, for one scenario.

    Args:
        scenario: Its name; the contour-ratio target applies to names starting ``e1`` / ``e2``.
        runs: The scenario's runs.

    Returns:
        Rows ``(target, required, measured, verdict)``; verdict ``pass``, ``MISS`` or ``n/a``.
    """
    by_method = {r.metrics.get("method"): r.metrics for r in runs}
    per, trad = by_method.get("perceptive"), by_method.get(BASELINE)
    if per is None or trad is None:
        return []
    rows: list[tuple[str, str, str, str]] = []

    def verdict(ok: bool | None) -> str:
        return "n/a" if ok is None else ("pass" if ok else "MISS")

    prefix = scenario.split("_", 1)[0].lower()
    if prefix in CONTOUR_RATIO_TARGETS:
        limit = CONTOUR_RATIO_TARGETS[prefix]
        incomplete = [name for name, m in (("perceptive", per), (BASELINE, trad)) if not is_complete(m)]
        if incomplete:
            rows.append(("RMS contour error perceptive / traditional", f"≤ {limit}",
                         f"— ({' and '.join(incomplete)} INCOMPLETE: no ratio)", "n/a"))
        else:
            ratio = _ratio(per.get("rms_contour_error_m"), trad.get("rms_contour_error_m"))
            rows.append(("RMS contour error perceptive / traditional", f"≤ {limit}", _fmt(ratio),
                         verdict(None if ratio is None else ratio <= limit)))
    for block in _base_blocks(per):
        where = f"base block at {block['start_s']:.2f} s"
        growth, rest, resume = block.get("error_growth_m"), block.get("rest_latency_s"), block.get("resume_latency_s")
        rows.append((f"{where}: EE error growth", f"≤ {BLOCK_GROWTH_TARGET_M * 1e3:g} mm",
                     "—" if growth is None else f"{growth * 1e3:.3g} mm",
                     verdict(None if growth is None else growth <= BLOCK_GROWTH_TARGET_M)))
        rows.append((f"{where}: both at rest", f"≤ {BLOCK_REST_TARGET_S} s", _fmt(rest),
                     verdict(rest is not None and rest <= BLOCK_REST_TARGET_S)))
        rows.append((f"{where}: resumes after removal", f"≤ {BLOCK_RESUME_TARGET_S} s", _fmt(resume),
                     verdict(resume is not None and resume <= BLOCK_RESUME_TARGET_S)))
    c_per, c_trad = per.get("completion_time_s"), trad.get("completion_time_s")
    blocked = float(per.get("blocked_time_s") or 0.0)
    if c_trad is not None:
        limit_s = c_trad + blocked + COMPLETION_SLACK_S
        rows.append(("completion time perceptive", f"≤ {limit_s:.3g} s (traditional + blocked + 1.5 s)",
                     _fmt(c_per), verdict(c_per is not None and c_per <= limit_s)))
    else:
        rows.append(("completion time perceptive", "≤ traditional + blocked + 1.5 s",
                     f"{_fmt(c_per)} (traditional never completed)", "n/a"))
    return rows


# ------------------------------------------------------------------ document model
Block = tuple  # ("h", level, text) | ("p", text) | ("table", header, rows) | ("img", relpath, caption)


def _to_markdown(blocks: list[Block]) -> str:
    lines: list[str] = []
    for block in blocks:
        kind = block[0]
        if kind == "h":
            lines += ["#" * block[1] + " " + block[2], ""]
        elif kind == "p":
            lines += [block[1], ""]
        elif kind == "table":
            header, rows = block[1], block[2]
            lines.append("| " + " | ".join(header) + " |")
            lines.append("|" + "|".join("---" for _ in header) + "|")
            lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows]
            lines.append("")
        elif kind == "img":
            lines += [f"![{block[2]}]({block[1]})", ""]
        elif kind == "links":
            lines += [block[1] + ", ".join(f"[{label}]({target})" for label, target in block[2]), ""]
    return "\n".join(lines)


def _to_html(blocks: list[Block], title: str) -> str:
    out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>", f"<title>{html.escape(title)}</title>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse}"
           "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}td:first-child{text-align:left}"
           "img{max-width:100%}</style>", "</head><body>"]
    for block in blocks:
        kind = block[0]
        if kind == "h":
            out.append(f"<h{block[1]}>{html.escape(block[2])}</h{block[1]}>")
        elif kind == "p":
            out.append(f"<p>{html.escape(block[1])}</p>")
        elif kind == "table":
            out.append("<table><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in block[1]) + "</tr>")
            for row in block[2]:
                out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>")
            out.append("</table>")
        elif kind == "img":
            out.append(f"<figure><img src='{html.escape(block[1])}' alt='{html.escape(block[2])}'>"
                       f"<figcaption>{html.escape(block[2])}</figcaption></figure>")
        elif kind == "links":
            out.append("<p>" + html.escape(block[1]) + ", ".join(
                f"<a href='{html.escape(target)}'>{html.escape(label)}</a>" for label, target in block[2]) + "</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _scenario_blocks(scenario: str, runs: list[RunResult], out: Path) -> list[Block]:
    blocks: list[Block] = [("h", 2, f"Scenario {scenario}")]
    labels = [r.label if is_complete(r.metrics) else f"{r.label} (INCOMPLETE)" for r in runs]
    blocks.append(("p", "Runs: " + ", ".join(f"{r.label} = {r.path}" for r in runs)))
    replays = [(r.label, r.path / REPLAY_FILE) for r in runs if (r.path / REPLAY_FILE).is_file()]
    if replays:
        blocks.append(("links", "Replays (3D, open in a browser): ",
                       [(label, os.path.relpath(path, out)) for label, path in replays]))
    incomplete = [r.label for r in runs if not is_complete(r.metrics)]
    if incomplete:
        blocks.append(("p", f"INCOMPLETE (never reached the end of its path; its errors are over the part it "
                            f"drove): {', '.join(incomplete)}."))
    rows = [[_key_label(key)] + [_cell(key, r.metrics.get(key)) for r in runs] for key in TABLE_KEYS]
    blocks.append(("table", ["metric"] + labels, rows))

    baseline = [r for r in runs if r.metrics.get("method") == BASELINE]
    others = [r for r in runs if r.metrics.get("method") != BASELINE]
    if baseline and others:
        base = baseline[0]
        blocks.append(("h", 3, f"Ratios to {BASELINE}"))
        blocks.append(("p", "On completed runs only: a ratio with an INCOMPLETE run is left out."))

        def ratio_cell(r: RunResult, key: str) -> str:
            if not (is_complete(r.metrics) and is_complete(base.metrics)):
                return "— (incomplete)"
            return _fmt(_ratio(r.metrics.get(key), base.metrics.get(key)))

        ratio_rows = [[key] + [ratio_cell(r, key) for r in others] for key in RATIO_KEYS]
        blocks.append(("table", ["metric"] + [f"{r.label} / {base.label}" for r in others], ratio_rows))

    block_rows = []
    for r in runs:
        for b in r.metrics.get("blocked_intervals", []):
            growth = b.get("error_growth_m")
            block_rows.append([r.label, b.get("subsystem"), _fmt(b.get("start_s")), _fmt(b.get("end_s")),
                               "—" if growth is None else f"{growth * 1e3:.3g}", _fmt(b.get("rest_latency_s")),
                               _fmt(b.get("resume_latency_s"))])
    if block_rows:
        blocks.append(("h", 3, "Blocked intervals"))
        blocks.append(("table", ["run", "subsystem", "start [s]", "end [s]", "error growth [mm]",
                                 "rest latency [s]", "resume latency [s]"], block_rows))

    checks = target_checks(scenario, runs)
    if checks:
        blocks.append(("h", 3, "Targets (issue 6), perceptive vs traditional"))
        blocks.append(("table", ["target", "required", "measured", "verdict"], [list(c) for c in checks]))

    with_logs = [r for r in runs if r.log is not None]
    missing = [r.label for r in runs if r.log is None]
    if missing:
        blocks.append(("p", f"No run log for {', '.join(missing)}: not in the figures."))
    if with_logs:
        folder = _safe_name(scenario)
        figures = write_plots([r.log for r in with_logs], out / folder, title=scenario,
                              labels=[r.label for r in with_logs])
        captions = {"errors": "EE position (contour and time) and yaw error over time",
                    "perceptive": "s*, s_b, s_a over time", "top_view": "top view of EE and base paths",
                    "commands": "commands over time"}
        blocks.append(("h", 3, "Figures"))
        for name, path in figures.items():
            blocks.append(("img", path.relative_to(out).as_posix(), f"{scenario}: {captions.get(name, name)}"))
    return blocks


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "run"


def render_report(run_dirs: Sequence[Path | str], out_dir: Path | str) -> dict[str, Path]:
    """Write report.md, report.html and the figures of several runs into ``out_dir``.

    Args:
        run_dirs: Run directories (metrics.json + run log).
        out_dir: Report directory (created).

    Returns:
        ``{"markdown": report.md, "html": report.html}``.

    Raises:
        ReportError: A run directory is unusable.
    """
    if not run_dirs:
        raise ReportError("compare needs at least one run directory")
    out = Path(out_dir)
    runs = _unique_labels([load_run(d) for d in run_dirs])  # every run readable before anything is written
    out.mkdir(parents=True, exist_ok=True)
    by_scenario: OrderedDict[str, list[RunResult]] = OrderedDict()
    for r in runs:
        by_scenario.setdefault(str(r.metrics.get("scenario") or "unnamed"), []).append(r)
    title = "mm comparison: " + ", ".join(by_scenario)
    blocks: list[Block] = [("h", 1, title),
                           ("p", "Errors in mm, other metrics SI (m, rad, s); definitions in docs/metrics.md. "
                                 "Contour error: distance of the EE to the reference path; time error: "
                                 "distance to the reference at the same time. Figure colours follow the "
                                 "method; error axes are logarithmic.")]
    for scenario, scenario_runs in by_scenario.items():
        blocks += _scenario_blocks(scenario, scenario_runs, out)
    md_path = out / "report.md"
    md_path.write_text(_to_markdown(blocks), encoding="utf-8")
    html_path = out / "report.html"
    html_path.write_text(_to_html(blocks, title), encoding="utf-8")
    return {"markdown": md_path, "html": html_path}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm compare``."""
    parser.add_argument("run_dirs", nargs="+", type=Path, help="run directories (metrics.json + runlog.npz)")
    parser.add_argument("--out", "-o", type=Path, required=True, help="report directory (created)")


def run(args: argparse.Namespace) -> int:
    """``mm compare``: 0 on success, 2 on an unusable run directory."""
    try:
        paths = render_report(args.run_dirs, args.out)
    except ReportError as error:
        print(f"mm compare: {error}", file=sys.stderr)
        return 2
    print(f"mm compare: report written to {paths['markdown']} (and {paths['html'].name})")
    return 0
