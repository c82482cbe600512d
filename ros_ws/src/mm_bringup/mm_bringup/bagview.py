"""A bag you can watch: a copy of a run's bag with ``/tf``, the URDF, the plan and markers added.

Foxglove and RViz draw a robot from ``/robot_description`` and a TF tree, which the graph cannot
publish live (no tf2_msgs wheel on PyPI). :func:`write_view_bag` rebuilds the tree afterwards
from the recorded states: every ``/joint_states`` message (at most ``tf_rate_hz``) gives one
``/tf`` message (tf2_msgs/TFMessage, serialized with the rosbags Jazzy type store) holding the
whole tree, ``odom`` → ``base_link`` (the base pose: ``/ground_truth/odom``, else ``/odom``,
interpolated at the joint states' stamp) → every URDF link (Pinocchio FK of the recorded joint
positions). Also added, unless the bag has them: ``/robot_description`` (std_msgs/String),
``/mm/plan_path`` (nav_msgs/Path, the EE reference path joined over plans, in ``odom``) and
``/mm/view_markers`` (visualization_msgs/MarkerArray in ``odom``: the reference path, the EE
trail so far and the base footprint). Every recorded message is copied unchanged; log times stay
the bag's (sim time for a bag recorded on sim time), TF stamps are the joint states' stamps.

The copy goes into a new directory (``out/view`` for the runners): the recording itself is never
rewritten.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mm_bringup.mcapbag import BagError, McapBagWriter, jazzy_typestore
from mm_bringup.robot_geometry import WORLD_FRAME, Edge, RobotGeometry
from mm_bringup.runlog import RunLog

__all__ = ["PLAN_PATH_TOPIC", "TF_TOPIC", "VIEW_DIR", "VIEW_MARKERS_TOPIC", "ViewBagReport", "replace_view_bag",
           "write_view_bag"]

VIEW_DIR = "view"  # the view bag's directory next to a run's bag/
TF_TOPIC = "/tf"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
PLAN_PATH_TOPIC = "/mm/plan_path"
VIEW_MARKERS_TOPIC = "/mm/view_markers"
_JOINT_STATES = "/joint_states"
_BASE_TOPICS = ("/ground_truth/odom", "/odom")


@dataclass
class ViewBagReport:
    """What the view bag holds.

    Attributes:
        path: The bag directory written.
        copied: Messages copied from the source bag.
        tf: /tf messages added.
        frames: Every child frame of the tree.
        added_topics: Topics added.
    """

    path: Path
    copied: int = 0
    tf: int = 0
    frames: tuple[str, ...] = ()
    added_topics: list[str] = field(default_factory=list)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class _Serializer:
    """CDR bytes of the messages added: tf2_msgs through rosbags, the rest through rclpy."""

    def __init__(self) -> None:
        self.store = jazzy_typestore()
        t = self.store.types
        self._tf = (t["tf2_msgs/msg/TFMessage"], t["geometry_msgs/msg/TransformStamped"], t["std_msgs/msg/Header"],
                    t["builtin_interfaces/msg/Time"], t["geometry_msgs/msg/Transform"], t["geometry_msgs/msg/Vector3"],
                    t["geometry_msgs/msg/Quaternion"])

    def tf(self, stamp_ns: int, edges: list[Edge]) -> bytes:
        TFMessage, TransformStamped, Header, Time, Transform, Vector3, Quaternion = self._tf
        stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        msg = TFMessage(transforms=[
            TransformStamped(header=Header(stamp=stamp, frame_id=e.parent), child_frame_id=e.child,
                             transform=Transform(translation=Vector3(x=e.xyz[0], y=e.xyz[1], z=e.xyz[2]),
                                                 rotation=Quaternion(x=e.quat[0], y=e.quat[1], z=e.quat[2],
                                                                     w=e.quat[3])))
            for e in edges])
        return bytes(self.store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))

    @staticmethod
    def ros(msg: Any) -> bytes:
        from rclpy.serialization import serialize_message

        return bytes(serialize_message(msg))


def _time_msg(stamp_ns: int) -> Any:
    from builtin_interfaces.msg import Time

    return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def _path_msg(poses: np.ndarray, stamp_ns: int) -> Any:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    msg = PathMsg()
    msg.header.frame_id = WORLD_FRAME
    msg.header.stamp = _time_msg(stamp_ns)
    for row in poses:
        pose = PoseStamped()
        pose.header = msg.header
        p, q = pose.pose.position, pose.pose.orientation
        p.x, p.y, p.z = (float(v) for v in row[:3])
        q.x, q.y, q.z, q.w = (float(v) for v in row[3:7])
        msg.poses.append(pose)
    return msg


def line_marker(ns: str, points: np.ndarray, rgba: tuple[float, float, float, float], width_m: float,
                stamp_ns: int) -> Any:
    """A LINE_STRIP marker in ``odom`` through ``points`` (n, 3) [m]."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker

    marker = Marker(ns=ns, id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    marker.header.frame_id = WORLD_FRAME
    marker.header.stamp = _time_msg(stamp_ns)
    marker.pose.orientation.w = 1.0
    marker.scale.x = float(width_m)
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = rgba
    marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
    return marker


def footprint_points(footprint: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
    """The closed footprint outline (5, 3) in ``odom`` for a base pose (x, y, yaw) [m, rad]."""
    c, s = math.cos(base_pose[2]), math.sin(base_pose[2])
    corners = footprint @ np.array([[c, s], [-s, c]]) + np.asarray(base_pose[:2])
    closed = np.vstack([corners, corners[:1]])
    return np.column_stack([closed, np.full(len(closed), 0.01)])


def _thin(points: np.ndarray, step_m: float) -> np.ndarray:
    """Points at least ``step_m`` apart (the last kept)."""
    if len(points) == 0:
        return points
    keep = [0]
    for i in range(1, len(points)):
        if np.linalg.norm(points[i] - points[keep[-1]]) >= step_m:
            keep.append(i)
    if keep[-1] != len(points) - 1:
        keep.append(len(points) - 1)
    return points[keep]


def write_view_bag(bag_dir: Path | str, out_dir: Path | str, log: RunLog | None = None,
                   tf_rate_hz: float = 30.0, marker_rate_hz: float = 2.0) -> ViewBagReport:
    """Copy ``bag_dir`` into the new bag ``out_dir`` with ``/tf`` and the views added.

    Args:
        bag_dir: The recorded bag.
        out_dir: The bag directory to create (must not exist).
        log: The run rebuilt from the bag (its reference path); read from the bag when None.
        tf_rate_hz: Largest /tf rate [Hz] (the joint states' rate when lower).
        marker_rate_hz: Rate of the marker array [Hz].

    Raises:
        BagError: the bag cannot be read, has no joint states or base pose, or ``out_dir`` exists.
    """
    from rosbags.highlevel import AnyReader
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from mm_bringup.bagread import BagReadError, read_bag

    bag, out = Path(bag_dir), Path(out_dir)
    if out.exists():
        raise BagError(f"{out}: output path exists already; not overwriting")
    if log is None:
        try:
            log = read_bag(bag)
        except BagReadError as error:
            raise BagError(str(error)) from error
    geometry = RobotGeometry()
    serializer = _Serializer()
    report = ViewBagReport(out)
    writer = McapBagWriter(out)
    try:
        with AnyReader([bag], default_typestore=serializer.store) as reader:
            connections = {c.topic: c for c in reader.connections}
            base_topic = next((t for t in _BASE_TOPICS if t in connections), None)
            if _JOINT_STATES not in connections or base_topic is None:
                raise BagError(f"{bag}: needs {_JOINT_STATES} and a base pose ({' or '.join(_BASE_TOPICS)})")
            # The base pose by stamp, for the interpolation at the joint states' stamps.
            base_t, base_xyyaw = [], []
            for _c, _t, raw in reader.messages(connections=[connections[base_topic]]):
                msg = reader.deserialize(raw, connections[base_topic].msgtype)
                base_t.append(_stamp_ns(msg.header) * 1e-9)
                base_xyyaw.append((msg.pose.pose.position.x, msg.pose.pose.position.y,
                                   _yaw(msg.pose.pose.orientation)))
            order = np.argsort(base_t)
            base_t_arr = np.asarray(base_t)[order]
            base_arr = np.asarray(base_xyyaw, dtype=float)[order]
            base_arr[:, 2] = np.unwrap(base_arr[:, 2])
            writer.open()
            out_conns = {}
            first_ns = None
            for c in reader.connections:
                out_conns[c.id] = writer.add_connection(
                    c.topic, c.msgtype, list(getattr(c.ext, "offered_qos_profiles", []) or []),
                    msgdef=c.msgdef.data, digest=c.digest)
            tf_conn = writer.add_connection(TF_TOPIC, "tf2_msgs/msg/TFMessage")
            report.added_topics.append(TF_TOPIC)
            extra = {}
            for topic, msgtype in ((ROBOT_DESCRIPTION_TOPIC, "std_msgs/msg/String"),
                                   (PLAN_PATH_TOPIC, "nav_msgs/msg/Path"),
                                   (VIEW_MARKERS_TOPIC, "visualization_msgs/msg/MarkerArray")):
                if topic not in connections:
                    extra[topic] = writer.add_connection(topic, msgtype)
                    report.added_topics.append(topic)
            footprint = geometry.footprint()
            ref_points = _thin(np.asarray(log.ref_pose)[:, :3], 0.002) if len(log.ref_pose) else np.zeros((0, 3))
            trail: list[np.ndarray] = []
            next_tf_ns = -math.inf
            next_marker_ns = -math.inf
            frames: set[str] = set()
            for c, t_ns, raw in reader.messages():
                if first_ns is None:
                    first_ns = t_ns
                    if ROBOT_DESCRIPTION_TOPIC in extra:
                        writer.write(extra[ROBOT_DESCRIPTION_TOPIC], t_ns,
                                     serializer.ros(String(data=geometry.urdf_text)))
                    if PLAN_PATH_TOPIC in extra and len(log.ref_pose):
                        writer.write(extra[PLAN_PATH_TOPIC], t_ns,
                                     serializer.ros(_path_msg(np.asarray(log.ref_pose)[::5], t_ns)))
                writer.write(out_conns[c.id], t_ns, raw)
                report.copied += 1
                if c.topic != _JOINT_STATES or t_ns < next_tf_ns:
                    continue
                msg = reader.deserialize(raw, c.msgtype)
                stamp_ns = _stamp_ns(msg.header)
                t_s = stamp_ns * 1e-9
                if t_s < base_t_arr[0] - 0.5 or t_s > base_t_arr[-1] + 0.5:
                    continue  # no base pose near this time
                base = np.array([np.interp(t_s, base_t_arr, base_arr[:, k]) for k in range(3)])
                positions = dict(zip(msg.name, (float(p) for p in msg.position)))
                edges = geometry.edges(base, positions)
                frames.update(e.child for e in edges)
                writer.write(tf_conn, t_ns, serializer.tf(stamp_ns, edges))
                report.tf += 1
                next_tf_ns = t_ns + int(1e9 / tf_rate_hz)
                ee = geometry.link_poses_in_world(base, positions)[log_ee_link()][0]
                if not trail or np.linalg.norm(ee - trail[-1]) >= 0.002:
                    trail.append(ee)
                if VIEW_MARKERS_TOPIC in extra and t_ns >= next_marker_ns:
                    markers = [line_marker("reference path", ref_points, (0.1, 0.1, 0.1, 0.6), 0.006, stamp_ns),
                               line_marker("ee trail", np.array(trail), (0.1, 0.4, 0.9, 1.0), 0.008, stamp_ns),
                               line_marker("base footprint", footprint_points(footprint, base),
                                           (0.9, 0.5, 0.1, 1.0), 0.02, stamp_ns)]
                    writer.write(extra[VIEW_MARKERS_TOPIC], t_ns, serializer.ros(MarkerArray(markers=markers)))
                    next_marker_ns = t_ns + int(1e9 / marker_rate_hz)
            report.frames = tuple(sorted(frames))
    except BagError:
        writer.close()
        raise
    except Exception as error:  # noqa: BLE001 - rosbags raises several unrelated types
        writer.close()
        raise BagError(f"{bag}: cannot write the view bag: {type(error).__name__}: {error}") from error
    writer.close()
    if report.tf == 0:
        raise BagError(f"{bag}: no joint state near a base pose: no /tf written to {out}")
    return report


def replace_view_bag(bag_dir: Path | str, out_dir: Path | str, log: RunLog | None = None) -> ViewBagReport:
    """:func:`write_view_bag`, replacing an earlier view bag at ``out_dir`` (only a directory that
    holds nothing but a view bag: ``metadata.yaml`` and ``<name>.mcap``)."""
    import shutil

    out = Path(out_dir)
    if out.exists():
        names = {p.name for p in out.iterdir()}
        if not out.is_dir() or names - {"metadata.yaml", f"{out.name}.mcap"}:
            raise BagError(f"{out}: exists and is not a view bag; not overwriting")
        shutil.rmtree(out)
    return write_view_bag(bag_dir, out, log)


def log_ee_link() -> str:
    """The tool frame whose trail is drawn."""
    from mm_description import robot_params

    return robot_params().ee_link
