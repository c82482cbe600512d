"""``scripts/mm analyze BAG_DIR --out DIR``: metrics and plots from a bag alone.

Rebuilds the run log from the bag (:mod:`mm_bringup.bagread`: EE poses by the description's FK
of the recorded joint states and odometry) and writes into ``DIR``:

- ``metrics.json`` (:func:`mm_bringup.metrics.compute_metrics`, definitions in docs/metrics.md),
- ``runlog.npz`` + ``runlog.json`` (the rebuilt run log, for ``mm compare``),
- ``errors.png``, ``perceptive.png``, ``top_view.png``, ``commands.png``;
- ``view/``: the bag's copy with ``/tf`` (the whole tree), ``/robot_description``, the plan as
  nav_msgs/Path and markers, which opens in Foxglove with the robot in 3D (``--no-view``: not).

Exit codes: 0 success, 2 unreadable bag, missing topic or bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mm_bringup.bagread import BagReadError, read_bag
from mm_bringup.metrics import compute_metrics, is_complete, write_metrics
from mm_bringup.plots import write_plots
from mm_bringup.runlog import RunLog

__all__ = ["AnalysisResult", "METRICS_FILE", "RUNLOG_STEM", "add_arguments", "analyze_bag", "run", "write_run"]

METRICS_FILE = "metrics.json"
RUNLOG_STEM = "runlog"


@dataclass(frozen=True)
class AnalysisResult:
    """What an analysis wrote.

    Attributes:
        metrics: The metrics (as in metrics.json).
        metrics_path: metrics.json.
        runlog_path: The run log's .npz.
        plots: Figure name -> PNG path.
    """

    metrics: dict[str, Any]
    metrics_path: Path
    runlog_path: Path
    plots: dict[str, Path]


def write_run(log: RunLog, out_dir: Path | str, plots: bool = True) -> AnalysisResult:
    """Write metrics.json, the run log and (optionally) the plots of one run into ``out_dir``.

    Runners call this too, so every run directory has the same layout.

    Args:
        log: The run.
        out_dir: Output directory (created).
        plots: Also write the PNG figures.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(log)
    metrics_path = write_metrics(metrics, out / METRICS_FILE)
    runlog_path = log.save(out / RUNLOG_STEM)
    figures = write_plots([log], out, title=log.scenario) if plots else {}
    return AnalysisResult(metrics, metrics_path, runlog_path, figures)


def analyze_bag(bag_dir: Path | str, out_dir: Path | str, scenario: str | None = None,
                method: str | None = None, plots: bool = True, view: bool = False) -> AnalysisResult:
    """Rebuild the run log of a bag and write its metrics, run log and plots.

    Args:
        bag_dir: rosbag2 directory.
        out_dir: Output directory (created).
        scenario: Override of the scenario name (else run.json, else the bag's name).
        method: Override of the method (else run.json).
        plots: Also write the PNG figures.
        view: Also write ``out_dir/view``, the bag with ``/tf`` and the robot added.

    Raises:
        BagReadError: The bag cannot be read or lacks a required topic (or the view bag failed).
    """
    log = read_bag(bag_dir, scenario=scenario, method=method)
    result = write_run(log, out_dir, plots=plots)
    if view:
        from mm_bringup.bagview import VIEW_DIR, replace_view_bag
        from mm_bringup.mcapbag import BagError

        try:
            replace_view_bag(bag_dir, Path(out_dir) / VIEW_DIR, log)
        except BagError as error:
            raise BagReadError(f"view bag: {error}") from error
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm analyze``."""
    parser.add_argument("bag_dir", type=Path, help="rosbag2 directory (MCAP) of one run")
    parser.add_argument("--out", "-o", type=Path, required=True, help="output directory (created)")
    parser.add_argument("--scenario", default=None, help="scenario name (default: run.json next to the bag)")
    parser.add_argument("--method", default=None, help="method name (default: run.json next to the bag)")
    parser.add_argument("--no-plots", action="store_true", help="write metrics.json and the run log only")
    parser.add_argument("--no-view", action="store_true",
                        help="do not write DIR/view (the bag with /tf and the robot, for Foxglove)")


def run(args: argparse.Namespace) -> int:
    """``mm analyze``: 0 on success, 2 on an unreadable bag or a missing topic."""
    try:
        result = analyze_bag(args.bag_dir, args.out, scenario=args.scenario, method=args.method,
                             plots=not args.no_plots, view=not args.no_view)
    except BagReadError as error:
        print(f"mm analyze: {error}", file=sys.stderr)
        return 2
    m = result.metrics

    def mm(value: float | None) -> str:
        return "n/a" if value is None else f"{1e3 * value:.2f} mm"

    done = f"completion {m['completion_time_s']} s" if is_complete(m) else "INCOMPLETE (never reached the end)"
    print(f"mm analyze: {m['scenario']} / {m['method'] or '?'}: progress {m['final_path_progress']}, {done}; "
          f"RMS contour {mm(m['rms_contour_error_m'])}, RMS time {mm(m['rms_time_error_m'])}")
    print(f"mm analyze: wrote {result.metrics_path.parent}/ (metrics.json, runlog.npz, "
          f"{', '.join(p.name for p in result.plots.values())})")
    return 0
