"""The two-host run, inside the robot's network namespace (started by tests/safety/test_two_hosts.py).

    ip netns exec ROBOT_NS python -m tests.safety.two_hosts_driver --tag TAG --out DIR --cuts N --seed S

The namespaces are the test's (mm_bringup.two_hosts.TwoHosts with ``--tag``); this process runs
on the robot side with its DDS environment. It starts, on the robot: the recorder, a counting
subscriber (mm_bringup.soak) and the graph without its Joy player; on the operator: a Joy source
(tests/safety/steady_joy.py's RemoteJoy, started in the operator's namespace) and, in the first split,
``spaceball_teleop`` (then the robot's graph runs without it). Each split drives, cuts the link at
a drawn moment mid-motion for a drawn time, restores it and waits until the operator's next input
moves the robot again; then the other split. Everything measured goes to ``DIR/two_hosts.json``
for the test to judge; this file asserts nothing about the product.

Times are the robot's sim time (``/clock`` from the stand-in, which runs on the robot): the cut's
as the probe saw it with its queue drained, the rest from the recorder's bag (:func:`analyse`).
Waits are on conditions, with wall-time limits against hangs only.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import random
import sys
import time
from pathlib import Path
from typing import Any

import yaml

import rclpy  # noqa: F401 - fails early outside the venv
from geometry_msgs.msg import Twist
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_bringup.bagread import read_messages
from mm_bringup.graph_config import parse_graph_config
from mm_bringup.launcher import Graph, default_config_path
from mm_bringup.recorder import DEFAULT_TOPICS
from mm_bringup.soak import CountingSubscriber, compare_streams, read_bag_digests, recorder_graph
from mm_bringup.two_hosts import OPERATOR, ROBOT, TwoHosts, split_graph
from mm_coordination.nodes.convert import table_from_msg
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_FIELDS
from tests.safety.conftest import Probe
from tests.safety.steady_joy import RemoteJoy

TELEOP = "spaceball_teleop"
SPLITS = ("teleop_at_operator", "joy_only_at_operator")
LEVEL = 0.5  # Joy units: half deflection, EE along world +-y


def graph_config(tmp: Path):
    """The simulated graph without its Joy player (the Joy source is the operator's)."""
    data = yaml.safe_load(default_config_path().read_text())
    g = data["graph"]
    g["nodes"] = [n for n in g["nodes"] if n["name"] != "joy_player"]
    for n in g["nodes"]:
        n["required"] = False
        n["respawn"] = False
        if n["name"] == "pybullet_sim":
            n["parameters"] = {"real_time_factor": 1.0, "status_rate_hz": 5.0}
    return parse_graph_config(data, tmp / "graph_two_hosts.yaml")


class RobotProbe(Probe):
    """What the driver waits on (sim time from /clock, commands, s*), light enough to keep up on a
    loaded machine; the figures come from the recorder's bag (:func:`analyse`)."""

    def __init__(self) -> None:
        super().__init__("two_hosts_probe")
        n = self.node
        self.clock = 0.0
        self.commands: list[tuple[float, float]] = []  # (t, |v| + |omega| or largest |joint speed|)
        self.s_star: list[tuple[float, float, float]] = []  # (t, s*, plan_t0)
        n.create_subscription(Clock, "/clock", self._on_clock, 10)
        n.create_subscription(Twist, "/cmd_vel", lambda m: self.commands.append(
            (self.clock, abs(m.linear.x) + abs(m.angular.z))), 200)
        n.create_subscription(JointState, "/arm/joint_velocity_command", lambda m: self.commands.append(
            (self.clock, max(map(abs, m.velocity), default=0.0))), 200)
        n.create_subscription(Float64MultiArray, "/mm/perceptive_reference", self._on_ref, LATCHED_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.clock = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def _on_ref(self, msg: Float64MultiArray) -> None:
        fields, rows, _ = table_from_msg(msg)
        self.s_star.append((self.clock, float(rows[-1][fields.index("s_star")]),
                            float(rows[-1][fields.index("plan_t0")])))

    def spin_sim(self, seconds: float, every=None) -> None:
        end = self.clock + seconds
        if not self.spin_until(lambda: self.clock >= end, 30.0 + 10.0 * seconds, every=every, period_s=0.1):
            raise RuntimeError(f"sim time does not advance (at {self.clock:.2f} s)")

    def drain(self) -> float:
        """Take in what is queued (so that ``clock`` is the sim time now, not some time ago); returns it."""
        for _ in range(400):
            self.executor.spin_once(timeout_sec=0.0)
        return self.clock

    def moving_since(self, t: float) -> bool:
        return any(m != 0.0 for tt, m in self.commands if tt >= t)

    def plan_now(self) -> float:
        """The plan of the newest s* (nan before any)."""
        return self.s_star[-1][2] if self.s_star else math.nan


def run_split(split: str, hosts: TwoHosts, probe: RobotProbe, joy: RemoteJoy, graph: Graph, rng: random.Random,
              cuts: int, say) -> list[dict[str, Any]]:
    """Drive and cut ``cuts`` times; returns each cut's wall times [ns] and what the probe saw."""
    rows: list[dict[str, Any]] = []
    direction = 1.0
    joy.set([0.0, direction * LEVEL, 0.0, 0.0, 0.0, 0.0], [0, 0])
    t_free, last_cut = probe.clock, -math.inf  # motion must begin after t_free, on a plan begun after last_cut

    def moving_again() -> bool:
        return probe.moving_since(t_free) and probe.plan_now() > last_cut

    if not probe.spin_until(moving_again, 60.0, every=graph.poll, period_s=0.2):
        raise RuntimeError(f"{split}: the robot does not move (last s* {probe.s_star[-1:]})")
    for k in range(cuts):
        probe.spin_sim(rng.uniform(0.4, 1.5))  # the drawn moment, mid-motion (after a stutter of
        # plans at the reconnect the motion may be just starting again: wait for it)
        moving = probe.spin_until(lambda: probe.moving_since(probe.clock - 0.05), 30.0, every=graph.poll)
        t_cut = probe.drain()
        plan_before = probe.plan_now()
        wall_asked = time.time_ns()
        hosts.cut()  # one `ip -batch` process kept running: the link is down within ms of the call
        wall_cut = time.time_ns()
        cut_s = rng.uniform(0.8, 3.5)  # s of sim time; beyond the 3 s lease the participants part
        probe.spin_sim(cut_s / 2)
        direction = -direction  # the operator moves on meanwhile (the link is down: nothing reaches the robot)
        joy.set([0.0, direction * LEVEL, 0.0, 0.0, 0.0, 0.0])
        probe.spin_sim(cut_s / 2)
        t_up = probe.drain()
        wall_up = time.time_ns()
        hosts.restore()
        t_free, last_cut = probe.clock, t_cut
        again = probe.spin_until(moving_again, 60.0, every=graph.poll, period_s=0.2)
        rows.append({"split": split, "t_cut": t_cut, "t_up": t_up, "ip_call_s": (wall_cut - wall_asked) * 1e-9,
                     "wall_cut_ns": wall_cut, "wall_up_ns": wall_up,
                     "plan_before": plan_before,
                     "moving_at_cut": moving, "moving_again": again})
        say(f"{split} cut {k}: sim {t_cut:.2f} s for {cut_s:.2f} s; moving at the cut {moving}, again after {again}")
        if not again:
            break
    joy.set(None)
    probe.spin_sim(1.5)
    return rows


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def analyse(bag: Path, cuts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each cut's figures from the robot's bag, on sim time.

    The cut's sim times are the probe's, taken with its queue drained just before the link is
    changed (TwoHosts changes it within milliseconds: ``ip_call_s`` [wall s] says how long the
    call took). Stamped messages (arm
    commands, ground truth, joints) count by their header stamp (sim time); an unstamped one
    (/cmd_vel, s*, plan chunks) by the stamp of the arm command the recorder took in just before
    it (the controller sends its arm command and /cmd_vel in the same cycle), so that a recorder
    lagging on a loaded machine shifts nothing.
    """
    m = read_messages(bag, ("/cmd_vel", "/arm/joint_velocity_command", "/ground_truth/odom", "/joint_states",
                    "/spacenav/joy", "/mm/perceptive_reference", "/mm/plan"))
    arm = [(r, _stamp(msg), max(map(abs, msg.velocity), default=0.0)) for r, msg in m["/arm/joint_velocity_command"]]
    arm_recv = [r for r, _, _ in arm]

    def sim(receive_ns: int) -> float:
        i = bisect.bisect_right(arm_recv, receive_ns) - 1
        return arm[i][1] if i >= 0 else -math.inf

    commands = ([(sim(r), abs(msg.linear.x) + abs(msg.angular.z)) for r, msg in m["/cmd_vel"]]
                + [(t, v) for _, t, v in arm])
    truth = [(_stamp(msg), msg.pose.pose.position.x, msg.pose.pose.position.y) for _, msg in m["/ground_truth/odom"]]
    joints = []
    for _, msg in m["/joint_states"]:
        by_name = dict(zip(msg.name, msg.position))
        joints.append((_stamp(msg), [by_name[f"arm_joint_{i}"] for i in range(1, 8)]))
    s_star = []
    for r, msg in m["/mm/perceptive_reference"]:
        fields, rows, _ = table_from_msg(msg)
        s_star.append((sim(r), float(rows[-1][fields.index("s_star")]), float(rows[-1][fields.index("plan_t0")])))
    plans = []
    for r, msg in m["/mm/plan"]:
        fields, rows, first = table_from_msg(msg)
        if first == 0 and len(rows):
            plans.append((r, float(rows[0][PLAN_FIELDS.index("t")]), float(rows[0][PLAN_FIELDS.index("base_x")]),
                          float(rows[0][PLAN_FIELDS.index("base_y")])))
    joys = [(r, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) for r, msg in m["/spacenav/joy"]]

    def base_moved(t0: float, t1: float) -> float:
        xy = [(x, y) for t, x, y in truth if t0 <= t < t1]
        return max((math.hypot(x - xy[0][0], y - xy[0][1]) for x, y in xy), default=0.0)

    def arm_moved(t0: float, t1: float) -> float:
        qs = [q for t, q in joints if t0 <= t < t1]
        return max((max(abs(a - b) for a, b in zip(q, qs[0])) for q in qs), default=0.0)

    def plan_at(t: float) -> float:
        names = [p for tt, _, p in s_star if tt <= t]
        return names[-1] if names else math.nan

    out = []
    for cut in cuts:
        t_cut, t_up = cut["t_cut"], cut["t_up"]
        nonzero = [t for t, v in commands if t_cut <= t < t_up and v != 0.0]
        on_old = [s for t, s, p in s_star if t >= t_cut and p == cut["plan_before"]]
        at_cut = [s for t, s, p in s_star if t < t_cut and p == cut["plan_before"]]
        after_up = sorted(t for t, v in commands if t >= t_up and v != 0.0)
        new_plans = [(r, p, x, y) for r, p, x, y in plans if p > t_up]
        start_error = math.nan
        if new_plans:
            _, p, x, y = new_plans[0]
            near = min(truth, key=lambda row: abs(row[0] - p))
            start_error = math.hypot(x - near[1], y - near[2])
        out.append({
            "split": cut["split"], "t_cut": round(t_cut, 3), "cut_s": round(t_up - t_cut, 3),
            "ip_call_s": round(cut["ip_call_s"], 3),
            "moving_at_cut": cut["moving_at_cut"], "moving_again": cut["moving_again"],
            "commands_in_cut": sum(1 for t, _ in commands if t_cut <= t < t_up),
            "zero_after_s": round(max(nonzero) - t_cut, 3) if nonzero else 0.0,
            "nonzero_after_half_s": sum(1 for t in nonzero if t >= t_cut + 0.5),
            # from 0.5 s after the commands are zero (the heavy base coasts to rest meanwhile)
            "base_moved_while_cut_m": base_moved(t_cut + 1.0, t_up),
            "arm_moved_while_cut_rad": arm_moved(t_cut + 1.0, t_up),
            "joys_sent_in_cut_received_in_cut": sum(1 for r, sent in joys if cut["wall_cut_ns"] + 50_000_000 < sent
                                                    and r < cut["wall_up_ns"]),
            "s_before": round(at_cut[-1], 4) if at_cut else math.nan,
            "old_plan_advance_after_cut_m": round(max(on_old) - at_cut[-1], 4) if on_old and at_cut else 0.0,
            # the plan held at the cut, by its name: its backlog must never be driven
            "motion_on_old_plan_after_up": sum(1 for t in after_up if plan_at(t) == cut["plan_before"]),
            "new_plan_after_up": bool(new_plans),
            "new_plan_start_error_m": start_error,
            "moving_again_after_s": round(after_up[0] - t_up, 3) if after_up else math.inf,
        })
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tag", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cuts", type=int, default=10, help="cuts per split")
    parser.add_argument("--seed", type=int, default=17)
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    hosts = TwoHosts(tag=args.tag, workdir=out)  # made by the test; this process only cuts and restores the link

    def say(text: str) -> None:
        print(f"[two hosts {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)

    rng = random.Random(args.seed)
    (out / "logs_operator").mkdir(exist_ok=True)
    config = graph_config(out)
    with_teleop, _ = split_graph(config, (TELEOP,))
    _, robot_all = split_graph(config, ())
    robot_no_teleop = robot_all.with_enabled(TELEOP, False)
    teleop_at_robot = with_teleop.with_enabled(TELEOP, True)
    result: dict[str, Any] = {"cuts": [], "discovery": hosts.env(ROBOT) | {"operator": hosts.env(OPERATOR)}}
    counter = CountingSubscriber(DEFAULT_TOPICS)
    counter.start()
    bag = out / "bag"
    recorder = Graph(recorder_graph(bag, stop_timeout_s=30.0), log_dir=out / "logs")
    robot = Graph(robot_no_teleop, log_dir=out / "logs")
    operator = Graph(with_teleop, log_dir=out / "logs_operator", python=hosts.python(OPERATOR, sys.executable))
    local_teleop = Graph(teleop_at_robot, log_dir=out / "logs")
    joy = RemoteJoy(hosts.command(OPERATOR, []), log=(out / "logs_operator" / "joy.log").open("w"))
    probe = RobotProbe()
    t_start = time.time_ns()
    try:
        recorder.start()
        recorder.wait_ready()
        robot.start()
        operator.start()
        robot.wait_ready(90.0)
        result["operator_seen_from_robot_s"] = round(operator.wait_ready(90.0), 2)  # discovery across the veth
        if not probe.spin_until(lambda: probe.clock > 1.0 and len(probe.commands) > 5, 60.0):
            raise RuntimeError("no /cmd_vel on the robot")
        say("teleop at the operator: up")
        result["cuts"] += run_split(SPLITS[0], hosts, probe, joy, robot, rng, args.cuts, say)
        operator.stop()
        local_teleop.start()
        local_teleop.wait_ready(60.0)
        say("teleop at the robot, Joy at the operator: up")
        result["cuts"] += run_split(SPLITS[1], hosts, probe, joy, robot, rng, args.cuts, say)
    finally:
        t_stop = time.time_ns()
        joy.close()
        probe.close()
        local_teleop.stop()
        operator.stop()
        robot.stop()
        time.sleep(1.0)  # s: the recorder and the counter take what is in flight
        recorder.stop()
        counter.stop()
    result["cuts"] = analyse(bag, result["cuts"])
    digests, _ = read_bag_digests(bag, (t_start, t_stop))
    result["recorder"] = {topic: compare_streams(list(counter.digests.get(topic, [])), digests.get(topic, []))
                          for topic in sorted(set(counter.digests) | set(digests))}
    result["operator_stops_logged"] = (out / "logs" / "motion_plan.log").read_text().count("operator stopped")
    (out / "two_hosts.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
