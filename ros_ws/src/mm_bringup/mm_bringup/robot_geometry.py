"""The robot as something to draw: URDF visuals, the link tree and every link's pose (no rclpy).

What RViz and Foxglove need besides ``robot_description``: a TF tree with one frame per URDF link.
:class:`RobotGeometry` reads the URDF once (the tree and the visual primitives from its XML, the
kinematics through Pinocchio) and gives, for a base pose and joint positions, the transform of
every URDF joint (parent link → child link) and every link's pose in ``odom``. The same numbers
feed the ``/tf`` of an analysed bag (:mod:`mm_bringup.bagview`), the live markers
(:mod:`mm_bringup.robot_view`) and the HTML replay (:mod:`mm_bringup.replay`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["Edge", "RobotGeometry", "Visual", "quat_from_rpy", "quat_from_yaw"]

WORLD_FRAME = "odom"


@dataclass(frozen=True)
class Visual:
    """One visual primitive of a link (mesh visuals are not drawn).

    Attributes:
        link: Link name.
        kind: ``box``, ``cylinder`` (axis z) or ``sphere``.
        size: Box edge lengths (x, y, z) [m]; cylinder (radius, length) [m]; sphere (radius,) [m].
        xyz: Origin in the link frame [m].
        quat: Orientation in the link frame (x, y, z, w).
        rgba: Colour, 0-1.
    """

    link: str
    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Edge:
    """One transform of the TF tree: ``child`` in ``parent``.

    Attributes:
        parent: Parent frame.
        child: Child frame.
        xyz: Translation [m].
        quat: Rotation (x, y, z, w).
    """

    parent: str
    child: str
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """URDF roll-pitch-yaw (fixed axes x, y, z) → quaternion (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Rotation about z by ``yaw`` [rad] as (x, y, z, w)."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _floats(text: str | None, n: int) -> tuple[float, ...]:
    values = tuple(float(v) for v in (text or "").split())
    return values if len(values) == n else (0.0,) * n


class RobotGeometry:
    """The URDF's links, joints and visuals, and their poses for a given robot state.

    Args:
        urdf_path: The URDF (the description's when None).
    """

    def __init__(self, urdf_path: Path | str | None = None) -> None:
        import pinocchio as pin

        from mm_description import urdf_path as default_urdf

        self.urdf_path = Path(urdf_path) if urdf_path is not None else default_urdf()
        self.urdf_text = self.urdf_path.read_text(encoding="utf-8")
        root = ET.fromstring(self.urdf_text)
        materials = {m.get("name"): _floats(m.find("color").get("rgba"), 4)
                     for m in root.findall("material") if m.find("color") is not None}
        self.links: tuple[str, ...] = tuple(link.get("name") for link in root.findall("link"))
        self.joints: tuple[tuple[str, str, str, str], ...] = tuple(
            (j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"))
            for j in root.findall("joint"))
        children = {child for _, _, _, child in self.joints}
        roots = [link for link in self.links if link not in children]
        if len(roots) != 1:
            raise ValueError(f"{self.urdf_path}: the URDF must have one root link, found {roots}")
        self.root_link = roots[0]
        visuals = []
        for link in root.findall("link"):
            for visual in link.findall("visual"):
                geometry = visual.find("geometry")
                if geometry is None or len(geometry) == 0:
                    continue
                shape = geometry[0]
                origin = visual.find("origin")
                xyz = _floats(origin.get("xyz") if origin is not None else None, 3)
                rpy = _floats(origin.get("rpy") if origin is not None else None, 3)
                material = visual.find("material")
                rgba = (0.7, 0.7, 0.7, 1.0)
                if material is not None:
                    color = material.find("color")
                    rgba = (_floats(color.get("rgba"), 4) if color is not None
                            else materials.get(material.get("name"), rgba))
                if shape.tag == "box":
                    size = _floats(shape.get("size"), 3)
                elif shape.tag == "cylinder":
                    size = (float(shape.get("radius")), float(shape.get("length")))
                elif shape.tag == "sphere":
                    size = (float(shape.get("radius")),)
                else:
                    continue
                visuals.append(Visual(link.get("name"), shape.tag, size, xyz, quat_from_rpy(*rpy), rgba))
        self.visuals: tuple[Visual, ...] = tuple(visuals)
        # Fixed root: the universe frame is the root link (base_link); the base pose is put on top.
        self._pin = pin
        self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.data = self.model.createData()
        self._frame = {name: self.model.getFrameId(name) for name in self.links}
        self._q_index = {self.model.names[j]: self.model.joints[j].idx_q for j in range(1, self.model.njoints)}
        self._nq = {self.model.names[j]: self.model.joints[j].nq for j in range(1, self.model.njoints)}

    def _q(self, positions: Mapping[str, float]) -> np.ndarray:
        q = self._pin.neutral(self.model)
        for name, value in positions.items():
            index = self._q_index.get(name)
            if index is None or not math.isfinite(float(value)):
                continue
            if self._nq[name] == 2:  # continuous joint: (cos, sin)
                q[index], q[index + 1] = math.cos(value), math.sin(value)
            else:
                q[index] = value
        return q

    def link_poses_in_root(self, positions: Mapping[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every link's (position (3,), rotation (3, 3)) in the root link for joint ``positions``."""
        self._pin.framesForwardKinematics(self.model, self.data, self._q(positions))
        return {name: (self.data.oMf[fid].translation.copy(), self.data.oMf[fid].rotation.copy())
                for name, fid in self._frame.items()}

    def edges(self, base_pose: tuple[float, float, float] | np.ndarray,
              positions: Mapping[str, float]) -> list[Edge]:
        """The whole TF tree: ``odom`` → root link (base pose x [m], y [m], yaw [rad]), then one
        edge per URDF joint (parent link → child link) at joint ``positions`` [rad]."""
        poses = self.link_poses_in_root(positions)
        x, y, yaw = (float(v) for v in base_pose)
        out = [Edge(WORLD_FRAME, self.root_link, (x, y, 0.0), quat_from_yaw(yaw))]
        for _name, _kind, parent, child in self.joints:
            p_parent, r_parent = poses[parent]
            p_child, r_child = poses[child]
            rotation = r_parent.T @ r_child
            translation = r_parent.T @ (p_child - p_parent)
            out.append(Edge(parent, child, tuple(float(v) for v in translation),
                            _quat_from_matrix(rotation)))
        return out

    def link_poses_in_world(self, base_pose: tuple[float, float, float] | np.ndarray,
                            positions: Mapping[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every link's (position, rotation) in ``odom`` for a base pose and joint positions."""
        x, y, yaw = (float(v) for v in base_pose)
        c, s = math.cos(yaw), math.sin(yaw)
        r_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        p_base = np.array([x, y, 0.0])
        return {name: (p_base + r_base @ p, r_base @ r)
                for name, (p, r) in self.link_poses_in_root(positions).items()}

    def footprint(self) -> np.ndarray:
        """The base's outline on the ground, (4, 2) corners in the root link [m]: the xy bounding
        box of every visual of the root link and of the links it carries on non-arm joints."""
        poses = self.link_poses_in_root({})
        carried = {self.root_link} | {child for _n, kind, parent, child in self.joints
                                      if parent == self.root_link and kind == "continuous"}
        points = []
        for visual in self.visuals:
            if visual.link not in carried:
                continue
            p_link, r_link = poses[visual.link]
            r_visual = _matrix_from_quat(visual.quat)
            half = (np.array(visual.size) / 2.0 if visual.kind == "box"
                    else np.array([visual.size[0], visual.size[0], visual.size[-1] / 2.0]))
            for corner in np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T:
                points.append(p_link + r_link @ (np.array(visual.xyz) + r_visual @ (corner * half)))
        pts = np.array(points)[:, :2]
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        return np.array([[x1, y1], [x0, y1], [x0, y0], [x1, y0]])


def _quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix → (x, y, z, w), w >= 0."""
    import pinocchio as pin

    q = pin.Quaternion(np.asarray(r, dtype=float)).coeffs()  # x, y, z, w
    if q[3] < 0:
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _matrix_from_quat(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
