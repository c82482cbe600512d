"""``spaceball_teleop``: ``/spacenav/joy`` (sensor_msgs/Joy) -> ``/mm/ee_twist_desired`` (TwistStamped).

A thin adapter over :class:`mm_coordination.teleop.TeleopFilter`. Joy messages are taken on a
best-effort, depth-1 subscription (a 1 kHz flood is dropped by the middleware, never queued) and fed
to the filter with their receipt time on the node clock (``use_sim_time`` honoured). A timer
publishes the filter's output at ``rate_hz``: zero twists are repeated, not sent once, while the
deadman is released, the input is stale or bad, or more than one node publishes on the Joy topic.
With each twist, ``/mm/teleop/active`` (std_msgs/Bool) says whether it follows the puck; false
ends the motion plan at the robot (an operator stop, see mm_coordination.operator).
A diagnostic_msgs/DiagnosticArray on ``/mm/teleop/status`` reports the state and the counters.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Joy
from std_msgs.msg import Bool

from mm_coordination.nodes.diagnostics import StatusPublisher
from mm_coordination.nodes.lifecycle import on_time_reset, spin_node
from mm_coordination.teleop import TeleopConfig, TeleopFilter

JOY_TOPIC = "spacenav/joy"
TWIST_TOPIC = "mm/ee_twist_desired"
STATUS_TOPIC = "mm/teleop/status"
ACTIVE_TOPIC = "mm/teleop/active"

_DEFAULTS = TeleopConfig()


def _float_range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


# name -> (default, description, range or None); TeleopConfig fields keep their names.
PARAMETERS: dict[str, tuple[Any, str, Any]] = {
    "rate_hz": (50.0, "output rate of the twist [Hz]", _float_range(1.0, 1000.0)),
    "status_rate_hz": (2.0, "rate of the diagnostic status [Hz]", _float_range(0.1, 100.0)),
    "refuse_multiple_publishers": (True, "zero output while more than one node publishes Joy", None),
    "axis_map": (list(_DEFAULTS.axis_map), "Joy axis index per output axis [vx vy vz wx wy wz]", None),
    "axis_signs": ([float(s) for s in _DEFAULTS.axis_signs], "+1 or -1 per output axis", None),
    "axis_gains": ([float(g) for g in _DEFAULTS.axis_gains], "per-axis fraction of the cap, 0-1", None),
    "full_deflection": (_DEFAULTS.full_deflection, "raw Joy value for full speed [Joy units]", _float_range(0.01, 2.0)),
    "deadband": (_DEFAULTS.deadband, "raw Joy magnitude read as zero [Joy units]", _float_range(0.0, 1.0)),
    "max_linear_mps": (_DEFAULTS.max_linear_mps, "linear speed at full deflection and cap [m/s]", _float_range(0.001, 2.0)),
    "max_angular_radps": (_DEFAULTS.max_angular_radps, "angular speed at full deflection and cap [rad/s]", _float_range(0.001, 3.0)),
    "frame": (_DEFAULTS.frame, "frame of the twist: odom (world) or ee_link (tool)", None),
    "dominant_axis": (_DEFAULTS.dominant_axis, "keep only the most deflected axis", None),
    "lowpass_time_constant_s": (_DEFAULTS.lowpass_time_constant_s, "low-pass time constant, 0 = off [s]", _float_range(0.0, 2.0)),
    "max_linear_accel_mps2": (_DEFAULTS.max_linear_accel_mps2, "linear slew-rate limit [m/s^2]", _float_range(0.001, 20.0)),
    "max_angular_accel_radps2": (_DEFAULTS.max_angular_accel_radps2, "angular slew-rate limit [rad/s^2]", _float_range(0.001, 50.0)),
    "deadman": (_DEFAULTS.deadman, "deadman policy: none | hold | toggle", None),
    "deadman_button": (_DEFAULTS.deadman_button, "button index of the deadman", [IntegerRange(from_value=0, to_value=31, step=1)]),
    "stale_timeout_s": (_DEFAULTS.stale_timeout_s, "no Joy for this long gives zero [s]", _float_range(0.01, 10.0)),
}
_CONFIG_FIELDS = {f.name for f in dataclasses.fields(TeleopConfig)}


def _descriptor(name: str, description: str, value_range: Any) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(name=name, description=description)
    if value_range and isinstance(value_range[0], FloatingPointRange):
        descriptor.floating_point_range = value_range
    elif value_range and isinstance(value_range[0], IntegerRange):
        descriptor.integer_range = value_range
    return descriptor


def config_from_values(values: dict[str, Any]) -> TeleopConfig:
    """Build a validated :class:`TeleopConfig` from parameter values (extra keys ignored).

    Raises:
        ValueError: a value is invalid.
    """
    kwargs = {k: v for k, v in values.items() if k in _CONFIG_FIELDS}
    for name in ("axis_map", "axis_signs", "axis_gains"):
        kwargs[name] = tuple(kwargs[name])
    return TeleopConfig(**kwargs)


class SpaceballTeleop(Node):
    """The spaceball teleop node."""

    def __init__(self) -> None:
        super().__init__("spaceball_teleop")
        for name, (default, description, value_range) in PARAMETERS.items():
            self.declare_parameter(name, default, _descriptor(name, description, value_range))
        self._values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self._filter = TeleopFilter(config_from_values(self._values))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # A restart of sim time leaves the filter's receipt times in the future: start from zero.
        self._time_reset = on_time_reset(self, self._start_over)

        self._processed = 0
        self._lost = 0
        self._published = 0
        self._multiple_publishers = False
        self._last_reason = "no input yet"
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
        events = SubscriptionEventCallbacks(message_lost=self._on_message_lost)
        self._sub = self.create_subscription(Joy, JOY_TOPIC, self._on_joy, qos, event_callbacks=events)
        self._twist_pub = self.create_publisher(TwistStamped, TWIST_TOPIC, 10)
        self._active_pub = self.create_publisher(Bool, ACTIVE_TOPIC, 10)
        self._status_pub = StatusPublisher(self, STATUS_TOPIC)
        self._timer = self.create_timer(1.0 / self._values["rate_hz"], self._on_timer)
        self._status_timer = self.create_timer(1.0 / self._values["status_rate_hz"], self._publish_status)
        self.get_logger().info(
            f"spaceball_teleop: {self._sub.topic_name} -> {TWIST_TOPIC} at {self._values['rate_hz']} Hz, "
            f"deadman={self._values['deadman']}, frame={self._values['frame']}"
        )

    # ------------------------------------------------------------- parameters
    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        for param in parameters:
            if param.name in values:
                values[param.name] = param.value
        try:
            config = config_from_values(values)
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._values = values
        self._filter = TeleopFilter(config)  # a new filter starts from zero: safe
        names = {p.name for p in parameters}
        if "rate_hz" in names:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / values["rate_hz"], self._on_timer)
        if "status_rate_hz" in names:
            self._status_timer.cancel()
            self.destroy_timer(self._status_timer)
            self._status_timer = self.create_timer(1.0 / values["status_rate_hz"], self._publish_status)
        return SetParametersResult(successful=True)

    def _start_over(self) -> None:
        self._filter = TeleopFilter(config_from_values(self._values))

    # -------------------------------------------------------------- callbacks
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_message_lost(self, status: Any) -> None:
        self._lost = int(status.total_count)

    def _on_joy(self, msg: Joy) -> None:
        self._processed += 1
        out = self._filter.update(msg.axes, msg.buttons, self._now_s())
        if out.reason and out.reason != self._last_reason and "deadman" not in out.reason:
            self.get_logger().error(f"Joy input rejected: {out.reason}", throttle_duration_sec=1.0)
        self._last_reason = out.reason

    def _on_timer(self) -> None:
        now = self.get_clock().now()
        out = self._filter.tick(now.nanoseconds * 1e-9)
        if self._values["refuse_multiple_publishers"]:
            self._multiple_publishers = self.count_publishers(self._sub.topic_name) > 1
        msg = TwistStamped()
        msg.header.stamp = now.to_msg()
        msg.header.frame_id = out.frame_id
        if not self._multiple_publishers:
            lin, ang = msg.twist.linear, msg.twist.angular
            lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = (float(v) for v in out.twist)
        else:
            self.get_logger().warning(
                f"more than one publisher on {self._sub.topic_name}: motion refused", throttle_duration_sec=1.0
            )
        self._twist_pub.publish(msg)
        # Whether the output follows the puck: false while stopped (deadman, stale, rejected input)
        self._active_pub.publish(Bool(data=out.reason == "" and not self._multiple_publishers))
        self._published += 1

    def _publish_status(self) -> None:
        out = self._filter.output
        status = DiagnosticStatus(name="spaceball_teleop", hardware_id="spacenav")
        if self._multiple_publishers:
            status.level, status.message = DiagnosticStatus.ERROR, f"more than one publisher on {self._sub.topic_name}"
        elif out.reason == "":
            status.level, status.message = DiagnosticStatus.OK, "following the spaceball"
        elif "deadman" in out.reason or out.reason in ("no input yet", "stale input") or "unplugged" in out.reason:
            status.level, status.message = DiagnosticStatus.WARN, out.reason
        else:
            status.level, status.message = DiagnosticStatus.ERROR, out.reason
        values = {
            "processed": self._processed,
            "rejected": self._filter.rejected,
            "lost_by_middleware": self._lost,
            "published": self._published,
            "enabled": out.enabled,
            "fresh": out.fresh,
            "frame": out.frame_id,
            "twist": " ".join(f"{v:.4f}" for v in out.twist),
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(array)


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run mm_coordination spaceball_teleop``."""
    return spin_node(SpaceballTeleop, args)


if __name__ == "__main__":
    sys.exit(main())
