"""The motion_plan node's cycle: operator twists and the operator's presence in, plans out (pure).

One object, :class:`PlanningCycle`, holds what ``motion_plan`` decides, so that the node and the
in-process runner do the same thing:

- a plan begins at the robot as measured, at the first tick after a start-over;
- each tick pushes the latest operator twist (an older one than ``twist_timeout_s`` counts as
  zero: the plan waits, it never extrapolates a stale command); a tool-frame twist is rotated
  into the world by the plan's reference orientation;
- the backlog (plan end minus the robot's s*) is bounded by ``PlanConfig.max_lead_s`` when
  ``limit_backlog`` (the perceptive methods wait; the time-indexed baseline does not);
- an operator stop (:mod:`mm_coordination.operator`) ends the plan at the robot: the next tick
  begins a new plan there, so the backlog is never driven, not even later; the twist held at the
  stop is dropped, so the new plan does not move until the operator commands again;
- the plan held is a window (:meth:`PlanningCycle.forget_unneeded`): the rows from
  ``WINDOW_BEHIND_S`` behind the largest s* heard on it, all that a reader (re)joining it needs.

Times are seconds on the caller's clock (sim time under the stand-in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mm_coordination.model import WholeBodyModel
from mm_coordination.operator import OperatorWatch
from mm_coordination.plan import (
    PLAN_KEPT_BEHIND_S, Plan, PlanConfig, PlanGenerator, PushResult, plan_id, same_plan,
)

__all__ = ["PlanTick", "PlanningConfig", "PlanningCycle", "TWIST_FRAMES", "WINDOW_BEHIND_S"]

#: Frames an operator twist may be expressed in: the world (odom) or the tool (the EE link).
TWIST_FRAMES = ("odom", "ee_link")
#: The writer's window reaches this far behind the largest s* it heard [m of s]: a reader that
#: (re)joins resumes at an s* behind that one by at most the latency of the word it resumes from
#: (the controller's last s*, every 0.2 s: centimetres at the plan's speeds), and keeps
#: ``PLAN_KEPT_BEHIND_S`` behind what it reads; 0.5 m of s of margin on top.
WINDOW_BEHIND_S = PLAN_KEPT_BEHIND_S + 0.5


@dataclass(frozen=True)
class PlanningConfig:
    """Configuration of :class:`PlanningCycle`.

    Attributes:
        plan: The streaming generator's configuration.
        twist_timeout_s: An older operator twist counts as zero [s].
        operator_timeout_s: No operator flag for this long is an operator stop [s].
        limit_backlog: Bound the plan's lead over s* (False for the time-indexed baseline).
    """

    plan: PlanConfig = field(default_factory=PlanConfig)
    twist_timeout_s: float = 0.3
    operator_timeout_s: float = 0.25
    limit_backlog: bool = True

    def __post_init__(self) -> None:
        for name in ("twist_timeout_s", "operator_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")


class PlanTick(NamedTuple):
    """What one :meth:`PlanningCycle.tick` did.

    Attributes:
        result: The generator's push, or None when no plan is held yet (no measured state).
        began: A new plan began at the robot in this tick.
        ended: Why the previous plan ended in this tick, and where (``""`` when it did not).
    """

    result: PushResult | None
    began: bool
    ended: str


class PlanningCycle:
    """Operator input → plan, as the ``motion_plan`` node runs it.

    Args:
        model: The kinematic model of the ideal robot the plan is made for.
        config: Timeouts, backlog policy and the generator's configuration.
    """

    def __init__(self, model: WholeBodyModel, config: PlanningConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else PlanningConfig()
        self.generator: PlanGenerator | None = None
        self.retired_plan = math.nan  # the name of the plan the last end gave up
        self.start_over()

    def start_over(self) -> None:
        """As at start-up: no plan, no operator input; the next plan begins at the robot."""
        self._drop_plan()
        self._twist = np.zeros(6)
        self._frame = "odom"
        self._t_twist: float | None = None
        self.operator = OperatorWatch(self.config.operator_timeout_s)

    # ------------------------------------------------------------------ state
    @property
    def plan(self) -> Plan | None:
        """The plan held (it grows in place), or None before the first tick with a measured robot."""
        return self.generator.plan if self.generator is not None else None

    def end_plan(self) -> str:
        """End the plan held: the next tick begins one at the robot. Returns a log line ('' if none)."""
        if self.generator is None:
            return ""
        line = f"the plan ends at s = {self.generator.plan.s_end:.3f} m; the next begins at the robot"
        self._drop_plan()
        return line

    def _drop_plan(self) -> None:
        if self.generator is not None:
            self.retired_plan = plan_id(self.generator.plan)
        self.generator = None
        self.s_star_heard = -math.inf  # the largest s* heard on the plan held [m]
        self._t_last_push: float | None = None

    # ----------------------------------------------------------------- inputs
    def on_twist(self, twist: np.ndarray, frame: str, t: float) -> bool:
        """Take one operator twist ``[v; w]`` [m/s, rad/s] in ``frame`` at time ``t`` [s].

        Returns:
            False (and the twist is ignored) when it is not six finite values or the frame is unknown.
        """
        twist = np.asarray(twist, dtype=float)
        if twist.shape != (6,) or not np.all(np.isfinite(twist)) or frame not in TWIST_FRAMES:
            return False
        self._twist = twist.copy()
        self._frame = frame
        self._t_twist = float(t)
        return True

    def on_operator(self, active: bool, t: float) -> None:
        """Take the teleop's ``active`` flag (it follows the puck) received at ``t`` [s]."""
        self.operator.on_flag(active, t)

    def set_progress(self, s_star: float, plan_name: float) -> None:
        """The robot's progress s* [m] on the plan named ``plan_name``; other plans' s* are ignored."""
        gen = self.generator
        if gen is None or not same_plan(gen.plan, plan_name) or not math.isfinite(s_star):
            return
        self.s_star_heard = max(self.s_star_heard, min(float(s_star), gen.plan.s_end))
        if self.config.limit_backlog:
            gen.set_progress(s_star)

    def forget_unneeded(self) -> int:
        """Forget the rows of the plan held that no reader, not even one (re)joining now, needs:
        those more than ``WINDOW_BEHIND_S`` behind the largest s* heard on it (every row stays
        before the first s*). Call it once the rows are sent; returns the rows forgotten."""
        if self.generator is None:
            return 0
        return self.generator.plan.forget_before(self.s_star_heard - WINDOW_BEHIND_S)

    def on_fault(self, plan_name: float) -> str:
        """The controller's supervisor faulted on the plan named ``plan_name``: if that is the plan
        held, it ends (the next tick begins one at the robot). Returns a log line ('' if none)."""
        gen = self.generator
        if gen is None or not same_plan(gen.plan, plan_name):
            return ""
        return "the controller's supervisor stopped the robot: " + self.end_plan()

    def world_twist(self, t: float) -> np.ndarray:
        """The operator twist to push at ``t`` [s], world-aligned; zero when stale."""
        if self._t_twist is None or t - self._t_twist > self.config.twist_timeout_s:
            return np.zeros(6)
        if self._frame == "ee_link" and self.generator is not None:
            rotation = self.generator.reference_rotation
            return np.concatenate([rotation @ self._twist[:3], rotation @ self._twist[3:]])
        return self._twist

    # ------------------------------------------------------------------- tick
    def tick(self, t: float, base_pose: np.ndarray | None, q_arm: np.ndarray | None) -> PlanTick:
        """One generator step at time ``t`` [s].

        Args:
            t: Current time [s].
            base_pose: Measured (x [m], y [m], theta [rad]) of the base, None until measured.
            q_arm: Measured arm joints [rad], None until measured.
        """
        ended = ""
        event = self.operator.step(t)
        if event is not None:
            # stop: stop where the robot is, never finish (or later catch up) the backlog;
            # start: the robot stopped somewhat past the plan that ended it
            why = ("operator stopped (deadman released, input stale or rejected, teleop gone)"
                   if event == "stop" else "operator back")
            line = self.end_plan()
            ended = f"{why}: {line}" if line else why
            if event == "stop":
                # The last twist is the operator's before the stop: the new plan must not move
                # on it for what is left of twist_timeout_s (a silent teleop, e.g. a cut network
                # link, ends the plan before its last twist is stale).
                self._t_twist = None
        began = False
        if self.generator is None:
            # A plan is named by its start time: a new plan must never take an old one's name, or an
            # s* of the old plan in flight would pass for the new one.
            if base_pose is None or q_arm is None or abs(t - self.retired_plan) <= 1e-6:
                return PlanTick(None, False, ended)
            self.generator = PlanGenerator(self.model, self.config.plan, base_pose=base_pose, q_arm=q_arm,
                                           t0=t, d0=0.0)
            self._t_last_push = t
            began = True
        gen = self.generator
        dt = t - (self._t_last_push if self._t_last_push is not None else t)
        if dt <= 0.0:
            return PlanTick(None, began, ended)
        self._t_last_push = t
        if not self.config.limit_backlog:
            gen.set_progress(gen.plan.s_end)
        return PlanTick(gen.push(self.world_twist(t), dt), began, ended)
