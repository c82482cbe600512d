"""The in-process runner on a tiny straight line: every method gives a finite, complete run log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_bringup.inprocess import run_inprocess
from mm_bringup.metrics import compute_metrics
from mm_bringup.scenario import Scenario, load_scenario
from mm_coordination.control import CONTROL_METHODS
from mm_sim_bridge.backend import MockBackend
from mm_sim_bridge.events import Event

FINITE_KEYS = ("rms_contour_error_m", "max_contour_error_m", "rms_time_error_m", "rms_yaw_error_rad",
               "max_cmd_linear_mps", "max_cmd_angular_radps", "max_cmd_joint_radps", "final_path_progress")


@pytest.fixture(scope="module")
def tiny() -> Scenario:
    return load_scenario("tiny_straight_line")


@pytest.fixture(scope="module")
def logs(tiny: Scenario) -> dict:
    return {method: run_inprocess(tiny, method) for method in CONTROL_METHODS}


@pytest.mark.parametrize("method", CONTROL_METHODS)
def test_each_method_gives_finite_metrics(logs: dict, tiny: Scenario, method: str) -> None:
    log = logs[method]
    assert log.method == method and log.scenario == "tiny_straight_line"
    assert log.t[0] == 0.0 and log.t[-1] == pytest.approx(tiny.duration_s)
    assert np.allclose(np.diff(log.t), 0.01)  # the state rate, 100 Hz
    for name in ("ee_pose_measured", "base_pose", "q_arm", "cmd_base", "cmd_arm"):
        assert np.all(np.isfinite(getattr(log, name))), name
    metrics = compute_metrics(log)
    for key in FINITE_KEYS:
        assert metrics[key] is not None and math.isfinite(metrics[key]), key
    assert metrics["path_length_s"] > 0.05  # the operator moved the EE (m)
    assert metrics["max_cmd_linear_mps"] <= 0.5 + 1e-9 and metrics["max_cmd_angular_radps"] <= 0.8 + 1e-9
    # the reference is the plan: starts at the initial EE pose and goes along world +y
    assert np.allclose(log.ref_pose[0, :3], log.ee_pose_measured[0, :3], atol=1e-3)
    assert log.ref_pose[-1, 1] - log.ref_pose[0, 1] > 0.05
    assert abs(log.ref_pose[-1, 0] - log.ref_pose[0, 0]) < 1e-3


def test_progress_estimates_are_logged_for_the_perceptive_methods_only(logs: dict) -> None:
    assert np.all(np.isnan(logs["traditional"].s_star))
    for method in ("perceptive", "perceptive_paper"):
        s = logs[method].s_star
        assert np.all(np.isfinite(s[5:])) and np.all(np.diff(s[np.isfinite(s)]) >= -1e-9)  # monotone
        assert np.all(np.isfinite(logs[method].s_b[5:])) and np.all(np.isfinite(logs[method].s_a[5:]))


def test_deterministic(tiny: Scenario, logs: dict) -> None:
    again = run_inprocess(tiny, "traditional")
    assert np.array_equal(again.ee_pose_measured, logs["traditional"].ee_pose_measured)
    assert np.array_equal(again.cmd_arm, logs["traditional"].cmd_arm)


def test_progress_callback_and_unknown_method(tiny: Scenario) -> None:
    with pytest.raises(ValueError, match="unknown control method 'fast'"):
        run_inprocess(tiny, "fast")
    with pytest.raises(ValueError, match="base_measurement"):
        run_inprocess(tiny, "perceptive", base_measurement="gps")
    calls: list[tuple[float, float]] = []
    short = Scenario(name="short", duration_s=3.0, joy=tiny.joy, sim=tiny.sim,  # tiny's Joy starts at 2 s
                     events=(Event(2.2, "block_base"), Event(2.6, "unblock_base")))
    backend = MockBackend()
    log = run_inprocess(short, "perceptive", backend=backend, progress=lambda t, d: calls.append((t, d)))
    assert [round(t, 6) for t, _ in calls] == [1.0, 2.0, 3.0] and all(d == 3.0 for _, d in calls)
    assert [(b.start_s, b.end_s, b.subsystem) for b in log.blocked_intervals] == [(2.2, 2.6, "base")]
    assert not backend.base_blocked  # the runner fired both events on a backend without a schedule
