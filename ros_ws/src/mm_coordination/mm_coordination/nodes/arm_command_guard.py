"""arm_command_guard node: a command timeout in front of ros2_control's forward command controller.

ros2_control's ``joint_group_velocity_controller`` (forward_command_controller) applies the last
``~/commands`` it received until another arrives: it has no command timeout. A controller that
dies or hangs mid-motion would leave the arm moving. This node sits between the coordination
controller (``arm_command: float64_array``, its ``joint_group_velocity_controller/commands``
remapped to ``in_topic``) and the real controller (``out_topic``): it forwards every valid command
at once and sends zeros

- when no command came for ``timeout_s`` (a hung or dead controller: the arm stops within
  ``timeout_s`` + one guard period, 0.1 s + 0.01 s by default), repeated at ``rate_hz`` until
  commands return;
- when a command is malformed (not ``joints`` finite values) or more than one node publishes on
  ``in_topic``;
- when this node stops (SIGINT/SIGTERM).

What it cannot cover: this node itself killed with SIGKILL (or its host losing power) leaves the
last command applied; a real arm needs its hardware interface's own timeout or an e-stop for that
(docs/safety.md).
"""

from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from mm_coordination.nodes.diagnostics import StatusPublisher
from mm_coordination.nodes.lifecycle import spin_node
from mm_coordination.nodes.params import ParamSpec, declare_parameters

PARAMS = [
    ParamSpec("in_topic", "mm/arm_command", "the coordination controller's arm command (Float64MultiArray)",
              read_only=True),
    ParamSpec("out_topic", "joint_group_velocity_controller/commands", "the forward command "
              "controller's ~/commands", read_only=True),
    ParamSpec("joints", 7, "values per command [-]", 1, 100, read_only=True),
    ParamSpec("timeout_s", 0.1, "no command for this long sends zeros [s]", 0.005, 5.0, read_only=True),
    ParamSpec("rate_hz", 100.0, "check (and zero repeat) rate [Hz]", 1.0, 1000.0, read_only=True),
]


class ArmCommandGuard(Node):
    """Forwards arm commands; zeros when they stop, go bad or come from two nodes."""

    def __init__(self) -> None:
        super().__init__("arm_command_guard")
        self.p = declare_parameters(self, PARAMS)
        self.zero = Float64MultiArray(data=[0.0] * self.p["joints"])
        self.last_s: float | None = None
        self.forwarded = 0
        self.zeros = 0
        self.reason = "no command yet"
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)  # newest only: never a backlog
        self.out = self.create_publisher(Float64MultiArray, self.p["out_topic"], 10)
        self.sub = self.create_subscription(Float64MultiArray, self.p["in_topic"], self.on_command, qos)
        self.status_pub = StatusPublisher(self, "mm/arm_command_guard/status")
        self.create_timer(1.0 / self.p["rate_hz"], self.on_timer)
        self.create_timer(0.5, self.publish_status)

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_zero(self, reason: str) -> None:
        if reason != self.reason:
            self.get_logger().warning(f"arm commands zeroed: {reason}")
        self.reason = reason
        self.out.publish(self.zero)
        self.zeros += 1

    def on_command(self, msg: Float64MultiArray) -> None:
        if self.count_publishers(self.sub.topic_name) > 1:
            self.publish_zero(f"more than one publisher on {self.sub.topic_name}")
            return
        values = list(msg.data)
        if len(values) != self.p["joints"] or not all(math.isfinite(v) for v in values):
            self.publish_zero(f"malformed command ({len(values)} values, need {self.p['joints']} finite)")
            self.last_s = None
            return
        self.last_s = self.now_s()
        self.reason = ""
        self.out.publish(msg)
        self.forwarded += 1

    def on_timer(self) -> None:
        if self.last_s is None:
            if self.forwarded:  # zeros after a bad command until a good one arrives
                self.publish_zero(self.reason or "no command")
            return
        if self.now_s() - self.last_s > self.p["timeout_s"]:
            self.publish_zero(f"no command for {self.p['timeout_s']:.3f} s")

    def publish_status(self) -> None:
        status = DiagnosticStatus(name="mm/arm_command_guard", hardware_id="mm",
                                  level=DiagnosticStatus.OK if not self.reason else DiagnosticStatus.WARN,
                                  message=self.reason or "forwarding")
        status.values = [KeyValue(key="forwarded", value=str(self.forwarded)),
                         KeyValue(key="zeros", value=str(self.zeros)),
                         KeyValue(key="out_topic", value=self.out.topic_name)]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(ArmCommandGuard, args, on_exit=lambda node: node.out.publish(node.zero))


if __name__ == "__main__":
    sys.exit(main())
