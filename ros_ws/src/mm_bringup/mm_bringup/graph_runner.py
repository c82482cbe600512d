"""Run one experiment through the real node graph on the PyBullet stand-in, recorded to a bag.

Order matters for a fair start: the recorder and every node except the stand-in come up first, all
on sim time and therefore idle (no /clock yet); then the stand-in starts, holds sim time at 0 until
every one of them (and the recorder) subscribes to its /clock, and the whole graph starts together
at sim time 0, on the scenario's timeline. The run ends at the scenario's duration in
sim time; the graph is stopped, the bag closed, and the run is scored from the bag alone (the same
code as ``mm analyze``), so a graph run and an analysed real-robot bag are scored identically.
``out/view`` is the bag's copy with ``/tf`` and the robot (:mod:`mm_bringup.bagview`).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml

from mm_bringup.analysis import write_run
from mm_bringup.bagread import read_bag
from mm_bringup.bagview import VIEW_DIR, write_view_bag
from mm_bringup.graph_config import parse_graph_config
from mm_bringup.launcher import Graph, default_config_path
from mm_bringup.runlog import RunLog

SIM_NODE = "pybullet_sim"


class GraphRunError(RuntimeError):
    """The graph run failed (a node died, the clock never advanced, the bag is unusable)."""


@dataclass(frozen=True)
class GraphRun:
    """What to run.

    Attributes:
        scenario: Scenario name (recorded in run.json).
        method: Control method (recorded in run.json).
        duration_s: Sim time to run [s].
        overrides: Extra ROS parameters per node name, merged over the graph configuration's.
        real_time_factor: Stand-in speed (1.0 = hardware-like).
        config_path: Graph configuration (default: config/graph_sim.yaml).
    """

    scenario: str
    method: str
    duration_s: float
    overrides: dict[str, dict[str, Any]]
    real_time_factor: float = 1.0
    config_path: Path | None = None


def _configs(run: GraphRun) -> tuple[Any, Any]:
    """(graph without the stand-in, graph with only the stand-in), parameters merged."""
    source = Path(run.config_path or default_config_path())
    data = yaml.safe_load(source.read_text(encoding="utf-8"))
    nodes = data["graph"]["nodes"]
    known = {n["name"] for n in nodes}
    unknown = sorted(set(run.overrides) - known)
    if unknown:
        raise GraphRunError(f"{source}: no node(s) {unknown} to take parameter overrides")
    for node in nodes:
        node["parameters"] = {**(node.get("parameters") or {}), **run.overrides.get(node["name"], {})}
    rest = parse_graph_config({"graph": {**data["graph"], "nodes": [n for n in nodes if n["name"] != SIM_NODE]}},
                              source)
    # Sim time starts once every node on sim time and the recorder (which records /clock) listen.
    on_sim_time = sum(1 for spec in rest.enabled_nodes if spec.use_sim_time)
    sim_nodes = [n for n in nodes if n["name"] == SIM_NODE]
    for node in sim_nodes:
        node["parameters"]["real_time_factor"] = float(run.real_time_factor)
        # + 2: the recorder runs on sim time (its clock and its recording of /clock)
        node["parameters"].setdefault("start_clock_subscribers", on_sim_time + 2)
    sim = parse_graph_config({"graph": {**data["graph"], "name": "stand-in", "nodes": sim_nodes}}, source)
    return rest, sim


def _wait_for_sim_time(duration_s: float, wall_timeout_s: float, graphs: list[Graph],
                       progress: Callable[[str], None]) -> float:
    """Spin a /clock listener until sim time reaches ``duration_s``; returns the sim time reached."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("mm_experiment_clock", context=context)
    now = {"t": 0.0}

    def on_clock(msg: Clock) -> None:
        now["t"] = msg.clock.sec + 1e-9 * msg.clock.nanosec

    node.create_subscription(Clock, "/clock", on_clock, qos_profile_sensor_data)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    start = time.monotonic()
    last_report = start
    try:
        while now["t"] < duration_s:
            executor.spin_once(timeout_sec=0.1)
            for graph in graphs:
                graph.poll()  # raises GraphError when a required node died
            wall = time.monotonic() - start
            if wall > wall_timeout_s:
                raise GraphRunError(
                    f"sim time reached only {now['t']:.1f} of {duration_s:.1f} s in {wall:.0f} s wall"
                )
            if time.monotonic() - last_report > 5.0:
                last_report = time.monotonic()
                progress(f"sim time {now['t']:5.1f} / {duration_s:.1f} s")
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return now["t"]


def _start_recorder(bag_dir: Path, log_path: Path) -> subprocess.Popen:
    log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed with the process
    return subprocess.Popen(
        # on sim time: receive times and header stamps on one clock
        [sys.executable, "-m", "mm_bringup.recorder", "--out", str(bag_dir), "--use-sim-time"],
        stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ), start_new_session=True,
    )


def _stop_recorder(process: subprocess.Popen, timeout_s: float = 20.0) -> int:
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.terminate()
        return process.wait(timeout=timeout_s)


def run_graph(run: GraphRun, out_dir: Path | str, progress: Callable[[str], None] = print) -> RunLog:
    """Run the graph, record ``out_dir/bag``, score it; returns the run log rebuilt from the bag.

    Raises:
        GraphRunError: ``out_dir/bag`` exists, a node failed, or the clock stalled.
    """
    out = Path(out_dir)
    bag_dir = out / "bag"
    if bag_dir.exists():
        raise GraphRunError(f"{bag_dir} exists: choose a new --out directory (nothing is overwritten)")
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps(
        {"scenario": run.scenario, "method": run.method, "runner": "graph",
         "real_time_factor": run.real_time_factor, "duration_s": run.duration_s}, indent=2))
    graph_rest, graph_sim = _configs(run)
    recorder = _start_recorder(bag_dir, logs / "recorder.log")
    graphs: list[Graph] = []
    try:
        graphs.append(Graph(graph_rest, log_dir=logs).start())
        graphs[0].wait_ready()
        graphs.append(Graph(graph_sim, log_dir=logs).start())
        graphs[1].wait_ready()
        progress(f"graph up ({run.method}); running {run.duration_s:.1f} s of sim time")
        wall_timeout = run.duration_s / max(run.real_time_factor, 0.05) * 4.0 + 60.0
        _wait_for_sim_time(run.duration_s, wall_timeout, graphs, progress)
    finally:
        for graph in reversed(graphs):
            graph.stop()
        code = _stop_recorder(recorder)
    if code != 0:
        raise GraphRunError(f"recorder exited with code {code}; see {logs / 'recorder.log'}")
    log = read_bag(bag_dir, scenario=run.scenario, method=run.method)
    write_run(log, out)
    write_view_bag(bag_dir, out / VIEW_DIR, log)  # the copy that opens in Foxglove with the robot in 3D
    return log
