"""Redundancy resolution (eq. 11): ``u = J^+ r_dot + (I - J^+ J) u0``, null-space objectives, saturation.

Three inverses are offered (docs/method.md §3):

- ``"pinv"``: the Moore-Penrose pseudo-inverse;
- ``"weighted"``: the weighted pseudo-inverse ``W^-1 J^T (J W^-1 J^T)^-1`` minimising ``u^T W u``
  (larger weight = costlier coordinate, e.g. the heavy base);
- ``"dls"``: damped least squares, ``J^T (J J^T + lambda^2 I)^-1``, with the damping that ramps up
  only near a singularity (Nakamura / Maciejewski):
  ``lambda^2 = damping_max^2 (1 - (sigma_min / singular_threshold)^2)`` when
  ``sigma_min < singular_threshold``, else 0. When ``weights`` are given, DLS is applied to the
  weighted Jacobian as well.

The null-space term always uses the exact projector of the (weighted) Jacobian, so it never
disturbs the task, even with damping. The maths is done through the eigen-decomposition of the
6 x 6 matrix ``J J^T`` (cheaper than an SVD of J for the 6 x 9 case). DLS away from singularities
(the common case) takes a shortcut with the same result: a Cholesky factorisation of
``J J^T - singular_threshold^2 I`` succeeds exactly when ``sigma_min > singular_threshold``, i.e.
when no damping applies, and then ``u = J^T (J J^T)^-1 (r_dot - J u0) + u0`` is one Cholesky solve.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import math

import eigenpy  # ships with Pinocchio
import numpy as np

from mm_coordination.model import WholeBodyModel

__all__ = [
    "METHODS",
    "RedundancyResolver",
    "ResolverConfig",
    "joint_limit_gradient",
    "nullspace_gradient",
    "saturate_common",
    "solve_within",
    "saturate_whole_body",
    "sigma_min_exceeds",
    "velocity_limits",
]

METHODS = ("pinv", "weighted", "dls")
_RANK_TOL = 1e-8  # singular values below this count as zero (rank decision) [Jacobian units]
_LLT_OK = eigenpy.ComputationInfo.Success
_SHIFTS: dict[tuple[int, float], np.ndarray] = {}


def _shifted_identity(size: int, value: float) -> np.ndarray:
    """``value * I`` of the given size, cached (read-only; the control loop subtracts it every step)."""
    key = (size, value)
    shift = _SHIFTS.get(key)
    if shift is None:
        shift = value * np.eye(size)
        shift.flags.writeable = False
        if len(_SHIFTS) < 64:
            _SHIFTS[key] = shift
    return shift


def sigma_min_exceeds(gram: np.ndarray, threshold: float) -> bool:
    """True when the smallest eigenvalue of the symmetric ``gram`` exceeds ``threshold^2``.

    One Cholesky factorisation of ``gram - threshold^2 I`` (positive definite exactly then), much
    cheaper than an eigen-decomposition when only the comparison matters.

    Args:
        gram: (m, m) symmetric matrix, e.g. ``J J^T``.
        threshold: Singular-value threshold (of J) [Jacobian units].
    """
    return eigenpy.LLT(gram - _shifted_identity(gram.shape[0], threshold * threshold)).info() == _LLT_OK


@dataclass(frozen=True)
class ResolverConfig:
    """Configuration of :class:`RedundancyResolver`.

    Attributes:
        method: ``"pinv"``, ``"weighted"`` or ``"dls"``.
        weights: One positive cost per coordinate of ``u`` (larger = costlier); required for
            ``"weighted"``, optional for ``"dls"``, ignored by ``"pinv"``.
        damping_max: Largest DLS damping ``lambda`` [Jacobian units, m/rad for the arm].
        singular_threshold: ``sigma_min`` below which the DLS damping ramps up [same units].
        manipulability_gain: ``k_m`` of the null-space manipulability gradient [rad/s per unit].
        joint_limit_gain: ``k_jl`` of the null-space joint-limit term [1/s].
    """

    method: str = "dls"
    weights: tuple[float, ...] | None = None
    damping_max: float = 0.05
    singular_threshold: float = 0.02
    manipulability_gain: float = 0.0
    joint_limit_gain: float = 0.0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.weights is not None:
            weights = np.asarray(self.weights, dtype=float)
            if weights.ndim != 1 or weights.size == 0 or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
                raise ValueError(f"weights must be a non-empty tuple of positive finite numbers, got {self.weights}")
            object.__setattr__(self, "weights", tuple(float(w) for w in weights))
        elif self.method == "weighted":
            raise ValueError("method 'weighted' needs weights (one per coordinate of u)")
        for name in ("damping_max", "singular_threshold", "manipulability_gain", "joint_limit_gain"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not self.singular_threshold > 0.0:
            raise ValueError(f"singular_threshold must be > 0, got {self.singular_threshold}")


class RedundancyResolver:
    """Solve ``J u = r_dot`` for the redundant whole body, with a null-space secondary task."""

    def __init__(self, config: ResolverConfig) -> None:
        """Args: config: the resolver's configuration."""
        self.config = config
        self._sigma_min = float("nan")
        self._gram: np.ndarray | None = None  # set when sigma_min is computed on demand
        self._damping = 0.0
        self._fast_dls = config.method == "dls" and config.singular_threshold > _RANK_TOL
        use_weights = config.weights is not None and config.method in ("weighted", "dls")
        self._inv_sqrt_w = 1.0 / np.sqrt(np.asarray(config.weights)) if use_weights else None

    def last_sigma_min(self) -> float:
        """Smallest singular value of the last (weighted) Jacobian solved (NaN before any solve)."""
        if self._gram is not None:  # the undamped DLS shortcut defers this eigenvalue
            self._sigma_min = math.sqrt(max(float(np.linalg.eigvalsh(self._gram)[0]), 0.0))
            self._gram = None
        return self._sigma_min

    def last_damping(self) -> float:
        """DLS damping ``lambda`` used in the last solve (0 for pinv/weighted)."""
        return self._damping

    def solve(self, jacobian: np.ndarray, twist: np.ndarray, u0: np.ndarray | None = None) -> np.ndarray:
        """Resolve the task twist into whole-body velocities.

        Args:
            jacobian: (m, n) task Jacobian, e.g. ``J_m`` (6, 9).
            twist: (m,) desired task velocity, e.g. EE twist [m/s, rad/s].
            u0: (n,) desired secondary velocity projected in the null space (None = none).

        Returns:
            (n,) velocities ``u``. Exactly solves the task when it is feasible and the Jacobian is
            well conditioned; least-squares (or damped) otherwise.

        Raises:
            ValueError: shapes do not match, or the weights length is not n.
        """
        jac = np.asarray(jacobian, dtype=float)
        rdot = np.asarray(twist, dtype=float)
        if jac.ndim != 2 or rdot.shape != (jac.shape[0],):
            raise ValueError(f"jacobian {jac.shape} and twist {rdot.shape} do not match")
        m, n = jac.shape
        scale = self._inv_sqrt_w
        if scale is not None:
            if scale.shape[0] != n:
                raise ValueError(f"weights have {scale.shape[0]} entries, the Jacobian has {n} columns")
            jac_t = jac * scale
        else:
            jac_t = jac
        u0_t = None
        if u0 is not None:
            u0_arr = np.asarray(u0, dtype=float)
            if u0_arr.shape != (n,):
                raise ValueError(f"u0 has shape {u0_arr.shape}, expected ({n},)")
            u0_t = u0_arr / scale if scale is not None else u0_arr
        gram = jac_t @ jac_t.T
        if self._fast_dls and m <= n and sigma_min_exceeds(gram, self.config.singular_threshold):
            # sigma_min > threshold > rank tolerance: no damping, full rank, J_t^+ = J_t^T gram^-1
            self._gram = gram
            self._damping = 0.0
            llt = eigenpy.LLT(gram)
            if u0_t is None:
                u_t = jac_t.T @ llt.solve(rdot)
            else:
                u_t = jac_t.T @ llt.solve(rdot - jac_t @ u0_t)
                u_t += u0_t
            return u_t * scale if scale is not None else u_t
        self._gram = None
        evals, basis = np.linalg.eigh(gram)  # ascending, sigma_i^2
        sigma2 = np.maximum(evals, 0.0)
        rank_max = min(m, n)
        self._sigma_min = float(np.sqrt(sigma2[m - rank_max]))
        nonzero = sigma2 > _RANK_TOL**2
        lam2 = 0.0
        cfg = self.config
        if cfg.method == "dls" and self._sigma_min < cfg.singular_threshold:
            ratio = self._sigma_min / cfg.singular_threshold
            lam2 = cfg.damping_max**2 * (1.0 - ratio * ratio)
        self._damping = float(np.sqrt(lam2))
        inv_task = np.zeros(m)
        if lam2 > 0.0:
            inv_task = 1.0 / (sigma2 + lam2)
        else:
            inv_task[nonzero] = 1.0 / sigma2[nonzero]
        # u_t = J_t^T U diag(inv) U^T r_dot
        u_t = jac_t.T @ (basis @ (inv_task * (basis.T @ rdot)))
        if u0_t is not None:
            inv_exact = np.zeros(m)
            inv_exact[nonzero] = 1.0 / sigma2[nonzero]
            # P u0 = u0 - J_t^T U diag(1/sigma^2) U^T J_t u0  (exact projector onto ker J_t)
            u_t = u_t + u0_t - jac_t.T @ (basis @ (inv_exact * (basis.T @ (jac_t @ u0_t))))
        return u_t * scale if scale is not None else u_t


def joint_limit_gradient(model: WholeBodyModel, q_arm: np.ndarray) -> np.ndarray:
    """(7,) gradient of ``H(q) = -1/2 sum(((q_i - mid_i) / half_range_i)^2)`` [1/rad].

    Following it pushes each joint toward the middle of its range, harder near the limits
    relative to the range.

    Args:
        model: Provides the URDF joint limits.
        q_arm: (7,) arm joint positions [rad].
    """
    mid = 0.5 * (model.arm_upper + model.arm_lower)
    half = 0.5 * (model.arm_upper - model.arm_lower)
    return -(np.asarray(q_arm, dtype=float) - mid) / (half * half)


def nullspace_gradient(model: WholeBodyModel, q_arm: np.ndarray, config: ResolverConfig) -> np.ndarray:
    """(9,) secondary velocity ``u0 = k_m grad w + k_jl grad H`` (zeros for the two wheel sides).

    Args:
        model: The whole-body model.
        q_arm: (7,) arm joint positions [rad].
        config: Supplies ``manipulability_gain`` and ``joint_limit_gain``.
    """
    u0 = np.zeros(model.n_u)
    if config.manipulability_gain > 0.0:
        u0[2:] += config.manipulability_gain * model.manipulability_gradient(q_arm)
    if config.joint_limit_gain > 0.0:
        u0[2:] += config.joint_limit_gain * joint_limit_gradient(model, q_arm)
    return u0


def solve_within(solve: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray], jacobian: np.ndarray,
                 twist: np.ndarray, u0: np.ndarray, low: np.ndarray, high: np.ndarray,
                 passes: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Resolve ``twist`` over the columns of ``jacobian`` within per-column bounds [low, high].

    Columns the resolution drives past a bound (a joint at its limit) are held at the bound, and
    the task, less what they give, is resolved again over the others: they take over, instead of
    a clip afterwards losing that motion. Each of ``passes`` may hold more columns.

    Args:
        solve: ``solve(jacobian, twist, u0)`` of a resolver (any column subset).
        jacobian: (m, n) task Jacobian.
        twist: (m,) task velocity.
        u0: (n,) secondary velocity.
        low, high: (n,) velocity bounds (``-inf`` / ``inf`` for none).
        passes: How many times to hold and resolve again.

    Returns:
        (u, held): the velocities, and the (n,) mask of the columns held at a bound.
    """
    u = solve(jacobian, twist, u0)
    held = np.zeros(u.shape[0], dtype=bool)
    for _ in range(passes):
        over = ~held & ((u < low) | (u > high))
        if not over.any():
            break
        held |= over
        if held.all():  # nothing left to take over: the caller's guard clips
            break
        u = np.where(held, np.clip(u, low, high), u)
        free = ~held
        u[free] = solve(jacobian[:, free], twist - jacobian[:, held] @ u[held], u0[free])
    return u, held


def saturate_common(u: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, float]:
    """Scale ``u`` by one factor ``<= 1`` so that ``|u_i| <= limits_i``; the direction is kept.

    Args:
        u: (n,) velocities.
        limits: (n,) positive limits, same units.

    Returns:
        ``(u_scaled, factor)``. A non-finite ``u`` gives ``(zeros, 0.0)``: a safe stop.

    Raises:
        ValueError: shapes differ or a limit is not positive.
    """
    u_arr = np.asarray(u, dtype=float)
    lim = np.asarray(limits, dtype=float)
    if u_arr.shape != lim.shape:
        raise ValueError(f"u {u_arr.shape} and limits {lim.shape} differ in shape")
    if not (lim > 0.0).all():
        raise ValueError(f"limits must be positive, got {lim}")
    if not np.isfinite(u_arr).all():
        return np.zeros_like(u_arr), 0.0
    magnitude = np.abs(u_arr)
    over = magnitude > lim
    if not over.any():
        return u_arr.copy(), 1.0
    factor = float((lim[over] / magnitude[over]).min())
    return u_arr * factor, factor


def velocity_limits(model: WholeBodyModel) -> np.ndarray:
    """(9,) limits of ``u = [u_l, u_r, qdot_1..7]`` [rad/s].

    The wheel limit is the URDF wheel velocity limit, lowered to the wheel speed at which straight
    driving reaches the operating cap ``base_max_linear_mps``. The yaw-rate cap is not a per-wheel
    bound: use :func:`saturate_whole_body` to respect it too. Arm limits are the URDF's.
    """
    params = model.params
    wheel = min(params.wheel_max_radps, params.base_max_linear_mps / params.wheel_radius_m)
    return np.concatenate(([wheel, wheel], np.asarray(params.arm_limits.velocity, dtype=float)))


def saturate_whole_body(
    model: WholeBodyModel, u: np.ndarray, limits: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """One common factor for the per-coordinate limits and the base caps ``|v|``, ``|omega|``.

    Args:
        model: Supplies ``J_u`` and the base caps.
        u: (9,) whole-body velocities ``[u_l, u_r, qdot_1..7]`` [rad/s].
        limits: (9,) per-coordinate limits; :func:`velocity_limits` when None.

    Returns:
        ``(u_scaled, factor)``; ``(zeros, 0.0)`` for a non-finite ``u``.
    """
    lim = velocity_limits(model) if limits is None else np.asarray(limits, dtype=float)
    scaled, factor = saturate_common(u, lim)
    if factor == 0.0:
        return scaled, factor
    ju = model.J_u
    u_l, u_r = float(scaled[0]), float(scaled[1])
    v = float(ju[0, 0]) * u_l + float(ju[0, 1]) * u_r
    w = float(ju[1, 0]) * u_l + float(ju[1, 1]) * u_r
    extra = 1.0
    if abs(v) > model.params.base_max_linear_mps:
        extra = min(extra, model.params.base_max_linear_mps / abs(v))
    if abs(w) > model.params.base_max_angular_radps:
        extra = min(extra, model.params.base_max_angular_radps / abs(w))
    return scaled * extra, factor * extra
