"""Metrics against hand-computed values on synthetic runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from analysis_synth import blocked_log, poses, straight_line_log
from mm_bringup.metrics import (
    compute_metrics,
    project_onto_path,
    track_along_path,
    write_metrics,
    yaw_from_quaternion,
)
from mm_bringup.runlog import BlockedInterval, RunLog, blocked_time_s

REQUIRED_KEYS = {
    "scenario", "method", "duration_s", "rms_contour_error_m", "max_contour_error_m", "rms_time_error_m",
    "rms_yaw_error_rad", "max_yaw_error_rad", "blocked_intervals", "max_cmd_linear_mps",
    "max_cmd_angular_radps", "max_cmd_joint_radps", "final_path_progress", "completion_time_s",
}


def test_straight_line_offset_gives_hand_computed_errors() -> None:
    metrics = compute_metrics(straight_line_log())
    assert REQUIRED_KEYS <= metrics.keys()
    # Two reference vertices only: a vertex-only distance would be ~1 m; the segment gives 3-4-5.
    assert metrics["rms_contour_error_m"] == pytest.approx(0.05, abs=1e-12)
    assert metrics["max_contour_error_m"] == pytest.approx(0.05, abs=1e-12)
    # Same time: 0.1 m behind plus the 0.05 m offset, orthogonal.
    assert metrics["rms_time_error_m"] == pytest.approx(math.hypot(0.05, 0.1), abs=1e-12)
    assert metrics["rms_yaw_error_rad"] == pytest.approx(0.1, abs=1e-12)
    assert metrics["max_yaw_error_rad"] == pytest.approx(0.1, abs=1e-12)
    assert metrics["duration_s"] == pytest.approx(9.0, abs=1e-9)
    assert metrics["final_path_progress"] == pytest.approx(1.9 / 2.0, abs=1e-9)
    assert metrics["completion_time_s"] is None  # the EE stops 0.1 m short of the end
    assert metrics["max_cmd_linear_mps"] == pytest.approx(0.25)
    assert metrics["max_cmd_angular_radps"] == pytest.approx(0.1)
    assert metrics["max_cmd_joint_radps"] == pytest.approx(0.5, abs=1e-6)
    assert metrics["blocked_intervals"] == []
    assert (metrics["scenario"], metrics["method"]) == ("synthetic_line", "traditional")


def test_time_error_clamps_past_the_end_of_the_reference() -> None:
    # Reference ends at t = 10 s (y = 2); the EE sits 0.1 m short at y = 1.9 until t = 14 s.
    log = straight_line_log(offset=(0.0, 0.0, 0.0), lag_m=0.1, ee_yaw=0.0, t_start=9.0, t_end=14.0)
    ee = log.ee_pose_measured.copy()
    ee[:, 1] = np.minimum(ee[:, 1], 1.9)
    log = RunLog(**{**log.__dict__, "ee_pose_measured": ee})
    metrics = compute_metrics(log)
    t = log.t
    expected = np.abs(np.minimum(0.2 * t, 2.0) - np.minimum(0.2 * t - 0.1, 1.9))
    assert metrics["rms_time_error_m"] == pytest.approx(float(np.sqrt(np.mean(expected ** 2))), rel=1e-9)
    assert metrics["rms_contour_error_m"] == pytest.approx(0.0, abs=1e-12)


def test_completion_time_is_first_sample_within_one_centimetre_of_the_end() -> None:
    log = straight_line_log(offset=(0.0, 0.0, 0.0), lag_m=0.0, ee_yaw=0.0, speed=0.25, t_start=0.0, t_end=10.0)
    ee = log.ee_pose_measured.copy()
    ee[:, 1] = np.minimum(0.25 * log.t, 2.0)
    log = RunLog(**{**log.__dict__, "ee_pose_measured": ee})
    metrics = compute_metrics(log)
    # y >= 1.99 m first at t = 7.96 s (100 Hz samples); the log starts at t = 0.
    assert metrics["completion_time_s"] == pytest.approx(7.96, abs=0.011)
    assert metrics["final_path_progress"] == pytest.approx(1.0)


def test_yaw_error_is_wrapped() -> None:
    log = straight_line_log(offset=(0.0, 0.0, 0.0), ee_yaw=-3.1)
    ref = poses(log.ref_pose[:, :3], 3.1)
    metrics = compute_metrics(RunLog(**{**log.__dict__, "ref_pose": ref}))
    assert metrics["max_yaw_error_rad"] == pytest.approx(2.0 * math.pi - 6.2, abs=1e-9)


def test_block_with_known_stop_gives_rest_and_resume_latency_and_growth() -> None:
    metrics = compute_metrics(blocked_log())
    (block,) = metrics["blocked_intervals"]
    assert (block["start_s"], block["end_s"], block["subsystem"]) == (4.0, 6.0, "base")
    # Speed 0.2 (1 - tau/0.3) drops below 0.01 m/s at tau = 0.285 s; samples every 10 ms.
    assert block["rest_latency_s"] == pytest.approx(0.29, abs=0.015)
    # Restart at 6.2 s with 0.5 m/s^2: above 0.02 m/s at 6.24 s.
    assert block["resume_latency_s"] == pytest.approx(0.24, abs=0.015)
    assert block["error_growth_m"] == pytest.approx(0.002, abs=1e-9)
    assert metrics["blocked_time_s"] == pytest.approx(2.0)
    assert metrics["max_contour_error_m"] == pytest.approx(0.002, abs=1e-9)
    assert metrics["max_cmd_linear_mps"] is None  # no commands recorded


def test_blocked_time_counts_overlapping_blocks_once() -> None:
    """The base and the arm blocked at once: the robot waits once (the completion allowance)."""
    blocks = [BlockedInterval(2.0, 5.0, "base"), BlockedInterval(4.0, 6.0, "arm"),
              BlockedInterval(8.0, 9.0, "base"), BlockedInterval(8.5, 8.7, "arm")]
    assert blocked_time_s(blocks) == pytest.approx(4.0 + 1.0)
    assert blocked_time_s(list(reversed(blocks))) == pytest.approx(5.0)
    assert blocked_time_s([]) == 0.0
    metrics = compute_metrics(RunLog(**{**blocked_log().__dict__, "blocked_intervals": tuple(blocks[:2])}))
    assert metrics["blocked_time_s"] == pytest.approx(4.0)


def test_block_never_at_rest_gives_null_rest_latency() -> None:
    log = blocked_log()
    q = np.zeros((log.n_samples, 7))
    q[:, 0] = 0.1 * np.sin(2.0 * log.t)  # the arm keeps waving (up to 0.2 rad/s) all along
    (block,) = compute_metrics(RunLog(**{**log.__dict__, "q_arm": q}))["blocked_intervals"]
    assert block["rest_latency_s"] is None
    assert block["resume_latency_s"] == pytest.approx(0.0)  # still moving when the block ends


def test_block_never_resumed_gives_null_resume_latency() -> None:
    log = blocked_log()
    base = log.base_pose.copy()
    base[log.t >= 6.0, 0] = base[np.searchsorted(log.t, 6.0), 0]  # stays where it stopped
    (block,) = compute_metrics(RunLog(**{**log.__dict__, "base_pose": base}))["blocked_intervals"]
    assert block["rest_latency_s"] == pytest.approx(0.29, abs=0.015)
    assert block["resume_latency_s"] is None


def test_closed_loop_path_does_not_complete_at_the_start_and_tracking_does_not_jump() -> None:
    # Square loop, start == end; the EE follows it exactly at 0.5 m/s for 8 s (4 m).
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], dtype=float)
    ref_s = np.arange(5, dtype=float)
    t = np.arange(0.0, 8.0 + 1e-9, 0.01)
    s = 0.5 * t
    ee = np.column_stack([np.interp(s, ref_s, corners[:, j]) for j in range(3)])
    log = RunLog(t=t, ee_pose_measured=poses(ee, 0.0), base_pose=np.zeros((t.size, 3)),
                 q_arm=np.zeros((t.size, 7)), ref_s=ref_s, ref_t=ref_s / 0.5, ref_pose=poses(corners, 0.0))
    metrics = compute_metrics(log)
    assert metrics["completion_time_s"] == pytest.approx(7.98, abs=0.011)  # 1 cm before the end
    tracked = track_along_path(ee, corners, ref_s)
    np.testing.assert_allclose(tracked.s, s, atol=1e-9)


def test_projection_ties_take_the_largest_s() -> None:
    # The path stands still in position from s=1 to s=2 (a pure rotation), then moves on.
    path = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    proj = project_onto_path(np.array([[1.0, 0.3, 0.0], [np.nan, 0, 0]]), path, np.array([0.0, 1.0, 2.0, 3.0]))
    assert proj.distance_m[0] == pytest.approx(0.3)
    assert proj.s[0] == pytest.approx(2.0)
    assert math.isnan(proj.distance_m[1]) and proj.segment[1] == -1


def test_yaw_from_quaternion_matches_rotation_matrix() -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    r10 = 2 * (x * y + w * z)
    r00 = 1 - 2 * (y * y + z * z)
    np.testing.assert_allclose(yaw_from_quaternion(q), np.arctan2(r10, r00), atol=1e-12)
    np.testing.assert_allclose(yaw_from_quaternion(3.0 * q), np.arctan2(r10, r00), atol=1e-12)


def test_write_metrics_turns_nan_into_null(tmp_path) -> None:
    path = write_metrics({"a": float("nan"), "b": [np.float64(1.5), {"c": np.inf}], "n": np.int64(3)},
                         tmp_path / "m" / "metrics.json")
    assert json.loads(path.read_text()) == {"a": None, "b": [1.5, {"c": None}], "n": 3}


def test_global_projection_matches_brute_force_on_random_paths() -> None:
    from mm_bringup.metrics import _project_brute_force

    rng = np.random.default_rng(7)
    for m in (2, 5, 60):
        path = np.cumsum(rng.normal(scale=[0.3, 0.3, 0.05], size=(m, 3)), axis=0)
        path[m // 2] = path[m // 2 - 1]  # a zero-length segment
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        points = path[rng.integers(0, m, 200)] + rng.normal(scale=0.4, size=(200, 3))
        proj = project_onto_path(points, path, s)
        np.testing.assert_allclose(proj.distance_m, _project_brute_force(points, path), atol=1e-12)
        # The reported nearest point is at the reported distance.
        i, u = proj.segment, proj.fraction
        nearest = path[i] + u[:, None] * (path[i + 1] - path[i])
        np.testing.assert_allclose(np.linalg.norm(points - nearest, axis=1), proj.distance_m, atol=1e-12)


def test_tracking_follows_its_branch_through_a_self_intersection() -> None:
    # Path: along +x through the origin, a loop, and back through the origin along +y.
    leg1 = np.column_stack([np.linspace(-1, 1, 21), np.zeros(21), np.zeros(21)])
    loop = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    path = np.vstack([leg1, loop[:2], np.column_stack([np.zeros(21), np.linspace(1, -1, 21), np.zeros(21)])])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    # The EE walks the first leg 1 mm to the side (-y), passing the crossing at the origin, where
    # it lies exactly on the second pass: the global nearest point jumps there, the tracker not.
    ee = leg1 + [0.0, -0.001, 0.0]
    tracked = track_along_path(ee, path, s)
    np.testing.assert_allclose(tracked.s, s[:21], atol=1e-9)
    np.testing.assert_allclose(tracked.distance_m, 0.001, atol=1e-12)
    jumped = project_onto_path(ee[10:11], path, s)
    assert jumped.distance_m[0] == pytest.approx(0.0, abs=1e-12)
    assert jumped.s[0] == pytest.approx(s[-1] - 0.999, abs=1e-9)  # on the second pass


def _rotation_in_place_log(ee_yaw: np.ndarray, t: np.ndarray) -> RunLog:
    """A plan that only turns the EE by 1 rad about z at a fixed point (s = 0.3 m per rad)."""
    ref_yaw = np.linspace(0.0, 1.0, 51)
    ref_s = 0.3 * ref_yaw
    point = np.tile([[0.5, 0.2, 0.8]], (51, 1))
    ee = np.tile([[0.5, 0.2, 0.8]], (t.size, 1))
    return RunLog(t=t, ee_pose_measured=poses(ee, ee_yaw), base_pose=np.zeros((t.size, 3)),
                  q_arm=np.zeros((t.size, 7)), ref_s=ref_s, ref_t=np.linspace(0.0, 4.0, 51),
                  ref_pose=poses(point, ref_yaw))


def test_a_robot_that_does_not_turn_makes_no_progress_along_a_rotation_in_place() -> None:
    t = np.arange(0.0, 6.0 + 1e-9, 0.01)
    stalled = compute_metrics(_rotation_in_place_log(np.zeros(t.size), t))
    assert stalled["final_path_progress"] == pytest.approx(0.0, abs=1e-9)
    assert stalled["completion_time_s"] is None
    turning = compute_metrics(_rotation_in_place_log(np.minimum(t / 4.0, 1.0), t))
    assert turning["final_path_progress"] == pytest.approx(1.0)
    # yaw within 0.033 rad of the end first at t = 4 (1 - 0.033) = 3.868 s
    assert turning["completion_time_s"] == pytest.approx(3.87, abs=0.011)


def test_tracking_stays_on_the_outward_leg_of_a_reversal() -> None:
    # Out along +x to 0.3 m and back along the same line; the EE stalls 0.1 m out.
    x = np.concatenate([np.linspace(0.0, 0.3, 31), np.linspace(0.29, 0.0, 30)])
    path = np.column_stack([x, np.zeros_like(x), np.full_like(x, 0.5)])
    s = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(x)))])
    t = np.arange(0.0, 8.0 + 1e-9, 0.01)
    ee_x = np.minimum(0.05 * t, 0.1)
    ee = np.column_stack([ee_x, np.full(t.size, 0.0005), np.full(t.size, 0.5)])
    log = RunLog(t=t, ee_pose_measured=poses(ee, 0.0), base_pose=np.zeros((t.size, 3)), q_arm=np.zeros((t.size, 7)),
                 ref_s=s, ref_t=s / 0.1, ref_pose=poses(path, 0.0))
    metrics = compute_metrics(log)
    assert metrics["final_path_progress"] == pytest.approx(0.1 / 0.6, abs=1e-6)  # not 0.5 / 0.6 (the way back)
    assert metrics["completion_time_s"] is None
    tracked = track_along_path(ee, path, s)
    np.testing.assert_allclose(tracked.s, ee_x, atol=1e-9)


def test_an_ee_pushed_back_on_a_reversal_does_not_jump_to_a_leg_planned_later() -> None:
    # Out along +x to 0.3 m (planned by 3 s) and back (planned 3-6 s); the EE gets to 0.2 m by
    # 2 s, is pushed back 2 cm by 2.5 s (an obstacle) and then stands there.
    x = np.concatenate([np.linspace(0.0, 0.3, 31), np.linspace(0.29, 0.0, 30)])
    path = np.column_stack([x, np.zeros_like(x), np.full_like(x, 0.5)])
    s = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(x)))])
    t = np.arange(0.0, 8.0 + 1e-9, 0.01)
    ee_x = np.where(t < 2.0, 0.1 * t, np.maximum(0.2 - 0.04 * (t - 2.0), 0.18))
    ee = np.column_stack([ee_x, np.zeros(t.size), np.full(t.size, 0.5)])
    log = RunLog(t=t, ee_pose_measured=poses(ee, 0.0), base_pose=np.zeros((t.size, 3)), q_arm=np.zeros((t.size, 7)),
                 ref_s=s, ref_t=s / 0.1, ref_pose=poses(path, 0.0))
    metrics = compute_metrics(log)
    assert metrics["final_path_progress"] == pytest.approx(0.18 / 0.6, abs=1e-6)  # not (0.6 - 0.18) / 0.6
    assert metrics["completion_time_s"] is None
    # Without the plan's times the later leg, which the EE moves along, would capture it.
    untimed = track_along_path(ee, path, s)
    assert untimed.s[-1] == pytest.approx(0.6 - 0.18, abs=1e-6)
