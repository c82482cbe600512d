"""perceptive_reference node: measured outputs + plan → s_b, s_a and s* (eq. 15).

Subscribes ``/mm/plan`` (a restarted node gets the window of the plan motion_plan re-sends on a
match, see plan_wire), ``/joint_states`` and ``/odom``. Publishes ``/mm/perceptive_reference``
(std_msgs/Float64MultiArray, one row with the fields ``REFERENCE_FIELDS``, ``plan_t0`` naming the
plan the s* belongs to) and ``/mm/perceptive_reference/status`` (diagnostics, with the waiting
reason in words).

Restart: a transient-local sample dies with its writer, so a restarted node cannot read its own
last s*. It resumes from the last s* the controller received (``mm/controller/last_s_star``, a
latched labelled row ``s_star, s_star_plan_t0, plan_t0, plan_samples``). Joining a plan under way,
it waits for that word however long discovery takes: s* is the controller's input, so while no
controller speaks nothing needs it, and a time limit only races discovery on a loaded machine (it
gave up before the word came in stress runs). When the controller's word holds no s* for the plan
(the controller restarted too), s* is recomputed from the measured EE over the rows held. A plan
that begins after the node's clock (no ``/clock`` received yet) waits for the clock. When the clock
runs backwards (the stand-in restarted), the node starts over as at start-up and estimates along
the new plan.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.lifecycle import on_time_reset, received_on_clock, spin_node
from mm_coordination.nodes.convert import MessageError, table_from_msg, table_msg
from mm_coordination.nodes.diagnostics import StatusPublisher
from mm_coordination.nodes.params import ParamSpec, declare_parameters
from mm_coordination.estimation import EstimationCycle
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_QOS, PLAN_TOPIC, PlanReceiver, take_chunk
from mm_coordination.nodes.state import MeasuredState
from mm_coordination.safety import warn_discovery
from mm_coordination.perceptive import REASONS, EstimatorConfig
from mm_coordination.plan import SL_P_EE_W, plan_id, same_plan

REFERENCE_TOPIC = "mm/perceptive_reference"
REFERENCE_FIELDS = ("stamp", "s_star", "s_b", "s_a", "s_plan_end", "reason", "plan_t0")
LAST_S_STAR_TOPIC = "mm/controller/last_s_star"  # coordination_controller.LAST_S_STAR_TOPIC
FRESH_PLAN_S = 1.0  # s: a plan that began longer ago is joined under way (this node restarted)
METHOD_TO_ESTIMATOR = {"perceptive": "compensated", "perceptive_paper": "paper", "traditional": "compensated"}

PARAMS = [
    ParamSpec("rate_hz", 100.0, "estimation rate [Hz]", 1.0, 1000.0, read_only=True),
    ParamSpec("method", "perceptive", "control method whose s_a definition to use",
              choices=tuple(METHOD_TO_ESTIMATOR), read_only=True),
    ParamSpec("characteristic_length_m", 0.3, "L: rotation weight in s [m]", 0.01, 5.0, read_only=True),
    ParamSpec("state_timeout_s", 0.2, "older measurements stop the estimate [s]", 0.01, 5.0),
    ParamSpec("window_ahead_s", 0.15, "search window ahead of the previous s [m]", 0.001, 10.0,
              read_only=True),
]


class PerceptiveReferenceNode(Node):
    """Thin adapter over SStarEstimator."""

    def __init__(self) -> None:
        super().__init__("perceptive_reference")
        self.p = declare_parameters(self, PARAMS)
        warn_discovery(self.get_logger(), os.environ)
        self.model = WholeBodyModel()
        self.receiver = PlanReceiver()
        self.start_over()
        self.time_reset = on_time_reset(self, self.start_over)
        self.pub = self.create_publisher(Float64MultiArray, REFERENCE_TOPIC, LATCHED_QOS)
        self.status_pub = StatusPublisher(self, REFERENCE_TOPIC + "/status")
        self.create_subscription(Float64MultiArray, PLAN_TOPIC, self.on_plan, PLAN_QOS)
        self.create_subscription(JointState, "joint_states", self.on_joints, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", self.on_odom, qos_profile_sensor_data)
        # The last s* the controller received (it outlives a restart of this node).
        self.resume_sub = self.create_subscription(Float64MultiArray, LAST_S_STAR_TOPIC, self.on_last_s_star,
                                                   LATCHED_QOS)
        self.create_timer(1.0 / self.p["rate_hz"], self.on_timer)
        self.create_timer(0.5, self.publish_status)

    def start_over(self) -> None:
        """As at start-up (a plan begun after a restart is kept): no estimate, nothing to resume from."""
        self.state = MeasuredState(self.model.params.arm_joints)
        self.receiver.forget_old_world(self.now_s())  # a plan of the world before the restart
        self.resume: tuple[float, float] | None = None  # (plan_t0, s*) to resume from
        self.controller_plan: tuple[float, int] | None = None  # (plan_t0, rows) the controller holds
        self.estimation = EstimationCycle(self.model, EstimatorConfig(
            method=METHOD_TO_ESTIMATOR[self.p["method"]],
            characteristic_length_m=self.p["characteristic_length_m"],
            window_ahead_s=self.p["window_ahead_s"],
        ))
        self.last_reason = "no_plan"

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_plan(self, msg: Float64MultiArray) -> None:
        take_chunk(self.receiver, msg, self.now_s(), self.get_logger())

    def on_last_s_star(self, msg: Float64MultiArray) -> None:
        """The controller's last s* and the plan it holds (NaN s*: it has none yet)."""
        try:
            fields, rows, _ = table_from_msg(msg)
            row = {k: float(v) for k, v in zip(fields, rows[-1])}
            plan = (row["plan_t0"], int(row["plan_samples"]))
            resume = (row["s_star_plan_t0"], row["s_star"])
        except (MessageError, KeyError, IndexError, ValueError) as error:
            self.get_logger().error(f"{LAST_S_STAR_TOPIC}: {error}", throttle_duration_sec=1.0)
            return
        if np.isfinite(plan[0]):
            self.controller_plan = plan
        if all(np.isfinite(resume)):
            self.resume = resume

    @staticmethod
    def _joining(plan, now: float) -> bool:
        """The plan began well before now: this node joins it under way (it restarted)."""
        return now - plan_id(plan) > FRESH_PLAN_S

    def _ready_to_join(self, plan) -> bool:
        """The controller's last s* for this plan is known and our copy of the plan reaches it, or
        (the controller has no s*) our copy is as long as the controller's."""
        if self.resume is not None and same_plan(plan, self.resume[0]):
            return plan.s_end >= self.resume[1]
        if self.controller_plan is not None and same_plan(plan, self.controller_plan[0]):
            return plan.end_index >= self.controller_plan[1]
        return False

    def on_joints(self, msg: JointState) -> None:
        try:
            self.state.on_joint_states(msg, self.now_s())
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    def on_odom(self, msg: Odometry, info: Any) -> None:
        try:
            self.state.on_odom(msg, self.now_s(), received_on_clock(self, info))
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    def _initial_s(self, measurement) -> float:
        """Where the estimate of the plan held begins [m of s]: 0 for a fresh plan; the controller's
        last s* when joining a plan under way (this node restarted); else s* recomputed once from
        the measured EE over the rows held."""
        plan = self.receiver.plan
        if self.resume is not None and same_plan(plan, self.resume[0]):
            s0 = min(self.resume[1], plan.s_end)
            self.get_logger().info(f"resuming from the controller's last s* = {s0:.4f} m")
            return s0
        if self._joining(plan, self.now_s()):
            # Joining a plan under way with no s* to resume from: the EE sample nearest to the
            # measured EE, ties to the largest s; later updates search a window around it.
            pose = self.model.ee_pose_in_world(measurement.base_pose, measurement.q_arm)
            distance = np.linalg.norm(plan.rows[:, SL_P_EE_W] - pose.translation, axis=1)
            best = np.flatnonzero(distance <= distance.min() + 1e-4)
            s0 = float(plan.s[best[-1]])
            self.get_logger().info(f"s* recomputed from the measured EE: {s0:.4f} m")
            return s0
        return 0.0

    def on_timer(self) -> None:
        now = self.now_s()
        self.state.tick(now)  # awake: a silence of /odom from now on is the driver's
        measurement = self.state.measurement()
        if measurement is None or len(self.receiver.plan) == 0:
            return
        if not self.state.plan_in_frame(plan_id(self.receiver.plan)):  # odometry restarted
            self.last_reason = "no_plan"
            self.get_logger().warning("odometry restarted: no s* until a plan begun since then arrives",
                                      throttle_duration_sec=1.0)
            return
        if now - measurement.t > self.p["state_timeout_s"]:
            self.last_reason = "stale_measurement"
            self.get_logger().warn("measurements are stale: s* not updated", throttle_duration_sec=2.0)
            return
        plan = self.receiver.plan
        if plan_id(plan) > now:  # on sim time before the first /clock: now reads 0
            self.last_reason = "waiting_for_clock"
            return
        if not self.estimation.holds(plan):
            # Joining a plan under way (a restart): wait for the controller's word and for the
            # rows up to it (the window arrives in a burst, so its length says nothing yet; its
            # age does). A fresh plan starts at s* = 0: nobody's word.
            if self._joining(plan, now) and not self._ready_to_join(plan):
                self.last_reason = "waiting_for_resume"
                return
            self.estimation.begin(plan, self._initial_s(measurement))
        estimate = self.estimation.step(plan, measurement, now)
        plan.forget_unread(self.estimation.oldest_s(plan))
        self.last_reason = estimate.reason
        row = np.array([[now, estimate.s_star, estimate.s_b, estimate.s_a, estimate.s_end,
                         float(REASONS.index(estimate.reason)), plan_id(self.receiver.plan)]])
        self.pub.publish(table_msg(REFERENCE_FIELDS, row))

    def publish_status(self) -> None:
        level = DiagnosticStatus.OK if self.last_reason in ("tracking", "end_of_plan") else DiagnosticStatus.WARN
        status = DiagnosticStatus(name="mm/perceptive_reference", hardware_id="mm", level=level,
                                  message=self.last_reason)
        est = self.estimation.estimator
        status.values = [KeyValue(key="reason", value=self.last_reason),
                         KeyValue(key="plan_samples", value=str(self.receiver.plan.end_index))]
        if est is not None:
            status.values.append(KeyValue(key="s_star", value=f"{est.s_star:.4f}"))
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(PerceptiveReferenceNode, args)


if __name__ == "__main__":
    sys.exit(main())
