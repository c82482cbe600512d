"""The perceptive reference s* (eq. 15): where along the plan the base and the arm actually are.

``s_b`` is the base's progress in its plan, ``s_a`` the arm's, ``s* = min(s_b, s_a)``.
The search avoids the four traps of the method (docs/coordination.md):

1. A bounded window ahead of the previous best match (never more than half a window behind the
   progress), located by binary search: the cost of one update does not grow with plan length,
   and a self-intersecting path cannot make it jump. In the window the first stretch of the plan
   that fits the measurement about as well as the best one wins: where the path doubles back on
   itself (an operator reversal) that is the leg being driven, and a subsystem that cut a sharp
   corner is found past it.
2. Ties: every s whose match is within a tolerance of the best one counts as a tie, and the
   largest wins; for the base, also every s of the window at which it stands within the tolerance
   of the plan. So a subsystem whose plan barely moves it, or which skipped an excursion of the
   ideal robot that the other subsystem absorbed, never holds s*.
3. The measurement is projected onto each plan segment (weighted least squares), and the result
   never passes the plan end.
4. Every progress is monotone: s_b, s_a and s* never run backwards, so a released subsystem
   resumes forward.

``s_a`` has two definitions (``EstimatorConfig.method``):

- ``"compensated"`` (for the default ``perceptive`` controller): the EE's progress along the EE
  path, measured EE pose in the world against the plan's EE reference poses;
- ``"paper"`` (for ``perceptive_paper``): the arm's progress in its own plan, the measured EE pose
  in the arm base frame against the plan's ideal EE poses in that frame.

Pose distances are ``|dp|^2 + L^2 |dphi|^2``, with the rotation part through the (sign-aligned)
quaternion chord ``|dq| ~ |dphi| / 2``, so a pose is a point in R^7 ``(p, 2 L q)`` and segments are
straight lines there. The base uses ``(d, L theta)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mm_coordination.path import quat_from_matrix
from mm_coordination.plan import SL_P_EE_A, SL_P_EE_W, Plan

__all__ = [
    "REASONS",
    "Estimate",
    "EstimatorConfig",
    "Match",
    "SStarEstimator",
    "TravelledDistance",
    "match_ahead",
    "travelled_distance_increment",
]

REASONS = ("tracking", "base_lagging", "arm_lagging", "blocked", "end_of_plan", "no_plan")
_BASE_COLS = slice(11, 13)  # theta (col 11) and d (col 12) are adjacent in a plan row
_BASE_POSE_COLS = slice(9, 12)  # x, y, theta
_EE_W_COLS = slice(SL_P_EE_W.start, SL_P_EE_W.start + 7)  # p (3) then quat (4)
_EE_A_COLS = slice(SL_P_EE_A.start, SL_P_EE_A.start + 7)


def travelled_distance_increment(previous_pose: np.ndarray, pose: np.ndarray) -> float:
    """Signed distance travelled between two base poses: displacement projected on the mean heading [m].

    Args:
        previous_pose: (x [m], y [m], theta [rad]) before.
        pose: (x [m], y [m], theta [rad]) after.
    """
    heading = 0.5 * (float(previous_pose[2]) + float(pose[2]))
    dx = float(pose[0]) - float(previous_pose[0])
    dy = float(pose[1]) - float(previous_pose[1])
    return dx * math.cos(heading) + dy * math.sin(heading)


class TravelledDistance:
    """Measured signed travelled distance d of the base, integrated from odometry.

    Use :meth:`update_from_pose` with successive odometry poses, or :meth:`update_from_speed` with
    the measured forward speed; not both.

    Args:
        d0: Initial distance [m].
    """

    def __init__(self, d0: float = 0.0) -> None:
        self.d = float(d0)
        self._previous: np.ndarray | None = None

    def update_from_pose(self, base_pose: np.ndarray) -> float:
        """Add the displacement since the previous pose (first call only records it); returns d [m]."""
        pose = np.asarray(base_pose, dtype=float)
        if self._previous is not None:
            self.d += travelled_distance_increment(self._previous, pose)
        self._previous = pose.copy()
        return self.d

    def update_from_speed(self, v_mps: float, dt: float) -> float:
        """Add ``v dt`` (forward speed [m/s] over dt [s]); returns d [m]."""
        self.d += float(v_mps) * float(dt)
        return self.d


class Match(NamedTuple):
    """Where a measurement fits along a plan (see :func:`match_ahead`).

    Attributes:
        s_best: s of the best match [m of s].
        s_band: Largest s within the tolerance of the best match [m of s] (>= s_best).
        cost: The best match's weighted squared distance [m^2].
    """

    s_best: float
    s_band: float
    cost: float


class Estimate(NamedTuple):
    """One s* estimate.

    Attributes:
        s_b: Base progress in its plan [m of s].
        s_a: Arm (or EE) progress [m of s].
        s_star: Monotone ``min(s_b, s_a)`` [m of s].
        reason: One of :data:`REASONS`.
        s_end: Plan end at the time of the estimate [m of s].
        t: Time of the measurement it was computed from [s] (None when not given).
        cost_b: Residual of the base match (squared, [m^2]).
        cost_a: Residual of the arm match (squared, [m^2]).
    """

    s_b: float
    s_a: float
    s_star: float
    reason: str
    s_end: float
    t: float | None
    cost_b: float
    cost_a: float


@dataclass(frozen=True)
class EstimatorConfig:
    """Configuration of :class:`SStarEstimator`.

    Attributes:
        method: ``"compensated"`` (EE progress in the world) or ``"paper"`` (arm in its own frame).
        characteristic_length_m: L weighting rotations against positions [m].
        window_ahead_s: Search window ahead of the previous estimate [m of s].
        max_window_samples: Cap on the samples searched (keeps the cost bounded when samples are dense).
        ambiguity_m: Where several stretches of the plan in the search window match the measurement
            within this of the best match (a path that doubles back on itself), the first one in s
            is taken [m].
        base_tolerance_m: How far along its path the base may be from a plan sample and still count as
            there [m] (pose distance ``(x, y, L theta)``, or ``(d, L theta)`` for the paper's form).
            Every s whose match is within this of the best counts as a tie, and the largest tied
            s wins: where the plan barely moves the base, a base standing still is at the far end
            of that stretch, not held at its start by millimetres of slip. For ``compensated``,
            the arm absorbs a base deviation of this size through the measured base.
        ee_tolerance_m: The same for the EE (``compensated``) or the arm's EE in its base frame
            (``paper``) [m]; small, since the EE is the task.
        lag_tolerance_s: ``|s_b - s_a|`` above which one subsystem is reported lagging [m of s].
        end_tolerance_s: Within this of the plan end, the reason is ``"end_of_plan"`` [m of s].
        stall_time_s: s* not advancing by ``stall_distance_s`` for this long is ``"blocked"`` [s].
        stall_distance_s: See ``stall_time_s`` [m of s].
        update_period_s: Assumed period when ``update`` gets no time stamp [s].
    """

    method: str = "compensated"
    characteristic_length_m: float = 0.3
    window_ahead_s: float = 0.15
    max_window_samples: int = 400
    ambiguity_m: float = 0.005
    base_tolerance_m: float = 0.005
    ee_tolerance_m: float = 1e-4
    lag_tolerance_s: float = 0.01
    end_tolerance_s: float = 2e-3
    stall_time_s: float = 0.3
    stall_distance_s: float = 1e-3
    update_period_s: float = 0.01

    def __post_init__(self) -> None:
        if self.method not in ("compensated", "paper"):
            raise ValueError(f"method must be 'compensated' or 'paper', got {self.method!r}")
        for name in (
            "characteristic_length_m",
            "window_ahead_s",
            "lag_tolerance_s",
            "end_tolerance_s",
            "stall_time_s",
            "stall_distance_s",
            "update_period_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("ambiguity_m", "base_tolerance_m", "ee_tolerance_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.max_window_samples < 2:
            raise ValueError(f"max_window_samples must be >= 2, got {self.max_window_samples}")


def match_ahead(plan: Plan, cols: slice, feature: list[float] | np.ndarray, weights: tuple[float, ...],
                s_seed: float, *, window_s: float, max_samples: int, ambiguity_m: float, tolerance_m: float,
                quat: bool) -> Match:
    """Where a measured feature fits along the plan, at or ahead of ``s_seed``.

    The feature is a point of R^k compared with the plan rows' ``cols`` under the diagonal
    ``weights``; with ``quat`` its last four values are a quaternion, sign-aligned to the plan's.
    Every plan segment in the window ``[s_seed, s_seed + window_s]`` (at most ``max_samples``) is
    matched at once, by projection (trap 3), forwards only: progress along a plan never runs back
    (trap 4). The best match is the first basin, in s, whose cost comes within ``ambiguity_m`` of
    the window's best: where the path doubles back on itself (an operator reversal) both legs fit
    and the nearer one in s is the one being driven, while a subsystem that cut a sharp corner of
    its path is found past the corner, not held at it. Then, from the best match, forwards while
    the match stays within ``tolerance_m`` of it (trap 2). Seed the next search with the best
    match, not with the band's end, so the band never creeps forward from one update to the next;
    the window bounds the cost of a search whatever the plan length (trap 1).
    """
    n = plan._n
    s_all = plan._s
    f = np.array(feature, dtype=float)
    w = np.asarray(weights, dtype=float)
    if n == 1:
        s0 = float(s_all[0])
        r = f - plan._rows[0, cols]
        return Match(s0, s0, float((r * r) @ w))
    s_view = s_all[:n]
    j0 = min(max(int(s_view.searchsorted(s_seed, side="right")) - 1, 0), n - 2)
    j1 = int(s_view.searchsorted(s_seed + window_s, side="right"))
    j1 = min(max(j1, j0 + 1), j0 + max_samples, n - 1)  # segments j0 .. j1 - 1
    pts = plan._rows[j0 : j1 + 1, cols]
    if quat and float(f[3:7] @ pts[0, 3:7]) < 0.0:
        f[3:7] = -f[3:7]
    a = pts[:-1]
    d = pts[1:] - a
    r = f - a
    dd = (d * d) @ w
    num = (d * r) @ w
    rr = (r * r) @ w
    flat = dd <= 1e-18
    alpha = np.where(flat, 1.0, np.clip(num / np.where(flat, 1.0, dd), 0.0, 1.0))
    cost = rr - alpha * (2.0 * num - alpha * dd)
    # the first basin within the ambiguity of the best: its first segment, then down its slope
    c_min = float(cost.min())
    k = int(np.argmax(cost <= c_min + ambiguity_m * ambiguity_m + 1e-12))
    m = cost.size
    while k + 1 < m and cost[k + 1] < cost[k] - 1e-9 * cost[k]:
        k += 1
    best_c = float(cost[k])
    s_seg = s_view[j0 : j1 + 1]
    s_best = float(s_seg[k] + alpha[k] * (s_seg[k + 1] - s_seg[k]))
    # from it, forwards while the match stays within the tolerance: the largest such s wins
    within = cost[k:] <= best_c + tolerance_m * tolerance_m + 1e-9 * best_c
    band = k + (int(np.argmin(within)) - 1 if not within.all() else within.size - 1)
    s_band = float(s_seg[band] + alpha[band] * (s_seg[band + 1] - s_seg[band]))
    return Match(s_best, max(s_band, s_best), best_c)


class SStarEstimator:
    """Perceptive reference estimator (eq. 15) over a growing :class:`Plan`.

    Args:
        plan: The plan (read, never modified; it may grow between updates).
        config: Estimator configuration.
        pose_arm_base_in_base: Needed by the ``"paper"`` method when :meth:`update` gets only the
            world EE pose: ``(R (3, 3), p (3,))`` of the arm base in base_link, e.g. from
            ``WholeBodyModel.pose_arm_base_in_base``.
    """

    def __init__(
        self,
        plan: Plan,
        config: EstimatorConfig | None = None,
        pose_arm_base_in_base: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.plan = plan
        self.config = config if config is not None else EstimatorConfig()
        length = self.config.characteristic_length_m
        self._w_ee = (1.0, 1.0, 1.0) + (4.0 * length * length,) * 4
        self._w_base = (length * length, 1.0)  # (theta, d)
        self._w_base_pose = (1.0, 1.0, length * length)  # (x, y, theta)
        self._mount = pose_arm_base_in_base
        self.reset()

    def reset(self, s0: float = 0.0) -> None:
        """Forget the history; the next search starts around s0 [m]."""
        self._s_b = float(s0)
        self._s_a = float(s0)
        self._m_b = float(s0)  # the best matches, which seed the next searches
        self._m_a = float(s0)
        self._s_star = float(s0)
        self._t_last_progress: float | None = None
        self._s_at_last_progress = float(s0)
        self._calls = 0

    @property
    def s_star(self) -> float:
        """Current s* [m]."""
        return self._s_star

    @property
    def oldest_s(self) -> float:
        """The smallest s the next update reads [m]: its searches start at the last best matches
        and only look ahead (the plan behind may be forgotten)."""
        return min(self._m_b, self._m_a)

    # ------------------------------------------------------------- matching
    def _search(
        self, cols: slice, feature: list[float], weights: tuple[float, ...], s_seed: float, quat: bool,
        tolerance: float,
    ) -> tuple[float, float, float]:
        cfg = self.config
        match = match_ahead(self.plan, cols, feature, weights, s_seed, window_s=cfg.window_ahead_s,
                            max_samples=cfg.max_window_samples, ambiguity_m=cfg.ambiguity_m,
                            tolerance_m=tolerance, quat=quat)
        return match.s_best, match.s_band, match.cost

    def _farthest_within(self, cols: slice, feature: list[float], weights: tuple[float, ...], s_from: float,
                         tolerance: float) -> float:
        """The largest sample s in ``(s_from, s_from + window_ahead_s]`` whose plan feature lies
        within ``tolerance`` [m] of the measured one, or ``s_from`` if none does.

        The base is where the plan wants it for such an s, whatever the plan did in between: a
        heavy base that skipped an excursion of the ideal base (the arm absorbed it) is not behind.
        """
        plan = self.plan
        n = plan._n
        s_all = plan._s[:n]
        lo = int(s_all.searchsorted(s_from, side="right"))
        hi = min(int(s_all.searchsorted(s_from + self.config.window_ahead_s, side="right")),
                 lo + self.config.max_window_samples)
        if hi <= lo:
            return s_from
        diff = plan._rows[lo:hi, cols] - np.asarray(feature)
        cost = (diff * diff) @ np.asarray(weights)
        inside = np.flatnonzero(cost <= tolerance * tolerance)
        return float(s_all[lo + inside[-1]]) if inside.size else s_from

    def update(
        self,
        base_measured: tuple[float, float] | np.ndarray,
        ee_pose_in_world: object | None = None,
        q_arm: np.ndarray | None = None,
        t: float | None = None,
        *,
        rotation_ee_in_world: np.ndarray | None = None,
        position_ee_in_world: np.ndarray | None = None,
        base_pose: np.ndarray | None = None,
    ) -> Estimate:
        """Estimate s_b, s_a and s* from measurements.

        Args:
            base_measured: Measured (d [m], theta [rad]) of the base (theta unwrapped, like the plan's).
            ee_pose_in_world: Measured EE pose in odom (``pinocchio.SE3`` or anything with
                ``translation`` and ``rotation``); or pass ``position_ee_in_world`` and
                ``rotation_ee_in_world`` instead (no object churn on the hot path).
            q_arm: Measured arm joints [rad] (unused by both methods; kept for the interface).
            t: Measurement time [s], used for stall detection and echoed in the estimate.
            rotation_ee_in_world: (3, 3) measured EE rotation in odom.
            position_ee_in_world: (3,) measured EE position in odom [m].
            base_pose: Measured (x, y, theta) base pose; required by the ``"paper"`` method to put
                the EE pose in the arm base frame.

        Returns:
            The estimate; ``reason == "no_plan"`` with zeros for an empty plan.
        """
        del q_arm
        plan = self.plan
        n = plan._n
        if n == 0:
            return Estimate(0.0, 0.0, 0.0, "no_plan", 0.0, t, 0.0, 0.0)
        if ee_pose_in_world is not None:
            position = np.asarray(ee_pose_in_world.translation)  # type: ignore[attr-defined]
            rotation = np.asarray(ee_pose_in_world.rotation)  # type: ignore[attr-defined]
        else:
            if position_ee_in_world is None or rotation_ee_in_world is None:
                raise ValueError("give ee_pose_in_world or position_ee_in_world and rotation_ee_in_world")
            position, rotation = position_ee_in_world, rotation_ee_in_world
        cfg = self.config
        s_end = plan.s_end
        # base: (theta, d)
        if cfg.method == "compensated" and base_pose is not None:
            # The default method's base follows its planned pose, so its progress is measured on
            # the pose: (d, theta) cannot see the lateral offset a lagging, slipping skid-steer
            # builds up along a curve, and would call a base "ahead" that the arm cannot reach from.
            fb = [float(base_pose[0]), float(base_pose[1]), float(base_pose[2])]
            cols_b, weights_b = _BASE_POSE_COLS, self._w_base_pose
        else:
            fb = [float(base_measured[1]), float(base_measured[0])]
            cols_b, weights_b = _BASE_COLS, self._w_base
        self._m_b, s_b, cost_b = self._search(cols_b, fb, weights_b, self._m_b, False, cfg.base_tolerance_m)
        if cfg.base_tolerance_m > 0.0:
            s_b = max(s_b, self._farthest_within(cols_b, fb, weights_b, max(s_b, self._s_b), cfg.base_tolerance_m))
        # arm / EE
        if cfg.method == "compensated":
            fe = np.asarray(position, dtype=float).tolist() + quat_from_matrix(rotation).tolist()
            cols = _EE_W_COLS
        else:
            if base_pose is None or self._mount is None:
                raise ValueError("the 'paper' method needs base_pose and pose_arm_base_in_base")
            theta = float(base_pose[2])
            c, s = math.cos(theta), math.sin(theta)
            rot_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            rot_mount, p_mount = self._mount
            rot_a = rot_base @ rot_mount
            p_a = np.array([base_pose[0], base_pose[1], 0.0]) + rot_base @ p_mount
            fe = (rot_a.T @ (np.asarray(position) - p_a)).tolist() + quat_from_matrix(rot_a.T @ rotation).tolist()
            cols = _EE_A_COLS
        self._m_a, s_a, cost_a = self._search(cols, fe, self._w_ee, self._m_a, True, cfg.ee_tolerance_m)
        # Each subsystem's progress is monotone (trap 4): the farthest s it has been consistent with.
        # A base standing still over a stretch of its plan that moves it by less than the
        # tolerance stays at the stretch's far end when a millimetre of slip narrows the stretch.
        s_b = min(max(self._s_b, s_b), s_end)
        s_a = min(max(self._s_a, s_a), s_end)
        self._s_b, self._s_a = s_b, s_a
        # The next searches reach half a window past each subsystem's progress: a tie that carried
        # the progress far past the best match (a base standing where its plan barely moves it)
        # carries the search with it, or the window stays behind and the match is lost once the
        # plan moves the base on. Within half a window the seed stays the best match, so a tie
        # never creeps forward by its own tolerance.
        behind = 0.5 * cfg.window_ahead_s
        self._m_b = max(self._m_b, s_b - behind)
        self._m_a = max(self._m_a, s_a - behind)
        s_star = min(max(self._s_star, min(s_b, s_a)), s_end)  # monotone as they are, never past the end
        self._s_star = s_star
        # stall detection
        self._calls += 1
        now = t if t is not None else self._calls * cfg.update_period_s
        if self._t_last_progress is None or s_star - self._s_at_last_progress > cfg.stall_distance_s:
            self._t_last_progress = now
            self._s_at_last_progress = s_star
        if s_end - s_star <= cfg.end_tolerance_s:
            reason = "end_of_plan"
        elif now - self._t_last_progress >= cfg.stall_time_s:
            reason = "blocked"
        elif s_b < s_a - cfg.lag_tolerance_s:
            reason = "base_lagging"
        elif s_a < s_b - cfg.lag_tolerance_s:
            reason = "arm_lagging"
        else:
            reason = "tracking"
        return Estimate(s_b, s_a, s_star, reason, s_end, t, cost_b, cost_a)
