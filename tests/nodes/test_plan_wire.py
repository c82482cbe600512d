"""The plan on the wire: chunks rebuild the plan, a new plan starts over, a reader joining mid-plan
begins with the window re-sent to it, and after the clock ran backwards only the plan of the world
before the restart is dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_coordination.nodes.convert import MessageError, table_msg
from mm_coordination.nodes.plan_wire import (
    PLAN_FIELDS,
    PlanReceiver,
    plan_chunk_msg,
    plan_id,
    plan_window_msgs,
    same_plan,
    take_chunk,
)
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


def test_a_reader_joining_mid_plan_drops_the_history_until_the_window_and_rebuilds_from_it() -> None:
    """The shallow history's chunks start mid-plan (rows 0-599 went out of it); the window resend
    published on the reader's match comes after them: the copy begins at its first index, named."""
    plan, receiver = _plan(0.14, 1000), PlanReceiver()
    assert plan.forget_before(0.6) > 0 and plan.first_index > 0  # the writer's window
    for start in range(600, 900, 100):  # the history
        assert receiver.add(plan_chunk_msg(plan, start, start + 100), 18.1) == 0
    assert receiver.dropped == 3 and receiver.plan.end_index == 0 and math.isnan(plan_id(receiver.plan))
    resend = plan_window_msgs(plan, 900, max_rows=150)
    assert len(resend) == -(-(900 - plan.first_index) // 150) > 1
    assert sum(receiver.add(msg, 18.15) for msg in resend) == 900 - plan.first_index
    assert receiver.plan.first_index == plan.first_index and receiver.plan.end_index == 900
    assert same_plan(receiver.plan, 0.14) and receiver.generation == 0 and receiver.dropped == 3
    np.testing.assert_array_equal(receiver.plan.rows, plan.to_rows(plan.first_index, 900))
    assert receiver.add(plan_chunk_msg(plan, 900), 20.15) == 100  # the increments continue it
    # the stand-in restarted: the copy was received on the clock it was stamped on, though its
    # start (0.14 s) lies nearer the new clock than the time it arrived
    assert receiver.forget_old_world(0.3)


def test_a_window_resend_changes_nothing_for_a_reader_that_holds_the_plan() -> None:
    """Every reader hears the resend made for another; its own copy, trimmed further ahead than
    the writer's window begins, stays as it is."""
    plan, receiver = _plan(0.14, 1000), PlanReceiver()
    receiver.add(plan_chunk_msg(plan, 0), 0.15)
    assert receiver.plan.forget_before(0.9) > 0
    assert plan.forget_before(0.6) > 0 and plan.first_index < receiver.plan.first_index
    copy, held = receiver.plan, receiver.plan.rows.copy()
    assert sum(receiver.add(msg, 0.2) for msg in plan_window_msgs(plan, 1000, max_rows=100)) == 0
    assert receiver.plan is copy and receiver.generation == 0 and receiver.dropped == 0
    np.testing.assert_array_equal(receiver.plan.rows, held)


def test_a_chunk_naming_another_plan_starts_over_even_mid_plan() -> None:
    receiver = PlanReceiver()
    receiver.add(plan_chunk_msg(_plan(0.14, 30), 0), 0.15)
    other = _plan(0.9, 800)
    assert other.forget_before(0.5) > 0
    receiver.add(plan_window_msgs(other, 800)[0], 16.0)  # motion_plan restarted; we heard its window
    assert receiver.generation == 1 and same_plan(receiver.plan, 0.9)
    assert receiver.plan.first_index == other.first_index > 0
    receiver.add(plan_chunk_msg(_plan(2.0, 800), 790), 17.0)  # another plan, mid-plan, no window
    assert receiver.generation == 2 and receiver.plan.end_index == 0 and receiver.dropped == 1


def test_chunks_without_a_name_read_as_before() -> None:
    """Bags recorded before chunks were named: row 0 names the plan, a later chunk continues it."""
    def unnamed(plan: Plan, start: int, stop: int | None = None):
        return table_msg(PLAN_FIELDS, plan.to_rows(start, stop), first_row=start)

    plan, receiver = _plan(0.14, 30), PlanReceiver()
    receiver.add(unnamed(plan, 0, 10), 0.15)
    assert receiver.add(unnamed(plan, 10), 0.3) == 20 and same_plan(receiver.plan, 0.14)
    receiver.add(unnamed(_plan(0.9, 5), 0), 0.9)
    assert receiver.generation == 1 and same_plan(receiver.plan, 0.9)
    assert PlanReceiver().add(unnamed(plan, 10), 0.3) == 0  # mid-plan, no name: nothing to begin with


def test_a_chunk_with_a_foreign_label_is_rejected_and_logged_not_raised() -> None:
    class Log:
        def __init__(self) -> None:
            self.lines: list[tuple[str, str]] = []

        def error(self, text: str, **_: object) -> None:
            self.lines.append(("error", text))

        def warning(self, text: str, **_: object) -> None:
            self.lines.append(("warning", text))

    plan, receiver, log = _plan(0.14, 30), PlanReceiver(), Log()
    bad = table_msg(PLAN_FIELDS, plan.to_rows(0), label="plan_t0=nan")
    with pytest.raises(MessageError, match="finite"):
        receiver.add(bad, 0.2)
    take_chunk(receiver, bad, 0.2, log)
    take_chunk(receiver, plan_chunk_msg(plan, 10), 0.2, log)
    assert [level for level, _ in log.lines] == ["error", "warning"] and "1 plan chunk" in log.lines[1][1]
    take_chunk(receiver, plan_chunk_msg(plan, 0), 0.2, log)
    assert len(receiver.plan) == 30 and len(log.lines) == 2


def test_a_reader_joined_counts_matches_not_the_current_count() -> None:
    """A restarted reader matched as its killed predecessor's lease ended: one event, the current
    count unchanged, one match more. That reader needs the window; a reader leaving does not."""
    from types import SimpleNamespace

    from mm_coordination.nodes.plan_wire import a_reader_joined

    assert a_reader_joined(SimpleNamespace(total_count_change=1, current_count_change=0))
    assert a_reader_joined(SimpleNamespace(total_count_change=1, current_count_change=1))
    assert not a_reader_joined(SimpleNamespace(total_count_change=0, current_count_change=-1))
