"""Joy player node: publishes ``/spacenav/joy`` (sensor_msgs/Joy) from a profile or a file.

The way experiments and tests drive the graph through the same path as a real spaceball.

Parameters (``ros2 run mm_bringup joy_player --ros-args -p profile:=straight_line ...``):

- ``profile`` (string, ``straight_line``): a named profile of :mod:`mm_bringup.joy_profiles`.
- ``profile_params`` (string, ``{}``): its parameters as a YAML/JSON mapping, e.g.
  ``"{axis: 1, level: 0.5, duration: 8.0}"``.
- ``file`` (string, empty): a CSV/YAML profile or a bag directory; overrides ``profile``.
- ``rate_hz`` (double, 50 Hz, [1, 1000]): publish rate.
- ``deadman_button`` (int, -1 = none, [−1, 1]): this button reads pressed in every message.
- ``on_end`` (string, ``stop``): ``stop`` publishes nothing after the profile (like an unplugged
  driver); ``zeros`` keeps publishing a still puck.
- ``frame_id`` (string, empty): header frame id.
- ``use_sim_time``: when true, the profile runs in ROS time from ``/clock`` (a stand-in faster
  than real time plays it faster); time 0 of the profile is the first timer tick.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from mm_bringup.joy_profiles import N_BUTTONS, JoyProfile, JoyProfileError, load_profile_file, make_profile

__all__ = ["JoyPlayerConfig", "JoyPlayerNode", "main"]

ON_END = ("stop", "zeros")


@dataclass(frozen=True)
class JoyPlayerConfig:
    """Player settings (validated).

    Attributes:
        profile: Named profile.
        profile_params: Parameters of the named profile.
        file: Profile file; overrides ``profile`` when not empty.
        rate_hz: Publish rate [Hz].
        deadman_button: Button index forced pressed, or -1.
        on_end: ``stop`` or ``zeros``.
        frame_id: Header frame id.
    """

    profile: str = "straight_line"
    profile_params: tuple[tuple[str, object], ...] = ()
    file: str = ""
    rate_hz: float = 50.0
    deadman_button: int = -1
    on_end: str = "stop"
    frame_id: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 1000.0):
            raise JoyProfileError(f"joy_player: rate_hz {self.rate_hz} outside [1, 1000] Hz")
        if not -1 <= self.deadman_button < N_BUTTONS:
            raise JoyProfileError(f"joy_player: deadman_button {self.deadman_button} outside [-1, {N_BUTTONS - 1}]")
        if self.on_end not in ON_END:
            raise JoyProfileError(f"joy_player: on_end {self.on_end!r} must be one of {ON_END}")

    def build_profile(self) -> JoyProfile:
        """The profile to play."""
        if self.file:
            return load_profile_file(Path(self.file))
        return make_profile(self.profile, **dict(self.profile_params))


def parse_profile_params(text: str) -> tuple[tuple[str, object], ...]:
    """Parse the ``profile_params`` parameter (a YAML mapping)."""
    try:
        data = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as error:
        raise JoyProfileError(f"joy_player: profile_params is not YAML: {error}") from error
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise JoyProfileError(f"joy_player: profile_params must be a mapping, got {text!r}")
    return tuple(sorted((str(k), v) for k, v in data.items()))


def _node_class():  # noqa: ANN202 - defined lazily so importing this module needs no rclpy
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
    from rclpy.node import Node
    from sensor_msgs.msg import Joy

    class JoyPlayerNode(Node):
        """Publishes the profile on ``/spacenav/joy``; parameters are read once at start."""

        def __init__(self, **kwargs: object) -> None:
            super().__init__("joy_player", **kwargs)
            self.declare_parameter("profile", "straight_line", ParameterDescriptor(description="named profile"))
            self.declare_parameter("profile_params", "{}", ParameterDescriptor(description="YAML mapping"))
            self.declare_parameter("file", "", ParameterDescriptor(description="CSV/YAML/bag profile"))
            self.declare_parameter("rate_hz", 50.0, ParameterDescriptor(
                description="publish rate [Hz]",
                floating_point_range=[FloatingPointRange(from_value=1.0, to_value=1000.0, step=0.0)]))
            self.declare_parameter("deadman_button", -1, ParameterDescriptor(
                description="button held pressed (-1: none)",
                integer_range=[IntegerRange(from_value=-1, to_value=N_BUTTONS - 1, step=1)]))
            self.declare_parameter("on_end", "stop", ParameterDescriptor(description="stop | zeros"))
            self.declare_parameter("frame_id", "", ParameterDescriptor(description="header frame id"))
            p = {name: self.get_parameter(name).value for name in
                 ("profile", "profile_params", "file", "rate_hz", "deadman_button", "on_end", "frame_id")}
            self.config = JoyPlayerConfig(
                profile=p["profile"], profile_params=parse_profile_params(p["profile_params"]),
                file=p["file"], rate_hz=float(p["rate_hz"]), deadman_button=int(p["deadman_button"]),
                on_end=p["on_end"], frame_id=p["frame_id"])
            self.profile = self.config.build_profile()
            self.add_on_set_parameters_callback(self._refuse_changes)
            self.published = 0
            self.finished = False
            self._t0_ns: int | None = None
            self._pub = self.create_publisher(Joy, "spacenav/joy", 10)
            self._timer = self.create_timer(1.0 / self.config.rate_hz, self._tick)
            source = self.config.file or f"{self.config.profile} {dict(self.config.profile_params)}"
            self.get_logger().info(
                f"playing {source} ({self.profile.duration:.2f} s) at {self.config.rate_hz:g} Hz"
                f"{' on sim time' if self.get_parameter('use_sim_time').value else ''}")

        def _refuse_changes(self, params: list) -> SetParametersResult:
            names = [p.name for p in params if p.name != "use_sim_time"]
            if names:
                return SetParametersResult(successful=False, reason=f"{names} are read at start only")
            return SetParametersResult(successful=True)

        def _tick(self) -> None:
            now = self.get_clock().now()
            if self._t0_ns is None:
                self._t0_ns = now.nanoseconds
            t = (now.nanoseconds - self._t0_ns) * 1e-9
            if t > self.profile.duration:
                if not self.finished:
                    self.finished = True
                    self.get_logger().info(f"profile ended after {self.published} messages ({self.config.on_end})")
                if self.config.on_end == "stop":
                    self._timer.cancel()
                    return
            sample = self.profile.sample(t)
            buttons = list(sample.buttons)
            if self.config.deadman_button >= 0:
                buttons[self.config.deadman_button] = 1
            msg = Joy()
            msg.header.stamp = now.to_msg()
            msg.header.frame_id = self.config.frame_id
            msg.axes = [float(a) for a in sample.axes]
            msg.buttons = buttons
            self._pub.publish(msg)
            self.published += 1

    return JoyPlayerNode


def __getattr__(name: str) -> object:
    if name == "JoyPlayerNode":
        return _node_class()
    raise AttributeError(name)


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``joy_player`` executable."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = _node_class()()
        rclpy.spin(node)
    except JoyProfileError as error:
        print(f"joy_player: {error}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
