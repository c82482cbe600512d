"""``pybullet_sim`` start and event timing, with the node as a subprocess.

- A held start keeps sim time at 0 until the stated number of /clock subscribers listen, so a
  graph started on sim time follows the scenario's timeline from its first instant.
- A scheduled obstacle change is reported at once, stamped with the sim time of its step, so a
  bag dates the blocked interval to the event, not to the status rate.
- The node declares the one parameter table the scenarios and the in-process runner use.
"""

from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from test_sim_node import Probe, ros_context, start_node, stop_node  # noqa: E402,F401 (fixture)


def test_node_declares_the_shared_parameter_table() -> None:
    from mm_sim_bridge import node, params

    assert node.PARAMETERS is params.PARAMETERS
    names = {p.name for p in params.PARAMETERS}
    assert {"base_wall_gap_m", "start_clock_subscribers", "wheel_torque_limit_nm"} <= names


def test_held_start_waits_for_clock_subscribers(ros_context) -> None:
    proc = start_node("start_clock_subscribers:=3", "start_wait_timeout_s:=60.0")
    probe = Probe()  # one /clock subscriber
    extra = []
    try:
        assert probe.spin_until(lambda: len(probe.clock) > 0, timeout_s=30.0), "no /clock at all"
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            rclpy.spin_once(probe.node, timeout_sec=0.05)
        assert probe.sim_time() == 0.0, "sim time moved with 1 of 3 /clock subscribers"
        assert not probe.joint_states or all(
            m.header.stamp.sec == 0 and m.header.stamp.nanosec == 0 for m in probe.joint_states)
        for k in range(2):
            extra.append(rclpy.create_node(f"clock_listener_{k}"))
            extra[-1].create_subscription(Clock, "/clock", lambda _m: None, 10)
        assert probe.spin_until(lambda: probe.sim_time() > 0.5, timeout_s=30.0), \
            "sim time did not start once 3 subscribers listened"
    finally:
        for n in extra:
            n.destroy_node()
        probe.node.destroy_node()
        out = stop_node(proc)
    assert "3 /clock subscribers" in out, out


def test_obstacle_change_is_reported_at_its_step(ros_context, tmp_path) -> None:
    schedule = tmp_path / "events.yaml"
    schedule.write_text("events:\n  - {time_s: 0.5, action: block_base}\n"
                        "  - {time_s: 1.25, action: unblock_base}\n")
    probe = Probe()
    statuses: list[DiagnosticArray] = []  # every status (the probe's own subscription keeps the newest)
    probe.node.create_subscription(DiagnosticArray, "/sim/status", statuses.append, 10)
    # status_rate_hz 0.1: a periodic status alone would come 10 s of wall time apart. The events come
    # 0.17 s and 0.42 s of wall time after sim time starts, so the stand-in holds sim time at 0 until
    # two /clock subscribers listen: the probe's, and a second one it adds once it has discovered the
    # status publisher (a status sent before its subscriber matched is never delivered).
    proc = start_node(f"event_schedule_file:={schedule}", "status_rate_hz:=0.1", "start_clock_subscribers:=2",
                      "start_wait_timeout_s:=60.0")
    try:
        assert probe.spin_until(lambda: probe.node.count_publishers("/sim/status") > 0, timeout_s=60.0)
        assert probe.sim_time() == 0.0, "sim time ran before the probe listened to /sim/status"
        probe.node.create_subscription(Clock, "/clock", lambda _m: None, 10)
        assert probe.spin_until(lambda: probe.sim_time() > 2.0, timeout_s=60.0)
        probe.spin_until(lambda: False, timeout_s=0.3)
    finally:
        probe.node.destroy_node()
        stop_node(proc)
    changes = []
    last = None
    for msg in statuses:
        value = {kv.key: kv.value for kv in msg.status[0].values}["base_blocked"]
        if value != last:
            changes.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, value))
            last = value
    blocked = [t for t, v in changes if v == "True"]
    freed = [t for t, v in changes if v == "False" and t > 0.0]
    assert len(blocked) == 1 and len(freed) == 1, changes
    # within one /clock period (5 ms) of the event, the stepping chunk of the stand-in
    assert blocked[0] == pytest.approx(0.5, abs=0.006), changes
    assert freed[0] == pytest.approx(1.25, abs=0.006), changes
