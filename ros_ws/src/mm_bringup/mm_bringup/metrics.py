"""Metrics of one run (``metrics.json``): contour, time and yaw errors, blocks, commands, progress.

Every definition and threshold is documented in ``docs/metrics.md``; the constants below are the
thresholds. All values are SI (m, rad, s); times reported as latencies or ``completion_time_s`` are
durations, ``blocked_intervals[*].start_s/end_s`` are times on the run log's clock.

The path geometry is position-only: the reference path is the polyline through
``ref_pose[:, :3]``, parameterised by ``ref_s`` (linear between samples).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mm_bringup.runlog import RunLog, blocked_time_s

__all__ = [
    "COMPLETION_PROGRESS_SLACK_M",
    "COMPLETION_RADIUS_M",
    "COMPLETION_YAW_RAD",
    "ErrorSeries",
    "MOVE_ANGULAR_RADPS",
    "MOVE_JOINT_RADPS",
    "MOVE_LINEAR_MPS",
    "PathProjection",
    "REST_ANGULAR_RADPS",
    "REST_HOLD_S",
    "REST_JOINT_RADPS",
    "REST_LINEAR_MPS",
    "TRACK_BACK_M",
    "TRACK_FORWARD_M",
    "TRACK_MOTION_M",
    "TRACK_MOTION_SAMPLES",
    "TRACK_TIE_M",
    "TRACK_YAW_LENGTH_M",
    "compute_metrics",
    "error_series",
    "is_complete",
    "motion_speeds",
    "project_onto_path",
    "track_along_path",
    "write_metrics",
    "yaw_from_quaternion",
]

#: The EE has completed the path when within this distance of the path's end point [m].
COMPLETION_RADIUS_M = 0.01
#: ... and its tracked progress is within this arc length of the path's end [m].
COMPLETION_PROGRESS_SLACK_M = 0.05
#: At rest: base planar speed below this [m/s] ...
REST_LINEAR_MPS = 0.01
#: ... and base yaw rate below this [rad/s] ...
REST_ANGULAR_RADPS = 0.02
#: ... and every arm joint speed below this [rad/s] ...
REST_JOINT_RADPS = 0.02
#: ... continuously for this long (or until the block ends) [s].
REST_HOLD_S = 0.2
#: Moving again: base planar speed above this [m/s], or ...
MOVE_LINEAR_MPS = 0.02
#: ... base yaw rate above this [rad/s], or ...
MOVE_ANGULAR_RADPS = 0.05
#: ... any arm joint speed above this [rad/s].
MOVE_JOINT_RADPS = 0.05
#: Progress tracking window behind the previous estimate [m of s].
TRACK_BACK_M = 0.05
#: Progress tracking window ahead of the previous estimate [m of s].
TRACK_FORWARD_M = 0.5
#: Runs of path within this of the nearest distance compete for the tracked progress [m].
TRACK_TIE_M = 0.005
#: The EE's motion that picks among them: its displacement over this many samples ...
TRACK_MOTION_SAMPLES = 10
#: ... when at least this long [m] (in the tracker's space, yaw counted as L yaw).
TRACK_MOTION_M = 0.001
#: The length one radian of yaw counts for in progress tracking [m] (the plan's default
#: characteristic length): progress is tracked in (x, y, z, L yaw), so a plan that rotates in place
#: is progressed through by rotating, not by standing at its position.
TRACK_YAW_LENGTH_M = 0.3
#: Completion also needs the EE's yaw this close to the yaw at the path's end [rad] (1 cm at L).
COMPLETION_YAW_RAD = 0.033

_TIE_M = 1e-9  # distances within this of the minimum are ties; the largest s wins [m]


def yaw_from_quaternion(quat: np.ndarray) -> np.ndarray:
    """Yaw about world z (Z-Y-X convention) of quaternions ``[qx, qy, qz, qw]``.

    Args:
        quat: (..., 4) quaternions (need not be normalised).

    Returns:
        (...,) yaw [rad] in (-pi, pi]; NaN where the quaternion is NaN.
    """
    q = np.asarray(quat, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # R[1, 0] and R[0, 0] of the rotation matrix, scaled by |q|^2 (so no normalisation is needed).
    return np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi) [rad]."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class PathProjection:
    """Nearest points of a set of positions on the reference polyline.

    Attributes:
        distance_m: (N,) distance to the nearest point [m]; NaN for NaN positions.
        segment: (N,) index i of the nearest segment [ref i, ref i+1]; -1 for NaN positions.
        fraction: (N,) position of the nearest point along the segment, in [0, 1].
        s: (N,) path parameter of the nearest point (``ref_s`` interpolated) [m].
    """

    distance_m: np.ndarray
    segment: np.ndarray
    fraction: np.ndarray
    s: np.ndarray


def _segments(path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    start = path[:-1]
    delta = path[1:] - path[:-1]
    length2 = np.einsum("ij,ij->i", delta, delta)
    return start, delta, length2


def _nearest_on_segments(points: np.ndarray, start: np.ndarray, delta: np.ndarray,
                         length2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances (k, m), fractions (k, m) of k points to m segments."""
    w = points[:, None, :] - start[None, :, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(length2 > 0.0, np.einsum("kmj,mj->km", w, delta) / np.where(length2 > 0.0, length2, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    diff = w - u[:, :, None] * delta[None, :, :]
    return np.sqrt(np.einsum("kmj,kmj->km", diff, diff)), u, w


def _pick_largest_tie(dist: np.ndarray) -> np.ndarray:
    """Index of the minimum of each row; among ties (within _TIE_M) the last one."""
    dmin = dist.min(axis=1)
    ties = dist <= dmin[:, None] + _TIE_M
    return dist.shape[1] - 1 - np.argmax(ties[:, ::-1], axis=1)


def project_onto_path(points: np.ndarray, path: np.ndarray, path_s: np.ndarray) -> PathProjection:
    """Global nearest point on the polyline (segments, not only vertices) for every point.

    Exact, with a k-d tree prefilter: the nearest vertex at distance d_v bounds the answer, and a
    segment with midpoint c and half-length h can only be nearer if ``|p - c| <= d_v + h``.
    Ties (equal distance within 1 nm, e.g. where the path stands still while rotating) take the
    largest s.

    Args:
        points: (N, 3) positions [m]; NaN rows allowed.
        path: (M, 3) polyline vertices [m], M >= 2.
        path_s: (M,) path parameter at the vertices [m], non-decreasing.

    Returns:
        The projection of every point.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    path = np.asarray(path, dtype=float)
    path_s = np.asarray(path_s, dtype=float)
    n = points.shape[0]
    start, delta, length2 = _segments(path)
    distance = np.full(n, np.nan)
    segment = np.full(n, -1, dtype=int)
    fraction = np.zeros(n)
    valid = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    if valid.size:
        half = 0.5 * np.sqrt(length2)
        vertex_tree = cKDTree(path)
        mid_tree = cKDTree(start + 0.5 * delta)
        chunk = 2000
        for lo in range(0, valid.size, chunk):
            idx = valid[lo:lo + chunk]
            pts = points[idx]
            d_vertex, _ = vertex_tree.query(pts)
            lists = mid_tree.query_ball_point(pts, d_vertex + half.max() + 1e-9)
            counts = np.fromiter((len(c) for c in lists), dtype=int, count=len(lists))
            cand = np.concatenate([np.asarray(c, dtype=int) for c in lists])
            owner = np.repeat(np.arange(idx.size), counts)
            w = pts[owner] - start[cand]
            d_seg = delta[cand]
            l2 = length2[cand]
            u = np.where(l2 > 0.0, np.einsum("kj,kj->k", w, d_seg) / np.where(l2 > 0.0, l2, 1.0), 0.0)
            u = np.clip(u, 0.0, 1.0)
            diff = w - u[:, None] * d_seg
            dist = np.sqrt(np.einsum("kj,kj->k", diff, diff))
            offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
            dmin = np.minimum.reduceat(dist, offsets)
            tie = dist <= dmin[owner] + _TIE_M
            best = np.maximum.reduceat(np.where(tie, cand, -1), offsets)
            hit = np.flatnonzero(tie & (cand == best[owner]))
            _, first = np.unique(owner[hit], return_index=True)
            pick = hit[first]
            distance[idx] = dist[pick]
            segment[idx] = cand[pick]
            fraction[idx] = u[pick]
    s = np.full(n, np.nan)
    ok = segment >= 0
    s[ok] = path_s[segment[ok]] + fraction[ok] * (path_s[segment[ok] + 1] - path_s[segment[ok]])
    return PathProjection(distance, segment, fraction, s)


def _project_brute_force(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distances of points to the polyline by evaluating every segment (reference for tests) [m]."""
    start, delta, length2 = _segments(np.asarray(path, dtype=float))
    dist, _, _ = _nearest_on_segments(np.asarray(points, dtype=float), start, delta, length2)
    return dist.min(axis=1)


def _continuous_pick(dist: np.ndarray, seg_s: np.ndarray, s_prev: float, tangents: np.ndarray,
                     motion: np.ndarray | None) -> int:
    """The tracked segment among those within ``TRACK_TIE_M`` of the nearest distance (a path that
    comes back along itself offers two legs). While the EE moves (``motion``: its recent
    displacement in the tracker's space), only the segments it moves forward along count, if any.
    They form runs of consecutive segments, each offering its nearest point (ties: the last); the
    run nearest in s to ``s_prev`` wins (ties: the larger s). So an EE that stalls stays on its
    leg, and one that turns back with a reversal, even cutting its corner, follows the return leg."""
    near = np.flatnonzero(dist <= dist.min() + TRACK_TIE_M)
    if motion is not None and near.size > 1:
        along = near[tangents[near] @ motion > 0.0]
        near = along if along.size else near
    best, best_gap = -1, math.inf
    for piece in np.split(near, np.flatnonzero(np.diff(near) > 1) + 1):
        d_piece = dist[piece]
        pick = int(piece[np.flatnonzero(d_piece <= d_piece.min() + _TIE_M)[-1]])
        gap = abs(float(seg_s[pick]) - s_prev)
        if gap <= best_gap + 1e-12:
            best, best_gap = pick, gap
    return best


def track_along_path(points: np.ndarray, path: np.ndarray, path_s: np.ndarray,
                     back_m: float = TRACK_BACK_M, forward_m: float = TRACK_FORWARD_M,
                     yaw: np.ndarray | None = None, path_yaw: np.ndarray | None = None,
                     yaw_length_m: float = TRACK_YAW_LENGTH_M, times: np.ndarray | None = None,
                     path_times: np.ndarray | None = None) -> PathProjection:
    """Progress along the path, searched in a window around the previous estimate.

    The first valid point is projected onto the first ``forward_m`` of the path (a run starts at
    the start of its path); each later one onto the segments whose s-range
    meets ``[s_prev - back_m, s_prev + forward_m]``, so a self-intersecting path does not make the
    estimate jump to another branch; where the window holds several runs of segments about as near
    (within ``TRACK_TIE_M``: a reversal's return leg over its outward leg, a loop's end over its
    start) the run the EE moves forward along (its displacement over ``TRACK_MOTION_SAMPLES``
    samples, when at least ``TRACK_MOTION_M``) and, among those, the one nearest in s to the
    previous estimate wins. With ``times`` and ``path_times`` only the segments begun by a point's
    time count (``path_times[i] <= times[k]``): the robot cannot be on a part of the plan that did
    not exist yet, such as a later leg over the same line. The cost per point does not grow
    with the path length (besides a binary search). With ``yaw`` and ``path_yaw`` the projection is in
    ``(x, y, z, yaw_length_m * yaw)``: a stretch of the path that rotates in place is progressed
    through by rotating (each point's yaw is unwrapped against each segment's start).

    Args:
        points: (N, 3) positions [m]; NaN rows keep the previous estimate.
        path: (M, 3) polyline vertices [m].
        path_s: (M,) path parameter at the vertices [m], non-decreasing.
        back_m: Window behind the previous estimate [m of s].
        forward_m: Window ahead of the previous estimate [m of s].
        yaw: (N,) yaw of the points [rad] (optional, with ``path_yaw``).
        path_yaw: (M,) yaw at the vertices [rad], unwrapped.
        yaw_length_m: The length one radian of yaw counts for [m].
        times: (N,) times of the points [s] (optional, with ``path_times``).
        path_times: (M,) time each vertex was appended to the plan [s], same clock.

    Returns:
        The windowed projection (NaN before the first valid point); ``distance_m`` is the
        position distance to the tracked point.
    """
    points = np.asarray(points, dtype=float)
    path = np.asarray(path, dtype=float)
    path_s = np.asarray(path_s, dtype=float)
    use_yaw = yaw is not None and path_yaw is not None
    if use_yaw:
        yaw = np.asarray(yaw, dtype=float)
        path_yaw = np.asarray(path_yaw, dtype=float)
        yaw_start, yaw_delta = path_yaw[:-1], np.diff(path_yaw)
    n = points.shape[0]
    start, delta, length2 = _segments(path)
    if use_yaw:
        length2 = length2 + (yaw_length_m * yaw_delta) ** 2
    m = start.shape[0]
    if times is not None and path_times is not None:  # segments begun by each point's time
        begun = np.searchsorted(np.asarray(path_times, dtype=float), np.asarray(times, dtype=float), side="right")
    else:
        begun = np.full(n, m)
    distance = np.full(n, np.nan)
    segment = np.full(n, -1, dtype=int)
    fraction = np.zeros(n)
    s = np.full(n, np.nan)
    s_prev: float | None = None
    for k in range(n):
        p = points[k]
        if not np.all(np.isfinite(p)) or (use_yaw and not math.isfinite(float(yaw[k]))):
            if s_prev is not None:
                s[k] = s_prev
            continue
        if s_prev is None:  # the run starts at the start of the path
            lo = 0
            hi = min(max(int(np.searchsorted(path_s, path_s[0] + forward_m, side="right")), 1), m, int(begun[k]))
        else:
            lo = int(np.searchsorted(path_s, s_prev - back_m, side="left")) - 1
            hi = min(int(np.searchsorted(path_s, s_prev + forward_m, side="right")), int(begun[k]))
            lo = min(max(lo, 0), m - 1)
        lo = min(lo, max(hi - 1, 0))
        hi = min(max(hi, lo + 1), m)
        if use_yaw:
            # 4-D segments (x, y, z, L yaw); the point's yaw unwrapped against each segment start
            w = np.empty((hi - lo, 4))
            w[:, :3] = p - start[lo:hi]
            w[:, 3] = yaw_length_m * _wrap(yaw[k] - yaw_start[lo:hi])
            d4 = np.empty((hi - lo, 4))
            d4[:, :3] = delta[lo:hi]
            d4[:, 3] = yaw_length_m * yaw_delta[lo:hi]
        else:
            w = p - start[lo:hi]
            d4 = delta[lo:hi]
        l2 = length2[lo:hi]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(l2 > 0.0, np.einsum("ij,ij->i", w, d4) / np.where(l2 > 0.0, l2, 1.0), 0.0)
        u = np.clip(u, 0.0, 1.0)
        diff = w - u[:, None] * d4
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        seg_s = path_s[lo:hi] + u * (path_s[lo + 1:hi + 1] - path_s[lo:hi])
        motion = None
        j = k - TRACK_MOTION_SAMPLES
        if j >= 0 and np.all(np.isfinite(points[j])):
            step = np.empty(d4.shape[1])
            step[:3] = p - points[j]
            if use_yaw:
                step[3] = yaw_length_m * float(_wrap(yaw[k] - yaw[j])) if math.isfinite(float(yaw[j])) else 0.0
            if float(np.linalg.norm(step)) >= TRACK_MOTION_M:
                motion = step
        best = _continuous_pick(dist, seg_s, path_s[0] if s_prev is None else s_prev, d4, motion)
        i = lo + best
        fraction[k] = u[best]
        distance[k] = float(np.linalg.norm(diff[best, :3]))
        segment[k] = i
        s[k] = path_s[i] + fraction[k] * (path_s[i + 1] - path_s[i])
        s_prev = float(s[k])
    return PathProjection(distance, segment, fraction, s)


@dataclass(frozen=True)
class ErrorSeries:
    """EE error time series of a run (one value per sample of ``log.t``).

    Attributes:
        contour_m: Distance of the measured EE position to the reference path (global nearest) [m].
        time_m: Distance of the measured EE position to the reference at the same time [m].
        yaw_contour_rad: EE yaw minus the yaw at the nearest path point, wrapped [rad].
        yaw_time_rad: EE yaw minus the reference yaw at the same time, wrapped [rad].
        progress_s: Windowed progress along the path, in position and yaw [m of s].
        distance_to_end_m: Distance of the EE position to the path's end point [m].
        yaw_to_end_rad: EE yaw minus the yaw at the path's end, wrapped [rad].
    """

    contour_m: np.ndarray
    time_m: np.ndarray
    yaw_contour_rad: np.ndarray
    yaw_time_rad: np.ndarray
    progress_s: np.ndarray
    distance_to_end_m: np.ndarray
    yaw_to_end_rad: np.ndarray


def _reference_yaw(log: RunLog) -> np.ndarray:
    return np.unwrap(yaw_from_quaternion(log.ref_pose[:, 3:]))


def error_series(log: RunLog) -> ErrorSeries:
    """All EE error series of a run (definitions in docs/metrics.md).

    Args:
        log: The run.
    """
    ee = log.ee_positions
    ref = log.ref_positions
    projection = project_onto_path(ee, ref, log.ref_s)
    ref_yaw = _reference_yaw(log)
    ee_yaw = yaw_from_quaternion(log.ee_pose_measured[:, 3:])

    ok = projection.segment >= 0
    yaw_near = np.full(log.n_samples, np.nan)
    i = projection.segment[ok]
    yaw_near[ok] = ref_yaw[i] + projection.fraction[ok] * (ref_yaw[i + 1] - ref_yaw[i])
    yaw_contour = _wrap(ee_yaw - yaw_near)

    # Time error: reference at ref_t = t, clamped to the first/last reference sample.
    ref_at_t = np.column_stack([np.interp(log.t, log.ref_t, ref[:, j]) for j in range(3)])
    time_error = np.linalg.norm(ee - ref_at_t, axis=1)
    yaw_time = _wrap(ee_yaw - np.interp(log.t, log.ref_t, ref_yaw))

    tracked = track_along_path(ee, ref, log.ref_s, yaw=ee_yaw, path_yaw=ref_yaw, times=log.t, path_times=log.ref_t)
    to_end = np.linalg.norm(ee - ref[-1], axis=1)
    yaw_to_end = _wrap(ee_yaw - ref_yaw[-1])
    return ErrorSeries(projection.distance_m, time_error, yaw_contour, yaw_time, tracked.s, to_end, yaw_to_end)


def motion_speeds(log: RunLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True speeds from the recorded motion (central differences over ``t``).

    Args:
        log: The run.

    Returns:
        ``(base planar speed [m/s], |base yaw rate| [rad/s], max |arm joint speed| [rad/s])``, each (N,).
    """
    t = log.t
    xy_rate = np.gradient(log.base_pose[:, :2], t, axis=0)
    theta_rate = np.gradient(np.unwrap(log.base_pose[:, 2]), t)
    q_rate = np.gradient(log.q_arm, t, axis=0)
    return np.linalg.norm(xy_rate, axis=1), np.abs(theta_rate), np.max(np.abs(q_rate), axis=1)


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _rms(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return _finite_or_none(np.sqrt(np.mean(values ** 2))) if values.size else None


def _max_abs(values: np.ndarray) -> float | None:
    values = np.abs(np.asarray(values, dtype=float))
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size else None


def _value_at(t: np.ndarray, values: np.ndarray, time: float) -> float:
    ok = np.isfinite(values)
    if not np.any(ok):
        return math.nan
    return float(np.interp(time, t[ok], values[ok]))


def _rest_latency(log: RunLog, rest: np.ndarray, start: float, end: float) -> float | None:
    t = log.t
    candidates = np.flatnonzero((t >= start) & (t <= end))
    for k in candidates:
        hold_end = min(t[k] + REST_HOLD_S, end)
        window = (t >= t[k]) & (t <= hold_end)
        if np.all(rest[window]):
            return float(t[k] - start)
    return None


def _resume_latency(log: RunLog, moving: np.ndarray, end: float) -> float | None:
    hits = np.flatnonzero((log.t >= end) & moving)
    return float(log.t[hits[0]] - end) if hits.size else None


def compute_metrics(log: RunLog) -> dict[str, Any]:
    """The metrics of one run, as a JSON-ready dict (keys and definitions in docs/metrics.md).

    Args:
        log: The run.

    Returns:
        ``scenario``, ``method``, ``duration_s``, ``rms_contour_error_m``, ``max_contour_error_m``,
        ``rms_time_error_m``, ``max_time_error_m``, ``rms_yaw_error_rad``, ``max_yaw_error_rad``,
        ``rms_time_yaw_error_rad``, ``blocked_intervals`` (list of dicts), ``blocked_time_s``,
        ``max_cmd_linear_mps``, ``max_cmd_angular_radps``, ``max_cmd_joint_radps``,
        ``path_length_s``, ``final_path_progress``, ``completion_time_s``, ``n_samples``; None
        (JSON null) where a value does not exist.
    """
    errors = error_series(log)
    t = log.t
    base_speed, yaw_rate, joint_speed = motion_speeds(log)
    rest = (base_speed < REST_LINEAR_MPS) & (yaw_rate < REST_ANGULAR_RADPS) & (joint_speed < REST_JOINT_RADPS)
    moving = (base_speed > MOVE_LINEAR_MPS) | (yaw_rate > MOVE_ANGULAR_RADPS) | (joint_speed > MOVE_JOINT_RADPS)

    blocks = []
    for block in log.blocked_intervals:
        growth = _value_at(t, errors.contour_m, block.end_s) - _value_at(t, errors.contour_m, block.start_s)
        blocks.append({
            "start_s": block.start_s,
            "end_s": block.end_s,
            "subsystem": block.subsystem,
            "duration_s": block.end_s - block.start_s,
            "error_growth_m": _finite_or_none(growth),
            "rest_latency_s": _rest_latency(log, rest, block.start_s, block.end_s),
            "resume_latency_s": _resume_latency(log, moving, block.end_s),
        })

    s0, s_end = float(log.ref_s[0]), float(log.ref_s[-1])
    length = s_end - s0
    finite_progress = errors.progress_s[np.isfinite(errors.progress_s)]
    if length > 0.0 and finite_progress.size:
        progress = float(np.clip((finite_progress[-1] - s0) / length, 0.0, 1.0))
    else:
        progress = None
    done = ((errors.distance_to_end_m <= COMPLETION_RADIUS_M) & (np.abs(errors.yaw_to_end_rad) <= COMPLETION_YAW_RAD)
            & (errors.progress_s >= s_end - COMPLETION_PROGRESS_SLACK_M))
    hits = np.flatnonzero(done)
    completion = float(t[hits[0]] - t[0]) if hits.size else None

    return {
        "scenario": log.scenario,
        "method": log.method,
        "duration_s": log.duration_s,
        "n_samples": log.n_samples,
        "rms_contour_error_m": _rms(errors.contour_m),
        "max_contour_error_m": _max_abs(errors.contour_m),
        "rms_time_error_m": _rms(errors.time_m),
        "max_time_error_m": _max_abs(errors.time_m),
        "rms_yaw_error_rad": _rms(errors.yaw_contour_rad),
        "max_yaw_error_rad": _max_abs(errors.yaw_contour_rad),
        "rms_time_yaw_error_rad": _rms(errors.yaw_time_rad),
        "blocked_intervals": blocks,
        "blocked_time_s": blocked_time_s(log.blocked_intervals),
        "max_cmd_linear_mps": _max_abs(log.cmd_base[:, 0]),
        "max_cmd_angular_radps": _max_abs(log.cmd_base[:, 1]),
        "max_cmd_joint_radps": _max_abs(log.cmd_arm),
        "path_length_s": length,
        "final_path_progress": progress,
        "completion_time_s": completion,
    }


def is_complete(metrics: dict[str, Any]) -> bool:
    """Whether a run completed its path (``completion_time_s`` not null): only such runs enter
    error ratios, since a robot that stalls early has small errors for nothing."""
    return metrics.get("completion_time_s") is not None


def write_metrics(metrics: dict[str, Any], path: Path | str) -> Path:
    """Write metrics as JSON (NaN/inf become null).

    Args:
        metrics: From :func:`compute_metrics`.
        path: Output file; parent directories are created.
    """

    def clean(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        if isinstance(value, (float, np.floating)):
            return float(value) if math.isfinite(float(value)) else None
        if isinstance(value, np.integer):
            return int(value)
        return value

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(clean(metrics), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path
