"""Find the description's files in every kind of install, and read the robot parameters.

Three installs must work (see the top-level README): a colcon workspace (files under
``install/<pkg>/share/<pkg>``, found through the ament index), a plain ``pip install`` (setup.py
``data_files`` land in ``<prefix>/share/<pkg>``) and an editable or source checkout (no share
directory at all: the files sit beside the Python package in the source tree).
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import yaml

PACKAGE = "mm_description"


class ResourceNotFoundError(FileNotFoundError):
    """A package's share directory or one of its files could not be found in any install."""


def find_share_dir(package: str, module_file: str) -> Path:
    """Return the share directory of ``package``.

    Args:
        package: ROS package name, e.g. ``"mm_description"``.
        module_file: ``__file__`` of a module inside the package's Python package; its source tree
            is the last place looked at (editable and source installs).

    Raises:
        ResourceNotFoundError: no install of the package has a share directory.
    """
    candidates: list[Path] = []
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            candidates.append(Path(get_package_share_directory(package)))
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass
    except ImportError:
        pass
    candidates.append(Path(sys.prefix) / "share" / package)
    candidates.append(Path(module_file).resolve().parents[1])
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    tried = ", ".join(str(c) for c in candidates)
    raise ResourceNotFoundError(f"package {package!r} has no share directory; looked in: {tried}")


def share_dir() -> Path:
    """The share directory of mm_description in whichever install is active."""
    return find_share_dir(PACKAGE, __file__)


def config_path(name: str = "robot.yaml") -> Path:
    """Path of a file under ``share/mm_description/config``."""
    path = share_dir() / "config" / name
    if not path.is_file():
        raise ResourceNotFoundError(f"no config file {path}")
    return path


def urdf_path() -> Path:
    """Path of the robot's URDF (plain URDF, no xacro)."""
    name = _robot_yaml()["urdf"]
    path = share_dir() / "urdf" / name
    if not path.is_file():
        raise ResourceNotFoundError(f"no URDF file {path}")
    return path


def urdf_text() -> str:
    """The URDF as a string, e.g. for a ``robot_description`` parameter."""
    return urdf_path().read_text(encoding="utf-8")


@dataclass(frozen=True)
class JointLimits:
    """Limits of a set of joints, in joint order.

    Attributes:
        lower: Position lower limits [rad].
        upper: Position upper limits [rad].
        velocity: Velocity limits [rad/s].
        effort: Effort limits [N m].
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


@dataclass(frozen=True)
class RobotParams:
    """Every robot number the code needs, read from the URDF and ``config/robot.yaml``.

    Attributes:
        urdf_path: The URDF these numbers were read from.
        base_link: Base frame name (REP-105 ``base_link``), on the ground at the platform centre.
        arm_base_link: Arm base frame name.
        ee_link: Tool frame name.
        left_wheel_joints: Joint names of the left side (front, rear).
        right_wheel_joints: Joint names of the right side (front, rear).
        arm_joints: The seven arm joint names, base to tip.
        wheel_radius_m: Wheel radius rho [m].
        track_m: Geometric track B, lateral distance between wheel centres [m].
        wheelbase_m: Longitudinal distance between front and rear axles [m].
        slip_factor: chi >= 1, effective track / geometric track.
        arm_mount_xyz: Arm base position in base_link [m].
        arm_mount_rpy: Arm base orientation in base_link, roll-pitch-yaw [rad].
        arm_limits: Arm joint limits.
        wheel_max_radps: Wheel speed limit from the URDF [rad/s].
        base_max_linear_mps: Operating cap on base forward speed [m/s].
        base_max_angular_radps: Operating cap on base yaw rate [rad/s].
        base_max_linear_accel_mps2: Base forward acceleration limit [m/s^2].
        base_max_angular_accel_radps2: Base yaw acceleration limit [rad/s^2].
        arm_max_joint_accel_radps2: Arm joint acceleration limit [rad/s^2].
        arm_home: A non-singular start configuration of the arm [rad].
    """

    urdf_path: Path
    base_link: str
    arm_base_link: str
    ee_link: str
    left_wheel_joints: tuple[str, ...]
    right_wheel_joints: tuple[str, ...]
    arm_joints: tuple[str, ...]
    wheel_radius_m: float
    track_m: float
    wheelbase_m: float
    slip_factor: float
    arm_mount_xyz: tuple[float, float, float]
    arm_mount_rpy: tuple[float, float, float]
    arm_limits: JointLimits
    wheel_max_radps: float
    base_max_linear_mps: float
    base_max_angular_radps: float
    base_max_linear_accel_mps2: float
    base_max_angular_accel_radps2: float
    arm_max_joint_accel_radps2: float
    arm_home: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.slip_factor < 1.0:
            raise ValueError(f"slip_factor must be >= 1, got {self.slip_factor}")
        if len(self.arm_joints) != 7 or len(self.arm_home) != 7:
            raise ValueError("the arm must have 7 joints and a 7-value home configuration")
        for name, value in (("wheel_radius_m", self.wheel_radius_m), ("track_m", self.track_m)):
            if not value > 0.0:
                raise ValueError(f"{name} must be positive, got {value}")

    @property
    def wheel_joints(self) -> tuple[str, ...]:
        """All four wheel joints: left side then right side."""
        return self.left_wheel_joints + self.right_wheel_joints


@lru_cache(maxsize=1)
def _robot_yaml() -> dict:
    with open(config_path("robot.yaml"), encoding="utf-8") as stream:
        return dict(yaml.safe_load(stream)["robot"])


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(v) for v in (text or default).split())


@lru_cache(maxsize=1)
def robot_params() -> RobotParams:
    """Read the robot parameters from the URDF (geometry, limits) and robot.yaml (the rest)."""
    cfg = _robot_yaml()
    path = urdf_path()
    root = ET.parse(path).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {lk.get("name"): lk for lk in root.findall("link")}

    def origin(joint_name: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
        element = joints[joint_name].find("origin")
        if element is None:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        return _floats(element.get("xyz"), "0 0 0"), _floats(element.get("rpy"), "0 0 0")

    left = tuple(cfg["left_wheel_joints"])
    right = tuple(cfg["right_wheel_joints"])
    wheel_xyz = {name: origin(name)[0] for name in left + right}
    left_y = sum(wheel_xyz[n][1] for n in left) / len(left)
    right_y = sum(wheel_xyz[n][1] for n in right) / len(right)
    xs = [xyz[0] for xyz in wheel_xyz.values()]
    first_wheel_link = joints[left[0]].find("child").get("link")
    cylinder = links[first_wheel_link].find("collision/geometry/cylinder")
    wheel_max = min(float(joints[n].find("limit").get("velocity")) for n in left + right)

    arm = tuple(cfg["arm_joints"])
    limits = [joints[n].find("limit") for n in arm]
    arm_limits = JointLimits(
        lower=tuple(float(lim.get("lower")) for lim in limits),
        upper=tuple(float(lim.get("upper")) for lim in limits),
        velocity=tuple(float(lim.get("velocity")) for lim in limits),
        effort=tuple(float(lim.get("effort")) for lim in limits),
    )
    mount = next(
        j
        for j in joints.values()
        if j.find("child").get("link") == cfg["arm_base_link"]
    )
    mount_xyz, mount_rpy = origin(mount.get("name"))
    return RobotParams(
        urdf_path=path,
        base_link=cfg["base_link"],
        arm_base_link=cfg["arm_base_link"],
        ee_link=cfg["ee_link"],
        left_wheel_joints=left,
        right_wheel_joints=right,
        arm_joints=arm,
        wheel_radius_m=float(cylinder.get("radius")),
        track_m=left_y - right_y,
        wheelbase_m=max(xs) - min(xs),
        slip_factor=float(cfg["slip_factor"]),
        arm_mount_xyz=(mount_xyz[0], mount_xyz[1], mount_xyz[2]),
        arm_mount_rpy=(mount_rpy[0], mount_rpy[1], mount_rpy[2]),
        arm_limits=arm_limits,
        wheel_max_radps=wheel_max,
        base_max_linear_mps=float(cfg["base_max_linear_mps"]),
        base_max_angular_radps=float(cfg["base_max_angular_radps"]),
        base_max_linear_accel_mps2=float(cfg["base_max_linear_accel_mps2"]),
        base_max_angular_accel_radps2=float(cfg["base_max_angular_accel_radps2"]),
        arm_max_joint_accel_radps2=float(cfg["arm_max_joint_accel_radps2"]),
        arm_home=tuple(float(v) for v in cfg["arm_home"]),
    )
