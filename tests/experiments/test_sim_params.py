"""The pybullet_sim parameter table and its SimConfig mapping (mm_sim_bridge.params)."""

from __future__ import annotations

import pytest

from mm_sim_bridge.config import SimConfig, SimConfigError
from mm_sim_bridge.params import PARAMETERS, parameter_defaults, sim_config_from_params


def test_defaults_give_the_default_config() -> None:
    assert sim_config_from_params({}) == SimConfig()
    assert sim_config_from_params(parameter_defaults()) == SimConfig()


def test_each_mapped_parameter_reaches_the_config() -> None:
    cfg = sim_config_from_params({
        "physics_rate_hz": 2000.0, "actuator_rate_hz": 400.0, "base_lag_s": 0.7, "base_start_delay_s": 0.2,
        "base_dead_time_s": 0.04, "arm_time_constant_s": 0.05, "wheel_friction": 0.9,
        "lateral_friction_scale": 0.8, "wheel_torque_limit_nm": 40.0, "odometry_slip_factor": 1.2,
        "real_time_factor": 0.0, "initial_x_m": 3.0,  # node-only / initial state: accepted, ignored
    })
    assert (cfg.physics_rate_hz, cfg.actuator_rate_hz) == (2000.0, 400.0)
    assert (cfg.base.lag_time_constant_s, cfg.base.start_delay_s, cfg.base.dead_time_s) == (0.7, 0.2, 0.04)
    assert cfg.base.wheel_torque_limit_nm == 40.0 and cfg.arm.time_constant_s == 0.05
    assert (cfg.ground.wheel_friction, cfg.ground.lateral_friction_scale) == (0.9, 0.8)
    assert cfg.odometry.slip_factor == 1.2
    assert sim_config_from_params({"wheel_torque_limit_nm": 0.0}).base.wheel_torque_limit_nm is None
    assert sim_config_from_params({"base_lag_s": 1}).base.lag_time_constant_s == 1.0  # ints accepted


@pytest.mark.parametrize(("values", "match"), [
    ({"base_lagg_s": 0.5}, "base_lagg_s: unknown pybullet_sim parameter"),
    ({"base_lag_s": -0.1}, "base_lag_s must be >= 0"),
    ({"base_lag_s": "slow"}, "base_lag_s must be a number"),
    ({"gui": 1}, "gui must be true or false"),
    ({"initial_arm_q": [0.0] * 6}, "initial_arm_q must be a list of 7 numbers"),
    ({"odometry_slip_factor": 0.5}, "odometry_slip_factor must be 0"),
    ({"actuator_rate_hz": 300.0}, "must divide physics_rate_hz"),
])
def test_bad_values_name_the_parameter(values: dict, match: str) -> None:
    with pytest.raises(SimConfigError, match=match):
        sim_config_from_params(values, where="here: ")


def test_table_covers_the_node_table() -> None:
    """Every parameter the node declares today is in the table, with the same default and range."""
    pytest.importorskip("rclpy")
    from mm_sim_bridge import node

    ours = {p.name: p for p in PARAMETERS}
    for p in node.PARAMETERS:
        assert p.name in ours, p.name
        assert (ours[p.name].default, ours[p.name].low, ours[p.name].high) == (p.default, p.low, p.high), p.name
