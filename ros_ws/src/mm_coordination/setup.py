"""ament_python package mm_coordination: `colcon build` installs executables to lib/mm_coordination, data to share/mm_coordination."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mm_coordination"
DATA_DIRS = ["config", "launch"]

data_files = [
    ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
    ("share/" + PACKAGE, ["package.xml"]),
]
for folder in DATA_DIRS:
    files = [f for f in glob(folder + "/**/*", recursive=True) if not f.endswith("/") and "." in f]
    by_dir: dict[str, list[str]] = {}
    for f in files:
        by_dir.setdefault(f.rsplit("/", 1)[0], []).append(f)
    data_files += [("share/" + PACKAGE + "/" + d, fs) for d, fs in sorted(by_dir.items())]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=data_files,
    install_requires=["setuptools", "numpy", "pyyaml", "pin", "mm_description"],
    zip_safe=True,
    maintainer="mm developers",
    maintainer_email="mm-developers@example.com",
    description=open("package.xml", encoding="utf-8").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "spaceball_teleop = mm_coordination.nodes.spaceball_teleop:main",
            "motion_plan = mm_coordination.nodes.motion_plan:main",
            "perceptive_reference = mm_coordination.nodes.perceptive_reference:main",
            "coordination_controller = mm_coordination.nodes.coordination_controller:main",
            "arm_command_guard = mm_coordination.nodes.arm_command_guard:main",
        ],
    },
)
