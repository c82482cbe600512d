"""Publish the robot description with robot_state_publisher on a full ROS 2 Jazzy install.

launch and robot_state_publisher are not on PyPI: this file is only used with ``ros2 launch``.
"""

from launch import LaunchDescription
from launch_ros.actions import Node

from mm_description import urdf_text


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            Node(
                package="robot_state_publisher",
                executable="robot_state_publisher",
                parameters=[{"robot_description": urdf_text(), "use_sim_time": True}],
            )
        ]
    )
