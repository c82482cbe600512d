"""The stand-in as the subscriber of the command topics: cases 13 (a second publisher), 14
(incompatible QoS) and 11 (an arm command stamped far in the future does not outlive its watchdog).
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist, Vector3  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from mm_coordination.nodes.convert import stamp_to_s  # noqa: E402
from mm_description import robot_params  # noqa: E402
from tests.safety.conftest import Probe, status_values  # noqa: E402

P = robot_params()


class SimProbe(Probe):
    def __init__(self) -> None:
        super().__init__("safety_sim_probe")
        n = self.node
        self.js: list[JointState] = []
        self.status: list[DiagnosticArray] = []
        self.clock = 0.0
        # Depth 1: the checks read the newest state and status; a deeper queue lets a probe that
        # falls behind judge the robot by states a good part of a second old.
        n.create_subscription(JointState, "/joint_states", self.js.append, 1)
        n.create_subscription(DiagnosticArray, "/sim/status", self.status.append, 1)
        n.create_subscription(Clock, "/clock", self._on_clock, 1)
        self.cmd = n.create_publisher(Twist, "/cmd_vel", 10)
        self.arm = n.create_publisher(JointState, "/arm/joint_velocity_command", 10)

    def _on_clock(self, msg: Clock) -> None:
        self.clock = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def wheel_speed(self) -> float:
        js = self.js[-1]
        return max(abs(js.velocity[list(js.name).index(n)]) for n in P.wheel_joints)

    def arm_speed(self) -> float:
        js = self.js[-1]
        return max(abs(js.velocity[list(js.name).index(n)]) for n in P.arm_joints)

    def forward(self) -> None:
        self.cmd.publish(Twist(linear=Vector3(x=0.3)))

    def spin_sim(self, seconds: float, every=None) -> None:
        end = self.clock + seconds
        assert self.spin_until(lambda: self.clock >= end, 60.0, every=every, period_s=0.02)

    def state_stamp(self) -> float:
        return stamp_to_s(self.js[-1].header.stamp) if self.js else -1.0

    def until(self, condition: Callable[[], bool], seconds: float, every=None) -> bool:
        """Spin (publishing with ``every``) until ``condition`` holds on a state taken after now, or
        ``seconds`` of sim time passed; whether it held. Waited for, not read at a fixed time: this
        probe publishes from its spin loop, and on a loaded machine a stall of it longer than the arm
        watchdog (0.1 s of sim time, 50 ms of wall time here) lets the arm stop for a moment."""
        t0, end = self.state_stamp(), self.clock + seconds
        self.spin_until(lambda: (self.state_stamp() > t0 and condition()) or self.clock >= end, 60.0,
                        every=every, period_s=0.02)
        return self.state_stamp() > t0 and condition()

    def quiet_arm(self) -> dict[str, str]:
        """Wait for the stand-in to report 0.3 s of sim time without an arm command (0.1 s watchdog
        and the 0.03 s arm lag, with margin), then for a state taken after that report."""
        n = len(self.status)
        assert self.spin_until(lambda: len(self.status) > n
                               and float(status_values(self.status[-1])["arm_command_age_s"]) >= 0.3, 30.0), \
            status_values(self.status[-1])
        t_quiet = stamp_to_s(self.status[-1].header.stamp)
        assert self.spin_until(lambda: self.state_stamp() >= t_quiet, 30.0)
        return status_values(self.status[-1])


@pytest.fixture(scope="module")
def sim(start_proc):
    proc = start_proc("mm_sim_bridge.node", {"real_time_factor": 2.0, "status_rate_hz": 5.0,
                                             "base_start_delay_s": 0.0, "base_lag_s": 0.2})
    probe = SimProbe()
    assert probe.spin_until(lambda: len(probe.js) > 5, 30.0), proc.log()
    probe.proc = proc
    yield probe
    probe.close()


def test_case13_second_cmd_vel_publisher_refuses_motion_until_resolved(sim: SimProbe) -> None:
    sim.spin_sim(1.5, every=sim.forward)
    assert sim.wheel_speed() > 0.3, "one publisher: the base must move"
    second = sim.node.create_publisher(Twist, "/cmd_vel", 10)
    sim.spin_sim(2.0, every=sim.forward)
    assert sim.wheel_speed() < 0.05, "two publishers: motion must be refused"
    values = status_values(sim.status[-1])
    assert "2 publishers on /cmd_vel" in values["command_publishers"], values
    assert "motion refused" in values["_message"]
    sim.node.destroy_publisher(second)
    sim.spin_sim(2.0, every=sim.forward)
    assert sim.wheel_speed() > 0.3, "resolved: motion allowed again"
    assert "one publisher on /cmd_vel again" in sim.proc.log()


def test_case13_second_arm_command_publisher_refuses_arm_motion(sim: SimProbe) -> None:
    def move() -> None:
        sim.arm.publish(JointState(name=list(P.arm_joints), velocity=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3]))

    assert sim.until(lambda: sim.arm_speed() > 0.2, 2.0, every=move), "one publisher: the arm must move"
    second = sim.node.create_publisher(JointState, "/arm/joint_velocity_command", 10)
    # refused once the stand-in sees the second publisher (its 10 Hz graph check), then the arm rests
    # (no status may have arrived yet when the order is shuffled and this test comes first)
    assert sim.spin_until(lambda: bool(sim.status) and "2 publishers on /arm/joint_velocity_command"
                          in status_values(sim.status[-1])["command_publishers"], 30.0, every=move, period_s=0.02)
    t_refused = stamp_to_s(sim.status[-1].header.stamp)
    sim.spin_until(lambda: sim.state_stamp() >= t_refused + 0.3, 30.0, every=move, period_s=0.02)
    assert sim.arm_speed() < 0.02, "two publishers: arm motion must be refused"
    sim.node.destroy_publisher(second)
    assert sim.until(lambda: sim.arm_speed() > 0.2, 5.0, every=move), "resolved: arm motion allowed again"


def test_case14_incompatible_qos_is_reported_and_robot_stays_still(sim: SimProbe) -> None:
    sim.spin_sim(1.5)  # earlier motion decays
    best_effort = sim.node.create_publisher(
        Twist, "/cmd_vel", QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    sim.node.destroy_publisher(sim.cmd)
    try:
        sim.spin_sim(1.5, every=lambda: best_effort.publish(Twist()))
        sim.spin_sim(1.5, every=lambda: best_effort.publish(
            Twist(linear=Vector3(x=0.3))))
        assert sim.wheel_speed() < 0.05
        values = status_values(sim.status[-1])
        assert "incompatible QoS offered on /cmd_vel" in values["qos_incompatible"], values
        assert "RELIABILITY" in values["qos_incompatible"]
        assert "incompatible QoS offered on /cmd_vel" in sim.proc.log()
    finally:
        sim.node.destroy_publisher(best_effort)
        sim.cmd = sim.node.create_publisher(Twist, "/cmd_vel", 10)


def test_case11_future_stamp_does_not_keep_an_arm_command_alive(sim: SimProbe) -> None:
    def move() -> None:
        msg = JointState(name=list(P.arm_joints), velocity=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
        msg.header.stamp.sec = 2_000_000_000  # far in the future
        sim.arm.publish(msg)

    assert sim.until(lambda: sim.arm_speed() > 0.2, 2.0, every=move), \
        "a future stamp is not a reason to reject (stamps are not trusted)"
    status = sim.quiet_arm()
    assert sim.arm_speed() < 0.02, f"arm still moving {status['arm_command_age_s']} s after the last command"
