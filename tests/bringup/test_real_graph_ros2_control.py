"""config/graph_real_ros2_control.yaml, unchanged, against a fake ros2_control robot: TwistStamped on
diff_drive_controller/cmd_vel, Float64MultiArray on joint_group_velocity_controller/commands (through
the arm_command_guard), a spaceball with spacenav_node's empty buttons; robot_description, markers
and /diagnostics while it runs; the guard stops the arm of a forward command controller (no
timeout of its own) when the coordination controller is killed mid-motion."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bringup_helpers import HERE, ros_child_env, wait_for
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, Joy
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from mm_bringup.graph_config import load_graph_config, resolve_share_dir
from mm_bringup.launcher import Graph
from tests.safety.conftest import sent_wall_s

pytestmark = pytest.mark.timeout(240)


def test_ros2_control_graph_drives_and_the_guard_stops_a_killed_controllers_arm(ros_node, tmp_path: Path) -> None:
    node = ros_node
    seen: dict[str, list] = {"arm": [], "base": [], "js": [], "diag": [], "desc": [], "markers": []}
    # (when the guard sent it: its DDS source time, wall [s]; the arm's velocities)
    node.create_subscription(Float64MultiArray, "/joint_group_velocity_controller/commands",
                             lambda m, info: seen["arm"].append((sent_wall_s(info), list(m.data))), 50)
    node.create_subscription(TwistStamped, "/diff_drive_controller/cmd_vel", seen["base"].append, 50)
    node.create_subscription(JointState, "/joint_states", seen["js"].append, qos_profile_sensor_data)
    node.create_subscription(DiagnosticArray, "/diagnostics", seen["diag"].append, 50)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(String, "/robot_description", seen["desc"].append, latched)
    node.create_subscription(MarkerArray, "/mm/markers", seen["markers"].append, 10)
    joy = node.create_publisher(Joy, "/spacenav/joy", 10)
    # spacenav_node: empty buttons until the first press; the puck pushed along +y
    node.create_timer(0.02, lambda: joy.publish(Joy(axes=[0.0, 0.5, 0.0, 0.0, 0.0, 0.0], buttons=[])))

    fake = subprocess.Popen([sys.executable, str(HERE / "fake_ros2_control.py")], env=ros_child_env(),
                            stdout=(tmp_path / "fake.log").open("w"), stderr=subprocess.STDOUT)
    config = load_graph_config(resolve_share_dir("mm_bringup") / "config" / "graph_real_ros2_control.yaml")
    graph = Graph(config, log_dir=tmp_path / "logs")
    try:
        graph.start()
        graph.wait_ready(90.0)
        moving = lambda: any(np.max(np.abs(d)) > 1e-3 for _, d in seen["arm"][-20:])  # noqa: E731
        assert wait_for(moving, 60.0, node.spin), "no arm motion on joint_group_velocity_controller/commands"
        assert wait_for(lambda: len(seen["base"]) > 20, 10.0, node.spin)
        q0 = np.array(seen["js"][-1].position)
        wait_for(lambda: False, 2.0, node.spin)
        assert np.linalg.norm(np.array(seen["js"][-1].position) - q0) > 0.005, "the fake arm did not move"
        assert seen["base"][-1].header.frame_id == "base_link"
        assert wait_for(lambda: seen["desc"] and seen["markers"], 10.0, node.spin)
        assert "<robot" in seen["desc"][0].data
        names = {s.name for msg in seen["diag"] for s in msg.status}
        for wanted in ("/coordination_controller: ", "/motion_plan: ", "/spaceball_teleop: ",
                       "/perceptive_reference: ", "/arm_command_guard: ", "/robot_view: "):
            assert any(n.startswith(wanted) for n in names), (wanted, names)

        # The coordination controller dies mid-motion: the forward command controller would keep
        # the last velocity for ever; the guard sends zeros within its 0.1 s timeout.
        assert moving()
        controller = graph.nodes["coordination_controller"].process
        controller.kill()
        killed = time.time()  # the guard's timeout runs from here, whenever the probe hears of it
        zero = lambda: seen["arm"] and seen["arm"][-1][0] > killed and max(map(abs, seen["arm"][-1][1])) == 0.0  # noqa: E731
        assert wait_for(zero, 2.0, node.spin), "the guard did not zero the arm"
        first_zero = next(t for t, d in seen["arm"] if t > killed and max(map(abs, d)) == 0.0)
        print(f"arm zeroed {first_zero - killed:.3f} s after the controller was killed (send time)")
        assert first_zero - killed < 1.0  # 0.1 s timeout (+ scheduling: 0.08-0.16 s measured, more when loaded)
        wait_for(lambda: False, 0.5, node.spin)
        assert max(map(abs, seen["arm"][-1][1])) == 0.0
    finally:
        graph.stop()
        fake.terminate()
        fake.wait(10)
