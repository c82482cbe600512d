"""Actuator dynamics of the stand-in, as pure discrete-time models (no simulator, no ROS).

The PyBullet wheel and arm motors are stiff velocity motors with finite torque; these models turn
the *commanded* velocities into the motors' *targets* the way the real drives respond: a heavy
base with a dead start, a transport delay and a slow first-order lag, and an arm with fast
first-order joint loops, velocity limits and position-limit guards.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mm_sim_bridge.config import ArmDynamicsConfig, BaseDynamicsConfig


def lag_coefficient(dt_s: float, time_constant_s: float) -> float:
    """Exact zero-order-hold coefficient of a first-order lag.

    Args:
        dt_s: Update period [s].
        time_constant_s: Lag time constant [s]; 0 means no lag.

    Returns:
        alpha in [0, 1] such that ``y += alpha * (u - y)`` per update.
    """
    if time_constant_s <= 0.0:
        return 1.0
    return 1.0 - math.exp(-dt_s / time_constant_s)


class BaseActuator:
    """Side-wheel speed targets of the skid-steer base: (u_left, u_right) in [rad/s].

    Pipeline per update: clip to the wheel speed limit, transport delay, dead start (a command
    leaving rest is held at zero for ``start_delay_s``; once it has waited that long, the drive is
    engaged and follows every command, however small, until command and output are both back at
    rest), first-order lag, optional rate limit.
    """

    def __init__(self, config: BaseDynamicsConfig, dt_s: float, wheel_max_radps: float) -> None:
        """Create the actuator at rest.

        Args:
            config: Drive dynamics.
            dt_s: Update period [s].
            wheel_max_radps: Wheel speed limit [rad/s].
        """
        self.config = config
        self.dt_s = float(dt_s)
        self.wheel_max_radps = float(wheel_max_radps)
        self._alpha = lag_coefficient(self.dt_s, config.lag_time_constant_s)
        self._delay_steps = int(round(config.dead_time_s / self.dt_s))
        self.reset()

    def reset(self) -> None:
        """Back to rest: zero output, empty delay line, no pending start."""
        self._output_sides: tuple[float, float] = (0.0, 0.0)
        self._delay: deque[tuple[float, float]] = deque([(0.0, 0.0)] * self._delay_steps)
        self._start_timer_s = 0.0
        self._engaged = False  # the dead start is over: the drive follows the command

    @property
    def output_radps(self) -> np.ndarray:
        """Current (u_left, u_right) motor targets [rad/s] (a copy)."""
        return np.array(self._output_sides)

    def update(self, command_radps: np.ndarray) -> np.ndarray:
        """Advance one period.

        Args:
            command_radps: Commanded (u_left, u_right) [rad/s].

        Returns:
            Motor targets (u_left, u_right) [rad/s] for this period.
        """
        # Scalar arithmetic: two sides do not pay for numpy's per-call overhead (hot path).
        limit = self.wheel_max_radps
        left, right = float(command_radps[0]), float(command_radps[1])
        if not (math.isfinite(left) and math.isfinite(right)):
            left = right = 0.0
        left = min(max(left, -limit), limit)
        right = min(max(right, -limit), limit)
        if self._delay_steps > 0:
            self._delay.append((left, right))
            left, right = self._delay.popleft()
        cfg = self.config
        rest = cfg.rest_threshold_radps
        out_left, out_right = self._output_sides
        at_rest = abs(out_left) < rest and abs(out_right) < rest
        wants_motion = abs(left) >= rest or abs(right) >= rest
        if cfg.start_delay_s > 0.0:
            # Engagement is a state, not a reading of the output: a small command's lagged output
            # stays below the rest threshold for a while after the dead start, and must not re-arm it.
            if self._engaged and at_rest and not wants_motion:
                self._engaged = False
            if not self._engaged:
                if wants_motion:
                    self._start_timer_s += self.dt_s
                    if self._start_timer_s < cfg.start_delay_s:
                        left = right = 0.0
                    else:
                        self._engaged = True
                else:
                    self._start_timer_s = 0.0
        if not at_rest or wants_motion:
            d_left = self._alpha * (left - out_left)
            d_right = self._alpha * (right - out_right)
            if cfg.max_wheel_accel_radps2 is not None:
                step = cfg.max_wheel_accel_radps2 * self.dt_s
                d_left = min(max(d_left, -step), step)
                d_right = min(max(d_right, -step), step)
            self._output_sides = (out_left + d_left, out_right + d_right)
        else:
            self._output_sides = (0.0, 0.0)
        return np.array(self._output_sides)


class ArmActuator:
    """Joint velocity targets of the arm [rad/s]: velocity limits, first-order loop, limit guard."""

    def __init__(
        self,
        config: ArmDynamicsConfig,
        dt_s: float,
        lower_rad: np.ndarray,
        upper_rad: np.ndarray,
        velocity_limit_radps: np.ndarray,
    ) -> None:
        """Create the actuator at rest.

        Args:
            config: Joint loop dynamics.
            dt_s: Update period [s].
            lower_rad: Joint position lower limits [rad], (n,).
            upper_rad: Joint position upper limits [rad], (n,).
            velocity_limit_radps: Joint speed limits [rad/s], (n,).
        """
        self.config = config
        self.dt_s = float(dt_s)
        self.lower_rad = np.asarray(lower_rad, dtype=float)
        self.upper_rad = np.asarray(upper_rad, dtype=float)
        self.velocity_limit_radps = np.asarray(velocity_limit_radps, dtype=float)
        self._alpha = lag_coefficient(self.dt_s, config.time_constant_s)
        # Hot path (twice per actuator period): the bounds are constant, computed once as the
        # guard computed them per call, so the results are the same to the bit.
        margin = config.position_margin_rad
        self._guard_upper_rad = self.upper_rad - margin
        self._guard_lower_rad = self.lower_rad + margin
        self._velocity_floor_radps = -self.velocity_limit_radps
        self.reset()

    def reset(self) -> None:
        """Back to rest."""
        self._output = np.zeros(self.lower_rad.shape[0])

    @property
    def output_radps(self) -> np.ndarray:
        """Current joint velocity targets [rad/s] (a copy)."""
        return self._output.copy()

    def guard(self, q_rad: np.ndarray, qd_radps: np.ndarray) -> np.ndarray:
        """Remove the motion that would cross a joint limit (minus the margin) within one period.

        Args:
            q_rad: Measured joint positions [rad].
            qd_radps: Joint velocities to check [rad/s].

        Returns:
            The velocities, each clipped so that q + qd * dt stays within the margin-shrunk limits
            (motion away from a limit is always allowed).
        """
        q = np.asarray(q_rad, dtype=float)
        room_up = np.maximum(self._guard_upper_rad - q, 0.0) / self.dt_s
        room_down = np.minimum(self._guard_lower_rad - q, 0.0) / self.dt_s
        return np.minimum(np.maximum(qd_radps, room_down), room_up)  # np.clip costs 5x more

    def update(self, command_radps: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
        """Advance one period.

        Args:
            command_radps: Commanded joint velocities [rad/s], (n,).
            q_rad: Measured joint positions [rad], (n,).

        Returns:
            Joint velocity targets [rad/s] for this period.
        """
        cmd = np.asarray(command_radps, dtype=float)
        if cmd.shape != self._output.shape or not np.isfinite(cmd).all():  # np.all() wraps, 2x slower
            cmd = np.zeros_like(self._output)
        cmd = np.minimum(np.maximum(cmd, self._velocity_floor_radps), self.velocity_limit_radps)
        self._output = self._output + self._alpha * (cmd - self._output)
        self._output = self.guard(q_rad, self._output)
        return self._output.copy()
