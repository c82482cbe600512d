"""The plan on the wire: ``/mm/plan`` chunks and the receiver that rebuilds a Plan from them.

Encoding (standard messages only): std_msgs/Float64MultiArray, row-major, ``layout.dim[0]`` =
("rows", k), ``layout.dim[1]`` = (the comma-separated ``PLAN_FIELDS``, ROW_SIZE), ``data_offset`` =
plan index of the chunk's first row. The topic is reliable + transient-local with a deep history, so
a node (re)started mid-run receives every chunk already published and rebuilds the whole plan.
A chunk starting at index 0 whose first row differs from the plan held means a new plan (the
motion_plan node restarted): the receiver starts over.

A plan is named by its start time (``plan_id``, the ``t`` of row 0). The s* estimate carries the
name of the plan it was measured against, so a node never applies an s* of an old plan to a new
one (after a motion_plan restart the old s* would index the new plan metres too far).
"""

from __future__ import annotations

import math

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from mm_coordination.nodes.convert import MessageError, table_from_msg, table_msg
from mm_coordination.plan import ROW_SIZE, Plan, PlanError, plan_id, same_plan

__all__ = ["LATCHED_QOS", "PLAN_FIELDS", "PLAN_QOS", "PLAN_TOPIC", "PlanReceiver", "plan_chunk_msg",
           "plan_id", "same_plan"]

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

# Deep enough for hours of chunks at 10 Hz; transient-local so late joiners get the whole plan.
PLAN_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100000,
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


def plan_chunk_msg(plan: Plan, start: int, stop: int | None = None) -> Float64MultiArray:
    """The rows of plan indices ``[start, stop)`` as one chunk."""
    return table_msg(PLAN_FIELDS, plan.to_rows(start, stop), first_row=start)


class PlanReceiver:
    """Rebuilds the plan from chunks: de-duplicates re-sent rows, detects gaps and new plans."""

    def __init__(self) -> None:
        self.plan = Plan()
        self.generation = 0  # counts new plans (restarts of motion_plan)
        self._received_s = math.nan  # the node's clock when the plan held began to arrive [s]

    def forget_old_world(self, now_s: float) -> bool:
        """After the clock ran backwards to ``now_s`` [s]: drop the plan held if it was made in the
        world before the restart; returns whether it did.

        The nodes see the jump at different moments (each discovers the restarted stand-in's
        /clock in its own time), so a plan begun after the jump may already be here, stamped on the
        new clock while this node's clock still read the old one: its start lies near the new
        clock and far from the time this node received it. A plan of the old world was received on
        the clock it was stamped on. Neither "ends in the future" nor any fixed margin tells them
        apart: the new plan's last rows may be stamped ahead of this node's lagging clock.
        """
        if not len(self.plan):
            return False
        t0 = plan_id(self.plan)
        if abs(t0 - now_s) < abs(t0 - self._received_s):
            return False
        self.plan = Plan()
        self.generation += 1
        return True

    def add(self, msg: Float64MultiArray, received_s: float) -> int:
        """Take one chunk received at ``received_s`` (the node's clock) [s]; returns the number
        of rows appended.

        Raises:
            MessageError: the chunk is malformed, has a gap, or does not continue the plan.
        """
        fields, rows, first = table_from_msg(msg)
        if tuple(fields) != PLAN_FIELDS:
            raise MessageError("plan chunk: unexpected field list")
        row0 = self.plan.first_row
        if first == 0 and row0 is not None and rows.shape[0] and not np.array_equal(rows[0], row0):
            self.plan = Plan()
            self.generation += 1
        held = self.plan.end_index
        try:
            added = self.plan.append_rows(rows, start_index=first)
        except PlanError as error:
            raise MessageError(f"plan chunk at row {first}: {error}") from error
        if not held and added:
            self._received_s = float(received_s)
        return added
