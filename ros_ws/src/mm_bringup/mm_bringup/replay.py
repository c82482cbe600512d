"""``scripts/mm replay BAG --out DIR``: a self-contained HTML page that replays one run in 3D.

``DIR/replay.html`` opens in any browser without network: the viewer (three.js, bundled from the
pinned npm package by ``scripts/setup`` into ``tools/js/dist/replay.js``) and the run's data are
inlined. It shows the robot's geometry from the URDF's visual primitives, each link at its
recorded pose (the description's FK through Pinocchio of the bag's joint states and base pose),
the reference path, the EE trail so far, the obstacles the stand-in placed (``/sim/obstacles``)
while they stood, and s*, s_b, s_a over time, with play/pause, a time slider and an orbiting
camera. ``replay.html#t=2.5`` opens it paused at t = 2.5 s.

Exit codes: 0 success, 2 unreadable bag or missing JavaScript tools (run scripts/setup).
"""

from __future__ import annotations

import argparse
import html
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mm_bringup.bagread import BagReadError, read_bag
from mm_bringup.jstools import JsToolsError, replay_bundle
from mm_bringup.robot_geometry import RobotGeometry
from mm_bringup.runlog import RunLog

__all__ = ["REPLAY_FILE", "add_arguments", "replay_data", "run", "write_replay"]

REPLAY_FILE = "replay.html"
OBSTACLES_TOPIC = "/sim/obstacles"


def _rounded(values: np.ndarray, digits: int = 4) -> list:
    """Nested lists with NaN as None (JSON null), rounded to ``digits``."""
    out = np.round(np.asarray(values, dtype=float), digits).tolist()

    def clean(v: Any) -> Any:
        if isinstance(v, list):
            return [clean(x) for x in v]
        return None if v is None or not math.isfinite(v) else v

    return clean(out)


def _obstacles(bag: Path, t_end: float) -> list[dict[str, Any]]:
    """Obstacle boxes with the interval they stood, from the stand-in's latched marker arrays."""
    from rosbags.highlevel import AnyReader

    from mm_bringup.mcapbag import jazzy_typestore

    boxes: list[dict[str, Any]] = []
    standing: dict[str, dict[str, Any]] = {}
    with AnyReader([bag], default_typestore=jazzy_typestore()) as reader:
        wanted = [c for c in reader.connections if c.topic == OBSTACLES_TOPIC]
        if not wanted:  # (rosbags reads every topic for an empty list)
            return []
        for connection, _t, raw in reader.messages(connections=wanted):
            for marker in reader.deserialize(raw, connection.msgtype).markers:
                t = marker.header.stamp.sec + 1e-9 * marker.header.stamp.nanosec
                if marker.action == 0 and marker.ns not in standing:  # ADD
                    p, q, s = marker.pose.position, marker.pose.orientation, marker.scale
                    standing[marker.ns] = {"xyz": [p.x, p.y, p.z], "quat": [q.x, q.y, q.z, q.w],
                                           "size": [s.x, s.y, s.z], "from": t, "to": t_end}
                elif marker.action == 2 and marker.ns in standing:  # DELETE
                    box = standing.pop(marker.ns)
                    box["to"] = t
                    boxes.append(box)
    return boxes + list(standing.values())


def replay_data(log: RunLog, obstacles: list[dict[str, Any]], rate_hz: float = 25.0) -> dict[str, Any]:
    """The page's data: times, every link's pose per time, the paths, obstacles and s*."""
    from mm_description import robot_params

    geometry = RobotGeometry()
    arm_joints = robot_params().arm_joints
    t = np.asarray(log.t, dtype=float)
    keep = [0]
    for k in range(1, t.size):
        if t[k] - t[keep[-1]] >= 1.0 / rate_hz - 1e-9:
            keep.append(k)
    poses = {name: [] for name in geometry.links}
    for k in keep:
        positions = dict(zip(arm_joints, (float(v) for v in log.q_arm[k])))
        for name, (p, r) in geometry.link_poses_in_world(log.base_pose[k], positions).items():
            import pinocchio as pin

            q = pin.Quaternion(r).coeffs()
            poses[name].append([*p, *q])
    ee = np.asarray(log.ee_pose_measured)[:, :3]
    trail, trail_index = [], []
    for k in keep:
        if not trail or np.linalg.norm(ee[k] - trail[-1]) >= 0.002:
            trail.append(ee[k])
        trail_index.append(len(trail) - 1)
    reference = np.asarray(log.ref_pose)[:, :3] if len(log.ref_pose) else np.zeros((0, 3))
    points = np.vstack([reference, ee, np.column_stack([log.base_pose[:, :2], np.zeros(t.size)])])
    lo, hi = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    return {
        "title": f"{log.scenario} / {log.method or '?'}",
        "times": _rounded(t[keep], 3),
        "links": list(geometry.links),
        "poses": [_rounded(np.array(poses[name])) for name in geometry.links],
        "visuals": [{"link": v.link, "kind": v.kind, "size": list(v.size), "xyz": list(v.xyz),
                     "quat": list(v.quat), "rgba": list(v.rgba)} for v in geometry.visuals],
        "reference": _rounded(reference[:: max(1, len(reference) // 2000)]),
        "trail": _rounded(np.array(trail)),
        "trail_index": trail_index,
        "obstacles": obstacles,
        "s_star": _rounded(np.asarray(log.s_star)[keep]),
        "s_b": _rounded(np.asarray(log.s_b)[keep]),
        "s_a": _rounded(np.asarray(log.s_a)[keep]),
        "center": _rounded((lo + hi) / 2.0, 3),
        "extent": float(max(0.5, np.max(hi - lo) / 2.0)),
    }


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>mm replay: {title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; display: flex; flex-direction: column; height: 100vh; }}
header {{ padding: 6px 10px; display: flex; gap: 12px; align-items: center; background: #eee; }}
#time {{ flex: 1; }} #view {{ flex: 1; min-height: 200px; }} #view canvas {{ display: block; width: 100%; height: 100%; }}
#chart {{ width: 100%; height: 140px; border-top: 1px solid #ccc; }}
</style></head>
<body>
<header><strong>{title}</strong><button id="play">pause</button><input id="time" type="range" step="1">
<span id="clock"></span></header>
<div id="view"></div>
<canvas id="chart" width="1200" height="140"></canvas>
<script>window.MM_REPLAY_DATA = {data};</script>
<script>{bundle}</script>
</body></html>
"""


def _inline(text: str) -> str:
    """Text safe inside a <script> element."""
    return text.replace("</", "<\\/")


def write_replay(bag_dir: Path | str, out_dir: Path | str, log: RunLog | None = None) -> Path:
    """Write ``out_dir/replay.html`` for the run recorded in ``bag_dir``.

    Raises:
        BagReadError: the bag cannot be read.
        JsToolsError: the bundled viewer is missing (run scripts/setup).
    """
    bag = Path(bag_dir)
    bundle = replay_bundle()
    log = log if log is not None else read_bag(bag)
    data = replay_data(log, _obstacles(bag, float(log.t[-1])))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    page = _PAGE.format(title=html.escape(data["title"]), data=_inline(json.dumps(data, separators=(",", ":"))),
                        bundle=_inline(bundle))
    path = out / REPLAY_FILE
    path.write_text(page, encoding="utf-8")
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm replay``."""
    parser.add_argument("bag_dir", type=Path, help="rosbag2 directory (MCAP) of one run")
    parser.add_argument("--out", "-o", type=Path, required=True, help="output directory (created)")


def run(args: argparse.Namespace) -> int:
    """``mm replay``: 0 on success, 2 on an unreadable bag or missing tools."""
    try:
        path = write_replay(args.bag_dir, args.out)
    except (BagReadError, JsToolsError) as error:
        print(f"mm replay: {error}", file=sys.stderr)
        return 2
    print(f"mm replay: wrote {path} ({path.stat().st_size // 1024} KiB); open it in a browser")
    return 0
