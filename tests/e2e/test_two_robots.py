"""``scripts/mm graph --joy none`` and any publisher on spacenav/joy (as spacenav_node would be) drive
the simulated robot; two such robots side by side in one ROS domain, each started with
``--namespace /robotN``, each follow only their own puck."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Joy

pytestmark = pytest.mark.timeout(300)


def _start(namespace: str, log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    where = ["--namespace", namespace] if namespace else []
    return subprocess.Popen([sys.executable, "-m", "mm_bringup.cli", "graph", "--joy", "none", *where,
                             "--log-dir", str(log.parent / (namespace.strip("/") or "root"))],
                            stdout=log.open("w"), stderr=subprocess.STDOUT, env=env, start_new_session=True)


def _drive(tmp_path: Path, pucks: dict[str, list[float]]) -> dict[str, np.ndarray]:
    """Start one graph per namespace, push each puck, return each EE's travel [m] once all moved."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = rclpy.create_node("mm_spaceball_drive_test", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    ee: dict[str, list[np.ndarray]] = {robot: [] for robot in pucks}
    joys = {}
    for robot in ee:
        prefix = f"/{robot}" if robot else ""
        node.create_subscription(PoseStamped, f"{prefix}/mm/ee_pose_measured",
                                 lambda m, r=robot: ee[r].append(np.array([m.pose.position.x, m.pose.position.y,
                                                                           m.pose.position.z])), 10)
        joys[robot] = node.create_publisher(Joy, f"{prefix}/spacenav/joy", 10)
    node.create_timer(0.02, lambda: [joys[r].publish(Joy(axes=pucks[r], buttons=[])) for r in joys])
    graphs = {robot: _start(f"/{robot}" if robot else "", tmp_path / f"{robot or 'root'}.log") for robot in ee}
    try:
        deadline = time.monotonic() + 150.0
        start: dict[str, np.ndarray] = {}
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            for robot, process in graphs.items():
                assert process.poll() is None, (tmp_path / f"{robot or 'root'}.log").read_text()
            for robot, poses in ee.items():
                if poses and robot not in start:
                    start[robot] = poses[-1]
            if len(start) == len(ee) and all(np.linalg.norm(ee[r][-1] - start[r]) > 0.08 for r in ee):
                break
        travel = {r: (ee[r][-1] - start[r]) if r in start else None for r in ee}
        print("EE travel:", travel)
        assert all(t is not None for t in travel.values()), [p.read_text()[-2000:] for p in tmp_path.glob("*.log")]
        return travel  # type: ignore[return-value]
    finally:
        for process in graphs.values():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGINT)
        for process in graphs.values():
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_mm_graph_joy_none_and_a_joy_publisher_drive_the_simulated_robot(tmp_path: Path) -> None:
    travel = _drive(tmp_path, {"": [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]})[""]
    assert travel[1] > 0.06 and abs(travel[0]) < 0.3 * travel[1], travel  # along +y, as pushed


def test_two_namespaced_robots_each_follow_their_own_spaceball(tmp_path: Path) -> None:
    travel = _drive(tmp_path, {"robot1": [0.0, 0.5, 0.0, 0.0, 0.0, 0.0],    # +y
                               "robot2": [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]})   # +x
    one, two = travel["robot1"], travel["robot2"]
    assert one[1] > 0.06 and abs(one[0]) < 0.3 * one[1], one   # robot1 along +y: its own puck
    assert two[0] > 0.06 and abs(two[1]) < 0.3 * two[0], two   # robot2 along +x
