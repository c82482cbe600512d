"""The plan on the wire: chunks rebuild the plan, a new plan starts over, and after the clock ran
backwards only the plan of the world before the restart is dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_coordination.nodes.convert import MessageError
from mm_coordination.nodes.plan_wire import PlanReceiver, plan_chunk_msg, plan_id, same_plan
from mm_coordination.plan import COL_S, COL_T, ROW_SIZE, Plan


def _plan(t0: float, n: int, dt: float = 0.02) -> Plan:
    rows = np.zeros((n, ROW_SIZE))
    rows[:, COL_S] = 0.001 * np.arange(1, n + 1)
    rows[:, COL_T] = t0 + dt * np.arange(n)
    plan = Plan()
    plan.append_rows(rows)
    return plan


def test_chunks_rebuild_the_plan_and_resent_rows_are_harmless() -> None:
    plan, receiver = _plan(0.14, 30), PlanReceiver()
    receiver.add(plan_chunk_msg(plan, 0, 10), 0.15)
    receiver.add(plan_chunk_msg(plan, 5, 20), 0.3)  # overlaps: rows 5-9 again
    receiver.add(plan_chunk_msg(plan, 20), 0.6)
    assert len(receiver.plan) == 30 and receiver.generation == 0
    assert same_plan(receiver.plan, 0.14) and not same_plan(receiver.plan, 0.16)


def test_a_gap_is_an_error_and_a_new_plan_starts_over() -> None:
    receiver = PlanReceiver()
    receiver.add(plan_chunk_msg(_plan(0.14, 30), 0, 10), 0.15)
    with pytest.raises(MessageError, match="gap"):
        receiver.add(plan_chunk_msg(_plan(0.14, 30), 15), 0.5)
    receiver.add(plan_chunk_msg(_plan(0.9, 5), 0), 0.9)  # motion_plan restarted
    assert receiver.generation == 1 and plan_id(receiver.plan) == pytest.approx(0.9)


def test_after_the_clock_ran_back_the_old_plan_goes_and_a_new_one_stays() -> None:
    old = PlanReceiver()
    old.add(plan_chunk_msg(_plan(0.14, 300), 0), 0.15)  # made up to t = 6.12 s, before the restart
    assert old.forget_old_world(0.05)
    assert len(old.plan) == 0 and old.generation == 1 and math.isnan(plan_id(old.plan))
    # this node saw the jump after motion_plan had begun the new plan (t0 0.02) and sent chunks
    new = PlanReceiver()
    new.add(plan_chunk_msg(_plan(0.14, 300), 0), 0.15)
    new.add(plan_chunk_msg(_plan(0.02, 10), 0), 6.2)  # this node's clock still read the old world's
    assert not new.forget_old_world(0.5)
    assert len(new.plan) == 10 and same_plan(new.plan, 0.02)
    assert not PlanReceiver().forget_old_world(0.0)  # nothing held: nothing to do


def test_a_new_plan_stamped_ahead_of_the_lagging_clock_stays() -> None:
    """This node's first /clock of the new world reads 0.10 s, while motion_plan, ahead of it,
    had sent the new plan up to t = 0.20 s: the plan is the new world's all the same (dropping
    it left the node rejecting every later chunk as a gap, for the rest of the run)."""
    receiver = PlanReceiver()
    receiver.add(plan_chunk_msg(_plan(0.02, 10), 0), 143.6)
    assert not receiver.forget_old_world(0.10)
    receiver.add(plan_chunk_msg(_plan(0.02, 20), 10), 0.3)
    assert len(receiver.plan) == 20


def test_an_old_plan_of_a_world_restarted_early_goes() -> None:
    """The stand-in restarted 1 s after it began: the old plan (t0 0.5 s, received at 0.51 s) lies
    within the new world's first second too, yet it was received on the clock it was stamped on."""
    receiver = PlanReceiver()
    receiver.add(plan_chunk_msg(_plan(0.5, 20), 0), 0.51)
    assert receiver.forget_old_world(0.2)


def test_a_receiver_that_forgot_the_rows_behind_still_knows_its_plan() -> None:
    """The holders keep a window (Plan.forget_before): a re-sent chunk from row 0 of the same plan
    adds nothing, one of another plan starts over, and the next chunk continues at its index."""
    plan, receiver = _plan(0.14, 1000), PlanReceiver()
    receiver.add(plan_chunk_msg(plan, 0, 900), 0.15)
    assert receiver.plan.forget_before(0.8) > 0 and receiver.plan.first_index > 0
    assert receiver.add(plan_chunk_msg(plan, 0, 900), 0.2) == 0  # the history replayed
    assert receiver.generation == 0 and same_plan(receiver.plan, 0.14)
    assert receiver.add(plan_chunk_msg(plan, 900), 0.3) == 100
    assert receiver.plan.end_index == 1000 and receiver.plan.s_end == plan.s_end
    receiver.add(plan_chunk_msg(_plan(0.9, 5), 0), 0.9)  # motion_plan restarted
    assert receiver.generation == 1 and len(receiver.plan) == 5 and receiver.plan.first_index == 0
