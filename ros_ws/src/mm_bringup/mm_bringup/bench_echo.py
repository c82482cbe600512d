"""``bench_echo``: the floor of the graph benchmark, a bare rclpy ping-pong with the controller's messages.

It stands where ``coordination_controller`` stands in :mod:`mm_bringup.bench_graph`: it subscribes
to what the controller subscribes to (``/joint_states`` and ``/odom`` with sensor-data QoS, the
plan and the perceptive reference), and for every ``/joint_states`` it publishes what one control
cycle publishes, in the same order, types, sizes and QoS: the arm command (JointState, 7 velocities;
its stamp is the state's, so the benchmark matches it directly), ``/cmd_vel`` (Twist), the desired
and measured EE poses (PoseStamped) and the controller state row (Float64MultiArray, 5 values).
It computes nothing: the latency it shows is what rclpy and DDS cost on this machine now, the
floor under the controller's latency.
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_coordination.nodes.convert import joint_velocity_msg, pose_msg, table_msg
from mm_coordination.nodes.coordination_controller import ARM_JOINT_STATE_TOPIC, STATE_FIELDS, STATE_TOPIC
from mm_coordination.nodes.lifecycle import spin_node
from mm_coordination.nodes.perceptive_reference import REFERENCE_TOPIC
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_QOS, PLAN_TOPIC
from mm_description import robot_params

__all__ = ["BenchEchoNode", "main"]


class BenchEchoNode(Node):
    """Answers every state with one control cycle's messages, computing nothing."""

    def __init__(self) -> None:
        super().__init__("bench_echo")
        self.arm_joints = list(robot_params().arm_joints)
        self.qdot = np.zeros(len(self.arm_joints))  # rad/s
        self.position = np.zeros(3)  # m
        self.quaternion = np.array([0.0, 0.0, 0.0, 1.0])
        self.row = np.zeros((1, len(STATE_FIELDS)))
        self.arm_pub = self.create_publisher(JointState, ARM_JOINT_STATE_TOPIC, 10)
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", 10)
        self.desired_pub = self.create_publisher(PoseStamped, "mm/ee_pose_desired", 10)
        self.measured_pub = self.create_publisher(PoseStamped, "mm/ee_pose_measured", 10)
        self.state_pub = self.create_publisher(Float64MultiArray, STATE_TOPIC, 10)
        self.create_subscription(JointState, "joint_states", self.on_joints, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", lambda _msg: None, qos_profile_sensor_data)
        self.create_subscription(Float64MultiArray, PLAN_TOPIC, lambda _msg: None, PLAN_QOS)
        self.create_subscription(Float64MultiArray, REFERENCE_TOPIC, lambda _msg: None, LATCHED_QOS)

    def on_joints(self, msg: JointState) -> None:
        """One cycle's publications, the arm command first (as the controller), stamped with the state's stamp."""
        stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        reply = joint_velocity_msg(self.arm_joints, self.qdot, stamp_s)
        reply.header.stamp = msg.header.stamp  # exact: the benchmark matches on it
        self.arm_pub.publish(reply)
        self.cmd_pub.publish(Twist())
        self.desired_pub.publish(pose_msg(self.position, self.quaternion, "odom", stamp_s))
        self.measured_pub.publish(pose_msg(self.position, self.quaternion, "odom", stamp_s))
        self.row[0, 0] = stamp_s
        self.state_pub.publish(table_msg(STATE_FIELDS, self.row))


def main(args: list[str] | None = None) -> int:
    """Entry point (``python -m mm_bringup.bench_echo --ros-args ...``)."""
    return spin_node(BenchEchoNode, args)


if __name__ == "__main__":
    sys.exit(main())
