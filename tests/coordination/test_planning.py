"""The motion_plan cycle: an operator stop ends the plan, and the new plan waits for new input."""

from __future__ import annotations

import numpy as np
import pytest

from mm_coordination.model import WholeBodyModel
from mm_coordination.planning import PlanningConfig, PlanningCycle

DT = 0.02  # s, motion_plan's 50 Hz
FORWARD = np.array([0.0, 0.07, 0.0, 0.0, 0.0, 0.0])  # m/s, rad/s: EE along world y


@pytest.fixture(scope="module")
def model() -> WholeBodyModel:
    return WholeBodyModel()


def _robot(model: WholeBodyModel) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(3), np.asarray(model.params.arm_home, dtype=float)


def test_a_silent_teleop_stops_the_plan_and_its_last_twist_never_moves_the_next(model: WholeBodyModel) -> None:
    # The teleop's twists and flags stop together (a cut network link): the operator timeout ends
    # the plan before the last twist is stale (0.25 s < 0.3 s); the new plan must not move on it.
    cycle = PlanningCycle(model, PlanningConfig(twist_timeout_s=0.3, operator_timeout_s=0.25))
    base, q = _robot(model)
    t = 0.0
    for _ in range(50):  # 1 s of driving: twists and active flags at 50 Hz
        cycle.on_twist(FORWARD, "odom", t)
        cycle.on_operator(True, t)
        cycle.tick(t, base, q)
        t = round(t + DT, 6)
    assert cycle.plan.s_end > 0.05
    ended_at = None
    while t < 2.0:  # silence
        tick = cycle.tick(t, base, q)
        if tick.ended:
            ended_at = t
        t = round(t + DT, 6)
    assert ended_at is not None and ended_at - 0.98 <= 0.25 + DT, ended_at
    assert cycle.plan.s_end == 0.0, "the new plan moved on the twist held at the stop"
    # the operator's next input moves the new plan
    for _ in range(10):
        cycle.on_twist(FORWARD, "odom", t)
        cycle.on_operator(True, t)
        cycle.tick(t, base, q)
        t = round(t + DT, 6)
    assert cycle.plan.s_end > 0.0
