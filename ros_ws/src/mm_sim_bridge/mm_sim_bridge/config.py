"""Configuration of the hardware stand-in: frozen dataclasses, validated on construction.

Robot numbers (geometry, limits, the controller's slip factor) are never restated here: they come
from :func:`mm_description.robot_params`. These dataclasses only hold the *simulator's* own
parameters (actuator dynamics, friction, obstacles), with their units in the field docs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


class SimConfigError(ValueError):
    """A stand-in configuration value is out of range; the message names the field."""


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise SimConfigError(message)


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class BaseDynamicsConfig:
    """Wheel drive dynamics of the heavy base (per side, both wheels of a side share the target).

    Attributes:
        lag_time_constant_s: First-order lag of the wheel speed target [s] (Segway-like 0.3-0.8).
        start_delay_s: Dead start: after the base was at rest, a new non-zero command is ignored
            for this long [s] (0 disables).
        dead_time_s: Pure transport delay of every side command [s] (0 disables).
        rest_threshold_radps: Wheel-speed target below which the drive counts as at rest [rad/s].
        wheel_torque_limit_nm: Motor torque limit per wheel [N m]; ``None`` takes the URDF effort.
        max_wheel_accel_radps2: Optional rate limit on the lagged target [rad/s^2]; ``None`` = off.
        velocity_integral_gain_per_s: Integral gain of the drive's wheel-speed loop around Bullet's
            velocity motor [1/s]; real drives have one, and without it the soft Bullet motor
            under contact friction reaches only ~10 % of small targets (0.05 rad/s), so the base
            would not turn for small yaw commands. At a zero target the same gain holds each
            side where it stopped (a brake: Bullet's soft motors alone let a stopped base creep).
            0 disables both.
        velocity_integral_limit_radps: Anti-windup bound of that integral term [rad/s].
        command_slip_factor: chi used by the driver to turn (v, w) into wheel sides [-];
            ``None`` = ``robot_params().slip_factor`` (what a driver tuned for this robot uses).
    """

    lag_time_constant_s: float = 0.5
    start_delay_s: float = 0.3
    dead_time_s: float = 0.0
    rest_threshold_radps: float = 1e-3
    wheel_torque_limit_nm: float | None = None
    max_wheel_accel_radps2: float | None = None
    command_slip_factor: float | None = None
    velocity_integral_gain_per_s: float = 20.0
    velocity_integral_limit_radps: float = 0.5

    def __post_init__(self) -> None:
        _check(_finite(self.velocity_integral_gain_per_s) and self.velocity_integral_gain_per_s >= 0.0,
               f"velocity_integral_gain_per_s must be >= 0, got {self.velocity_integral_gain_per_s}")
        _check(_finite(self.velocity_integral_limit_radps) and self.velocity_integral_limit_radps >= 0.0,
               f"velocity_integral_limit_radps must be >= 0, got {self.velocity_integral_limit_radps}")
        _check(_finite(self.lag_time_constant_s) and self.lag_time_constant_s >= 0.0,
               f"lag_time_constant_s must be >= 0 s, got {self.lag_time_constant_s}")
        _check(_finite(self.start_delay_s) and self.start_delay_s >= 0.0,
               f"start_delay_s must be >= 0 s, got {self.start_delay_s}")
        _check(_finite(self.dead_time_s) and 0.0 <= self.dead_time_s <= 5.0,
               f"dead_time_s must be in [0, 5] s, got {self.dead_time_s}")
        _check(_finite(self.rest_threshold_radps) and self.rest_threshold_radps > 0.0,
               f"rest_threshold_radps must be > 0, got {self.rest_threshold_radps}")
        if self.wheel_torque_limit_nm is not None:
            _check(_finite(self.wheel_torque_limit_nm) and self.wheel_torque_limit_nm > 0.0,
                   f"wheel_torque_limit_nm must be > 0 N m, got {self.wheel_torque_limit_nm}")
        if self.max_wheel_accel_radps2 is not None:
            _check(_finite(self.max_wheel_accel_radps2) and self.max_wheel_accel_radps2 > 0.0,
                   f"max_wheel_accel_radps2 must be > 0, got {self.max_wheel_accel_radps2}")
        if self.command_slip_factor is not None:
            _check(_finite(self.command_slip_factor) and self.command_slip_factor >= 1.0,
                   f"command_slip_factor must be >= 1, got {self.command_slip_factor}")


@dataclass(frozen=True)
class ArmDynamicsConfig:
    """Joint velocity loops of the light arm.

    Attributes:
        time_constant_s: First-order lag of each joint velocity loop [s] (Schunk-like 0.02-0.05).
        position_margin_rad: Motion towards a position limit stops this far before it [rad].
        effort_scale: Motor force = URDF effort x this [-]; finite, so an obstacle stops the arm.
        position_gain_per_s: Gain of the outer loop on the integrated joint reference [1/s],
            added to the velocity target; it keeps a velocity-commanded joint from creeping under
            gravity (Bullet's velocity motors do not converge exactly). 0 = pure velocity.
        max_following_error_rad: The integrated reference stays within this of the measured
            joint [rad] (anti-windup: a blocked arm does not jump when released).
    """

    time_constant_s: float = 0.03
    position_margin_rad: float = 0.01
    effort_scale: float = 1.0
    position_gain_per_s: float = 50.0
    max_following_error_rad: float = 0.02

    def __post_init__(self) -> None:
        _check(_finite(self.time_constant_s) and self.time_constant_s >= 0.0,
               f"time_constant_s must be >= 0 s, got {self.time_constant_s}")
        _check(_finite(self.position_margin_rad) and 0.0 <= self.position_margin_rad < 0.5,
               f"position_margin_rad must be in [0, 0.5) rad, got {self.position_margin_rad}")
        _check(_finite(self.effort_scale) and 0.0 < self.effort_scale <= 10.0,
               f"effort_scale must be in (0, 10], got {self.effort_scale}")
        _check(_finite(self.position_gain_per_s) and 0.0 <= self.position_gain_per_s <= 1000.0,
               f"position_gain_per_s must be in [0, 1000] 1/s, got {self.position_gain_per_s}")
        _check(_finite(self.max_following_error_rad) and 0.0 < self.max_following_error_rad <= 1.0,
               f"max_following_error_rad must be in (0, 1] rad, got {self.max_following_error_rad}")


@dataclass(frozen=True)
class GroundConfig:
    """Wheel-ground contact.

    The wheels' collision cylinders are replaced by spheres of the same radius in the simulator
    (Bullet's cylinder-plane contact jitters and costs twice as much); with isotropic friction and
    Bullet's per-direction (pyramid) friction the skid-steer turning slip then emerges from the
    wheelbase/track geometry: effective chi ~ 1.5 (measured: tests/sim_bridge/test_pybullet_backend.py).

    Attributes:
        wheel_friction: Coulomb friction coefficient wheel-ground, longitudinal [-].
        lateral_friction_scale: Anisotropic factor on the wheel's axle direction [-]; < 1 turns
            easier (chi -> 1), 1 = isotropic.
        cone_friction: Use Bullet's friction cone instead of the pyramid; off by default (with it
            on, turning becomes bistable for this robot).
    """

    wheel_friction: float = 0.6
    lateral_friction_scale: float = 1.0
    cone_friction: bool = False

    def __post_init__(self) -> None:
        _check(_finite(self.wheel_friction) and 0.0 < self.wheel_friction <= 3.0,
               f"wheel_friction must be in (0, 3], got {self.wheel_friction}")
        _check(_finite(self.lateral_friction_scale) and 0.0 < self.lateral_friction_scale <= 2.0,
               f"lateral_friction_scale must be in (0, 2], got {self.lateral_friction_scale}")


@dataclass(frozen=True)
class ObstacleConfig:
    """Geometry of the obstacle bodies (static boxes, mass 0).

    Attributes:
        base_gap_m: Free distance between the base's front-most point and the wall [m].
        base_wall_size_m: Wall (thickness along heading, width, height) [m].
        arm_gap_m: Free distance between the robot's nearest link (the end effector's collision
            surface) and the slab when it is placed [m].
        arm_slab_size_m: Slab (side, side, thickness along the motion direction) [m].
        arm_slab_friction: Friction coefficient of the slab's surface [-] (a rubber-padded
            fixture; high enough that the end effector cannot slide off it sideways).
        arm_min_speed_mps: Below this EE speed the slab goes in the default direction [m/s].
        arm_default_direction_in_base: Unit direction used when the EE is at rest, in base_link.
    """

    base_gap_m: float = 0.03
    base_wall_size_m: tuple[float, float, float] = (0.1, 1.4, 0.4)
    arm_gap_m: float = 0.01
    arm_slab_size_m: tuple[float, float, float] = (0.5, 0.5, 0.02)
    arm_slab_friction: float = 0.8
    arm_min_speed_mps: float = 0.01
    arm_default_direction_in_base: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        _check(_finite(self.base_gap_m) and 0.0 <= self.base_gap_m <= 2.0,
               f"base_gap_m must be in [0, 2] m, got {self.base_gap_m}")
        _check(_finite(self.arm_gap_m) and 0.0 <= self.arm_gap_m <= 1.0,
               f"arm_gap_m must be in [0, 1] m, got {self.arm_gap_m}")
        for name in ("base_wall_size_m", "arm_slab_size_m"):
            size = getattr(self, name)
            _check(len(size) == 3 and _finite(*size) and all(s > 0.0 for s in size),
                   f"{name} must be 3 positive lengths [m], got {size}")
        _check(_finite(self.arm_slab_friction) and 0.0 <= self.arm_slab_friction <= 3.0,
               f"arm_slab_friction must be in [0, 3], got {self.arm_slab_friction}")
        d = self.arm_default_direction_in_base
        _check(len(d) == 3 and _finite(*d) and math.hypot(*d) > 1e-6,
               f"arm_default_direction_in_base must be a non-zero 3-vector, got {d}")


@dataclass(frozen=True)
class OdometryConfig:
    """Wheel odometry as the robot's driver computes it.

    Attributes:
        slip_factor: chi the driver divides the yaw increment by [-]; ``None`` =
            ``robot_params().slip_factor`` (the model chi); 1.0 = geometric track.
    """

    slip_factor: float | None = None

    def __post_init__(self) -> None:
        if self.slip_factor is not None:
            _check(_finite(self.slip_factor) and self.slip_factor >= 1.0,
                   f"odometry slip_factor must be >= 1, got {self.slip_factor}")


@dataclass(frozen=True)
class SimConfig:
    """Everything the PyBullet backend needs besides the robot description.

    Attributes:
        physics_rate_hz: Physics step rate [Hz] (1 kHz by default).
        actuator_rate_hz: Rate of the actuator models, motor targets, events and odometry [Hz];
            must divide the physics rate. Bullet runs the physics steps in between itself, which
            keeps the Python cost per physics step low. ``step`` advances whole actuator periods.
        solver_iterations: Bullet constraint-solver iterations per step, at most [-].
        solver_residual_threshold: The solver stops iterating once the squared impulse change
            of an iteration falls below this [N^2 s^2]; Bullet's default 1e-7 nearly always runs
            all iterations, 1e-4 ends most steps of a robot at rest or cruising early (warm
            started) and costs ~15 % less physics time with the tested behaviour unchanged.
        gravity_mps2: Gravity magnitude, along -z [m/s^2].
        gui: Open the PyBullet GUI instead of DIRECT (headless).
        base: Wheel drive dynamics.
        arm: Arm joint loops.
        ground: Wheel-ground contact.
        obstacles: Obstacle geometry.
        odometry: Wheel odometry.
    """

    physics_rate_hz: float = 1000.0
    actuator_rate_hz: float = 200.0
    solver_iterations: int = 5
    solver_residual_threshold: float = 1e-4
    gravity_mps2: float = 9.81
    gui: bool = False
    base: BaseDynamicsConfig = field(default_factory=BaseDynamicsConfig)
    arm: ArmDynamicsConfig = field(default_factory=ArmDynamicsConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)

    def __post_init__(self) -> None:
        _check(_finite(self.physics_rate_hz) and 100.0 <= self.physics_rate_hz <= 10000.0,
               f"physics_rate_hz must be in [100, 10000] Hz, got {self.physics_rate_hz}")
        _check(_finite(self.actuator_rate_hz) and 0.0 < self.actuator_rate_hz <= self.physics_rate_hz,
               f"actuator_rate_hz must be in (0, physics_rate_hz], got {self.actuator_rate_hz}")
        ratio = self.physics_rate_hz / self.actuator_rate_hz
        _check(abs(ratio - round(ratio)) < 1e-9,
               f"actuator_rate_hz {self.actuator_rate_hz} must divide physics_rate_hz "
               f"{self.physics_rate_hz}")
        _check(1 <= int(self.solver_iterations) <= 500,
               f"solver_iterations must be in [1, 500], got {self.solver_iterations}")
        _check(_finite(self.solver_residual_threshold)
               and 0.0 <= self.solver_residual_threshold <= 1e-2,
               f"solver_residual_threshold must be in [0, 1e-2], got {self.solver_residual_threshold}")
        _check(_finite(self.gravity_mps2) and 0.0 <= self.gravity_mps2 <= 20.0,
               f"gravity_mps2 must be in [0, 20] m/s^2, got {self.gravity_mps2}")

    @property
    def physics_dt_s(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.physics_rate_hz

    @property
    def substeps(self) -> int:
        """Physics steps per actuator period [-]."""
        return int(round(self.physics_rate_hz / self.actuator_rate_hz))

    @property
    def actuator_dt_s(self) -> float:
        """Actuator period [s]."""
        return self.substeps * self.physics_dt_s
