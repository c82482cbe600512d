"""Graph YAML validation, its translation to command lines and launch actions, the launch file."""

from __future__ import annotations

import py_compile
import sys
import types
from pathlib import Path

import pytest
import yaml

from mm_bringup.graph_config import (
    GraphConfigError,
    inline_params_yaml,
    launch_node_kwargs,
    load_graph_config,
    node_command,
    resolve_share_dir,
)

SHARE = resolve_share_dir("mm_bringup")
NODE = {"name": "talker", "package": "mm_bringup", "executable": "joy_player", "module": "mm_bringup.joy_player"}


def _write(tmp_path: Path, graph: dict, name: str = "graph.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"graph": graph}))
    return path


def test_shipped_configs_load() -> None:
    sim = load_graph_config(SHARE / "config" / "graph_sim.yaml")
    assert [n.name for n in sim.nodes] == ["pybullet_sim", "spaceball_teleop", "motion_plan",
                                           "perceptive_reference", "coordination_controller", "robot_view",
                                           "joy_player"]
    assert all(n.use_sim_time for n in sim.nodes)
    assert sim.node("coordination_controller").module == "mm_coordination.nodes.coordination_controller"
    real = load_graph_config(SHARE / "config" / "graph_real.yaml")
    names = {n.name for n in real.nodes}
    assert "pybullet_sim" not in names and "joy_player" not in names
    assert not any(n.use_sim_time for n in real.nodes)
    remaps = dict(real.node("coordination_controller").remappings)
    assert set(remaps) == {"cmd_vel", "odom", "arm/joint_velocity_command"}  # relative: namespaces work
    assert dict(real.node("coordination_controller").parameters)["base_command"] == "twist"
    ros2_control = load_graph_config(SHARE / "config" / "graph_real_ros2_control.yaml")
    controller = dict(ros2_control.node("coordination_controller").parameters)
    assert (controller["base_command"], controller["arm_command"]) == ("twist_stamped", "float64_array")
    assert dict(ros2_control.node("coordination_controller").remappings)["cmd_vel"] == "diff_drive_controller/cmd_vel"
    for config in (sim, real, ros2_control):  # every remapping relative, so --namespace moves it
        assert not any(a.startswith("/") or b.startswith("/") for n in config.nodes for a, b in n.remappings)


def test_namespace_and_joy_options() -> None:
    from mm_bringup.launcher import apply_options

    sim = load_graph_config(SHARE / "config" / "graph_sim.yaml")
    moved = apply_options(sim, "/robot1/", "none")
    assert {n.namespace for n in moved.nodes} == {"/robot1"}
    assert "joy_player" not in {n.name for n in moved.enabled_nodes}
    ros = node_command(moved.node("coordination_controller"))
    assert "__ns:=/robot1" in ros and "/clock:=/robot1/clock" in ros  # its stand-in's clock
    assert inline_params_yaml(moved.node("coordination_controller")).startswith("/robot1/coordination_controller:")
    assert launch_node_kwargs(moved.node("motion_plan"))["namespace"] == "/robot1"
    assert apply_options(sim, None, "player") == sim
    with pytest.raises(GraphConfigError, match="not an absolute ROS namespace"):
        apply_options(sim, "robot1", "player")


def test_translation_to_command_line(tmp_path: Path) -> None:
    params_file = tmp_path / "extra.yaml"
    params_file.write_text("/talker:\n  ros__parameters:\n    rate_hz: 20.0\n")
    path = _write(tmp_path, {"use_sim_time": True, "nodes": [dict(
        NODE, parameters={"profile": "hold_still", "rate_hz": 25, "limits": {"v": 0.5}, "names": ["a", "b"]},
        params_files=[str(params_file)], remappings={"/spacenav/joy": "/joy2"}, arguments=["--flag"],
        env={"FOO": "1"})]})
    node = load_graph_config(path).nodes[0]
    command = node_command(node, python="/py")
    assert command[:4] == ["/py", "-m", "mm_bringup.joy_player", "--flag"]
    ros = command[command.index("--ros-args"):]
    pairs = list(zip(ros[1::2], ros[2::2]))
    assert ("-r", "__node:=talker") in pairs
    assert ("-p", "use_sim_time:=true") in pairs
    assert ("--params-file", str(params_file)) in pairs
    assert ("-p", 'profile:="hold_still"') in pairs
    assert ("-p", "rate_hz:=25") in pairs
    assert ("-p", "limits.v:=0.5") in pairs
    assert ("-p", 'names:=["a", "b"]') in pairs
    assert ("-r", "/spacenav/joy:=/joy2") in pairs
    assert node.env == (("FOO", "1"),)
    params = yaml.safe_load(inline_params_yaml(node))
    assert params == {"/talker": {"ros__parameters": {"profile": "hold_still", "rate_hz": 25,
                                                      "limits": {"v": 0.5}, "names": ["a", "b"]}}}
    with_file = node_command(node, python="/py", inline_params_file=tmp_path / "inline.yaml")
    assert "-p" not in with_file[with_file.index(str(tmp_path / "inline.yaml")):]


def test_relative_params_files_resolve_in_the_package_share(tmp_path: Path) -> None:
    path = _write(tmp_path, {"nodes": [dict(NODE, params_files=["config/graph_sim.yaml"])]})
    assert load_graph_config(path).nodes[0].params_files == (SHARE / "config" / "graph_sim.yaml",)


@pytest.mark.parametrize(("graph", "match"), [
    ({}, r"graph.nodes must be a non-empty list"),
    ({"nodes": [dict(NODE, colour="red")]}, r"graph.nodes\[0\] \(talker\): unknown key\(s\) \['colour'\]"),
    ({"nodes": [{"name": "x", "package": "mm_bringup"}]}, r"graph.nodes\[0\] \(x\): key 'module' is required"),
    ({"nodes": [NODE, NODE]}, r"duplicate node names \['talker'\]"),
    ({"nodes": [dict(NODE, name="bad-name")]}, r"not a valid ROS node name"),
    ({"nodes": [dict(NODE, params_files=["config/nope.yaml"])]}, r"params_files: .*nope.yaml does not exist"),
    ({"nodes": [dict(NODE, parameters={"use_sim_time": True})]}, r"set use_sim_time with the 'use_sim_time' key"),
    ({"nodes": [dict(NODE, parameters={"x": [1, "a"]})]}, r"parameter x: list must hold one type"),
    ({"nodes": [dict(NODE, required=True, respawn=True)]}, r"required and respawn exclude each other"),
    ({"nodes": [dict(NODE, required="yes")]}, r"'required' must be true or false"),
    ({"nodes": [dict(NODE, remappings={"/a": "not a topic"})]}, r"remapping '/a'"),
    ({"ready_timeout": -1, "nodes": [NODE]}, r"graph.ready_timeout: -1.0 must be > 0 s"),
    ({"nodes": [NODE], "extra": 1}, r"graph: unknown key\(s\) \['extra'\]"),
])
def test_invalid_configs_name_file_and_key(tmp_path: Path, graph: dict, match: str) -> None:
    path = _write(tmp_path, graph, "broken.yaml")
    with pytest.raises(GraphConfigError, match=r"broken.yaml: .*" + match):
        load_graph_config(path)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(GraphConfigError, match="missing.yaml: no such graph configuration"):
        load_graph_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("graph: [unclosed\n")
    with pytest.raises(GraphConfigError, match="bad.yaml: invalid YAML"):
        load_graph_config(bad)
    no_graph = tmp_path / "nograph.yaml"
    no_graph.write_text("nodes: []\n")
    with pytest.raises(GraphConfigError, match="nograph.yaml: top-level key 'graph' is missing"):
        load_graph_config(no_graph)


def test_launch_node_kwargs(tmp_path: Path) -> None:
    path = _write(tmp_path, {"use_sim_time": True, "nodes": [dict(
        NODE, parameters={"rate_hz": 10.0}, remappings={"/a": "/b"}, required=True, env={"K": "v"})]})
    kwargs = launch_node_kwargs(load_graph_config(path).nodes[0])
    assert kwargs["package"] == "mm_bringup" and kwargs["executable"] == "joy_player"
    assert kwargs["name"] == "talker"
    assert kwargs["parameters"] == [{"rate_hz": 10.0, "use_sim_time": True}]
    assert kwargs["remappings"] == [("/a", "/b")]
    assert kwargs["required"] is True and kwargs["respawn"] is False
    assert kwargs["additional_env"] == {"K": "v"}


def test_launch_file_compiles_and_builds_one_node_per_enabled_entry(tmp_path: Path, monkeypatch) -> None:
    launch_file = SHARE / "launch" / "graph.launch.py"
    py_compile.compile(str(launch_file), cfile=str(tmp_path / "graph.launch.pyc"), doraise=True)

    # launch / launch_ros are not installable here: stand-ins that record what the file builds.
    class Recorder:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration(Recorder):
        def perform(self, context):
            return context["config"]

    fakes = {
        "launch": {"LaunchDescription": Recorder},
        "launch.actions": {"DeclareLaunchArgument": Recorder, "OpaqueFunction": Recorder, "Shutdown": Recorder,
                           "SetEnvironmentVariable": Recorder},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration, "EnvironmentVariable": Recorder},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Recorder},
    }
    for name, attrs in fakes.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    namespace: dict = {}
    exec(compile(launch_file.read_text(), str(launch_file), "exec"), namespace)  # noqa: S102 - our own file
    description = namespace["generate_launch_description"]()
    declare, lease, opaque = description.args[0]
    assert declare.kwargs["default_value"].endswith("graph_sim.yaml")
    # the 3 s participant lease of config/fastdds.xml, unless the user set a profile already
    name, value = lease.args
    assert name == "FASTRTPS_DEFAULT_PROFILES_FILE" and value.args == (name,)
    assert Path(value.kwargs["default_value"]).name == "fastdds.xml" and Path(value.kwargs["default_value"]).is_file()
    path = _write(tmp_path, {"nodes": [dict(NODE, required=True), dict(NODE, name="off", enabled=False),
                                       dict(NODE, name="other")]})
    nodes = opaque.kwargs["function"]({"config": str(path)})
    assert [n.kwargs["name"] for n in nodes] == ["talker", "other"]
    assert "on_exit" in nodes[0].kwargs and "on_exit" not in nodes[1].kwargs
    assert "required" not in nodes[0].kwargs


def test_host_options_split_the_graph_between_two_machines() -> None:
    from mm_bringup.launcher import apply_options

    sim = load_graph_config(SHARE / "config" / "graph_sim.yaml")
    operator = apply_options(sim, None, "none", "operator", ("spaceball_teleop",))
    robot = apply_options(sim, None, "none", "robot", ("spaceball_teleop",))
    assert [n.name for n in operator.enabled_nodes] == ["spaceball_teleop"]
    assert "spaceball_teleop" not in {n.name for n in robot.enabled_nodes}
    assert {n.name for n in robot.enabled_nodes} | {"spaceball_teleop", "joy_player"} == {n.name for n in sim.nodes}
    joy_only = apply_options(sim, None, "none", "robot", ())  # the station runs only the spaceball driver
    assert "spaceball_teleop" in {n.name for n in joy_only.enabled_nodes}
    with pytest.raises(GraphConfigError, match="no node"):
        apply_options(sim, None, "none", "operator", ("no_such_node",))
