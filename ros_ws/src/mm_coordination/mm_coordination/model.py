"""Whole-body kinematics of the mobile manipulator: FK, J_adm, J_u and the 6 x 9 Jacobian J_m.

The Pinocchio model is built from the URDF with a planar root joint (configuration
``[x, y, cos(theta), sin(theta)]``, velocity ``(v_x, v_y, omega)`` in ``base_link`` axes) and the four
wheel joints locked, so it has ``nq = 4 + 7`` and ``nv = 3 + 7``. Following docs/method.md §2:

- the corrected admissible-velocity matrix ``J_adm(theta) = [[cos, 0], [sin, 0], [0, 1]]`` maps
  ``(v, omega)`` to ``(x_dot, y_dot, theta_dot)``; with a planar root joint, ``J_b J_adm`` is exactly the
  ``v_x`` and ``omega`` columns of the root Jacobian (``v_y`` is the forbidden lateral direction);
- the skid-steer ``J_u`` maps wheel-side speeds to ``(v, omega)``:
  ``v = rho (u_l + u_r) / 2``, ``omega = rho (u_r - u_l) / (chi B)``;
- ``J_m = [J_b J_adm J_u, J_arm]`` maps ``u = [u_l, u_r, qdot_1..7]`` to the EE twist.

Twists are ``[v_x, v_y, v_z, w_x, w_y, w_z]`` of the EE frame origin in world-aligned axes
(Pinocchio ``LOCAL_WORLD_ALIGNED``). Poses are ``pinocchio.SE3``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import eigenpy  # ships with Pinocchio (its Python bindings' Eigen layer)
import numpy as np
import pinocchio as pin

from mm_description import RobotParams, robot_params

__all__ = [
    "Kinematics",
    "WholeBodyModel",
    "j_adm",
    "pose_error",
    "yaw_of",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LLT_OK = eigenpy.ComputationInfo.Success
_ZERO_BASE = np.zeros(3)
# Component rotations for a cross product over rows: (a x b)_k = a_{k+1} b_{k+2} - a_{k+2} b_{k+1}.
_ROLL1 = np.array([1, 2, 0])
_ROLL2 = np.array([2, 0, 1])


def pose_error(desired: pin.SE3, actual: pin.SE3) -> np.ndarray:
    """The pose difference ``desired ⊖ actual`` in world-aligned axes.

    Args:
        desired: Desired pose of a frame in the world.
        actual: Actual pose of the same frame in the world.

    Returns:
        ``[p_d - p; log3(R_d R^T)]`` (6,): position error [m] then rotation vector [rad], both in
        world axes. A velocity ``k * pose_error`` drives ``actual`` toward ``desired``.
    """
    error = np.empty(6)
    error[:3] = desired.translation - actual.translation
    error[3:] = pin.log3(desired.rotation @ actual.rotation.T)
    return error


def yaw_of(rotation: np.ndarray) -> float:
    """Yaw (rotation about world z, Z-Y-X convention) of a 3 x 3 rotation matrix [rad]."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def _as_slice(indices: list[int]) -> slice | np.ndarray:
    if all(b - a == 1 for a, b in zip(indices, indices[1:])):
        return slice(indices[0], indices[-1] + 1)
    return np.array(indices)


def j_adm(theta: float) -> np.ndarray:
    """Corrected admissible-velocity matrix (docs/method.md §2): ``(x_dot, y_dot, theta_dot) = J_adm (v, omega)``.

    Args:
        theta: Base heading in the world [rad].

    Returns:
        (3, 2) matrix ``[[cos, 0], [sin, 0], [0, 1]]``.
    """
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])


class Kinematics(NamedTuple):
    """Everything one forward-kinematics pass gives, for one configuration.

    Attributes:
        pose_ee_in_world: EE pose in the world (odom).
        jacobian_base_adm: (6, 2) ``J_b J_adm``, columns ``(v, omega)``.
        jacobian_arm_world: (6, 7) arm Jacobian, world-aligned.
        jacobian_m: (6, 9) whole-body Jacobian in ``u = [u_l, u_r, qdot]``.
    """

    pose_ee_in_world: pin.SE3
    jacobian_base_adm: np.ndarray
    jacobian_arm_world: np.ndarray
    jacobian_m: np.ndarray


class WholeBodyModel:
    """Kinematic model of the skid-steer base plus the 7-DOF arm.

    Attributes:
        params: Robot parameters from mm_description.
        slip_factor: chi >= 1 used in ``J_u`` (may differ from the description's on purpose).
        n_u: Number of whole-body velocity inputs (2 wheel sides + 7 joints).
        J_u: (2, 2) wheel-side speeds [rad/s] -> (v [m/s], omega [rad/s]).
        model: The reduced Pinocchio model (planar root + 7 arm joints).
    """

    n_u: int = 9

    def __init__(self, params: RobotParams | None = None, slip_factor: float | None = None) -> None:
        """Build the model.

        Args:
            params: Robot parameters; ``mm_description.robot_params()`` when None.
            slip_factor: chi >= 1 for ``J_u``; the description's value when None.

        Raises:
            ValueError: slip_factor < 1 or not finite.
        """
        self.params = params if params is not None else robot_params()
        chi = self.params.slip_factor if slip_factor is None else float(slip_factor)
        if not (np.isfinite(chi) and chi >= 1.0):
            raise ValueError(f"slip_factor must be finite and >= 1, got {chi}")
        self.slip_factor = chi
        rho = self.params.wheel_radius_m
        track = self.params.track_m
        self.J_u = np.array(
            [[rho / 2.0, rho / 2.0], [-rho / (chi * track), rho / (chi * track)]]
        )
        self._J_u_inv = np.linalg.inv(self.J_u)

        full = pin.buildModelFromUrdf(str(self.params.urdf_path), pin.JointModelPlanar())
        locked = [full.getJointId(name) for name in self.params.wheel_joints]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        self.data = self.model.createData()
        self._arm_data = self.model.createData()

        arm_ids = [self.model.getJointId(name) for name in self.params.arm_joints]
        if any(j >= self.model.njoints for j in arm_ids):
            raise ValueError("an arm joint of robot_params() is missing from the URDF")
        idx_q = [self.model.joints[j].idx_q for j in arm_ids]
        idx_v = [self.model.joints[j].idx_v for j in arm_ids]
        # Contiguous index ranges become slices (views, no copies) on the hot path.
        self._arm_idx_q: slice | np.ndarray = _as_slice(idx_q)
        self._arm_idx_v: slice | np.ndarray = _as_slice(idx_v)
        self._ee_fid = self.model.getFrameId(self.params.ee_link)
        self._ee_frame = self.model.frames[self._ee_fid]
        arm_base_fid = self.model.getFrameId(self.params.arm_base_link)
        if self._ee_fid >= len(self.model.frames) or arm_base_fid >= len(self.model.frames):
            raise ValueError("ee_link or arm_base_link is missing from the URDF")
        # arm_base_link is fixed to base_link: its placement in base_link is constant.
        q0 = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, q0)
        self.pose_arm_base_in_base: pin.SE3 = self.data.oMf[arm_base_fid].copy()
        self._pose_base_in_arm_base = self.pose_arm_base_in_base.inverse()
        rot = self._pose_base_in_arm_base.rotation
        self._rot6_base_to_arm_base = np.zeros((6, 6))
        self._rot6_base_to_arm_base[:3, :3] = rot
        self._rot6_base_to_arm_base[3:, 3:] = rot

        self._q = pin.neutral(self.model)
        self._q_arm_only = pin.neutral(self.model)
        self._J_m = np.zeros((6, 9))
        lower = np.array(self.params.arm_limits.lower)
        upper = np.array(self.params.arm_limits.upper)
        self.arm_lower = lower
        self.arm_upper = upper

    # ------------------------------------------------------------------ base
    def wheels_to_base(self, u_b: np.ndarray) -> np.ndarray:
        """Wheel-side speeds ``(u_l, u_r)`` [rad/s] -> base ``(v [m/s], omega [rad/s])``."""
        return self.J_u @ np.asarray(u_b, dtype=float)

    def base_to_wheels(self, v_w: np.ndarray) -> np.ndarray:
        """Base ``(v [m/s], omega [rad/s])`` -> wheel-side speeds ``(u_l, u_r)`` [rad/s]."""
        return self._J_u_inv @ np.asarray(v_w, dtype=float)

    def arm_base_in_world(self, base_pose: np.ndarray) -> pin.SE3:
        """Pose of ``arm_base_link`` in the world for base pose ``(x [m], y [m], theta [rad])``."""
        return self.base_in_world(base_pose) * self.pose_arm_base_in_base

    @staticmethod
    def base_in_world(base_pose: np.ndarray) -> pin.SE3:
        """Pose of ``base_link`` in the world for base pose ``(x [m], y [m], theta [rad])``."""
        x, y, theta = (float(v) for v in base_pose)
        return pin.SE3(pin.utils.rotate("z", theta), np.array([x, y, 0.0]))

    # ------------------------------------------------------------ kinematics
    def _set_q(self, base_pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        q = self._q
        theta = float(base_pose[2])
        q[0] = base_pose[0]
        q[1] = base_pose[1]
        q[2] = np.cos(theta)
        q[3] = np.sin(theta)
        q[self._arm_idx_q] = q_arm
        return q

    def _jacobian_and_pose(self, base_pose: np.ndarray, q_arm: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
        q = self._set_q(base_pose, q_arm)
        jac = pin.computeFrameJacobian(self.model, self.data, q, self._ee_fid, _LWA)
        pose = self.data.oMi[self._ee_frame.parentJoint] * self._ee_frame.placement
        return jac, pose

    def kinematics(self, base_pose: np.ndarray, q_arm: np.ndarray) -> Kinematics:
        """EE pose and all Jacobians from one FK pass (the controller's hot path).

        Args:
            base_pose: ``(x [m], y [m], theta [rad])`` of base_link in odom.
            q_arm: (7,) arm joint positions [rad].
        """
        jac, pose = self._jacobian_and_pose(base_pose, q_arm)
        j_base = jac[:, 0:3:2]
        j_m = np.empty((6, 9))
        np.matmul(j_base, self.J_u, out=j_m[:, :2])
        j_m[:, 2:] = jac[:, self._arm_idx_v]
        return Kinematics(pose, j_base, j_m[:, 2:], j_m)

    def ee_pose_in_world(self, base_pose: np.ndarray, q_arm: np.ndarray) -> pin.SE3:
        """EE pose in the world (odom).

        Args:
            base_pose: ``(x [m], y [m], theta [rad])`` of base_link in odom.
            q_arm: (7,) arm joint positions [rad].
        """
        q = self._set_q(base_pose, q_arm)
        pin.forwardKinematics(self.model, self.data, q)
        return self.data.oMi[self._ee_frame.parentJoint] * self._ee_frame.placement

    def ee_pose_in_arm_base(self, q_arm: np.ndarray) -> pin.SE3:
        """EE pose in ``arm_base_link``.

        Args:
            q_arm: (7,) arm joint positions [rad].
        """
        return self._pose_base_in_arm_base * self.ee_pose_in_world(np.zeros(3), q_arm)

    def jacobian_base_adm(self, base_pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        """(6, 2) ``J_b J_adm``: EE twist (world-aligned) per unit base ``v`` [m/s] and ``omega`` [rad/s]."""
        jac, _ = self._jacobian_and_pose(base_pose, q_arm)
        return jac[:, 0:3:2].copy()

    def jacobian_arm_world(self, base_pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        """(6, 7) arm Jacobian, EE origin twist in world-aligned axes per joint rate [rad/s]."""
        jac, _ = self._jacobian_and_pose(base_pose, q_arm)
        return jac[:, self._arm_idx_v].copy()

    def jacobian_arm_in_arm_base(self, q_arm: np.ndarray) -> np.ndarray:
        """(6, 7) arm Jacobian, EE origin twist in ``arm_base_link``-aligned axes per joint rate [rad/s]."""
        jac, _ = self._jacobian_and_pose(np.zeros(3), q_arm)
        return self._rot6_base_to_arm_base @ jac[:, self._arm_idx_v]

    def jacobian_m(self, base_pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        """(6, 9) whole-body Jacobian ``[J_b J_adm J_u, J_arm]`` in ``u = [u_l, u_r, qdot_1..7]``."""
        return self.kinematics(base_pose, q_arm).jacobian_m

    # -------------------------------------------------------- manipulability
    def manipulability(self, q_arm: np.ndarray) -> float:
        """Yoshikawa manipulability ``sqrt(det(J_a J_a^T))`` of the arm (frame independent)."""
        j_arm = self.jacobian_arm_in_arm_base(q_arm)
        return float(np.sqrt(max(np.linalg.det(j_arm @ j_arm.T), 0.0)))

    def manipulability_gradient(self, q_arm: np.ndarray) -> np.ndarray:
        """(7,) gradient of :meth:`manipulability` w.r.t. the arm joints [1/rad].

        Analytic, O(n) in the number of joints: see :meth:`manipulability_gradient_of_jacobian`.
        Returns zeros at a singular configuration (``w`` below 1e-12), where the gradient is
        undefined.
        """
        jac, _ = self._jacobian_and_pose(_ZERO_BASE, q_arm)
        return self.manipulability_gradient_of_jacobian(jac[:, self._arm_idx_v])

    @staticmethod
    def manipulability_gradient_of_jacobian(jacobian_arm: np.ndarray) -> np.ndarray:
        """(n,) manipulability gradient [1/rad] from the arm's geometric Jacobian at that configuration.

        ``w = sqrt(det(M))`` with ``M = J J^T`` is invariant to a rotation of the axes of J, so any
        frame works (world-aligned at any base pose, or the arm base frame). For a serial revolute
        chain, the derivative of column ``j`` w.r.t. ``q_i`` is ``[z_i x v_j ; z_i x z_j]`` for
        ``i <= j`` and ``[z_j x v_i ; 0]`` for ``i > j`` (``v``: linear columns, ``z``: axes), and
        ``dw/dq_i = w tr(M^-1 dJ_i J^T) = w sum_j dJ_i[:, j] . A[:, j]`` with ``A = M^-1 J``. By the
        scalar triple product both sums collapse to running sums over j:

            dw/dq_i = w (z_i . sum_{j >= i} (v_j x a_j + z_j x b_j) + v_i . sum_{j < i} a_j x z_j)

        with ``A = [a; b]``. ``w`` and ``A`` come from one Cholesky factorisation of ``M``.

        Args:
            jacobian_arm: (6, n) arm Jacobian ``[linear; angular]`` of the EE origin, columns in
                chain order [m/rad; 1].

        Returns:
            (n,) gradient; zeros when ``w < 1e-12`` (singular, gradient undefined).
        """
        jac = jacobian_arm
        llt = eigenpy.LLT(jac @ jac.T)
        if llt.info() != _LLT_OK:
            return np.zeros(jac.shape[1])
        w = math.prod(llt.matrixL().diagonal().tolist())  # sqrt(det M) = prod diag(L)
        if not w > 1e-12:
            return np.zeros(jac.shape[1])
        a = llt.solve(jac)  # M^-1 J, (6, n)
        n = jac.shape[1]
        # Rows are x, y, z components; columns are joints. One stacked cross product, three blocks:
        # [v x a | z x b | a x z].
        left = np.concatenate((jac[:3], jac[3:], a[:3]), axis=1)
        right = np.concatenate((a[:3], a[3:], jac[3:]), axis=1)
        crossed = left[_ROLL1] * right[_ROLL2] - left[_ROLL2] * right[_ROLL1]
        upper = crossed[:, :n] + crossed[:, n : 2 * n]
        lower = crossed[:, 2 * n :]
        suffix = upper[:, ::-1].cumsum(axis=1)[:, ::-1]  # sum over j >= i
        prefix = lower.cumsum(axis=1)
        prefix -= lower  # sum over j < i
        grad = (jac[3:] * suffix).sum(axis=0)
        grad += (jac[:3] * prefix).sum(axis=0)
        grad *= w
        return grad
