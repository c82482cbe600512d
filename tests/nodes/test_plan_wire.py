"""The plan on the wire: chunks rebuild the plan, a new plan starts over, after the clock ran
backwards only the plan of the world before the restart is dropped, and a late joiner receives the
plan's window from a bounded history."""

from __future__ import annotations

import collections
import math

import numpy as np
import pytest

from mm_coordination.nodes.convert import MessageError, table_msg
from mm_coordination.nodes.plan_wire import (
    PLAN_FIELDS,
    PLAN_HISTORY_DEPTH,
    PlanChunker,
    PlanReceiver,
    plan_chunk_msg,
    plan_id,
    same_plan,
)
from mm_coordination.plan import COL_S, COL_T, ROW_SIZE, Plan, PlanWindow


def _plan(t0: float, n: int, dt: float = 0.02) -> Plan:
    rows = np.zeros((n, ROW_SIZE))
    rows[:, COL_S] = 0.001 * np.arange(1, n + 1)
    rows[:, COL_T] = t0 + dt * np.arange(n)
    plan = Plan()
    plan.append_rows(rows)
    return plan


def test_chunks_rebuild_the_plan_and_resent_rows_are_harmless() -> None:
    plan, receiver = _plan(0.14, 30), PlanReceiver()
    receiver.add(plan_chunk_msg(plan, 0, 10))
    receiver.add(plan_chunk_msg(plan, 5, 20))  # overlaps: rows 5-9 again
    receiver.add(plan_chunk_msg(plan, 20))
    assert len(receiver.plan) == 30 and receiver.generation == 0
    assert same_plan(receiver.plan, 0.14) and not same_plan(receiver.plan, 0.16)


def test_a_gap_is_an_error_and_a_new_plan_starts_over() -> None:
    receiver = PlanReceiver()
    receiver.add(plan_chunk_msg(_plan(0.14, 30), 0, 10))
    with pytest.raises(MessageError, match="gap"):
        receiver.add(plan_chunk_msg(_plan(0.14, 30), 15))
    receiver.add(plan_chunk_msg(_plan(0.9, 5), 0))  # motion_plan restarted
    assert receiver.generation == 1 and plan_id(receiver.plan) == pytest.approx(0.9)


def test_after_the_clock_ran_back_the_old_plan_goes_and_a_new_one_stays() -> None:
    old = PlanReceiver()
    old.add(plan_chunk_msg(_plan(0.14, 300), 0))  # made up to t = 6.12 s, before the restart
    assert old.forget_plan_beyond(0.05)
    assert len(old.plan) == 0 and old.generation == 1 and math.isnan(plan_id(old.plan))
    # this node saw the jump after motion_plan had begun the new plan (t0 0.02) and sent chunks
    new = PlanReceiver()
    new.add(plan_chunk_msg(_plan(0.14, 300), 0))
    new.add(plan_chunk_msg(_plan(0.02, 10), 0))
    assert not new.forget_plan_beyond(0.5)
    assert len(new.plan) == 10 and same_plan(new.plan, 0.02)
    assert not PlanReceiver().forget_plan_beyond(0.0)  # nothing held: nothing to do


def _grow(plan: Plan, n: int) -> None:
    """Append n samples continuing ``plan`` (s every mm, t every 20 ms)."""
    k = plan.end_index
    rows = np.zeros((n, ROW_SIZE))
    rows[:, COL_S] = 0.001 * np.arange(k + 1, k + n + 1)
    rows[:, COL_T] = plan_id(plan) + 0.02 * np.arange(k, k + n) if len(plan) else 0.14 + 0.02 * np.arange(n)
    plan.append_rows(rows)


def test_a_late_joiner_gets_the_window_from_a_bounded_history() -> None:
    """An hour of chunks at 10 Hz (five samples each), the publisher keeping its window behind the
    robot: a node joining now receives the history (PLAN_HISTORY_DEPTH chunks) and holds the
    plan's window, under the plan's name, from before the robot's s* to the end."""
    window = PlanWindow(behind_s=0.5)
    plan, chunker, history = Plan(), PlanChunker(0.05), collections.deque(maxlen=PLAN_HISTORY_DEPTH)
    subscriber = PlanReceiver()
    for k in range(36_000):
        _grow(plan, 5)
        s_robot = plan.s_end - 0.2
        window.apply(plan, s_robot)
        msg = chunker.chunk(plan, 0.1 * k)
        assert msg is not None
        history.append(msg)
        subscriber.add(msg)
        window.apply(subscriber.plan, s_robot)
    assert len(plan) < 4096 and len(subscriber.plan) < 4096  # 180 000 samples in all
    joiner = PlanReceiver()
    appended = [joiner.add(msg) for msg in history]
    assert appended[0] == 0  # the chunks before the window are passed over
    held = joiner.plan
    assert same_plan(held, plan_id(plan)) and held.end_index == plan.end_index
    assert held.s[0] <= s_robot - 0.5 and len(held) < 2 * 4096
    common = max(held.first_index, plan.first_index)  # the window went out up to 100 chunks ago
    np.testing.assert_array_equal(held.to_rows(common), plan.to_rows(common))


def test_a_window_heals_lost_chunks_in_the_same_plan_object() -> None:
    plan = _plan(0.14, 400)
    receiver = PlanReceiver()
    receiver.add(plan_chunk_msg(plan, 0, 100))
    held = receiver.plan
    with pytest.raises(MessageError, match="gap"):
        receiver.add(plan_chunk_msg(plan, 200, 250))  # chunks 100-199 lost
    plan.release_before(0.3)
    receiver.add(plan_chunk_msg(plan, plan.needed_index, window=True))
    assert receiver.plan is held and held.end_index == 400 and held.first_index == plan.needed_index
    assert receiver.generation == 0


def test_untagged_chunks_of_older_publishers_still_rebuild_the_plan() -> None:
    plan, receiver = _plan(0.14, 30), PlanReceiver()
    for start in (0, 10, 20):
        receiver.add(table_msg(PLAN_FIELDS, plan.to_rows(start, start + 10), first_row=start))
    assert len(receiver.plan) == 30 and same_plan(receiver.plan, 0.14)
    receiver.add(table_msg(PLAN_FIELDS, _plan(0.9, 5).to_rows(0), first_row=0))  # a new plan at row 0
    assert receiver.generation == 1 and same_plan(receiver.plan, 0.9)
