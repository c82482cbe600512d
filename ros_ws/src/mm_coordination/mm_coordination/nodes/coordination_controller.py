"""coordination_controller node: plan + s* + measured state → /cmd_vel and arm joint velocities.

``method`` selects the law: ``perceptive`` (default; governed reference, arm compensates the
measured base), ``perceptive_paper`` (the seed's decomposition) or ``traditional`` (time-indexed
eq. 11-12). With ``trigger: state`` a cycle runs on every ``/joint_states`` message (lowest
latency); with ``trigger: timer`` at ``control_rate_hz``. Either way a watchdog publishes zero
commands when measurements, the plan or s* go stale, so the robot holds still.

Time policy (one for all inputs): staleness is judged by *receive* time on the node clock (sim time
under the stand-in); header stamps are carried through but never trusted for control.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_coordination.control import CONTROL_METHODS, Command, ControllerConfig, make_controller
from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.convert import (
    MessageError,
    joint_velocity_msg,
    pose_msg,
    table_from_msg,
)
from mm_coordination.nodes.params import ParamSpec, declare_parameters
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_QOS, PLAN_TOPIC, PlanReceiver
from mm_coordination.nodes.state import MeasuredState
from mm_coordination.path import quat_from_matrix
from mm_coordination.perceptive import REASONS, Estimate

PARAMS = [
    ParamSpec("method", "perceptive", "control law", choices=CONTROL_METHODS, read_only=True),
    ParamSpec("trigger", "state", "run a cycle on each /joint_states ('state') or on a timer",
              choices=("state", "timer"), read_only=True),
    ParamSpec("control_rate_hz", 100.0, "cycle rate with trigger=timer; watchdog rate [Hz]", 1.0, 1000.0,
              read_only=True),
    ParamSpec("arm_command", "joint_state", "arm command message: JointState on "
              "/arm/joint_velocity_command, Float64MultiArray on "
              "/joint_group_velocity_controller/command, or both",
              choices=("joint_state", "float64_array", "both"), read_only=True),
    ParamSpec("gain_ee_per_s", 5.0, "EE pose gain [1/s]", 0.1, 100.0, read_only=True),
    ParamSpec("gain_base_per_s", 2.0, "base (d, theta) gain [1/s]", 0.1, 100.0, read_only=True),
    ParamSpec("lead_max_s", 0.03, "largest lead of s_ref over s* [m]", 0.001, 10.0, read_only=True),
    ParamSpec("lead_ramp_s", 0.01, "governor ramp width before lead_max_s [m]", 0.001, 10.0, read_only=True),
    ParamSpec("measurement_timeout_s", 0.2, "older measurements give zero commands [s]", 0.01, 5.0,
              read_only=True),
    ParamSpec("estimate_timeout_s", 0.2, "an older s* gives zero commands [s]", 0.01, 5.0, read_only=True),
    ParamSpec("status_period_s", 0.2, "status publication period [s]", 0.02, 10.0),
]


class CoordinationControllerNode(Node):
    """Thin adapter over the control laws of mm_coordination.control."""

    def __init__(self) -> None:
        super().__init__("coordination_controller")
        self.p = declare_parameters(self, PARAMS)
        self.model = WholeBodyModel()
        self.arm_joints = list(self.model.params.arm_joints)
        config = ControllerConfig(
            gain_ee_per_s=self.p["gain_ee_per_s"], gain_base_per_s=self.p["gain_base_per_s"],
            lead_max_s=self.p["lead_max_s"], lead_ramp_s=min(self.p["lead_ramp_s"], self.p["lead_max_s"]),
            measurement_timeout_s=self.p["measurement_timeout_s"],
            estimate_timeout_s=self.p["estimate_timeout_s"],
        )
        self.controller = make_controller(self.p["method"], self.model, config)
        self.state = MeasuredState(self.arm_joints)
        self.receiver = PlanReceiver()
        self.generation = -1
        self.estimate: Estimate | None = None
        self.anchored = False
        self.t_last_cycle: float | None = None
        self.last: Command | None = None
        self.cycles = 0
        self.zero_cycles = 0
        self.cmd_pub = self.create_publisher(Twist, "/cmd_vel", 10)
        fmt = self.p["arm_command"]
        self.arm_pub = (self.create_publisher(JointState, "/arm/joint_velocity_command", 10)
                        if fmt in ("joint_state", "both") else None)
        self.arm_array_pub = (
            self.create_publisher(Float64MultiArray, "/joint_group_velocity_controller/command", 10)
            if fmt in ("float64_array", "both") else None
        )
        self.desired_pub = self.create_publisher(PoseStamped, "/mm/ee_pose_desired", 10)
        self.measured_pub = self.create_publisher(PoseStamped, "/mm/ee_pose_measured", 10)
        self.status_pub = self.create_publisher(DiagnosticArray, "/mm/status", 10)
        self.create_subscription(Float64MultiArray, PLAN_TOPIC, self.on_plan, PLAN_QOS)
        self.create_subscription(JointState, "/joint_states", self.on_joints, qos_profile_sensor_data)
        self.create_subscription(Odometry, "/odom", self.on_odom, qos_profile_sensor_data)
        self.create_subscription(Float64MultiArray, "/mm/perceptive_reference", self.on_reference,
                                 LATCHED_QOS)
        self.create_timer(1.0 / self.p["control_rate_hz"], self.on_timer)
        self.create_timer(self.p["status_period_s"], self.publish_status)

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ---------------------------------------------------------------- inputs
    def on_plan(self, msg: Float64MultiArray) -> None:
        try:
            self.receiver.add(msg)
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    def on_reference(self, msg: Float64MultiArray) -> None:
        try:
            fields, rows, _ = table_from_msg(msg)
            row = dict(zip(fields, rows[-1]))
            reason = REASONS[int(row["reason"])]
            values = [row[k] for k in ("stamp", "s_star", "s_b", "s_a", "s_plan_end")]
            if not all(math.isfinite(v) for v in values):
                raise MessageError("non-finite value")
        except (MessageError, KeyError, IndexError, ValueError) as error:
            self.get_logger().error(f"perceptive_reference rejected: {error}", throttle_duration_sec=1.0)
            return
        self.estimate = Estimate(
            s_b=row["s_b"], s_a=row["s_a"], s_star=row["s_star"], reason=reason, s_end=row["s_plan_end"],
            t=row["stamp"], cost_b=0.0, cost_a=0.0,
        )

    def on_joints(self, msg: JointState) -> None:
        try:
            self.state.on_joint_states(msg, self.now_s())
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)
            return
        if self.p["trigger"] == "state":
            self.cycle()

    def on_odom(self, msg: Odometry) -> None:
        try:
            self.state.on_odom(msg, self.now_s())
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    # ----------------------------------------------------------------- cycle
    def on_timer(self) -> None:
        now = self.now_s()
        if self.p["trigger"] == "timer":
            self.cycle()
        elif self.t_last_cycle is None or now - self.t_last_cycle > self.p["measurement_timeout_s"]:
            self.publish_zero()  # no state is arriving: hold still, like a real driver's timeout

    def cycle(self) -> None:
        now = self.now_s()
        dt = now - self.t_last_cycle if self.t_last_cycle is not None else 1.0 / self.p["control_rate_hz"]
        if dt <= 0.0:
            return
        self.t_last_cycle = now
        plan = self.receiver.plan
        if self.generation != self.receiver.generation:
            self.generation = self.receiver.generation
            self.controller.reset()
            self.anchored = False
        if not self.anchored and len(plan) and (self.estimate is not None or self.p["method"] == "traditional"):
            s0 = self.estimate.s_star if self.estimate is not None else 0.0
            self.state.anchor_distance(plan.at(min(s0, plan.s_end)).d)
            self.anchored = True
        measurement = self.state.measurement()
        estimate = self.estimate if self.p["method"] != "traditional" else None
        command = self.controller.step(plan, measurement, estimate, now, dt)
        self.last = command
        self.cycles += 1
        if command.safe_stop:
            self.zero_cycles += 1
        self.publish_command(command, now, measurement)

    # ---------------------------------------------------------------- output
    def publish_command(self, command: Command, now: float, measurement) -> None:
        twist = Twist()
        twist.linear.x = float(command.v)
        twist.angular.z = float(command.omega)
        self.cmd_pub.publish(twist)
        self.publish_arm(command.qdot_arm, now)
        if not command.safe_stop:
            self.desired_pub.publish(pose_msg(command.p_ee_desired_in_world, command.quat_ee_desired_in_world,
                                              "odom", now))
        if measurement is not None:
            pose = self.model.ee_pose_in_world(measurement.base_pose, measurement.q_arm)
            self.measured_pub.publish(pose_msg(pose.translation, quat_from_matrix(pose.rotation), "odom", now))

    def publish_arm(self, qdot: np.ndarray, now: float) -> None:
        if self.arm_pub is not None:
            self.arm_pub.publish(joint_velocity_msg(self.arm_joints, qdot, now))
        if self.arm_array_pub is not None:
            self.arm_array_pub.publish(Float64MultiArray(data=[float(v) for v in qdot]))

    def publish_zero(self) -> None:
        self.cmd_pub.publish(Twist())
        self.publish_arm(np.zeros(len(self.arm_joints)), self.now_s())

    def publish_status(self) -> None:
        command = self.last
        status = DiagnosticStatus(name="mm/coordination_controller", hardware_id="mm")
        if command is None:
            status.level, status.message = DiagnosticStatus.WARN, "no cycle yet: waiting for /joint_states"
        else:
            status.level = DiagnosticStatus.WARN if command.safe_stop else DiagnosticStatus.OK
            status.message = command.status
        values = {"method": self.p["method"], "cycles": str(self.cycles), "zero_cycles": str(self.zero_cycles),
                  "plan_samples": str(len(self.receiver.plan))}
        if command is not None:
            values.update(s_ref=f"{command.s_ref:.4f}", v=f"{command.v:.4f}", omega=f"{command.omega:.4f}",
                          saturated=str(command.saturated).lower(), status=command.status)
        if self.estimate is not None:
            values.update(s_star=f"{self.estimate.s_star:.4f}", waiting_reason=self.estimate.reason)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    try:
        node = CoordinationControllerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            try:
                node.publish_zero()  # leave the robot commanded still
            except Exception:  # noqa: BLE001 - shutdown path, the context may already be gone
                pass
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
