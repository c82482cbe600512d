"""Invariants every run must keep, judged from its run log alone (pure: no rclpy, no simulator).

:func:`judge` returns the names of the violated invariants (:data:`INVARIANTS` order) and
:func:`judge_details` also the first time each was violated. The definitions (docs/campaign.md):

- ``non_finite_command``: a non-finite value in ``cmd_base`` or ``cmd_arm`` at or after that
  array's first all-finite row (a bag has NaN rows before its first command message).
- ``moves_after_stop``: a non-zero command (any finite entry of ``cmd_base`` or ``cmd_arm`` other
  than exactly 0) at a sample ``t >= t0 + STOP_GRACE_S``, where the plan *stopped* at ``t0``:
  from ``t0`` to ``t`` the plan has not grown (no ``ref_t`` in ``(t0, t]``) and at every sample
  in ``[t0, t]`` the controller's reference has reached the plan's end (``s_ref >= end(t) -
  END_TOLERANCE_M``, ``end(t)`` the largest ``ref_s`` with ``ref_t <= t``) or the controller sends its
  zero safe state (``s_ref`` NaN). The controller rests with exact zeros (docs/coordination.md).
- ``off_path``: at some sample no point of the plan's path lies within ``OFF_PATH_M`` in position
  *and* ``OFF_PATH_YAW_RAD`` in yaw of the measured EE (one path point must satisfy both; the
  yaw of the path is interpolated along each segment). Judging position and yaw at one point
  (rather than the yaw at the nearest point in position) keeps a plan that rotates in place, where
  every rotation stands at the same position, from reading as off the path.
- ``retrace``: the EE's windowed progress along the path, measured as *position* arc length
  (rotation does not count), falls more than ``RETRACE_M`` below its running maximum at a sample
  within ``OFF_PATH_M`` of the path. The tracker (:func:`track_position_arc`, over the path
  appended by the sample's time) holds σ while some path at or ahead of it is within
  ``RETRACE_M`` of the EE's nearest distance to the path, so a reversal's return leg or a corner
  cut short reads as progress: going back is read only where nothing ahead fits.

The path is the run log's reference (``ref_s``, ``ref_t``, ``ref_pose``): the joined path when the
run held several plans. ``moves_after_stop`` needs ``s_ref``; a run log without it (all NaN
although the controller commanded motion) raises :class:`InvariantError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mm_bringup.metrics import yaw_from_quaternion
from mm_bringup.runlog import RunLog

__all__ = [
    "END_TOLERANCE_M",
    "INVARIANTS",
    "InvariantError",
    "OFF_PATH_M",
    "OFF_PATH_YAW_RAD",
    "RETRACE_M",
    "STOP_GRACE_S",
    "Verdict",
    "judge",
    "judge_details",
    "position_arc_length",
    "track_position_arc",
]

INVARIANTS: tuple[str, ...] = ("non_finite_command", "moves_after_stop", "off_path", "retrace")
#: A stopped plan allows this long for the robot to come to exact zero commands [s].
STOP_GRACE_S = 2.0
#: Largest distance of the EE from the path in position [m] ...
OFF_PATH_M = 0.10
#: ... and in yaw at the same path point [rad].
OFF_PATH_YAW_RAD = 0.3
#: Largest fall of the EE's position progress below its running maximum [m].
RETRACE_M = 0.02
_TRACK_BACK_M = 0.1  # m of arc behind the previous estimate searched by the tracker
_TRACK_FORWARD_M = 0.5  # m of arc ahead
#: The reference "has reached" the plan's end within this [m of s] (the controller's status prints
#: s_ref to 0.1 mm, and a graph run's s_ref comes from it).
END_TOLERANCE_M = 1e-4


class InvariantError(ValueError):
    """A run log lacks what an invariant needs (the message says what)."""


@dataclass(frozen=True)
class Verdict:
    """The judgement of one run.

    Attributes:
        violations: Names of the violated invariants, in :data:`INVARIANTS` order.
        first_s: Name -> time of the first violating sample [s] on the log's clock.
        after_stop_s: Time with non-zero commands past the stop's grace [s] (sample periods
            summed), 0 when none: a few corrections of a drift or a robot that keeps going.
        after_stop_max_command: Largest |command| entry then [m/s, rad/s], 0 when none.
    """

    violations: tuple[str, ...]
    first_s: dict[str, float]
    after_stop_s: float = 0.0
    after_stop_max_command: float = 0.0


# --------------------------------------------------------------------------- non_finite_command
def _first_non_finite(t: np.ndarray, commands: np.ndarray) -> float | None:
    finite_rows = np.all(np.isfinite(commands), axis=1)
    started = np.flatnonzero(finite_rows)
    if started.size == 0:
        return None
    bad = np.flatnonzero(~finite_rows[started[0]:])
    return float(t[started[0] + bad[0]]) if bad.size else None


def _non_finite_command(log: RunLog) -> float | None:
    times = [x for x in (_first_non_finite(log.t, log.cmd_base), _first_non_finite(log.t, log.cmd_arm))
             if x is not None]
    return min(times) if times else None


# --------------------------------------------------------------------------- moves_after_stop
def _moves_after_stop(log: RunLog) -> np.ndarray:
    """Mask of the samples that violate moves_after_stop (see the module docstring)."""
    t = log.t
    commands = np.concatenate([log.cmd_base, log.cmd_arm], axis=1)
    moving = np.any(np.isfinite(commands) & (commands != 0.0), axis=1)
    s_ref = log.s_ref
    if np.all(np.isnan(s_ref)) and np.any(moving):
        raise InvariantError(f"run log {log.scenario}/{log.method}: s_ref (where the controller's reference "
                             "stood) is missing, so moves_after_stop cannot be judged")
    # Growth of the plan: its end at each sample (largest ref_s appended by then) and the last
    # time it grew.
    idx = np.searchsorted(log.ref_t, t, side="right") - 1  # last reference sample appended by t
    has_plan = idx >= 0
    end = np.where(has_plan, log.ref_s[np.clip(idx, 0, None)], np.nan)
    grew_at = np.where(has_plan, log.ref_t[np.clip(idx, 0, None)], -math.inf)
    at_end = has_plan & (np.isnan(s_ref) | (s_ref >= end - END_TOLERANCE_M))
    violating = np.zeros(t.size, dtype=bool)
    t0: float | None = None
    for k in range(t.size):
        if not at_end[k]:
            t0 = None
            continue
        if t0 is None or grew_at[k] > t0:  # the stop begins here (or the plan grew since)
            t0 = float(t[k])
        violating[k] = moving[k] and t[k] >= t0 + STOP_GRACE_S - 1e-9
    return violating


# --------------------------------------------------------------------------- off_path
def _off_path(log: RunLog) -> float | None:
    """First sample with no path point within OFF_PATH_M and OFF_PATH_YAW_RAD of the EE."""
    from scipy.spatial import cKDTree

    ee = log.ee_positions
    ee_yaw = yaw_from_quaternion(log.ee_pose_measured[:, 3:])
    path = log.ref_positions
    path_yaw = np.unwrap(yaw_from_quaternion(log.ref_pose[:, 3:]))
    start, delta = path[:-1], path[1:] - path[:-1]
    length2 = np.einsum("ij,ij->i", delta, delta)
    half = 0.5 * np.sqrt(length2)
    tree = cKDTree(start + 0.5 * delta)
    radius = OFF_PATH_M + float(half.max()) + 1e-9
    valid = np.flatnonzero(np.all(np.isfinite(ee), axis=1) & np.isfinite(ee_yaw))
    if valid.size == 0:
        return None
    for k, found in zip(valid, tree.query_ball_point(ee[valid], radius)):
        cand = np.asarray(found, dtype=int)
        if cand.size and _near_in_pose(ee[k], float(ee_yaw[k]), start[cand], delta[cand], length2[cand],
                                       path_yaw[cand], path_yaw[cand + 1]):
            continue
        return float(log.t[k])
    return None


def _near_in_pose(p: np.ndarray, yaw: float, a: np.ndarray, d: np.ndarray, l2: np.ndarray,
                  yaw0: np.ndarray, yaw1: np.ndarray) -> bool:
    """Whether some point of the segments lies within OFF_PATH_M of p and OFF_PATH_YAW_RAD of yaw.

    On segment ``a + u d`` (u in [0, 1]) the points within the radius form an interval of u (a
    quadratic inequality); over it the segment's yaw, linear in u, spans an interval, whose
    circular distance to ``yaw`` is compared with the bound.
    """
    w = p - a
    wd = np.einsum("ij,ij->i", d, w)
    ww = np.einsum("ij,ij->i", w, w)
    r2 = OFF_PATH_M ** 2
    lo = np.zeros(a.shape[0])
    hi = np.ones(a.shape[0])
    moving = l2 > 0.0
    # |w - u d|^2 <= r^2  <=>  l2 u^2 - 2 wd u + ww - r2 <= 0
    disc = wd ** 2 - l2 * (ww - r2)
    ok = np.where(moving, disc >= 0.0, ww <= r2)
    root = np.sqrt(np.where(moving & ok, disc, 0.0))
    safe_l2 = np.where(moving, l2, 1.0)
    lo = np.where(moving, np.maximum((wd - root) / safe_l2, 0.0), lo)
    hi = np.where(moving, np.minimum((wd + root) / safe_l2, 1.0), hi)
    ok &= lo <= hi
    if not np.any(ok):
        return False
    y_lo = yaw0 + lo * (yaw1 - yaw0)
    y_hi = yaw0 + hi * (yaw1 - yaw0)
    centre = 0.5 * (y_lo + y_hi)
    half_width = 0.5 * np.abs(y_hi - y_lo)
    off = np.abs((yaw - centre + math.pi) % (2.0 * math.pi) - math.pi) - half_width
    return bool(np.any(ok & (off <= OFF_PATH_YAW_RAD)))


# --------------------------------------------------------------------------- retrace
def position_arc_length(path: np.ndarray) -> np.ndarray:
    """Cumulative position arc length along a polyline [m] (rotation in place adds nothing)."""
    steps = np.linalg.norm(np.diff(np.asarray(path, dtype=float), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def track_position_arc(points: np.ndarray, path: np.ndarray, times: np.ndarray | None = None,
                       path_times: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Progress of points along a path as position arc length σ, held unless the EE went back.

    Each point is compared with the segments of ``[σ_prev - 0.1 m, σ_prev + 0.5 m]`` (with
    times: only the path appended by the point's time, ``path_times <= times[k]``). If a segment
    at or ahead of σ_prev lies within ``RETRACE_M`` of the nearest distance, σ is the first local
    minimum of the distance along the first such run of consecutive segments (so a reversal's
    return leg or a corner cut short reads as progress, and of a tight hairpin the leg the EE is
    on wins); otherwise the EE has gone back and σ is its nearest point (ties: the largest σ).

    Args:
        points: (N, 3) EE positions [m]; NaN rows keep the previous estimate.
        path: (M, 3) path vertices [m], M >= 2.
        times: (N,) times of the points [s] (optional, with ``path_times``).
        path_times: (M,) time each vertex was appended to the plan [s], non-decreasing.

    Returns:
        ``(σ [m], distance [m])`` per point: the tracked arc length (NaN before the first valid
        point) and the distance to the tracked point.
    """
    points = np.asarray(points, dtype=float)
    path = np.asarray(path, dtype=float)
    sigma_v = position_arc_length(path)
    start, delta = path[:-1], path[1:] - path[:-1]
    length2 = np.einsum("ij,ij->i", delta, delta)
    seg_len = np.sqrt(length2)
    m = start.shape[0]
    n = points.shape[0]
    if times is not None and path_times is not None:
        appended = np.searchsorted(np.asarray(path_times, dtype=float), np.asarray(times, dtype=float),
                                   side="right")  # vertices appended by each time
    else:
        appended = np.full(n, m + 1)
    sigma = np.full(n, np.nan)
    distance = np.full(n, np.nan)
    prev = 0.0  # a run starts at the start of its path
    started = False
    for k in range(n):
        p = points[k]
        if not np.all(np.isfinite(p)):
            if started:
                sigma[k] = prev
            continue
        lo = max(int(np.searchsorted(sigma_v, prev - _TRACK_BACK_M, side="left")) - 1, 0)
        hi = int(np.searchsorted(sigma_v, prev + _TRACK_FORWARD_M, side="right"))
        hi = min(hi, int(appended[k]) - 1, m)
        lo = min(lo, max(hi - 1, 0))
        hi = max(hi, lo + 1)
        w = p - start[lo:hi]
        d = delta[lo:hi]
        l2 = length2[lo:hi]
        u = np.where(l2 > 0.0, np.einsum("ij,ij->i", w, d) / np.where(l2 > 0.0, l2, 1.0), 0.0)
        u = np.clip(u, 0.0, 1.0)
        diff = w - u[:, None] * d
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        s_seg = sigma_v[lo:hi] + u * seg_len[lo:hi]
        near = dist <= dist.min() + RETRACE_M
        ahead = np.flatnonzero(near & (s_seg >= prev - 1e-9))
        if ahead.size:  # progress holds while some path at or ahead of it is nearly as near
            first_piece = ahead[: int(np.argmax(np.diff(np.append(ahead, ahead[-1] + 2)) > 1)) + 1]
            # its first local minimum of the distance: a tight hairpin's far leg, in the same piece,
            # is not where the EE is
            j = 0
            while j + 1 < first_piece.size and dist[first_piece[j + 1]] <= dist[first_piece[j]] + 1e-12:
                j += 1
            best = int(first_piece[j])
        else:  # gone back: the nearest point (ties: the largest arc length)
            cand = np.flatnonzero(dist <= dist.min() + 1e-9)
            best = int(cand[-1])
        sigma[k] = s_seg[best]
        distance[k] = dist[best]
        prev = float(sigma[k])
        started = True
    return sigma, distance


def _retrace(log: RunLog) -> float | None:
    sigma, distance = track_position_arc(log.ee_positions, log.ref_positions, log.t, log.ref_t)
    peak = -math.inf
    for k in range(sigma.size):
        if not math.isfinite(sigma[k]) or not distance[k] <= OFF_PATH_M:
            continue
        peak = max(peak, float(sigma[k]))
        if peak - sigma[k] > RETRACE_M:
            return float(log.t[k])
    return None


# --------------------------------------------------------------------------- judge
def judge_details(log: RunLog) -> Verdict:
    """Every invariant of one run, with the first violating time of each.

    Raises:
        InvariantError: ``s_ref`` is missing from a run whose controller commanded motion.
    """
    after_stop = _moves_after_stop(log)
    first_after_stop = float(log.t[np.argmax(after_stop)]) if np.any(after_stop) else None
    checks = {"non_finite_command": _non_finite_command, "moves_after_stop": lambda _log: first_after_stop,
              "off_path": _off_path, "retrace": _retrace}
    first: dict[str, float] = {}
    for name in INVARIANTS:
        when = checks[name](log)
        if when is not None:
            first[name] = when
    commands = np.abs(np.concatenate([log.cmd_base, log.cmd_arm], axis=1)[after_stop])
    peak = float(np.nanmax(commands)) if commands.size else 0.0
    return Verdict(tuple(name for name in INVARIANTS if name in first), first,
                   float(np.sum(np.gradient(log.t)[after_stop])), peak)


def judge(log: RunLog) -> list[str]:
    """Names of the invariants the run violates (empty when none), in :data:`INVARIANTS` order."""
    return list(judge_details(log).violations)
