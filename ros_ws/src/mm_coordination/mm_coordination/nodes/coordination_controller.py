"""coordination_controller node: plan + s* + measured state → /cmd_vel and arm joint velocities.

``method`` selects the law: ``perceptive`` (default; governed reference, arm compensates the
measured base), ``perceptive_paper`` (the seed's decomposition) or ``traditional`` (time-indexed
eq. 11-12). With ``trigger: state`` a cycle runs on every ``/joint_states`` message (lowest
latency); with ``trigger: timer`` at ``control_rate_hz``. Either way a watchdog publishes zero
commands when measurements, the plan or s* go stale, so the robot holds still. When the clock runs
backwards (the stand-in restarted), the node starts over as at start-up (zeros until a new plan).

Topics are relative (``-r __ns:=/robot1`` moves them): ``cmd_vel`` (Twist, or TwistStamped with
``base_command: twist_stamped``), ``arm/joint_velocity_command`` and/or
``joint_group_velocity_controller/commands`` (``arm_command``), ``mm/status`` (also on
``/diagnostics``), ``mm/controller/state`` every cycle and ``mm/controller/last_s_star`` (latched).

Time policy (one for all inputs): staleness is judged by *receive* time on the node clock (sim time
under the stand-in); header stamps are carried through but never trusted for control.

Guards after the control law (mm_coordination.safety, docs/safety.md): arm motion toward a joint
limit stops at ``joint_limit_margin_rad``; arm motion that raises the arm Jacobian's condition
number beyond ``singularity_cond_slow`` is slowed and halted at ``singularity_cond_halt`` (the base
stays free); incompatible
QoS on any of our topics is logged and reported in the status. The status names the joint, the
condition number and the last rejected input.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_coordination.control import CONTROL_METHODS, Command, ControllerConfig
from mm_coordination.cycle import ControlCycle, ControlCycleConfig, GuardConfig
from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.lifecycle import on_time_reset, received_on_clock, spin_node
from mm_coordination.nodes.convert import (
    MessageError,
    joint_velocity_msg,
    pose_msg,
    table_from_msg,
    table_msg,
)
from mm_coordination.nodes.diagnostics import StatusPublisher
from mm_coordination.nodes.params import ParamSpec, declare_parameters
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_QOS, PLAN_TOPIC, PlanReceiver, take_chunk
from mm_coordination.nodes.state import MeasuredState
from mm_coordination.path import quat_from_matrix
from mm_coordination.perceptive import REASONS, Estimate
from mm_coordination.plan import Plan, plan_id, same_plan
from mm_coordination.safety import warn_discovery
from mm_coordination.supervisor import FAULTS

#: Every cycle: where the reference stood, on which plan, and the supervisor's fault (0 = none,
#: k = FAULTS[k - 1]); motion_plan ends a plan its fault names.
STATE_TOPIC = "mm/controller/state"
STATE_FIELDS = ("stamp", "s_ref", "plan_t0", "fault", "safe_stop")
#: Latched, every status period: the last s* received and the plan it belongs to (NaN before the
#: first), and the plan the controller holds; a restarted perceptive_reference resumes from it.
LAST_S_STAR_TOPIC = "mm/controller/last_s_star"
LAST_S_STAR_FIELDS = ("stamp", "s_star", "s_star_plan_t0", "plan_t0", "plan_samples")
#: The arm command topics: the project's JointState, and ros2_control's forward command
#: controller (``joint_group_velocity_controller``'s ``~/commands``). That controller has no command
#: timeout: see docs/safety.md for what keeps the arm safe then.
ARM_JOINT_STATE_TOPIC = "arm/joint_velocity_command"
ARM_ARRAY_TOPIC = "joint_group_velocity_controller/commands"

PARAMS = [
    ParamSpec("method", "perceptive", "control law", choices=CONTROL_METHODS, read_only=True),
    ParamSpec("trigger", "state", "run a cycle on each /joint_states ('state') or on a timer",
              choices=("state", "timer"), read_only=True),
    ParamSpec("control_rate_hz", 100.0, "cycle rate with trigger=timer; watchdog rate [Hz]", 1.0, 1000.0,
              read_only=True),
    ParamSpec("arm_command", "joint_state", "arm command message: JointState on "
              "arm/joint_velocity_command, Float64MultiArray on "
              "joint_group_velocity_controller/commands (ros2_control), or both",
              choices=("joint_state", "float64_array", "both"), read_only=True),
    ParamSpec("base_command", "twist", "base command message on cmd_vel: geometry_msgs/Twist (vendor "
              "drivers, e.g. Segway RMP) or TwistStamped (Jazzy's diff_drive_controller)",
              choices=("twist", "twist_stamped"), read_only=True),
    ParamSpec("gain_ee_per_s", 5.0, "EE pose gain [1/s]", 0.1, 100.0, read_only=True),
    ParamSpec("gain_base_per_s", 2.0, "base (d, theta) gain [1/s]", 0.1, 100.0, read_only=True),
    ParamSpec("gain_base_lateral_per_m2", 16.0, "perceptive base: lateral-error gain of the pose "
              "tracking law [1/m^2]", 0.0, 10000.0, read_only=True),
    ParamSpec("gain_base_velocity", 1.0, "perceptive base: multiple of its measured velocity's shortfall "
              "added to the command, against a lagging drive [-]", 0.0, 10.0, read_only=True),
    ParamSpec("lead_max_s", 0.02, "largest lead of s_ref over s* [m]", 0.001, 10.0, read_only=True),
    ParamSpec("lead_ramp_s", 0.01, "governor ramp width before lead_max_s [m]", 0.001, 10.0, read_only=True),
    ParamSpec("lead_arm_s", 0.01, "largest lead of the arm's reference over the arm's progress [m]",
              0.001, 10.0, read_only=True),
    ParamSpec("lead_arm_blocked_s", 0.001, "lead of the arm's reference over the arm's progress while "
              "an obstacle holds the arm [m]", 0.0001, 10.0, read_only=True),
    ParamSpec("lead_blocked_s", 0.008, "lead of s_ref over s* while the slower subsystem does not move "
              "as its plan asks (blocked) [m]", 0.0, 10.0, read_only=True),
    ParamSpec("measurement_timeout_s", 0.2, "older measurements give zero commands [s]", 0.01, 5.0,
              read_only=True),
    ParamSpec("estimate_timeout_s", 0.2, "an older s* gives zero commands [s]", 0.01, 5.0, read_only=True),
    ParamSpec("status_period_s", 0.2, "status publication period [s]", 0.02, 10.0),
    ParamSpec("joint_limit_margin_rad", 0.05, "arm motion toward a limit stops this far inside it [rad]",
              0.001, 0.5, read_only=True),
    ParamSpec("joint_limit_braking_s", 0.1, "time constant of the approach to the margin [s]", 0.001, 5.0,
              read_only=True),
    ParamSpec("singularity_cond_slow", 1000.0, "arm Jacobian condition number where slowing starts [-]",
              1.0, 1e6, read_only=True),
    ParamSpec("singularity_cond_halt", 3000.0, "condition number where motion into the singularity "
              "stops [-]", 1.0, 1e6, read_only=True),
    ParamSpec("singularity_horizon_s", 0.05, "look-ahead that tells whether a command raises the "
              "condition number [s]", 0.001, 1.0, read_only=True),
]


class CoordinationControllerNode(Node):
    """Thin adapter over :class:`mm_coordination.cycle.ControlCycle`."""

    def __init__(self) -> None:
        super().__init__("coordination_controller")
        self.p = declare_parameters(self, PARAMS)
        self.model = WholeBodyModel()
        self.arm_joints = list(self.model.params.arm_joints)
        p = self.p
        self.cycle_config = ControlCycleConfig(
            method=p["method"],
            controller=ControllerConfig(
                gain_ee_per_s=p["gain_ee_per_s"], gain_base_per_s=p["gain_base_per_s"],
                gain_base_lateral_per_m2=p["gain_base_lateral_per_m2"],
                gain_base_velocity=p["gain_base_velocity"],
                lead_max_s=p["lead_max_s"], lead_ramp_s=min(p["lead_ramp_s"], p["lead_max_s"]),
                lead_arm_s=p["lead_arm_s"], lead_arm_blocked_s=min(p["lead_arm_blocked_s"], p["lead_arm_s"]),
                lead_blocked_s=min(p["lead_blocked_s"], p["lead_max_s"]),
                measurement_timeout_s=p["measurement_timeout_s"], estimate_timeout_s=p["estimate_timeout_s"],
            ),
            guards=GuardConfig(
                joint_limit_margin_rad=p["joint_limit_margin_rad"], joint_limit_braking_s=p["joint_limit_braking_s"],
                singularity_cond_slow=p["singularity_cond_slow"], singularity_cond_halt=p["singularity_cond_halt"],
                singularity_horizon_s=p["singularity_horizon_s"],
            ),
            period_s=1.0 / p["control_rate_hz"],
        )
        self.cycle = ControlCycle(self.model, self.cycle_config)
        self.receiver = PlanReceiver()
        self.start_over()
        self.time_reset = on_time_reset(self, self.start_over)
        self.cycles = 0
        self.zero_cycles = 0
        warn_discovery(self.get_logger(), os.environ)
        self.last_input_error = ""
        self.qos_problems: dict[str, str] = {}
        self.stamped_base = self.p["base_command"] == "twist_stamped"
        self.cmd_pub = self._publisher(TwistStamped if self.stamped_base else Twist, "cmd_vel")
        fmt = self.p["arm_command"]
        self.arm_pub = (self._publisher(JointState, ARM_JOINT_STATE_TOPIC)
                        if fmt in ("joint_state", "both") else None)
        self.arm_array_pub = (
            self._publisher(Float64MultiArray, ARM_ARRAY_TOPIC)
            if fmt in ("float64_array", "both") else None
        )
        self.desired_pub = self.create_publisher(PoseStamped, "mm/ee_pose_desired", 10)
        self.measured_pub = self.create_publisher(PoseStamped, "mm/ee_pose_measured", 10)
        self.status_pub = StatusPublisher(self, "mm/status")
        self.state_pub = self.create_publisher(Float64MultiArray, STATE_TOPIC, 10)
        self.last_s_star_pub = self.create_publisher(Float64MultiArray, LAST_S_STAR_TOPIC, LATCHED_QOS)
        self._subscription(Float64MultiArray, PLAN_TOPIC, self.on_plan, PLAN_QOS)
        self._subscription(JointState, "joint_states", self.on_joints, qos_profile_sensor_data)
        self._subscription(Odometry, "odom", self.on_odom, qos_profile_sensor_data)
        self._subscription(Float64MultiArray, "mm/perceptive_reference", self.on_reference, LATCHED_QOS)
        self.create_timer(1.0 / self.p["control_rate_hz"], self.on_timer)
        self.create_timer(self.p["status_period_s"], self.publish_status)

    def start_over(self) -> None:
        """The run's state as at start-up (a plan begun after a restart is kept): no estimate, no
        measurement, limiter at rest."""
        self.cycle.start_over()
        self.state = MeasuredState(self.arm_joints)
        self.receiver.forget_old_world(self.now_s())  # a plan of the world before the restart
        self.estimate: Estimate | None = None
        self.estimate_plan = math.nan  # plan_t0 of the plan the estimate belongs to
        # The last s* received for the plan held when it came (plan_t0, s*): the resume point a
        # restarted perceptive_reference reads. An estimate of another plan does not replace it: a
        # restarted estimator replays the plan history, old plans first, and once erased the word
        # about the plan under way with an s* of one of them (it then recomputed s* from the EE).
        self.word: tuple[float, float] = (math.nan, math.nan)

    @property
    def last(self) -> Command | None:
        """The last cycle's command (None before the first cycle)."""
        return self.cycle.last.command if self.cycle.last is not None else None

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------ QoS incompatibility (case 14)
    def _on_qos(self, topic: str, role: str, status) -> None:
        policy = getattr(status.last_policy_kind, "name", str(status.last_policy_kind))
        text = f"incompatible QoS on {topic} ({role}, policy {policy}, {status.total_count} endpoint(s))"
        self.qos_problems[topic] = text
        self.get_logger().error(text + ": those endpoints get no messages", throttle_duration_sec=1.0)

    def _publisher(self, msg_type, topic: str):
        resolved = self.resolve_topic_name(topic)  # namespace and remappings applied, as users see it
        events = PublisherEventCallbacks(incompatible_qos=lambda s, t=resolved: self._on_qos(t, "publisher", s))
        return self.create_publisher(msg_type, topic, 10, event_callbacks=events)

    def _subscription(self, msg_type, topic: str, callback, qos) -> None:
        resolved = self.resolve_topic_name(topic)
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda s, t=resolved: self._on_qos(t, "subscription", s))
        self.create_subscription(msg_type, topic, callback, qos, event_callbacks=events)

    def _input_error(self, text: str) -> None:
        self.last_input_error = text
        self.get_logger().error(text, throttle_duration_sec=1.0)

    # ---------------------------------------------------------------- inputs
    def on_plan(self, msg: Float64MultiArray) -> None:
        take_chunk(self.receiver, msg, self.now_s(), self.get_logger())

    def on_reference(self, msg: Float64MultiArray) -> None:
        try:
            fields, rows, _ = table_from_msg(msg)
            row = {k: float(v) for k, v in zip(fields, rows[-1])}
            reason = REASONS[int(row["reason"])]
            values = [row[k] for k in ("stamp", "s_star", "s_b", "s_a", "s_plan_end", "plan_t0")]
            if not all(math.isfinite(v) for v in values):
                raise MessageError("non-finite value")
        except (MessageError, KeyError, IndexError, ValueError) as error:
            self._input_error(f"perceptive_reference rejected: {error}")
            return
        self.estimate = Estimate(
            s_b=row["s_b"], s_a=row["s_a"], s_star=row["s_star"], reason=reason, s_end=row["s_plan_end"],
            t=row["stamp"], cost_b=0.0, cost_a=0.0,
        )
        self.estimate_plan = row["plan_t0"]
        if len(self.receiver.plan) and same_plan(self.receiver.plan, self.estimate_plan):
            self.word = (self.estimate_plan, self.estimate.s_star)

    def on_joints(self, msg: JointState) -> None:
        try:
            self.state.on_joint_states(msg, self.now_s())
        except MessageError as error:
            self._input_error(f"rejected: {error}")
            return
        if self.p["trigger"] == "state":
            self.cycle_once()

    def on_odom(self, msg: Odometry, info: Any) -> None:
        try:
            self.state.on_odom(msg, self.now_s(), received_on_clock(self, info))
        except MessageError as error:
            self._input_error(f"rejected: {error}")

    # ----------------------------------------------------------------- cycle
    def on_timer(self) -> None:
        now = self.now_s()
        self.state.tick(now)  # awake: a silence of /odom from now on is the driver's
        if self.p["trigger"] == "timer":
            self.cycle_once()
        elif self.cycle.t_last is None or now - self.cycle.t_last > self.p["measurement_timeout_s"]:
            self.publish_zero()  # no state is arriving: hold still, like a real driver's timeout

    def cycle_once(self) -> None:
        now = self.now_s()
        plan = self.receiver.plan
        if len(plan) and not self.state.plan_in_frame(plan_id(plan)):
            self.get_logger().warning("odometry restarted: holding still until a plan begun since then "
                                      "arrives", throttle_duration_sec=1.0)
            plan = Plan()  # made in the old odometry frame: nothing to track
        out = self.cycle.step(plan, self.estimate, self.estimate_plan, self.state.measurement(), now)
        if out is None:
            return
        plan.forget_unread(self.cycle.oldest_s(plan))
        self.cycles += 1
        if out.command.safe_stop:
            self.zero_cycles += 1
        if out.fault:
            self.get_logger().error(f"supervisor: {out.fault}: the robot brakes to zero and the plan ends",
                                    throttle_duration_sec=1.0)
        self.publish_command(out.command, now, self.state.measurement())
        fault = FAULTS.index(out.fault) + 1 if out.fault else 0
        self.state_pub.publish(table_msg(STATE_FIELDS, np.array(
            [[now, out.command.s_ref, plan_id(plan), fault, float(out.command.safe_stop)]])))

    # ---------------------------------------------------------------- output
    def publish_command(self, command: Command, now: float, measurement) -> None:
        self.publish_arm(command.qdot_arm, now)  # the fast subsystem first: lowest latency
        self.publish_base(float(command.v), float(command.omega))
        if not command.safe_stop:
            self.desired_pub.publish(pose_msg(command.p_ee_desired_in_world, command.quat_ee_desired_in_world,
                                              "odom", now))
        if measurement is not None:
            pose = self.model.ee_pose_in_world(measurement.base_pose, measurement.q_arm)
            self.measured_pub.publish(pose_msg(pose.translation, quat_from_matrix(pose.rotation), "odom", now))

    def publish_base(self, v: float, omega: float) -> None:
        """The base command, as Twist or TwistStamped (``base_command``) [m/s, rad/s]."""
        twist = Twist()
        twist.linear.x, twist.angular.z = v, omega
        if not self.stamped_base:
            self.cmd_pub.publish(twist)
            return
        msg = TwistStamped(twist=twist)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.model.params.base_link
        self.cmd_pub.publish(msg)

    def publish_arm(self, qdot: np.ndarray, now: float) -> None:
        if self.arm_pub is not None:
            self.arm_pub.publish(joint_velocity_msg(self.arm_joints, qdot, now))
        if self.arm_array_pub is not None:
            self.arm_array_pub.publish(Float64MultiArray(data=[float(v) for v in qdot]))

    def publish_zero(self) -> None:
        self.cycle.hold_still()
        # The order of every cycle (publish_command): the arm command, which carries the stamp,
        # then the base's, which does not; a reader pairs each twist with the stamp before it.
        self.publish_arm(np.zeros(len(self.arm_joints)), self.now_s())
        self.publish_base(0.0, 0.0)

    def publish_status(self) -> None:
        command = self.last
        out = self.cycle.last
        limit_joints = ",".join(self.arm_joints[i] for i in out.limit_joints) if out is not None else ""
        singularity = out.singularity if out is not None else "ok"
        condition = out.condition if out is not None else math.nan
        status = DiagnosticStatus(name="mm/coordination_controller", hardware_id="mm")
        if command is None:
            status.level, status.message = DiagnosticStatus.WARN, "no cycle yet: waiting for /joint_states"
        else:
            status.level = DiagnosticStatus.WARN if command.safe_stop else DiagnosticStatus.OK
            status.message = command.status
        if self.qos_problems:
            status.level = DiagnosticStatus.ERROR
            status.message = "; ".join(self.qos_problems.values())
        values = {"method": self.p["method"], "cycles": str(self.cycles), "zero_cycles": str(self.zero_cycles),
                  "plan_samples": str(self.receiver.plan.end_index),
                  "joint_limit": limit_joints, "singularity": singularity,
                  "condition_number": f"{condition:.1f}", "last_input_error": self.last_input_error,
                  "qos_incompatible": "; ".join(self.qos_problems.values())}
        if command is not None:
            values.update(s_ref=f"{command.s_ref:.4f}", v=f"{command.v:.4f}", omega=f"{command.omega:.4f}",
                          saturated=str(command.saturated).lower(), status=command.status)
        if self.estimate is not None:  # for people; the resume point travels on LAST_S_STAR_TOPIC
            values.update(s_star=f"{self.estimate.s_star:.4f}", waiting_reason=self.estimate.reason)
        values["plan_t0"] = repr(float(plan_id(self.receiver.plan)))
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)
        word_plan, word_s_star = self.word
        self.last_s_star_pub.publish(table_msg(LAST_S_STAR_FIELDS, np.array([[
            self.now_s(), float(word_s_star), float(word_plan), float(plan_id(self.receiver.plan)),
            float(self.receiver.plan.end_index)]])))


def main(args: list[str] | None = None) -> int:
    # On exit, leave the robot commanded still.
    return spin_node(CoordinationControllerNode, args, on_exit=lambda node: node.publish_zero())


if __name__ == "__main__":
    sys.exit(main())
