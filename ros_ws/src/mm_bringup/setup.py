"""ament_python package mm_bringup: `colcon build` installs executables to lib/mm_bringup, data to share/mm_bringup."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mm_bringup"
DATA_DIRS = ["config", "launch", "scenarios"]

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
    install_requires=["setuptools", "numpy", "pyyaml", "mm_description", "mm_coordination", "mm_sim_bridge", "rosbags", "mcap", "matplotlib"],
    zip_safe=True,
    maintainer="mm developers",
    maintainer_email="mm-developers@example.com",
    description=open("package.xml", encoding="utf-8").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "joy_player = mm_bringup.joy_player:main",
            "recorder = mm_bringup.recorder:main",
            "robot_view = mm_bringup.robot_view:main",
            "mm = mm_bringup.cli:main",
        ],
    },
)
