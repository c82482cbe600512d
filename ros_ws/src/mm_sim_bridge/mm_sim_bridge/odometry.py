"""Wheel odometry from encoder angles, computed as the robot's driver computes it (pure)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Odometry2D:
    """Planar odometry estimate.

    Attributes:
        x_m: Position x in odom [m].
        y_m: Position y in odom [m].
        yaw_rad: Heading in odom [rad], wrapped to (-pi, pi].
        v_mps: Forward speed in base_link [m/s].
        omega_radps: Yaw rate [rad/s].
    """

    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    omega_radps: float


class WheelOdometry:
    """Skid-steer dead reckoning: v = rho (u_l + u_r) / 2, w = rho (u_r - u_l) / (chi B).

    The encoders measure wheel rotation, not ground motion: under skid-steer slip (or wheels
    spinning against an obstacle) the estimate drifts from the ground truth, as on the real robot.
    """

    def __init__(self, wheel_radius_m: float, track_m: float, slip_factor: float) -> None:
        """Create the estimator.

        Args:
            wheel_radius_m: Wheel radius rho [m].
            track_m: Geometric track B [m].
            slip_factor: chi >= 1 the driver assumes (1 = geometric track) [-].
        """
        if not (wheel_radius_m > 0.0 and track_m > 0.0 and slip_factor >= 1.0):
            raise ValueError("odometry needs wheel_radius_m > 0, track_m > 0, slip_factor >= 1")
        self.wheel_radius_m = float(wheel_radius_m)
        self.track_m = float(track_m)
        self.slip_factor = float(slip_factor)
        self.reset(0.0, 0.0, 0.0, np.zeros(2))

    def reset(self, x_m: float, y_m: float, yaw_rad: float, side_angles_rad: np.ndarray) -> None:
        """Restart from a pose with the current encoder readings.

        Args:
            x_m: Start x in odom [m].
            y_m: Start y in odom [m].
            yaw_rad: Start heading [rad].
            side_angles_rad: Current (left, right) side encoder angles [rad].
        """
        self._x = float(x_m)
        self._y = float(y_m)
        self._yaw = float(yaw_rad)
        self._last = (float(side_angles_rad[0]), float(side_angles_rad[1]))
        self._v = 0.0
        self._omega = 0.0

    def update(self, side_angles_rad: np.ndarray, side_speeds_radps: np.ndarray, dt_s: float) -> None:
        """Integrate one encoder sample (midpoint heading, exact for constant increments' chord).

        Args:
            side_angles_rad: (left, right) encoder angles [rad], each the mean of its side.
            side_speeds_radps: (left, right) encoder speeds [rad/s].
            dt_s: Time since the previous sample [s] (unused for the pose, kept for rates).
        """
        # Scalar arithmetic (hot path: called every actuator period).
        left, right = float(side_angles_rad[0]), float(side_angles_rad[1])
        rho = self.wheel_radius_m
        d_left = (left - self._last[0]) * rho
        d_right = (right - self._last[1]) * rho
        self._last = (left, right)
        distance = 0.5 * (d_left + d_right)
        dyaw = (d_right - d_left) / (self.slip_factor * self.track_m)
        mid = self._yaw + 0.5 * dyaw
        self._x += distance * math.cos(mid)
        self._y += distance * math.sin(mid)
        yaw = self._yaw + dyaw
        self._yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        speed_left = float(side_speeds_radps[0]) * rho
        speed_right = float(side_speeds_radps[1]) * rho
        self._v = 0.5 * (speed_left + speed_right)
        self._omega = (speed_right - speed_left) / (self.slip_factor * self.track_m)

    @property
    def estimate(self) -> Odometry2D:
        """The current estimate."""
        return Odometry2D(self._x, self._y, self._yaw, self._v, self._omega)
