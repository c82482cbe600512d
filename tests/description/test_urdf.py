"""The robot description: valid URDF, consistent inertias, two independent FK implementations agree."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mm_description import robot_params, urdf_path

URDF = urdf_path()
ROOT = ET.parse(URDF).getroot()


def _check_urdf_executable() -> str:
    """check_urdf ships with cmeel-urdfdom (a pin dependency) in the venv's bin directory."""
    candidate = Path(sys.executable).parent / "check_urdf"
    found = str(candidate) if candidate.exists() else shutil.which("check_urdf")
    assert found, "check_urdf not found: is pin installed in this interpreter's environment?"
    return found


def test_check_urdf_accepts_the_description() -> None:
    result = subprocess.run(
        [_check_urdf_executable(), str(URDF)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Successfully Parsed XML" in result.stdout
    assert "root Link: base_link" in result.stdout


def test_check_urdf_rejects_a_broken_file(tmp_path: Path) -> None:
    broken = tmp_path / "broken.urdf"
    broken.write_text(URDF.read_text().replace('<joint name="arm_joint_3"', '<joint name="arm_joint_2"'))
    result = subprocess.run([_check_urdf_executable(), str(broken)], capture_output=True, text=True)
    assert result.returncode != 0


def test_joint_inventory() -> None:
    joints = {j.get("name"): j for j in ROOT.findall("joint")}
    params = robot_params()
    for name in params.wheel_joints:
        assert joints[name].get("type") == "continuous"
        limit = joints[name].find("limit")
        assert float(limit.get("effort")) > 0 and float(limit.get("velocity")) > 0
    for name in params.arm_joints:
        assert joints[name].get("type") == "revolute"
        limit = joints[name].find("limit")
        for key in ("lower", "upper", "effort", "velocity"):
            assert limit.get(key) is not None, f"{name} has no {key} limit"
    link_names = {lk.get("name") for lk in ROOT.findall("link")}
    assert {"base_link", params.arm_base_link, params.ee_link} <= link_names


def test_numbers_match_the_design_notes() -> None:
    """The description's robot (docs/method.md §1, mm_description/README.md): wheelbase 0.5715 m, track 0.6735 m, rho 0.267 m, arm offsets d, limits."""
    params = robot_params()
    assert params.wheelbase_m == pytest.approx(0.5715, abs=1e-4)
    assert params.track_m == pytest.approx(0.6735, abs=2e-4)
    assert params.wheel_radius_m == pytest.approx(0.267)
    assert params.arm_limits.upper == pytest.approx((3.14, 1.97) * 3 + (3.14,))
    assert params.arm_limits.velocity == pytest.approx((2.0,) * 7)
    model = pin.buildModelFromUrdf(str(URDF))
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    base = data.oMf[model.getFrameId(params.arm_base_link)].translation
    tip = data.oMf[model.getFrameId(params.ee_link)].translation
    # Straight arm: the EE sits the sum of the offsets d above the arm base.
    assert tip - base == pytest.approx([0, 0, 0.250 + 0.408 + 0.3165 + 0.1927], abs=1e-9)
    masses = {lk.get("name"): float(lk.find("inertial/mass").get("value")) for lk in ROOT.findall("link")}
    arm_mass = sum(m for n, m in masses.items() if n.startswith("arm_") or n == params.ee_link)
    assert 20.0 <= arm_mass <= 30.0
    assert masses["base_link"] == pytest.approx(90.0)
    assert all(masses[f"{side}_wheel_link"] == pytest.approx(4.0) for side in
               ("front_left", "rear_left", "front_right", "rear_right"))


@pytest.mark.parametrize("link", [lk.get("name") for lk in ROOT.findall("link")])
def test_inertia_is_physically_consistent(link: str) -> None:
    element = ROOT.find(f"link[@name='{link}']/inertial")
    assert element is not None, f"{link} has no inertial"
    assert float(element.find("mass").get("value")) > 0
    i = element.find("inertia").attrib
    tensor = np.array(
        [
            [float(i["ixx"]), float(i["ixy"]), float(i["ixz"])],
            [float(i["ixy"]), float(i["iyy"]), float(i["iyz"])],
            [float(i["ixz"]), float(i["iyz"]), float(i["izz"])],
        ]
    )
    principal = np.linalg.eigvalsh(tensor)
    assert principal.min() > 0, f"{link}: inertia not positive definite"
    a, b, c = principal
    assert a + b >= c - 1e-12 and a + c >= b - 1e-12 and b + c >= a - 1e-12, f"{link}: triangle inequality"


# arm_base_link is a flange inside the deck mount: by design it has no collision body.
@pytest.mark.parametrize(
    "link", [lk.get("name") for lk in ROOT.findall("link") if lk.get("name") != "arm_base_link"]
)
def test_moving_links_have_collision_geometry(link: str) -> None:
    assert ROOT.find(f"link[@name='{link}']/collision/geometry") is not None
