"""A fake ros2_control robot for the real-graph tests (``python fake_ros2_control.py [--ros-args ...]``).

Like a controller_manager with a joint_state_broadcaster, a diff_drive_controller and a
joint_group_velocity_controller on a kinematic robot: subscribes
``joint_group_velocity_controller/commands`` (std_msgs/Float64MultiArray, 7 values, applied until
the next one: no timeout, as the forward command controller) and ``diff_drive_controller/cmd_vel``
(geometry_msgs/TwistStamped, zeroed 0.5 s after the last one, as its cmd_vel_timeout); integrates
at 100 Hz on the wall clock and publishes ``joint_states`` (arm joints) and
``diff_drive_controller/odom``. Names are relative, so ``-r __ns:=/robot1`` moves it.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_description import robot_params


def main() -> int:
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("fake_ros2_control")
    params = robot_params()
    q = np.array(params.arm_home, dtype=float)
    qd = np.zeros(7)
    base = np.zeros(3)
    cmd = {"v": 0.0, "w": 0.0, "t": -math.inf}

    def on_arm(msg: Float64MultiArray) -> None:
        if len(msg.data) == 7:
            qd[:] = msg.data

    def on_base(msg: TwistStamped) -> None:
        cmd.update(v=msg.twist.linear.x, w=msg.twist.angular.z, t=time.monotonic())

    node.create_subscription(Float64MultiArray, "joint_group_velocity_controller/commands", on_arm, 10)
    node.create_subscription(TwistStamped, "diff_drive_controller/cmd_vel", on_base, 10)
    pub_js = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    pub_odom = node.create_publisher(Odometry, "diff_drive_controller/odom", qos_profile_sensor_data)
    last = {"t": time.monotonic()}

    def step() -> None:
        now = time.monotonic()
        dt, last["t"] = now - last["t"], now
        v, w = (cmd["v"], cmd["w"]) if now - cmd["t"] < 0.5 else (0.0, 0.0)
        base[0] += v * math.cos(base[2]) * dt
        base[1] += v * math.sin(base[2]) * dt
        base[2] += w * dt
        q[:] += qd * dt
        stamp = node.get_clock().now().to_msg()
        js = JointState(name=list(params.arm_joints), position=q.tolist(), velocity=qd.tolist())
        js.header.stamp = stamp
        pub_js.publish(js)
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = "odom"
        odom.child_frame_id = params.base_link
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(base[0]), float(base[1])
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(base[2] / 2), math.cos(base[2] / 2)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = float(v), float(w)
        pub_odom.publish(odom)

    node.create_timer(0.01, step)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
