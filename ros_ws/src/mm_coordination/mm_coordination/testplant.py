"""In-process kinematic test plant and closed-loop runner: a test tool, not the hardware stand-in.

The plant has what makes coordination matter (docs/method.md, simplified to kinematics):
first-order velocity lags (heavy base ~0.6 s, light arm ~0.03 s), a base dead start, the base
acceleration limit, skid-steer slip (a true slip factor and yaw gain that differ from the
controller's model), and base / arm blocking (velocities forced to zero). The base pose is
integrated nonholonomically. Measurements are odometry-like: ``odometry="true"`` reports the true
base pose and velocity (gyro-aided odometry, which sees the turning error); ``"wheel"`` integrates
the wheel speeds with the controller's slip factor (the turning error stays invisible).

:func:`simulate` closes the loop in process through the nodes' own cycles: operator twists ->
:class:`~mm_coordination.planning.PlanningCycle` -> :class:`~mm_coordination.estimation.EstimationCycle`
-> :class:`~mm_coordination.cycle.ControlCycle` (law and guards) -> plant, at one fixed rate, and
returns a :class:`Trace`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from mm_coordination.control import Command, ControllerConfig, Measurement
from mm_coordination.cycle import ControlCycle, ControlCycleConfig
from mm_coordination.estimation import EstimationCycle
from mm_coordination.model import WholeBodyModel
from mm_coordination.path import distance_to_polyline
from mm_coordination.perceptive import EstimatorConfig
from mm_coordination.plan import SL_P_EE_W, Plan, PlanConfig, integrate_base_pose, plan_id
from mm_coordination.planning import PlanningConfig, PlanningCycle

__all__ = [
    "Event",
    "KinematicPlant",
    "PlantConfig",
    "Scenario",
    "Trace",
    "e1_twist",
    "e2_twist_stream",
    "simulate",
]


@dataclass(frozen=True)
class PlantConfig:
    """Truth of the test plant.

    Attributes:
        base_lag_s: First-order time constant of the base velocity loop [s] (0 = none).
        arm_lag_s: First-order time constant of the arm joint velocity loops [s] (0 = none).
        base_dead_time_s: After its first non-zero command the base does not move for this long [s].
        slip_factor: True chi (None = the description's).
        yaw_gain: True yaw rate / yaw rate implied by the wheels and the true chi (turning error).
        base_acceleration_limit: Apply the description's base acceleration limits.
        odometry: ``"true"`` (true pose and velocity) or ``"wheel"`` (wheels with the model's chi).
    """

    base_lag_s: float = 0.6
    arm_lag_s: float = 0.03
    base_dead_time_s: float = 0.0
    slip_factor: float | None = None
    yaw_gain: float = 1.0
    base_acceleration_limit: bool = True
    odometry: str = "true"

    def __post_init__(self) -> None:
        for name in ("base_lag_s", "arm_lag_s", "base_dead_time_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.slip_factor is not None and not self.slip_factor >= 1.0:
            raise ValueError(f"slip_factor must be >= 1, got {self.slip_factor}")
        if not (math.isfinite(self.yaw_gain) and self.yaw_gain > 0.0):
            raise ValueError(f"yaw_gain must be finite and > 0, got {self.yaw_gain}")
        if self.odometry not in ("true", "wheel"):
            raise ValueError(f"odometry must be 'true' or 'wheel', got {self.odometry!r}")


class KinematicPlant:
    """Kinematic mobile manipulator with lags, slip and blocking.

    Args:
        model: Model the controller uses (for the description's numbers and its slip factor).
        config: Truth of the plant.
        base_pose: Initial true base pose (x [m], y [m], theta [rad]).
        q_arm: Initial arm joints [rad] (the description's home when None).
    """

    def __init__(
        self,
        model: WholeBodyModel,
        config: PlantConfig | None = None,
        base_pose: np.ndarray | None = None,
        q_arm: np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.config = config if config is not None else PlantConfig()
        params = model.params
        self._rho = params.wheel_radius_m
        self._track = params.track_m
        self._chi_true = self.config.slip_factor if self.config.slip_factor is not None else params.slip_factor
        self._chi_model = model.slip_factor
        self.base_pose = np.zeros(3) if base_pose is None else np.asarray(base_pose, dtype=float).copy()
        self.odom_pose = self.base_pose.copy()
        self.q_arm = np.asarray(params.arm_home if q_arm is None else q_arm, dtype=float).copy()
        self.base_velocity = np.zeros(2)  # true (v, omega)
        self.odom_velocity = np.zeros(2)
        self.qdot_arm = np.zeros(7)
        self.d = 0.0
        self.t = 0.0
        self.base_blocked = False
        self.arm_blocked = False
        self._t_first_command: float | None = None
        self._arm_vmax = np.asarray(params.arm_limits.velocity, dtype=float)

    def measure(self) -> Measurement:
        """Odometry-like measurement at the current time."""
        return Measurement(self.t, self.odom_pose.copy(), self.odom_velocity.copy(), self.d, self.q_arm.copy())

    def step(self, u_wheels: np.ndarray, qdot_arm: np.ndarray, dt: float) -> None:
        """Advance by dt [s] under wheel-side speeds [rad/s] and arm joint rates [rad/s]."""
        cfg = self.config
        params = self.model.params
        u_l, u_r = float(u_wheels[0]), float(u_wheels[1])
        v_cmd = self._rho * (u_l + u_r) / 2.0
        w_cmd = cfg.yaw_gain * self._rho * (u_r - u_l) / (self._chi_true * self._track)
        if self._t_first_command is None and (abs(u_l) + abs(u_r)) > 1e-9:
            self._t_first_command = self.t
        if self._t_first_command is None or self.t - self._t_first_command < cfg.base_dead_time_s:
            v_cmd = w_cmd = 0.0
        gain = 1.0 - math.exp(-dt / cfg.base_lag_s) if cfg.base_lag_s > 0.0 else 1.0
        dv = gain * (v_cmd - self.base_velocity[0])
        dw = gain * (w_cmd - self.base_velocity[1])
        if cfg.base_acceleration_limit:
            dv = max(-params.base_max_linear_accel_mps2 * dt, min(params.base_max_linear_accel_mps2 * dt, dv))
            dw = max(-params.base_max_angular_accel_radps2 * dt, min(params.base_max_angular_accel_radps2 * dt, dw))
        self.base_velocity = self.base_velocity + np.array([dv, dw])
        if self.base_blocked:
            self.base_velocity = np.zeros(2)
        v, w = float(self.base_velocity[0]), float(self.base_velocity[1])
        self.base_pose = integrate_base_pose(self.base_pose, v, w, dt)
        if cfg.odometry == "true":
            self.odom_velocity = self.base_velocity.copy()
        else:  # wheels seen through the model's chi: the yaw gain and slip error are invisible
            w_wheels = w / cfg.yaw_gain * self._chi_true / self._chi_model
            self.odom_velocity = np.array([v, w_wheels])
        self.odom_pose = integrate_base_pose(self.odom_pose, float(self.odom_velocity[0]), float(self.odom_velocity[1]), dt)
        self.d += float(self.odom_velocity[0]) * dt
        # arm
        cmd = np.clip(np.asarray(qdot_arm, dtype=float), -self._arm_vmax, self._arm_vmax)
        gain_a = 1.0 - math.exp(-dt / cfg.arm_lag_s) if cfg.arm_lag_s > 0.0 else 1.0
        self.qdot_arm = self.qdot_arm + gain_a * (cmd - self.qdot_arm)
        if self.arm_blocked:
            self.qdot_arm = np.zeros(7)
        q_new = np.clip(self.q_arm + self.qdot_arm * dt, self.model.arm_lower, self.model.arm_upper)
        self.qdot_arm = (q_new - self.q_arm) / dt
        self.q_arm = q_new
        self.t += dt


class Event(NamedTuple):
    """Something that happens to the plant over ``[t_start, t_end)`` [s]: ``kind`` is
    ``"block_base"`` or ``"block_arm"``."""

    kind: str
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Scenario:
    """One closed-loop case.

    Attributes:
        name: Label.
        twist: Operator EE twist (6,) world-aligned [m/s, rad/s] as a function of time [s].
        duration_s: Simulated time [s].
        dt_s: Loop period of teleop, plan, estimate, control and plant [s].
        release_s: From this time the operator sends zero twists (spaceball released) [s].
        plant: Truth of the plant.
        events: Blocking events.
    """

    name: str
    twist: Callable[[float], np.ndarray]
    duration_s: float
    dt_s: float = 0.01
    release_s: float = math.inf
    plant: PlantConfig = field(default_factory=PlantConfig)
    events: tuple[Event, ...] = ()


@dataclass
class Trace:
    """What :func:`simulate` recorded, one row per control step (times are after the step)."""

    method: str
    t: np.ndarray
    p_ee_true: np.ndarray  # (N, 3) true EE position in the world [m]
    yaw_ee_true: np.ndarray  # (N,) [rad]
    p_ee_desired: np.ndarray  # (N, 3) desired EE position the controller used [m]
    p_ee_time_ref: np.ndarray  # (N, 3) EE reference at the current time (plan at_time) [m]
    s_star: np.ndarray
    s_b: np.ndarray
    s_a: np.ndarray
    s_ref: np.ndarray
    v_true: np.ndarray  # (N, 2) true base (v, omega)
    qdot_true: np.ndarray  # (N, 7) true arm joint rates
    commands: list[Command]
    reasons: list[str]
    backlog_s: np.ndarray
    refused: np.ndarray  # (N,) bool, the push of this step was refused for backlog
    plan: Plan

    def contour_error(self) -> np.ndarray:
        """(N,) distance of the true EE position to the EE reference path [m]."""
        return distance_to_polyline(self.p_ee_true, self.plan.rows[:, SL_P_EE_W])

    def time_error(self) -> np.ndarray:
        """(N,) distance of the true EE position to the time-indexed reference [m]."""
        return np.linalg.norm(self.p_ee_true - self.p_ee_time_ref, axis=1)

    def speed_ee(self) -> np.ndarray:
        """(N,) true EE speed by finite differences [m/s]."""
        dp = np.diff(self.p_ee_true, axis=0, prepend=self.p_ee_true[:1])
        return np.linalg.norm(dp, axis=1) / np.diff(self.t, prepend=self.t[0] - (self.t[1] - self.t[0]))


def simulate(
    scenario: Scenario,
    method: str,
    model: WholeBodyModel | None = None,
    controller_config: ControllerConfig | None = None,
    plan_config: PlanConfig | None = None,
    estimator_config: EstimatorConfig | None = None,
) -> Trace:
    """Run one scenario in process with one control method.

    The traditional controller has no progress feedback, so its plan is never held (B7 applies to
    the perceptive methods); the perceptive ones report s* to the generator each step.

    Args:
        scenario: The case.
        method: ``"traditional"``, ``"perceptive"`` or ``"perceptive_paper"``.
        model: Controller model (built from the description when None).
        controller_config: Controller gains and limits.
        plan_config: Generator configuration.
        estimator_config: Estimator configuration (its method follows ``method`` when None).
    """
    model = model if model is not None else WholeBodyModel()
    dt = scenario.dt_s
    plant = KinematicPlant(model, scenario.plant)
    planning = PlanningCycle(model, PlanningConfig(plan=plan_config or PlanConfig(), twist_timeout_s=10.0 * dt,
                                                   limit_backlog=method != "traditional"))
    planning.tick(0.0, plant.base_pose, plant.q_arm)  # the plan begins at the robot
    assert planning.plan is not None
    plan = planning.plan
    if estimator_config is None:
        estimator_config = EstimatorConfig(method="paper" if method == "perceptive_paper" else "compensated")
    estimation = EstimationCycle(model, estimator_config)
    control = ControlCycle(model, ControlCycleConfig(method=method, controller=controller_config or ControllerConfig(),
                                                     period_s=dt))
    steps = int(round(scenario.duration_s / dt))
    rec: dict[str, list] = {k: [] for k in ("t", "p", "yaw", "pd", "pt", "ss", "sb", "sa", "sr", "v", "qd", "bl", "rf")}
    commands: list[Command] = []
    reasons: list[str] = []
    zero = np.zeros(6)
    for k in range(steps):
        t = k * dt
        t_now = t + dt
        twist = scenario.twist(t) if t < scenario.release_s else zero
        planning.on_twist(twist, "odom", t_now)
        result = planning.tick(t_now, plant.base_pose, plant.q_arm).result
        assert result is not None
        plant.base_blocked = any(e.kind == "block_base" and e.t_start <= t < e.t_end for e in scenario.events)
        plant.arm_blocked = any(e.kind == "block_arm" and e.t_start <= t < e.t_end for e in scenario.events)
        meas = plant.measure()
        meas = meas._replace(t=t_now)
        est = estimation.step(plan, meas, t_now)
        planning.set_progress(est.s_star, plan_id(plan))
        out = control.step(plan, est, plan_id(plan), meas, t_now)
        assert out is not None
        cmd = out.command
        plant.step(cmd.u_wheels, cmd.qdot_arm, dt)
        true_pose = model.ee_pose_in_world(plant.base_pose, plant.q_arm)
        rec["t"].append(plant.t)
        rec["p"].append(true_pose.translation.copy())
        rec["yaw"].append(math.atan2(true_pose.rotation[1, 0], true_pose.rotation[0, 0]))
        rec["pd"].append(cmd.p_ee_desired_in_world)
        rec["pt"].append(plan.at_time(plant.t).p_ee_in_world.copy())
        rec["ss"].append(est.s_star)
        rec["sb"].append(est.s_b)
        rec["sa"].append(est.s_a)
        rec["sr"].append(cmd.s_ref)
        rec["v"].append(plant.base_velocity.copy())
        rec["qd"].append(plant.qdot_arm.copy())
        rec["bl"].append(result.backlog_s)
        rec["rf"].append(result.reason == "backlog")
        commands.append(cmd)
        reasons.append(est.reason)
    arr = {k: np.array(v) for k, v in rec.items()}
    return Trace(
        method=method,
        t=arr["t"],
        p_ee_true=arr["p"],
        yaw_ee_true=arr["yaw"],
        p_ee_desired=arr["pd"],
        p_ee_time_ref=arr["pt"],
        s_star=arr["ss"],
        s_b=arr["sb"],
        s_a=arr["sa"],
        s_ref=arr["sr"],
        v_true=arr["v"],
        qdot_true=arr["qd"],
        commands=commands,
        reasons=reasons,
        backlog_s=arr["bl"],
        refused=arr["rf"],
        plan=plan,
    )


def e1_twist(speed_mps: float = 0.1, ramp_s: float = 1.0) -> Callable[[float], np.ndarray]:
    """E1-like operator input: a straight EE line along world +y (lateral to the base heading).

    Args:
        speed_mps: Cruise speed [m/s].
        ramp_s: Smooth (cosine) ramp-up time [s].
    """

    def twist(t: float) -> np.ndarray:
        ramp = 0.5 - 0.5 * math.cos(math.pi * min(t / ramp_s, 1.0)) if ramp_s > 0.0 else 1.0
        return np.array([0.0, speed_mps * ramp, 0.0, 0.0, 0.0, 0.0])

    return twist


def e2_twist_stream(
    seed: int,
    duration_s: float,
    dt_s: float = 0.01,
    linear_mps: float = 0.08,
    angular_radps: float = 0.15,
    bandwidth_hz: float = 0.3,
) -> Callable[[float], np.ndarray]:
    """E2-like operator input: a seeded, smooth, human-like random spaceball stream.

    Low-pass filtered (second order) white noise per axis, scaled to the given peak speeds and faded
    in over the first second.

    Args:
        seed: Random seed.
        duration_s: Length of the stream [s] (zeros after).
        dt_s: Sample period [s].
        linear_mps: Typical peak linear speed [m/s].
        angular_radps: Typical peak angular speed [rad/s].
        bandwidth_hz: Filter cut-off [Hz].
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / dt_s)) + 1
    noise = rng.standard_normal((n, 6))
    a = math.exp(-2.0 * math.pi * bandwidth_hz * dt_s)
    out = np.zeros((n, 6))
    y1 = np.zeros(6)
    y2 = np.zeros(6)
    for k in range(n):
        y1 = a * y1 + (1.0 - a) * noise[k]
        y2 = a * y2 + (1.0 - a) * y1
        out[k] = y2
    out /= np.maximum(np.max(np.abs(out), axis=0), 1e-12)
    out[:, :3] *= linear_mps
    out[:, 3:] *= angular_radps
    fade = np.clip(np.arange(n) * dt_s / 1.0, 0.0, 1.0)
    out *= fade[:, None]

    def twist(t: float) -> np.ndarray:
        k = int(t / dt_s + 1e-9)
        return out[k].copy() if 0 <= k < n else np.zeros(6)

    return twist
