"""Robot description of the mm mobile manipulator: URDF, parameters and the lookup that finds them."""

from mm_description.resources import (
    RobotParams,
    JointLimits,
    ResourceNotFoundError,
    config_path,
    robot_params,
    share_dir,
    urdf_path,
    urdf_text,
)

__all__ = [
    "JointLimits",
    "ResourceNotFoundError",
    "RobotParams",
    "config_path",
    "robot_params",
    "share_dir",
    "urdf_path",
    "urdf_text",
]
