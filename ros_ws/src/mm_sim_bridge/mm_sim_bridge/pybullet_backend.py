"""PyBullet implementation of the stand-in backend: heavy skid-steer base, light fast arm.

Modelling choices (the numbers are in :mod:`mm_sim_bridge.config`):

- Base: the URDF's four wheels roll on a ground plane under Bullet's contact friction. Both
  wheels of a side get the same target from :class:`~mm_sim_bridge.base_dynamics.BaseActuator`
  (dead start, delay, first-order lag), tracked by stiff velocity motors limited to the URDF
  wheel effort, with a PI loop around them; a side whose target is zero holds where it stopped
  (a stopped drive brakes). In the simulator only, the wheels collide as spheres of the URDF
  radius (smooth and cheap point contacts); turning slip is not scripted but emerges from
  friction: the effective track is ~1.5 x the geometric one (chi ~ 1.5, see
  ``tests/sim_bridge/test_pybullet_backend.py``).
- Arm: Bullet velocity motors with the URDF joint efforts as *finite* force limits, fed by
  :class:`~mm_sim_bridge.base_dynamics.ArmActuator` (first-order loop, velocity limits, position
  guard). Dynamic rather than kinematic (resetJointState), so an obstacle body really stops it.
- Obstacles are static boxes (:class:`~mm_sim_bridge.events.ObstacleBodies`).
- Arm velocity targets get an outer correction towards the integrated joint reference
  (``position_gain_per_s``, anti-windup), so a joint commanded to zero velocity holds its position
  under gravity; the correction is constant over the Bullet substeps, so it adds no velocity bias.
- Torque limits: PyBullet enforces ``force x substeps`` when ``numSubSteps`` is used (the impulse
  limit is computed with the call's time step and applied in every sub-step); the backend passes
  ``force / substeps`` so the URDF efforts hold (checked in tests/sim_bridge). Before this, the
  wheels and arm had 5x their efforts, which let a blocked arm spin the base.
- Cost (1 kHz, measured): Bullet's step dominates (~40-45 us per physics ms, mostly one
  articulated-body solve per constraint row: 11 motors + 4 wheel contacts x 3); fixed links are
  merged (11 links), 5 solver iterations with an early-exit residual; Python per actuator period
  is kept scalar (~25-45 us).
- Time: ``step`` advances whole actuator periods (200 Hz default); inside each, Bullet runs
  ``substeps`` physics steps (1 kHz default). Commands are held between calls.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence

import numpy as np
import pybullet as pb

from mm_description import RobotParams
from mm_sim_bridge.backend import Backend, SimBackendError, SimState
from mm_sim_bridge.base_dynamics import ArmActuator, BaseActuator
from mm_sim_bridge.config import SimConfig
from mm_sim_bridge.events import Event, EventSchedule, ObstacleBodies, quaternion_z_to
from mm_sim_bridge.odometry import WheelOdometry

_CLEARANCE_SEARCH_M = 0.5  # how far from an obstacle its clearance looks for the robot [m]


def simulation_urdf_text(urdf_path: Path, wheel_joints: Sequence[str], wheel_radius_m: float) -> str:
    """The robot URDF with each wheel's collision geometry replaced by a sphere.

    Args:
        urdf_path: The description's URDF.
        wheel_joints: Names of the wheel joints (their child links are the wheels).
        wheel_radius_m: Sphere radius [m] (the URDF wheel radius).
    """
    root = ET.parse(urdf_path).getroot()
    wheel_links = {
        j.find("child").get("link") for j in root.findall("joint") if j.get("name") in wheel_joints
    }
    for link in root.findall("link"):
        if link.get("name") not in wheel_links:
            continue
        for collision in link.findall("collision"):
            origin = collision.find("origin")
            if origin is not None:
                origin.set("rpy", "0 0 0")
            geometry = collision.find("geometry")
            for child in list(geometry):
                geometry.remove(child)
            ET.SubElement(geometry, "sphere", radius=repr(float(wheel_radius_m)))
    return ET.tostring(root, encoding="unicode")


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level writes to file descriptor 1 (URDF_MERGE_FIXED_LINKS prints the tree)."""
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _fixed_offset(urdf_path: Path, link: str) -> tuple[str, tuple[float, ...], tuple[float, ...]]:
    """The nearest ancestor of a link that survives ``URDF_MERGE_FIXED_LINKS``, and the link's pose in it.

    Args:
        urdf_path: The description's URDF.
        link: A link name (e.g. the end effector's).

    Returns:
        (ancestor link name, position [m], quaternion (x, y, z, w)) of ``link`` in the ancestor.
    """
    root = ET.parse(urdf_path).getroot()
    parent_joint = {j.find("child").get("link"): j for j in root.findall("joint")}
    pos: tuple[float, ...] = (0.0, 0.0, 0.0)
    orn: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    while link in parent_joint and parent_joint[link].get("type") == "fixed":
        joint = parent_joint[link]
        origin = joint.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
        pos, orn = pb.multiplyTransforms(xyz, pb.getQuaternionFromEuler(rpy), pos, orn)
        link = joint.find("parent").get("link")
    return link, tuple(pos), tuple(orn)


def _rotation(quaternion: Sequence[float], client_id: int) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(quaternion, physicsClientId=client_id)).reshape(3, 3)


class PyBulletBackend(Backend):
    """The stand-in on PyBullet. Headless (DIRECT) unless ``config.gui``."""

    def __init__(self, config: SimConfig | None = None, params: RobotParams | None = None,
                 schedule: EventSchedule | None = None) -> None:
        """Connect, build the world and reset to the origin with the arm at home.

        Args:
            config: Simulator parameters.
            params: Robot parameters (``robot_params()`` by default).
            schedule: Events to fire in simulation time (rewound on every reset).
        """
        super().__init__(config, params)
        cfg, p = self.config, self.params
        self.client_id = pb.connect(pb.GUI if cfg.gui else pb.DIRECT)
        if self.client_id < 0:
            raise SimBackendError("cannot connect to PyBullet")
        self._closed = False
        self.schedule = schedule if schedule is not None else EventSchedule()
        try:
            self._build_world()
        except pb.error as error:
            self.close()
            raise SimBackendError(f"cannot build the PyBullet world: {error}") from error
        dt = cfg.actuator_dt_s
        self._base_act = BaseActuator(cfg.base, dt, p.wheel_max_radps)
        self._wheel_integral = [0.0, 0.0, 0.0, 0.0]  # drive PI loop state [rad/s]
        self._side_hold = [0.0, 0.0]  # the stopped drives' hold, left and right side [rad/s]
        lim = p.arm_limits
        self._arm_act = ArmActuator(cfg.arm, dt, np.array(lim.lower), np.array(lim.upper),
                                    np.array(lim.velocity))
        chi_odom = cfg.odometry.slip_factor
        self.odometry_slip_factor = float(chi_odom if chi_odom is not None else p.slip_factor)
        self._odom = WheelOdometry(p.wheel_radius_m, p.track_m, self.odometry_slip_factor)
        self.obstacles = ObstacleBodies(self.client_id)
        self.yaw_bias_radps = 0.0
        self.reset()

    # ------------------------------------------------------------------ world
    def _build_world(self) -> None:
        cfg, p, cid = self.config, self.params, self.client_id
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -cfg.gravity_mps2, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=cfg.actuator_dt_s,
            numSolverIterations=int(cfg.solver_iterations),
            numSubSteps=cfg.substeps,
            enableConeFriction=int(cfg.ground.cone_friction),
            deterministicOverlappingPairs=1,
            solverResidualThreshold=float(cfg.solver_residual_threshold),
            physicsClientId=cid,
        )
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        self.ground_id = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=plane,
                                            physicsClientId=cid)
        pb.changeDynamics(self.ground_id, -1, lateralFriction=1.0, physicsClientId=cid)
        text = simulation_urdf_text(p.urdf_path, p.wheel_joints, p.wheel_radius_m)
        fd, tmp = tempfile.mkstemp(suffix=".urdf", prefix="mm_sim_")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as stream:
                stream.write(text)
            # Fixed links merged into their parents: 11 links instead of 13, and every constraint
            # row's cost in Bullet grows with the link count (~6 % less physics time).
            with _quiet_stdout():
                self.robot_id = pb.loadURDF(
                    tmp, [0.0, 0.0, 0.0],
                    flags=pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_MERGE_FIXED_LINKS,
                    physicsClientId=cid)
        finally:
            os.unlink(tmp)
        joint_index: dict[str, int] = {}
        link_index: dict[str, int] = {}
        max_force: dict[str, float] = {}
        for i in range(pb.getNumJoints(self.robot_id, physicsClientId=cid)):
            info = pb.getJointInfo(self.robot_id, i, physicsClientId=cid)
            joint_index[info[1].decode()] = i
            link_index[info[12].decode()] = i
            max_force[info[1].decode()] = float(info[10])
        try:
            self._wheel_idx = [joint_index[n] for n in p.wheel_joints]
            self._arm_idx = [joint_index[n] for n in p.arm_joints]
            ee_parent, self._ee_offset_pos, self._ee_offset_orn = _fixed_offset(p.urdf_path,
                                                                                 p.ee_link)
            self._ee_idx = link_index[ee_parent]
        except KeyError as error:
            raise SimBackendError(f"URDF lacks joint or link {error}") from error
        self._all_idx = self._wheel_idx + self._arm_idx
        torque = cfg.base.wheel_torque_limit_nm
        wheel_forces = [torque if torque is not None else max_force[n] for n in p.wheel_joints]
        arm_forces = [e * cfg.arm.effort_scale for e in p.arm_limits.effort]
        # PyBullet turns a motor's force limit into an impulse limit with the *call's* time step
        # (fixedTimeStep = one actuator period) and applies that limit in every one of the
        # numSubSteps physics steps: the force limit it enforces is substeps x the one passed.
        # Passing force / substeps enforces the configured limit (tests/sim_bridge checks it).
        scale = 1.0 / cfg.substeps
        self._wheel_forces = [f * scale for f in wheel_forces]
        self._arm_forces = [f * scale for f in arm_forces]
        for idx in self._all_idx:  # disable the default velocity motors until the first step
            pb.setJointMotorControl2(self.robot_id, idx, pb.VELOCITY_CONTROL, force=0.0,
                                     physicsClientId=cid)
        self.set_wheel_friction(cfg.ground.wheel_friction)
        info = pb.getDynamicsInfo(self.robot_id, -1, physicsClientId=cid)
        self._inertial_pos = np.array(info[3])
        self._inertial_orn = np.array(info[4])
        self._inertial_inv = pb.invertTransform(info[3], info[4])
        # Front-most point of the base (chassis and wheels) in base_link, for the base obstacle.
        front = -math.inf
        for link in [-1] + self._wheel_idx:
            aabb_min, aabb_max = pb.getAABB(self.robot_id, link, physicsClientId=cid)
            front = max(front, aabb_max[0])
        self._base_front_m = float(front)

    def set_wheel_friction(self, friction: float) -> None:
        """Wheel-ground friction coefficient [-] (the ground's is 1, Bullet multiplies them)."""
        if not (math.isfinite(friction) and friction > 0.0):
            raise ValueError(f"wheel friction must be > 0, got {friction}")
        lat = self.config.ground.lateral_friction_scale
        for idx in self._wheel_idx:
            pb.changeDynamics(self.robot_id, idx, lateralFriction=float(friction),
                              anisotropicFriction=[1.0, lat, 1.0], rollingFriction=0.0,
                              spinningFriction=0.0, physicsClientId=self.client_id)
        self.wheel_friction = float(friction)

    # ------------------------------------------------------------------ interface
    @property
    def time_s(self) -> float:
        return self._t

    def reset(self, pose_base_in_world: Sequence[float] = (0.0, 0.0, 0.0),
              q_arm: Sequence[float] | None = None, settle_s: float = 0.3) -> SimState:
        """Put the robot at rest at a pose (see :meth:`Backend.reset`).

        Args:
            pose_base_in_world: (x [m], y [m], yaw [rad]) of base_link.
            q_arm: Arm joint positions [rad]; ``None`` = ``robot_params().arm_home``.
            settle_s: Physics time to let the contacts settle before time restarts at 0 [s].
        """
        self._check_open()
        cid, rid = self.client_id, self.robot_id
        x, y, yaw = (float(v) for v in pose_base_in_world)
        q = np.array(q_arm if q_arm is not None else self.params.arm_home, dtype=float)
        if q.shape != (len(self._arm_idx),) or not np.all(np.isfinite(q)):
            raise SimBackendError(f"q_arm must be {len(self._arm_idx)} finite values, got {q}")
        lim = self.params.arm_limits
        if np.any(q < np.array(lim.lower)) or np.any(q > np.array(lim.upper)):
            raise SimBackendError(f"q_arm {q.tolist()} is outside the joint limits")
        self.obstacles.clear()
        orn_link = pb.getQuaternionFromEuler([0.0, 0.0, yaw])
        pos_com, orn_com = pb.multiplyTransforms([x, y, 0.0], orn_link, self._inertial_pos.tolist(),
                                                 self._inertial_orn.tolist())
        pb.resetBasePositionAndOrientation(rid, pos_com, orn_com, physicsClientId=cid)
        pb.resetBaseVelocity(rid, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        for idx in self._wheel_idx:
            pb.resetJointState(rid, idx, 0.0, 0.0, physicsClientId=cid)
        for idx, value in zip(self._arm_idx, q):
            pb.resetJointState(rid, idx, float(value), 0.0, physicsClientId=cid)
        self._base_act.reset()
        self._arm_act.reset()
        self._wheel_integral = [0.0, 0.0, 0.0, 0.0]
        self._side_hold = [0.0, 0.0]
        self.stop()
        self.yaw_bias_radps = 0.0
        self.set_wheel_friction(self.config.ground.wheel_friction)
        self._t = 0.0
        self._read_joints()
        self._q_ref = self._q_arm.copy()
        self._physics_steps(int(round(settle_s / self.config.actuator_dt_s)), odometry=False)
        self._t = 0.0
        self.schedule.reset()
        state = self._base_state()
        self._odom.reset(state[0][0], state[0][1], state[2], self._side_angles())
        return self.state()

    def step(self, duration_s: float | None = None, n_steps: int | None = None) -> None:
        self._check_open()
        self._physics_steps(self._n_steps(duration_s, n_steps), odometry=True)

    def _physics_steps(self, n: int, odometry: bool) -> None:
        """Run ``n`` actuator periods, each ``config.substeps`` Bullet physics steps."""
        cid, rid = self.client_id, self.robot_id
        dt = self.config.actuator_dt_s
        max_err = self.config.arm.max_following_error_rad
        kp = self.config.arm.position_gain_per_s
        wheel_idx, arm_idx = self._wheel_idx, self._arm_idx
        wheel_forces, arm_forces = self._wheel_forces, self._arm_forces
        control, step = pb.setJointMotorControlArray, pb.stepSimulation
        velocity_control = pb.VELOCITY_CONTROL
        ki = self.config.base.velocity_integral_gain_per_s * dt
        i_max = self.config.base.velocity_integral_limit_radps
        integral = self._wheel_integral
        hold = self._side_hold
        try:
            for _ in range(n):
                if odometry and self.schedule.events:
                    for event in self.schedule.due(self._t):
                        self.apply_event(event)
                left, right = self._base_act.update(self._cmd_sides).tolist()
                if self.yaw_bias_radps != 0.0:
                    bias = (0.5 * self.yaw_bias_radps * self.command_slip_factor
                            * self.params.track_m / self.params.wheel_radius_m)
                    left, right = left - bias, right + bias
                q_arm = self._q_arm
                qd = self._arm_act.update(self._cmd_arm, q_arm)
                # Outer loop on the integrated reference (anti-windup: kept near the measurement).
                q_ref = np.minimum(np.maximum(self._q_ref, q_arm - max_err), q_arm + max_err)
                qd_target = self._arm_act.guard(q_arm, qd + kp * (q_ref - q_arm))
                # The drive's PI wheel-speed loop: integral action on top of Bullet's soft motor.
                # A side whose target is zero brakes: it holds where it came to rest, the integral
                # of its mean wheel speed being the angle it has crept since (both wheels of the
                # side get the same correction; holding each wheel on its own let the front and
                # rear wheels of a side fight each other through the ground). Without the hold,
                # Bullet's soft motors let a stopped base creep (0.1 mm/s, 0.2 mrad/s, for ever).
                wd = self._wheel_qd_list
                targets = [left, left, right, right]
                for side in (0, 1):
                    a, b = 2 * side, 2 * side + 1
                    target = targets[a]
                    if target == 0.0:  # the motion's windup goes; the hold counts from the stop
                        integral[a] = integral[b] = 0.0
                        hold[side] = min(i_max, max(-i_max, hold[side] - ki * 0.5 * (wd[a] + wd[b])))
                        targets[a] = targets[b] = hold[side]
                    else:
                        hold[side] = 0.0
                        integral[a] = min(i_max, max(-i_max, integral[a] + ki * (target - wd[a])))
                        integral[b] = min(i_max, max(-i_max, integral[b] + ki * (target - wd[b])))
                        targets[a] = target + integral[a]
                        targets[b] = target + integral[b]
                control(rid, wheel_idx, velocity_control, targetVelocities=targets,
                        forces=wheel_forces, physicsClientId=cid)
                control(rid, arm_idx, velocity_control, targetVelocities=qd_target.tolist(),
                        forces=arm_forces, physicsClientId=cid)
                step(physicsClientId=cid)
                self._q_ref = q_ref + dt * qd
                self._t += dt
                self._read_joints()
                if odometry:
                    w = self._wheel_q_list
                    wd = self._wheel_qd_list
                    self._odom.update((0.5 * (w[0] + w[1]), 0.5 * (w[2] + w[3])),
                                      (0.5 * (wd[0] + wd[1]), 0.5 * (wd[2] + wd[3])), dt)
        except pb.error as error:
            raise SimBackendError(f"PyBullet step failed at t = {self._t:.3f} s: {error}") from error

    def _read_joints(self) -> None:
        """Joint states after a step. Only the arm positions feed the next period as an array; the
        rest stay lists until :meth:`state` asks (one array per actuator period instead of four)."""
        states = pb.getJointStates(self.robot_id, self._all_idx, physicsClientId=self.client_id)
        pos = [s[0] for s in states]
        vel = [s[1] for s in states]
        self._wheel_q_list, self._wheel_qd_list = pos[:4], vel[:4]
        self._qd_arm_list = vel[4:]
        self._q_arm = np.array(pos[4:])

    def _side_angles(self) -> np.ndarray:
        w = self._wheel_q_list
        return np.array([0.5 * (w[0] + w[1]), 0.5 * (w[2] + w[3])])

    def _base_state(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
        """base_link (position, quaternion, yaw, linear vel in base, angular vel in base)."""
        cid, rid = self.client_id, self.robot_id
        pos_com, orn_com = pb.getBasePositionAndOrientation(rid, physicsClientId=cid)
        pos, orn = pb.multiplyTransforms(pos_com, orn_com, *self._inertial_inv)
        rot = _rotation(orn, cid)
        lin_com, ang = pb.getBaseVelocity(rid, physicsClientId=cid)
        # v_link = v_com + w x (p_link - p_com), written out (np.cross costs ~20 us)
        rx, ry, rz = pos[0] - pos_com[0], pos[1] - pos_com[1], pos[2] - pos_com[2]
        wx, wy, wz = ang
        lin_w = np.array([lin_com[0] + wy * rz - wz * ry, lin_com[1] + wz * rx - wx * rz,
                          lin_com[2] + wx * ry - wy * rx])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        rot_t = rot.T
        return np.array(pos), np.array(orn), yaw, rot_t.dot(lin_w), rot_t.dot(np.array(ang))

    def state(self) -> SimState:
        self._check_open()
        pos, orn, yaw, lin_b, ang_b = self._base_state()
        return SimState(
            time_s=self._t,
            position_base_in_world=pos,
            orientation_base_in_world=orn,
            yaw_base_in_world=yaw,
            linear_velocity_base_in_base=lin_b,
            angular_velocity_base_in_base=ang_b,
            wheel_positions_rad=np.array(self._wheel_q_list),
            wheel_velocities_radps=np.array(self._wheel_qd_list),
            q_arm_rad=self._q_arm.copy(),
            qd_arm_radps=np.array(self._qd_arm_list),
            odometry=self._odom.estimate,
            base_blocked=self.obstacles.present("base"),
            arm_blocked=self.obstacles.present("arm"),
        )

    def ee_position_in_world(self) -> tuple[np.ndarray, np.ndarray]:
        """ee_link origin position [m] and linear velocity [m/s] in the world."""
        cid = self.client_id
        link = pb.getLinkState(self.robot_id, self._ee_idx, computeLinkVelocity=1,
                               computeForwardKinematics=1, physicsClientId=cid)
        # ee_link may be merged into its parent: its origin is a fixed offset from the parent's
        # link frame; the reported velocities are those of the parent's centre of mass.
        p_ee, _ = pb.multiplyTransforms(link[4], link[5], self._ee_offset_pos,
                                        self._ee_offset_orn)
        p_ee = np.array(p_ee)
        v_ee = np.array(link[6]) + np.cross(np.array(link[7]), p_ee - np.array(link[0]))
        return p_ee, v_ee

    # ------------------------------------------------------------------ events
    def apply_event(self, event: Event) -> None:
        """Execute one scheduled action now."""
        if event.action == "block_base":
            self.block_base(True)
        elif event.action == "unblock_base":
            self.block_base(False)
        elif event.action == "block_arm":
            self.block_arm(True)
        elif event.action == "unblock_arm":
            self.block_arm(False)
        elif event.action == "yaw_bias":
            self.yaw_bias_radps = float(event.value)
        elif event.action == "wheel_friction":
            self.set_wheel_friction(float(event.value))

    def block_base(self, blocked: bool = True) -> None:
        """Place a wall just in front of the base along its heading (True), or remove it.

        The wall is ``obstacles.base_gap_m`` ahead of the base's front-most point (wheels or
        chassis), spans ``base_wall_size_m`` and stands on the ground. Placing it again moves it.
        """
        self._check_open()
        if not blocked:
            self.obstacles.remove("base")
            return
        pos, _, yaw, _, _ = self._base_state()
        size = np.array(self.config.obstacles.base_wall_size_m)
        ahead = self._base_front_m + self.config.obstacles.base_gap_m + 0.5 * size[0]
        centre = [pos[0] + ahead * math.cos(yaw), pos[1] + ahead * math.sin(yaw), 0.5 * size[2]]
        self.obstacles.place("base", 0.5 * size, centre, pb.getQuaternionFromEuler([0, 0, yaw]))

    def block_arm(self, blocked: bool = True, direction_in_world: Sequence[float] | None = None) -> None:
        """Place a slab next to the end effector, across its direction of motion (True), or remove it.

        Args:
            blocked: Place (True) or remove (False).
            direction_in_world: Direction to block; default: the EE's current velocity, or
                ``obstacles.arm_default_direction_in_base`` when the EE is (nearly) at rest.
        """
        self._check_open()
        if not blocked:
            self.obstacles.remove("arm")
            return
        cfg = self.config.obstacles
        p_ee, v_ee = self.ee_position_in_world()
        if direction_in_world is not None:
            d = np.asarray(direction_in_world, dtype=float)
        elif np.linalg.norm(v_ee) >= cfg.arm_min_speed_mps:
            d = v_ee
        else:
            _, orn, _, _, _ = self._base_state()
            d = _rotation(orn, self.client_id) @ np.array(cfg.arm_default_direction_in_base)
        norm = float(np.linalg.norm(d))
        if not (math.isfinite(norm) and norm > 1e-9):
            raise ValueError(f"arm obstacle direction must be non-zero, got {d}")
        d = d / norm
        size = np.array(cfg.arm_slab_size_m)
        centre = p_ee + d * (cfg.arm_gap_m + 0.5 * size[2])
        orn = quaternion_z_to(d)
        body = self.obstacles.place("arm", 0.5 * size, centre, orn, friction=cfg.arm_slab_friction)
        # Move the slab along d until the robot's nearest link is the gap away from it: out of
        # the EE (or of the forearm behind it, which a slab across the EE's path can cut through:
        # an overlapping body is pushed out by the contact solver with a violent impulse), or in
        # towards it. The EE's collision shape is a 3 cm disc, no sphere: no fixed clearance puts
        # the slab at the gap in every direction, and the arm would meet it later than the
        # scenario says.
        for _ in range(50):
            shift = self.obstacle_clearance_m("arm") - cfg.arm_gap_m
            if abs(shift) < 1e-4:
                break
            centre = centre - d * shift
            pb.resetBasePositionAndOrientation(body, centre.tolist(), orn, physicsClientId=self.client_id)

    def obstacle_clearance_m(self, name: str) -> float:
        """Distance between the named obstacle and the robot's nearest link [m]; negative when they
        overlap, ``_CLEARANCE_SEARCH_M`` when nothing of the robot is that close.

        Raises:
            KeyError: no obstacle of that name is placed.
        """
        points = pb.getClosestPoints(self.obstacles.body(name), self.robot_id, distance=_CLEARANCE_SEARCH_M,
                                     physicsClientId=self.client_id)
        return min(point[8] for point in points) if points else _CLEARANCE_SEARCH_M

    # ------------------------------------------------------------------ lifetime
    def _check_open(self) -> None:
        if self._closed:
            raise SimBackendError("backend is closed")

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                pb.disconnect(physicsClientId=self.client_id)
            except pb.error:
                pass

    def __enter__(self) -> PyBulletBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
