"""The coordination_controller node's cycle: plan, s* estimate, measurement → guarded command (pure).

:class:`ControlCycle` is the one place where a control cycle is decided, so an in-process run
does what the graph does. Per call, in order:

1. the cycle's period: a late cycle (a loaded machine, a burst of queued states) counts for at
   most twice the usual period, so the acceleration limiter never takes a bigger step;
2. a new plan (a new name) tells the law to forget its reference but keep the limiter's state;
3. the estimate gate: an s* measured on another plan, or beyond our copy of the plan by more than
   a chunk or two, is no estimate (it would index this plan wrongly);
4. the measured travelled distance d is put on the plan's origin once an estimate (or, for the
   time-indexed baseline, the plan) is there;
5. the control law (:mod:`mm_coordination.control`);
6. the guards after the law (:mod:`mm_coordination.safety`): arm motion toward a joint limit stops
   at a margin; the part of the arm's motion that raises the arm Jacobian's condition number is
   slowed, then halted (the rest of the arm and the base stay free);
7. the supervisor (:mod:`mm_coordination.supervisor`), independent of the law: a robot that
   leaves its plan (off the path, faster than the plan, moving after it stopped, a non-finite
   command) is braked to zero with ``fault: <name>``, and the caller ends the plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mm_coordination.control import Command, Controller, ControllerConfig, Measurement, make_controller
from mm_coordination.model import WholeBodyModel
from mm_coordination.perceptive import Estimate
from mm_coordination.plan import Plan, plan_id, same_plan
from mm_coordination.safety import JointLimitGuard, SingularityGuard, condition_number
from mm_coordination.supervisor import Supervisor, SupervisorConfig

__all__ = ["CycleOutput", "ControlCycle", "ControlCycleConfig", "GuardConfig", "PLAN_COPY_LAG_S"]

#: Joint step of the condition number's finite-difference gradient (singularity guard) [rad].
SINGULARITY_GRADIENT_STEP_RAD = 1e-5

#: The controller's copy of the plan may trail the estimator's by a chunk (10 Hz) or two [m of s].
PLAN_COPY_LAG_S = 0.05


@dataclass(frozen=True)
class GuardConfig:
    """The guards after the control law.

    Attributes:
        joint_limit_margin_rad: Arm motion toward a limit stops this far inside it [rad].
        joint_limit_braking_s: Time constant of the approach to that margin [s].
        singularity_cond_slow: Arm Jacobian condition number where slowing starts [-].
        singularity_cond_halt: Condition number where motion into the singularity stops [-].
        singularity_horizon_s: Look-ahead telling whether a command raises the condition number [s].
    """

    joint_limit_margin_rad: float = 0.05
    joint_limit_braking_s: float = 0.1
    singularity_cond_slow: float = 1000.0
    singularity_cond_halt: float = 3000.0
    singularity_horizon_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("joint_limit_margin_rad", "joint_limit_braking_s", "singularity_horizon_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")


@dataclass(frozen=True)
class ControlCycleConfig:
    """Configuration of :class:`ControlCycle`.

    Attributes:
        method: ``traditional``, ``perceptive`` or ``perceptive_paper``.
        controller: Gains and limits of the law.
        guards: The guards after the law.
        supervisor: The supervisor's bounds.
        period_s: The usual cycle period [s] (the first cycle's, and the start of its estimate).
    """

    method: str = "perceptive"
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    guards: GuardConfig = field(default_factory=GuardConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    period_s: float = 0.01

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ValueError(f"period_s must be finite and > 0, got {self.period_s}")


class CycleOutput(NamedTuple):
    """One cycle's result.

    Attributes:
        command: What to send (already guarded).
        dt: The period the cycle used [s].
        estimate: The estimate the law used (None: none passed the gate, or the baseline).
        limit_joints: Indices of arm joints the joint-limit guard stopped.
        singularity: ``"ok"``, ``"slowing"`` or ``"halted"``.
        condition: Arm Jacobian condition number at the measured joints [-] (NaN if not computed).
        fault: The supervisor's fault on this plan (``""`` for none): the plan must end.
    """

    command: Command
    dt: float
    estimate: Estimate | None
    limit_joints: tuple[int, ...]
    singularity: str
    condition: float
    fault: str = ""


def _same_name(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


class ControlCycle:
    """Plan + estimate + measurement → one guarded command, as ``coordination_controller`` runs it.

    Args:
        model: The controller's kinematic model.
        config: Method, gains, guards and the usual period.
    """

    def __init__(self, model: WholeBodyModel, config: ControlCycleConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else ControlCycleConfig()
        params = model.params
        guards = self.config.guards
        self.limit_guard = JointLimitGuard(params.arm_limits.lower, params.arm_limits.upper,
                                           guards.joint_limit_margin_rad, guards.joint_limit_braking_s)
        self.singularity_guard = SingularityGuard(guards.singularity_cond_slow, guards.singularity_cond_halt)
        self.supervisor = Supervisor(model, self.config.supervisor)
        self.start_over()

    @property
    def method(self) -> str:
        return self.config.method

    def start_over(self) -> None:
        """As at start-up: a fresh law (limiter at rest), no plan, no anchor, no cycle yet."""
        self.controller: Controller = make_controller(self.config.method, self.model, self.config.controller)
        self.supervisor.new_plan()
        self._u_sent = np.zeros(self.model.n_u)
        self._plan_name = math.nan
        self._d_offset: float | None = None
        self.t_last: float | None = None
        self.period_s = self.config.period_s  # the usual period, smoothed [s]
        self.last: CycleOutput | None = None

    def oldest_s(self, plan: Plan) -> float:
        """The smallest s of ``plan`` the next cycle reads [m]: the last reference (both laws'
        references only advance), the last estimate's s* (estimates only advance) and the
        supervisor's look-back; -inf (all of it) before a cycle on this plan."""
        last = self.last
        if last is None or not _same_name(plan_id(plan), self._plan_name):
            return -math.inf
        oldest = min(float(last.command.s_ref), self.supervisor.oldest_s)
        if last.estimate is not None:
            oldest = min(oldest, last.estimate.s_star)
        return oldest if math.isfinite(oldest) else -math.inf

    def hold_still(self) -> None:
        """Zeros went out instead of a cycle's command (a watchdog): the limiter continues from them."""
        self._u_sent = np.zeros(self.model.n_u)
        self.controller.sent(self._u_sent)

    def _gate(self, plan: Plan, estimate: Estimate | None, estimate_plan: float) -> Estimate | None:
        if self.config.method == "traditional" or estimate is None:
            return None
        if not same_plan(plan, estimate_plan) or estimate.s_star > plan.s_end + PLAN_COPY_LAG_S:
            return None
        return estimate

    def step(self, plan: Plan, estimate: Estimate | None, estimate_plan: float,
             measurement: Measurement | None, t_now: float) -> CycleOutput | None:
        """One cycle at ``t_now`` [s].

        Args:
            plan: Our copy of the plan (may grow between calls; an empty plan is no plan).
            estimate: The latest s* estimate, or None.
            estimate_plan: ``plan_t0`` of the plan that estimate was measured on.
            measurement: The latest measurement (with its own time), or None.
            t_now: Now, on the clock of the plan and the measurements [s].

        Returns:
            The cycle's output, or None when no time has passed since the last cycle.
        """
        dt = t_now - self.t_last if self.t_last is not None else self.period_s
        if not dt > 0.0:
            return None
        self.t_last = t_now
        usual = self.period_s
        self.period_s += 0.05 * (min(dt, 10.0 * usual) - usual)
        dt = min(dt, 2.0 * usual)
        name = plan_id(plan)
        if not _same_name(name, self._plan_name):
            self._plan_name = name
            self.controller.new_plan()
            self.supervisor.new_plan()
            self._d_offset = None
        estimate = self._gate(plan, estimate, estimate_plan)
        if measurement is not None:
            if self._d_offset is None and len(plan) and (estimate is not None or self.config.method == "traditional"):
                s0 = estimate.s_star if estimate is not None else 0.0
                self._d_offset = plan.at(min(s0, plan.s_end)).d - measurement.d
            if self._d_offset:
                measurement = measurement._replace(d=measurement.d + self._d_offset)
        if measurement is not None and np.isfinite(measurement.q_arm).all():
            self.controller.arm_bounds(*self.limit_guard.bounds(measurement.q_arm))
        else:
            self.controller.arm_bounds(None)
        command = self.controller.step(plan, measurement, estimate, t_now, dt)
        limit_joints: tuple[int, ...] = ()
        singularity, condition = "ok", math.nan
        if measurement is not None and not command.safe_stop:
            command, limit_joints, singularity, condition = self._guard(command, measurement)
        fault = self.supervisor.fault
        if not fault and measurement is not None and not command.safe_stop:
            fault = self.supervisor.check(plan, measurement, command, t_now)
        if fault:  # the last line: stop, say why; the caller ends the plan
            status = f"fault: {fault}"
            self.controller.sent(self._u_sent)  # brake from what went out, not from the law's wish
            command = (self.controller.zero(status, command.s_ref) if fault == "moves_after_stop"
                       else self.controller.brake(status, command.s_ref, dt))
        self._u_sent = np.concatenate([np.asarray(command.u_wheels, dtype=float),
                                       np.asarray(command.qdot_arm, dtype=float)])
        self.last = CycleOutput(command, dt, estimate, limit_joints, singularity, condition, fault)
        return self.last

    def _slowed(self, base_pose: np.ndarray, q_arm: np.ndarray, qdot: np.ndarray, scale: float,
                cond_now: float) -> np.ndarray:
        """``qdot`` with its component along the condition number's gradient scaled by ``scale``.

        The gradient is taken by forward differences (one Jacobian per joint), only while the guard
        acts. A non-finite condition number, or no gradient, scales the whole command.
        """
        if scale >= 1.0:
            return qdot
        if not math.isfinite(cond_now):
            return qdot * scale
        step = SINGULARITY_GRADIENT_STEP_RAD
        gradient = np.empty(len(q_arm))
        for i in range(len(q_arm)):
            ahead = q_arm.copy()
            ahead[i] += step
            gradient[i] = (condition_number(self.model.jacobian_arm_world(base_pose, ahead)) - cond_now) / step
        norm2 = float(gradient @ gradient)
        if not (math.isfinite(norm2) and norm2 > 0.0):
            return qdot * scale
        rise = float(gradient @ qdot)
        if rise <= 0.0:
            return qdot
        return qdot - (1.0 - scale) * (rise / norm2) * gradient

    def _guard(self, command: Command, measurement: Measurement) -> tuple[Command, tuple[int, ...], str, float]:
        """Joint-limit and singularity guards on one command."""
        q_arm, base_pose = measurement.q_arm, measurement.base_pose
        verdict = self.limit_guard.apply(q_arm, command.qdot_arm)
        qdot = verdict.qdot
        jac = self.model.jacobian_arm_world(base_pose, q_arm)
        cond_now = condition_number(jac)
        cond_next = cond_now
        if cond_now > self.singularity_guard.cond_slow:
            ahead = q_arm + qdot * self.config.guards.singularity_horizon_s
            cond_next = condition_number(self.model.jacobian_arm_world(base_pose, ahead))
        sing = self.singularity_guard.factor(cond_now, cond_next)
        self.controller.arm_guarded(sing.state != "ok")  # next cycle the base unstretches the arm
        # A joint at its limit: the law held it at the guard's bound, or the guard clipped it.
        stopped = tuple(sorted(set(verdict.stopped) | set(self.controller.held_joints)))
        if not stopped and sing.scale == 1.0:
            return command, (), sing.state, sing.condition
        # Only the arm's motion into the singularity is scaled, and of it only the part that raises
        # the condition number: the rest of the arm keeps holding the EE while the base carries the
        # arm back into its workspace (scaling the base too deadlocks a stretched arm, and halting
        # the whole arm lets the base drag the EE off its path: docs/safety.md).
        qdot = self._slowed(base_pose, q_arm, qdot, sing.scale, cond_now)
        self.controller.sent(np.concatenate([np.asarray(command.u_wheels, dtype=float), qdot]))
        status = command.status
        joints = self.model.params.arm_joints
        if stopped:
            status = "joint_limit: " + ", ".join(joints[i] for i in stopped)
        if sing.state != "ok":
            status = f"singularity {sing.state} (cond {sing.condition:.0f})" + (
                f"; {status}" if stopped else "")
        return command._replace(qdot_arm=qdot, status=status), stopped, sing.state, sing.condition
