"""The hardware stand-in's backend interface, its state record, and a kinematic mock.

A backend is the robot as the rest of the software sees it: commands in (base twist or wheel
sides, arm joint velocities), state out (encoders, odometry, ground truth). The ROS node and the
experiment runner drive any backend the same way::

    backend.reset(pose_base_in_world=(0.0, 0.0, 0.0), q_arm=params.arm_home)
    while running:                       # e.g. 100 Hz control, 1 kHz physics
        state = backend.state()
        backend.set_base_velocity(v, omega)
        backend.set_arm_velocities(qd)
        backend.step(0.01)
    backend.close()
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from mm_description import RobotParams, robot_params
from mm_sim_bridge.base_dynamics import ArmActuator, BaseActuator
from mm_sim_bridge.config import SimConfig
from mm_sim_bridge.odometry import Odometry2D, WheelOdometry


class SimBackendError(RuntimeError):
    """The simulation failed (physics error, lost connection, bad command shape)."""


@dataclass(frozen=True)
class SimState:
    """One snapshot of the stand-in. Wheel arrays follow ``robot_params().wheel_joints`` (left
    side then right side), arm arrays ``robot_params().arm_joints``.

    Attributes:
        time_s: Simulation time [s].
        position_base_in_world: base_link origin in the world frame [m], (3,).
        orientation_base_in_world: base_link orientation, quaternion (x, y, z, w).
        yaw_base_in_world: base_link heading [rad].
        linear_velocity_base_in_base: base_link origin velocity in base_link [m/s], (3,).
        angular_velocity_base_in_base: base_link angular velocity in base_link [rad/s], (3,).
        wheel_positions_rad: Wheel encoder angles [rad], (4,).
        wheel_velocities_radps: Wheel speeds [rad/s], (4,).
        q_arm_rad: Arm joint positions [rad], (7,).
        qd_arm_radps: Arm joint velocities [rad/s], (7,).
        odometry: Wheel odometry (drifts under slip).
        base_blocked: A base obstacle is present.
        arm_blocked: An arm obstacle is present.
    """

    time_s: float
    position_base_in_world: np.ndarray
    orientation_base_in_world: np.ndarray
    yaw_base_in_world: float
    linear_velocity_base_in_base: np.ndarray
    angular_velocity_base_in_base: np.ndarray
    wheel_positions_rad: np.ndarray
    wheel_velocities_radps: np.ndarray
    q_arm_rad: np.ndarray
    qd_arm_radps: np.ndarray
    odometry: Odometry2D
    base_blocked: bool
    arm_blocked: bool

    @property
    def pose_base_in_world(self) -> tuple[float, float, float]:
        """(x [m], y [m], yaw [rad]) of base_link in the world."""
        p = self.position_base_in_world
        return float(p[0]), float(p[1]), self.yaw_base_in_world


def wheel_sides_from_twist(
    v_mps: float, omega_radps: float, params: RobotParams, slip_factor: float
) -> np.ndarray:
    """J_u^-1: (v, w) -> (u_left, u_right) wheel speeds [rad/s].

    Args:
        v_mps: Forward speed [m/s].
        omega_radps: Yaw rate [rad/s].
        params: Robot geometry.
        slip_factor: chi >= 1 the driver assumes [-].
    """
    half = 0.5 * omega_radps * slip_factor * params.track_m
    rho = params.wheel_radius_m
    return np.array([(v_mps - half) / rho, (v_mps + half) / rho])


def quaternion_from_yaw(yaw_rad: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation about z."""
    return np.array([0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad)])


class Backend(abc.ABC):
    """Abstract stand-in backend: reset / step / close, commands in, state out.

    Commands are held until replaced (zero-order hold); watchdogs belong to the caller (the node).
    """

    def __init__(self, config: SimConfig | None = None, params: RobotParams | None = None) -> None:
        self.config = config if config is not None else SimConfig()
        self.params = params if params is not None else robot_params()
        chi = self.config.base.command_slip_factor
        self.command_slip_factor = float(chi if chi is not None else self.params.slip_factor)
        self._cmd_sides = np.zeros(2)
        self._cmd_arm = np.zeros(len(self.params.arm_joints))

    @abc.abstractmethod
    def reset(
        self,
        pose_base_in_world: Sequence[float] = (0.0, 0.0, 0.0),
        q_arm: Sequence[float] | None = None,
    ) -> SimState:
        """Put the robot at rest at a pose; odometry restarts there.

        Args:
            pose_base_in_world: (x [m], y [m], yaw [rad]) of base_link.
            q_arm: Arm joint positions [rad], (7,); ``None`` = ``robot_params().arm_home``.

        Returns:
            The state after the reset.
        """

    @abc.abstractmethod
    def step(self, duration_s: float | None = None, n_steps: int | None = None) -> None:
        """Advance the simulation, holding the current commands.

        Args:
            duration_s: Time to simulate [s], rounded to whole actuator periods
                (``config.actuator_dt_s``, 5 ms by default).
            n_steps: Number of actuator periods instead (give one of the two; neither = 1).
        """

    @abc.abstractmethod
    def state(self) -> SimState:
        """The current state."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the simulator; the backend is unusable afterwards."""

    @property
    @abc.abstractmethod
    def time_s(self) -> float:
        """Simulation time [s]."""

    def set_base_velocity(self, v_mps: float, omega_radps: float) -> None:
        """Command the base as the driver does: (v, w) -> wheel sides through J_u^-1.

        Args:
            v_mps: Forward speed [m/s].
            omega_radps: Yaw rate [rad/s]. Non-finite inputs command zero.
        """
        if not (math.isfinite(v_mps) and math.isfinite(omega_radps)):
            v_mps, omega_radps = 0.0, 0.0
        self._cmd_sides = wheel_sides_from_twist(
            v_mps, omega_radps, self.params, self.command_slip_factor
        )

    def set_wheel_sides(self, u_left_radps: float, u_right_radps: float) -> None:
        """Command the two wheel sides directly [rad/s]; non-finite inputs command zero."""
        cmd = np.array([u_left_radps, u_right_radps], dtype=float)
        self._cmd_sides = cmd if np.all(np.isfinite(cmd)) else np.zeros(2)

    def set_arm_velocities(self, qd_radps: Sequence[float]) -> None:
        """Command the arm joint velocities [rad/s], (7,) in arm joint order.

        Raises:
            SimBackendError: wrong length. Non-finite values command zero.
        """
        qd = np.asarray(qd_radps, dtype=float).reshape(-1)
        if qd.shape != self._cmd_arm.shape:
            raise SimBackendError(f"arm command needs {self._cmd_arm.size} values, got {qd.size}")
        self._cmd_arm = qd if np.all(np.isfinite(qd)) else np.zeros_like(qd)

    def stop(self) -> None:
        """Zero all commands (the drives still decelerate with their own dynamics)."""
        self._cmd_sides = np.zeros(2)
        self._cmd_arm = np.zeros_like(self._cmd_arm)

    @property
    def commanded_wheel_sides_radps(self) -> np.ndarray:
        """The held (u_left, u_right) command [rad/s]."""
        return self._cmd_sides.copy()

    @property
    def commanded_arm_velocities_radps(self) -> np.ndarray:
        """The held arm command [rad/s]."""
        return self._cmd_arm.copy()

    # Obstacles: backends without physics only flag them.
    def block_base(self, blocked: bool = True) -> None:
        """Place (True) or remove (False) an obstacle in front of the base."""
        raise NotImplementedError

    def block_arm(self, blocked: bool = True) -> None:
        """Place (True) or remove (False) an obstacle in the arm's way."""
        raise NotImplementedError

    def _n_steps(self, duration_s: float | None, n_steps: int | None) -> int:
        if duration_s is not None and n_steps is not None:
            raise ValueError("give duration_s or n_steps, not both")
        if n_steps is not None:
            if n_steps < 0:
                raise ValueError(f"n_steps must be >= 0, got {n_steps}")
            return int(n_steps)
        if duration_s is not None:
            if not (math.isfinite(duration_s) and duration_s >= 0.0):
                raise ValueError(f"duration_s must be finite and >= 0, got {duration_s}")
            return int(round(duration_s / self.config.actuator_dt_s))
        return 1


class MockBackend(Backend):
    """Kinematic stand-in without physics: the same actuator models, ideal ground with a true
    slip factor, obstacles as flags that zero the blocked subsystem's motion. Fast and exact, for
    unit tests of the callers.
    """

    def __init__(
        self,
        config: SimConfig | None = None,
        params: RobotParams | None = None,
        true_slip_factor: float | None = None,
    ) -> None:
        """Create the mock.

        Args:
            config: Simulator parameters (actuators, odometry).
            params: Robot parameters.
            true_slip_factor: chi of the simulated ground [-]; ``None`` = the model's.
        """
        super().__init__(config, params)
        p = self.params
        self.true_slip_factor = float(true_slip_factor or p.slip_factor)
        dt = self.config.actuator_dt_s
        self._base_act = BaseActuator(self.config.base, dt, p.wheel_max_radps)
        lim = p.arm_limits
        self._arm_act = ArmActuator(self.config.arm, dt, np.array(lim.lower), np.array(lim.upper),
                                    np.array(lim.velocity))
        chi_odom = self.config.odometry.slip_factor
        self._odom = WheelOdometry(p.wheel_radius_m, p.track_m,
                                   chi_odom if chi_odom is not None else p.slip_factor)
        self._closed = False
        self.base_blocked = False
        self.arm_blocked = False
        self.reset()

    def reset(self, pose_base_in_world: Sequence[float] = (0.0, 0.0, 0.0),
              q_arm: Sequence[float] | None = None) -> SimState:
        self._t = 0.0
        self._pose = np.array(pose_base_in_world, dtype=float)
        self._q = np.array(q_arm if q_arm is not None else self.params.arm_home, dtype=float)
        self._qd = np.zeros(7)
        self._wheel_q = np.zeros(4)
        self._wheel_qd = np.zeros(4)
        self._v = 0.0
        self._omega = 0.0
        self._base_act.reset()
        self._arm_act.reset()
        self.stop()
        self._odom.reset(*self._pose, np.zeros(2))
        return self.state()

    @property
    def time_s(self) -> float:
        return self._t

    def step(self, duration_s: float | None = None, n_steps: int | None = None) -> None:
        if self._closed:
            raise SimBackendError("backend is closed")
        dt = self.config.actuator_dt_s
        rho, track = self.params.wheel_radius_m, self.params.track_m
        for _ in range(self._n_steps(duration_s, n_steps)):
            sides = self._base_act.update(self._cmd_sides)
            qd = self._arm_act.update(self._cmd_arm, self._q)
            if self.base_blocked and rho * (sides[0] + sides[1]) > 0.0:
                self._v, self._omega = 0.0, 0.0  # wheels spin against the wall
            else:
                self._v = 0.5 * rho * (sides[0] + sides[1])
                self._omega = rho * (sides[1] - sides[0]) / (self.true_slip_factor * track)
            if self.arm_blocked:
                qd = np.zeros_like(qd)
            mid = self._pose[2] + 0.5 * self._omega * dt
            self._pose += dt * np.array([self._v * math.cos(mid), self._v * math.sin(mid),
                                         self._omega])
            self._q += qd * dt
            self._qd = qd
            self._wheel_qd = np.repeat(sides, 2)
            self._wheel_q += self._wheel_qd * dt
            self._t += dt
            self._odom.update(self._side_angles(), sides, dt)

    def _side_angles(self) -> np.ndarray:
        return np.array([self._wheel_q[:2].mean(), self._wheel_q[2:].mean()])

    def state(self) -> SimState:
        return SimState(
            time_s=self._t,
            position_base_in_world=np.array([self._pose[0], self._pose[1], 0.0]),
            orientation_base_in_world=quaternion_from_yaw(self._pose[2]),
            yaw_base_in_world=math.atan2(math.sin(self._pose[2]), math.cos(self._pose[2])),
            linear_velocity_base_in_base=np.array([self._v, 0.0, 0.0]),
            angular_velocity_base_in_base=np.array([0.0, 0.0, self._omega]),
            wheel_positions_rad=self._wheel_q.copy(),
            wheel_velocities_radps=self._wheel_qd.copy(),
            q_arm_rad=self._q.copy(),
            qd_arm_radps=self._qd.copy(),
            odometry=self._odom.estimate,
            base_blocked=self.base_blocked,
            arm_blocked=self.arm_blocked,
        )

    def block_base(self, blocked: bool = True) -> None:
        self.base_blocked = bool(blocked)

    def block_arm(self, blocked: bool = True) -> None:
        self.arm_blocked = bool(blocked)

    def close(self) -> None:
        self._closed = True
