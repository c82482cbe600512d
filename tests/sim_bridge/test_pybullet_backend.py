"""Physics tests of the PyBullet stand-in: base slip and lag, odometry drift, obstacles, arm loops.

Numbers checked against independent expectations: commanded speeds through J_u, the configured
time constants, the robot's limits from robot_params().
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from mm_description import robot_params
from mm_sim_bridge import BaseDynamicsConfig, SimConfig
from mm_sim_bridge.pybullet_backend import PyBulletBackend

P = robot_params()


@pytest.fixture(scope="module")
def sim():
    backend = PyBulletBackend(SimConfig(base=BaseDynamicsConfig(lag_time_constant_s=0.5,
                                                                start_delay_s=0.3)))
    yield backend
    backend.close()


@pytest.fixture
def fresh(sim):
    sim.reset()
    return sim


def upright(state) -> bool:
    x, y, z, w = state.orientation_base_in_world
    return 1.0 - 2.0 * (x * x + y * y) > math.cos(math.radians(5.0))  # base z axis tilt < 5 deg


def test_rest_within_1mm_over_2s(fresh) -> None:
    s0 = fresh.state()
    fresh.step(2.0)
    s1 = fresh.state()
    assert np.linalg.norm(s1.position_base_in_world - s0.position_base_in_world) < 1e-3
    assert abs(s1.yaw_base_in_world - s0.yaw_base_in_world) < 1e-3
    assert np.max(np.abs(s1.q_arm_rad - np.array(P.arm_home))) < 1e-3


def test_stopped_base_holds_its_pose_after_a_turn(fresh) -> None:
    """A drive at a zero target brakes: after a drive and a turn the stopped base stays put.

    Bullet's soft velocity motors at a zero target let it creep at ~0.1 mm/s and ~0.2 mrad/s
    indefinitely: 1.1 mm and 1.6 mrad over these 8 s before the drive held its sides, 0.25 mm and
    0.2 mrad with the hold.
    """
    fresh.set_base_velocity(0.2, 0.3)
    fresh.step(2.0)
    fresh.set_base_velocity(0.0, 0.0)
    fresh.step(4.0)  # the lag decays and the base slides to rest
    s0 = fresh.state()
    fresh.step(8.0)
    s1 = fresh.state()
    assert np.linalg.norm(s1.position_base_in_world[:2] - s0.position_base_in_world[:2]) < 5e-4
    assert abs(s1.yaw_base_in_world - s0.yaw_base_in_world) < 6e-4


def test_reset_puts_base_link_at_the_pose(sim) -> None:
    s = sim.reset((1.0, -2.0, 0.7))
    assert s.position_base_in_world[:2] == pytest.approx([1.0, -2.0], abs=2e-3)
    assert abs(s.position_base_in_world[2]) < 2e-3  # base_link on the ground, not the COM
    assert s.yaw_base_in_world == pytest.approx(0.7, abs=2e-3)
    assert (s.odometry.x_m, s.odometry.y_m) == pytest.approx((s.position_base_in_world[0],
                                                              s.position_base_in_world[1]))


def test_straight_drive_settles_within_5_percent_and_odometry_agrees(fresh) -> None:
    v_cmd = 0.4  # m/s
    fresh.set_base_velocity(v_cmd, 0.0)
    fresh.step(0.25)
    assert fresh.state().linear_velocity_base_in_base[0] < 0.02  # dead start: not moving yet
    fresh.step(0.3 + 5 * 0.5)  # dead start + 5 lag time constants
    s = fresh.state()
    assert s.linear_velocity_base_in_base[0] == pytest.approx(v_cmd, rel=0.05)
    assert upright(s)
    # no slip when driving straight: odometry matches the ground truth
    err = math.hypot(s.odometry.x_m - s.position_base_in_world[0],
                     s.odometry.y_m - s.position_base_in_world[1])
    travelled = s.position_base_in_world[0]
    assert travelled > 0.8
    assert err < 0.01 * travelled
    assert abs(s.odometry.yaw_rad - s.yaw_base_in_world) < 0.01


def test_turning_slips_effective_track_wider_than_geometric(fresh) -> None:
    """At the geometric track (chi = 1) the achieved yaw rate falls short: chi_eff > 1."""
    w_geometric = 0.5  # rad/s
    u = 0.5 * w_geometric * P.track_m / P.wheel_radius_m
    fresh.set_wheel_sides(-u, u)
    fresh.step(4.0)
    w = fresh.state().angular_velocity_base_in_base[2]
    chi_eff = w_geometric / w
    assert 1.2 < chi_eff < 2.0, chi_eff
    assert upright(fresh.state())


def test_cmd_vel_with_model_chi_roughly_achieves_omega(fresh) -> None:
    fresh.set_base_velocity(0.3, 0.4)  # driver uses chi = robot_params().slip_factor
    fresh.step(4.0)
    s = fresh.state()
    # The true chi varies with the motion, as on a real skid-steer: measured with the drive's PI
    # wheel loop, 1.2 in this drive-and-turn, 1.7 turning slowly on the spot, 1.3 turning fast.
    # One model chi (1.5) is therefore right to within about 30 %, not better.
    assert s.angular_velocity_base_in_base[2] == pytest.approx(0.4, rel=0.3)
    # base_link is not the centre of rotation while skidding (measured +10 % while turning).
    assert s.linear_velocity_base_in_base[0] == pytest.approx(0.3, rel=0.15)


def test_odometry_with_geometric_track_drifts_under_slip() -> None:
    from mm_sim_bridge import OdometryConfig

    backend = PyBulletBackend(SimConfig(odometry=OdometryConfig(slip_factor=1.0)))
    try:
        backend.set_base_velocity(0.3, 0.5)
        backend.step(4.0)
        s = backend.state()
        yaw_err = abs(math.remainder(s.odometry.yaw_rad - s.yaw_base_in_world, 2 * math.pi))
        assert yaw_err > 0.3  # the driver's chi = 1 over-estimates the turn
        pos_err = math.hypot(s.odometry.x_m - s.position_base_in_world[0],
                             s.odometry.y_m - s.position_base_in_world[1])
        assert pos_err > 0.05
    finally:
        backend.close()


def test_base_obstacle_stops_and_release_resumes(fresh) -> None:
    fresh.set_base_velocity(0.3, 0.0)
    fresh.step(2.0)
    assert fresh.state().linear_velocity_base_in_base[0] > 0.2
    fresh.block_base(True)
    fresh.step(1.5)
    s = fresh.state()
    x_blocked = s.position_base_in_world[0]
    assert abs(s.linear_velocity_base_in_base[0]) < 0.01
    assert s.base_blocked and upright(s)
    fresh.step(1.0)
    assert abs(fresh.state().position_base_in_world[0] - x_blocked) < 0.01
    # the wheels spin against the wall: the odometry runs away from the truth
    assert fresh.state().odometry.x_m - fresh.state().position_base_in_world[0] > 0.1
    fresh.block_base(False)
    fresh.step(2.0)
    s = fresh.state()
    assert not s.base_blocked
    assert s.linear_velocity_base_in_base[0] > 0.2
    assert s.position_base_in_world[0] > x_blocked + 0.2


def _ee_speed(sim) -> float:
    return float(np.linalg.norm(sim.ee_position_in_world()[1]))


def test_arm_obstacle_stops_and_release_resumes(fresh) -> None:
    qd = np.zeros(7)
    qd[3] = -0.4  # elbow: the EE moves up and back
    fresh.set_arm_velocities(qd)
    fresh.step(0.3)
    assert _ee_speed(fresh) > 0.05
    fresh.block_arm(True)
    fresh.step(0.5)
    s = fresh.state()
    assert s.arm_blocked
    assert abs(s.qd_arm_radps[3]) < 0.05
    q_blocked = s.q_arm_rad.copy()
    fresh.step(0.5)
    assert abs(fresh.state().q_arm_rad[3] - q_blocked[3]) < 0.02
    fresh.block_arm(False)
    fresh.step(0.3)
    assert fresh.state().qd_arm_radps[3] == pytest.approx(-0.4, rel=0.05)


@pytest.mark.parametrize("joint, speed", [(0, 0.4), (1, 0.4), (3, 0.4), (3, -0.4)],
                         ids=["sideways", "along_the_ee_axis", "elbow_out", "elbow_in"])
def test_arm_slab_goes_the_gap_from_the_robot(fresh, joint: int, speed: float) -> None:
    """Whatever the EE's direction, the slab goes ``arm_gap_m`` from the robot's nearest link, and
    an EE moving along its own axis meets it after travelling about the gap."""
    qd = np.zeros(7)
    qd[joint] = speed
    fresh.set_arm_velocities(qd)
    fresh.step(0.3)
    fresh.block_arm(True)
    gap = fresh.config.obstacles.arm_gap_m
    assert fresh.obstacle_clearance_m("arm") == pytest.approx(gap, abs=2e-4)
    if joint == 1:
        p_placed = fresh.ee_position_in_world()[0]
        fresh.step(0.3)
        assert _ee_speed(fresh) < 0.01
        assert np.linalg.norm(fresh.ee_position_in_world()[0] - p_placed) < gap + 0.005


def test_arm_velocity_loop_time_constant(fresh) -> None:
    tau = fresh.config.arm.time_constant_s
    qd = np.zeros(7)
    qd[0] = 1.0
    fresh.set_arm_velocities(qd)
    fresh.step(tau)
    assert fresh.state().qd_arm_radps[0] == pytest.approx(1.0 - math.exp(-1.0), abs=0.08)
    fresh.step(5 * tau)
    assert fresh.state().qd_arm_radps[0] == pytest.approx(1.0, abs=0.03)


def test_arm_limits_respected(fresh) -> None:
    lim = P.arm_limits
    qd = np.zeros(7)
    qd[0] = 50.0  # far beyond the velocity limit
    qd[5] = 2.0
    fresh.set_arm_velocities(qd)
    top = 0.0
    for _ in range(150):  # 1.5 s: joint 6 reaches its upper limit
        fresh.step(0.01)
        s = fresh.state()
        top = max(top, abs(s.qd_arm_radps[0]))
        assert np.all(s.q_arm_rad <= np.array(lim.upper) + 1e-3)
        assert np.all(s.q_arm_rad >= np.array(lim.lower) - 1e-3)
    assert top <= lim.velocity[0] * 1.02
    assert fresh.state().q_arm_rad[5] > lim.upper[5] - 0.05


def test_events_schedule_blocks_base(sim) -> None:
    from mm_sim_bridge import EventSchedule

    sim.schedule = EventSchedule.from_entries([{"time_s": 0.5, "action": "block_base"},
                                               {"time_s": 1.0, "action": "unblock_base"}])
    try:
        sim.reset()
        sim.step(0.6)
        assert sim.state().base_blocked
        sim.step(0.5)
        assert not sim.state().base_blocked
    finally:
        sim.schedule = EventSchedule()


def test_step_raises_no_warnings(fresh, capfd) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fresh.set_base_velocity(0.3, 0.3)
        fresh.set_arm_velocities([0.2] * 7)
        fresh.step(0.5)
        fresh.state()
    out, err = capfd.readouterr()
    assert "warning" not in (out + err).lower()
    assert "error" not in (out + err).lower()


def test_motor_force_limit_is_the_configured_one() -> None:
    """Independent check of the torque limit: joint 7 accelerates at effort / inertia.

    PyBullet scales a motor's force limit by its sub-step count; the backend compensates. With
    a tiny effort, joint 7 (axis through its link's centre of mass, so no gravity torque)
    accelerates at tau / I_zz of the links it carries.
    """
    from mm_sim_bridge import ArmDynamicsConfig

    scale = 1e-3  # joint 7: 20 N m x 1e-3 = 0.02 N m
    backend = PyBulletBackend(SimConfig(arm=ArmDynamicsConfig(
        time_constant_s=0.0, effort_scale=scale, position_gain_per_s=0.0)))
    try:
        izz = 0.0012 + 0.000225  # arm_link_7 + ee_link about the joint axis [kg m^2] (URDF)
        accel = P.arm_limits.effort[6] * scale / izz  # rad/s^2
        qd = np.zeros(7)
        qd[6] = 2.0  # rad/s, never reached in the window
        backend.set_arm_velocities(qd)
        backend.step(0.05)
        expected = accel * 0.05
        assert backend.state().qd_arm_radps[6] == pytest.approx(expected, rel=0.15)
    finally:
        backend.close()


def test_arm_pushing_an_obstacle_with_full_shoulder_torque_does_not_turn_the_base(fresh) -> None:
    """Joint 1 at full effort (150 N m) against the slab: the arm stops, the base holds.

    The push is ~240 N at ~0.8 m ahead of the base centre, below what the wheel-ground
    friction of the ~130 kg base resists; the base creeps by at most a few degrees.
    """
    qd = np.zeros(7)
    qd[0] = 0.4  # rad/s: the EE moves sideways
    fresh.set_arm_velocities(qd)
    fresh.step(0.3)
    fresh.block_arm(True)
    s0 = fresh.state()
    fresh.step(3.0)
    s = fresh.state()
    assert abs(s.qd_arm_radps[0]) < 0.05  # the obstacle stops joint 1
    assert abs(s.q_arm_rad[0] - s0.q_arm_rad[0]) < 0.15
    assert abs(s.yaw_base_in_world - s0.yaw_base_in_world) < 0.05  # rad (~3 deg)
    assert abs(s.angular_velocity_base_in_base[2]) < 0.01  # rad/s (was 0.23 before the fix)
    assert np.linalg.norm(s.position_base_in_world[:2] - s0.position_base_in_world[:2]) < 0.03
    assert upright(s)
