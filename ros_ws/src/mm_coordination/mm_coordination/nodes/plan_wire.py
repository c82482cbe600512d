"""The plan on the wire: ``/mm/plan`` chunks and the receiver that rebuilds a Plan from them.

Encoding (standard messages only): std_msgs/Float64MultiArray (``convert.table_msg``), row-major,
``layout.dim[0]`` = ("rows", k), ``layout.dim[1]`` = (the comma-separated ``PLAN_FIELDS``,
ROW_SIZE), ``layout.dim[2]`` = (the plan's name, 1) (:mod:`mm_coordination.plan_chunks`:
``plan_t0=<t0>``, ``;window`` on a window resend), ``data_offset`` = plan index of the chunk's
first row. Every chunk names its plan because a reader joining mid-plan never sees row 0; the
name is a label, not a data column, so the rows stay the plan's table and the name reads back
exactly. A plan is named by its start time (``plan_id``, the ``t`` of row 0); the s* estimate
carries the name of the plan it was measured against, so a node never applies an s* of an old
plan to a new one (after a motion_plan restart the old s* would index the new plan metres too far).

Memory stays flat in session length: every holder keeps a window. motion_plan keeps the rows from
``WINDOW_BEHIND_S`` behind the robot's s* (``PlanningCycle.forget_unneeded``) and, whenever a
reader matches its publisher, re-sends them as window chunks. The topic's history is therefore
shallow (``PLAN_QOS``): it only has to bridge a reader's match and the resend, and a reader that
falls behind for a few seconds. Reliable delivery is in order, so a joining reader first gets the
history (chunks that may start mid-plan with rows missing before them), then its resend.

The receiver's rules: a chunk naming another plan than the one held starts over (a new plan: an
operator stop, a restart of motion_plan); an empty receiver begins its copy only with a chunk at
index 0 or a window chunk, which both hold every row a reader can need (the window reaches behind
s*), and drops (counts) any other chunk until one arrives: a history chunk may start ahead of s*
(the rows before it overwritten), and a copy begun there would lack the rows the robot is on.
Rows already held are skipped, also from a chunk that starts before the first row held; a gap
after the rows held is an error.
"""

from __future__ import annotations

import math
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from mm_coordination.nodes.convert import MessageError, table_from_msg, table_label, table_msg
from mm_coordination.plan import COL_T, ROW_SIZE, Plan, PlanError, plan_id, same_plan
from mm_coordination.plan_chunks import ChunkName, chunk_label, read_chunk_label

__all__ = ["LATCHED_QOS", "PLAN_FIELDS", "PLAN_QOS", "PLAN_TOPIC", "WINDOW_CHUNK_ROWS", "PlanReceiver",
           "a_reader_joined", "plan_chunk_msg", "plan_id", "plan_window_msgs", "same_plan", "take_chunk"]

PLAN_TOPIC = "mm/plan"
PLAN_FIELDS: tuple[str, ...] = (
    ("s", "t", "ee_x", "ee_y", "ee_z", "ee_qx", "ee_qy", "ee_qz", "ee_qw",
     "base_x", "base_y", "base_theta", "base_d")
    + tuple(f"q{i}" for i in range(1, 8))
    + ("ee_a_x", "ee_a_y", "ee_a_z", "ee_a_qx", "ee_a_qy", "ee_a_qz", "ee_a_qw", "v", "omega")
    + tuple(f"qd{i}" for i in range(1, 8))
    + ("sdot", "twist_vx", "twist_vy", "twist_vz", "twist_wx", "twist_wy", "twist_wz")
)
assert len(PLAN_FIELDS) == ROW_SIZE
#: A window resend goes out in chunks of at most this many rows (~340 kB each).
WINDOW_CHUNK_ROWS = 1000

# 100 chunks: 10 s of plan at the default 10 Hz chunk period. The history needs only to carry a
# joining reader over to its window resend and a reader that falls a few seconds behind (reliable
# KEEP_LAST overwrites what a reader has not acknowledged once it is full); its memory is bounded by
# depth x chunk size, whatever the session's length. Transient-local: a late joiner gets the recent
# chunks (and resends) at once, in order before the resend made for it.
PLAN_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# The latest s* estimate, latched so that a restarted node resumes from it.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def plan_chunk_msg(plan: Plan, start: int, stop: int | None = None, window: bool = False) -> Float64MultiArray:
    """The rows of plan indices ``[start, stop)`` as one chunk named after the plan."""
    return table_msg(PLAN_FIELDS, plan.to_rows(start, stop), first_row=start,
                     label=chunk_label(plan_id(plan), window))


def plan_window_msgs(plan: Plan, stop: int, max_rows: int = WINDOW_CHUNK_ROWS) -> list[Float64MultiArray]:
    """The rows held before index ``stop`` as window chunks of at most ``max_rows`` rows (for a
    reader that just matched: it may begin its copy with them)."""
    stop = min(stop, plan.end_index)
    return [plan_chunk_msg(plan, start, min(start + max_rows, stop), window=True)
            for start in range(plan.first_index, stop, max_rows)]


def a_reader_joined(status: Any) -> bool:
    """Whether a publisher's matched event (``QoSPublisherMatchedInfo``) reports a new reader.

    Judged by ``total_count_change`` (readers matched since the last event), not by the change of
    the current count: a restarted reader matches about when its killed predecessor's lease ends,
    and the two arrive as one event whose current count did not change. Judged by that count, the
    new reader would get no window, and having dropped the history that starts mid-plan, it would
    hold no plan.
    """
    return int(status.total_count_change) > 0


def _chunk_name(msg: Float64MultiArray, first_t: float, first: int) -> ChunkName:
    try:
        return read_chunk_label(table_label(msg), first, first_t)
    except ValueError as error:
        raise MessageError(str(error)) from error


class PlanReceiver:
    """Rebuilds the plan from chunks: de-duplicates re-sent rows, detects gaps and new plans, and
    begins a copy mid-plan only from a window resend (see the module docstring).

    Attributes:
        plan: The copy held (an empty Plan before the first chunk that may begin one).
        generation: Counts new plans (operator stops, restarts of motion_plan).
        dropped: Chunks dropped while no copy was held, waiting for a start or a window resend.
    """

    def __init__(self) -> None:
        self.plan = Plan()
        self.generation = 0
        self.dropped = 0
        self._newest_t = math.nan  # the t of the newest row appended [s] ...
        self._received_s = math.nan  # ... and the node's clock when it arrived [s]

    def forget_old_world(self, now_s: float) -> bool:
        """After the clock ran backwards to ``now_s`` [s]: drop the plan held if it was made in the
        world before the restart; returns whether it did.

        The nodes see the jump at different moments (each discovers the restarted stand-in's
        /clock in its own time), so a plan begun after the jump may already be here, stamped on the
        new clock while this node's clock still read the old one: its newest rows lie near the new
        clock and far from the time this node received them. A plan of the old world was received
        on the clock it was stamped on (rows go out as they are made: also a copy begun mid-plan,
        whose row 0 is long past). Neither "ends in the future" nor any fixed margin tells them
        apart: the new plan's last rows may be stamped ahead of this node's lagging clock.
        """
        if not len(self.plan):
            return False
        t = self._newest_t
        if abs(t - now_s) < abs(t - self._received_s):
            return False
        self._start_over()
        return True

    def _start_over(self) -> None:
        self.plan = Plan()
        self.generation += 1

    def add(self, msg: Float64MultiArray, received_s: float) -> int:
        """Take one chunk received at ``received_s`` (the node's clock) [s]; returns the number
        of rows appended (0 for a chunk dropped: see :attr:`dropped`).

        Raises:
            MessageError: the chunk is malformed, has a gap, or does not continue the plan.
        """
        fields, rows, first = table_from_msg(msg)
        if tuple(fields) != PLAN_FIELDS:
            raise MessageError("plan chunk: unexpected field list")
        if not rows.shape[0]:
            return 0
        chunk = _chunk_name(msg, float(rows[0, COL_T]), first)
        if self.plan.end_index and not math.isnan(chunk.name) and not same_plan(self.plan, chunk.name):
            self._start_over()
        plan = self.plan
        if not plan.end_index:
            if first and not chunk.window:
                self.dropped += 1
                return 0
            plan = Plan(first_index=first, name=chunk.name)
        try:
            added = plan.append_rows(rows, start_index=first)
        except PlanError as error:
            raise MessageError(f"plan chunk at row {first}: {error}") from error
        self.plan = plan
        if added:
            self._newest_t, self._received_s = plan.t_end, float(received_s)
        return added


def take_chunk(receiver: PlanReceiver, msg: Float64MultiArray, received_s: float, logger: Any) -> None:
    """A node's ``/mm/plan`` callback: the chunk into ``receiver``; a rejected or dropped chunk is
    logged (throttled), never raised, so the node holds its copy and goes on."""
    dropped = receiver.dropped
    try:
        receiver.add(msg, received_s)
    except MessageError as error:
        logger.error(str(error), throttle_duration_sec=1.0)
    if receiver.dropped != dropped:
        logger.warning(f"{receiver.dropped} plan chunk(s) starting mid-plan dropped so far: waiting for the "
                       "plan's start or the window motion_plan re-sends on a match", throttle_duration_sec=2.0)
