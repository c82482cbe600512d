"""Running-graph fault tests of ``pybullet_sim``: a physics step that raises or hangs.

Separate module so that no other stand-in node (test_sim_node.py's shared one) runs at the same time.
"""

from __future__ import annotations

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402

from test_sim_node import Probe, start_node, stop_node  # noqa: E402


@pytest.fixture(scope="module")
def ros_context():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def test_physics_fault_latches_zero_and_reports(ros_context) -> None:
    proc = start_node("fault_injection:=raise", "fault_at_s:=1.0")
    probe = Probe()
    try:
        twist = Twist()
        twist.linear.x = 0.3
        ok = probe.spin_until(
            lambda: any(s.status and s.status[0].level == DiagnosticStatus.ERROR
                        for s in probe.status),
            every=lambda: probe.cmd_vel.publish(twist))
        assert ok, "no ERROR status after an injected physics fault"
        error = next(s for s in probe.status if s.status[0].level == DiagnosticStatus.ERROR)
        assert "raised" in error.status[0].message
        # commands keep coming, yet no automatic resume: the status stays ERROR
        n = len(probe.status)
        probe.spin_until(lambda: len(probe.status) > n + 1, timeout_s=10.0,
                         every=lambda: probe.cmd_vel.publish(twist))
        assert probe.status[-1].status[0].level == DiagnosticStatus.ERROR
    finally:
        probe.node.destroy_node()
        stop_node(proc)


def test_physics_hang_detected_by_watchdog_thread(ros_context) -> None:
    proc = start_node("fault_injection:=hang", "fault_at_s:=0.5", "fault_hang_s:=3.0",
                      "step_hang_timeout_s:=0.5")
    probe = Probe()
    try:
        ok = probe.spin_until(
            lambda: any(s.status and s.status[0].level == DiagnosticStatus.ERROR
                        for s in probe.status))
        assert ok, "no ERROR status while the physics step hangs"
        error = next(s for s in probe.status if s.status[0].level == DiagnosticStatus.ERROR)
        assert "hung" in error.status[0].message
        # after the hang ends the node keeps running, commands stay zero and the fault stays
        twist = Twist()
        twist.linear.x = 0.3
        n = len(probe.joint_states)
        assert probe.spin_until(lambda: len(probe.joint_states) > n + 200, timeout_s=20.0,
                                every=lambda: probe.cmd_vel.publish(twist))
        assert probe.wheel_speed() < 0.05
        assert probe.status[-1].status[0].level == DiagnosticStatus.ERROR
    finally:
        probe.node.destroy_node()
        stop_node(proc)
