"""Running-graph tests: the ``pybullet_sim`` node as a subprocess, probed through ROS.

Sim time runs faster than real time; deadlines are generous and only guard against hangs.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from typing import Callable

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from mm_description import robot_params  # noqa: E402

P = robot_params()
RTF = 3.0


def start_node(*params: str) -> subprocess.Popen:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    args = [sys.executable, "-m", "mm_sim_bridge.node", "--ros-args",
            "-p", f"real_time_factor:={RTF}"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def stop_node(proc: subprocess.Popen) -> str:
    proc.terminate()
    try:
        out, _ = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out.decode(errors="replace")


class Probe:
    """Test-side node: latest messages and counters."""

    def __init__(self) -> None:
        self.node = rclpy.create_node("sim_bridge_probe")
        self.joint_states: list[JointState] = []
        self.odom: list[Odometry] = []
        self.truth: list[Odometry] = []
        self.clock: list[Clock] = []
        self.status: list[DiagnosticArray] = []
        n = self.node
        # Depth 1: the checks read the newest state. A deeper queue lets a probe that cannot keep up
        # with ~1,200 messages/s read states up to half a second of sim time old (seen on CI).
        n.create_subscription(JointState, "/joint_states", self.joint_states.append, 1)
        n.create_subscription(Odometry, "/odom", self.odom.append, 1)
        n.create_subscription(Odometry, "/ground_truth/odom", self.truth.append, 1)
        n.create_subscription(Clock, "/clock", self.clock.append, 1)
        n.create_subscription(DiagnosticArray, "/sim/status", self.status.append, 1)
        self.cmd_vel = n.create_publisher(Twist, "/cmd_vel", 10)
        self.arm_js = n.create_publisher(JointState, "/arm/joint_velocity_command", 10)
        self.arm_array = n.create_publisher(Float64MultiArray,
                                            "/joint_group_velocity_controller/commands", 10)

    def spin_until(self, condition: Callable[[], bool], timeout_s: float = 30.0,
                   every: Callable[[], None] | None = None) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if every is not None:
                every()
            rclpy.spin_once(self.node, timeout_sec=0.02)
            if condition():
                return True
        return False

    def sim_time(self) -> float:
        if not self.clock:
            return 0.0
        c = self.clock[-1].clock
        return c.sec + 1e-9 * c.nanosec

    def spin_sim(self, duration_s: float, every: Callable[[], None] | None = None) -> None:
        end = self.sim_time() + duration_s
        assert self.spin_until(lambda: self.sim_time() >= end, every=every)

    def arm_velocity(self, index: int) -> float:
        js = self.joint_states[-1]
        return js.velocity[list(js.name).index(P.arm_joints[index])]

    def wheel_speed(self) -> float:
        js = self.joint_states[-1]
        return max(abs(js.velocity[list(js.name).index(n)]) for n in P.wheel_joints)


@pytest.fixture(scope="module")
def ros_context():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def sim_node(ros_context):
    proc = start_node("status_rate_hz:=10.0")  # the checks wait for the stand-in's own reports
    probe = Probe()
    ok = probe.spin_until(lambda: len(probe.joint_states) > 5 and len(probe.clock) > 5)
    if not ok:
        out = stop_node(proc)
        pytest.fail(f"pybullet_sim did not come up:\n{out}")
    yield probe
    probe.node.destroy_node()
    out = stop_node(proc)
    assert "Traceback" not in out, out


def test_topics_types_and_rates(sim_node) -> None:
    probe = sim_node
    topics = dict(probe.node.get_topic_names_and_types())
    expected = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/odom": "nav_msgs/msg/Odometry",
        "/ground_truth/odom": "nav_msgs/msg/Odometry",
        "/clock": "rosgraph_msgs/msg/Clock",
        "/sim/status": "diagnostic_msgs/msg/DiagnosticArray",
        "/cmd_vel": "geometry_msgs/msg/Twist",
    }
    for name, type_name in expected.items():
        assert type_name in topics.get(name, []), (name, topics.get(name))
    start_js = len(probe.joint_states)
    probe.spin_sim(2.0)
    js = probe.joint_states[-1]
    assert list(js.name) == list(P.wheel_joints) + list(P.arm_joints)
    assert all(math.isfinite(v) for v in list(js.position) + list(js.velocity))
    assert js.header.stamp.sec + js.header.stamp.nanosec > 0
    # configured 100 Hz in sim time: states are stamped on a 10 ms grid, and two consecutive ones
    # 10 ms apart. Judged by the stamps, since the depth-1 probe misses states when it falls behind.
    def steps() -> list[float]:
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in probe.joint_states[start_js:]]
        return [b - a for a, b in zip(stamps, stamps[1:])]

    assert probe.spin_until(lambda: any(abs(d - 0.01) < 1e-6 for d in steps()))
    assert len(steps()) > 20
    assert all(d > 0.0 and abs(d / 0.01 - round(d / 0.01)) < 1e-4 for d in steps())
    odom = probe.odom[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert probe.truth[-1].child_frame_id == "base_link"
    stamps = [c.clock.sec + 1e-9 * c.clock.nanosec for c in probe.clock[-20:]]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def _stamp_s(msg: JointState | Odometry | DiagnosticArray) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _status_values(probe: Probe) -> dict[str, str]:
    return {kv.key: kv.value for kv in probe.status[-1].status[0].values} if probe.status else {}


def test_cmd_vel_drives_and_watchdog_zeroes_stale_command(sim_node) -> None:
    probe = sim_node
    twist = Twist()
    twist.linear.x = 0.3
    t0 = probe.sim_time()
    # waited for on the newest state (see _held_command_moves_joint), within 5 s of sim time
    probe.spin_until(lambda: (_stamp_s(probe.joint_states[-1]) > t0 + 1.0 and probe.wheel_speed() > 0.5
                              and probe.truth[-1].twist.twist.linear.x > 0.1) or probe.sim_time() > t0 + 5.0,
                     every=lambda: probe.cmd_vel.publish(twist))
    assert probe.wheel_speed() > 0.5 and probe.truth[-1].twist.twist.linear.x > 0.1, _status_values(probe)
    # stop publishing: once the stand-in reports 3.5 s without a base command (the 0.5 s watchdog and
    # a few lag time constants), a state taken after that report shows the base still
    n = len(probe.status)
    assert probe.spin_until(lambda: len(probe.status) > n
                            and float(_status_values(probe)["base_command_age_s"]) >= 3.5), _status_values(probe)
    t_quiet = _stamp_s(probe.status[-1])
    assert probe.spin_until(lambda: _stamp_s(probe.joint_states[-1]) >= t_quiet
                            and _stamp_s(probe.truth[-1]) >= t_quiet)
    assert probe.wheel_speed() < 0.05
    assert abs(probe.truth[-1].twist.twist.linear.x) < 0.02


def _arm_js(names: list[str], velocities: list[float]) -> JointState:
    msg = JointState()
    msg.name = names
    msg.velocity = velocities
    return msg


def _held_command_moves_joint(probe: Probe, publish: Callable[[], None], joint: int, speed: float) -> None:
    """While ``publish`` runs in the spin loop, some state shows ``joint`` at ``speed`` [rad/s].

    Waited for, not read at a fixed time: this probe publishes from its spin loop, and on a loaded
    machine a stall of it longer than the 0.1 s arm watchdog (33 ms of wall time at RTF 3) lets the
    arm stop for a moment, so the newest state at a given time may show a pause of the probe, not
    of the robot. A command the stand-in dropped never shows: then the status says whether it
    arrived (arm_command_age_s) and what was rejected."""
    t0 = probe.sim_time()

    def moved() -> bool:
        return _stamp_s(probe.joint_states[-1]) > t0 and abs(probe.arm_velocity(joint) - speed) < 0.05

    probe.spin_until(lambda: moved() or probe.sim_time() > t0 + 2.0, every=publish)
    assert moved(), (f"joint {joint + 1} at {probe.arm_velocity(joint):.3g} rad/s, not {speed}, after 2 s of sim "
                   f"time of the command; stand-in status {_status_values(probe)}")


def _arm_rests_after_its_watchdog(probe: Probe) -> None:
    """Without commands, a state taken after the stand-in went 0.5 s of sim time without an arm
    command (its own count, /sim/status) shows the arm at rest (0.1 s watchdog, 0.03 s lag)."""
    n = len(probe.status)
    assert probe.spin_until(lambda: len(probe.status) > n
                            and float(_status_values(probe)["arm_command_age_s"]) >= 0.5, timeout_s=10.0), \
        f"the stand-in still gets arm commands: {_status_values(probe)}"
    t_quiet = _stamp_s(probe.status[-1])
    assert probe.spin_until(lambda: _stamp_s(probe.joint_states[-1]) >= t_quiet, timeout_s=10.0)
    assert max(abs(probe.arm_velocity(i)) for i in range(7)) < 0.02, probe.joint_states[-1].velocity


def _fresh_status(probe: Probe) -> dict[str, str]:
    """The first /sim/status stamped after now (sim time), so it counts everything sent before."""
    t = probe.sim_time()
    assert probe.spin_until(lambda: bool(probe.status) and _stamp_s(probe.status[-1]) > t, timeout_s=10.0)
    return _status_values(probe)


def _rejected_while(probe: Probe, publish: Callable[[], None], holds: Callable[[], bool]) -> None:
    """Publish a bad command until the stand-in reports more rejections than before it, then a
    state taken after that report shows the robot holding (``holds``)."""
    before = int(_fresh_status(probe)["rejected_commands"])
    assert probe.spin_until(lambda: int(_status_values(probe)["rejected_commands"]) > before,
                            timeout_s=10.0, every=publish), f"not rejected: {_status_values(probe)}"
    t_rejected = _stamp_s(probe.status[-1])
    assert probe.spin_until(lambda: _stamp_s(probe.joint_states[-1]) >= t_rejected, timeout_s=10.0, every=publish)
    assert holds(), probe.joint_states[-1].velocity


def test_bad_arm_commands_rejected_robot_holds(sim_node) -> None:
    probe = sim_node
    names = list(P.arm_joints)
    bad = [
        _arm_js(names[:6], [0.5] * 6),  # missing a joint
        _arm_js(names[:6] + ["wrist_joint_x"], [0.5] * 7),  # unknown name
        _arm_js(names, [0.5] * 6 + [math.nan]),  # NaN
        _arm_js(names, [0.5] * 5),  # velocity count mismatch
    ]
    arm_holds = lambda: abs(probe.arm_velocity(0)) < 0.02  # noqa: E731
    for msg in bad:
        _rejected_while(probe, lambda m=msg: probe.arm_js.publish(m), arm_holds)
    short = Float64MultiArray(data=[0.5] * 6)
    _rejected_while(probe, lambda: probe.arm_array.publish(short), arm_holds)
    inf = Float64MultiArray(data=[math.inf] + [0.0] * 6)
    _rejected_while(probe, lambda: probe.arm_array.publish(inf), arm_holds)
    twist = Twist()
    twist.angular.z = math.nan
    _rejected_while(probe, lambda: probe.cmd_vel.publish(twist), lambda: probe.wheel_speed() < 0.05)
    # a good command after the bad ones, in a shuffled name order, moves the arm; then the 0.1 s
    # watchdog stops it; and the same on the Float64MultiArray topic
    good = _arm_js(names[::-1], [0.0] * 6 + [0.3])
    _held_command_moves_joint(probe, lambda: probe.arm_js.publish(good), 0, 0.3)
    _arm_rests_after_its_watchdog(probe)
    ok = Float64MultiArray(data=[0.0] * 6 + [0.3])
    _held_command_moves_joint(probe, lambda: probe.arm_array.publish(ok), 6, 0.3)
    _arm_rests_after_its_watchdog(probe)


def _call(probe: Probe, name: str, value: bool) -> SetBool.Response:
    client = probe.node.create_client(SetBool, name)
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetBool.Request(data=value))
    assert probe.spin_until(future.done, timeout_s=10.0)
    probe.node.destroy_client(client)
    return future.result()


def _status_value(probe: Probe, key: str) -> str:
    values = {kv.key: kv.value for kv in probe.status[-1].status[0].values}
    return values[key]


def test_setbool_services_place_and_remove_obstacles(sim_node) -> None:
    probe = sim_node
    assert _call(probe, "/sim/block_base", True).success
    assert _call(probe, "/sim/block_arm", True).success
    n = len(probe.status)
    assert probe.spin_until(lambda: len(probe.status) > n + 1, timeout_s=10.0)
    assert _status_value(probe, "base_blocked") == "True"
    assert _status_value(probe, "arm_blocked") == "True"
    assert _call(probe, "/sim/block_base", False).success
    assert _call(probe, "/sim/block_arm", False).success
    n = len(probe.status)
    assert probe.spin_until(lambda: len(probe.status) > n + 1, timeout_s=10.0)
    assert _status_value(probe, "base_blocked") == "False"
    assert probe.status[-1].status[0].level == DiagnosticStatus.OK
