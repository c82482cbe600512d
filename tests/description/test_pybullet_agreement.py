"""Pinocchio and PyBullet, two independent implementations, agree on the description."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pinocchio as pin
import pybullet as pb
import pybullet_data
import pytest

from mm_description import robot_params, urdf_path


@pytest.fixture()
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(physicsClientId=cid)


def _joint_indices(cid: int, body: int) -> dict[str, int]:
    return {
        pb.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=cid))
    }


def _link_index(cid: int, body: int, link: str) -> int:
    for j in range(pb.getNumJoints(body, physicsClientId=cid)):
        if pb.getJointInfo(body, j, physicsClientId=cid)[12].decode() == link:
            return j
    raise KeyError(link)


def test_ee_pose_agrees_on_200_random_configurations(client: int) -> None:
    params = robot_params()
    body = pb.loadURDF(str(urdf_path()), physicsClientId=client)
    joints = _joint_indices(client, body)
    ee = _link_index(client, body, params.ee_link)
    # PyBullet's base pose is that of the root link's inertial frame.
    inertial_pos, inertial_orn = pb.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    model = pin.buildModelFromUrdf(str(urdf_path()), pin.JointModelPlanar())
    data = model.createData()
    frame = model.getFrameId(params.ee_link)
    rng = np.random.default_rng(20261213)
    lower, upper = np.array(params.arm_limits.lower), np.array(params.arm_limits.upper)
    worst_position, worst_angle = 0.0, 0.0
    for _ in range(200):
        x, y = rng.uniform(-5, 5, 2)
        theta = rng.uniform(-np.pi, np.pi)
        q_arm = rng.uniform(lower, upper)
        link_pos, link_orn = [x, y, 0.0], pb.getQuaternionFromEuler([0, 0, theta])
        com_pos, com_orn = pb.multiplyTransforms(link_pos, link_orn, inertial_pos, inertial_orn)
        pb.resetBasePositionAndOrientation(body, com_pos, com_orn, physicsClientId=client)
        for name, value in zip(params.arm_joints, q_arm):
            pb.resetJointState(body, joints[name], value, physicsClientId=client)
        state = pb.getLinkState(body, ee, computeForwardKinematics=True, physicsClientId=client)
        position_bullet = np.array(state[4])
        rotation_bullet = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)

        q = pin.neutral(model)
        q[:4] = [x, y, np.cos(theta), np.sin(theta)]
        for name, value in zip(params.arm_joints, q_arm):
            joint = model.joints[model.getJointId(name)]
            q[joint.idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        pose = data.oMf[frame]
        worst_position = max(worst_position, float(np.linalg.norm(pose.translation - position_bullet)))
        worst_angle = max(worst_angle, float(np.linalg.norm(pin.log3(pose.rotation.T @ rotation_bullet))))
    assert worst_position < 1e-6
    assert worst_angle < 1e-6


def test_robot_settles_on_its_wheels_and_stays_put(client: int) -> None:
    """Dropped on a plane with zero commands: four-wheel contact, < 1 mm drift over 2 s, no warnings."""
    params = robot_params()
    captured = tempfile.TemporaryFile(mode="w+b")
    saved = os.dup(1)
    os.dup2(captured.fileno(), 1)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        pb.setTimeStep(1e-3, physicsClientId=client)
        plane = pb.loadURDF("plane.urdf", physicsClientId=client)
        body = pb.loadURDF(str(urdf_path()), [0, 0, 0.37], physicsClientId=client)
        joints = _joint_indices(client, body)
        arm = [joints[n] for n in params.arm_joints]
        wheels = [joints[n] for n in params.wheel_joints]
        for name, value in zip(params.arm_joints, params.arm_home):
            pb.resetJointState(body, joints[name], value, physicsClientId=client)
        pb.setJointMotorControlArray(
            body, arm, pb.POSITION_CONTROL, targetPositions=list(params.arm_home),
            forces=list(params.arm_limits.effort), physicsClientId=client,
        )
        pb.setJointMotorControlArray(
            body, wheels, pb.VELOCITY_CONTROL, targetVelocities=[0.0] * 4, forces=[80.0] * 4,
            physicsClientId=client,
        )
        for _ in range(1500):  # settle
            pb.stepSimulation(physicsClientId=client)
        start = np.array(pb.getBasePositionAndOrientation(body, physicsClientId=client)[0])
        for _ in range(2000):  # 2 s at 1 kHz
            pb.stepSimulation(physicsClientId=client)
        end, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
        contacts = {
            c[3] for c in pb.getContactPoints(bodyA=body, bodyB=plane, physicsClientId=client)
        }
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    captured.seek(0)
    output = captured.read().decode(errors="replace")
    assert np.linalg.norm(np.array(end) - start) < 1e-3
    roll, pitch, _ = pb.getEulerFromQuaternion(orn)
    assert abs(roll) < 0.02 and abs(pitch) < 0.02
    assert contacts == set(wheels), f"links touching the ground: {contacts}"
    assert "warning" not in output.lower(), output
