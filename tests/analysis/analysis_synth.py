"""Synthetic run logs whose metrics can be computed by hand (shared by the analysis tests)."""

from __future__ import annotations

import numpy as np

from mm_bringup.runlog import BlockedInterval, RunLog


def yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions [qx, qy, qz, qw] of rotations by ``yaw`` [rad] about z."""
    yaw = np.asarray(yaw, dtype=float)
    out = np.zeros((yaw.size, 4))
    out[:, 2] = np.sin(yaw / 2.0)
    out[:, 3] = np.cos(yaw / 2.0)
    return out


def poses(positions: np.ndarray, yaw: np.ndarray | float) -> np.ndarray:
    """(N, 7) poses from (N, 3) positions [m] and yaw [rad] (scalar or (N,))."""
    positions = np.asarray(positions, dtype=float)
    yaw = np.broadcast_to(np.asarray(yaw, dtype=float), (positions.shape[0],))
    return np.hstack([positions, yaw_quaternions(yaw)])


def straight_line_log(offset: tuple[float, float, float] = (0.03, 0.0, 0.04), lag_m: float = 0.1,
                      ee_yaw: float = 0.1, speed: float = 0.2, rate_hz: float = 100.0,
                      t_start: float = 1.0, t_end: float = 10.0, method: str = "traditional") -> RunLog:
    """Reference: straight line x=1, z=0.5, y from 0 to 2 m at ``speed`` from t=0 (two vertices only).

    The EE runs ``lag_m`` behind the reference (along y), displaced by ``offset`` [m] across it, with
    a constant yaw ``ee_yaw`` [rad] (the reference yaw is 0).
    """
    length = 2.0
    ref_s = np.array([0.0, length])
    ref_t = ref_s / speed
    ref_pose = poses(np.array([[1.0, 0.0, 0.5], [1.0, length, 0.5]]), 0.0)
    t = np.arange(t_start, t_end + 0.5 / rate_hz, 1.0 / rate_hz)
    y = np.clip(speed * t - lag_m, 0.0, length)
    ee = np.column_stack([1.0 + offset[0] + 0 * t, y + offset[1], 0.5 + offset[2] + 0 * t])
    base = np.column_stack([0.0 * t, y, 0.0 * t])
    q_arm = np.zeros((t.size, 7))
    cmd_base = np.column_stack([np.full(t.size, 0.25), np.full(t.size, -0.1)])
    cmd_arm = np.zeros((t.size, 7))
    cmd_arm[:, 3] = 0.5 * np.sin(t)
    return RunLog(t=t, ee_pose_measured=poses(ee, ee_yaw), base_pose=base, q_arm=q_arm,
                  ref_s=ref_s, ref_t=ref_t, ref_pose=ref_pose, cmd_base=cmd_base, cmd_arm=cmd_arm,
                  scenario="synthetic_line", method=method)


def blocked_log(rate_hz: float = 100.0, method: str = "perceptive") -> RunLog:
    """Base drives along x at 0.2 m/s, blocked at 4 s.

    It decelerates linearly to rest by 4.3 s, stays until the block ends at 6 s and starts again at
    6.2 s with 0.5 m/s^2. The arm is still. The EE (reference: the line y=0, z=0.5) drifts
    sideways by 2 mm, linearly, during [4, 6] s.
    """
    t = np.arange(0.0, 10.0 + 0.5 / rate_hz, 1.0 / rate_hz)
    v = np.where(t < 4.0, 0.2, 0.0)
    v = np.where((t >= 4.0) & (t < 4.3), 0.2 * (1.0 - (t - 4.0) / 0.3), v)
    v = np.where(t >= 6.2, np.minimum(0.5 * (t - 6.2), 0.2), v)
    # exact integral of the piecewise-linear speed (trapezoid on a fine grid is enough here)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    drift = np.clip((t - 4.0) / 2.0, 0.0, 1.0) * 0.002
    ee = np.column_stack([x + 0.5, drift, np.full(t.size, 0.5)])
    base = np.column_stack([x, 0.0 * t, 0.0 * t])
    ref_s = np.linspace(0.0, 3.0, 31)
    ref_pose = poses(np.column_stack([ref_s, 0 * ref_s, 0.5 + 0 * ref_s]), 0.0)
    s = np.clip(x + 0.5, 0.0, 3.0)
    return RunLog(t=t, ee_pose_measured=poses(ee, 0.0), base_pose=base, q_arm=np.zeros((t.size, 7)),
                  ref_s=ref_s, ref_t=ref_s / 0.2, ref_pose=ref_pose,
                  s_star=s, s_b=s, s_a=s + 0.01,
                  blocked_intervals=(BlockedInterval(4.0, 6.0, "base"),),
                  scenario="synthetic_block", method=method)
