"""The invariant judge on constructed run logs: each invariant violated and kept (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from mm_bringup.invariants import INVARIANTS, InvariantError, judge, judge_details, track_position_arc
from mm_bringup.runlog import RunLog

RATE_HZ = 100.0
SPEED = 0.1  # m/s along the plan


def _quat(yaw: np.ndarray) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=float)
    return np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)])


def _line_log(t_end: float = 14.0, ee_offset: np.ndarray | None = None, ee_yaw: np.ndarray | None = None,
              ee_x: np.ndarray | None = None, cmd_arm: np.ndarray | None = None,
              s_ref: np.ndarray | None = None, ref_t: np.ndarray | None = None) -> RunLog:
    """Plan: 1 m along +x at 0.1 m/s from t = 0 (grows until 10 s); the EE follows it exactly and
    the commands are non-zero while it moves, exactly zero from 10.5 s."""
    t = np.round(np.arange(0.0, t_end + 1e-9, 1.0 / RATE_HZ), 9)
    ref_s = np.linspace(0.0, 1.0, 501)
    ref_t = ref_s / SPEED if ref_t is None else ref_t
    ref = np.column_stack([ref_s, np.zeros_like(ref_s), np.full_like(ref_s, 0.8)])
    x = np.minimum(SPEED * t, 1.0) if ee_x is None else ee_x
    ee = np.column_stack([x, np.zeros_like(t), np.full_like(t, 0.8)])
    if ee_offset is not None:
        ee = ee + ee_offset
    moving = t < 10.5
    cmd_base = np.column_stack([np.where(moving, 0.1, 0.0), np.zeros_like(t)])
    if cmd_arm is None:
        cmd_arm = np.zeros((t.size, 7))
        cmd_arm[:, 2] = np.where(moving, 0.05, 0.0)
    s_ref = np.minimum(SPEED * t, 1.0) if s_ref is None else s_ref
    return RunLog(t=t, ee_pose_measured=np.hstack([ee, _quat(np.zeros(t.size) if ee_yaw is None else ee_yaw)]),
                  base_pose=np.zeros((t.size, 3)), q_arm=np.zeros((t.size, 7)), ref_s=ref_s, ref_t=ref_t,
                  ref_pose=np.hstack([ref, _quat(np.zeros_like(ref_s))]), cmd_base=cmd_base, cmd_arm=cmd_arm,
                  s_ref=s_ref, scenario="line", method="test")


def test_a_clean_run_keeps_every_invariant() -> None:
    verdict = judge_details(_line_log())
    assert verdict.violations == () and verdict.first_s == {} and verdict.after_stop_s == 0.0
    assert judge(_line_log()) == []
    assert INVARIANTS == ("non_finite_command", "moves_after_stop", "off_path", "retrace")


def test_non_finite_command_after_the_first_command() -> None:
    log = _line_log()
    arm = log.cmd_arm.copy()
    arm[500, 4] = np.nan
    verdict = judge_details(_line_log(cmd_arm=arm))
    assert verdict.violations == ("non_finite_command",)
    assert verdict.first_s["non_finite_command"] == pytest.approx(5.0)
    arm = log.cmd_arm.copy()
    arm[:30] = np.nan  # a bag before its first arm command message: not a violation
    assert judge(_line_log(cmd_arm=arm)) == []


def test_moves_after_stop_needs_two_seconds_past_the_stop() -> None:
    log = _line_log()
    arm = log.cmd_arm.copy()
    arm[1160, 0] = 1e-6  # 11.6 s: the plan stopped growing at 10 s, s_ref reached its end at 10 s
    assert judge(_line_log(cmd_arm=arm)) == []
    arm[1210, 0] = -1e-6  # 12.1 s: more than 2 s after the stop
    verdict = judge_details(_line_log(cmd_arm=arm))
    assert verdict.violations == ("moves_after_stop",)
    assert verdict.first_s["moves_after_stop"] == pytest.approx(12.1)
    assert verdict.after_stop_s == pytest.approx(0.01) and verdict.after_stop_max_command == pytest.approx(1e-6)


def test_moves_after_stop_counts_from_when_the_reference_reaches_the_end() -> None:
    t = np.round(np.arange(0.0, 14.0 + 1e-9, 0.01), 9)
    lagging = np.minimum(0.08 * t, 1.0)  # the reference reaches the plan's end at 12.5 s
    log = _line_log(s_ref=lagging)
    arm = log.cmd_arm.copy()
    arm[1300:1400, 1] = 0.01  # 13-14 s: within 2 s of 12.5 s
    assert judge(_line_log(s_ref=lagging, cmd_arm=arm)) == []
    # a safe stop (s_ref NaN) counts as "at the end": a command 2 s into it is a violation
    safe = np.minimum(SPEED * t, 1.0)
    safe[t >= 10.0] = np.nan
    arm = log.cmd_arm.copy()
    arm[1250, 1] = 0.01
    assert judge(_line_log(s_ref=safe, cmd_arm=arm)) == ["moves_after_stop"]


def test_moves_after_stop_restarts_when_the_plan_grows_again() -> None:
    ref_s = np.linspace(0.0, 1.0, 501)
    ref_t = ref_s / SPEED
    ref_t[-1] = 11.0  # the last sample appended at 11 s: the plan grew again then
    log = _line_log(ref_t=ref_t)
    arm = log.cmd_arm.copy()
    arm[1250, 0] = 0.01  # 12.5 s: 1.5 s after the plan last grew
    assert judge(_line_log(ref_t=ref_t, cmd_arm=arm)) == []
    arm[1310, 0] = 0.01  # 13.1 s
    assert judge(_line_log(ref_t=ref_t, cmd_arm=arm)) == ["moves_after_stop"]


def test_moves_after_stop_needs_s_ref() -> None:
    t = np.arange(0.0, 14.0 + 1e-9, 0.01)
    with pytest.raises(InvariantError, match="s_ref"):
        judge(_line_log(s_ref=np.full(t.size, np.nan)))


def test_off_path_in_position_and_in_yaw() -> None:
    t = np.round(np.arange(0.0, 14.0 + 1e-9, 0.01), 9)
    offset = np.zeros((t.size, 3))
    offset[(t > 3.0) & (t < 4.0), 1] = 0.09
    assert judge(_line_log(ee_offset=offset)) == []
    offset[(t > 3.0) & (t < 4.0), 1] = 0.11
    verdict = judge_details(_line_log(ee_offset=offset))
    assert verdict.violations == ("off_path",) and verdict.first_s["off_path"] == pytest.approx(3.01)
    yaw = np.where((t > 6.0) & (t < 6.5), 0.29, 0.0)
    assert judge(_line_log(ee_yaw=yaw)) == []
    yaw = np.where((t > 6.0) & (t < 6.5), -0.31, 0.0)
    assert judge(_line_log(ee_yaw=yaw)) == ["off_path"]


def test_a_plan_that_rotates_in_place_is_not_off_path_midway() -> None:
    # The plan turns the EE by 1.5 rad at a fixed point; the EE is halfway through the turn.
    t = np.round(np.arange(0.0, 4.0 + 1e-9, 0.01), 9)
    ref_yaw = np.linspace(0.0, 1.5, 101)
    point = np.tile([0.5, 0.0, 0.8], (101, 1))
    ee = np.tile([0.5, 0.001, 0.8], (t.size, 1))
    log = RunLog(t=t, ee_pose_measured=np.hstack([ee, _quat(np.minimum(0.5 * t, 0.75))]),
                 base_pose=np.zeros((t.size, 3)), q_arm=np.zeros((t.size, 7)), ref_s=0.3 * ref_yaw,
                 ref_t=np.linspace(0.0, 3.0, 101), ref_pose=np.hstack([point, _quat(ref_yaw)]),
                 cmd_base=np.zeros((t.size, 2)), cmd_arm=np.zeros((t.size, 7)), s_ref=np.zeros(t.size))
    assert "off_path" not in judge(log)


def test_retrace_is_going_back_along_the_path_by_more_than_two_centimetres() -> None:
    t = np.round(np.arange(0.0, 14.0 + 1e-9, 0.01), 9)
    x = np.minimum(SPEED * t, 1.0)
    back = x.copy()
    back[(t >= 5.0) & (t < 6.0)] = 0.5 - 0.015 * (t[(t >= 5.0) & (t < 6.0)] - 5.0)  # back by 1.5 cm
    back[t >= 6.0] = np.minimum(0.485 + SPEED * (t[t >= 6.0] - 6.0), 1.0)
    assert judge(_line_log(ee_x=back)) == []
    back[(t >= 5.0) & (t < 6.0)] = 0.5 - 0.03 * (t[(t >= 5.0) & (t < 6.0)] - 5.0)  # back by 3 cm
    back[t >= 6.0] = np.minimum(0.47 + SPEED * (t[t >= 6.0] - 6.0), 1.0)
    verdict = judge_details(_line_log(ee_x=back))
    assert verdict.violations == ("retrace",)
    assert 5.6 <= verdict.first_s["retrace"] <= 5.8  # more than 2 cm behind its furthest progress


def test_a_reversal_is_progress_not_retrace() -> None:
    # Out along +x to 0.3 m and back along the same line, the plan growing at 0.1 m/s; the EE
    # follows it 2 cm behind (it cuts the turn short) and, in a second run, stalls 0.1 m out
    # while the plan already holds the way back.
    x = np.concatenate([np.linspace(0.0, 0.3, 151), np.linspace(0.298, 0.0, 150)])
    path = np.column_stack([x, np.zeros_like(x), np.full_like(x, 0.8)])
    arc = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(x)))])
    t = np.round(np.arange(0.0, 9.0 + 1e-9, 0.01), 9)
    ee_arc = np.clip(SPEED * t - 0.02, 0.0, arc[-1])
    ee = np.column_stack([np.interp(ee_arc, arc, x), np.full(t.size, 0.003), np.full(t.size, 0.8)])
    sigma, _ = track_position_arc(ee, path, t, arc / SPEED)
    assert np.max(np.maximum.accumulate(sigma) - sigma) < 0.005  # at most mm of doubt at the turn
    stalled = ee.copy()
    stalled[t > 1.0, 0] = 0.08
    sigma, _ = track_position_arc(stalled, path, t, arc / SPEED)
    assert np.nanmax(np.abs(sigma[t > 1.2] - 0.08)) < 1e-6
    for positions in (ee, stalled):
        log = RunLog(t=t, ee_pose_measured=np.hstack([positions, _quat(np.zeros(t.size))]),
                     base_pose=np.zeros((t.size, 3)), q_arm=np.zeros((t.size, 7)), ref_s=arc, ref_t=arc / SPEED,
                     ref_pose=np.hstack([path, _quat(np.zeros_like(x))]), cmd_base=np.zeros((t.size, 2)),
                     cmd_arm=np.zeros((t.size, 7)), s_ref=np.minimum(SPEED * t, arc[-1]))
        assert "retrace" not in judge(log)


def test_a_tight_hairpin_ahead_does_not_capture_the_tracker() -> None:
    # The path goes 0.3 m along +x, 2 cm back along itself, then off along +y; the EE follows
    # the first leg to the hairpin's tip and stops there (its plan ended, say).
    leg1 = np.column_stack([np.linspace(0.0, 0.3, 151), np.zeros(151)])
    back = np.column_stack([np.linspace(0.299, 0.28, 20), np.full(20, 0.0003)])
    off = np.column_stack([np.full(50, 0.28), np.linspace(0.002, 0.1, 50)])
    xy = np.vstack([leg1, back, off])
    path = np.column_stack([xy, np.full(len(xy), 0.8)])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    t = np.round(np.arange(0.0, 6.0 + 1e-9, 0.01), 9)
    ee = np.column_stack([np.minimum(SPEED * t, 0.3), np.full(t.size, 0.0002), np.full(t.size, 0.8)])
    sigma, _ = track_position_arc(ee, path, t, np.zeros_like(arc))  # the whole path planned at once
    assert np.nanmax(np.abs(sigma - np.minimum(SPEED * t, 0.3))) < 0.005  # mm of doubt at the tip only
    log = RunLog(t=t, ee_pose_measured=np.hstack([ee, _quat(np.zeros(t.size))]), base_pose=np.zeros((t.size, 3)),
                 q_arm=np.zeros((t.size, 7)), ref_s=arc, ref_t=np.zeros_like(arc),
                 ref_pose=np.hstack([path, _quat(np.zeros_like(arc))]), cmd_base=np.zeros((t.size, 2)),
                 cmd_arm=np.zeros((t.size, 7)), s_ref=np.full(t.size, arc[-1]))
    assert "retrace" not in judge(log)
