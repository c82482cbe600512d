"""The perceptive reference s* (eq. 15): where along the plan the base and the arm actually are.

``s_b`` is the base's progress in its (d, theta) plan, ``s_a`` the arm's, ``s* = min(s_b, s_a)``.
The search avoids the four traps of design.md section 4:

1. Windowed search around the previous estimate, located by binary search: the cost of one update
   does not grow with plan length, and a self-intersecting path cannot make the estimate jump.
2. Ties (a subsystem standing still in its plan over [s1, s2]) resolve to the largest s of the
   tied run that holds the best match, so a waiting base does not deadlock ``min()``.
3. The measurement is projected onto each plan segment (weighted least squares), and the result
   never passes the plan end.
4. s* is monotone (a ratchet): it never runs backwards, so a released subsystem resumes forward.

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
    "SStarEstimator",
    "TravelledDistance",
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
        window_back_s: Search window behind the previous estimate [m of s].
        window_ahead_s: Search window ahead of the previous estimate [m of s].
        max_window_samples: Cap on the samples searched (keeps the cost bounded when samples are dense).
        tie_tolerance_m: Matches within this (root of the cost difference) of the best count as ties [m].
        lag_tolerance_s: ``|s_b - s_a|`` above which one subsystem is reported lagging [m of s].
        end_tolerance_s: Within this of the plan end, the reason is ``"end_of_plan"`` [m of s].
        stall_time_s: s* not advancing by ``stall_distance_s`` for this long is ``"blocked"`` [s].
        stall_distance_s: See ``stall_time_s`` [m of s].
        update_period_s: Assumed period when ``update`` gets no time stamp [s].
    """

    method: str = "compensated"
    characteristic_length_m: float = 0.3
    window_back_s: float = 0.05
    window_ahead_s: float = 0.15
    max_window_samples: int = 400
    tie_tolerance_m: float = 1e-4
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
            "window_back_s",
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
        if not (math.isfinite(self.tie_tolerance_m) and self.tie_tolerance_m >= 0.0):
            raise ValueError(f"tie_tolerance_m must be finite and >= 0, got {self.tie_tolerance_m}")
        if self.max_window_samples < 2:
            raise ValueError(f"max_window_samples must be >= 2, got {self.max_window_samples}")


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
        self._s_star = float(s0)
        self._t_last_progress: float | None = None
        self._s_at_last_progress = float(s0)
        self._calls = 0

    @property
    def s_star(self) -> float:
        """Current s* [m]."""
        return self._s_star

    # ------------------------------------------------------------- matching
    def _search(
        self, cols: slice, feature: list[float], weights: tuple[float, ...], s_prev: float, quat: bool
    ) -> tuple[float, float]:
        """Best (largest among ties) s near s_prev, and its cost.

        A local walk over plan segments inside the window ``[s_prev - window_back_s,
        s_prev + window_ahead_s]`` (at most ``max_window_samples``): backwards while the match
        improves, then forwards while it improves or ties. Segments are read in small blocks, so
        a call costs a few segments however long the plan is, and the walk cannot jump to a far
        part of a self-intersecting path.
        """
        plan = self.plan
        n = plan._n
        s_all = plan._s
        rows = plan._rows
        cfg = self.config
        m = len(feature)
        if n == 1:
            p0 = rows[0, cols].tolist()
            return float(s_all[0]), sum(weights[i] * (feature[i] - p0[i]) ** 2 for i in range(m))
        j0 = int(s_all[:n].searchsorted(s_prev, side="right")) - 1
        j0 = min(max(j0, 0), n - 2)
        s_lo = s_prev - cfg.window_back_s
        s_hi = s_prev + cfg.window_ahead_s
        k_min = max(j0 - cfg.max_window_samples // 4, 0)
        k_max = min(j0 + cfg.max_window_samples, n - 2)
        # one block of points around j0 (a walk usually visits 3-4 segments), extended on demand
        b_lo = max(j0 - 2, 0)
        b_hi = min(j0 + 6, n - 1)
        pts = rows[b_lo : b_hi + 1, cols].tolist()

        if quat:
            ref = pts[j0 - b_lo]
            if feature[3] * ref[3] + feature[4] * ref[4] + feature[5] * ref[5] + feature[6] * ref[6] < 0.0:
                for i in range(3, 7):
                    feature[i] = -feature[i]
        rng = range(m)

        def segment(a: list[float], b: list[float]) -> tuple[float, float]:
            dd = num = rr = 0.0
            for i in rng:
                w = weights[i]
                d = b[i] - a[i]
                r = feature[i] - a[i]
                dd += w * d * d
                num += w * d * r
                rr += w * r * r
            if dd > 1e-18:
                alpha = num / dd
                alpha = 0.0 if alpha < 0.0 else (1.0 if alpha > 1.0 else alpha)
            else:
                alpha = 1.0
            return rr - alpha * (2.0 * num - alpha * dd), alpha

        tol_abs = cfg.tie_tolerance_m * cfg.tie_tolerance_m
        best_k = j0
        best_c, best_a = segment(pts[j0 - b_lo], pts[j0 - b_lo + 1])
        k = j0 - 1
        while k >= k_min and s_all[k + 1] >= s_lo:
            if k < b_lo:  # extend the block backwards
                new_lo = max(k - 15, 0)
                pts = rows[new_lo:b_lo, cols].tolist() + pts
                b_lo = new_lo
            c, a = segment(pts[k - b_lo], pts[k - b_lo + 1])
            if c < best_c - (tol_abs + 1e-9 * best_c):
                best_k, best_c, best_a = k, c, a
                k -= 1
            else:
                break
        k = best_k + 1
        while k <= k_max and s_all[k] <= s_hi:
            if k + 1 > b_hi:  # extend the block forwards
                new_hi = min(k + 16, n - 1)
                pts = pts + rows[b_hi + 1 : new_hi + 1, cols].tolist()
                b_hi = new_hi
            c, a = segment(pts[k - b_lo], pts[k - b_lo + 1])
            if c <= best_c + tol_abs + 1e-9 * best_c:  # better or tied: the larger s wins (trap 2)
                best_k, best_a = k, a
                if c < best_c:
                    best_c = c
                k += 1
            else:
                break
        s0 = float(s_all[best_k])
        s1 = float(s_all[best_k + 1])
        return s0 + best_a * (s1 - s0), best_c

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
            s_b, cost_b = self._search(_BASE_POSE_COLS, fb, self._w_base_pose, self._s_b, quat=False)
        else:
            fb = [float(base_measured[1]), float(base_measured[0])]
            s_b, cost_b = self._search(_BASE_COLS, fb, self._w_base, self._s_b, quat=False)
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
        s_a, cost_a = self._search(cols, fe, self._w_ee, self._s_a, quat=True)
        s_b = min(s_b, s_end)
        s_a = min(s_a, s_end)
        self._s_b, self._s_a = s_b, s_a
        raw = min(s_b, s_a)
        s_star = min(max(self._s_star, raw), s_end)  # monotone ratchet (trap 4), never past the end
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
