"""``pybullet_sim``: the rclpy adapter that makes the PyBullet backend look like the real robot.

Subscribes ``cmd_vel`` (Twist, or TwistStamped with ``base_command: twist_stamped``),
``arm/joint_velocity_command`` (JointState, velocities by name) and
``joint_group_velocity_controller/commands`` (Float64MultiArray, arm joint order, as ros2_control's
forward command controller); publishes ``joint_states``, ``odom`` (wheel odometry),
``ground_truth/odom``, ``clock``, ``sim/status`` and ``/diagnostics`` (DiagnosticArray) and
``sim/obstacles`` (visualization_msgs/MarkerArray in ``odom``, latched); serves ``sim/block_base``
and ``sim/block_arm`` (SetBool). Names are relative: under ``-r __ns:=/robot1`` they all move into
the namespace (``clock`` too: a namespaced stand-in drives its own robot's sim time, and the
launcher remaps its nodes' ``/clock`` onto it).

Time: this node drives sim time. A wall-clock timer steps the physics so that sim time advances at
``real_time_factor`` x wall time (0 = as fast as possible), publishing ``/clock`` every
``clock_period_s`` of sim time. Command watchdogs run in sim time: a command older than its timeout
becomes zero. Bad commands (NaN/inf, wrong names or counts) are rejected with a throttled error and
the robot holds (zero command). If a physics step raises or hangs (a watchdog thread notices),
the stand-in latches a fault: all commands zero, no automatic resume, ``/sim/status`` says ERROR.

Like a careful driver, it refuses motion while more than one node publishes on a command topic
(the base while ``/cmd_vel`` has two publishers, the arm while an arm command topic has), reports
and reports incompatible QoS offered to its subscriptions (see docs/safety.md).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool
from visualization_msgs.msg import Marker, MarkerArray

from mm_description import robot_params
from mm_sim_bridge.backend import SimBackendError, SimState
from mm_sim_bridge.events import EventSchedule, EventScheduleError
from mm_sim_bridge.params import PARAMETERS, SimParam, sim_config_from_params


def _descriptor(p: SimParam) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=True)
    if p.low is not None and p.high is not None:
        if isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                         to_value=float(p.high), step=0.0)]
        elif isinstance(p.default, int) and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=1)]
    return d


def _stamp(time_s: float) -> TimeMsg:
    sec = int(math.floor(time_s))
    return TimeMsg(sec=sec, nanosec=min(int(round((time_s - sec) * 1e9)), 999_999_999))


class PyBulletSimNode(Node):
    """The hardware stand-in node."""

    def __init__(self) -> None:
        super().__init__("pybullet_sim")
        for p in PARAMETERS:
            self.declare_parameter(p.name, p.default, _descriptor(p))
        # This node publishes /clock; it must not wait for one itself.
        if not self.has_parameter("use_sim_time"):
            self.declare_parameter("use_sim_time", False)
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, False)])
        v = {p.name: self.get_parameter(p.name).value for p in PARAMETERS}
        self.params = robot_params()
        self.config = sim_config_from_params(v)
        self.rtf = float(v["real_time_factor"])
        self.state_period_s = 1.0 / float(v["state_rate_hz"])
        self.clock_period_s = float(v["clock_period_s"])
        self.base_timeout_s = float(v["base_cmd_timeout_s"])
        self.arm_timeout_s = float(v["arm_cmd_timeout_s"])
        self.hang_timeout_s = float(v["step_hang_timeout_s"])
        self.start_subscribers = int(v["start_clock_subscribers"])
        self.start_wait_timeout_s = float(v["start_wait_timeout_s"])
        self._next_held_clock_wall = 0.0
        self._max_tick_sim_s = min(0.05, 0.5 * self.arm_timeout_s, 0.5 * self.base_timeout_s)
        self.fault_injection = str(v["fault_injection"])
        self.fault_at_s = float(v["fault_at_s"])
        self.fault_hang_s = float(v["fault_hang_s"])
        if str(v["base_command"]) not in ("twist", "twist_stamped"):
            raise ValueError(f"base_command must be 'twist' or 'twist_stamped', got {v['base_command']!r}")
        if self.fault_injection not in ("", "raise", "hang"):
            raise ValueError(f"fault_injection must be '', 'raise' or 'hang', got {self.fault_injection!r}")
        schedule = EventSchedule()
        if v["event_schedule_file"]:
            schedule = EventSchedule.from_yaml(v["event_schedule_file"])
        q0 = [float(x) for x in v["initial_arm_q"]]

        from mm_sim_bridge.pybullet_backend import PyBulletBackend

        self.backend = PyBulletBackend(self.config, self.params, schedule)
        self.backend.reset((float(v["initial_x_m"]), float(v["initial_y_m"]),
                            float(v["initial_yaw_rad"])), q0)

        self.arm_names = list(self.params.arm_joints)
        self.joint_names = list(self.params.wheel_joints) + self.arm_names
        self.fault: str = ""
        self.rejected = 0
        self._base_cmd = (0.0, 0.0)
        self._arm_cmd = np.zeros(7)
        self._base_cmd_time = -math.inf
        self._arm_cmd_time = -math.inf
        self._next_state_s = 0.0
        self._next_clock_s = 0.0
        self._lock = threading.Lock()
        self._step_started_wall: float | None = None

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_joints = self.create_publisher(JointState, "joint_states", qos)
        self.pub_odom = self.create_publisher(Odometry, "odom", qos)
        self.pub_truth = self.create_publisher(Odometry, "ground_truth/odom", qos)
        self.pub_clock = self.create_publisher(Clock, "clock", qos)
        self.pub_status = self.create_publisher(DiagnosticArray, "sim/status", qos)
        # The aggregator's convention: every node's status also on the absolute /diagnostics.
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_obstacles = self.create_publisher(MarkerArray, "sim/obstacles", latched)
        self._obstacle_markers: set[str] = set()
        # Commands keep only the newest message: a backlog of old commands must never refresh
        # the watchdog (or replay stale motion) after the executor was busy stepping physics.
        cmd_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        self.publisher_problems: dict[str, str] = {}
        self.qos_problems: dict[str, str] = {}
        # Relative names: `-r __ns:=/robot1` moves every topic of this robot into its namespace.
        base_type = TwistStamped if str(v["base_command"]) == "twist_stamped" else Twist
        self.command_subs = []
        for msg_type, topic, callback in ((base_type, "cmd_vel", self._on_cmd_vel),
                                          (JointState, "arm/joint_velocity_command", self._on_arm_js),
                                          (Float64MultiArray, "joint_group_velocity_controller/commands",
                                           self._on_arm_array)):
            events = SubscriptionEventCallbacks(
                incompatible_qos=lambda status, t=self.resolve_topic_name(topic): self._on_incompatible_qos(
                    t, status))
            self.command_subs.append(
                self.create_subscription(msg_type, topic, callback, cmd_qos, event_callbacks=events))
        self.base_topic = self.command_subs[0].topic_name  # resolved: namespace and remappings applied
        self.arm_topics = tuple(sub.topic_name for sub in self.command_subs[1:])
        self.create_service(SetBool, "sim/block_base", self._on_block_base)
        self.create_service(SetBool, "sim/block_arm", self._on_block_arm)

        self._wall_t0 = time.monotonic()
        self._sim_t0 = self.backend.time_s
        self._obstacles_published = self._obstacles_now()
        self._publish_clock()
        self._publish_state(self.backend.state())
        self.create_timer(float(v["tick_period_s"]), self._tick)
        self.create_timer(1.0 / float(v["status_rate_hz"]), self._publish_status)
        self.create_timer(0.1, self._check_publishers)  # wall time: the graph check, 10 Hz
        self._watchdog_stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch_steps, daemon=True)
        self._watchdog.start()
        self.get_logger().info(
            f"pybullet_sim up: physics {self.config.physics_rate_hz:.0f} Hz, real-time factor "
            f"{self.rtf:g}, {len(schedule.events)} scheduled events")

    # ------------------------------------------------------------ commands
    def _reject(self, what: str) -> None:
        self.rejected += 1
        self.get_logger().error(f"rejected {what}; holding (zero command)",
                                throttle_duration_sec=1.0)

    def _on_cmd_vel(self, msg: Twist | TwistStamped) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = float(twist.linear.x), float(twist.angular.z)
        now = self.backend.time_s
        if not (math.isfinite(v) and math.isfinite(w)):
            self._base_cmd, self._base_cmd_time = (0.0, 0.0), now
            self._reject("/cmd_vel with a non-finite value")
            return
        self._base_cmd, self._base_cmd_time = (v, w), now

    def _set_arm(self, qd: np.ndarray | None, what: str) -> None:
        now = self.backend.time_s
        if qd is None:
            self._arm_cmd, self._arm_cmd_time = np.zeros(7), now
            self._reject(what)
        else:
            self._arm_cmd, self._arm_cmd_time = qd, now

    def _on_arm_js(self, msg: JointState) -> None:
        names, vel = list(msg.name), list(msg.velocity)
        if len(names) != len(self.arm_names) or set(names) != set(self.arm_names):
            self._set_arm(None, f"arm JointState with joints {names} (need exactly {self.arm_names})")
            return
        if len(vel) != len(names):
            self._set_arm(None, f"arm JointState with {len(vel)} velocities for {len(names)} names")
            return
        by_name = dict(zip(names, vel))
        qd = np.array([by_name[n] for n in self.arm_names], dtype=float)
        if not np.all(np.isfinite(qd)):
            self._set_arm(None, "arm JointState with a non-finite velocity")
            return
        self._set_arm(qd, "")

    def _on_arm_array(self, msg: Float64MultiArray) -> None:
        qd = np.array(msg.data, dtype=float)
        if qd.shape != (7,):
            self._set_arm(None, f"arm Float64MultiArray with {qd.size} values (need 7)")
        elif not np.all(np.isfinite(qd)):
            self._set_arm(None, "arm Float64MultiArray with a non-finite value")
        else:
            self._set_arm(qd, "")

    def _check_publishers(self) -> None:
        """One publisher per command topic (case 13): refuse motion while there are more."""
        problems: dict[str, str] = {}
        for topic in (self.base_topic, *self.arm_topics):
            count = self.count_publishers(topic)
            if count > 1:
                problems[topic] = f"{count} publishers on {topic}: motion refused until only one is left"
        for topic, problem in problems.items():
            if topic not in self.publisher_problems:
                self.get_logger().warning(problem)
        for topic in self.publisher_problems:
            if topic not in problems:
                self.get_logger().info(f"one publisher on {topic} again: motion allowed")
        self.publisher_problems = problems

    def _on_incompatible_qos(self, topic: str, status: Any) -> None:
        policy = getattr(status.last_policy_kind, "name", str(status.last_policy_kind))
        text = f"incompatible QoS offered on {topic} (policy {policy}, {status.total_count} publisher(s))"
        self.qos_problems[topic] = text
        self.get_logger().error(f"{text}: their commands never arrive; robot holds",
                                throttle_duration_sec=1.0)

    def _apply_commands(self) -> None:
        now = self.backend.time_s
        if self.fault:
            self.backend.stop()
            return
        v, w = self._base_cmd if now - self._base_cmd_time <= self.base_timeout_s else (0.0, 0.0)
        qd = self._arm_cmd if now - self._arm_cmd_time <= self.arm_timeout_s else np.zeros(7)
        if self.base_topic in self.publisher_problems:
            v, w = 0.0, 0.0
        if any(topic in self.publisher_problems for topic in self.arm_topics):
            qd = np.zeros(7)
        self.backend.set_base_velocity(v, w)
        self.backend.set_arm_velocities(qd)

    # ------------------------------------------------------------ obstacles
    def _block(self, which: str, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        try:
            with self._lock:
                if which == "base":
                    self.backend.block_base(bool(request.data))
                else:
                    self.backend.block_arm(bool(request.data))
            response.success = True
            response.message = f"{which} obstacle {'placed' if request.data else 'removed'}"
        except (SimBackendError, ValueError) as error:
            response.success = False
            response.message = str(error)
        self.get_logger().info(response.message)
        return response

    def _on_block_base(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        return self._block("base", request, response)

    def _on_block_arm(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        return self._block("arm", request, response)

    # ------------------------------------------------------------ time
    def _may_start(self) -> bool:
        """Whether a held start may go: every expected node listens to /clock, or the wait timed out.

        A graph started on sim time is idle until the first /clock; holding time at 0 until the
        nodes' /clock subscriptions have matched makes every node (and the recorder) see the run
        from its start, so a graph run follows the same timeline as the scenario's.
        """
        matched = self.pub_clock.get_subscription_count()
        waited = time.monotonic() - self._wall_t0
        if matched < self.start_subscribers and waited < self.start_wait_timeout_s:
            if time.monotonic() >= self._next_held_clock_wall:  # late joiners see that time exists
                self._next_held_clock_wall = time.monotonic() + 0.1
                self._publish_clock()
            return False
        if matched < self.start_subscribers:
            self.get_logger().warn(f"starting with {matched} of {self.start_subscribers} /clock subscribers "
                                   f"after {waited:.1f} s")
        else:
            self.get_logger().info(f"{matched} /clock subscribers after {waited:.1f} s: sim time starts")
        self.start_subscribers = 0
        self._wall_t0 = time.monotonic()
        self._sim_t0 = self.backend.time_s
        return True

    def _tick(self) -> None:
        if not self.context.ok():
            return
        if self.fault and self._step_started_wall is None and "raised" in self.fault:
            return  # the physics is not trusted any more: no stepping, no resume
        if self.start_subscribers and not self._may_start():
            return
        dt = self.config.actuator_dt_s
        if self.rtf > 0.0:
            target = self._sim_t0 + self.rtf * (time.monotonic() - self._wall_t0)
            n = int((target - self.backend.time_s) / dt + 1e-9)
            # Never run more sim time per tick than half the shortest command timeout, so the
            # executor sees new commands in time; if the node falls behind, re-anchor instead.
            max_n = max(1, int(self._max_tick_sim_s / dt))
            if n > max_n:
                n = max_n
                self._wall_t0 = time.monotonic()
                self._sim_t0 = self.backend.time_s + n * dt
        else:
            n = max(1, int(min(self.clock_period_s, self._max_tick_sim_s) / dt))
        chunk = max(1, int(round(self.clock_period_s / dt)))
        while n > 0:
            k = min(n, chunk)
            self._apply_commands()
            self._step(k)
            if self.fault and "raised" in self.fault:
                return
            if self._obstacles_now() != self._obstacles_published:
                self._publish_status()  # at once: bags date a block to the step, not the status rate
            n -= k
            t = self.backend.time_s
            if t + 1e-9 >= self._next_clock_s:
                self._publish_clock()
                self._next_clock_s = t + self.clock_period_s - 1e-9
            if t + 1e-9 >= self._next_state_s:
                self._publish_state(self.backend.state())
                self._next_state_s += self.state_period_s
                if self._next_state_s < t:
                    self._next_state_s = t + self.state_period_s

    def _step(self, k: int) -> None:
        self._step_started_wall = time.monotonic()
        try:
            t = self.backend.time_s
            if self.fault_injection and t <= self.fault_at_s < t + k * self.config.actuator_dt_s:
                if self.fault_injection == "raise":
                    raise SimBackendError("injected physics fault (fault_injection=raise)")
                time.sleep(self.fault_hang_s)
            with self._lock:
                self.backend.step(n_steps=k)
        except SimBackendError as error:
            self._latch_fault(f"physics step raised: {error}")
        finally:
            self._step_started_wall = None

    def _watch_steps(self) -> None:
        while not self._watchdog_stop.wait(0.05):
            started = self._step_started_wall
            if started is not None and not self.fault and time.monotonic() - started > self.hang_timeout_s:
                self._latch_fault(f"physics step hung for more than {self.hang_timeout_s:g} s")

    def _latch_fault(self, reason: str) -> None:
        if not self.fault:
            self.fault = reason
            self.get_logger().error(f"FAULT: {reason}; all commands zero, no automatic resume")
        self.backend.stop()
        self._publish_status()

    # ------------------------------------------------------------ publishing
    def _publish_clock(self) -> None:
        self.pub_clock.publish(Clock(clock=_stamp(self.backend.time_s)))

    def _publish_state(self, s: SimState) -> None:
        stamp = _stamp(s.time_s)
        js = JointState()
        js.header.stamp = stamp
        js.name = self.joint_names
        js.position = [float(x) for x in np.concatenate([s.wheel_positions_rad, s.q_arm_rad])]
        js.velocity = [float(x) for x in np.concatenate([s.wheel_velocities_radps, s.qd_arm_radps])]
        self.pub_joints.publish(js)
        o = s.odometry
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = "odom"
        odom.child_frame_id = self.params.base_link
        odom.pose.pose.position.x = o.x_m
        odom.pose.pose.position.y = o.y_m
        odom.pose.pose.orientation.z = math.sin(0.5 * o.yaw_rad)
        odom.pose.pose.orientation.w = math.cos(0.5 * o.yaw_rad)
        odom.twist.twist.linear.x = o.v_mps
        odom.twist.twist.angular.z = o.omega_radps
        self.pub_odom.publish(odom)
        truth = Odometry()
        truth.header.stamp = stamp
        truth.header.frame_id = "odom"
        truth.child_frame_id = self.params.base_link
        p, q = s.position_base_in_world, s.orientation_base_in_world
        truth.pose.pose.position.x, truth.pose.pose.position.y, truth.pose.pose.position.z = (
            float(p[0]), float(p[1]), float(p[2]))
        (truth.pose.pose.orientation.x, truth.pose.pose.orientation.y,
         truth.pose.pose.orientation.z, truth.pose.pose.orientation.w) = (float(x) for x in q)
        lin, ang = s.linear_velocity_base_in_base, s.angular_velocity_base_in_base
        truth.twist.twist.linear.x, truth.twist.twist.linear.y, truth.twist.twist.linear.z = (
            float(x) for x in lin)
        truth.twist.twist.angular.x, truth.twist.twist.angular.y, truth.twist.twist.angular.z = (
            float(x) for x in ang)
        self.pub_truth.publish(truth)

    def _obstacles_now(self) -> tuple[bool, bool]:
        return self.backend.obstacles.present("base"), self.backend.obstacles.present("arm")

    def _publish_status(self) -> None:
        st = DiagnosticStatus()
        st.name = "pybullet_sim"
        st.hardware_id = "mm_sim_bridge"
        st.level = DiagnosticStatus.ERROR if self.fault else DiagnosticStatus.OK
        st.message = self.fault if self.fault else "running"
        if not self.fault and (self.publisher_problems or self.qos_problems):
            st.level = DiagnosticStatus.WARN
            st.message = "; ".join(list(self.publisher_problems.values()) + list(self.qos_problems.values()))
        blocked_base, blocked_arm = self._obstacles_published = self._obstacles_now()
        st.values = [
            KeyValue(key="sim_time_s", value=f"{self.backend.time_s:.3f}"),
            KeyValue(key="fault", value=str(bool(self.fault))),
            KeyValue(key="base_blocked", value=str(blocked_base)),
            KeyValue(key="arm_blocked", value=str(blocked_arm)),
            KeyValue(key="rejected_commands", value=str(self.rejected)),
            # Sim time since the last base / arm command arrived (accepted or rejected): whether the
            # controller's commands reach the robot at all ("inf": none yet).
            KeyValue(key="base_command_age_s", value=f"{self.backend.time_s - self._base_cmd_time:.3f}"),
            KeyValue(key="arm_command_age_s", value=f"{self.backend.time_s - self._arm_cmd_time:.3f}"),
            KeyValue(key="command_publishers", value="; ".join(self.publisher_problems.values())),
            KeyValue(key="qos_incompatible", value="; ".join(self.qos_problems.values())),
        ]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = _stamp(self.backend.time_s)
        self.pub_status.publish(msg)
        st_all = DiagnosticStatus(level=st.level, name=f"{self.get_fully_qualified_name()}: {st.name}",
                                  message=st.message, hardware_id=st.hardware_id, values=st.values)
        self.pub_diagnostics.publish(DiagnosticArray(header=msg.header, status=[st_all]))
        self._publish_obstacles(msg.header.stamp)

    def _publish_obstacles(self, stamp: TimeMsg) -> None:
        """The obstacle boxes as CUBE markers in ``odom`` (a removed one as DELETE)."""
        boxes = self.backend.obstacles.boxes()
        markers = []
        for name in sorted(set(boxes) | self._obstacle_markers):
            marker = Marker(ns="obstacles/" + name, id=0, type=Marker.CUBE)
            marker.header.frame_id = "odom"
            marker.header.stamp = stamp
            if name not in boxes:
                marker.action = Marker.DELETE
            else:
                half, centre, quat = boxes[name]
                marker.action = Marker.ADD
                marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = centre
                (marker.pose.orientation.x, marker.pose.orientation.y, marker.pose.orientation.z,
                 marker.pose.orientation.w) = quat
                marker.scale.x, marker.scale.y, marker.scale.z = (2.0 * h for h in half)
                marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.8, 0.2, 0.1, 0.8
            markers.append(marker)
        self._obstacle_markers = set(boxes)
        if markers:
            self.pub_obstacles.publish(MarkerArray(markers=markers))

    def destroy_node(self) -> None:
        self._watchdog_stop.set()
        self.backend.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run mm_sim_bridge pybullet_sim``."""
    rclpy.init(args=args)
    node = None
    try:
        node = PyBulletSimNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RCLError, RuntimeError):
        # A publish or a take racing the shutdown of the context is not an error (rclpy raises
        # RuntimeError "Unable to convert call argument" from take_message then).
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
