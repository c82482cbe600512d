"""The supervisor (mm_coordination.supervisor): each fault found, latched, and none on a good run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_coordination.control import Command, Measurement
from mm_coordination.model import WholeBodyModel
from mm_coordination.plan import COL_D, COL_T, SL_BASE, SL_Q_ARM, Plan, PlanGenerator
from mm_coordination.supervisor import Supervisor, SupervisorConfig


@pytest.fixture(scope="module")
def model() -> WholeBodyModel:
    return WholeBodyModel()


@pytest.fixture(scope="module")
def plan(model: WholeBodyModel) -> Plan:
    """About 1.1 m of EE path, forwards with a slow turn, so that it is longer than the match window."""
    gen = PlanGenerator(model)
    for k in range(600):
        gen.push(np.array([0.2 * min(k / 30.0, 1.0), 0.0, 0.0, 0.0, 0.0, 0.05]), 0.01)
        gen.set_progress(gen.plan.s_end)
    assert gen.plan.s_end > 1.0
    return gen.plan


def at_row(plan: Plan, i: int, *, base_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
           q_offset: np.ndarray | None = None, velocity: tuple[float, float] = (0.0, 0.0)) -> Measurement:
    row = plan.rows[i]
    q = row[SL_Q_ARM] + (0.0 if q_offset is None else q_offset)
    return Measurement(float(row[COL_T]), row[SL_BASE] + np.array(base_offset), np.array(velocity),
                       float(row[COL_D]), q)


def command(s_ref: float, qdot: float = 0.0, v: float = 0.0) -> Command:
    return Command(v, 0.0, np.zeros(2), np.full(7, qdot), np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]),
                   s_ref, "tracking", False, False, False)


def test_following_the_plan_is_no_fault(model: WholeBodyModel, plan: Plan) -> None:
    sup = Supervisor(model)
    for i in range(0, len(plan), 5):
        assert sup.check(plan, at_row(plan, i, velocity=(0.2, 0.05)), command(float(plan.s[i]), 0.1), 0.01 * i) == ""


def test_an_ee_that_jumps_along_the_path_is_on_it(model: WholeBodyModel, plan: Plan) -> None:
    """Past the tracker's window (a reversal, a measurement that jumps): the whole plan decides."""
    sup = Supervisor(model)
    assert sup.check(plan, at_row(plan, 0), command(0.0), 0.0) == ""
    far = len(plan) - 10
    assert plan.s[far] > sup.config.window_ahead_s + 0.2
    assert sup.check(plan, at_row(plan, far), command(float(plan.s[far])), 0.1) == ""
    assert sup.check(plan, at_row(plan, 5), command(float(plan.s[far])), 0.2) == ""  # and back


def test_off_the_tube_in_position_is_a_fault_that_stays(model: WholeBodyModel, plan: Plan) -> None:
    sup = Supervisor(model)
    i = len(plan) // 2
    assert sup.check(plan, at_row(plan, i), command(float(plan.s[i])), 0.0) == ""
    assert sup.check(plan, at_row(plan, i, base_offset=(0.0, 0.05, 0.0)), command(float(plan.s[i])), 0.01) == ""
    assert sup.check(plan, at_row(plan, i, base_offset=(0.0, 0.2, 0.0)), command(float(plan.s[i])), 0.02) == "off_path"
    assert sup.check(plan, at_row(plan, i), command(float(plan.s[i])), 0.03) == "off_path"  # latched
    sup.new_plan()
    assert sup.check(plan, at_row(plan, i), command(float(plan.s[i])), 0.04) == ""


def test_off_the_tube_in_angle_is_a_fault(model: WholeBodyModel, plan: Plan) -> None:
    sup = Supervisor(model, SupervisorConfig(tube_position_m=10.0))  # only the angle can leave the tube
    twist = np.zeros(7)
    twist[6] = 0.5  # the last joint turns the tool by 0.5 rad, beyond 0.2 rad from every sample
    assert sup.check(plan, at_row(plan, 0, q_offset=0.1 * twist), command(0.0), 0.0) == ""
    assert sup.check(plan, at_row(plan, 0, q_offset=twist), command(0.0), 0.01) == "off_path"


def test_a_base_faster_than_its_plan_is_overspeed(model: WholeBodyModel, plan: Plan) -> None:
    sup = Supervisor(model)
    i = len(plan) // 2
    s_i = float(plan.s[i])
    assert sup.check(plan, at_row(plan, i, velocity=(0.25, 0.0)), command(s_i, v=0.25), 0.0) == ""
    # coasting on its lag under a braking command, or commanded on but not moving (blocked): no fault
    assert sup.check(plan, at_row(plan, i, velocity=(0.6, 0.0)), command(s_i, v=0.1), 0.01) == ""
    assert sup.check(plan, at_row(plan, i, velocity=(0.0, 0.0)), command(s_i, v=0.6), 0.02) == ""
    assert sup.check(plan, at_row(plan, i, velocity=(0.6, 0.0)), command(s_i, v=0.6), 0.03) == "overspeed"


def test_a_non_finite_command_is_a_fault(model: WholeBodyModel, plan: Plan) -> None:
    sup = Supervisor(model)
    assert sup.check(plan, at_row(plan, 0), command(0.0, qdot=math.nan), 0.0) == "non_finite_command"


def test_motion_after_the_stop_grace_is_a_fault(model: WholeBodyModel, plan: Plan) -> None:
    sup = Supervisor(model)
    end, s_end = len(plan) - 1, float(plan.s_end)
    grace = sup.config.stop_grace_s
    for t in np.arange(0.0, grace + 0.5, 0.1):  # at the end, resting with zeros: never a fault
        assert sup.check(plan, at_row(plan, end), command(s_end), float(t)) == ""
    assert sup.check(plan, at_row(plan, end), command(s_end, qdot=1e-6), grace + 0.6) == "moves_after_stop"
    sup.new_plan()
    assert sup.check(plan, at_row(plan, end), command(s_end, qdot=0.05), 0.0) == ""
    assert sup.check(plan, at_row(plan, end), command(s_end, qdot=0.05), grace - 0.1) == ""  # within the grace
