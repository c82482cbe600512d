"""The motion_plan cycle: an operator stop ends the plan, and the new plan waits for new input."""

from __future__ import annotations

import numpy as np
import pytest

from mm_coordination.model import WholeBodyModel
from mm_coordination.plan import ROW_SIZE, plan_id
from mm_coordination.planning import WINDOW_BEHIND_S, PlanningConfig, PlanningCycle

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


def test_the_writer_keeps_the_window_behind_the_s_star_it_heard(model: WholeBodyModel) -> None:
    """motion_plan holds what a reader (re)joining needs: from WINDOW_BEHIND_S behind the largest
    s* heard on the plan; every row until an s* of it is heard; an s* of another plan moves nothing."""
    cycle = PlanningCycle(model)
    base, q = _robot(model)
    t, heard = 0.0, []
    for k in range(6000):  # 2 min of driving, s* heard 0.2 m behind the plan's end
        cycle.on_twist(FORWARD, "odom", t)
        cycle.on_operator(True, t)
        cycle.tick(t, base, q)
        plan = cycle.plan
        if k == 1000:
            assert cycle.forget_unneeded() == 0 and plan.first_index == 0  # no s* yet: all kept
            cycle.set_progress(plan.s_end, plan_id(plan) + 1.0)  # another plan's
            assert cycle.forget_unneeded() == 0
        if k >= 1000:
            cycle.set_progress(plan.s_end - 0.2, plan_id(plan))
            heard.append(plan.s_end - 0.2)
            cycle.forget_unneeded()
            assert plan.s[0] <= max(max(heard) - WINDOW_BEHIND_S, 0.0)  # the rows from it stay
        t = round(t + DT, 6)
    plan = cycle.plan
    assert plan.s_end > WINDOW_BEHIND_S + 2.0 and plan.first_index > 0
    needed = len(plan) - int(plan.s.searchsorted(max(heard) - WINDOW_BEHIND_S, side="right")) + 1
    assert len(plan) <= 2 * needed + 256  # forget_before compacts once the rows behind outnumber the rest
    assert plan.end_index > 2 * len(plan) and plan.nbytes == (4096 * ROW_SIZE + 2 * 4096) * 8  # never grew
