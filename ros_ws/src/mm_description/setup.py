"""ament_python package mm_description: `colcon build` installs executables to lib/mm_description, data to share/mm_description."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mm_description"
DATA_DIRS = ["urdf", "config", "launch"]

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
    install_requires=["setuptools", "pyyaml"],
    zip_safe=True,
    maintainer="mm developers",
    maintainer_email="mm-developers@example.com",
    description=open("package.xml", encoding="utf-8").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "describe = mm_description.describe:main",
        ],
    },
)
