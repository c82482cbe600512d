"""robot_view node: the robot for RViz and Foxglove while the graph runs.

Publishes ``robot_description`` (std_msgs/String, the URDF, reliable + transient local, as
robot_state_publisher does) and, at ``rate_hz``, ``mm/markers`` (visualization_msgs/MarkerArray in
``odom``, so no TF is needed): the plan's EE path (``mm/plan``), the EE trail (FK of the measured
``joint_states`` and ``odom``) and the base footprint. The path drawn is the plan's last
``plan_drawn_m`` of s, so a shift-long session is drawn at a constant cost. The stand-in publishes its obstacles itself
(``sim/obstacles``). Its status goes to ``mm/robot_view/status`` and ``/diagnostics``.

Live TF is not published: tf2_msgs has no pip wheel; the analysed copy of a bag has ``/tf``
(:mod:`mm_bringup.bagview`).
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from mm_bringup.bagview import _thin, footprint_points, line_marker
from mm_bringup.robot_geometry import RobotGeometry
from mm_coordination.nodes.convert import MessageError
from mm_coordination.nodes.diagnostics import StatusPublisher
from mm_coordination.nodes.lifecycle import on_time_reset, spin_node
from mm_coordination.nodes.params import ParamSpec, declare_parameters
from mm_coordination.nodes.plan_wire import PLAN_QOS, PLAN_TOPIC, PlanReceiver, take_chunk
from mm_coordination.nodes.state import MeasuredState
from mm_coordination.plan import SL_P_EE_W

DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
MARKERS_TOPIC = "mm/markers"

PARAMS = [
    ParamSpec("rate_hz", 5.0, "marker rate [Hz]", 0.1, 50.0, read_only=True),
    ParamSpec("trail_step_m", 0.003, "EE trail point spacing [m]", 0.0001, 1.0, read_only=True),
    ParamSpec("trail_points", 5000, "EE trail length [points]; older points are dropped", 10, 1000000,
              read_only=True),
    ParamSpec("plan_drawn_m", 5.0, "length of the plan's path drawn, back from its end [m of s]; older "
              "rows are dropped (the bag keeps them)", 0.1, 1000.0, read_only=True),
]


class RobotViewNode(Node):
    """robot_description and the live markers."""

    def __init__(self) -> None:
        super().__init__("robot_view")
        self.p = declare_parameters(self, PARAMS)
        self.geometry = RobotGeometry()
        from mm_coordination.model import WholeBodyModel

        self.model = WholeBodyModel()
        self.footprint = self.geometry.footprint()
        self.receiver = PlanReceiver()
        self.start_over()
        self.time_reset = on_time_reset(self, self.start_over)
        self.description_pub = self.create_publisher(String, "robot_description", DESCRIPTION_QOS)
        self.description_pub.publish(String(data=self.geometry.urdf_text))
        self.markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, 10)
        self.status_pub = StatusPublisher(self, "mm/robot_view/status")
        self.create_subscription(Float64MultiArray, PLAN_TOPIC, self.on_plan, PLAN_QOS)
        self.create_subscription(JointState, "joint_states", self.on_joints, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", self.on_odom, qos_profile_sensor_data)
        self.create_timer(1.0 / self.p["rate_hz"], self.on_timer)
        self.create_timer(1.0, self.publish_status)

    def start_over(self) -> None:
        """A restarted world (the clock ran backwards): no trail, no plan from before."""
        self.state = MeasuredState(self.model.params.arm_joints)
        self.receiver.forget_old_world(self.now_s())
        self.trail: list[np.ndarray] = []
        self.published = 0

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_plan(self, msg: Float64MultiArray) -> None:
        take_chunk(self.receiver, msg, self.now_s(), self.get_logger())

    def on_joints(self, msg: JointState) -> None:
        try:
            self.state.on_joint_states(msg, self.now_s())
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    def on_odom(self, msg: Odometry) -> None:
        try:
            self.state.on_odom(msg, self.now_s())
        except MessageError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)

    def on_timer(self) -> None:
        measurement = self.state.measurement()
        stamp_ns = self.get_clock().now().nanoseconds
        markers = []
        plan = self.receiver.plan
        drawn_from = plan.s_end - self.p["plan_drawn_m"]
        plan.forget_before(drawn_from)
        if len(plan):
            first = max(int(plan.s.searchsorted(drawn_from, side="right")) - 1, 0)
            markers.append(line_marker("plan ee path", _thin(plan.rows[first:, SL_P_EE_W], 0.002),
                                       (0.1, 0.1, 0.1, 0.7), 0.006, stamp_ns))
        if measurement is not None:
            ee = self.model.ee_pose_in_world(measurement.base_pose, measurement.q_arm).translation
            if not self.trail or np.linalg.norm(ee - self.trail[-1]) >= self.p["trail_step_m"]:
                self.trail.append(np.array(ee))
                del self.trail[:-self.p["trail_points"]]
            markers.append(line_marker("ee trail", np.array(self.trail), (0.1, 0.4, 0.9, 1.0), 0.008, stamp_ns))
            markers.append(line_marker("base footprint", footprint_points(self.footprint, measurement.base_pose),
                                       (0.9, 0.5, 0.1, 1.0), 0.02, stamp_ns))
        if markers:
            self.markers_pub.publish(MarkerArray(markers=markers))
            self.published += 1

    def publish_status(self) -> None:
        ready = self.state.measurement() is not None
        status = DiagnosticStatus(name="mm/robot_view", hardware_id="mm",
                                  level=DiagnosticStatus.OK if ready else DiagnosticStatus.WARN,
                                  message="drawing" if ready else "waiting for joint_states and odom")
        status.values = [KeyValue(key="plan_samples", value=str(self.receiver.plan.end_index)),
                         KeyValue(key="trail_points", value=str(len(self.trail))),
                         KeyValue(key="marker_arrays", value=str(self.published))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(RobotViewNode, args)


if __name__ == "__main__":
    sys.exit(main())
