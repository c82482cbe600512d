"""Message <-> numpy conversions shared by the nodes, with the validation that keeps bad data out.

Every ``*_from_msg`` raises ``MessageError`` with a reason fit for a throttled log line; the caller
then holds the robot still. Nothing here holds state.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension


MAX_JOINT_POSITION_RAD = 100.0  # rad: a requested joint farther out is a broken driver (revolute arm joints)


class MessageError(ValueError):
    """A message that must not reach the algorithms (missing joints, NaN, wrong shape...)."""


def stamp_to_s(stamp) -> float:
    """builtin_interfaces/Time → seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def s_to_stamp(seconds: float, stamp) -> None:
    """Write ``seconds`` into a builtin_interfaces/Time in place."""
    sec = math.floor(seconds)
    stamp.sec = int(sec)
    stamp.nanosec = int(round((seconds - sec) * 1e9)) % 1_000_000_000


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] of a unit quaternion (REP-103 z-up)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def joints_from_msg(
    msg: JointState, names: Sequence[str], need_velocity: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """Positions (and velocities) of ``names`` from a JointState in any order.

    Raises:
        MessageError: a joint is missing, arrays disagree in length, a value is not finite, or a
            position is beyond ``MAX_JOINT_POSITION_RAD``.
    """
    if len(msg.position) != len(msg.name):
        raise MessageError(f"joint_states: {len(msg.name)} names but {len(msg.position)} positions")
    index = {name: i for i, name in enumerate(msg.name)}
    missing = [n for n in names if n not in index]
    if missing:
        raise MessageError(f"joint_states: missing joints {', '.join(missing)}")
    rows = [index[n] for n in names]
    position = np.asarray(msg.position, dtype=float)[rows]
    if not np.all(np.isfinite(position)):
        raise MessageError("joint_states: non-finite position")
    if np.any(np.abs(position) > MAX_JOINT_POSITION_RAD):
        raise MessageError(f"joint_states: position beyond +-{MAX_JOINT_POSITION_RAD:g} rad")
    velocity = None
    if len(msg.velocity) == len(msg.name):
        velocity = np.asarray(msg.velocity, dtype=float)[rows]
        if not np.all(np.isfinite(velocity)):
            raise MessageError("joint_states: non-finite velocity")
    elif need_velocity:
        raise MessageError("joint_states: no velocities")
    return position, velocity


def joint_velocity_msg(names: Sequence[str], velocity: np.ndarray, stamp_s: float) -> JointState:
    """A JointState carrying only velocities, as arm velocity command."""
    msg = JointState()
    s_to_stamp(stamp_s, msg.header.stamp)
    msg.name = list(names)
    msg.velocity = [float(v) for v in velocity]
    return msg


def base_from_odom(msg: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """(x, y, θ) of base_link in odom and (v, ω) in base_link from an Odometry message.

    Raises:
        MessageError: a value is not finite or the quaternion is degenerate.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    values = (p.x, p.y, q.x, q.y, q.z, q.w, msg.twist.twist.linear.x, msg.twist.twist.angular.z)
    if not all(math.isfinite(v) for v in values):
        raise MessageError("odom: non-finite value")
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not 0.5 < norm < 1.5:
        raise MessageError(f"odom: quaternion norm {norm:.3f} is not a rotation")
    pose = np.array([p.x, p.y, yaw_from_quaternion(q.x / norm, q.y / norm, q.z / norm, q.w / norm)])
    twist = np.array([msg.twist.twist.linear.x, msg.twist.twist.angular.z])
    return pose, twist


def pose_msg(position: np.ndarray, quaternion_xyzw: np.ndarray, frame_id: str, stamp_s: float) -> PoseStamped:
    """A PoseStamped from a position (3,) and a quaternion (x, y, z, w)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    s_to_stamp(stamp_s, msg.header.stamp)
    pose: Pose = msg.pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion_xyzw)
    return msg


def table_msg(fields: Sequence[str], rows: np.ndarray, first_row: int = 0, label: str = "") -> Float64MultiArray:
    """Encode a table as Float64MultiArray (the plan and perceptive-reference encoding).

    Layout: dim[0] = ("rows", n, n*m), dim[1] = (comma-separated field names, m, m), row-major data,
    ``data_offset`` = index of the first row in the whole table (so receivers can de-duplicate).
    A non-empty ``label`` (what the table is, e.g. which plan) goes in a third dimension of size 1,
    (label, 1, 1): the shape (n, m, 1) still describes the data, so generic readers are unaffected.
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    n, m = rows.shape
    if m != len(fields):
        raise ValueError(f"{m} columns but {len(fields)} field names")
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="rows", size=n, stride=n * m),
        MultiArrayDimension(label=",".join(fields), size=m, stride=m),
    ]
    if label:
        msg.layout.dim.append(MultiArrayDimension(label=label, size=1, stride=1))
    msg.layout.data_offset = int(first_row)
    msg.data = rows.ravel().tolist()
    return msg


def table_from_msg(msg: Float64MultiArray) -> tuple[list[str], np.ndarray, int]:
    """Decode ``table_msg``: (field names, rows (n, m), index of the first row); see
    :func:`table_label` for its label.

    Raises:
        MessageError: the layout does not describe the data.
    """
    dims = msg.layout.dim
    if len(dims) not in (2, 3) or dims[0].label != "rows" or (len(dims) == 3 and int(dims[2].size) != 1):
        raise MessageError("table: layout must be [rows, fields] or [rows, fields, label of size 1]")
    fields = dims[1].label.split(",")
    n, m = int(dims[0].size), int(dims[1].size)
    if m != len(fields) or len(msg.data) != n * m:
        raise MessageError(f"table: {len(msg.data)} values do not fill {n} x {m} ({len(fields)} names)")
    rows = np.asarray(msg.data, dtype=float).reshape(n, m)
    return fields, rows, int(msg.layout.data_offset)


def table_label(msg: Float64MultiArray) -> str:
    """The label ``table_msg`` gave the table ('' for none)."""
    dims = msg.layout.dim
    return dims[2].label if len(dims) == 3 else ""
