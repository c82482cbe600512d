"""Whole-body kinematics: Jacobians vs finite differences of the FK, and FK/J_m vs PyBullet."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mm_coordination.model import WholeBodyModel, j_adm, pose_error, yaw_of
from mm_description import robot_params

N_CONFIGS = 60
STEP = 1e-6  # finite-difference step [m or rad]


@pytest.fixture(scope="module")
def model() -> WholeBodyModel:
    return WholeBodyModel()


def random_configs(n: int, seed: int = 7) -> list[tuple[np.ndarray, np.ndarray]]:
    params = robot_params()
    rng = np.random.default_rng(seed)
    lower = np.array(params.arm_limits.lower)
    upper = np.array(params.arm_limits.upper)
    out = []
    for _ in range(n):
        base = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
        out.append((base, rng.uniform(lower, upper)))
    return out


def twist_by_central_difference(pose_plus: pin.SE3, pose_minus: pin.SE3, step: float) -> np.ndarray:
    """World-aligned twist of the frame origin from two poses at +step and -step."""
    twist = np.empty(6)
    twist[:3] = (pose_plus.translation - pose_minus.translation) / (2 * step)
    twist[3:] = pin.log3(pose_plus.rotation @ pose_minus.rotation.T) / (2 * step)
    return twist


def fd_jacobian_m(model: WholeBodyModel, base: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
    """J_m column by column: move the base along the admissible direction given by the wheels."""
    params = model.params
    rho, track, chi = params.wheel_radius_m, params.track_m, model.slip_factor
    cols = []
    for k in range(9):
        u = np.zeros(9)
        u[k] = 1.0
        v = rho * (u[0] + u[1]) / 2.0
        w = rho * (u[1] - u[0]) / (chi * track)
        base_dot = np.array([v * np.cos(base[2]), v * np.sin(base[2]), w])
        plus = model.ee_pose_in_world(base + STEP * base_dot, q_arm + STEP * u[2:])
        minus = model.ee_pose_in_world(base - STEP * base_dot, q_arm - STEP * u[2:])
        cols.append(twist_by_central_difference(plus, minus, STEP))
    return np.column_stack(cols)


def test_jacobian_m_matches_finite_differences(model: WholeBodyModel) -> None:
    for base, q_arm in random_configs(N_CONFIGS):
        expected = fd_jacobian_m(model, base, q_arm)
        np.testing.assert_allclose(model.jacobian_m(base, q_arm), expected, atol=1e-7)


def test_every_jacobian_consistent_with_finite_differences(model: WholeBodyModel) -> None:
    for base, q_arm in random_configs(N_CONFIGS, seed=11):
        # base columns (v, omega)
        for col, nu in enumerate(np.eye(2)):
            base_dot = j_adm(base[2]) @ nu
            plus = model.ee_pose_in_world(base + STEP * base_dot, q_arm)
            minus = model.ee_pose_in_world(base - STEP * base_dot, q_arm)
            np.testing.assert_allclose(
                model.jacobian_base_adm(base, q_arm)[:, col],
                twist_by_central_difference(plus, minus, STEP),
                atol=1e-7,
            )
        # arm columns, world and arm-base axes
        j_world = model.jacobian_arm_world(base, q_arm)
        j_local = model.jacobian_arm_in_arm_base(q_arm)
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = STEP
            fd_world = twist_by_central_difference(
                model.ee_pose_in_world(base, q_arm + dq), model.ee_pose_in_world(base, q_arm - dq), STEP
            )
            fd_local = twist_by_central_difference(
                model.ee_pose_in_arm_base(q_arm + dq), model.ee_pose_in_arm_base(q_arm - dq), STEP
            )
            np.testing.assert_allclose(j_world[:, i], fd_world, atol=1e-7)
            np.testing.assert_allclose(j_local[:, i], fd_local, atol=1e-7)
        # one-pass kinematics agrees with the single calls
        kin = model.kinematics(base, q_arm)
        np.testing.assert_allclose(kin.pose_ee_in_world.homogeneous, model.ee_pose_in_world(base, q_arm).homogeneous)
        np.testing.assert_allclose(kin.jacobian_arm_world, j_world)


def test_base_columns_are_rigid_body_motion_without_lateral_slip(model: WholeBodyModel) -> None:
    """(v, omega) moves the EE like a rigid body carried by a unicycle: v along the heading, no v_y."""
    for base, q_arm in random_configs(N_CONFIGS, seed=3):
        theta = base[2]
        heading = np.array([np.cos(theta), np.sin(theta), 0.0])
        base_dot = j_adm(theta) @ np.array([0.7, -0.4])
        # nonholonomic constraint (4): x_dot sin(theta) - y_dot cos(theta) = 0, exactly
        assert base_dot[0] * np.sin(theta) - base_dot[1] * np.cos(theta) == pytest.approx(0.0, abs=1e-15)
        r = model.ee_pose_in_world(base, q_arm).translation - np.array([base[0], base[1], 0.0])
        j_base = model.jacobian_base_adm(base, q_arm)
        np.testing.assert_allclose(j_base[:3, 0], heading, atol=1e-12)
        np.testing.assert_allclose(j_base[3:, 0], 0.0, atol=1e-12)
        np.testing.assert_allclose(j_base[:3, 1], np.cross([0, 0, 1.0], r), atol=1e-12)
        np.testing.assert_allclose(j_base[3:, 1], [0, 0, 1.0], atol=1e-12)


def test_paper_j_adm_would_violate_the_constraint() -> None:
    """Guard: the printed eq. (7) [[sin, 0], [cos, 0], [0, 1]] fails (4); ours does not."""
    theta = 0.3
    paper = np.array([[np.sin(theta), 0], [np.cos(theta), 0], [0, 1]]) @ [1.0, 0.0]
    ours = j_adm(theta) @ [1.0, 0.0]
    assert abs(paper[0] * np.sin(theta) - paper[1] * np.cos(theta)) > 0.5
    assert abs(ours[0] * np.sin(theta) - ours[1] * np.cos(theta)) < 1e-15


def test_wheel_maps(model: WholeBodyModel) -> None:
    params = robot_params()
    rho, track = params.wheel_radius_m, params.track_m
    chi = 1.7
    m = WholeBodyModel(slip_factor=chi)
    v, w = m.wheels_to_base([1.0, 3.0])
    assert v == pytest.approx(rho * 2.0)
    assert w == pytest.approx(rho * 2.0 / (chi * track))
    np.testing.assert_allclose(m.base_to_wheels([v, w]), [1.0, 3.0])
    assert model.slip_factor == params.slip_factor
    with pytest.raises(ValueError, match="slip_factor"):
        WholeBodyModel(slip_factor=0.9)


def test_manipulability_gradient_matches_finite_differences(model: WholeBodyModel) -> None:
    for _, q_arm in random_configs(20, seed=5):
        grad = model.manipulability_gradient(q_arm)
        fd = np.array(
            [
                (model.manipulability(q_arm + STEP * e) - model.manipulability(q_arm - STEP * e)) / (2 * STEP)
                for e in np.eye(7)
            ]
        )
        np.testing.assert_allclose(grad, fd, atol=1e-6)
    # manipulability is sqrt(det(J J^T)) = product of singular values
    q = np.array(robot_params().arm_home)
    sv = np.linalg.svd(model.jacobian_arm_in_arm_base(q), compute_uv=False)
    assert model.manipulability(q) == pytest.approx(float(np.prod(sv)))
    assert model.manipulability(np.zeros(7)) == pytest.approx(0.0, abs=1e-9)  # stretched straight up


def test_pose_error_and_yaw() -> None:
    rot = pin.utils.rotate("z", 0.4) @ pin.utils.rotate("y", 0.2)
    actual = pin.SE3(rot, np.array([1.0, 2.0, 3.0]))
    delta = np.array([0.01, -0.02, 0.03, 0.05, -0.02, 0.1])
    desired = pin.SE3(pin.exp3(delta[3:]) @ rot, actual.translation + delta[:3])
    np.testing.assert_allclose(pose_error(desired, actual), delta, atol=1e-12)
    assert yaw_of(pin.utils.rotate("z", 2.5)) == pytest.approx(2.5)
    assert yaw_of(pin.utils.rotate("z", -2.0) @ pin.utils.rotate("x", 0.3)) == pytest.approx(-2.0)


# ---------------------------------------------------------------------------------------- PyBullet
@pytest.fixture(scope="module")
def bullet():
    pybullet = pytest.importorskip("pybullet")
    client = pybullet.connect(pybullet.DIRECT)
    params = robot_params()
    body = pybullet.loadURDF(str(params.urdf_path), physicsClientId=client)
    joints = {}
    links = {}
    for j in range(pybullet.getNumJoints(body, physicsClientId=client)):
        info = pybullet.getJointInfo(body, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    inertial_offset = np.array(pybullet.getDynamicsInfo(body, -1, physicsClientId=client)[3])
    yield pybullet, client, body, joints, links, inertial_offset
    pybullet.disconnect(physicsClientId=client)


def bullet_ee_pose(bullet, base: np.ndarray, q_arm: np.ndarray) -> pin.SE3:
    pybullet, client, body, joints, links, inertial_offset = bullet
    params = robot_params()
    rot = pin.utils.rotate("z", base[2])
    position = np.array([base[0], base[1], 0.0]) + rot @ inertial_offset  # root link's inertial frame
    orientation = pybullet.getQuaternionFromEuler([0.0, 0.0, base[2]])
    pybullet.resetBasePositionAndOrientation(body, position.tolist(), orientation, physicsClientId=client)
    for name, value in zip(params.arm_joints, q_arm):
        pybullet.resetJointState(body, joints[name], float(value), physicsClientId=client)
    state = pybullet.getLinkState(body, links[params.ee_link], computeForwardKinematics=True, physicsClientId=client)
    x, y, z, w = state[5]
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), np.array(state[4]))


def test_fk_matches_pybullet(model: WholeBodyModel, bullet) -> None:
    for base, q_arm in random_configs(50, seed=21):
        expected = bullet_ee_pose(bullet, base, q_arm)
        actual = model.ee_pose_in_world(base, q_arm)
        np.testing.assert_allclose(pose_error(expected, actual), 0.0, atol=1e-6)


def unicycle_step(base: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """Exact integration of the unicycle (x_dot, y_dot, theta_dot) = J_adm (v, w) over dt [s]."""
    theta = base[2]
    if abs(w) > 1e-12:
        dx = v / w * (np.sin(theta + w * dt) - np.sin(theta))
        dy = -v / w * (np.cos(theta + w * dt) - np.cos(theta))
    else:
        dx, dy = v * dt * np.cos(theta), v * dt * np.sin(theta)
    return base + np.array([dx, dy, w * dt])


def test_jacobian_m_matches_pybullet_motion(model: WholeBodyModel, bullet) -> None:
    """Apply u over [-dt/2, dt/2] in PyBullet (exact unicycle base motion, joints advanced) vs J_m u dt.

    PyBullet keeps link states in single precision (about 1e-7 m), so the base stays near the
    origin, dt is 2 ms and the symmetric step keeps the truncation error O(dt^3).
    """
    rng = np.random.default_rng(99)
    dt = 2e-3  # s
    for base, q_arm in random_configs(50, seed=31):
        base = np.array([base[0] / 10, base[1] / 10, base[2]])
        u = rng.uniform(-1.5, 1.5, 9)
        v, w = model.wheels_to_base(u[:2])
        before = bullet_ee_pose(bullet, unicycle_step(base, v, w, -dt / 2), q_arm - u[2:] * dt / 2)
        after = bullet_ee_pose(bullet, unicycle_step(base, v, w, dt / 2), q_arm + u[2:] * dt / 2)
        moved = np.concatenate(
            [after.translation - before.translation, pin.log3(after.rotation @ before.rotation.T)]
        )
        predicted = model.jacobian_m(base, q_arm) @ u * dt
        assert np.linalg.norm(predicted) > 1e-4
        np.testing.assert_allclose(moved, predicted, atol=1e-6 + 1e-3 * np.linalg.norm(predicted))


def test_manipulability_gradient_from_a_world_aligned_jacobian(model: WholeBodyModel) -> None:
    """The gradient from the world-aligned Jacobian at any base pose equals the finite difference of w."""
    for base, q_arm in random_configs(10, seed=9):
        grad = model.manipulability_gradient_of_jacobian(model.jacobian_arm_world(base, q_arm))
        fd = np.array(
            [
                (model.manipulability(q_arm + STEP * e) - model.manipulability(q_arm - STEP * e)) / (2 * STEP)
                for e in np.eye(7)
            ]
        )
        np.testing.assert_allclose(grad, fd, atol=1e-6)
    assert not np.any(model.manipulability_gradient(np.zeros(7)))  # singular: zeros, not NaN
