"""Pure checks of mm_coordination.safety and a property-based fuzz of the controller inputs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mm_coordination.control import Measurement, make_controller
from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.convert import MAX_JOINT_POSITION_RAD
from mm_coordination.nodes.state import MAX_ODOM_POSITION_M
from mm_coordination.perceptive import Estimate
from mm_coordination.plan import PlanConfig, PlanGenerator
from mm_coordination.redundancy import velocity_limits
from mm_coordination.safety import (
    JointLimitGuard,
    SingularityGuard,
    condition_number,
    discovery_warnings,
    publisher_count_problem,
    warn_discovery,
)

SAFE = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "42"}


@pytest.mark.parametrize("env, match", [
    ({"ROS_DOMAIN_ID": "42"}, "unset"),
    ({**SAFE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, "SUBNET"),
    ({**SAFE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}, "SYSTEM_DEFAULT"),
    ({**SAFE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "WIDE"}, "not a known value"),
    ({**SAFE, "ROS_LOCALHOST_ONLY": "1"}, "deprecated"),
    ({"ROS_LOCALHOST_ONLY": "0", "ROS_DOMAIN_ID": "42"}, "whole subnet"),
    ({**SAFE, "ROS_STATIC_PEERS": "10.0.0.2"}, "10.0.0.2"),
    ({**SAFE, "ROS_DOMAIN_ID": "0"}, "default domain"),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "default domain"),
    ({**SAFE, "CYCLONEDDS_URI": "file:///x.xml"}, "CYCLONEDDS_URI"),
])
def test_case23_discovery_check_flags_every_widening_setting(env: dict[str, str], match: str) -> None:
    problems = discovery_warnings(env)
    assert any(match in p for p in problems), problems


def test_case23_project_defaults_are_quiet_and_warnings_are_logged() -> None:
    assert discovery_warnings(SAFE) == []
    assert discovery_warnings({**SAFE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}) == []
    lines: list[str] = []

    class Logger:
        def warning(self, message: str) -> None:
            lines.append(message)

    assert warn_discovery(Logger(), {**SAFE, "ROS_STATIC_PEERS": "h"}) and lines[0].startswith("DISCOVERY NOT")


PROJECT_PROFILE = Path(__file__).resolve().parents[2] / "ros_ws/src/mm_bringup/config/fastdds.xml"


def test_case23_the_project_lease_profile_is_quiet_and_any_other_profile_is_reported(tmp_path: Path) -> None:
    assert discovery_warnings({**SAFE, "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROJECT_PROFILE)}) == []
    peers = tmp_path / "peers.xml"
    peers.write_text(PROJECT_PROFILE.read_text().replace(
        "<builtin>", "<builtin><initialPeersList><locator><udpv4><address>10.0.0.2</address></udpv4>"
        "</locator></initialPeersList>"))
    problems = discovery_warnings({**SAFE, "FASTRTPS_DEFAULT_PROFILES_FILE": str(peers)})
    assert len(problems) == 1 and "initialPeersList" in problems[0] and "widen" in problems[0], problems
    missing = discovery_warnings({**SAFE, "FASTDDS_DEFAULT_PROFILES_FILE": str(tmp_path / "none.xml")})
    assert len(missing) == 1 and "cannot be read" in missing[0], missing
    broken = tmp_path / "broken.xml"
    broken.write_text("<profiles><participant>")
    assert "cannot be read" in discovery_warnings({**SAFE, "FASTRTPS_DEFAULT_PROFILES_FILE": str(broken)})[0]


def test_case13_publisher_count_rule() -> None:
    assert publisher_count_problem("/cmd_vel", 1) is None
    assert publisher_count_problem("/cmd_vel", 0) is None
    assert "2 publishers on /cmd_vel" in publisher_count_problem("/cmd_vel", 2)


def test_case9_joint_limit_guard_brakes_to_the_margin_and_lets_go_away() -> None:
    guard = JointLimitGuard([-1.0, -1.0], [1.0, 1.0], margin_rad=0.1, braking_time_s=0.1)
    q, dt = np.array([0.0, 0.0]), 0.001
    for _ in range(5000):  # push both joints toward +limit at 2 rad/s
        q = q + guard.apply(q, np.array([2.0, -2.0])).qdot * dt
    assert np.all(q <= 0.9 + 1e-9) and np.all(q >= -0.9 - 1e-9)
    assert q[0] > 0.89 and q[1] < -0.89  # it got there
    verdict = guard.apply(q, np.array([2.0, -2.0]))
    assert verdict.stopped == (0, 1) and np.all(np.abs(verdict.qdot) < 0.2)
    away = guard.apply(q, np.array([-2.0, 2.0]))
    assert np.allclose(away.qdot, [-2.0, 2.0]) and away.stopped == ()
    bad = guard.apply(np.array([math.nan, 0.0]), np.array([1.0, 1.0]))
    assert np.all(bad.qdot == 0.0)
    with pytest.raises(ValueError, match="margin"):
        JointLimitGuard([-1.0], [1.0], margin_rad=0.0)


def test_case10_singularity_guard_slows_then_halts_and_allows_backing_out() -> None:
    guard = SingularityGuard(50.0, 150.0)
    assert guard.factor(20.0, 21.0).state == "ok"
    slowing = guard.factor(100.0, 101.0)
    assert slowing.state == "slowing" and slowing.scale == pytest.approx(0.5)
    assert guard.factor(200.0, 201.0).state == "halted" and guard.factor(200.0, 201.0).scale == 0.0
    assert guard.factor(200.0, 190.0).scale == 1.0  # moving out of it
    assert guard.factor(math.inf, math.inf).scale == 0.0
    assert guard.factor(math.nan, 1.0).state == "halted"
    assert condition_number(np.eye(3)) == pytest.approx(1.0)
    assert condition_number(np.zeros((2, 2))) == math.inf
    with pytest.raises(ValueError):
        SingularityGuard(100.0, 50.0)


# ------------------------------------------------------------------------------------------ fuzz
MODEL = WholeBodyModel()
LIMITS = velocity_limits(MODEL)
P = MODEL.params


def _plan():
    gen = PlanGenerator(MODEL, PlanConfig(), base_pose=np.zeros(3), q_arm=np.array(P.arm_home), t0=0.0, d0=0.0)
    for _ in range(100):
        gen.push(np.array([0.05, 0.1, 0.0, 0.0, 0.0, 0.1]), 0.02)
    return gen.plan


PLAN = _plan()
_bad = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e6, 1e6),
                 st.sampled_from([0.0, 1e300, -1e300, math.nan, math.inf, -math.inf]))
# mostly plausible values (so the laws really run), often a wild one
wild = st.one_of(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), _bad)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(method=st.sampled_from(["perceptive", "perceptive_paper", "traditional"]),
       base=st.lists(wild, min_size=3, max_size=3), vel=st.lists(wild, min_size=2, max_size=2),
       q=st.lists(wild, min_size=7, max_size=7), d=wild, s_star=wild, t_est=wild, t_meas=wild,
       t_now=st.floats(0.0, 2.0), dt=st.one_of(st.just(0.01), wild), steps=st.integers(1, 4))
def test_fuzz_controller_never_raises_never_non_finite_never_over_limits(
        method, base, vel, q, d, s_star, t_est, t_meas, t_now, dt, steps) -> None:
    # The nodes hand the laws only validated measurements (MeasuredState: finite values, |x|, |y| <=
    # MAX_ODOM_POSITION_M); wild measurement values are fuzzed through that validation instead.
    base = [b if math.isfinite(b) and abs(b) <= MAX_ODOM_POSITION_M else 0.0 for b in base]
    vel = [v if math.isfinite(v) else 0.0 for v in vel]
    q = [x if math.isfinite(x) and abs(x) <= MAX_JOINT_POSITION_RAD else 0.0 for x in q]
    controller = make_controller(method, MODEL)
    ran = 0
    guard = JointLimitGuard(P.arm_limits.lower, P.arm_limits.upper)
    sing = SingularityGuard()
    measurement = Measurement(t_meas, np.array(base), np.array(vel), d, np.array(q))
    estimate = Estimate(s_b=s_star, s_a=s_star, s_star=s_star, reason="tracking", s_end=PLAN.s_end, t=t_est,
                        cost_b=0.0, cost_a=0.0)
    if math.isfinite(t_meas) and abs(t_meas) < 3.0:  # fresh measurements and s* most of the time
        measurement = measurement._replace(t=t_now)
        estimate = estimate._replace(t=t_now)
    with np.errstate(all="ignore"):
        for k in range(steps):
            command = controller.step(PLAN, measurement, estimate, t_now, dt)
            ran += not command.safe_stop
            u = np.concatenate([command.u_wheels, command.qdot_arm])
            assert np.all(np.isfinite(u)) and math.isfinite(command.v) and math.isfinite(command.omega)
            assert np.all(np.abs(u) <= LIMITS * (1 + 1e-9))
            assert abs(command.v) <= P.base_max_linear_mps + 1e-9
            assert abs(command.omega) <= P.base_max_angular_radps + 1e-9
            filtered = guard.apply(measurement.q_arm, command.qdot_arm).qdot
            verdict = sing.factor(condition_number(np.array(q).reshape(1, 7)), math.inf)
            assert np.all(np.isfinite(filtered)) and np.all(np.abs(filtered) <= np.abs(command.qdot_arm) + 1e-12)
            assert 0.0 <= verdict.scale <= 1.0
    RAN.append(ran)


RAN: list[int] = []


def test_fuzz_reached_the_control_laws() -> None:
    """The fuzz above is only worth something if many examples ran a law (not just the safe stop)."""
    if not RAN:  # the order is free (-p randomly): this test may come first, so it runs the fuzz
        test_fuzz_controller_never_raises_never_non_finite_never_over_limits()
    assert sum(1 for r in RAN if r) >= 20, RAN


@pytest.mark.parametrize("method", ["perceptive", "perceptive_paper"])
def test_perceptive_law_safe_stops_on_non_finite_heading(method: str) -> None:
    controller = make_controller(method, MODEL)
    measurement = Measurement(0.0, np.array([0.0, 0.0, math.inf]), np.zeros(2), 0.0, np.array(P.arm_home))
    estimate = Estimate(s_b=0.0, s_a=0.0, s_star=0.0, reason="tracking", s_end=PLAN.s_end, t=0.0,
                        cost_b=0.0, cost_a=0.0)
    command = controller.step(PLAN, measurement, estimate, 0.0, 0.01)
    assert command.safe_stop


@given(x=st.floats(allow_nan=True, allow_infinity=True), y=st.floats(allow_nan=True, allow_infinity=True),
       yaw=st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=100, deadline=None)
def test_fuzz_odometry_validation_lets_only_sane_poses_through(x: float, y: float, yaw: float) -> None:
    from nav_msgs.msg import Odometry

    from mm_coordination.nodes.convert import MessageError
    from mm_coordination.nodes.state import MeasuredState

    msg = Odometry()
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    with np.errstate(invalid="ignore"):
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = float(np.sin(0.5 * yaw)), float(np.cos(0.5 * yaw))
    state = MeasuredState(P.arm_joints)
    try:
        state.on_odom(msg, 0.0)
    except MessageError:
        assert state.base_pose is None
        return
    assert np.all(np.isfinite(state.base_pose)) and np.all(np.abs(state.base_pose[:2]) <= MAX_ODOM_POSITION_M)
