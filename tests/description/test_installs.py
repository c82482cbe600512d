"""The packages build with colcon where `ros2 run` looks, and resources resolve in every install."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "ros_ws" / "src"
PACKAGES = ("mm_description", "mm_coordination", "mm_sim_bridge", "mm_bringup")
BIN = Path(sys.executable).parent


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_"))}
    env.pop("PYTHONPATH", None)
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    workspace = tmp_path_factory.mktemp("ws")
    shutil.copytree(SRC, workspace / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    env = _env(PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}")
    listed = subprocess.run(
        [str(BIN / "colcon"), "list"], cwd=workspace, env=env, capture_output=True, text=True, timeout=120
    )
    for package in PACKAGES:
        assert f"{package}\tsrc/{package}\t(ros.ament_python)" in listed.stdout, listed.stdout + listed.stderr
    build = subprocess.run(
        [str(BIN / "colcon"), "build", "--event-handlers", "console_direct-"],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=600,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return workspace / "install"


def test_colcon_installs_executables_where_ros2_run_looks(colcon_install: Path) -> None:
    expected = {
        "mm_description": ["describe"],
        "mm_coordination": ["spaceball_teleop", "motion_plan", "perceptive_reference",
                            "coordination_controller"],
        "mm_sim_bridge": ["pybullet_sim"],
        "mm_bringup": ["joy_player", "recorder", "mm"],
    }
    for package, executables in expected.items():
        for exe in executables:
            path = colcon_install / package / "lib" / package / exe
            assert path.is_file() and os.access(path, os.X_OK), path
        assert (colcon_install / package / "share" / package / "package.xml").is_file()
        assert (colcon_install / package / "share" / "ament_index" / "resource_index" / "packages"
                / package).is_file()


def test_installed_executable_runs_from_the_sourced_workspace(colcon_install: Path) -> None:
    """`source install/setup.bash; ros2 run mm_description describe --path` without ros2cli."""
    exe = colcon_install / "mm_description" / "lib" / "mm_description" / "describe"
    script = f"source '{colcon_install}/setup.bash' && cd / && '{exe}' --path"
    result = subprocess.run(["bash", "-c", script], env=_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    expected = colcon_install / "mm_description" / "share" / "mm_description" / "urdf" / "mm.urdf"
    assert result.stdout.strip() == str(expected)


def test_plain_pip_install_finds_data_through_the_ament_index(tmp_path: Path) -> None:
    # --ignore-installed: without it pip would uninstall the editable install of this venv.
    prefix = tmp_path / "prefix"
    source = tmp_path / "mm_description"  # a copy: pip would leave build/ in the source tree
    shutil.copytree(SRC / "mm_description", source, ignore=shutil.ignore_patterns("*.egg-info", "build"))
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--ignore-installed",
         "--prefix", str(prefix), str(source)],
        check=True, capture_output=True, timeout=300, cwd=tmp_path,
    )
    site = next(prefix.glob("lib/python3*/site-packages"))
    code = "import mm_description; print(mm_description.__file__); print(mm_description.urdf_path())"
    result = subprocess.run(
        [sys.executable, "-c", code], env=_env(PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(prefix)),
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    module_file, urdf = result.stdout.split()
    assert module_file.startswith(str(site))
    assert urdf == str(prefix / "share" / "mm_description" / "urdf" / "mm.urdf")


def test_editable_install_finds_data_in_the_source_tree() -> None:
    result = subprocess.run(
        [sys.executable, "-c", "import mm_description; print(mm_description.urdf_path())"],
        env=_env(), capture_output=True, text=True, timeout=60, cwd="/",
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(SRC / "mm_description" / "urdf" / "mm.urdf")
