"""The run log: time series of one run, the common currency of runners, bag analysis and report.

A :class:`RunLog` holds everything the metrics and plots need, as numpy arrays on one time base
(``t``, seconds on the run's clock: sim time for the stand-in). It is written by the in-process
runner, the graph runner and :mod:`mm_bringup.bagread`, and saved as a compressed ``.npz`` (the
arrays) plus a JSON sidecar (metadata and blocked intervals) of the same stem::

    log.save("run/runlog.npz")          # writes run/runlog.npz and run/runlog.json
    log = RunLog.load("run/runlog.npz")

Poses are ``[x, y, z, qx, qy, qz, qw]`` (m, unit quaternion) in ``odom``. Missing data are NaN
(e.g. ``s_star`` for the traditional method, ``ee_pose_desired`` before the first command).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = [
    "BLOCK_SUBSYSTEMS",
    "BlockedInterval",
    "blocked_time_s",
    "join_plans",
    "RunLog",
    "RunLogError",
    "runlog_paths",
]

#: Allowed values of :attr:`BlockedInterval.subsystem`.
BLOCK_SUBSYSTEMS: tuple[str, ...] = ("base", "arm")

_FORMAT_VERSION = 1

# array field -> number of columns (None: a 1-D array); "n" arrays have one row per sample of t,
# "m" arrays one row per reference sample.
_SAMPLE_ARRAYS: dict[str, int | None] = {
    "ee_pose_measured": 7,
    "ee_pose_desired": 7,
    "base_pose": 3,
    "q_arm": 7,
    "cmd_base": 2,
    "cmd_arm": 7,
    "s_star": None,
    "s_b": None,
    "s_a": None,
    "s_ref": None,
    "fault": None,
}
_REFERENCE_ARRAYS: dict[str, int | None] = {"ref_s": None, "ref_t": None, "ref_pose": 7}
_OPTIONAL = ("ee_pose_desired", "cmd_base", "cmd_arm", "s_star", "s_b", "s_a", "s_ref", "fault")


class RunLogError(ValueError):
    """A run log is malformed (bad shapes, bad interval) or its files cannot be read."""


@dataclass(frozen=True)
class BlockedInterval:
    """A time span during which one subsystem was blocked by an obstacle.

    Attributes:
        start_s: Time the block began [s], on the run log's clock.
        end_s: Time the block was removed [s] (>= start_s); the log's last time if never removed.
        subsystem: ``"base"`` or ``"arm"``.
    """

    start_s: float
    end_s: float
    subsystem: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_s", float(self.start_s))
        object.__setattr__(self, "end_s", float(self.end_s))
        if self.subsystem not in BLOCK_SUBSYSTEMS:
            raise RunLogError(f"blocked interval subsystem must be one of {BLOCK_SUBSYSTEMS}, got {self.subsystem!r}")
        if not (np.isfinite(self.start_s) and np.isfinite(self.end_s)) or self.end_s < self.start_s:
            raise RunLogError(f"blocked interval needs finite start_s <= end_s, got {self.start_s}, {self.end_s}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form ``{start_s, end_s, subsystem}``."""
        return {"start_s": self.start_s, "end_s": self.end_s, "subsystem": self.subsystem}


def blocked_time_s(intervals: Sequence[BlockedInterval]) -> float:
    """How long anything was blocked [s]: the length of the union of ``intervals``.

    The base and the arm may be blocked at once; the robot then waits once, so overlapping
    intervals count once (the completion allowance and a scenario's extra time both use this).
    """
    total, reach = 0.0, -math.inf
    for block in sorted(intervals, key=lambda b: b.start_s):
        if block.end_s > reach:
            total += block.end_s - max(block.start_s, reach)
            reach = block.end_s
    return total


def join_plans(plans: Sequence[tuple[float, np.ndarray]], reached: Mapping[float, float]
               ) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Every plan of a run joined into one reference path, s continued from one plan to the next.

    Each operator stop (and each restart of the planner) begins a new plan at the robot, with s
    from 0. A run is scored against the path it was asked to follow: each plan that another
    followed is cut just past where the run got to on it (the stop dropped the rest, which the
    robot was never driven along), and the next one continues 1 µm further along s.

    Args:
        plans: ``(name, table)`` per plan in order; the name is the plan's ``plan_t0``, the
            table's first column is s [m] (the other columns are carried along).
        reached: How far the run got on each plan, by name (the controller's reference) [m].

    Returns:
        The joined table (s shifted) and ``(name, s offset [m])`` per plan.
    """
    joined: list[np.ndarray] = []
    offsets: list[tuple[float, float]] = []
    offset = 0.0
    for k, (name, table) in enumerate(plans):
        table = np.array(table, dtype=float)
        if k + 1 < len(plans) and name in reached:
            table = table[: int(np.searchsorted(table[:, 0], reached[name], side="right")) + 1]
        if joined:
            offset = float(joined[-1][-1, 0]) + 1e-6 - float(table[0, 0])
        offsets.append((name, offset))
        table[:, 0] += offset
        joined.append(table)
    if not joined:
        return np.empty((0, 0)), offsets
    return np.concatenate(joined, axis=0), offsets


def runlog_paths(path: Path | str) -> tuple[Path, Path]:
    """The ``.npz`` and ``.json`` files of a run log saved at ``path`` (with or without suffix)."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".npz", ".json") else path
    return stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")


@dataclass(frozen=True)
class RunLog:
    """Time series of one run (N samples) and its EE reference path (M samples).

    Optional arrays may be passed as None and become NaN arrays of the right shape. Arrays are
    converted to float64 and checked in ``__post_init__``.

    Attributes:
        t: (N,) sample times [s], strictly increasing, on the run's clock (sim time).
        ee_pose_measured: (N, 7) measured EE pose in odom [m, quaternion xyzw].
        base_pose: (N, 3) true base pose (x [m], y [m], theta [rad]) in odom.
        q_arm: (N, 7) arm joint positions [rad], in ``robot_params().arm_joints`` order.
        ref_s: (M,) path parameter of the EE reference path (arc length incl. rotation) [m],
            non-decreasing.
        ref_t: (M,) nominal time of each reference sample [s], same clock as ``t``, non-decreasing.
        ref_pose: (M, 7) reference EE pose in odom [m, quaternion xyzw].
        ee_pose_desired: (N, 7) the pose the controller aimed at; NaN rows where unknown.
        cmd_base: (N, 2) base command (v [m/s], omega [rad/s]).
        cmd_arm: (N, 7) arm joint velocity command [rad/s].
        s_star: (N,) perceptive reference s* [m]; NaN for the traditional method.
        s_b: (N,) base progress estimate s_b [m]; NaN for the traditional method.
        s_a: (N,) arm progress estimate s_a [m]; NaN for the traditional method.
        s_ref: (N,) the path parameter the controller's reference stood at [m] (perceptive: the
            governed reference; traditional: the s of the time-indexed reference); NaN where unknown.
        fault: (N,) the controller's supervisor fault: 0 none, k for ``supervisor.FAULTS[k - 1]``;
            NaN where unknown.
        blocked_intervals: Times during which a subsystem was blocked.
        scenario: Scenario name (e.g. ``e1_straight_line_obstacle``).
        method: ``traditional``, ``perceptive`` or ``perceptive_paper``.
    """

    t: np.ndarray
    ee_pose_measured: np.ndarray
    base_pose: np.ndarray
    q_arm: np.ndarray
    ref_s: np.ndarray
    ref_t: np.ndarray
    ref_pose: np.ndarray
    ee_pose_desired: np.ndarray | None = None
    cmd_base: np.ndarray | None = None
    cmd_arm: np.ndarray | None = None
    s_star: np.ndarray | None = None
    s_b: np.ndarray | None = None
    s_a: np.ndarray | None = None
    s_ref: np.ndarray | None = None
    fault: np.ndarray | None = None
    blocked_intervals: tuple[BlockedInterval, ...] = field(default_factory=tuple)
    scenario: str = ""
    method: str = ""

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise RunLogError(f"t must be a 1-D array of at least 2 samples, got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise RunLogError("t must be finite and strictly increasing")
        t.setflags(write=False)
        object.__setattr__(self, "t", t)
        n = t.size
        for name, cols in _SAMPLE_ARRAYS.items():
            self._set_array(name, cols, n)
        ref_s = np.asarray(self.ref_s, dtype=float)
        if ref_s.ndim != 1 or ref_s.size < 2:
            raise RunLogError(f"ref_s must be a 1-D array of at least 2 samples, got shape {ref_s.shape}")
        for name, cols in _REFERENCE_ARRAYS.items():
            self._set_array(name, cols, ref_s.size)
        for name in ("ref_s", "ref_t"):
            values = getattr(self, name)
            if not np.all(np.isfinite(values)) or np.any(np.diff(values) < 0.0):
                raise RunLogError(f"{name} must be finite and non-decreasing")
        if not np.all(np.isfinite(self.ref_pose)):
            raise RunLogError("ref_pose must be finite")
        intervals = []
        for item in self.blocked_intervals:
            if isinstance(item, BlockedInterval):
                intervals.append(item)
            elif isinstance(item, dict):
                intervals.append(BlockedInterval(item["start_s"], item["end_s"], item["subsystem"]))
            else:
                start, end, subsystem = item
                intervals.append(BlockedInterval(start, end, subsystem))
        object.__setattr__(self, "blocked_intervals", tuple(sorted(intervals, key=lambda b: b.start_s)))
        object.__setattr__(self, "scenario", str(self.scenario))
        object.__setattr__(self, "method", str(self.method))

    def _set_array(self, name: str, cols: int | None, rows: int) -> None:
        value = getattr(self, name)
        shape = (rows,) if cols is None else (rows, cols)
        if value is None:
            if name not in _OPTIONAL:
                raise RunLogError(f"{name} is required")
            array = np.full(shape, np.nan)
        else:
            array = np.array(value, dtype=float)
            if array.shape != shape:
                raise RunLogError(f"{name} must have shape {shape}, got {array.shape}")
        array.setflags(write=False)
        object.__setattr__(self, name, array)

    # ------------------------------------------------------------------ derived
    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.size)

    @property
    def duration_s(self) -> float:
        """``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def ref_positions(self) -> np.ndarray:
        """(M, 3) reference EE positions [m]."""
        return self.ref_pose[:, :3]

    @property
    def ee_positions(self) -> np.ndarray:
        """(N, 3) measured EE positions [m]."""
        return self.ee_pose_measured[:, :3]

    # --------------------------------------------------------------- save/load
    def save(self, path: Path | str) -> Path:
        """Write ``STEM.npz`` (arrays, compressed) and ``STEM.json`` (metadata, intervals).

        Args:
            path: ``STEM``, ``STEM.npz`` or ``STEM.json``; parent directories are created.

        Returns:
            The ``.npz`` path.
        """
        npz_path, json_path = runlog_paths(path)
        npz_path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in ("t", *_SAMPLE_ARRAYS, *_REFERENCE_ARRAYS)}
        np.savez_compressed(npz_path, **arrays)
        meta = {
            "format": "mm_runlog",
            "version": _FORMAT_VERSION,
            "scenario": self.scenario,
            "method": self.method,
            "n_samples": self.n_samples,
            "n_reference": int(self.ref_s.size),
            "blocked_intervals": [b.to_dict() for b in self.blocked_intervals],
        }
        json_path.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        return npz_path

    @classmethod
    def load(cls, path: Path | str) -> RunLog:
        """Read a run log written by :meth:`save`.

        Args:
            path: ``STEM``, ``STEM.npz`` or ``STEM.json``.

        Raises:
            RunLogError: A file is missing or malformed (the message names it).
        """
        npz_path, json_path = runlog_paths(path)
        for p in (npz_path, json_path):
            if not p.is_file():
                raise RunLogError(f"{p}: run log file not found")
        try:
            meta = json.loads(json_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise RunLogError(f"{json_path}: not a readable run log sidecar ({error})") from error
        if meta.get("format") != "mm_runlog":
            raise RunLogError(f"{json_path}: not an mm run log sidecar (format={meta.get('format')!r})")
        try:
            with np.load(npz_path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except (OSError, ValueError) as error:
            raise RunLogError(f"{npz_path}: not a readable .npz ({error})") from error
        known = {f.name for f in fields(cls)}
        kwargs: dict[str, Any] = {k: v for k, v in arrays.items() if k in known}
        missing = [k for k in ("t", "ee_pose_measured", "base_pose", "q_arm", *_REFERENCE_ARRAYS) if k not in kwargs]
        if missing:
            raise RunLogError(f"{npz_path}: missing arrays {missing}")
        try:
            return cls(
                **kwargs,
                blocked_intervals=tuple(meta.get("blocked_intervals", [])),
                scenario=meta.get("scenario", ""),
                method=meta.get("method", ""),
            )
        except RunLogError as error:
            raise RunLogError(f"{npz_path}: {error}") from error
