"""The ``pybullet_sim`` parameter table and its mapping to :class:`~mm_sim_bridge.config.SimConfig` (pure).

The node (:mod:`mm_sim_bridge.node`) declares these parameters and builds its backend with
:func:`sim_config_from_params`; the in-process experiment runner and the scenario files use the
same names and the same mapping, so a scenario's ``sim:`` section means the same thing on both
runners. No rclpy here.

Parameters that only the node uses (rates of its publishers, watchdogs, fault injection, the GUI
flag's window) are in the table too, so the table is the node's one list; the mapping ignores them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from mm_description import robot_params
from mm_sim_bridge.config import (
    ArmDynamicsConfig,
    BaseDynamicsConfig,
    GroundConfig,
    ObstacleConfig,
    OdometryConfig,
    SimConfig,
    SimConfigError,
)

__all__ = [
    "INITIAL_STATE_PARAMETERS",
    "NODE_ONLY_PARAMETERS",
    "PARAMETERS",
    "SimParam",
    "check_sim_params",
    "parameter_defaults",
    "sim_config_from_params",
]


@dataclass(frozen=True)
class SimParam:
    """One ``pybullet_sim`` parameter.

    Attributes:
        name: Parameter name.
        default: Default value; its Python type is the ROS parameter type.
        description: What it does, with its unit.
        low: Inclusive lower bound of a number, or None.
        high: Inclusive upper bound of a number, or None.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None


_ARM_HOME = [float(v) for v in robot_params().arm_home]

# One table: name, default, description (with unit), range. Defaults equal the SimConfig defaults.
PARAMETERS: tuple[SimParam, ...] = (
    SimParam("real_time_factor", 1.0, "sim time / wall time [-]; 0 = as fast as possible", 0.0, 1000.0),
    SimParam("physics_rate_hz", 1000.0, "physics step rate [Hz]", 100.0, 10000.0),
    SimParam("actuator_rate_hz", 200.0, "actuator/odometry update rate, divides physics rate [Hz]", 10.0, 10000.0),
    SimParam("state_rate_hz", 100.0, "/joint_states, /odom, /ground_truth/odom rate in sim time [Hz]", 1.0, 1000.0),
    SimParam("clock_period_s", 0.005, "/clock period in sim time [s]", 0.001, 0.1),
    SimParam("status_rate_hz", 1.0, "/sim/status rate in wall time [Hz]", 0.1, 50.0),
    SimParam("tick_period_s", 0.005, "wall-clock timer period that steps the physics [s]", 0.0005, 0.1),
    SimParam("base_cmd_timeout_s", 0.5, "a /cmd_vel older than this (sim time) becomes zero [s]", 0.01, 10.0),
    SimParam("base_command", "twist", "base command type on cmd_vel: 'twist' (geometry_msgs/Twist, a vendor "
             "driver) or 'twist_stamped' (TwistStamped, Jazzy's diff_drive_controller)"),
    SimParam("arm_cmd_timeout_s", 0.1, "an arm command older than this (sim time) becomes zero [s]", 0.01, 10.0),
    SimParam("start_clock_subscribers", 0, "hold sim time at 0 until /clock has this many subscribers; 0 = start at once", 0, 1000),
    SimParam("start_wait_timeout_s", 15.0, "wall time after which a held start goes ahead anyway [s]", 0.0, 600.0),
    SimParam("step_hang_timeout_s", 2.0, "a physics step running longer than this (wall) is a fault [s]", 0.1, 60.0),
    SimParam("base_lag_s", 0.5, "first-order lag of the wheel drive [s]", 0.0, 5.0),
    SimParam("base_start_delay_s", 0.3, "dead start of the wheel drive from rest [s]", 0.0, 5.0),
    SimParam("base_dead_time_s", 0.0, "transport delay of every wheel command [s]", 0.0, 5.0),
    SimParam("wheel_torque_limit_nm", 0.0, "wheel motor torque limit [N m]; 0 = the URDF effort", 0.0, 1000.0),
    SimParam("arm_time_constant_s", 0.03, "arm joint velocity loop time constant [s]", 0.0, 1.0),
    SimParam("wheel_friction", 0.6, "wheel-ground friction coefficient [-]", 0.01, 3.0),
    SimParam("lateral_friction_scale", 1.0, "wheel friction along the axle / along the tread [-]", 0.01, 2.0),
    SimParam("base_wall_gap_m", 0.03, "free distance from the base's front to a block_base wall [m]", 0.0, 2.0),
    SimParam("odometry_slip_factor", 0.0, "chi the wheel odometry assumes [-]; 0 = the robot's", 0.0, 10.0),
    SimParam("initial_x_m", 0.0, "initial base_link x in odom [m]", -1e3, 1e3),
    SimParam("initial_y_m", 0.0, "initial base_link y in odom [m]", -1e3, 1e3),
    SimParam("initial_yaw_rad", 0.0, "initial base_link heading [rad]", -math.pi, math.pi),
    SimParam("initial_arm_q", _ARM_HOME, "initial arm joint positions, arm joint order [rad]"),
    SimParam("event_schedule_file", "", "YAML event schedule (see mm_sim_bridge.events); '' = none"),
    SimParam("gui", False, "open the PyBullet GUI"),
    SimParam("fault_injection", "", "test hook: '' | 'raise' | 'hang' at fault_at_s"),
    SimParam("fault_at_s", 1.0, "sim time of the injected fault [s]", 0.0, 1e6),
    SimParam("fault_hang_s", 5.0, "wall duration of an injected hang [s]", 0.0, 600.0),
)

#: Parameters that set the initial robot state (a scenario gives them in ``initial:``).
INITIAL_STATE_PARAMETERS = ("initial_x_m", "initial_y_m", "initial_yaw_rad", "initial_arm_q")
#: Parameters the node uses itself; :func:`sim_config_from_params` ignores them.
NODE_ONLY_PARAMETERS = (
    "real_time_factor", "state_rate_hz", "clock_period_s", "status_rate_hz", "tick_period_s",
    "base_cmd_timeout_s", "arm_cmd_timeout_s", "base_command", "step_hang_timeout_s", "event_schedule_file",
    "start_clock_subscribers", "start_wait_timeout_s",
    "fault_injection", "fault_at_s", "fault_hang_s",
)

_BY_NAME = {p.name: p for p in PARAMETERS}


def parameter_defaults() -> dict[str, Any]:
    """Name -> default value of every parameter (lists copied)."""
    return {p.name: (list(p.default) if isinstance(p.default, list) else p.default) for p in PARAMETERS}


def _check_value(spec: SimParam, value: Any, where: str) -> Any:
    """The value converted to the parameter's type; raises SimConfigError naming ``where``."""
    name = f"{where}{spec.name}"
    default = spec.default
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise SimConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SimConfigError(f"{name} must be an integer, got {value!r}")
        if (spec.low is not None and value < spec.low) or (spec.high is not None and value > spec.high):
            raise SimConfigError(f"{name} must be in [{spec.low:g}, {spec.high:g}], got {value}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SimConfigError(f"{name} must be a number, got {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise SimConfigError(f"{name} must be finite, got {value!r}")
        if spec.low is not None and number < spec.low:
            raise SimConfigError(f"{name} must be >= {spec.low:g}, got {number:g}")
        if spec.high is not None and number > spec.high:
            raise SimConfigError(f"{name} must be <= {spec.high:g}, got {number:g}")
        return number
    if isinstance(default, str):
        if not isinstance(value, str):
            raise SimConfigError(f"{name} must be a string, got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise SimConfigError(f"{name} must be a list of {len(default)} numbers, got {value!r}")
        try:
            numbers = [float(v) for v in value]
        except (TypeError, ValueError) as error:
            raise SimConfigError(f"{name} must be a list of numbers, got {value!r}") from error
        if not all(math.isfinite(v) for v in numbers):
            raise SimConfigError(f"{name} must be finite, got {value!r}")
        return numbers
    return value


def check_sim_params(values: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """Validate parameter values against the table (unknown names, types, ranges).

    Args:
        values: Parameter name -> value (a subset of the table).
        where: Prefix for error messages, e.g. ``"scenario.yaml: sim."``.

    Returns:
        The values converted to the table's types (ints become floats where the table says float).

    Raises:
        SimConfigError: an unknown name or a bad value; the message names it.
    """
    out: dict[str, Any] = {}
    for name, value in values.items():
        spec = _BY_NAME.get(str(name))
        if spec is None:
            known = ", ".join(sorted(_BY_NAME))
            raise SimConfigError(f"{where}{name}: unknown pybullet_sim parameter; known: {known}")
        out[spec.name] = _check_value(spec, value, where)
    return out


def sim_config_from_params(values: Mapping[str, Any], where: str = "") -> SimConfig:
    """Build the backend's :class:`SimConfig` from ``pybullet_sim`` parameter values.

    Missing parameters take the table's defaults; node-only and initial-state parameters are
    accepted and ignored (the initial state goes to ``Backend.reset``).

    Args:
        values: Parameter name -> value, e.g. the node's declared parameters or a scenario's
            ``sim:`` section.
        where: Prefix for error messages.

    Raises:
        SimConfigError: an unknown name or a bad value (the message names the parameter).
    """
    v = parameter_defaults()
    v.update(check_sim_params(values, where))
    chi_odom = float(v["odometry_slip_factor"])
    if 0.0 < chi_odom < 1.0:
        raise SimConfigError(f"{where}odometry_slip_factor must be 0 (the robot's) or >= 1, got {chi_odom:g}")
    torque = float(v["wheel_torque_limit_nm"])
    try:
        return SimConfig(
            physics_rate_hz=float(v["physics_rate_hz"]),
            actuator_rate_hz=float(v["actuator_rate_hz"]),
            gui=bool(v["gui"]),
            base=BaseDynamicsConfig(
                lag_time_constant_s=float(v["base_lag_s"]),
                start_delay_s=float(v["base_start_delay_s"]),
                dead_time_s=float(v["base_dead_time_s"]),
                wheel_torque_limit_nm=torque if torque > 0.0 else None,
            ),
            arm=ArmDynamicsConfig(time_constant_s=float(v["arm_time_constant_s"])),
            ground=GroundConfig(
                wheel_friction=float(v["wheel_friction"]),
                lateral_friction_scale=float(v["lateral_friction_scale"]),
            ),
            odometry=OdometryConfig(slip_factor=chi_odom if chi_odom > 0.0 else None),
            obstacles=ObstacleConfig(base_gap_m=float(v["base_wall_gap_m"])),
        )
    except SimConfigError as error:
        raise SimConfigError(f"{where}{error}") from error
