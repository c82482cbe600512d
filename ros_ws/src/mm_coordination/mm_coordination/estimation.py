"""The perceptive_reference node's cycle: measured outputs and the plan in, s* out (pure).

:class:`EstimationCycle` wraps :class:`~mm_coordination.perceptive.SStarEstimator` with what the
node and the in-process runner must do alike: begin on each new plan (from s = 0, or from a given
s* when joining a plan under way), and measure the base's travelled distance d on the plan's own
origin (the plan's d where the robot was when the estimate began), so a node started late and a
node started with the plan agree.
"""

from __future__ import annotations

import math

from mm_coordination.control import Measurement
from mm_coordination.model import WholeBodyModel
from mm_coordination.perceptive import Estimate, EstimatorConfig, SStarEstimator
from mm_coordination.plan import Plan, plan_id

__all__ = ["EstimationCycle"]


class EstimationCycle:
    """s_b, s_a and s* of the plan held, one :meth:`step` per measurement.

    Args:
        model: The kinematic model (EE forward kinematics, the arm's mount on the base).
        config: The estimator's configuration.
    """

    def __init__(self, model: WholeBodyModel, config: EstimatorConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else EstimatorConfig()
        mount = model.pose_arm_base_in_base
        self._mount = (mount.rotation.copy(), mount.translation.copy())
        self.estimator: SStarEstimator | None = None
        self._plan: Plan | None = None
        self._s0 = 0.0
        self._d_offset: float | None = None

    @property
    def plan_name(self) -> float:
        """``plan_id`` of the plan estimated on (NaN before the first)."""
        return plan_id(self._plan) if self._plan is not None else math.nan

    def holds(self, plan: Plan) -> bool:
        """Whether the estimate runs on this very plan object (a new plan needs :meth:`begin`)."""
        return self.estimator is not None and plan is self._plan

    def oldest_s(self, plan: Plan) -> float:
        """The smallest s of ``plan`` the next step reads [m] (-inf: all of it, a plan not held)."""
        if self.estimator is None or not self.holds(plan):
            return -math.inf
        return min(self._s0, self.estimator.oldest_s) if self._d_offset is None else self.estimator.oldest_s

    def begin(self, plan: Plan, s0: float = 0.0) -> None:
        """Estimate on ``plan`` from now on, starting the search at ``s0`` [m] (clamped to the plan)."""
        self._plan = plan
        self._s0 = min(max(float(s0), 0.0), plan.s_end) if len(plan) else 0.0
        self.estimator = SStarEstimator(plan, self.config, self._mount)
        self.estimator.reset(self._s0)
        self._d_offset = None

    def step(self, plan: Plan, measurement: Measurement, t: float) -> Estimate:
        """One estimate from a measurement taken at ``t`` [s]; a plan not held yet begins at s = 0."""
        if not self.holds(plan):
            self.begin(plan)
        assert self.estimator is not None
        if self._d_offset is None:  # the measured d starts on the plan's d where the robot is
            self._d_offset = plan.at(self._s0).d - measurement.d if len(plan) else 0.0
        base_pose = measurement.base_pose
        pose = self.model.ee_pose_in_world(base_pose, measurement.q_arm)
        return self.estimator.update(
            (measurement.d + self._d_offset, float(base_pose[2])), pose, measurement.q_arm, t=t,
            base_pose=base_pose,
        )
