"""Fig. 4/5-style figures of one or several runs (PNG, matplotlib Agg, no pyplot state).

- ``errors.png``: EE position error over time, as contour error (distance to the reference path)
  and as time error (distance to the reference at the same time), and the yaw error (contour);
  runs overlaid, blocked intervals shaded. The axes are logarithmic: methods whose errors differ
  by 50x (E1) stay readable side by side, none is a flat line at the bottom of the worst one's scale.
- ``perceptive.png``: s*, s_b, s_a over time (one panel per run) beside the EE's tracked progress.
- ``top_view.png``: x-y view, two panels each scaled to its own paths: the reference path with the
  EE paths, and the base paths (a base that travels metres does not shrink a centimetre EE path).
- ``commands.png``: base (v, omega) and the largest arm joint velocity command over time.

Time axes are seconds since each run's first sample. A run's colour follows its method (the same
in every figure and report); its legend label is its method unless ``labels`` says otherwise.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mm_bringup.metrics import ErrorSeries, error_series
from mm_bringup.runlog import RunLog

__all__ = [
    "PLOT_FILES",
    "plot_commands",
    "plot_errors",
    "plot_perceptive",
    "plot_top_view",
    "run_label",
    "write_plots",
]

#: File names written by :func:`write_plots`, by figure.
PLOT_FILES: dict[str, str] = {
    "errors": "errors.png",
    "perceptive": "perceptive.png",
    "top_view": "top_view.png",
    "commands": "commands.png",
}

_BLOCK_COLOURS = {"base": "tab:red", "arm": "tab:purple"}
_METHOD_COLOURS = {"traditional": "tab:orange", "perceptive": "tab:blue", "perceptive_paper": "tab:green"}
_DPI = 110


def run_label(log: RunLog) -> str:
    """Legend label of a run: its method (and scenario if several are compared)."""
    return log.method or log.scenario or "run"


def _labels(logs: Sequence[RunLog], labels: Sequence[str] | None) -> list[str]:
    return list(labels) if labels is not None else [run_label(log) for log in logs]


def _colours(logs: Sequence[RunLog]) -> list[str]:
    spare = iter(["tab:gray", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"] * 4)
    return [_METHOD_COLOURS.get(log.method) or next(spare) for log in logs]


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=_DPI)
    return path


def _shade_blocks(ax, logs: Sequence[RunLog]) -> None:  # noqa: ANN001 - matplotlib Axes
    labelled: set[str] = set()
    shaded: set[tuple[float, float, str]] = set()
    for log in logs:
        for block in log.blocked_intervals:
            span = (round(block.start_s - log.t[0], 3), round(block.end_s - log.t[0], 3), block.subsystem)
            if span in shaded:  # the same block in several runs: shade once
                continue
            shaded.add(span)
            label = f"{block.subsystem} blocked" if block.subsystem not in labelled else None
            labelled.add(block.subsystem)
            ax.axvspan(span[0], span[1], color=_BLOCK_COLOURS[block.subsystem], alpha=0.12, label=label, lw=0)


_LOG_FLOOR_MM = 0.01  # errors below 10 µm are drawn at the floor of the log axes


def plot_errors(logs: Sequence[RunLog], path: Path | str, series: Sequence[ErrorSeries] | None = None,
                title: str = "", labels: Sequence[str] | None = None) -> Path:
    """EE contour, time and yaw errors over time, runs overlaid.

    Args:
        logs: Runs to overlay.
        path: PNG to write.
        series: Their error series (computed when None).
        title: Figure title.
        labels: Legend labels (default: each run's method).
    """
    series = list(series) if series is not None else [error_series(log) for log in logs]
    fig = Figure(figsize=(9, 8), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    top = [_LOG_FLOOR_MM * 10] * 3
    low = [np.inf] * 3  # the smallest 10th percentile of any run: the axis starts a little below it
    for log, err, colour, label in zip(logs, series, _colours(logs), _labels(logs, labels)):
        tau = log.t - log.t[0]
        values = (1e3 * err.contour_m, 1e3 * err.time_m, np.degrees(np.abs(err.yaw_contour_rad)))
        for k, (ax, y) in enumerate(zip(axes, values)):
            y = np.maximum(np.asarray(y, dtype=float), _LOG_FLOOR_MM)
            ax.plot(tau, y, color=colour, label=label)
            if np.any(np.isfinite(y)):
                top[k] = max(top[k], float(np.nanmax(y)))
                low[k] = min(low[k], float(np.nanpercentile(y, 10)))
    axes[0].set_ylabel("contour error [mm]")
    axes[1].set_ylabel("time error [mm]")
    axes[2].set_ylabel("|yaw error| [deg]")
    axes[2].set_xlabel("time [s]")
    for ax, high, bottom in zip(axes, top, low):
        ax.set_yscale("log")
        ax.set_ylim(min(max(_LOG_FLOOR_MM, 0.3 * bottom), high / 10.0), high * 1.5)
        _shade_blocks(ax, logs)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small")
    fig.suptitle(title or "EE tracking errors (contour: distance to the path; time: vs the reference at t)")
    return _save(fig, Path(path))


def plot_perceptive(logs: Sequence[RunLog], path: Path | str, series: Sequence[ErrorSeries] | None = None,
                    title: str = "", labels: Sequence[str] | None = None) -> Path:
    """s*, s_b, s_a over time, one panel per run, with the EE's tracked progress along the path.

    Args:
        logs: Runs.
        path: PNG to write.
        series: Their error series (computed when None).
        title: Figure title.
    """
    series = list(series) if series is not None else [error_series(log) for log in logs]
    fig = Figure(figsize=(9, 2.6 * len(logs) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(logs), 1, sharex=True, squeeze=False)[:, 0])
    for ax, log, err, label in zip(axes, logs, series, _labels(logs, labels)):
        tau = log.t - log.t[0]
        ax.plot(tau, err.progress_s, color="k", lw=1, ls=":", label="EE progress (measured)")
        if np.any(np.isfinite(log.s_star)):
            ax.plot(tau, log.s_star, color="tab:blue", lw=2, label="s*")
            ax.plot(tau, log.s_b, color="tab:red", lw=1, ls="--", label="s_b")
            ax.plot(tau, log.s_a, color="tab:green", lw=1, ls="-.", label="s_a")
        else:
            ax.text(0.02, 0.85, "no perceptive reference (time-indexed)", transform=ax.transAxes, fontsize="small")
        _shade_blocks(ax, [log])
        ax.set_ylabel("s [m]")
        ax.set_title(label, fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "Perceptive reference s*, base progress s_b, arm progress s_a")
    return _save(fig, Path(path))


def plot_top_view(logs: Sequence[RunLog], path: Path | str, title: str = "",
                  labels: Sequence[str] | None = None) -> Path:
    """Top view (x-y in odom), two panels each scaled to its own data: the reference path with the
    EE paths, and the base paths (start marked).

    Args:
        logs: Runs (the first one's reference path is drawn, and any that differs from it).
        path: PNG to write.
        title: Figure title.
        labels: Legend labels (default: each run's method).
    """
    fig = Figure(figsize=(12, 6), layout="constrained")
    ax_ee, ax_base = fig.subplots(1, 2)
    drawn: list[np.ndarray] = []
    for log in logs:
        ref = log.ref_positions
        if not any(r.shape == ref.shape and np.allclose(r, ref) for r in drawn):
            ax_ee.plot(ref[:, 0], ref[:, 1], color="k", lw=3, alpha=0.35, label="reference" if not drawn else None)
            drawn.append(ref)
    for log, colour, label in zip(logs, _colours(logs), _labels(logs, labels)):
        ax_ee.plot(log.ee_positions[:, 0], log.ee_positions[:, 1], color=colour, lw=1.2, label=label)
        ax_base.plot(log.base_pose[:, 0], log.base_pose[:, 1], color=colour, lw=1.2, label=label)
        ax_base.plot(log.base_pose[0, 0], log.base_pose[0, 1], "o", color=colour, ms=4)
    for ax, what in ((ax_ee, "EE path and reference"), (ax_base, "base path (o: start)")):
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        ax.set_title(what, fontsize="medium")
    fig.suptitle(title or "Top view")
    return _save(fig, Path(path))


def plot_commands(logs: Sequence[RunLog], path: Path | str, title: str = "",
                  labels: Sequence[str] | None = None) -> Path:
    """Base (v, omega) and max |arm joint velocity| commands over time, runs overlaid.

    Args:
        logs: Runs.
        path: PNG to write.
        title: Figure title.
    """
    fig = Figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for log, colour, label in zip(logs, _colours(logs), _labels(logs, labels)):
        tau = log.t - log.t[0]
        axes[0].plot(tau, log.cmd_base[:, 0], color=colour, label=label)
        axes[1].plot(tau, log.cmd_base[:, 1], color=colour, label=label)
        with np.errstate(invalid="ignore"):
            arm = np.abs(log.cmd_arm)
            arm_max = np.where(np.all(np.isnan(arm), axis=1), np.nan, np.nanmax(np.nan_to_num(arm, nan=-1.0), axis=1))
        axes[2].plot(tau, arm_max, color=colour, label=label)
    axes[0].set_ylabel("v command [m/s]")
    axes[1].set_ylabel("ω command [rad/s]")
    axes[2].set_ylabel("max |q̇ command| [rad/s]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        _shade_blocks(ax, logs)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small")
    fig.suptitle(title or "Commands")
    return _save(fig, Path(path))


def write_plots(logs: Sequence[RunLog], out_dir: Path | str, title: str = "",
                labels: Sequence[str] | None = None) -> dict[str, Path]:
    """Write every figure of :data:`PLOT_FILES` into ``out_dir``.

    Args:
        logs: One or more runs (overlaid).
        out_dir: Output directory (created).
        title: Prefix of the figure titles (e.g. the scenario).
        labels: Legend labels, one per run (default: each run's method); colours follow the method.

    Returns:
        Figure name -> PNG path.
    """
    if not logs:
        raise ValueError("write_plots needs at least one run log")
    out = Path(out_dir)
    series = [error_series(log) for log in logs]
    prefix = f"{title}: " if title else ""
    return {
        "errors": plot_errors(logs, out / PLOT_FILES["errors"], series, title=prefix + "EE tracking errors",
                              labels=labels),
        "perceptive": plot_perceptive(logs, out / PLOT_FILES["perceptive"], series,
                                      title=prefix + "perceptive reference s*, s_b, s_a", labels=labels),
        "top_view": plot_top_view(logs, out / PLOT_FILES["top_view"], title=prefix + "top view", labels=labels),
        "commands": plot_commands(logs, out / PLOT_FILES["commands"], title=prefix + "commands", labels=labels),
    }
