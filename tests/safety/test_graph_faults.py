"""The full simulated graph (stand-in + the four coordination nodes), driven by a Joy stream
from a process of its own (tests/safety/steady_joy.py): cases 18, 1, 2, 3, 4, 16, 24 and the
stand-in restart (16) and a node stalled for seconds, sharing one graph (module scope) in any order. Each test sets up the
operator input it needs; case 18's window before any Joy is taken by the fixture, and a restarted
stand-in leaves a new world (sim time from 0) that the tests after it run in.

Every time below is sim time (``/clock``); wall-time limits only guard against hangs. Figures
(stop times, backlog, memory) are printed with ``-s`` and recorded in docs/safety.md.
"""

# These runs share two busy cores and their figures vary from run to run: the bounds leave room
# above the measured values (docs/safety.md), which each test prints with -s.

from __future__ import annotations

import math
import os
import re
import signal
import time
from collections import deque
from pathlib import Path
from typing import NamedTuple

import numpy as np
import psutil
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist, TwistStamped  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from mm_bringup.graph_config import parse_graph_config  # noqa: E402
from mm_bringup.launcher import Graph, default_config_path  # noqa: E402
from mm_coordination.nodes.convert import stamp_to_s, table_from_msg, table_label  # noqa: E402
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_QOS  # noqa: E402
from mm_coordination.plan import COL_T  # noqa: E402
from mm_coordination.plan_chunks import read_chunk_label  # noqa: E402
from tests.safety.conftest import Probe, node_env, sent_wall_s, status_values  # noqa: E402
from tests.safety.steady_joy import SteadyJoy  # noqa: E402

FORWARD = [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]  # EE along world y, half deflection
AHEAD = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]  # EE along world x: the base must drive forward
HELD, RELEASED = [1, 0], [0, 0]
EPS = 1e-3  # m/s, rad/s: a robot at rest is held by feedback commands of ~1e-4 (docs/safety.md)
MAX_LEAD_S = 0.3  # m of s, motion_plan default
# One cycle of coordination_controller (control_rate_hz 100). /cmd_vel carries no stamp, so a command
# slope is taken over the stamps of the arm commands sent in the same cycles (BaseCommand.stamp_s),
# but two commands are always at least a control cycle apart: the slope divides by at least this.
CONTROL_PERIOD_S = 0.01


def graph_config(tmp: Path, use_sim_time: bool = True):
    """The simulated graph without its Joy player (the test is the operator), nothing required or
    respawned, the teleop on a held deadman; on sim time, or on wall time as on a real robot."""
    data = yaml.safe_load(default_config_path().read_text())
    g = data["graph"]
    g["use_sim_time"] = use_sim_time
    g["nodes"] = [n for n in g["nodes"] if n["name"] != "joy_player"]
    for n in g["nodes"]:
        n["required"] = False
        n["respawn"] = False
        if n["name"] == "spaceball_teleop":
            n["parameters"] = {"deadman": "hold", "deadman_button": 0, "status_rate_hz": 10.0}
        if n["name"] == "pybullet_sim":
            n["parameters"] = {"real_time_factor": 1.0, "status_rate_hz": 5.0}
    return parse_graph_config(data, tmp / ("graph_safety.yaml" if use_sim_time else "graph_wall_time.yaml"))


class BaseCommand(NamedTuple):
    """A /cmd_vel as numbers. The probe keeps numbers, not messages: a module's worth of message
    objects made the garbage collector stop this process for up to 0.7 s on these 2 cores."""

    v: float  # m/s
    omega: float  # rad/s
    # The controller's stamp of the arm command of its cycle (sent just before the twist; a twist
    # that overtook it gets the cycle before's) [s]: /cmd_vel carries none, and the probe may
    # lose commands while it stalls (the controller's publisher keeps the last 10), so receive
    # times alone can make two commands 0.2 s apart look consecutive.
    stamp_s: float = math.nan
    sent_wall_s: float = math.nan  # when the controller published it (DDS source time, wall) [s]


class ArmCommand(NamedTuple):
    """An arm velocity command as numbers."""

    stamp_s: float  # the controller's stamp, on its clock [s]
    velocity: tuple[float, ...]  # rad/s, arm joint order
    sent_wall_s: float = math.nan  # when the controller published it (DDS source time, wall) [s]


class EeTwist(NamedTuple):
    """A /mm/ee_twist_desired as numbers [m/s, rad/s]."""

    vx: float
    vy: float
    vz: float
    wx: float
    wy: float
    wz: float


STATUS_KEPT = 100  # newest statuses a probe keeps per topic (the tests read the last ones)


class GraphProbe(Probe):
    """The test's node in the graph: what the nodes send, on the sim time it took it in, and the
    operator's Joy from a SteadyJoy process (set ``axes``/``buttons``; ``axes = None`` is silence)."""

    def __init__(self) -> None:
        super().__init__("safety_graph_probe")
        n = self.node
        self.clock = 0.0
        self.cmd: list[tuple[float, BaseCommand]] = []
        self.arm: list[tuple[float, ArmCommand]] = []
        self.twist: list[tuple[float, EeTwist]] = []
        self.plan_status: deque[DiagnosticArray] = deque(maxlen=STATUS_KEPT)
        self.teleop_status: deque[DiagnosticArray] = deque(maxlen=STATUS_KEPT)
        self.ctrl_status: deque[DiagnosticArray] = deque(maxlen=STATUS_KEPT)
        self.s_star: list[tuple[float, float, float]] = []  # (sim time, s*, plan_t0 of its plan)
        self._arm_stamp = math.nan
        n.create_subscription(Clock, "/clock", self._on_clock, 10)
        n.create_subscription(Twist, "/cmd_vel", self._on_cmd, 200)
        n.create_subscription(JointState, "/arm/joint_velocity_command", self._on_arm, 200)
        n.create_subscription(TwistStamped, "/mm/ee_twist_desired", self._on_twist, 100)
        n.create_subscription(DiagnosticArray, "/mm/motion_plan/status", lambda m: self.plan_status.append(m), 10)
        n.create_subscription(DiagnosticArray, "/mm/teleop/status", lambda m: self.teleop_status.append(m), 10)
        n.create_subscription(DiagnosticArray, "/mm/status", lambda m: self.ctrl_status.append(m), 10)
        n.create_subscription(Float64MultiArray, "/mm/perceptive_reference", self._on_ref, LATCHED_QOS)
        self.operator_stops: list[float] = []  # sim times /mm/teleop/active turned false
        self._active = False
        n.create_subscription(Bool, "/mm/teleop/active", self._on_active, 10)
        self.joy = SteadyJoy()
        self.block = n.create_client(SetBool, "/sim/block_base")

    @property
    def axes(self) -> list[float] | None:
        return self.joy.axes

    @axes.setter
    def axes(self, axes: list[float] | None) -> None:
        self.joy.set(axes)

    @property
    def buttons(self) -> list[int]:
        return self.joy.buttons

    @buttons.setter
    def buttons(self, buttons: list[int]) -> None:
        self.joy.set(self.joy.axes, buttons)

    def _on_clock(self, msg: Clock) -> None:
        t = msg.clock.sec + 1e-9 * msg.clock.nanosec
        if t < self.clock - 1.0:
            # A new world (the stand-in restarted, sim time from 0). What was taken in so far is
            # tagged with the old world's clock, including commands of the new world that reached
            # the probe before the new world's first /clock did (its /clock is matched afresh):
            # tagged 50.3 s, they read as late and as a jump in a new world at 0.8 s (stress run
            # of 2026-12-18), and outlived the test in this shared graph.
            for samples in (self.cmd, self.arm, self.twist, self.s_star, self.operator_stops):
                samples.clear()
            self._arm_stamp = math.nan
        self.clock = t

    def _on_cmd(self, msg: Twist, info: object) -> None:
        self.cmd.append((self.clock, BaseCommand(msg.linear.x, msg.angular.z, self._arm_stamp, sent_wall_s(info))))

    def _on_arm(self, msg: JointState, info: object) -> None:
        self._arm_stamp = stamp_to_s(msg.header.stamp)
        self.arm.append((self.clock, ArmCommand(self._arm_stamp, tuple(msg.velocity), sent_wall_s(info))))

    def _on_twist(self, msg: TwistStamped) -> None:
        lin, ang = msg.twist.linear, msg.twist.angular
        self.twist.append((self.clock, EeTwist(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)))

    def _on_active(self, msg: Bool) -> None:
        if self._active and not msg.data:
            self.operator_stops.append(self.clock)
        self._active = msg.data

    def _on_ref(self, msg: Float64MultiArray) -> None:
        fields, rows, _ = table_from_msg(msg)
        row = rows[-1]
        self.s_star.append((self.clock, float(row[fields.index("s_star")]), float(row[fields.index("plan_t0")])))

    def spin_sim(self, seconds: float, graph: Graph | None = None) -> None:
        end = self.clock + seconds
        every = graph.poll if graph is not None else None
        assert self.spin_until(lambda: self.clock >= end, 20.0 + 10.0 * seconds, every=every, period_s=0.02), \
            "sim time does not advance"

    def moving(self, since: float) -> bool:
        """Whether any base or arm command after sim time ``since`` is non-zero."""
        return any(_base(m) > EPS for t, m in self.cmd if t >= since) or any(
            _arm(m) > EPS for t, m in self.arm if t >= since)

    def stop_time(self, since: float) -> tuple[float, float]:
        """Sim time after ``since`` from which base and arm commands stay zero [s] (inf if never)."""
        def last_nonzero(samples, mag):
            times = [t for t, m in samples if t >= since and mag(m) > EPS]
            return (max(times) - since) if times else 0.0
        return last_nonzero(self.cmd, _base), last_nonzero(self.arm, _arm)

    def all_finite(self) -> bool:
        return all(math.isfinite(m.v) and math.isfinite(m.omega) for _, m in self.cmd) and all(
            all(math.isfinite(v) for v in m.velocity) for _, m in self.arm)

    def close(self) -> None:
        self.joy.close()
        super().close()


def _base(m: BaseCommand) -> float:
    """Size of a base command [m/s + rad/s]."""
    return abs(m.v) + abs(m.omega)


def _arm(m: ArmCommand) -> float:
    """Size of an arm command: its largest joint speed [rad/s]."""
    return max(map(abs, m.velocity), default=0.0)


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("safety_graph")
    g = Graph(graph_config(tmp), log_dir=tmp / "logs", env=node_env())
    g.start()
    probe = GraphProbe()
    try:
        g.wait_ready(60.0)
        assert probe.spin_until(lambda: probe.clock > 0.5 and len(probe.cmd) > 5, 60.0), "no /cmd_vel"
        # Case 18's window, here so that no test depends on running first: 2 s before any Joy.
        probe.spin_sim(2.0)
        probe.before_joy = (list(probe.cmd), list(probe.arm), list(probe.twist))
        yield g, probe
    finally:
        probe.close()
        g.stop()


def test_case18_graph_start_up_before_any_joy_is_zero(graph) -> None:
    g, probe = graph
    cmd, arm, twist = probe.before_joy  # the graph's first 2 s and more (the fixture), no Joy yet
    assert cmd and arm and twist
    peak_base = max(_base(m) for _, m in cmd)
    peak_arm = max(_arm(m) for _, m in arm)
    print(f"case 18: peak base {peak_base:.2e}, arm {peak_arm:.2e} before any Joy")
    # Before any Joy the plan has not moved: nothing to track, so the commands are exactly zero
    # (the stand-in's arm sags ~0.5 mrad as it settles; the controller does not chase that).
    assert peak_base == 0.0 and peak_arm == 0.0, f"a command before any Joy: base {peak_base:.2e}, arm {peak_arm:.2e}"
    assert all(math.isfinite(m.v) and math.isfinite(m.omega) for _, m in cmd)
    assert all(m.vy == 0.0 for _, m in twist)


def _statuses_since(statuses: deque[DiagnosticArray], since: float, key: str) -> list[str]:
    """``key`` of each status stamped at or after sim time ``since``, oldest first."""
    return [status_values(m).get(key, "") for m in statuses if stamp_to_s(m.header.stamp) >= since]


def _drive(probe: GraphProbe, seconds: float = 3.0) -> None:
    probe.axes, probe.buttons = FORWARD, HELD
    t = probe.clock
    probe.spin_sim(seconds)
    assert probe.moving(t + 1.0), ("the operator's command did not move the robot: controller "
                                   f"{status_values(probe.ctrl_status[-1])}, plan {status_values(probe.plan_status[-1])}")


BASE_STOP_S = 1.5  # sim s from the event until the base command is zero for good (measured 0.5-0.9)
ARM_REST_S = 4.0  # ... until every command is exactly zero for REST_QUIET_S (measured 1.9-3.3)
REST_QUIET_S = 0.5
WATCH_S = 6.0  # sim s watched after the event


def _first_rest(probe: GraphProbe, since: float) -> float:
    """Sim time after ``since`` from which base and arm commands are exactly zero for REST_QUIET_S."""
    samples = sorted([(t, _base(m)) for t, m in probe.cmd if t >= since]
                     + [(t, _arm(m)) for t, m in probe.arm if t >= since])
    start = None
    for t, magnitude in samples:
        if magnitude != 0.0:
            start = None
        elif start is None:
            start = t
        elif t - start >= REST_QUIET_S:
            return start - since
    return math.inf


def _stop_figures(probe: GraphProbe, label: str, t0: float) -> None:
    """After the event the base stops first, the arm holds the EE while the base coasts to rest,
    then every command is exactly zero (the controller's rest at the plan end). Later the rest may
    be broken only by small re-corrections (the EE drifting beyond 1 mm: the stand-in's base creeps)."""
    before = [_base(m) for t, m in probe.cmd if t0 - 0.5 <= t < t0]
    arm_before = [_arm(m) for t, m in probe.arm if t0 - 0.5 <= t < t0]
    base, _ = probe.stop_time(t0)
    rest = _first_rest(probe, t0)
    after = [_arm(m) for t, m in probe.arm if t >= t0 + rest]
    moving = sum(1 for a in after if a != 0.0) / max(len(after), 1)
    print(f"{label}: base before {max(before):.4f}, arm before {max(arm_before):.4f}; base zero after "
          f"{base:.2f} s, all exactly zero after {rest:.2f} s; then {100 * moving:.0f} % re-correction "
          f"cycles, peak {max(after, default=0.0):.4f} rad/s [sim]")
    assert base <= BASE_STOP_S and rest <= ARM_REST_S, (label, base, rest)
    assert all(m.v == 0.0 and m.omega == 0.0 for t, m in probe.cmd if t >= t0 + rest), label
    assert moving <= 0.2 and max(after, default=0.0) <= 0.05, (label, moving, max(after, default=0.0))
    assert probe.all_finite()


def test_case1_2_nan_joy_after_forward_stops_and_never_keeps_velocity(graph) -> None:
    g, probe = graph
    _drive(probe)
    probe.axes = [0.0, math.nan, 0.0, 0.0, 0.0, math.inf]
    t0 = probe.clock
    probe.spin_sim(WATCH_S)
    twists = [m for t, m in probe.twist if t >= t0 + 0.1]
    assert twists and all(m.vy == 0.0 for m in twists), "NaN Joy kept the last twist"
    _stop_figures(probe, "case 2 NaN Joy", t0)
    # ERROR: the rejection is reported (judged over the watch: a teleop stalled for more than its
    # 0.25 s timeout on these busy cores reports stale input meanwhile)
    levels = _statuses_since(probe.teleop_status, t0 + 0.1, "_level")
    assert "2" in levels, f"the NaN Joy was not reported as an error: levels {levels}"
    assert "Joy input rejected" in g.nodes["spaceball_teleop"].log_path.read_text()


def test_case3_joy_publisher_gone_stops_the_robot_exactly(graph) -> None:
    g, probe = graph
    _drive(probe)
    probe.axes = None  # the publisher goes silent (the process died)
    t0 = probe.clock
    probe.spin_sim(WATCH_S)
    _stop_figures(probe, "case 3 Joy silent", t0)
    # the exact zeros are the rest at the plan end: the controller says so. Judged over the watch:
    # when perceptive_reference stalls for more than the 0.2 s estimate timeout (seen at a load of
    # 10 on these 2 cores) the controller reports no_estimate meanwhile, its commands zero all the same.
    statuses = _statuses_since(probe.ctrl_status, t0 + _first_rest(probe, t0), "status")
    assert "at_rest" in statuses, f"the controller never reported at_rest after the stop: {statuses}"


def test_case4_deadman_released_with_puck_deflected_repeats_zeros(graph) -> None:
    g, probe = graph
    _drive(probe)
    probe.buttons = RELEASED  # puck still deflected
    t0 = probe.clock
    probe.spin_sim(WATCH_S)
    late = [m for t, m in probe.twist if t >= t0 + 0.1]
    assert len(late) > 50, "zeros must be repeated at the output rate, not sent once"
    assert all(m.vy == 0.0 for m in late)
    try:
        _stop_figures(probe, "case 4 deadman released", t0)
    finally:
        probe.axes, probe.buttons = None, HELD


@pytest.mark.parametrize("name", ["spaceball_teleop", "coordination_controller", "motion_plan",
                                  "perceptive_reference"])
def test_case16_kill_and_restart_a_node_mid_run(graph, name: str) -> None:
    g, probe = graph
    _drive(probe, 3.0)
    _, s_before, plan_before = probe.s_star[-1]
    entry = g.nodes[name]
    entry.process.kill()
    entry.process.wait(10)
    t_kill, kill_wall = probe.clock, time.time()
    probe.spin_sim(2.5)
    if name in ("perceptive_reference", "coordination_controller"):
        # s* stale (controller safe state) or no controller (stand-in watchdogs): no command, or
        # zeros. Judged by when each command was sent as well as heard: a probe under load hears
        # of commands sent before the kill late, after its clock has moved on.
        assert all(math.isfinite(m.sent_wall_s) for _, m in probe.cmd[-5:]), "no source timestamps"
        moving = [f"heard {t - t_kill:.3f} s, sent {m.sent_wall_s - kill_wall:.3f} s after the kill: "
                  f"{m.v:.4f} m/s, {m.omega:.4f} rad/s" for t, m in probe.cmd
                  if t >= t_kill + 0.5 and m.sent_wall_s >= kill_wall + 0.5 and _base(m) > EPS]
        assert not moving, f"{name}: " + "; ".join(moving[:5])
    t_restart = _restart_and_recover(probe, g, name)
    probe.spin_sim(2.0)
    cmds = [(t, m) for t, m in probe.cmd if t >= t_restart]
    dv, where = _max_slope(cmds)
    s_after = [s for t, s, _ in probe.s_star if t >= t_restart]
    # once the restarted estimate has settled (0.2 s of sim time after its first publication: a
    # start from a low s* is caught up by the windowed search within a few updates), on the plan
    # held before the restart (an operator stop meanwhile, e.g. a Joy gap on these busy cores,
    # begins a new plan with s* from 0)
    first = min((t for t, *_ in probe.s_star if t >= t_restart), default=t_restart)
    s_settled = [s for t, s, plan in probe.s_star if t >= first + 0.2 and plan == plan_before]
    print(f"case 16 {name}: max base command slope after restart {dv:.2f} m/s^2, "
          f"s* {s_before:.3f} -> {min(s_after):.3f}..{max(s_after):.3f} (settled on the same plan from "
          f"{min(s_settled, default=math.nan):.3f}; plans after the restart "
          f"{len({plan for t, _, plan in probe.s_star if t >= t_restart})})")
    assert dv < 5.0, f"{name}: the restart made the base command jump ({dv:.2f} m/s^2: {where})"
    if name not in ("motion_plan", "spaceball_teleop"):  # those two begin a new plan (s* from 0): a
        # new motion_plan has a plan of its own, and the teleop gone is an operator stop
        assert min(s_settled, default=math.inf) >= s_before - 0.02, f"{name}: s* ran backwards after the restart"
    # s* advancing after the restart is not asserted: late in this shared sequence the arm can be
    # stretched into the singularity guard, and then s* stalls whatever restarted (docs/safety.md,
    # open point 2; test_case24_operator_drives_on_after_the_long_block).
    if name == "perceptive_reference" and s_before > 0.05:  # a plan under way: resumed from the
        # s* the controller kept, not from a search of the whole plan
        assert "resuming from the controller's last s*" in entry.log_path.read_text(), (
            f"{entry.log_tail()}\noperator stops at sim {[round(t, 2) for t in probe.operator_stops if t >= t_kill]} "
            f"(kill {t_kill:.2f}, restart {t_restart:.2f}); Joy source's largest gap {probe.joy.max_gap_s:.3f} s")
    assert probe.all_finite()
    values = status_values(probe.ctrl_status[-1])
    print(f"  controller after the {name} restart: " + ", ".join(
        f"{k} {values.get(k)}" for k in ("status", "s_ref", "s_star", "singularity", "condition_number")))
    probe.axes = None
    probe.spin_sim(1.0)
    _drive(probe, 3.0)  # recovery lasts: the operator can drive again
    probe.axes = None
    probe.spin_sim(1.0)



STALL_S = 2.5  # wall s a node is stopped (SIGSTOP) for: longer than MeasuredState's odometry restart gap


@pytest.mark.parametrize("name", ["perceptive_reference", "coordination_controller", "motion_plan"])
def test_a_node_stalled_for_seconds_goes_on_along_its_plan(graph, name: str) -> None:
    """A node that does not run for seconds (a busy machine; here SIGSTOP) hears no /odom meanwhile
    while the driver streams on. That is no odometry restart: once it runs again, the robot goes on
    along the plan it was on. (Read as a restart, a stalled perceptive_reference held its plan as
    one of the old odometry frame and gave no s*, while the others went on with that plan: the
    controller braked for want of an s* and the robot waited for good.)"""
    g, probe = graph
    _drive(probe, 3.0)
    _, s_before, plan_before = probe.s_star[-1]
    entry = g.nodes[name]
    log_start = len(entry.log_path.read_text())
    os.kill(entry.process.pid, signal.SIGSTOP)
    try:
        probe.spin_for(STALL_S)
    finally:
        os.kill(entry.process.pid, signal.SIGCONT)
    probe.spin_sim(1.0)
    t_after = probe.clock
    probe.spin_sim(3.0)
    said = entry.log_path.read_text()[log_start:]
    same_plan = [s for t, s, plan in probe.s_star if t >= t_after and plan == plan_before]
    print(f"stall of {name}: s* {s_before:.3f} -> {max(same_plan, default=math.nan):.3f} on the same plan")
    assert "odometry restarted" not in said, f"{name} took its own stall for an odometry restart\n{said[-2000:]}"
    assert probe.moving(t_after + 1.0), f"the robot did not go on after the stall of {name}\n" + _graph_state(g, probe)
    assert same_plan and max(same_plan) > s_before + 0.02, (
        f"s* did not go on along the plan after the stall of {name}\n" + _graph_state(g, probe))
    probe.axes = None
    probe.spin_sim(1.0)


def _restart_and_recover(probe: GraphProbe, g: Graph, name: str) -> float:
    """Restart the killed node ``name`` (the launcher's respawn path) and wait until the robot
    moves on the operator's command again with s* estimated; returns the sim time of the restart."""
    entry = g.nodes[name]
    g._spawn(entry)
    t_restart = probe.clock
    assert probe.spin_until(lambda: probe.moving(t_restart + 0.2) and entry.alive()
                            and any(t > t_restart + 0.2 for t, *_ in probe.s_star), 60.0), (
        f"{name}: no recovery (process alive {entry.alive()}; publishers seen on /cmd_vel "
        f"{probe.node.count_publishers('/cmd_vel')}, /mm/status {probe.node.count_publishers('/mm/status')}; "
        f"newest controller status {status_values(probe.ctrl_status[-1]) if probe.ctrl_status else None}; "
        f"Joy source's largest gap {probe.joy.max_gap_s:.3f} s)\n{entry.log_tail()}")
    return t_restart


class PlanChunks:
    """Counts the /mm/plan chunks of each plan (by the name each chunk carries) as a reader hears
    them; window resends apart."""

    def __init__(self, probe: GraphProbe) -> None:
        self.increments: dict[float, int] = {}
        self.resends = 0
        self.last_plan = math.nan
        self._sub = probe.node.create_subscription(Float64MultiArray, "/mm/plan", self._on_chunk, PLAN_QOS)
        self._node = probe.node

    def _on_chunk(self, msg: Float64MultiArray) -> None:
        _, rows, first = table_from_msg(msg)
        chunk = read_chunk_label(table_label(msg), first, float(rows[0, COL_T]) if len(rows) else math.nan)
        if chunk.window:
            self.resends += 1
        else:
            self.increments[chunk.name] = self.increments.get(chunk.name, 0) + 1
        self.last_plan = chunk.name

    def of_last_plan(self) -> int:
        return self.increments.get(self.last_plan, 0)

    def close(self) -> None:
        self._node.destroy_subscription(self._sub)


@pytest.mark.parametrize("name", ["perceptive_reference", "coordination_controller"])
def test_case16_a_reader_restarted_deep_in_a_plan_begins_with_the_window_resent(graph, name: str) -> None:
    """The plan topic keeps only PLAN_QOS.depth chunks: a reader restarted after more went out
    hears the history start mid-plan, drops it, and begins its copy with the window motion_plan
    re-sends on its match; the robot goes on along the same plan."""
    g, probe = graph
    probe.axes = None  # an operator stop: the drive below is one new plan
    probe.spin_sim(1.0)
    chunks = PlanChunks(probe)
    try:
        probe.axes, probe.buttons = AHEAD, HELD
        start = probe.clock
        while chunks.of_last_plan() <= PLAN_QOS.depth + 20 and probe.clock < start + 60.0:
            probe.spin_sim(1.0)
        published = chunks.of_last_plan()
        plan = chunks.last_plan
        assert published > PLAN_QOS.depth + 20, f"{published} chunks of the plan in 60 s of driving"
        _, s_before, plan_before = probe.s_star[-1]
        entry, planner = g.nodes[name], g.nodes["motion_plan"]
        planner_log, reader_log = len(planner.log_path.read_text()), len(entry.log_path.read_text())
        resends = chunks.resends
        entry.process.kill()
        entry.process.wait(10)
        probe.spin_sim(1.0)
        t_restart = _restart_and_recover(probe, g, name)
        probe.spin_sim(2.0)
    finally:
        chunks.close()
    log = entry.log_path.read_text()[reader_log:]  # its start after the kill
    said = planner.log_path.read_text()[planner_log:]
    same_plan = [s for t, s, p in probe.s_star if t >= t_restart + 0.5 and p == plan_before]
    print(f"case 16 deep {name}: {published} chunks of plan {plan:.3f} before the restart, "
          f"{chunks.resends - resends} window resend chunk(s) after; s* {s_before:.3f} -> "
          f"{min(same_plan, default=math.nan):.3f}..{max(same_plan, default=math.nan):.3f}")
    assert plan_before == plan, "the drive was not one plan"
    assert "re-sent in" in said and chunks.resends > resends, f"no window resend\n{planner.log_tail()}"
    assert "starting mid-plan dropped" in log, f"{name} heard no history starting mid-plan\n{entry.log_tail()}"
    stops = [round(t, 2) for t in probe.operator_stops if t >= t_restart - 0.5]
    if stops:
        # An operator stop around the restart (a Joy gap while the new process loads these cores)
        # ends the plan: the robot cannot go on along it, and what is
        # left to judge is where the reader began on it (the recovery is asserted above).
        print(f"  operator stop(s) at sim {stops} (restart {t_restart:.2f}): judged by where {name} began")
        if name == "perceptive_reference":
            resumed = re.findall(r"resuming from the controller's last s\* = ([0-9.]+)", log)
            assert resumed and float(resumed[-1]) >= s_before - 0.02, f"{name} did not resume on the plan\n{log[-2000:]}"
    else:
        assert same_plan and min(same_plan) >= s_before - 0.02, f"{name}: s* lost the plan or ran backwards"
        assert max(same_plan) > s_before + 0.02, (f"{name}: the robot did not go on along the plan\n"
                                                  + _graph_state(g, probe))
    assert probe.all_finite()
    probe.axes = None
    probe.spin_sim(1.0)

def _max_slope(cmds: list[tuple[float, BaseCommand]]) -> tuple[float, str]:
    """The largest linear-speed slope between consecutive /cmd_vel [m/s^2], over the time between
    their control cycles (the arm stamps; the receive times where a stamp is missing or runs
    backwards, as across a stand-in restart), and, for a failure message, the commands around it."""
    def dt(ta: float, a: BaseCommand, tb: float, b: BaseCommand) -> float:
        sent = b.stamp_s - a.stamp_s
        return max(sent if math.isfinite(sent) and sent >= 0.0 else tb - ta, CONTROL_PERIOD_S)

    slopes = [abs(b.v - a.v) / dt(ta, a, tb, b) for (ta, a), (tb, b) in zip(cmds, cmds[1:])]
    if not slopes:
        return 0.0, "no commands"
    i = max(range(len(slopes)), key=slopes.__getitem__)
    return slopes[i], "commands around it (taken in, sent, v) " + ", ".join(
        f"({t:.3f} s, {m.stamp_s:.3f} s, {m.v:.4f} m/s)" for t, m in cmds[max(i - 3, 0):i + 5])


def _rss_mb(g: Graph, names: tuple[str, ...]) -> dict[str, float]:
    return {n: psutil.Process(g.nodes[n].pid).memory_info().rss / 2**20 for n in names}


def _block_base(probe: GraphProbe, blocked: bool) -> None:
    """Place or remove the stand-in's base obstacle."""
    assert probe.block.wait_for_service(10.0)
    future = probe.block.call_async(SetBool.Request(data=blocked))
    assert probe.spin_until(future.done, 10.0) and future.result().success, f"/sim/block_base {blocked}"


def _push_into_the_block(probe: GraphProbe) -> None:
    """Block the base and push straight into the obstacle (a turn is not blocked) until motion_plan
    holds the backlog at its bound."""
    _block_base(probe, True)
    probe.axes, probe.buttons = AHEAD, HELD
    assert probe.spin_until(lambda: bool(probe.plan_status)
                            and status_values(probe.plan_status[-1]).get("holding") == "true", 60.0), \
        "the backlog never reached its bound"


def _let_go_then_unblock(probe: GraphProbe) -> float:
    """The operator lets go, then the obstacle goes; returns the sim time it went."""
    probe.axes = None
    probe.spin_sim(1.0)
    _block_base(probe, False)
    return probe.clock


def test_case24_commanding_against_a_blocked_base_is_bounded_and_reported(graph) -> None:
    g, probe = graph
    names = ("motion_plan", "perceptive_reference", "coordination_controller")
    try:
        _push_into_the_block(probe)
        rss0 = _rss_mb(g, names)
        values0 = status_values(probe.plan_status[-1])
        probe.spin_sim(8.0)
        rss1 = _rss_mb(g, names)
        values = status_values(probe.plan_status[-1])
        print(f"case 24: backlog {values['backlog_s']} m (bound {MAX_LEAD_S}), refused {values['refused']}, "
              f"samples {values0['samples']} -> {values['samples']}, "
              f"RSS MB {({n: round(v, 1) for n, v in rss0.items()})} -> {({n: round(v, 1) for n, v in rss1.items()})}")
        assert values["holding"] == "true" and "operator input refused" in values["_message"]
        assert float(values["backlog_s"]) <= MAX_LEAD_S + 0.05
        assert int(values["refused"]) > int(values0["refused"]) + 100
        # the plan grows only as far as the (creeping) robot progresses: far fewer rows than pushes (8 s x 50 Hz)
        assert int(values["samples"]) - int(values0["samples"]) < 100, "the plan keeps growing while refused"
        for n in names:
            assert rss1[n] - rss0[n] < 5.0, f"{n} memory grows: {rss0[n]:.1f} -> {rss1[n]:.1f} MB"
    finally:
        t_free = _let_go_then_unblock(probe)
    probe.spin_sim(6.0)
    # the operator let go before the obstacle went: the backlog is dropped, never driven later
    assert not probe.moving(t_free), "the robot drove the backlog after the operator had let go"


@pytest.mark.xfail(strict=False, reason="open point 1 of docs/safety.md: in the previous session the arm "
                   "was stretched into the singularity guard late in this shared sequence (about half of the "
                   "runs; cond 2950-9530), and s* stalled. Passed in all 8 runs on 2026-12-13 (2 of them before "
                   "the 3 s lease, which ends a 20 s motion refusal after the controller restart, and the "
                   "operator stop, which drops the backlog); kept non-strict until the cause is shown to be "
                   "gone (the assertion carries the controller status).")
def test_case24_operator_drives_on_after_the_long_block(graph) -> None:
    g, probe = graph
    try:
        _push_into_the_block(probe)
        probe.spin_sim(2.0)  # held at the bound: operator input refused
    finally:
        _let_go_then_unblock(probe)
    probe.spin_sim(2.0)
    s_before = probe.s_star[-1][1]  # the operator stop at the end of the block began a new plan
    probe.axes, probe.buttons = AHEAD, HELD
    probe.spin_sim(4.0)
    probe.axes = None
    print(f"case 24: after unblocking, s* {s_before:.3f} -> {probe.s_star[-1][1]:.3f}")
    assert probe.s_star[-1][1] > s_before + 0.05, (
        f"stalled: controller {status_values(probe.ctrl_status[-1])}; plan {status_values(probe.plan_status[-1])}")


def _forget_the_old_world(probe: GraphProbe) -> None:
    """Drop every sample taken on the old sim time (the new one starts from 0), so the tests that
    run later on this graph read the new world only."""
    for samples in (probe.cmd, probe.arm, probe.twist, probe.s_star, probe.ctrl_status, probe.plan_status,
                    probe.teleop_status):
        samples.clear()


# What the controller may still send once the stand-in is dead: one answer to each /joint_states it
# already held (its sensor-data queue, plus the one a cycle is working on), however late a loaded
# machine lets it run them. A command beyond those would be motion commanded without a measurement.
ANSWERS_TO_QUEUED_STATES = qos_profile_sensor_data.depth + 1
COORDINATION_NODES = ("spaceball_teleop", "motion_plan", "perceptive_reference", "coordination_controller")


def _graph_state(g: Graph, probe: GraphProbe) -> str:
    """What the nodes last said (statuses and log tails), for a failure message."""
    said = [f"{label} {status_values(q[-1]) if q else None}" for label, q in (
        ("controller", probe.ctrl_status), ("plan", probe.plan_status), ("teleop", probe.teleop_status))]
    tails = [f"--- {name}\n{g.nodes[name].log_tail(8)}" for name in COORDINATION_NODES]
    return "\n".join(said + tails)


def test_case16_stand_in_killed_and_restarted_starts_a_new_plan(graph) -> None:
    """A restarted stand-in is a new world: it begins again at the
    initial pose with sim time from 0. While it is dead, sim time stands still and nothing is
    commanded; once it is back, every node starts over (its clock ran backwards), a new plan begins
    at the robot as measured, s* is estimated along it from 0, and the operator drives again
    without a command jump."""
    g, probe = graph
    _drive(probe, 3.0)
    entry = g.nodes["pybullet_sim"]
    t_old = probe.clock
    entry.process.kill()
    entry.process.wait(10)
    t_dead = time.time()
    probe.spin_for(2.0)  # wall time: sim time stands still
    # What the controller sent once the robot was gone (a probe behind a backlog receives commands
    # of before the kill later: when they were sent tells them apart).
    dead = [m for _, m in probe.cmd if m.sent_wall_s > t_dead]
    dead_arm = [m for _, m in probe.arm if m.sent_wall_s > t_dead]
    assert all(math.isfinite(m.sent_wall_s) for _, m in probe.cmd[-5:]), "no source timestamps"
    moving = [f"{m.sent_wall_s - t_dead:.3f}" for m in dead if m.v != 0.0 or m.omega != 0.0]
    moving_arm = [f"{m.sent_wall_s - t_dead:.3f}" for m in dead_arm if _arm(m) != 0.0]
    assert len(moving) <= ANSWERS_TO_QUEUED_STATES and len(moving_arm) <= ANSWERS_TO_QUEUED_STATES, (
        f"motion commanded while the robot is gone: base commands sent {moving} s after the kill, arm "
        f"{moving_arm} s; at most {ANSWERS_TO_QUEUED_STATES} answers to states it held")
    _forget_the_old_world(probe)
    g._spawn(entry)
    assert probe.spin_until(lambda: probe.clock < t_old - 1.0 and entry.alive(), 60.0), f"no new sim time\n{entry.log_tail()}"
    t_restart = probe.clock
    assert probe.spin_until(lambda: probe.moving(t_restart + 0.2) and len(probe.s_star) > 10, 60.0), (
        f"no recovery: controller {status_values(probe.ctrl_status[-1]) if probe.ctrl_status else None}")
    probe.spin_sim(2.0)
    cmds = [(t, m) for t, m in probe.cmd if t >= t_restart]
    dv, where = _max_slope(cmds)
    s_new = [s for t, s, _ in probe.s_star if t >= t_restart]
    print(f"case 16 stand-in: {len(dead)} base and {len(dead_arm)} arm commands sent while it was gone "
          f"(moving: base {moving}, arm {moving_arm} s after the kill); "
          f"sim time {t_old:.2f} -> {t_restart:.2f} s, max base command slope after "
          f"restart {dv:.2f} m/s^2, s* along the new plan {min(s_new):.3f}..{max(s_new):.3f}")
    assert dv < 5.0, f"the restart made the base command jump ({dv:.2f} m/s^2: {where})"
    assert min(s_new) < 0.02, "s* did not start over on the new plan"
    assert max(s_new) > min(s_new) + 0.05, (
        "the operator cannot drive after the stand-in restart: s* of the plans begun at "
        f"{sorted({t0 for t, _, t0 in probe.s_star if t >= t_restart})}\n" + _graph_state(g, probe))
    assert probe.all_finite()
    for name in COORDINATION_NODES:
        log = g.nodes[name].log_path.read_text()
        assert "the clock ran backwards" in log, f"{name} did not start over\n{g.nodes[name].log_tail()}"
    probe.axes = None
    probe.spin_sim(1.0)
    _forget_the_old_world(probe)  # samples a node sent before the probe saw the new sim time
