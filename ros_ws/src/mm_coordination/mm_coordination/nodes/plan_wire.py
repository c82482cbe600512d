"""The plan on the wire: ``/mm/plan`` chunks and the receiver that rebuilds a Plan from them.

Encoding (standard messages only): std_msgs/Float64MultiArray, row-major, ``layout.dim[0]`` =
("rows", k), ``layout.dim[1]`` = (the comma-separated ``PLAN_FIELDS``, ROW_SIZE), ``layout.dim[2]``
= (``plan_t0=<name>`` or ``plan_t0=<name>;window``, 1), ``data_offset`` = plan index of the chunk's
first row. A plan is named by its start time (``plan_id``, the ``t`` of row 0), and every chunk
says which plan it belongs to, so a node that holds only a window of the plan still knows it.

History: the publisher sends the new rows every chunk period, and every ``WINDOW_EVERY_CHUNKS``
chunks the *window* instead: every row a node may still need (from ``Plan.needed_index``, a margin
behind the robot's s*) to the end. The topic is reliable + transient-local with a history of
``PLAN_HISTORY_DEPTH`` (twice that period) chunks, so a node (re)started mid-run receives at least
one window and every chunk since: what it needs, in a bounded burst, however long the session.
A receiver begins a plan at its row 0 or at a window; chunks of a plan it has not begun (the
history before the window) are passed over. A chunk of another plan than the one held (the
motion_plan node restarted, or an operator stop) starts over; so does, for the untagged chunks of
older publishers, a chunk at index 0 whose first row differs from the plan held.

The s* estimate carries the name of the plan it was measured against, so a node never applies an
s* of an old plan to a new one (after a motion_plan restart the old s* would index the new plan
metres too far).
"""

from __future__ import annotations

import math

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from mm_coordination.nodes.convert import MessageError, table_from_msg, table_msg, table_tag
from mm_coordination.plan import COL_T, ROW_SIZE, Plan, PlanError, plan_id, same_plan

__all__ = ["LATCHED_QOS", "PLAN_FIELDS", "PLAN_HISTORY_DEPTH", "PLAN_QOS", "PLAN_TOPIC", "PlanChunker",
           "PlanReceiver", "WINDOW_EVERY_CHUNKS", "plan_chunk_msg", "plan_id", "same_plan"]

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

#: The publisher sends the plan's window instead of the new rows every this many chunks (30 s at
#: 10 Hz: each window re-sends rows the bag already has, so not too often).
WINDOW_EVERY_CHUNKS = 300
#: Chunks kept for late joiners (transient-local): a window and every chunk since, always.
PLAN_HISTORY_DEPTH = 2 * WINDOW_EVERY_CHUNKS
PLAN_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=PLAN_HISTORY_DEPTH,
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


_NAME_TAG = "plan_t0="
_WINDOW_TAG = ";window"


def plan_chunk_msg(plan: Plan, start: int, stop: int | None = None, window: bool = False) -> Float64MultiArray:
    """Plan indexes ``[start, stop)`` of ``plan`` as one chunk; ``window``: the rows a late joiner needs."""
    tag = f"{_NAME_TAG}{plan.name!r}" + (_WINDOW_TAG if window else "")
    return table_msg(PLAN_FIELDS, plan.to_rows(start, stop), first_row=start, tag=tag)


def _chunk_plan(msg: Float64MultiArray) -> tuple[float, bool]:
    """(the name of the chunk's plan, NaN when untagged; whether the chunk is a window)."""
    tag = table_tag(msg)
    if not tag:
        return math.nan, False
    head, _, rest = tag.partition(";")
    if not head.startswith(_NAME_TAG):
        raise MessageError(f"plan chunk: unexpected tag {tag!r}")
    try:
        name = float(head[len(_NAME_TAG):])
    except ValueError as error:
        raise MessageError(f"plan chunk: unexpected tag {tag!r}") from error
    return name, rest == _WINDOW_TAG[1:]


class PlanChunker:
    """What motion_plan sends of the plan it holds, and when: the new rows once a chunk period has
    passed (at once for a new plan's first rows), the window every ``WINDOW_EVERY_CHUNKS`` chunks.

    Args:
        period_s: Chunk period [s].
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self.begin()

    def begin(self) -> None:
        """A new plan: its first rows go at once, from index 0."""
        self.published = 0  # plan index up to which rows went out
        self.chunks = 0
        self._t_last = -math.inf

    def chunk(self, plan: Plan, now_s: float) -> Float64MultiArray | None:
        """The chunk to send at ``now_s`` [s], or None (nothing new, or the period has not passed)."""
        n = plan.end_index
        if n <= self.published or (self.published and now_s - self._t_last < self.period_s):
            return None
        self.chunks += 1
        window = self.chunks % WINDOW_EVERY_CHUNKS == 0
        start = plan.needed_index if window else max(self.published, plan.first_index)
        self.published = n
        self._t_last = now_s
        return plan_chunk_msg(plan, start, n, window=window)


class PlanReceiver:
    """Rebuilds the plan from chunks: de-duplicates re-sent rows, detects gaps and new plans."""

    def __init__(self) -> None:
        self.plan = Plan()
        self.generation = 0  # counts new plans (restarts of motion_plan)

    def forget_plan_beyond(self, now_s: float) -> bool:
        """Drop the plan held if it reaches past ``now_s`` [s]; returns whether it did.

        After the clock ran backwards (the stand-in restarted, sim time began again) a plan made
        before the jump ends in the future, while a new plan, begun after the jump, ends before
        now: the nodes see the jump at different moments, so the new plan's first chunks may
        already be here and must be kept.
        """
        if len(self.plan) and float(self.plan.t[-1]) > now_s + 1e-6:
            self.plan = Plan()
            self.generation += 1
            return True
        return False

    def add(self, msg: Float64MultiArray) -> int:
        """Take one chunk; returns the number of rows appended.

        Raises:
            MessageError: the chunk is malformed, has a gap, or does not continue the plan.
        """
        fields, rows, first = table_from_msg(msg)
        if tuple(fields) != PLAN_FIELDS:
            raise MessageError("plan chunk: unexpected field list")
        name, window = _chunk_plan(msg)
        held = self.plan
        if not rows.shape[0]:
            return 0
        restarted = (first == 0 and len(held) and held.first_index == 0
                     and not np.array_equal(rows[0], held.rows[0]))
        if math.isnan(name):  # an untagged chunk: a plan is named by its row 0
            name = float(rows[0, COL_T]) if first == 0 else held.name
        if restarted or not same_plan(held, name):
            if first != 0 and not window:
                return 0  # a chunk of a plan begun before this node joined: its window follows
            self.plan = Plan(max(1024, 2 * rows.shape[0]), first_index=first, name=name)
            if len(held):
                self.generation += 1
        elif window and first > held.end_index:
            held.rejoin(first)  # chunks were lost: the window continues the same plan object
        try:
            return self.plan.append_rows(rows, start_index=first)
        except PlanError as error:
            raise MessageError(f"plan chunk at row {first}: {error}") from error
