"""motion_plan node: desired EE twists in, the perceptive-frame motion plan out (eq. 13-14).

Subscribes ``/mm/ee_twist_desired`` (TwistStamped from spaceball_teleop), ``/joint_states`` and
``/odom`` (the plan starts at the measured robot) and ``/mm/perceptive_reference`` (the robot's
progress s*, which bounds the backlog). Publishes the plan on ``/mm/plan`` in chunks (see
plan_wire) and a diagnostic status on ``/mm/motion_plan/status``. It holds only the window of
the plan a reader may still need (from ``planning.WINDOW_BEHIND_S`` behind the s* heard) and
re-sends it whenever a reader matches: a reader (re)started mid-plan begins its copy with it. A
twist older than ``twist_timeout_s`` counts as zero: the plan waits, it never extrapolates a
stale command.

Operator stop (mm_coordination.operator): when ``/mm/teleop/active`` (std_msgs/Bool from
spaceball_teleop) turns false or stale, the plan ends at the robot: a new plan begins there and
has not moved, so the robot brakes to rest within its acceleration limits instead of finishing
the backlog; when the operator is back, the next plan begins at the robot again. When the
clock runs backwards (the stand-in restarted), a new plan starts at the robot as measured then.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherMatchedInfo
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.lifecycle import on_time_reset, received_on_clock, spin_node
from mm_coordination.nodes.convert import MessageError, table_from_msg
from mm_coordination.nodes.diagnostics import StatusPublisher
from mm_coordination.nodes.params import ParamSpec, declare_parameters
from mm_coordination.nodes.plan_wire import (LATCHED_QOS, PLAN_QOS, PLAN_TOPIC, a_reader_joined, plan_chunk_msg,
                                             plan_window_msgs)
from mm_coordination.nodes.state import MeasuredState
from mm_coordination.planning import PlanningConfig, PlanningCycle
from mm_coordination.safety import warn_discovery
from mm_coordination.plan import PlanConfig

PARAMS = [
    ParamSpec("rate_hz", 50.0, "plan generation rate [Hz]", 1.0, 1000.0, read_only=True),
    ParamSpec("chunk_period_s", 0.1, "publish new plan rows this often [s]", 0.01, 5.0),
    ParamSpec("twist_timeout_s", 0.3, "an older desired twist counts as zero [s]", 0.01, 10.0),
    ParamSpec("operator_timeout_s", 0.25, "no /mm/teleop/active for this long is an operator stop (the "
              "teleop gone; the teleop itself reports a released deadman or a stale Joy at once) [s]",
              0.05, 10.0),
    ParamSpec("characteristic_length_m", 0.3, "L: rotation weight in the path length s [m]", 0.01, 5.0,
              read_only=True),
    ParamSpec("max_lead_s", 0.3, "largest plan lead over the robot's s* before input is refused [m]",
              0.01, 100.0, read_only=True),
    ParamSpec("gain_per_s", 5.0, "closed-loop gain of the ideal plan controller [1/s]", 0.1, 100.0,
              read_only=True),
    ParamSpec("joint_margin_rad", 0.1, "planned arm joints stay this far inside their limits (beyond the "
              "controller's joint-limit margin, so the robot can follow); the base and the other joints "
              "take over [rad]", 0.0, 1.0, read_only=True),
    ParamSpec("status_period_s", 0.5, "status publication period [s]", 0.05, 10.0),
    ParamSpec("limit_backlog", True, "bound the plan's lead over s* (false for the time-indexed "
              "traditional method, which does not wait)", read_only=True),
]


class MotionPlanNode(Node):
    """Thin adapter over :class:`mm_coordination.planning.PlanningCycle`."""

    def __init__(self) -> None:
        super().__init__("motion_plan")
        self.p = declare_parameters(self, PARAMS)
        warn_discovery(self.get_logger(), os.environ)
        self.model = WholeBodyModel()
        self.planning = PlanningCycle(self.model, PlanningConfig(
            plan=PlanConfig(
                characteristic_length_m=self.p["characteristic_length_m"],
                max_lead_s=self.p["max_lead_s"],
                gain_per_s=self.p["gain_per_s"],
                joint_margin_rad=self.p["joint_margin_rad"],
            ),
            twist_timeout_s=self.p["twist_timeout_s"],
            operator_timeout_s=self.p["operator_timeout_s"],
            limit_backlog=self.p["limit_backlog"],
        ))
        self.start_over()
        self.time_reset = on_time_reset(self, self.start_over)
        self.plan_pub = self.create_publisher(Float64MultiArray, PLAN_TOPIC, PLAN_QOS, event_callbacks=(
            PublisherEventCallbacks(matched=self.on_reader_matched)))
        self.window_resends = 0
        self.status_pub = StatusPublisher(self, "mm/motion_plan/status")
        self.create_subscription(TwistStamped, "mm/ee_twist_desired", self.on_twist, 10)
        self.create_subscription(Bool, "mm/teleop/active", self.on_operator, 10)
        self.create_subscription(JointState, "joint_states", self.on_joints, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", self.on_odom, qos_profile_sensor_data)
        self.create_subscription(Float64MultiArray, "mm/perceptive_reference", self.on_progress, LATCHED_QOS)
        self.create_subscription(Float64MultiArray, "mm/controller/state", self.on_controller_state, 10)
        self.create_timer(1.0 / self.p["rate_hz"], self.on_timer)
        self.create_timer(self.p["status_period_s"], self.publish_status)

    def start_over(self) -> None:
        """As at start-up: the next plan starts at the robot as measured from now on."""
        self.planning.start_over()
        self.state = MeasuredState(self.model.params.arm_joints)
        self.published_rows = 0
        self.t_last_chunk = -1e9
        self.last_reason = "waiting_for_state"

    def end_plan(self, why: str) -> None:
        """The plan held ends here: the next one begins at the robot as measured then."""
        line = self.planning.end_plan()
        if line:
            self.get_logger().info(f"{why}: {line}")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_joints(self, msg: JointState) -> None:
        try:
            self.state.on_joint_states(msg, self.now_s())
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    def on_odom(self, msg: Odometry, info: Any) -> None:
        restarts = self.state.odom_restarts
        try:
            self.state.on_odom(msg, self.now_s(), received_on_clock(self, info))
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)
        if self.state.odom_restarts != restarts:  # the old plan lies in the old odometry frame
            self.end_plan("odometry restarted after a silence (a base driver restart)")

    def on_twist(self, msg: TwistStamped) -> None:
        lin, ang = msg.twist.linear, msg.twist.angular
        twist = np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])
        frame = "ee_link" if msg.header.frame_id == self.model.params.ee_link else "odom"
        if not self.planning.on_twist(twist, frame, self.now_s()):
            self.get_logger().error("ee_twist_desired: non-finite twist ignored", throttle_duration_sec=1.0)

    def on_operator(self, msg: Bool) -> None:
        self.planning.on_operator(msg.data, self.now_s())

    def on_progress(self, msg: Float64MultiArray) -> None:
        try:
            fields, rows, _ = table_from_msg(msg)
            s_star = float(rows[-1][fields.index("s_star")])
            plan_t0 = float(rows[-1][fields.index("plan_t0")])
        except (MessageError, ValueError, IndexError) as error:
            self.get_logger().error(f"perceptive_reference: {error}", throttle_duration_sec=1.0)
            return
        # Only progress along this plan bounds its backlog (after a restart of this node the old
        # plan's s* arrives until perceptive_reference has taken the new plan).
        self.planning.set_progress(s_star, plan_t0)

    def on_reader_matched(self, status: QoSPublisherMatchedInfo) -> None:
        """A reader matched: re-send the window held (the rows already published), which it may
        begin its copy with; the readers that hold them skip them."""
        gen = self.planning.generator
        if not a_reader_joined(status) or gen is None or not self.published_rows:
            return
        chunks = plan_window_msgs(gen.plan, self.published_rows)
        for chunk in chunks:
            self.plan_pub.publish(chunk)
        self.window_resends += 1
        self.get_logger().info(f"a plan reader matched: rows {gen.plan.first_index}-{self.published_rows - 1} "
                               f"re-sent in {len(chunks)} window chunk(s)")

    def on_controller_state(self, msg: Float64MultiArray) -> None:
        try:
            fields, rows, _ = table_from_msg(msg)
            fault = float(rows[-1][fields.index("fault")])
            plan_t0 = float(rows[-1][fields.index("plan_t0")])
        except (MessageError, ValueError, IndexError) as error:
            self.get_logger().error(f"controller state: {error}", throttle_duration_sec=1.0)
            return
        if fault > 0.0:
            line = self.planning.on_fault(plan_t0)
            if line:
                self.get_logger().warning(line)

    def on_timer(self) -> None:
        now = self.now_s()
        state = self.state
        state.tick(now)  # awake: a silence of /odom from now on is the driver's
        tick = self.planning.tick(now, state.base_pose if state.ready else None, state.q_arm)
        gen = self.planning.generator
        if tick.ended:
            self.get_logger().info(tick.ended)
        if tick.began:
            self.published_rows = 0
            self.get_logger().info(f"plan starts at base {np.round(state.base_pose, 3).tolist()}, t = {now:.3f} s")
        result = tick.result
        if gen is None or result is None:
            return
        self.last_reason = result.reason
        if result.reason == "backlog":
            self.get_logger().warn(
                f"plan backlog {result.backlog_s:.3f} m at its bound: operator input refused until the "
                "robot catches up", throttle_duration_sec=2.0,
            )
        n = gen.plan.end_index
        if n > self.published_rows and (now - self.t_last_chunk >= self.p["chunk_period_s"]
                                        or self.published_rows == 0):
            self.plan_pub.publish(plan_chunk_msg(gen.plan, self.published_rows, n))
            self.published_rows = n
            self.t_last_chunk = now
            # Every row is out: the readers hold their copies; a reader (re)joining gets the
            # window re-sent on its match, so the rows behind it go.
            self.planning.forget_unneeded()

    def publish_status(self) -> None:
        status = DiagnosticStatus(name="mm/motion_plan", hardware_id="mm")
        gen = self.planning.generator
        if gen is None:
            status.level, status.message = DiagnosticStatus.WARN, "waiting for /joint_states and /odom"
        elif gen.holding:
            status.level = DiagnosticStatus.WARN
            status.message = "backlog at its bound: operator input refused"
        else:
            status.level, status.message = DiagnosticStatus.OK, self.last_reason
        values = {"reason": self.last_reason}
        if gen is not None:
            values.update(
                samples=str(gen.plan.end_index), s_end=f"{gen.plan.s_end:.4f}", backlog_s=f"{gen.backlog_s:.4f}",
                refused=str(gen.refused_count), holding=str(gen.holding).lower(),
                rows_held=str(len(gen.plan)), window_resends=str(self.window_resends),
            )
        values["operator_stops"] = str(self.planning.operator.stops)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(MotionPlanNode, args)


if __name__ == "__main__":
    sys.exit(main())
