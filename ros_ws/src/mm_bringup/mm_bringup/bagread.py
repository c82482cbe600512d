"""Rebuild a :class:`~mm_bringup.runlog.RunLog` from a rosbag2 directory alone.

Reads MCAP (or SQLite) bags written by the project's recorder or by ``ros2 bag record`` with
rosbags' ``AnyReader`` and the ``ROS2_JAZZY`` typestore. Topics (docs/interfaces.md):

============================  ===========================  =====================================
topic                         type                         use
============================  ===========================  =====================================
``/joint_states``             sensor_msgs/JointState       time base (header stamps); arm joints
                                                           by name, any order (required)
``/ground_truth/odom``        nav_msgs/Odometry            true base pose (else ``/odom``)
``/odom``                     nav_msgs/Odometry            base pose when no ground truth
``/mm/plan``                  std_msgs/Float64MultiArray   reference path chunks (required)
``/cmd_vel``                  geometry_msgs/Twist          base command (or TwistStamped)
``/arm/joint_velocity_command`` sensor_msgs/JointState     arm command, velocity by name (else
                                                           ``/joint_group_velocity_controller/commands``,
                                                           Float64MultiArray in arm joint order)
``/mm/perceptive_reference``  std_msgs/Float64MultiArray   s*, s_b, s_a (labelled fields)
``/mm/ee_pose_desired``       geometry_msgs/PoseStamped    the controller's target
``/sim/status``               diagnostic_msgs/DiagnosticArray  ``base_blocked``/``arm_blocked``
``/mm/controller/state``      std_msgs/Float64MultiArray   the controller's ``s_ref`` every cycle
``/mm/status``                diagnostic_msgs/DiagnosticArray  its ``s_ref`` at 5 Hz (older bags)
============================  ===========================  =====================================

Time base: the header stamps of ``/joint_states`` (sim time on the stand-in). Unstamped topics
(or zero stamps) use the bag receive time, mapped onto the stamp clock through ``/clock`` if the
bag has it (receive time -> clock value, linear), else shifted by the median of
(receive time - stamp) of ``/joint_states``. Odometry is interpolated linearly onto the time base
(yaw unwrapped), commands are held (zero-order hold, NaN before the first), s*, s_b, s_a are
interpolated (NaN before the first message, held after the last), the desired pose is
interpolated in position and taken from the nearest earlier message in orientation.

The measured EE pose is the description's FK of (base pose, arm joints).

Several plans (each operator stop, and each restart of motion_plan, begins a new one at the
robot): the reference is their path joined, s continued from one to the next, each plan but the
last cut just past where the controller's reference got to on it (the robot was never driven
along the dropped rest: s_ref of /mm/controller/state, or s* in older bags); s*,
s_b and s_a are put on the joined path through the ``plan_t0`` of each estimate, and ``s_ref``
(the controller status's, held; NaN while the status is WARN, the zero safe state) through the
status's ``plan_t0``.
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mm_bringup.runlog import BlockedInterval, RunLog, join_plans

__all__ = [
    "ARM_COMMAND_TOPIC",
    "BagReadError",
    "read_messages",
    "CLOCK_TOPIC",
    "CONTROLLER_STATUS_TOPIC",
    "CMD_VEL_TOPIC",
    "EE_DESIRED_TOPIC",
    "GROUND_TRUTH_TOPIC",
    "JOINT_STATES_TOPIC",
    "ODOM_TOPIC",
    "PERCEPTIVE_REFERENCE_TOPIC",
    "PLAN_TOPIC",
    "SIM_STATUS_TOPIC",
    "read_bag",
    "read_run_info",
]

JOINT_STATES_TOPIC = "/joint_states"
GROUND_TRUTH_TOPIC = "/ground_truth/odom"
ODOM_TOPIC = "/odom"
CMD_VEL_TOPIC = "/cmd_vel"
ARM_COMMAND_TOPIC = "/arm/joint_velocity_command"
ARM_ARRAY_COMMAND_TOPIC = "/joint_group_velocity_controller/commands"
PERCEPTIVE_REFERENCE_TOPIC = "/mm/perceptive_reference"
EE_DESIRED_TOPIC = "/mm/ee_pose_desired"
PLAN_TOPIC = "/mm/plan"
SIM_STATUS_TOPIC = "/sim/status"
CONTROLLER_STATUS_TOPIC = "/mm/status"
CONTROLLER_STATE_TOPIC = "/mm/controller/state"
CLOCK_TOPIC = "/clock"

_PLAN_POSE_FIELDS = ("ee_x", "ee_y", "ee_z", "ee_qx", "ee_qy", "ee_qz", "ee_qw")
_BLOCK_KEYS = {"base_blocked": "base", "arm_blocked": "arm"}


class BagReadError(Exception):
    """A bag cannot be turned into a run log; the message names the bag (and the topic)."""


@dataclass(frozen=True)
class _Message:
    """One message: receive time [ns] and the deserialised message."""

    receive_ns: int
    msg: Any


def _stamp_s(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z)


def read_run_info(bag_dir: Path) -> dict[str, Any]:
    """``run.json`` next to the bag directory (or inside it), or ``{}``.

    Args:
        bag_dir: The bag directory.
    """
    for candidate in (bag_dir.parent / "run.json", bag_dir / "run.json"):
        if candidate.is_file():
            try:
                data = json.loads(candidate.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as error:
                raise BagReadError(f"{candidate}: not readable JSON ({error})") from error
            return data if isinstance(data, dict) else {}
    return {}


def _load_messages(bag: Path, topics: tuple[str, ...], namespace: str = ""
                   ) -> tuple[dict[str, list[_Message]], set[str]]:
    """Messages of ``topics`` (in ``namespace``) by topic name without the namespace."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not bag.exists():
        raise BagReadError(f"{bag}: no such bag directory")
    typestore = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[_Message]] = defaultdict(list)
    try:
        with AnyReader([bag], default_typestore=typestore) as reader:
            present = {c.topic for c in reader.connections}
            names = {namespace + topic: topic for topic in topics}
            wanted = [c for c in reader.connections if c.topic in names]
            for connection, timestamp, raw in reader.messages(connections=wanted) if wanted else ():
                out[names[connection.topic]].append(
                    _Message(int(timestamp), reader.deserialize(raw, connection.msgtype)))
    except BagReadError:
        raise
    except Exception as error:  # noqa: BLE001 - rosbags raises several unrelated types
        raise BagReadError(f"{bag}: not a readable rosbag2 bag ({type(error).__name__}: {error})") from error
    for messages in out.values():
        messages.sort(key=lambda m: m.receive_ns)
    return dict(out), present


def read_messages(bag: Path | str, topics: tuple[str, ...]) -> dict[str, list[tuple[int, Any]]]:
    """``(receive time [ns], message)`` of each of ``topics`` in receive order (an empty list for
    a topic the bag lacks).

    Raises:
        BagReadError: not a readable bag.
    """
    messages, _ = _load_messages(Path(bag), topics)
    return {topic: [(m.receive_ns, m.msg) for m in messages.get(topic, [])] for topic in topics}


def _require(messages: dict[str, list[_Message]], topic: str, bag: Path, why: str) -> list[_Message]:
    if not messages.get(topic):
        raise BagReadError(f"{bag}: topic {topic} is missing or empty ({why})")
    return messages[topic]


class _Clock:
    """Maps bag receive times [ns] onto the stamp clock [s]."""

    def __init__(self, clock: list[_Message], joint_states: list[_Message]) -> None:
        self._map: tuple[np.ndarray, np.ndarray] | None = None
        self._offset = 0.0
        if len(clock) >= 2:
            recv = np.array([m.receive_ns for m in clock], dtype=float) * 1e-9
            value = np.array([float(m.msg.clock.sec) + 1e-9 * float(m.msg.clock.nanosec) for m in clock])
            recv, first = np.unique(recv, return_index=True)
            if recv.size >= 2:
                self._map = (recv, value[first])
        if self._map is None:
            diffs = [m.receive_ns * 1e-9 - _stamp_s(m.msg.header) for m in joint_states if _stamp_s(m.msg.header) > 0.0]
            self._offset = float(np.median(diffs)) if diffs else 0.0

    def __call__(self, receive_ns: int) -> float:
        seconds = receive_ns * 1e-9
        if self._map is None:
            return seconds - self._offset
        recv, value = self._map
        # Linear inside, extrapolated with slope 1 (real time) outside the /clock span.
        if seconds < recv[0]:
            return float(value[0] - (recv[0] - seconds))
        if seconds > recv[-1]:
            return float(value[-1] + (seconds - recv[-1]))
        return float(np.interp(seconds, recv, value))

    def stamp_or_receive(self, message: _Message) -> float:
        """Header stamp if set, else the mapped receive time [s]."""
        header = getattr(message.msg, "header", None)
        if header is not None:
            stamp = _stamp_s(header)
            if stamp > 0.0:
                return stamp
        return self(message.receive_ns)


def _sorted_unique(times: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort by time and keep the last sample of equal times (the newest)."""
    order = np.argsort(times, kind="stable")
    times, values = times[order], values[order]
    keep = np.append(np.diff(times) > 0.0, True)
    return times[keep], values[keep]


def _zero_order_hold(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(t_src, t, side="right") - 1
    out = values[np.clip(idx, 0, None)].astype(float)
    out[idx < 0] = np.nan
    return out


def _linear(t_src: np.ndarray, values: np.ndarray, t: np.ndarray, before: float = np.nan,
            hold_after: bool = True) -> np.ndarray:
    values = values.reshape(values.shape[0], -1)
    out = np.column_stack([np.interp(t, t_src, values[:, j]) for j in range(values.shape[1])])
    out[t < t_src[0]] = before
    if not hold_after:
        out[t > t_src[-1]] = np.nan
    return out


def _joint_states(messages: list[_Message], clock: _Clock, arm_joints: tuple[str, ...],
                  bag: Path) -> tuple[np.ndarray, np.ndarray]:
    times, rows = [], []
    for m in messages:
        index = {name: i for i, name in enumerate(m.msg.name)}
        if not all(name in index for name in arm_joints) or len(m.msg.position) < len(m.msg.name):
            continue  # e.g. a wheel-only message of another publisher
        times.append(clock.stamp_or_receive(m))
        rows.append([m.msg.position[index[name]] for name in arm_joints])
    if len(times) < 2:
        raise BagReadError(f"{bag}: topic {JOINT_STATES_TOPIC} has fewer than 2 messages with positions of "
                           f"every arm joint {list(arm_joints)}")
    return _sorted_unique(np.array(times), np.array(rows, dtype=float))


def _base_pose(messages: list[_Message], clock: _Clock, t: np.ndarray) -> np.ndarray:
    times = np.array([clock.stamp_or_receive(m) for m in messages])
    rows = np.array([[m.msg.pose.pose.position.x, m.msg.pose.pose.position.y, _yaw(m.msg.pose.pose.orientation)]
                     for m in messages])
    times, rows = _sorted_unique(times, rows)
    rows[:, 2] = np.unwrap(rows[:, 2])
    if times.size == 1:
        return np.repeat(rows, t.size, axis=0)
    return np.column_stack([np.interp(t, times, rows[:, j]) for j in range(3)])


def _commands_base(messages: list[_Message], clock: _Clock, t: np.ndarray) -> np.ndarray:
    if not messages:
        return np.full((t.size, 2), np.nan)
    times = np.array([clock.stamp_or_receive(m) if hasattr(m.msg, "twist") else clock(m.receive_ns)
                      for m in messages])
    twists = [m.msg.twist if hasattr(m.msg, "twist") else m.msg for m in messages]  # TwistStamped or Twist
    rows = np.array([[tw.linear.x, tw.angular.z] for tw in twists], dtype=float)
    return _zero_order_hold(*_sorted_unique(times, rows), t)


def _commands_arm(messages: list[_Message], clock: _Clock, t: np.ndarray, arm_joints: tuple[str, ...]) -> np.ndarray:
    times, rows = [], []
    for m in messages:
        if not hasattr(m.msg, "name"):  # Float64MultiArray (ros2_control), arm joint order, unstamped
            if len(m.msg.data) == len(arm_joints):
                times.append(clock(m.receive_ns))
                rows.append([float(v) for v in m.msg.data])
            continue
        velocity = dict(zip(m.msg.name, m.msg.velocity))
        if not velocity:
            continue
        times.append(clock.stamp_or_receive(m))
        rows.append([velocity.get(name, np.nan) for name in arm_joints])
    if not times:
        return np.full((t.size, len(arm_joints)), np.nan)
    return _zero_order_hold(*_sorted_unique(np.array(times), np.array(rows, dtype=float)), t)


def _labelled_rows(messages: list[_Message], clock: _Clock) -> tuple[np.ndarray, list[dict[str, float]]]:
    times, rows = [], []
    for m in messages:
        layout = m.msg.layout
        if not layout.dim:
            continue
        # The graph's table layout: dim[0] = "rows", dim[1] = the field names; the last row counts.
        # A single labelled dimension is accepted too.
        label_dim = 1 if layout.dim[0].label == "rows" and len(layout.dim) > 1 else 0
        labels = [name.strip() for name in layout.dim[label_dim].label.split(",")]
        data = list(m.msg.data)
        if label_dim == 1:
            data = data[len(data) - len(labels):]
        row = {label: float(value) for label, value in zip(labels, data)}
        times.append(row["stamp"] if "stamp" in row and row["stamp"] > 0.0 else clock(m.receive_ns))
        rows.append(row)
    return np.array(times, dtype=float), rows


def _perceptive(times: np.ndarray, rows: list[dict[str, float]], t: np.ndarray,
                offsets: list[tuple[float, float]] | None = None) -> dict[str, np.ndarray]:
    """s*, s_b, s_a (the rows of :func:`_labelled_rows`) over t, on the joined path of
    :func:`_plan`: each value plus its plan's offset (NaN for a plan not in the path)."""
    out = {name: np.full(t.size, np.nan) for name in ("s_star", "s_b", "s_a")}
    if not rows:
        return out
    shift = np.zeros(len(rows))
    if offsets and len(offsets) > 1:
        offset_of = dict(offsets)  # plan names are the plans' first t, as in _plan's lookup
        shift = np.array([offset_of.get(row.get("plan_t0", math.nan), math.nan) for row in rows])
    for name in out:
        values = np.array([row.get(name, np.nan) for row in rows]) + shift
        ok = np.isfinite(values)
        if np.count_nonzero(ok) == 0:
            continue
        tt, vv = _sorted_unique(times[ok], values[ok])
        out[name] = _linear(tt, vv, t)[:, 0]
    return out


_CONTROLLER_STATUS_NAME = "mm/coordination_controller"
_WARN_LEVEL = 1  # diagnostic_msgs/DiagnosticStatus.WARN: the controller's zero safe state


def _controller_state_s_ref(messages: list[_Message], clock: _Clock, t: np.ndarray,
                            offsets: list[tuple[float, float]] | None = None) -> np.ndarray:
    """Where the controller's reference stood, from ``/mm/controller/state`` (every cycle; zero-order
    hold) on the joined path; NaN before the first and while the command is the zero safe state."""
    times, rows = _labelled_rows(messages, clock)
    if not rows:
        return np.full(t.size, np.nan)
    offset_of = dict(offsets or [])
    values = []
    for row in rows:
        value = row.get("s_ref", math.nan)
        if len(offset_of) > 1:
            value += offset_of.get(row.get("plan_t0", math.nan), math.nan)
        values.append(math.nan if row.get("safe_stop", 0.0) else value)
    order = np.argsort(times, kind="stable")
    return _zero_order_hold(times[order], np.asarray(values)[order], t)


def _controller_fault(times: np.ndarray, rows: list[dict[str, float]], t: np.ndarray) -> np.ndarray:
    """The supervisor's fault code of ``/mm/controller/state`` (zero-order hold; NaN without it)."""
    if not rows:
        return np.full(t.size, np.nan)
    order = np.argsort(times, kind="stable")
    values = np.array([row.get("fault", math.nan) for row in rows])
    return _zero_order_hold(times[order], values[order], t)


def _controller_s_ref(messages: list[_Message], clock: _Clock, t: np.ndarray,
                      offsets: list[tuple[float, float]] | None = None) -> np.ndarray:
    """Where the controller's reference stood (``s_ref`` of ``/mm/status``, zero-order hold) on
    the joined path (plus its plan's offset, by the status's ``plan_t0``); NaN before the first
    status and while the status is WARN (the zero safe state)."""
    times, values = [], []
    offset_of = dict(offsets or [])
    for m in messages:
        for status in m.msg.status:
            if status.name != _CONTROLLER_STATUS_NAME:
                continue
            kv = {item.key: item.value for item in status.values}
            try:
                value = float(kv["s_ref"])
                plan = float(kv.get("plan_t0", "nan"))
            except (KeyError, ValueError):
                continue
            if len(offset_of) > 1:
                value += offset_of.get(plan, math.nan)
            if int(status.level) == _WARN_LEVEL:
                value = math.nan
            times.append(clock.stamp_or_receive(m))
            values.append(value)
    if not times:
        return np.full(t.size, np.nan)
    order = np.argsort(np.asarray(times), kind="stable")
    return _zero_order_hold(np.asarray(times)[order], np.asarray(values)[order], t)


def _desired_pose(messages: list[_Message], clock: _Clock, t: np.ndarray) -> np.ndarray:
    if not messages:
        return np.full((t.size, 7), np.nan)
    times = np.array([clock.stamp_or_receive(m) for m in messages])
    rows = np.array([[m.msg.pose.position.x, m.msg.pose.position.y, m.msg.pose.position.z,
                      m.msg.pose.orientation.x, m.msg.pose.orientation.y, m.msg.pose.orientation.z,
                      m.msg.pose.orientation.w] for m in messages], dtype=float)
    times, rows = _sorted_unique(times, rows)
    out = np.full((t.size, 7), np.nan)
    out[:, 3:] = _zero_order_hold(times, rows[:, 3:], t)
    out[:, :3] = _linear(times, rows[:, :3], t, hold_after=False) if times.size > 1 else _zero_order_hold(
        times, rows[:, :3], t)
    out[np.isnan(out[:, 3])] = np.nan
    return out


def _plans(messages: list[_Message], bag: Path) -> list[tuple[float, list[dict[str, float]]]]:
    """The plans on the topic, in order, each as its name and its rows by index.

    A chunk naming another plan than the last begins a new plan (an operator stop, a restart of
    motion_plan or of the stand-in), as in the nodes' PlanReceiver (chunks without a name, from
    bags recorded before chunks were named: a chunk at index 0 is named by its first row, a later
    one continues the last plan); re-sent rows (window resends, replayed history) replace the
    same rows of the same plan.
    """
    from mm_coordination.plan_chunks import read_chunk_label

    plans: list[tuple[float, dict[int, dict[str, float]]]] = []
    skipped = 0
    for m in messages:
        layout = m.msg.layout
        if len(layout.dim) < 2:
            skipped += 1
            continue
        n_rows, n_cols = int(layout.dim[0].size), int(layout.dim[1].size)
        labels = [name.strip() for name in layout.dim[1].label.split(",")]
        data = np.asarray(m.msg.data, dtype=float)
        if len(labels) != n_cols or data.size < n_rows * n_cols:
            skipped += 1
            continue
        if not n_rows:
            continue
        table = data[: n_rows * n_cols].reshape(n_rows, n_cols)
        first = int(layout.data_offset)
        try:
            name = read_chunk_label(layout.dim[2].label if len(layout.dim) > 2 else "", first,
                                    float(table[0, labels.index("t")]) if "t" in labels else math.nan).name
        except ValueError:
            skipped += 1
            continue
        if not plans or (not math.isnan(name) and abs(name - plans[-1][0]) > 1e-9):
            plans.append((name, {}))
        rows = plans[-1][1]
        for r in range(n_rows):
            rows[first + r] = dict(zip(labels, table[r]))
    if skipped:
        print(f"mm analyze: {bag}: skipped {skipped} malformed {PLAN_TOPIC} chunk(s)", file=sys.stderr)
    ordered = [(name, [rows[i] for i in sorted(rows)]) for name, rows in plans if rows]
    return [(name if math.isfinite(name) else _plan_name(rows), rows) for name, rows in ordered]


def _plan_name(rows: list[dict[str, float]]) -> float:
    """An unnamed plan's name: the ``t`` of its first row recorded."""
    return float(rows[0].get("t", math.nan))


def _plan(messages: list[_Message], bag: Path, reached: dict[float, float]
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """The reference path: every plan of the run joined into one, s continued across them.

    Args:
        reached: The largest s* measured on each plan, by plan name (``plan_t0``). A plan that
            another followed is cut just past it: an operator stop dropped the rest, which the
            robot was never meant to drive.

    Returns:
        s, t, pose of the joined path and (plan name, s offset) for each plan.
    """
    plans = _plans(messages, bag)
    if len(plans) > 1:
        print(f"mm analyze: {bag}: {len(plans)} plans (operator stops or restarts): scored against "
              "their path joined, each cut where the robot left it", file=sys.stderr)
    needed = ("s", "t", *_PLAN_POSE_FIELDS)
    tables = []
    for plan_name, ordered in plans:
        missing = sorted({name for row in ordered for name in needed if name not in row})
        if missing:
            raise BagReadError(f"{bag}: topic {PLAN_TOPIC} lacks the field(s) {missing}")
        tables.append((plan_name, np.array([[row[name] for name in needed] for row in ordered])))
    table, offsets = join_plans(tables, reached)
    if table.shape[0] < 2:
        raise BagReadError(f"{bag}: topic {PLAN_TOPIC} holds fewer than 2 plan rows")
    return table[:, 0], table[:, 1], table[:, 2:], offsets


def _reached(rows: list[dict[str, float]], field: str = "s_star") -> dict[float, float]:
    """How far along each plan the run got, by plan name: the largest ``field`` of the rows of
    :func:`_labelled_rows` (the controller's reference ``s_ref`` when recorded, else s*)."""
    out: dict[float, float] = {}
    for row in rows:
        if row.get("safe_stop", 0.0):
            continue
        name, value = row.get("plan_t0", math.nan), row.get(field, math.nan)
        if math.isfinite(name) and math.isfinite(value):
            out[name] = max(out.get(name, -math.inf), value)
    return out


def _blocked_intervals(messages: list[_Message], clock: _Clock, t_end: float) -> list[BlockedInterval]:
    events: list[tuple[float, str, bool]] = []
    for m in messages:
        time = clock.stamp_or_receive(m)
        for status in m.msg.status:
            for kv in status.values:
                if kv.key in _BLOCK_KEYS:
                    events.append((time, _BLOCK_KEYS[kv.key], kv.value.strip().lower() == "true"))
    events.sort(key=lambda e: e[0])
    open_since: dict[str, float] = {}
    intervals = []
    for time, subsystem, blocked in events:
        if blocked and subsystem not in open_since:
            open_since[subsystem] = time
        elif not blocked and subsystem in open_since:
            intervals.append(BlockedInterval(open_since.pop(subsystem), time, subsystem))
    for subsystem, start in open_since.items():
        intervals.append(BlockedInterval(start, max(start, t_end), subsystem))
    return intervals


def _default_fk() -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """FK (base pose (3,), q_arm (7,)) -> EE pose (7,) [x y z qx qy qz qw] in odom."""
    import pinocchio as pin

    try:
        from mm_coordination.model import WholeBodyModel

        model = WholeBodyModel()

        def fk(base_pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
            pose = model.ee_pose_in_world(base_pose, q_arm)
            return np.concatenate([pose.translation, pin.Quaternion(pose.rotation).coeffs()])

        return fk
    except ImportError:
        return _pinocchio_fk()


def _pinocchio_fk() -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Fallback FK built directly from the URDF (planar root, wheels at 0)."""
    import pinocchio as pin

    from mm_description import robot_params, urdf_path

    params = robot_params()
    model = pin.buildModelFromUrdf(str(urdf_path()), pin.JointModelPlanar())
    data = model.createData()
    idx_q = [model.joints[model.getJointId(name)].idx_q for name in params.arm_joints]
    ee = model.getFrameId(params.ee_link)
    q = pin.neutral(model)

    def fk(base_pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        q[0], q[1] = base_pose[0], base_pose[1]
        q[2], q[3] = math.cos(base_pose[2]), math.sin(base_pose[2])
        q[idx_q] = q_arm
        pin.framesForwardKinematics(model, data, q)
        pose = data.oMf[ee]
        return np.concatenate([pose.translation, pin.Quaternion(pose.rotation).coeffs()])

    return fk


def read_bag(bag_dir: Path | str, scenario: str | None = None, method: str | None = None,
             fk: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None, namespace: str = "") -> RunLog:
    """Rebuild the run log of a recorded run from its bag.

    Args:
        bag_dir: rosbag2 directory (metadata.yaml + .mcap).
        scenario: Scenario name; from ``run.json`` next to the bag, else the bag's name, when None.
        method: Control method; from ``run.json``, else ``""``, when None.
        fk: EE forward kinematics ``(base_pose (3,), q_arm (7,)) -> (7,)`` pose; the description's
            when None.
        namespace: The robot's namespace in the bag (``/robot1``: its topics are ``/robot1/...``).

    Returns:
        The run log on the ``/joint_states`` time base.

    Raises:
        BagReadError: Not a bag, or a required topic (``/joint_states``, ``/ground_truth/odom`` or
            ``/odom``, ``/mm/plan``) is missing; the message names the bag and the topic.
    """
    from mm_description import robot_params

    bag = Path(bag_dir)
    topics = (JOINT_STATES_TOPIC, GROUND_TRUTH_TOPIC, ODOM_TOPIC, CMD_VEL_TOPIC, ARM_COMMAND_TOPIC,
              PERCEPTIVE_REFERENCE_TOPIC, EE_DESIRED_TOPIC, PLAN_TOPIC, SIM_STATUS_TOPIC, CONTROLLER_STATUS_TOPIC,
              CONTROLLER_STATE_TOPIC, CLOCK_TOPIC, ARM_ARRAY_COMMAND_TOPIC)
    messages, _ = _load_messages(bag, topics, namespace.rstrip("/"))
    arm_joints = tuple(robot_params().arm_joints)

    joint_msgs = _require(messages, JOINT_STATES_TOPIC, bag, "arm joint positions for the EE pose")
    if messages.get(GROUND_TRUTH_TOPIC):
        odom_msgs = messages[GROUND_TRUTH_TOPIC]
    else:
        odom_msgs = _require(messages, ODOM_TOPIC, bag, f"base pose; {GROUND_TRUTH_TOPIC} is missing too")
    plan_msgs = _require(messages, PLAN_TOPIC, bag, "the EE reference path")

    clock = _Clock(messages.get(CLOCK_TOPIC, []), joint_msgs)
    t, q_arm = _joint_states(joint_msgs, clock, arm_joints, bag)
    base = _base_pose(odom_msgs, clock, t)
    fk = fk if fk is not None else _default_fk()
    ee = np.array([fk(base[k], q_arm[k]) for k in range(t.size)])
    ref_times, ref_rows = _labelled_rows(messages.get(PERCEPTIVE_REFERENCE_TOPIC, []), clock)
    state_times, state_rows = _labelled_rows(messages.get(CONTROLLER_STATE_TOPIC, []), clock)
    reached = _reached(state_rows, "s_ref") if state_rows else _reached(ref_rows)
    ref_s, ref_t, ref_pose, offsets = _plan(plan_msgs, bag, reached)
    perceptive = _perceptive(ref_times, ref_rows, t, offsets)

    info = read_run_info(bag)
    try:
        return RunLog(
            t=t, ee_pose_measured=ee, base_pose=base, q_arm=q_arm,
            ref_s=ref_s, ref_t=ref_t, ref_pose=ref_pose,
            ee_pose_desired=_desired_pose(messages.get(EE_DESIRED_TOPIC, []), clock, t),
            cmd_base=_commands_base(messages.get(CMD_VEL_TOPIC, []), clock, t),
            cmd_arm=_commands_arm(messages.get(ARM_COMMAND_TOPIC) or messages.get(ARM_ARRAY_COMMAND_TOPIC, []),
                                  clock, t, arm_joints),
            s_star=perceptive["s_star"], s_b=perceptive["s_b"], s_a=perceptive["s_a"],
            s_ref=(_controller_state_s_ref(messages[CONTROLLER_STATE_TOPIC], clock, t, offsets)
                   if messages.get(CONTROLLER_STATE_TOPIC)
                   else _controller_s_ref(messages.get(CONTROLLER_STATUS_TOPIC, []), clock, t, offsets)),
            fault=_controller_fault(state_times, state_rows, t),
            blocked_intervals=tuple(_blocked_intervals(messages.get(SIM_STATUS_TOPIC, []), clock, float(t[-1]))),
            scenario=scenario if scenario is not None else str(info.get("scenario", bag.name)),
            method=method if method is not None else str(info.get("method", "")),
        )
    except ValueError as error:
        raise BagReadError(f"{bag}: the recorded data do not form a valid run log ({error})") from error
