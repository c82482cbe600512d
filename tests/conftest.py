"""Test-run environment: discovery stays on loopback and each run gets its own ROS domain."""

from __future__ import annotations

import os
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.pop("ROS_STATIC_PEERS", None)
# scripts/test exports a per-run ROS_DOMAIN_ID; a bare `pytest` gets one from the process id.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
os.environ.setdefault("MPLBACKEND", "Agg")
# As scripts/env.sh: a killed node's endpoints leave the graph after 3 s (config/fastdds.xml).
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(
    Path(__file__).resolve().parents[1] / "ros_ws/src/mm_bringup/config/fastdds.xml"))
