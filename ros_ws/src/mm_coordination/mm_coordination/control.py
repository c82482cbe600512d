"""Coordination controllers behind one interface: traditional (eq. 11-12), perceptive, perceptive_paper.

All three turn a plan, a measurement and (for the perceptive ones) an s* estimate into a
:class:`Command` that is finite, saturated to the velocity limits by one common factor and
acceleration-limited. A missing or stale measurement or estimate gives a zero command (safe state).

The perceptive controllers do not feed s* straight into the plan (the literal eq. 16, which parks
the free subsystem ``r_dot / k`` ahead and lets the blocked one push at full speed). They follow a
*governed reference* ``s_ref`` (see docs/coordination.md)::

    s_ref_dot = s_dot_nom(s_ref) * clip((lead_max - (s_ref - s*)) / lead_ramp, 0, 1)
    s_ref_dot <= sqrt(2 a_end (s_end - s_ref))          # brake into the plan end

so ``s_ref`` never leads s* by more than ``lead_max_s``: when one subsystem stalls, s* stalls and
both references stop within ``lead_max_s``; when it moves again, ``s_ref`` resumes by itself. With
``lead_ramp_s == lead_max_s`` this is ``sat(1 - (s_ref - s*)/Delta_s_max)``.

- ``perceptive`` (default): base law of eq. 16 on (d, theta) at ``s_ref``; the arm closes the EE
  loop in the world through the *measured* base pose and velocity:
  ``qdot = J_a^+ [r_dot^d(s_ref) + k (r^d(s_ref) - r) - J_b J_adm (v, omega)_meas]``, null space
  pulled toward the planned joints.
- ``perceptive_paper``: base as above, arm tracks its own plan in the arm base frame (eq. 16).
- ``traditional``: time-indexed ``r_dot = r_dot^d(t) + K (r^d(t) - r)`` through ``J_m^+`` with the
  manipulability null-space term, the same resolver, gains and limits as the plan generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import eigenpy  # ships with Pinocchio
import numpy as np
import pinocchio as pin

from mm_coordination.model import WholeBodyModel
from mm_coordination.path import matrix_from_quat
from mm_coordination.perceptive import Estimate
from mm_coordination.plan import (
    COL_BASE_X,
    COL_BASE_Y,
    COL_D,
    COL_SDOT,
    COL_THETA,
    ROW_SIZE,
    SL_P_EE_A,
    SL_P_EE_W,
    SL_Q_ARM,
    SL_QDOT_ARM,
    SL_QUAT_EE_A,
    SL_QUAT_EE_W,
    SL_TWIST_EE_W,
    SL_V_W,
    Plan,
    PlanPoint,
)
from mm_coordination.redundancy import (
    RedundancyResolver,
    ResolverConfig,
    nullspace_gradient,
    sigma_min_exceeds,
    solve_within,
    velocity_limits,
)
from mm_coordination.safety import condition_number

__all__ = [
    "CONTROL_METHODS",
    "Command",
    "Controller",
    "ControllerConfig",
    "Measurement",
    "PerceptiveController",
    "TraditionalController",
    "dls_solve",
    "make_controller",
]

CONTROL_METHODS = ("traditional", "perceptive", "perceptive_paper")
JOINT_LIMIT_BAND_RAD = 0.3  # the perceptive arms' joint-limit push acts this close to a limit [rad]


class Measurement(NamedTuple):
    """What the controller measures, all in odom / base_link.

    Attributes:
        t: Measurement time [s].
        base_pose: (3,) odometry pose (x [m], y [m], theta [rad]); theta unwrapped.
        base_velocity: (2,) measured (v [m/s], omega [rad/s]).
        d: Measured signed travelled distance [m].
        q_arm: (7,) measured arm joints [rad].
    """

    t: float
    base_pose: np.ndarray
    base_velocity: np.ndarray
    d: float
    q_arm: np.ndarray


class Command(NamedTuple):
    """One controller output.

    Attributes:
        v: Base forward speed command [m/s].
        omega: Base yaw-rate command [rad/s].
        u_wheels: (2,) wheel-side speeds (u_l, u_r) [rad/s], consistent with (v, omega).
        qdot_arm: (7,) arm joint velocity command [rad/s].
        p_ee_desired_in_world: (3,) desired EE position used [m].
        quat_ee_desired_in_world: (4,) desired EE orientation used, (x, y, z, w).
        s_ref: Reference path parameter used [m] (traditional: the s at the current time).
        status: ``"tracking"``, ``"governed"`` (s_ref waits for s*), ``"end_of_plan"``, ``"at_rest"``
            (settled at the plan end: exactly zero), ``"stale_measurement"``, ``"no_estimate"``,
            ``"braking: no_estimate"`` (a controlled stop toward it), ``"no_plan"`` or ``"invalid_dt"``.
        saturated: The velocity saturation scaled the command.
        accel_limited: The acceleration limit changed the command.
        safe_stop: The command is the zero safe state.
    """

    v: float
    omega: float
    u_wheels: np.ndarray
    qdot_arm: np.ndarray
    p_ee_desired_in_world: np.ndarray
    quat_ee_desired_in_world: np.ndarray
    s_ref: float
    status: str
    saturated: bool
    accel_limited: bool
    safe_stop: bool


def _default_resolver() -> ResolverConfig:
    return ResolverConfig(method="dls", manipulability_gain=2.0, joint_limit_gain=0.2)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits shared by the three controllers.

    Attributes:
        gain_ee_per_s: EE pose gain K_r (traditional) and k_a (both perceptive arms) [1/s].
        gain_base_per_s: k_b of the perceptive base law on (d, theta) [1/s].
        base_pose_tracking: ``perceptive`` only: the base tracks its planned (x, y, theta) with a
            nonholonomic tracking law instead of (d, theta) (``perceptive_paper`` keeps eq. 16).
        gain_base_lateral_per_m2: Lateral-error gain of that law [1/m^2].
        gain_base_velocity: ``perceptive`` only: the base command also carries this multiple of
            the difference between the law's (v, omega) and the measured one, so a drive that
            follows its command with a lag follows the law's with about 1/(1 + k) of it; 0: none [-].
        gain_arm_nullspace_per_s: Null-space pull of the perceptive arms toward the planned joints [1/s].
        lead_max_s: Largest lead of s_ref over s* [m of s].
        lead_ramp_s: Width over which the governor slows s_ref to zero before ``lead_max_s`` [m of s].
        lead_arm_s: Largest lead of the arm's own reference over the arm's measured progress s_a
            [m of s].
        lead_arm_blocked_s: That lead while the arm makes none of the progress it is asked for
            (an obstacle holds the EE) [m of s]; it grows to ``lead_arm_s`` as the arm follows.
        lead_blocked_s: The reference's lead over s* while the slower subsystem is commanded and
            does not move (blocked) [m of s]; it grows to ``lead_max_s`` as that one follows.
        block_min_speed: Below this speed in its plan [m/s of (v, L omega), or m/s of s] a
            subsystem is not asked to move, so not blocked.
        block_filter_s: Time constant of the responsiveness filter [s].
        characteristic_length_m: L weighing the base's turn rate against its speed [m].
        end_decel_s_per_s2: Deceleration of s_ref into the plan end [m/s^2 of s].
        measurement_timeout_s: Older measurements give the safe state [s].
        estimate_timeout_s: Older s* estimates give the safe state [s].
        resolver: Whole-body redundancy resolution of the traditional controller.
        arm_resolver: Arm-only resolution of the perceptive controllers.
        nullspace_every: Traditional: recompute the manipulability gradient every this many steps.
        acceleration_limits: Apply the base and arm acceleration limits of the description.
        rest_speed: At the plan end the robot counts as settled once every commanded speed
            (v [m/s], omega [rad/s], arm joints [rad/s]) is at most this ...
        rest_base_speed: ... the measured base speed (v [m/s], omega [rad/s]) at most this (a
            coasting base would carry the EE off while the arm is held) ...
        rest_position_m, rest_angle_rad: ... and the EE is this close to the plan's end pose; the
            command is then exactly zero, and stays so until the plan moves again: a rest that
            re-corrects a drift every few seconds is no rest (the operator corrects it).
        rest_deadline_s: This long after the plan stopped (its end stood still and the reference
            reached it) the robot rests wherever it is [s]: a heavy base still settling on its lag
            must not keep the commands alive (every command is exactly zero 2 s after a stop,
            docs/safety.md); until then the arm holds the EE while the base coasts to rest.
        rest_hold_s: The plan end must have stood still this long before the robot may rest or the
            base settle: a reference that merely catches up with a slowly growing plan is not a stop.
        base_settle_m, base_settle_rad: ``perceptive`` with base pose tracking: at the plan end a
            base this close to its planned end pose is no longer corrected (the arm holds the EE
            through the measured base); the nonholonomic tracker cannot remove a lateral error at
            zero feedforward speed and would otherwise nudge the base forever.
        centre_cond_from, centre_cond_full: ``perceptive`` laws: as the arm Jacobian's condition
            number rises from the first to the second (log scale), the base law turns from tracking
            its planned pose to centring the arm (the EE where the plan has it in base_link), fully
            while the singularity guard acts. The arm absorbs the base's pose error (a skid-steer
            slips sideways in every turn) until it runs out of reach; a base that only corrected its
            own pose would let it get there [-].
    """

    gain_ee_per_s: float = 5.0
    gain_base_per_s: float = 2.0
    base_pose_tracking: bool = True
    gain_base_lateral_per_m2: float = 16.0
    gain_base_velocity: float = 1.0
    gain_arm_nullspace_per_s: float = 1.0
    lead_max_s: float = 0.02
    lead_ramp_s: float = 0.01
    lead_arm_s: float = 0.01
    lead_arm_blocked_s: float = 0.001
    lead_blocked_s: float = 0.008
    block_min_speed: float = 0.01
    block_filter_s: float = 0.1
    characteristic_length_m: float = 0.3
    end_decel_s_per_s2: float = 1.0
    measurement_timeout_s: float = 0.2
    estimate_timeout_s: float = 0.2
    resolver: ResolverConfig = field(default_factory=_default_resolver)
    arm_resolver: ResolverConfig = field(default_factory=lambda: ResolverConfig(method="dls", joint_limit_gain=1.0))
    nullspace_every: int = 10
    acceleration_limits: bool = True
    rest_speed: float = 0.02
    rest_base_speed: float = 0.002
    rest_position_m: float = 0.0003
    rest_angle_rad: float = 0.002
    rest_deadline_s: float = 1.6
    rest_hold_s: float = 0.5
    base_settle_m: float = 0.15
    base_settle_rad: float = 0.2
    centre_cond_from: float = 15.0
    centre_cond_full: float = 1000.0

    def __post_init__(self) -> None:
        for name in (
            "gain_ee_per_s",
            "gain_base_per_s",
            "lead_max_s",
            "lead_ramp_s",
            "lead_arm_s",
            "lead_arm_blocked_s",
            "lead_blocked_s",
            "block_min_speed",
            "block_filter_s",
            "characteristic_length_m",
            "end_decel_s_per_s2",
            "measurement_timeout_s",
            "estimate_timeout_s",
            "rest_speed",
            "rest_base_speed",
            "rest_position_m",
            "rest_angle_rad",
            "rest_hold_s",
            "rest_deadline_s",
            "base_settle_m",
            "base_settle_rad",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("gain_base_velocity", "gain_arm_nullspace_per_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.lead_blocked_s > self.lead_max_s:
            raise ValueError(f"lead_blocked_s ({self.lead_blocked_s}) must not exceed lead_max_s ({self.lead_max_s})")
        if self.lead_arm_blocked_s > self.lead_arm_s:
            raise ValueError(f"lead_arm_blocked_s ({self.lead_arm_blocked_s}) must not exceed lead_arm_s ({self.lead_arm_s})")
        if self.lead_ramp_s > self.lead_max_s:
            raise ValueError(f"lead_ramp_s ({self.lead_ramp_s}) must not exceed lead_max_s ({self.lead_max_s})")
        if self.nullspace_every < 1:
            raise ValueError(f"nullspace_every must be >= 1, got {self.nullspace_every}")
        if not (math.isfinite(self.centre_cond_full) and 1.0 <= self.centre_cond_from < self.centre_cond_full):
            raise ValueError(f"need 1 <= centre_cond_from < centre_cond_full, got {self.centre_cond_from}, "
                             f"{self.centre_cond_full}")


def dls_solve(config: ResolverConfig, jacobian: np.ndarray, twist: np.ndarray, u0: np.ndarray) -> np.ndarray:
    """Damped least squares with a null-space term, for the control loop (no weights).

    The rule of ``redundancy.RedundancyResolver`` with ``method="dls"`` (damping
    ``lambda^2 = damping_max^2 (1 - (sigma_min / singular_threshold)^2)`` below the threshold, exact
    null-space projector). Away from singularities (the common case) it costs two 6 x 6 Cholesky
    factorisations: one of ``J J^T - threshold^2 I`` (succeeds exactly when no damping applies)
    and one solve with ``J J^T``; only the damped branch needs ``sigma_min`` itself (eigenvalues).
    Checked against the resolver in the tests.

    Args:
        config: Supplies ``damping_max`` and ``singular_threshold``.
        jacobian: (6, n) task Jacobian, full row rank.
        twist: (6,) task velocity.
        u0: (n,) secondary velocity projected into the null space.
    """
    gram = jacobian @ jacobian.T
    threshold = config.singular_threshold
    if sigma_min_exceeds(gram, threshold):
        u = jacobian.T @ eigenpy.LLT(gram).solve(twist - jacobian @ u0)
        u += u0
        return u
    sigma2_min = float(np.linalg.eigvalsh(gram)[0])
    sigma_min = math.sqrt(max(sigma2_min, 0.0))
    if sigma_min >= threshold:  # at the threshold to rounding: the undamped rule
        y = np.linalg.solve(gram, twist - jacobian @ u0)
        return jacobian.T @ y + u0
    ratio = sigma_min / threshold
    lam2 = config.damping_max * config.damping_max * (1.0 - ratio * ratio)
    damped = gram + lam2 * np.eye(gram.shape[0])
    u = jacobian.T @ np.linalg.solve(damped, twist)
    if sigma2_min > 1e-16:
        u += u0 - jacobian.T @ np.linalg.solve(gram, jacobian @ u0)
    return u


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _in_heading_frame(theta: float, dx: float, dy: float) -> tuple[float, float]:
    """A world-frame planar offset expressed in a frame of heading ``theta`` (forward, left)."""
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy


class Controller:
    """Common part: limits, safe state, acceleration limiting. Subclasses implement :meth:`step`.

    Args:
        model: Kinematic model (the controller's slip factor).
        config: Gains and limits.
    """

    method = "base"

    def __init__(self, model: WholeBodyModel, config: ControllerConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else ControllerConfig()
        self._limits = velocity_limits(model)
        self._inv_limits = 1.0 / self._limits
        params = model.params
        self._v_cap = params.base_max_linear_mps
        self._w_cap = params.base_max_angular_radps
        self._a_lin = params.base_max_linear_accel_mps2
        self._a_ang = params.base_max_angular_accel_radps2
        self._a_arm = params.arm_max_joint_accel_radps2
        ju = model.J_u
        self._ju = (float(ju[0, 0]), float(ju[0, 1]), float(ju[1, 0]), float(ju[1, 1]))
        self._buf = np.empty(ROW_SIZE)
        self._arm_buf = np.empty(ROW_SIZE)
        self._error = np.empty(6)
        self._abs = np.empty(model.n_u)
        self._arm_bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._held: tuple[int, ...] = ()
        self.reset()

    def reset(self) -> None:
        """Forget the previous command (acceleration limiter) and any reference state."""
        self._u_prev = np.zeros(self.model.n_u)
        self._resting = False
        self._t_stopped: float | None = None  # since when the plan stands stopped [s]
        self._t_at_end: float | None = None  # since when the reference stands at the plan's end [s]
        self._plan_end_seen = math.nan
        self._t_plan_end_changed = -math.inf

    def _plan_stopped(self, plan: Plan, t_now: float, at_end: bool) -> bool:
        """The reference is at the plan's end, and the end has not moved for ``rest_hold_s`` (the
        operator stopped commanding)."""
        if plan.s_end != self._plan_end_seen:
            self._plan_end_seen = plan.s_end
            self._t_plan_end_changed = t_now
        if not at_end:
            self._t_at_end = None
        elif self._t_at_end is None:
            self._t_at_end = t_now
        return at_end and t_now - self._t_plan_end_changed >= self.config.rest_hold_s

    def arm_bounds(self, low: np.ndarray | None, high: np.ndarray | None = None) -> None:
        """The arm joint velocities [rad/s] the joint-limit guard will let through this cycle (None:
        no bounds). The perceptive laws resolve their arm task within them."""
        self._arm_bounds = None if low is None or high is None else (np.asarray(low, dtype=float),
                                                                     np.asarray(high, dtype=float))

    @property
    def held_joints(self) -> tuple[int, ...]:
        """Arm joints the last step held at the bounds of :meth:`arm_bounds` (their limit)."""
        return self._held

    def arm_guarded(self, guarded: bool) -> None:
        """The singularity guard slowed or halted the arm in the last cycle (see the perceptive laws;
        the traditional law moves base and arm as one and needs no hint)."""
        del guarded

    def new_plan(self) -> None:
        """A new plan replaced the old one: forget the reference state, but keep the limiter's last
        command (the robot is still moving; the next commands ramp from there)."""
        u = self._u_prev
        self.reset()
        self._u_prev = u

    @property
    def resting(self) -> bool:
        """The robot has settled at the plan end and is commanded exactly zero."""
        return self._resting

    def sent(self, u: np.ndarray) -> None:
        """Tell the limiter what really went out (a guard's scaled command, a watchdog's zero).

        The acceleration limiter continues from the command the robot got, so a zero slipped in
        between two cycles is followed by a ramp, not by a step back to the previous speed.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (self.model.n_u,) or not np.isfinite(u).all():
            raise ValueError(f"sent command must be {self.model.n_u} finite values, got {u!r}")
        self._u_prev = u.copy()

    def _base_twist(self, u_l: float, u_r: float) -> tuple[float, float]:
        """(v, omega) of the wheel-side speeds (u_l, u_r)."""
        j00, j01, j10, j11 = self._ju
        return j00 * u_l + j01 * u_r, j10 * u_l + j11 * u_r

    def _command(self, u: np.ndarray, p_ee: np.ndarray, quat_ee: np.ndarray, s_ref: float, status: str,
                 saturated: bool, limited: bool) -> Command:
        """A non-zero command from u (2 wheel sides + 7 arm joints); u is not modified afterwards."""
        v, omega = self._base_twist(*u[:2].tolist())
        return Command(v, omega, u[:2], u[2:], p_ee, quat_ee, s_ref, status, saturated, limited, False)

    def zero(self, status: str, s_ref: float = 0.0) -> Command:
        """The zero safe state now (the limiter continues from zero)."""
        return self._zero(status, s_ref)

    def _zero(self, status: str, s_ref: float = 0.0) -> Command:
        self._u_prev = np.zeros(self.model.n_u)
        zero3 = np.zeros(3)
        return Command(0.0, 0.0, np.zeros(2), np.zeros(7), zero3, np.array([0.0, 0.0, 0.0, 1.0]), s_ref, status, False, False, True)

    def brake(self, status: str, s_ref: float, dt: float) -> Command:
        """A controlled stop: ramp the previous command to zero within the acceleration limits.

        For a missing s* while the robot is measured (perceptive_reference restarting, a new plan
        not yet estimated), and for a supervisor's fault: the robot is known, so a heavy base is not
        stepped to zero. Once the previous command is zero this is the zero safe state.
        """
        if not (self.config.acceleration_limits and np.any(self._u_prev) and math.isfinite(dt) and dt > 0.0):
            return self._zero(status, s_ref)
        u = self._limit(np.zeros(self.model.n_u), dt)
        if not np.any(u):
            return self._zero(status, s_ref)
        self._u_prev = u
        return self._command(u, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), s_ref, "braking: " + status,
                             False, True)

    def _moving(self) -> None:
        """The plan is not stopped: no rest."""
        self._resting = False
        self._t_stopped = None

    def _rest(self, u: np.ndarray, point: PlanPoint, pose: pin.SE3, base_velocity: np.ndarray,
              t_now: float) -> tuple[np.ndarray, str]:
        """At the end of a stopped plan: exactly zero once the robot has settled (so that a real drive
        with a deadband neither creeps nor hums) or once the plan has stood stopped for
        ``rest_deadline_s``; then zero until the plan moves again."""
        cfg = self.config
        if self._t_stopped is None:  # the stop began when the end stood still and the reference was there
            self._t_stopped = max(self._t_plan_end_changed,
                                  self._t_at_end if self._t_at_end is not None else t_now)
        if not self._resting:
            err = self._pose_error(point, pose.translation, pose.rotation)
            e_p = math.sqrt(float(err[:3] @ err[:3]))
            e_r = math.sqrt(float(err[3:] @ err[3:]))
            v, omega = self._base_twist(*u[:2].tolist())
            speed = max(abs(v), abs(omega), float(np.abs(u[2:]).max()))
            self._resting = (t_now - self._t_stopped >= cfg.rest_deadline_s
                             or (speed <= cfg.rest_speed and float(np.abs(base_velocity).max()) <= cfg.rest_base_speed
                                 and e_p <= cfg.rest_position_m and e_r <= cfg.rest_angle_rad))
        if self._resting:
            return np.zeros_like(u), "at_rest"
        return u, "end_of_plan"

    def _hold(self, plan: Plan, s_ref: float, dt: float) -> Command:
        """The plan has not moved yet (no operator input since it began): there is nothing to
        track, so the robot holds still with exact zeros instead of answering its settling sag."""
        self._resting = True
        return self._finish(np.zeros(self.model.n_u), plan.at(0.0, self._buf), s_ref, "at_rest", dt)

    def _stale(self, measurement: Measurement | None, t_now: float) -> bool:
        return measurement is None or not (t_now - measurement.t <= self.config.measurement_timeout_s)

    def _pose_error(self, point: PlanPoint, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        row = point.row
        err = self._error
        np.subtract(row[SL_P_EE_W], position, out=err[:3])
        err[3:] = pin.log3(matrix_from_quat(row[SL_QUAT_EE_W]) @ rotation.T)
        return err

    def _saturate(self, u: np.ndarray) -> tuple[np.ndarray, float]:
        """One common factor for the per-coordinate limits and the base caps (keeps direction).

        Same rule as ``redundancy.saturate_whole_body`` (checked against it in the tests), with
        fewer temporaries for the control loop.
        """
        mag = np.absolute(u, out=self._abs)
        mag *= self._inv_limits
        peak = float(mag.max())
        if not math.isfinite(peak):
            return np.zeros_like(u), 0.0
        factor = 1.0 / peak if peak > 1.0 else 1.0
        u_l, u_r = u[:2].tolist()
        v, w = self._base_twist(u_l * factor, u_r * factor)
        v, w = abs(v), abs(w)
        extra = 1.0
        if v > self._v_cap:
            extra = self._v_cap / v
        if w > self._w_cap:
            extra = min(extra, self._w_cap / w)
        factor *= extra
        return (u * factor if factor < 1.0 else u), factor

    def _limit(self, u: np.ndarray, dt: float) -> np.ndarray:
        """The acceleration limits, from the previous command (one factor for the base, one for the arm)."""
        if not self.config.acceleration_limits:
            return u
        du = u - self._u_prev
        dv, dw = self._base_twist(*du[:2].tolist())
        dv, dw = abs(dv), abs(dw)
        k_base = 1.0
        if dv > self._a_lin * dt:
            k_base = self._a_lin * dt / dv
        if dw > self._a_ang * dt:
            k_base = min(k_base, self._a_ang * dt / dw)
        du_arm = du[2:]
        peak = float(np.absolute(du_arm, out=self._abs[2:]).max())
        k_arm = min(1.0, self._a_arm * dt / peak) if peak > 0.0 else 1.0
        if k_base < 1.0 or k_arm < 1.0:
            du[:2] *= k_base
            du_arm *= k_arm
            return self._u_prev + du
        return u

    def _finish(self, u: np.ndarray, point: PlanPoint, s_ref: float, status: str, dt: float) -> Command:
        u, factor = self._saturate(u)
        saturated = factor < 1.0
        limited_u = self._limit(u, dt)
        limited = limited_u is not u
        u = limited_u
        if not np.isfinite(u).all():
            return self._zero("invalid_command", s_ref)
        self._u_prev = u
        row = point.row.copy()  # the plan's buffer is reused by the next step
        # u is fresh every step and never modified afterwards: the command's views of it are safe
        return self._command(u, row[SL_P_EE_W], row[SL_QUAT_EE_W], s_ref, status, saturated, limited)

    def step(
        self,
        plan: Plan,
        measurement: Measurement | None,
        estimate: Estimate | None,
        t_now: float,
        dt: float,
    ) -> Command:
        """Compute one command.

        Args:
            plan: The motion plan (may grow between calls).
            measurement: Latest measurement, or None.
            estimate: Latest s* estimate (perceptive controllers), or None.
            t_now: Current time [s] (same clock as the plan's nominal time and the measurements).
            dt: Control period [s].
        """
        raise NotImplementedError


class TraditionalController(Controller):
    """Time-indexed task-space control through the whole-body ``J_m^+`` (eq. 11-12), the baseline."""

    method = "traditional"

    def reset(self) -> None:
        super().reset()
        self._resolver = RedundancyResolver(self.config.resolver)
        self._u0 = np.zeros(self.model.n_u)
        self._steps = 0

    def step(self, plan: Plan, measurement: Measurement | None, estimate: Estimate | None, t_now: float, dt: float) -> Command:
        del estimate
        if not (math.isfinite(dt) and dt > 0.0):
            return self._zero("invalid_dt")
        if self._stale(measurement, t_now):
            return self._zero("stale_measurement")
        if len(plan) == 0:
            return self._zero("no_plan")
        assert measurement is not None
        if plan.s_end <= 0.0:
            return self._hold(plan, 0.0, dt)
        point = plan.at_time(t_now, self._buf)
        kin = self.model.kinematics(measurement.base_pose, measurement.q_arm)
        pose = kin.pose_ee_in_world
        twist = point.twist_ee_in_world + self.config.gain_ee_per_s * self._pose_error(point, pose.translation, pose.rotation)
        at_end = t_now > plan.t_end + dt
        stopped = self._plan_stopped(plan, t_now, at_end)
        if stopped:
            self._u0[:] = 0.0  # at the end of a stopped plan the secondary objective rests too
        elif self._steps % self.config.nullspace_every == 0:
            self._u0 = nullspace_gradient(self.model, measurement.q_arm, self.config.resolver)
        self._steps += 1
        u = self._resolver.solve(kin.jacobian_m, twist, self._u0)
        if stopped:
            u, status = self._rest(u, point, pose, measurement.base_velocity, t_now)
        else:
            self._moving()
            status = "end_of_plan" if at_end else "tracking"
        return self._finish(u, point, point.s, status, dt)


class PerceptiveController(Controller):
    """Coordination in the perceptive reference frame with a governed reference ``s_ref`` (eq. 16).

    Args:
        model: Kinematic model.
        config: Gains and limits.
        compensate: True for ``perceptive`` (arm closes the EE loop in the world through the
            measured base), False for ``perceptive_paper`` (arm tracks its plan in its base frame).
    """

    def __init__(self, model: WholeBodyModel, config: ControllerConfig | None = None, compensate: bool = True) -> None:
        self.compensate = compensate
        self.method = "perceptive" if compensate else "perceptive_paper"
        super().__init__(model, config)
        rot_mount = model.pose_arm_base_in_base.rotation.copy()
        self._rot_mount = rot_mount
        self._p_mount = model.pose_arm_base_in_base.translation.copy()
        self._rot6 = np.zeros((6, 6))
        ju_inv = model._J_u_inv
        self._ju_inv = (float(ju_inv[0, 0]), float(ju_inv[0, 1]), float(ju_inv[1, 0]), float(ju_inv[1, 1]))

    def reset(self) -> None:
        super().reset()
        self._resolver = RedundancyResolver(self.config.arm_resolver)
        self._s_ref: float | None = None
        self._s_a_prev: float | None = None
        self._response = 1.0  # the slower subsystem's responsiveness, filtered
        self._ee_prev: tuple[np.ndarray, np.ndarray] | None = None
        self._arm_tangent: np.ndarray | None = None  # the plan's direction at the arm's reference
        self._ee_progress = math.nan  # the measured EE's motion along it [m of s per s]
        self._arm_response = 1.0  # the arm's responsiveness to its own reference, filtered
        self._arm_guarded = False
        self._own_base = np.zeros(2)  # the base's own (v, omega) of the last cycle (_own_base_motion)

    def arm_guarded(self, guarded: bool) -> None:
        """The singularity guard slowed or halted the arm in the last cycle (it runs after the law).

        Then s_a, and with it s* and the governed reference, can stall: the base would wait at its
        planned pose for an arm that cannot move. While guarded, the base instead works fully to
        bring the EE back to where the plan has it relative to the base (see ``_centre_arm``; short
        of the guard it does so in part, as the arm stretches: ``_stretch``).
        """
        self._arm_guarded = bool(guarded)

    def _centre_arm(self, row: np.ndarray, base_pose: np.ndarray, p_ee: np.ndarray, v_ff: float,
                    omega_ff: float) -> tuple[float, float]:
        """Base law that unstretches the arm: drive along, and turn toward, the EE's offset from its
        planned position in base_link (the compensating arm keeps the EE still meanwhile)."""
        k_b = self.config.gain_base_per_s
        x_meas, y_meas = _in_heading_frame(float(base_pose[2]), float(p_ee[0] - base_pose[0]),
                                           float(p_ee[1] - base_pose[1]))  # measured EE in base_link
        x_plan, y_plan = _in_heading_frame(float(row[COL_THETA]), float(row[SL_P_EE_W][0] - row[COL_BASE_X]),
                                           float(row[SL_P_EE_W][1] - row[COL_BASE_Y]))  # planned EE
        reach = max(math.hypot(x_meas, y_meas), 0.3)
        return v_ff + k_b * (x_meas - x_plan), omega_ff + k_b * (y_meas - y_plan) / reach

    def _stretch(self, jac_arm: np.ndarray) -> float:
        """How far the base law turns from tracking its planned pose to centring the arm, in [0, 1]:
        0 up to ``centre_cond_from``, 1 at ``centre_cond_full`` (log scale of the arm Jacobian's
        condition number)."""
        cfg = self.config
        cond = condition_number(jac_arm)  # inf when rank deficient: fully centring
        if not cond > cfg.centre_cond_from:
            return 0.0
        return min(1.0, math.log(cond / cfg.centre_cond_from) / math.log(cfg.centre_cond_full / cfg.centre_cond_from))

    @property
    def s_ref(self) -> float | None:
        """The governed reference [m of s] (None before the first valid step)."""
        return self._s_ref

    def _own_base_motion(self, measured: np.ndarray) -> np.ndarray:
        """The part of the base's measured (v, omega) that its own commands explain.

        A base lags its command, is held short of it, or coasts down from where it was toward it.
        Each component is kept between zero, the command the wheels last got, and the base's own
        motion of the last cycle; motion outside that range is imposed on the base, by the arm
        when an obstacle pins the arm. Fed forward, that would make the arm compensate the motion
        it causes (a closed chain through the obstacle at a loop gain of one, which spins the base
        round). The arm's pose feedback still absorbs every pose error, whatever moved the base,
        a drive that turns the base by itself (a yaw bias) included.
        """
        v_cmd, omega_cmd = self._base_twist(float(self._u_prev[0]), float(self._u_prev[1]))
        own = self._own_base
        for k, (value, cmd) in enumerate(((float(measured[0]), v_cmd), (float(measured[1]), omega_cmd))):
            prev = float(own[k])
            own[k] = min(max(value, min(0.0, cmd, prev)), max(0.0, cmd, prev))
        return own

    def _solve_arm(self, jacobian: np.ndarray, twist: np.ndarray, u0: np.ndarray) -> np.ndarray:
        """The arm's joint rates for ``twist``, within the joint bounds the cycle set (see
        :meth:`Controller.arm_bounds`).

        Joints the resolution drives past their bounds (a joint at its limit) are held at the bound,
        and the task, less what they give, is resolved again over the other joints: they take over,
        instead of the limit guard clipping the command afterwards and the EE losing that motion.
        """
        if self._arm_bounds is None:
            return self._solve_arm_once(jacobian, twist, u0)
        qdot, held = solve_within(self._solve_arm_once, jacobian, twist, u0, *self._arm_bounds)
        if held.any() and not held.all():
            self._held = tuple(int(i) for i in np.flatnonzero(held))
        return qdot

    def _with_base(self, jac_arm: np.ndarray, jac_base: np.ndarray, twist: np.ndarray, u0: np.ndarray,
                   qdot: np.ndarray, v: float, omega: float) -> tuple[float, float]:
        """Resolve the arm's ``twist`` (net of the base's own motion) again over the joints not held
        at a bound and the base's wheel sides, the base law's ``(v, omega)`` as the base's
        secondary motion: the base follows its law except where the EE needs it.

        ``qdot`` is updated in place; returns the base's (v [m/s], omega [rad/s]). The base counts
        in wheel-side rates [rad/s], as the plan generator's whole-body resolution weighs it.
        """
        free = np.ones(qdot.shape[0], dtype=bool)
        free[list(self._held)] = False
        ju = self.model.J_u
        columns = np.concatenate((jac_arm[:, free], jac_base @ ju), axis=1)
        rest = twist + jac_base @ self._own_base - jac_arm[:, ~free] @ qdot[~free]  # the base's whole motion
        solved = self._solve_arm_once(columns, rest, np.concatenate((u0[free], self._wheels(v, omega))))
        qdot[free] = solved[:-2]
        v_new, omega_new = self._base_twist(float(solved[-2]), float(solved[-1]))
        return float(v_new), float(omega_new)

    def _wheels(self, v: float, omega: float) -> tuple[float, float]:
        """Wheel-side speeds (u_l, u_r) of (v, omega): the inverse of ``_base_twist``."""
        ju_inv = self._ju_inv
        return ju_inv[0] * v + ju_inv[1] * omega, ju_inv[2] * v + ju_inv[3] * omega

    def _solve_arm_once(self, jacobian: np.ndarray, twist: np.ndarray, u0: np.ndarray) -> np.ndarray:
        cfg = self.config.arm_resolver
        try:
            if cfg.method == "dls" and cfg.weights is None:
                return dls_solve(cfg, jacobian, twist, u0)
            return self._resolver.solve(jacobian, twist, u0)
        except np.linalg.LinAlgError:  # numerically singular despite the damping: hold the arm
            return np.zeros(jacobian.shape[1])

    def _filtered_response(self, filtered: float, asked: float, achieved: float, dt: float) -> float:
        """A responsiveness (what was achieved over what was asked, in [0, 1]; 1 when too little
        is asked to tell) low-passed over ``block_filter_s``: the new value of ``filtered``."""
        cfg = self.config
        response = 1.0 if asked < cfg.block_min_speed else min(1.0, max(0.0, achieved / asked))
        return filtered + min(1.0, dt / cfg.block_filter_s) * (response - filtered)

    def _arm_lead(self, s_ref: float, rate_ref: float, s_a: float, dt: float) -> float:
        """How far the arm's own reference may lead its measured progress s_a now [m of s].

        ``lead_arm_s`` while the arm's EE progresses as fast as the arm is asked to move it, down
        to ``lead_arm_blocked_s`` while it makes no progress. Asked is the larger of the
        reference's rate and the rate at which the EE gain closes the arm's gap to the reference;
        achieved is the EE's measured motion along the plan's direction at the arm's reference
        (:meth:`_track_ee_progress`: at a reversal's cusp s_a stands still while the EE moves on
        along the next leg, and an EE sliding along an obstacle makes no progress). Low-passed
        over ``block_filter_s`` as the slower subsystem's responsiveness is. An arm held by an
        obstacle whose joints still move (the reaction shoves the base) thus stops pressing a
        full lead deep, and still feels the obstacle go.
        """
        cfg = self.config
        asked = max(rate_ref, cfg.gain_ee_per_s * max(s_ref - s_a, 0.0))
        achieved = self._ee_progress if math.isfinite(self._ee_progress) else asked
        self._arm_response = self._filtered_response(self._arm_response, asked, achieved, dt)
        return cfg.lead_arm_blocked_s + (cfg.lead_arm_s - cfg.lead_arm_blocked_s) * self._arm_response

    def _press_at_most(self, err: np.ndarray, lead: float) -> None:
        """Cap the part of the arm's pose error ``err`` along the plan's direction at the arm's
        reference (``_arm_tangent``, as :meth:`_track_ee_progress` left it this cycle) to ``lead``
        [m of s], in place.

        s_a never decreases, so an obstacle that pushes the EE back leaves the arm's reference
        further ahead of the EE than its lead: the arm would press a whole push-back deep, and
        with the EE pinned its joints move the base instead. Measured from where the EE is, the
        arm presses at most its lead along the path; errors across the path are corrected in full.
        """
        direction = self._arm_tangent
        if direction is None:
            return  # the plan does not move the EE here: no direction to press along
        length = self.config.characteristic_length_m
        along = float(direction[:3] @ err[:3]) + length * float(direction[3:] @ err[3:])
        if along > lead:
            excess = along - lead
            err[:3] -= excess * direction[:3]
            err[3:] -= (excess / length) * direction[3:]

    def _track_ee_progress(self, pose: pin.SE3, dt: float, arm_row: np.ndarray) -> None:
        """The measured EE's motion since the last cycle along the plan's direction at the arm's
        reference then [m of s per s] (that direction is kept for the next cycle)."""
        length = self.config.characteristic_length_m
        if self._ee_prev is not None and self._arm_tangent is not None:
            p_prev, r_prev = self._ee_prev
            motion = np.concatenate((pose.translation - p_prev, length * pin.log3(pose.rotation @ r_prev.T)))
            self._ee_progress = float(self._arm_tangent @ motion) / dt
        self._ee_prev = (pose.translation.copy(), pose.rotation.copy())
        direction = arm_row[SL_TWIST_EE_W].copy()
        direction[3:] *= length
        norm = float(np.linalg.norm(direction))
        self._arm_tangent = direction / norm if norm > 1e-9 else None

    def _lead(self, plan: Plan, s_ref: float, estimate: Estimate, measurement: Measurement, dt: float) -> float:
        """How far the reference may lead s* now [m of s]: ``lead_max_s`` while the slower subsystem
        moves as its plan asks, down to ``lead_blocked_s`` while it does not move at all.

        A lagging subsystem moves, only slower: the other may run ahead and the arm absorbs the
        difference. A blocked one (an obstacle, or a heavy base's dead start) does not move: the
        other stops close by. The slower subsystem's responsiveness is what it does over what its
        plan asks at the reference: the base's measured (v, L omega) against the plan's, the
        arm's measured progress rate against the plan's pace; low-passed over ``block_filter_s``
        so that a moment of stillness is no block. A plan that asks for no motion there (the
        operator paused) blocks nothing, and neither does a base its last command asks to stand
        still: one its law has where the reference wants it (a base off its plan sideways, where
        its law and its progress s_b disagree on where along the plan it stands) would otherwise
        hold the reference, and the reference the law's target, for good.
        """
        cfg = self.config
        length = cfg.characteristic_length_m
        i, _ = plan.segment_at(s_ref)
        row = plan.rows[min(i + 1, len(plan) - 1)]
        if estimate.s_b <= estimate.s_a:
            v_cmd, omega_cmd = self._base_twist(float(self._u_prev[0]), float(self._u_prev[1]))
            asked = min(math.hypot(float(row[SL_V_W.start]), length * float(row[SL_V_W.start + 1])),
                        math.hypot(v_cmd, length * omega_cmd))
            achieved = math.hypot(float(measurement.base_velocity[0]), length * float(measurement.base_velocity[1]))
        else:
            asked = float(row[COL_SDOT])
            achieved = (estimate.s_a - self._s_a_prev) / dt if self._s_a_prev is not None else asked
        self._s_a_prev = estimate.s_a
        self._response = self._filtered_response(self._response, asked, achieved, dt)
        return cfg.lead_blocked_s + (cfg.lead_max_s - cfg.lead_blocked_s) * self._response

    def _governed(self, plan: Plan, sigma: float, progress: float, lead: float,
                  dt: float) -> tuple[float, float, float, int]:
        """Advance a governed reference ``sigma`` [m of s] by one period ``dt`` [s].

        It runs at the plan's nominal pace, slowed to a stop over ``lead_ramp_s`` as it comes to
        lead ``progress`` by ``lead``, and braked into the plan end.

        Returns:
            (new sigma, its rate [m of s per s], the governor's factor in [0, 1], the plan segment
            of the old sigma).
        """
        cfg = self.config
        n = len(plan)
        i, _ = plan.segment_at(sigma)
        sdot_nom = float(plan._rows[min(i + 1, n - 1), COL_SDOT])
        ratio = min(1.0, max(0.0, (lead - (sigma - progress)) / cfg.lead_ramp_s))
        brake = math.sqrt(2.0 * cfg.end_decel_s_per_s2 * max(plan.s_end - sigma, 0.0))
        new = max(min(sigma + min(sdot_nom * ratio, brake) * dt, plan.s_end), sigma)
        return new, (new - sigma) / dt, ratio, i

    def step(self, plan: Plan, measurement: Measurement | None, estimate: Estimate | None, t_now: float, dt: float) -> Command:
        cfg = self.config
        self._held = ()
        if not (math.isfinite(dt) and dt > 0.0):
            return self._zero("invalid_dt")
        if self._stale(measurement, t_now):
            return self._zero("stale_measurement", self._s_ref or 0.0)
        if len(plan) == 0:
            return self._zero("no_plan")
        if estimate is None or (estimate.t is not None and not (t_now - estimate.t <= cfg.estimate_timeout_s)):
            return self.brake("no_estimate", self._s_ref or 0.0, dt)
        assert measurement is not None
        # One finiteness check for every input (a NaN or inf anywhere makes the sum non-finite).
        if not math.isfinite(float(measurement.base_pose.sum()) + float(measurement.q_arm.sum())
                             + float(measurement.base_velocity.sum()) + measurement.d + estimate.s_star):
            return self._zero("invalid_measurement", self._s_ref or 0.0)
        if plan.s_end <= 0.0:
            return self._hold(plan, 0.0, dt)
        # The reference of both subsystems, held within a lead of s*: it waits for the slower one.
        s_prev = self._s_ref if self._s_ref is not None else estimate.s_star
        lead = self._lead(plan, s_prev, estimate, measurement, dt)
        s_ref, rate_ref, ratio, segment = self._governed(plan, s_prev, estimate.s_star, lead, dt)
        self._s_ref = s_ref
        if s_ref >= plan.s_end:
            status = "end_of_plan"
        elif ratio < 1.0:
            status = "governed"
        else:
            status = "tracking"
        stopped = self._plan_stopped(plan, t_now, status == "end_of_plan")
        i, alpha = plan._segment_near(s_ref, segment)  # s_ref moved by at most a segment or so
        point = PlanPoint(plan._interpolate(i, alpha, self._buf), i)
        row = point.row
        sdot_nom = float(row[COL_SDOT])
        scale = rate_ref / sdot_nom if sdot_nom > 1e-12 and status != "end_of_plan" else 0.0
        # The arm's own reference leads the arm's measured progress by at most lead_arm_s: a light,
        # fast arm tracks within millimetres, so a larger gap means it is blocked, and an arm driven
        # centimetres into an obstacle shoves the whole robot. Held by an obstacle, it presses only
        # lead_arm_blocked_s ahead: enough to feel the obstacle go.
        arm_row, arm_point = row, point
        arm_lead = self._arm_lead(s_ref, rate_ref, estimate.s_a, dt)
        s_arm = estimate.s_a + arm_lead
        if s_arm < s_ref:
            j, beta = plan._segment_near(s_arm, segment)
            arm_row = plan._interpolate(j, beta, self._arm_buf)
            arm_point = PlanPoint(arm_row, j)
        model = self.model
        u = np.empty(model.n_u)
        # base: eq. 16 on (d, theta)
        base_pose = measurement.base_pose
        v_ff, omega_ff = row[SL_V_W].tolist()
        v_ff *= scale
        omega_ff *= scale
        k_b = cfg.gain_base_per_s
        e_theta = _wrap(float(row[COL_THETA]) - float(base_pose[2]))
        if self.compensate and cfg.base_pose_tracking:
            # Nonholonomic pose tracking of the planned (x, y, theta) (Kanayama et al. 1990): the
            # base also works off its lateral and longitudinal position error, so slip and lag do
            # not pile up into a base pose the arm can no longer reach around.
            e_x, e_y = _in_heading_frame(float(base_pose[2]), float(row[COL_BASE_X]) - float(base_pose[0]),
                                         float(row[COL_BASE_Y]) - float(base_pose[1]))
            v = v_ff * math.cos(e_theta) + k_b * e_x
            omega = omega_ff + k_b * e_theta + cfg.gain_base_lateral_per_m2 * v_ff * e_y
            if stopped and math.hypot(e_x, e_y) <= cfg.base_settle_m \
                    and abs(e_theta) <= cfg.base_settle_rad:
                v = omega = 0.0  # settled: the arm holds the EE through the measured base
        else:  # eq. 16 on (d, theta), the seed's base law
            v = v_ff + k_b * (float(row[COL_D]) - measurement.d)
            omega = omega_ff + k_b * e_theta
        # arm: one FK + Jacobian pass; columns (v, omega) of J_b J_adm and the arm columns
        q = measurement.q_arm
        jac, pose = model._jacobian_and_pose(base_pose, q)
        self._track_ee_progress(pose, dt, arm_row)
        jac_arm = jac[:, model._arm_idx_v]
        weight = 1.0 if self._arm_guarded else self._stretch(jac_arm)
        if weight > 0.0:  # the more stretched the arm, the more the base unstretches it
            v_c, omega_c = self._centre_arm(row, base_pose, pose.translation, v_ff, omega_ff)
            v += weight * (v_c - v)
            omega += weight * (omega_c - omega)
        u0 = arm_row[SL_Q_ARM] - q
        # The pull toward the planned joints keeps the reference's pace: a robot that waits (a
        # blocked subsystem, the end of a stopped plan) waits in its null space too, where the base
        # stands off its planned pose and the planned joints are no target the arm can reach.
        u0 *= cfg.gain_arm_nullspace_per_s * min(1.0, scale)
        if cfg.arm_resolver.joint_limit_gain > 0.0:
            # Keep off the joint limits (null space only), acting only inside a band near a limit,
            # so that an arm at rest away from its limits stays at rest.
            band = JOINT_LIMIT_BAND_RAD
            low = q - model.arm_lower
            high = model.arm_upper - q
            if low.min() < band or high.min() < band:  # usually every joint is clear of the band
                push = np.clip((band - low) / band, 0.0, 1.0) - np.clip((band - high) / band, 0.0, 1.0)
                u0 += cfg.arm_resolver.joint_limit_gain * push
        k_a = cfg.gain_ee_per_s
        if self.compensate:
            twist = arm_row[SL_TWIST_EE_W] * scale
            err = self._pose_error(arm_point, pose.translation, pose.rotation)
            self._press_at_most(err, arm_lead)
            err *= k_a
            twist += err
            jac_base = jac[:, 0:3:2]  # the EE's motion per unit (v, omega)
            twist -= jac_base @ self._own_base_motion(measurement.base_velocity)
            u[2:] = self._solve_arm(jac_arm, twist, u0)
            if self._held:
                # A joint at its limit: the EE's motion is resolved again over the other joints and
                # the base together, the base's own law kept in the null space, so the base gives
                # what the arm cannot reach within its limits. Otherwise a base off its plan where
                # a skid-steer cannot correct it (a lateral error on a plan that stands still)
                # waits for an arm that waits for the base.
                v, omega = self._with_base(jac_arm, jac_base, twist, u0, u[2:], v, omega)
        else:
            theta = float(base_pose[2])
            c, s = math.cos(theta), math.sin(theta)
            rot_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            rot_a = rot_base @ self._rot_mount
            p_a = rot_base @ self._p_mount
            p_a[0] += base_pose[0]
            p_a[1] += base_pose[1]
            rot_t = rot_a.T
            position_a = rot_t @ (pose.translation - p_a)
            rotation_a = rot_t @ pose.rotation
            rot6 = self._rot6
            rot6[:3, :3] = rot_t
            rot6[3:, 3:] = rot_t
            jac_a = rot6 @ jac_arm
            err = self._error
            err[:3] = arm_row[SL_P_EE_A] - position_a
            err[3:] = pin.log3(matrix_from_quat(arm_row[SL_QUAT_EE_A]) @ rotation_a.T)
            twist = jac_a @ (arm_row[SL_QDOT_ARM] * scale) + k_a * err
            u[2:] = self._solve_arm(jac_a, twist, u0)
        k_v = cfg.gain_base_velocity
        if k_v and self.compensate and cfg.base_pose_tracking:
            # A heavy drive answers its command late (a first-order lag): commanding what it misses
            # as well, k_v times over, shortens that lag to about 1/(1 + k_v) of itself.
            v += k_v * (v - float(measurement.base_velocity[0]))
            omega += k_v * (omega - float(measurement.base_velocity[1]))
        u[0], u[1] = self._wheels(v, omega)
        if self._arm_guarded:
            # Near the singularity the arm's demand blows up; one common saturation factor would then
            # scale the unstretching base motion to nothing. The arm is saturated on its own first.
            peak = float(np.max(np.abs(u[2:]) * self._inv_limits[2:]))
            if peak > 1.0:
                u[2:] /= peak
        if stopped:
            u, status = self._rest(u, arm_point, pose, measurement.base_velocity, t_now)
        else:
            self._moving()
        return self._finish(u, arm_point, s_ref, status, dt)


def make_controller(method: str, model: WholeBodyModel, config: ControllerConfig | None = None) -> Controller:
    """Build a controller by name.

    Args:
        method: ``"traditional"``, ``"perceptive"`` (default elsewhere) or ``"perceptive_paper"``.
        model: Kinematic model.
        config: Gains and limits (defaults when None).

    Raises:
        ValueError: unknown method.
    """
    if method == "traditional":
        return TraditionalController(model, config)
    if method == "perceptive":
        return PerceptiveController(model, config, compensate=True)
    if method == "perceptive_paper":
        return PerceptiveController(model, config, compensate=False)
    raise ValueError(f"unknown control method {method!r}; expected one of {CONTROL_METHODS}")
