"""ros2 launch mm_bringup graph.launch.py [config:=FILE]: the graph of a graph YAML, for a ROS install.

A thin wrapper: the YAML is read and translated by mm_bringup.graph_config (tested there), the same
code the project launcher (`scripts/mm graph`) uses, so both start the same nodes. Like
scripts/env.sh, it points FASTRTPS_DEFAULT_PROFILES_FILE at config/fastdds.xml (a 3 s participant
lease) unless that is set already.
"""

from __future__ import annotations

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable, Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

from mm_bringup.graph_config import launch_node_kwargs, load_graph_config, resolve_share_dir


def _nodes(context, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202 - launch's OpaqueFunction signature
    config = load_graph_config(LaunchConfiguration("config").perform(context))
    actions = []
    for spec in config.enabled_nodes:
        node_kwargs = launch_node_kwargs(spec)
        if node_kwargs.pop("required"):
            node_kwargs["on_exit"] = Shutdown(reason=f"required node {spec.name} exited")
        actions.append(Node(**node_kwargs))
    return actions


def generate_launch_description() -> LaunchDescription:
    """The launch description: one Node action per enabled node of the graph YAML."""
    share = resolve_share_dir("mm_bringup")
    default = str(share / "config" / "graph_sim.yaml")
    profile = "FASTRTPS_DEFAULT_PROFILES_FILE"
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value=default, description="graph YAML file"),
        SetEnvironmentVariable(profile, EnvironmentVariable(profile, default_value=str(share / "config" / "fastdds.xml"))),
        OpaqueFunction(function=_nodes),
    ])
