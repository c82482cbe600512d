"""mm_sim_bridge: the PyBullet hardware stand-in of the mm mobile manipulator.

The simulation core (backends, actuator models, odometry, events) has no ROS dependency; the
``pybullet_sim`` node (:mod:`mm_sim_bridge.node`) is a thin rclpy adapter around it.
"""

from mm_sim_bridge.backend import Backend, MockBackend, SimBackendError, SimState, wheel_sides_from_twist
from mm_sim_bridge.base_dynamics import ArmActuator, BaseActuator, lag_coefficient
from mm_sim_bridge.config import (
    ArmDynamicsConfig,
    BaseDynamicsConfig,
    GroundConfig,
    ObstacleConfig,
    OdometryConfig,
    SimConfig,
    SimConfigError,
)
from mm_sim_bridge.events import Event, EventSchedule, EventScheduleError
from mm_sim_bridge.odometry import Odometry2D, WheelOdometry

__all__ = [
    "ArmActuator",
    "ArmDynamicsConfig",
    "Backend",
    "BaseActuator",
    "BaseDynamicsConfig",
    "Event",
    "EventSchedule",
    "EventScheduleError",
    "GroundConfig",
    "MockBackend",
    "ObstacleConfig",
    "Odometry2D",
    "OdometryConfig",
    "PyBulletBackend",
    "SimBackendError",
    "SimConfig",
    "SimConfigError",
    "SimState",
    "WheelOdometry",
    "lag_coefficient",
    "wheel_sides_from_twist",
]


def __getattr__(name: str):  # PyBulletBackend imported lazily: the mock needs no pybullet
    if name == "PyBulletBackend":
        from mm_sim_bridge.pybullet_backend import PyBulletBackend

        return PyBulletBackend
    raise AttributeError(name)
