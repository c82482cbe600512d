"""Pure unit tests of the stand-in's core: actuator models, odometry, schedule, configs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_description import robot_params
from mm_sim_bridge import (
    ArmActuator,
    ArmDynamicsConfig,
    BaseActuator,
    BaseDynamicsConfig,
    EventSchedule,
    EventScheduleError,
    MockBackend,
    SimConfig,
    SimConfigError,
    WheelOdometry,
    lag_coefficient,
)

DT = 0.005  # s


def test_lag_coefficient_matches_exponential() -> None:
    alpha = lag_coefficient(DT, 0.5)
    y = 0.0
    for _ in range(100):  # 0.5 s = one time constant
        y += alpha * (1.0 - y)
    assert y == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)
    assert lag_coefficient(DT, 0.0) == 1.0


def test_base_actuator_dead_start_then_lag() -> None:
    act = BaseActuator(BaseDynamicsConfig(lag_time_constant_s=0.5, start_delay_s=0.3), DT, 13.0)
    out = [act.update(np.array([1.0, 1.0]))[0] for _ in range(int(1.3 / DT))]
    assert max(out[: int(0.3 / DT) - 1]) == 0.0  # nothing during the dead start
    # one time constant after the dead start: 1 - 1/e
    assert out[int(0.8 / DT) - 1] == pytest.approx(1.0 - math.exp(-1.0), abs=0.02)


def test_base_actuator_dead_start_does_not_rearm_for_a_small_command() -> None:
    """A command whose lagged output stays below the rest threshold for a while after the dead
    start is followed all the same (the dead start is a delay, not a breakaway threshold)."""
    cfg = BaseDynamicsConfig(lag_time_constant_s=0.6, start_delay_s=0.6)
    act = BaseActuator(cfg, DT, 13.0)
    small = 0.05  # rad/s: alpha * small is below the 1e-3 rad/s rest threshold
    assert lag_coefficient(DT, 0.6) * small < cfg.rest_threshold_radps
    out = [act.update(np.array([small, small]))[0] for _ in range(int(1.2 / DT))]
    assert max(out[: int(0.6 / DT) - 1]) == 0.0
    assert out[-1] == pytest.approx(small * (1.0 - math.exp(-1.0)), rel=0.05)
    for _ in range(int(5.0 / DT)):  # back at rest: the next start waits again
        act.update(np.zeros(2))
    assert act.update(np.array([small, small]))[0] == 0.0


def test_base_actuator_clips_to_wheel_limit_and_rejects_nan() -> None:
    act = BaseActuator(BaseDynamicsConfig(lag_time_constant_s=0.0, start_delay_s=0.0), DT, 2.0)
    assert act.update(np.array([5.0, -5.0])).tolist() == [2.0, -2.0]
    assert act.update(np.array([math.nan, 1.0])).tolist() == [0.0, 0.0]


def test_arm_actuator_time_constant_and_limits() -> None:
    p = robot_params()
    lim = p.arm_limits
    act = ArmActuator(ArmDynamicsConfig(time_constant_s=0.03), DT, np.array(lim.lower),
                      np.array(lim.upper), np.array(lim.velocity))
    q = np.zeros(7)
    cmd = np.full(7, 10.0)  # beyond the 2 rad/s limit
    out = [act.update(cmd, q) for _ in range(int(0.03 / DT))]
    assert out[-1][0] == pytest.approx((1 - math.exp(-1.0)) * lim.velocity[0], rel=1e-6)
    near_upper = np.array(lim.upper) - 0.005
    assert np.all(act.update(cmd, near_upper) <= 1e-12)  # inside the margin: no motion outward
    assert np.all(act.update(-cmd, near_upper) < 0.0)  # motion away from the limit is allowed


def test_odometry_straight_and_turn_exact() -> None:
    p = robot_params()
    odo = WheelOdometry(p.wheel_radius_m, p.track_m, 1.0)
    angles = np.zeros(2)
    for _ in range(100):
        angles += np.array([0.01, 0.01])
        odo.update(angles, np.array([2.0, 2.0]), DT)
    assert odo.estimate.x_m == pytest.approx(p.wheel_radius_m * 1.0, rel=1e-12)
    assert odo.estimate.y_m == pytest.approx(0.0, abs=1e-12)
    odo.reset(0.0, 0.0, 0.0, np.zeros(2))
    angles = np.zeros(2)
    for _ in range(50):  # in place: w = rho (u_r - u_l) / B
        angles += np.array([-0.01, 0.01])
        odo.update(angles, np.array([-2.0, 2.0]), DT)
    assert odo.estimate.yaw_rad == pytest.approx(p.wheel_radius_m * 1.0 / p.track_m, rel=1e-12)
    assert odo.estimate.omega_radps == pytest.approx(p.wheel_radius_m * 4.0 / p.track_m)


def test_schedule_fires_in_order_once(tmp_path) -> None:
    path = tmp_path / "events.yaml"
    path.write_text("events:\n  - {time_s: 2.0, action: unblock_base}\n"
                    "  - {time_s: 1.0, action: block_base}\n"
                    "  - {time_s: 1.5, action: yaw_bias, value: 0.1}\n", encoding="utf-8")
    schedule = EventSchedule.from_yaml(path)
    assert schedule.due(0.5) == []
    assert [e.action for e in schedule.due(1.6)] == ["block_base", "yaw_bias"]
    assert [e.action for e in schedule.due(10.0)] == ["unblock_base"]
    assert schedule.due(10.0) == []


@pytest.mark.parametrize(
    "text, match",
    [
        ("events:\n  - {time_s: 1.0, action: fly}\n", "unknown event action"),
        ("events:\n  - {time_s: -1.0, action: block_base}\n", "time_s"),
        ("events:\n  - {time_s: 1.0, action: yaw_bias}\n", "needs a value"),
        ("events:\n  - {time_s: 1.0, action: block_base, when: 3}\n", "unknown keys"),
        ("[1, 2]\n", "expected a mapping"),
    ],
)
def test_schedule_errors_name_the_file(tmp_path, text: str, match: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(EventScheduleError, match=match) as info:
        EventSchedule.from_yaml(path)
    assert "bad.yaml" in str(info.value)


def test_config_validation() -> None:
    with pytest.raises(SimConfigError, match="lag_time_constant_s"):
        BaseDynamicsConfig(lag_time_constant_s=-1.0)
    with pytest.raises(SimConfigError, match="must divide"):
        SimConfig(physics_rate_hz=1000.0, actuator_rate_hz=300.0)
    with pytest.raises(SimConfigError, match="time_constant_s"):
        ArmDynamicsConfig(time_constant_s=math.nan)
    assert SimConfig().substeps == 5


def test_mock_backend_turn_uses_true_slip() -> None:
    mock = MockBackend(SimConfig(base=BaseDynamicsConfig(start_delay_s=0.0)), true_slip_factor=2.0)
    mock.set_base_velocity(0.0, 0.4)  # driver converts with the model chi = 1.5
    mock.step(5.0)
    s = mock.state()
    assert s.angular_velocity_base_in_base[2] == pytest.approx(0.4 * 1.5 / 2.0, rel=1e-3)
    assert s.odometry.omega_radps == pytest.approx(0.4, rel=1e-3)  # odometry assumes chi 1.5
