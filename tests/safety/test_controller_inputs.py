"""coordination_controller as a real process against a scripted world (plan, s*, joints, odom).

Cases 9 (joint limit), 10 (singularity), 11 (stamp policy), 17 (bad /joint_states and /odom),
18 (start-up with no input), 23 (discovery warning at node start) and 16 (a base driver restart). The controller runs on the
system clock here (no stand-in), so the world's stamps and the plan's times are wall time. The
tests share one controller in any order: case 18's windows are taken by the fixture, and the base
driver restart ends with the odometry back at the origin the plans are made at.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin
import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from mm_coordination.model import WholeBodyModel  # noqa: E402
from mm_coordination.nodes.convert import table_msg  # noqa: E402
from mm_coordination.nodes.perceptive_reference import REFERENCE_FIELDS  # noqa: E402
from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_FIELDS, PLAN_QOS, PLAN_TOPIC  # noqa: E402
from mm_coordination.path import path_increment, quat_from_matrix  # noqa: E402
from tests.safety.conftest import Probe, status_values  # noqa: E402

MODEL = WholeBodyModel()
P = MODEL.params
HOME = np.array(P.arm_home, dtype=float)
MARGIN = 0.3  # rad, joint_limit_margin_rad
BRAKING_S = 0.1  # s, joint_limit_braking_s
COND_SLOW, COND_HALT = 50.0, 150.0


def plan_rows(q_path: np.ndarray, duration_s: float, t0: float, base_x: float = 0.0) -> np.ndarray:
    """Plan rows (PLAN_FIELDS) of an arm-only motion through ``q_path`` (k, 7) [rad] in ``duration_s`` [s],
    base at rest at ``(base_x, 0, 0)`` (where the robot stands: a planner begins at it), starting at time
    ``t0`` [s]."""
    base = np.array([base_x, 0.0, 0.0])
    k = len(q_path)
    dt = duration_s / (k - 1)
    poses = [MODEL.ee_pose_in_world(base, q) for q in q_path]
    s = np.zeros(k)
    for i in range(1, k):
        dphi = pin.log3(poses[i].rotation @ poses[i - 1].rotation.T)
        s[i] = s[i - 1] + path_increment(poses[i].translation - poses[i - 1].translation, dphi, 0.3)
    qd = np.gradient(q_path, dt, axis=0)
    p_ee = np.array([pose.translation for pose in poses])
    v_ee = np.gradient(p_ee, dt, axis=0)
    sdot = np.gradient(s, dt)
    rows = []
    for i, q in enumerate(q_path):
        ee_a = MODEL.ee_pose_in_arm_base(q)
        rows.append([s[i], t0 + i * dt, *p_ee[i], *quat_from_matrix(poses[i].rotation), base_x, 0.0, 0.0, 0.0,
                     *q, *ee_a.translation, *quat_from_matrix(ee_a.rotation), 0.0, 0.0, *qd[i], sdot[i],
                     *v_ee[i], 0.0, 0.0, 0.0])
    return np.array(rows)


class World(Probe):
    """Publishes /joint_states, /odom, the plan and s*; records the controller's outputs."""

    def __init__(self) -> None:
        super().__init__("safety_controller_world")
        n = self.node
        self.js_pub = n.create_publisher(JointState, "/joint_states", 10)
        self.odom_pub = n.create_publisher(Odometry, "/odom", 10)
        self.plan_pub = n.create_publisher(Float64MultiArray, PLAN_TOPIC, PLAN_QOS)
        self.ref_pub = n.create_publisher(Float64MultiArray, "/mm/perceptive_reference", LATCHED_QOS)
        self.cmd: list[tuple[float, Twist]] = []
        self.arm: list[tuple[float, JointState]] = []
        self.status: list[DiagnosticArray] = []
        self.measured: list[PoseStamped] = []
        n.create_subscription(Twist, "/cmd_vel", lambda m: self.cmd.append((time.monotonic(), m)), 100)
        n.create_subscription(JointState, "/arm/joint_velocity_command",
                              lambda m: self.arm.append((time.monotonic(), m)), 100)
        n.create_subscription(DiagnosticArray, "/mm/status", self.status.append, 20)
        n.create_subscription(PoseStamped, "/mm/ee_pose_measured", self.measured.append, 20)
        self.q = HOME.copy()
        self.s_star = 0.0
        self.s_end = 0.0
        self.plan_t0 = 0.0  # the plan the s* belongs to (its first row's t)
        self.odom_x = 0.0
        self.stamp_s: float | None = None  # header stamp override [s] (None: now)
        self.joint_order: list[str] | None = None
        self.corrupt: str = ""

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def send_plan(self, rows: np.ndarray) -> None:
        self.plan_pub.publish(table_msg(PLAN_FIELDS, rows, first_row=0))
        self.s_end = float(rows[-1, 0])
        self.plan_t0 = float(rows[0, 1])

    def publish_state(self) -> None:
        now = self.now()
        stamp = now if self.stamp_s is None else self.stamp_s
        names = list(P.wheel_joints) + list(P.arm_joints)
        position = [0.0] * 4 + [float(v) for v in self.q]
        if self.joint_order is not None:
            index = [names.index(nm) for nm in self.joint_order]
            names, position = list(self.joint_order), [position[i] for i in index]
        if self.corrupt == "missing":
            names, position = names[:-1], position[:-1]
        if self.corrupt == "nan":
            position[-2] = math.nan
        js = JointState(name=names, position=position, velocity=[0.0] * len(names))
        js.header.stamp.sec = int(stamp)
        js.header.stamp.nanosec = int((stamp % 1.0) * 1e9)
        odom = Odometry()
        odom.header.stamp = js.header.stamp
        odom.pose.pose.position.x = self.odom_x
        odom.pose.pose.orientation.w = 1.0
        self.odom_pub.publish(odom)
        self.js_pub.publish(js)
        row = np.array([[now, self.s_star, self.s_star, self.s_star, self.s_end, 0.0, self.plan_t0]])
        self.ref_pub.publish(table_msg(REFERENCE_FIELDS, row))

    def run(self, seconds: float) -> None:
        self.spin_for(seconds, every=self.publish_state, period_s=0.01)

    def last_status(self) -> dict[str, str]:
        return status_values(self.status[-1])

    def arm_cmd(self) -> np.ndarray:
        return np.array(self.arm[-1][1].velocity)

    def recent_outputs(self, since: float) -> tuple[list[Twist], list[np.ndarray]]:
        return ([m for t, m in self.cmd if t >= since], [np.array(m.velocity) for t, m in self.arm if t >= since])


@pytest.fixture(scope="module")
def world(start_proc):
    # Case 23, node level: settings that are reported but keep discovery on loopback.
    # This world's arm does not follow the commands (the test sets the joints): to the controller
    # an arm held by an obstacle, which presses only lead_arm_blocked_s ahead and is commanded a
    # tenth as much (docs/coordination.md). The cases here judge inputs and guards on the commands
    # of a free arm, so the held arm's lead is the free one's (the held arm: tests/coordination).
    proc = start_proc("mm_coordination.nodes.coordination_controller",
                      {"status_period_s": 0.05, "joint_limit_margin_rad": MARGIN, "joint_limit_braking_s": BRAKING_S,
                       "singularity_cond_slow": COND_SLOW, "singularity_cond_halt": COND_HALT,
                       "lead_arm_blocked_s": 0.01},
                      env={"ROS_LOCALHOST_ONLY": "1", "ROS_STATIC_PEERS": "127.0.0.1"})
    w = World()
    assert w.spin_until(lambda: len(w.cmd) > 3, 30.0), "controller published nothing:\n" + proc.log()
    w.proc = proc
    # Case 18's windows, here so that no test depends on running first: 0.5 s with nothing from the
    # world, then 0.5 s with measurements but no plan and no s*.
    w.spin_for(0.5)
    w.no_input = w.recent_outputs(0.0)
    t = time.monotonic()
    w.spin_for(0.5, every=lambda: (w.js_pub.publish(JointState(name=list(P.arm_joints), position=list(HOME))), None))
    w.measurements_only = w.recent_outputs(t)
    yield w
    w.close()


def test_case18_start_up_without_input_is_zero_and_finite(world: World) -> None:
    cmds, arms = world.no_input  # the fixture's first 0.5 s: nothing published by the world yet
    assert len(cmds) > 10 and len(arms) > 10
    for m in cmds:
        assert m.linear.x == 0.0 and m.angular.z == 0.0
    assert all(np.all(a == 0.0) for a in arms)
    # measurements but no plan and no s*: still zero, no NaN
    cmds, arms = world.measurements_only
    assert cmds and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in cmds)
    assert all(np.all(np.isfinite(a)) and np.all(a == 0.0) for a in arms)


def test_case23_discovery_settings_are_warned_at_start(world: World) -> None:
    log = world.proc.log()
    assert "DISCOVERY NOT LOCALHOST-ONLY" in log
    assert "ROS_LOCALHOST_ONLY=1" in log and "ROS_STATIC_PEERS=127.0.0.1" in log


def _limit_path() -> np.ndarray:
    target = HOME.copy()
    target[1] = P.arm_limits.upper[1] + 0.4  # beyond the limit: the plan pushes joint 2 into it
    return np.array([HOME + lam * (target - HOME) for lam in np.linspace(0.0, 1.0, 200)])


def _set_on_path(world: World, path: np.ndarray, rows: np.ndarray, i: int) -> None:
    world.q = path[i].copy()
    world.s_star = float(rows[i, 0])


def test_case9_motion_toward_a_joint_limit_stops_at_the_margin(world: World) -> None:
    path = _limit_path()
    rows = plan_rows(path, 4.0, world.now())
    world.send_plan(rows)
    upper = P.arm_limits.upper[1]
    far = int(np.argmin(np.abs(path[:, 1] - (upper - 3.0 * MARGIN))))
    _set_on_path(world, path, rows, far)
    world.run(1.0)
    assert world.arm_cmd()[1] > 0.02, f"the plan must drive joint 2 toward its limit: {world.arm_cmd()}"
    assert world.last_status()["joint_limit"] == ""
    reported = []
    for q2 in np.linspace(upper - 2.0 * MARGIN, upper - 0.5 * MARGIN, 5):
        _set_on_path(world, path, rows, int(np.argmin(np.abs(path[:, 1] - q2))))
        world.run(0.5)
        bound = max(0.0, (upper - MARGIN - world.q[1]) / BRAKING_S)
        qd = [a[1] for a in world.recent_outputs(time.monotonic() - 0.25)[1]]
        assert qd and max(qd) <= bound + 1e-9, (world.q[1], max(qd), bound)
        status = world.last_status()
        if status["joint_limit"] == "arm_joint_2":
            assert "joint_limit: arm_joint_2" in status["_message"]
            reported.append(float(world.q[1]))
    assert reported, "the guard never acted on joint 2"
    assert world.arm_cmd()[1] <= 0.0


def _singular_path() -> np.ndarray:
    scales = np.linspace(1.0, 0.0, 400)
    return np.array([np.array([0.0, HOME[1] * a, 0.0, HOME[3] * a, 0.0, HOME[5] * a, 0.0]) for a in scales])


def test_case10_approaching_a_singularity_slows_then_halts(world: World) -> None:
    path = _singular_path()
    rows = plan_rows(path, 6.0, world.now())
    world.send_plan(rows)
    conds = []
    for i in range(len(path)):
        s = np.linalg.svd(MODEL.jacobian_arm_world(np.zeros(3), path[i]), compute_uv=False)
        conds.append(s[0] / s[-1] if s[-1] > 0 else math.inf)
    conds = np.array(conds)
    speeds, rises = {}, {}
    for label, cond in (("ok", 20.0), ("slowing", 0.5 * (COND_SLOW + COND_HALT)), ("halted", 1.3 * COND_HALT)):
        i = int(np.argmin(np.abs(conds - cond)))
        _set_on_path(world, path, rows, i)
        # s_ref never jumps ahead: wait until it has caught up with the new s* (reported in the status)
        assert world.spin_until(lambda: bool(world.status) and float(world.last_status().get("s_ref", -1.0))
                                >= world.s_star - 1e-3, 15.0, every=world.publish_state), world.last_status()
        world.run(0.5)
        status = world.last_status()
        qdot = world.arm_cmd()
        speeds[label] = float(np.linalg.norm(qdot))
        rises[label] = _condition_rate(path[i], qdot)
        assert status["singularity"] == label, (label, str(status))
        if label != "ok":
            assert "singularity" in status["_message"]
    assert speeds["ok"] > 0.01, speeds
    assert 0.0 < speeds["slowing"] < speeds["ok"], speeds
    # Slowing still moves into the singularity, slower; halted, what is left of the command (the
    # arm holding the EE) no longer raises the condition number, to first order.
    assert rises["slowing"] > 0.0, rises
    assert rises["halted"] <= 1e-3 * rises["slowing"], rises


def _condition_rate(q: np.ndarray, qdot: np.ndarray, h: float = 1e-6) -> float:
    """d cond / dt along the arm command ``qdot`` at ``q`` (central difference) [1/s]."""
    def cond(x: np.ndarray) -> float:
        s = np.linalg.svd(MODEL.jacobian_arm_world(np.zeros(3), x), compute_uv=False)
        return float(s[0] / s[-1])
    return (cond(q + h * qdot) - cond(q - h * qdot)) / (2.0 * h)


def _good_motion(world: World) -> None:
    path = _singular_path()[:150]  # far from the singularity
    rows = plan_rows(path, 4.0, world.now(), world.odom_x)
    world.send_plan(rows)
    _set_on_path(world, path, rows, 20)


def test_case11_stamps_are_not_trusted_receive_time_decides(world: World) -> None:
    for stamp in (0.0, 1.0, 2.0e9):  # zero, far in the past, far in the future [s]
        # A plan begun now each time: the pause below comes close to the 1 s of silence that is
        # an odometry restart (MeasuredState), after which a plan of before is not tracked, and a
        # loaded machine can stretch it past that.
        _good_motion(world)
        world.stamp_s = stamp
        world.run(0.6)
        assert np.linalg.norm(world.arm_cmd()) > 0.01, f"stamp {stamp}: fresh input must be used"
        # a future stamp must not keep a dead input alive: stop publishing
        t_stop = time.monotonic()
        world.spin_for(0.8)
        late = world.recent_outputs(t_stop + 0.5)[1]
        assert late and all(np.all(a == 0.0) for a in late), f"stamp {stamp}: not zero after inputs stopped"
    world.stamp_s = None


def test_case17_bad_joint_states_and_odom_jumps_are_rejected(world: World) -> None:
    _good_motion(world)
    world.run(0.5)
    assert np.linalg.norm(world.arm_cmd()) > 0.01
    # out of order: mapped by name, measured EE pose is that of the true configuration
    names = list(P.wheel_joints) + list(P.arm_joints)
    world.joint_order = list(reversed(names))
    world.run(0.5)
    assert np.linalg.norm(world.arm_cmd()) > 0.01
    expected = MODEL.ee_pose_in_world(np.zeros(3), world.q).translation
    p = world.measured[-1].pose.position
    assert np.allclose([p.x, p.y, p.z], expected, atol=1e-6)
    world.joint_order = None
    for corrupt, text in (("missing", "missing joints arm_joint_7"), ("nan", "non-finite position")):
        world.corrupt = corrupt
        world.run(0.8)
        late = world.recent_outputs(time.monotonic() - 0.3)[1]
        assert late and all(np.all(a == 0.0) for a in late), corrupt
        assert text in world.last_status()["last_input_error"], world.last_status()
        world.corrupt = ""
        world.run(0.5)
        assert np.linalg.norm(world.arm_cmd()) > 0.01, f"no recovery after {corrupt}"
    world.odom_x = 2.0  # a 2 m odometry jump
    world.run(0.8)
    late_cmd, late_arm = world.recent_outputs(time.monotonic() - 0.3)
    assert late_arm and all(np.all(a == 0.0) for a in late_arm)
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in late_cmd)
    assert "jumped" in world.last_status()["last_input_error"]
    assert "odom: position jumped" in world.proc.log()
    world.odom_x = 0.0


def test_case16_base_driver_restart_holds_until_a_plan_begun_since(world: World) -> None:
    """A base driver restarted on wall time, with no clock to run backwards. The state falls silent, then /odom begins again 1.2 m away (a wheel
    odometry restarted at its origin). The controller takes the new pose, but holds still rather
    than track the plan made in the old odometry frame; a plan begun since the restart is tracked."""
    _good_motion(world)
    world.run(0.5)
    assert np.linalg.norm(world.arm_cmd()) > 0.01
    world.spin_for(1.5)  # the driver is down: no /joint_states, no /odom
    world.odom_x = 1.2
    t_back = time.monotonic()
    world.run(1.0)
    late_cmd, late_arm = world.recent_outputs(t_back + 0.3)
    assert late_arm and all(np.all(a == 0.0) for a in late_arm), "tracked a plan of the old frame"
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in late_cmd)
    assert "odometry restarted" in world.proc.log()
    assert world.last_status()["status"] == "no_plan", world.last_status()  # the old plan does not count
    _good_motion(world)  # a plan begun now
    world.run(0.8)
    assert np.linalg.norm(world.arm_cmd()) > 0.01, world.last_status()
    # the driver restarts once more, back at the origin the other tests' plans are made at
    world.spin_for(1.5)
    world.odom_x = 0.0
    world.run(0.5)
    _good_motion(world)
    world.run(0.8)
    assert np.linalg.norm(world.arm_cmd()) > 0.01, world.last_status()
