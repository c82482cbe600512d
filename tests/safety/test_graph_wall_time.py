"""The simulated graph on wall time, as on a real robot: a base driver restart (case 16).

With ``use_sim_time: false`` no clock runs backwards when the stand-in is killed and restarted: it
looks like a robot whose drivers went down and came back, odometry starting again at its origin.
The graph holds still while the state is missing, takes the first pose after the silence as an
odometry restart (``MeasuredState.odom_restart_gap_s``), begins a new plan at the robot, and the
operator drives on. Times below are the stand-in's /clock, which restarts with it.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from mm_bringup.launcher import Graph  # noqa: E402
from mm_coordination.nodes.convert import table_from_msg  # noqa: E402
from mm_coordination.nodes.plan_wire import LATCHED_QOS  # noqa: E402
from tests.safety.conftest import node_env, status_values  # noqa: E402
from tests.safety.test_graph_faults import CONTROL_PERIOD_S, FORWARD, HELD, GraphProbe, graph_config  # noqa: E402


def _commands_arrive(sim_status: dict[str, str] | None) -> bool:
    """The stand-in reports base and arm commands younger than 0.5 s (the controller publishes one
    per state, so they are when the middleware delivers them)."""
    return sim_status is not None and max(float(sim_status["base_command_age_s"]),
                                          float(sim_status["arm_command_age_s"])) < 0.5


def _log_tails(graph: Graph, lines: int = 12) -> str:
    """Every node's last log lines: what a failure on a CI machine leaves to read."""
    return "\n".join(f"--- {name}\n{entry.log_tail(lines)}" for name, entry in graph.nodes.items())


def test_case16_base_driver_restart_on_wall_time_begins_a_new_plan(tmp_path: Path) -> None:
    graph = Graph(graph_config(tmp_path, use_sim_time=False), log_dir=tmp_path / "logs", env=node_env())
    graph.start()
    probe = GraphProbe()
    wall_cmd: list[tuple[float, Twist]] = []  # receive times on the wall clock, which the nodes run on
    probe.node.create_subscription(Twist, "/cmd_vel", lambda m: wall_cmd.append((time.monotonic(), m)), 200)
    reference: list[dict[str, float]] = []  # perceptive_reference's rows, for a failure message

    def on_reference(msg: Float64MultiArray) -> None:
        fields, rows, _ = table_from_msg(msg)
        reference[:] = reference[-2:] + [dict(zip(fields, map(float, rows[-1])))]

    probe.node.create_subscription(Float64MultiArray, "/mm/perceptive_reference", on_reference, LATCHED_QOS)
    sim_status: list[DiagnosticArray] = []
    probe.node.create_subscription(DiagnosticArray, "/sim/status", sim_status.append, 1)

    def last(statuses: list[DiagnosticArray]) -> dict[str, str] | None:
        return status_values(statuses[-1]) if statuses else None

    entry = graph.nodes["pybullet_sim"]

    def kill_stand_in() -> float:
        """SIGKILL, then 2 s without a state (the nodes' odometry silence), the operator still on.
        Returns when it died, on the nodes' clock (system time: the arm command's stamp)."""
        entry.process.kill()
        entry.process.wait(10)
        t_kill = time.time()
        probe.spin_for(2.0)
        return t_kill

    def start_stand_in() -> bool:
        """Start it again; whether its commands then arrive (within 20 s)."""
        graph._spawn(entry)
        sim_status.clear()
        return probe.spin_until(lambda: _commands_arrive(last(sim_status)), 20.0)

    try:
        graph.wait_ready(60.0)
        assert probe.spin_until(lambda: len(probe.cmd) > 5, 60.0), "no /cmd_vel"
        probe.axes, probe.buttons = FORWARD, HELD
        assert probe.spin_until(lambda: bool(probe.s_star) and probe.s_star[-1][1] > 0.1, 60.0), \
            "the operator cannot drive"
        plan_before = probe.s_star[-1][2]
        t_kill = kill_stand_in()
        # the controller's own watchdog: no state, zero commands (after its 0.2 s timeout). Judged
        # by the stamp the controller gave each command (base and arm go out together), since on a
        # loaded machine this probe may take commands in well after they were sent.
        dead = [m for _, m in probe.arm if m.stamp_s >= t_kill + 0.5]
        assert dead and all(max(map(abs, m.velocity)) == 0.0 for m in dead), (
            f"commands while the robot is gone ({len(dead)} arm commands stamped 0.5 s after the kill, "
            f"{len(probe.arm)} in all, newest stamped {probe.arm[-1][1].stamp_s - t_kill if probe.arm else math.nan:.2f} "
            f"s after it)\n{_log_tails(graph)}")
        for samples in (probe.cmd, probe.arm, probe.s_star, probe.ctrl_status, wall_cmd):
            samples.clear()
        if not start_stand_in():
            # The middleware fault of docs/safety.md, open point 6: the restarted subscriber is
            # matched but gets no message. Not this test's subject (the odometry restart): say so,
            # and restart the stand-in once more, as an operator would.
            print(f"case 16 (wall time): the restarted stand-in got no command ({last(sim_status)}); "
                  "middleware fault of open point 6, restarting it once more")
            kill_stand_in()
            assert start_stand_in(), f"twice no command reached the restarted stand-in: {last(sim_status)}"
        assert probe.spin_until(lambda: any(plan != plan_before and s > 0.1 for _, s, plan in probe.s_star),
                                60.0), (
            f"no new plan driven after the driver restart: controller {last(probe.ctrl_status)}\n"
            f"motion_plan {last(probe.plan_status)}\nteleop {last(probe.teleop_status)}\n"
            f"stand-in {last(sim_status)}\nlast perceptive_reference rows {reference}\n{_log_tails(graph)}")
        dv = max((abs(b.linear.x - a.linear.x) / max(tb - ta, CONTROL_PERIOD_S)
                  for (ta, a), (tb, b) in zip(wall_cmd, wall_cmd[1:])), default=0.0)
        plans = {plan for _, _, plan in probe.s_star}
        print(f"case 16 base driver restart (wall time): max base command slope {dv:.2f} m/s^2, "
              f"s* on the new plan up to {max(s for _, s, p in probe.s_star if p != plan_before):.3f} m, "
              f"plans seen {len(plans)}")
        assert dv < 5.0, f"the restart made the base command jump ({dv:.2f} m/s^2)"
        assert probe.all_finite()
        assert "odometry restarted" in graph.nodes["motion_plan"].log_path.read_text()
        assert not math.isnan(plan_before)
    finally:
        probe.close()
        graph.stop()
