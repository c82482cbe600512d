"""The loaded mode of ``scripts/mm bench``: the stand-in and the recorder running as in a real run.

A real run is not the controller alone: the PyBullet stand-in steps physics at real time and
publishes the robot's state, and the recorder writes every message to an MCAP bag. :class:`BenchLoad`
starts both beside the benchmarks, so the figures of the loaded mode say what a run leaves to the
coordination nodes. The stand-in runs in the namespace ``/bench_load`` (its ``joint_states`` must
not reach the controller under test, which takes the benchmark's), with the parameters of
``config/graph_sim.yaml``; the recorder records every topic that appears (``--all``): the
stand-in's and the benchmark graph's alike, as a run's recorder records the graph's. The bag goes
to a temporary directory, removed on exit.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from mm_bringup.graph_config import GraphConfig, NodeSpec, load_graph_config
from mm_bringup.launcher import Graph, default_config_path

__all__ = ["LOAD_NAMESPACE", "BenchLoad", "BenchLoadError", "load_graph"]

LOAD_NAMESPACE = "/bench_load"
STAND_IN = "pybullet_sim"


class BenchLoadError(RuntimeError):
    """The load (stand-in or recorder) did not come up, or died during the benchmark."""


def load_graph(bag: Path, config_path: Path | None = None) -> GraphConfig:
    """The load as a graph: the stand-in of the simulated graph (namespaced, wall clock) and the recorder.

    Args:
        bag: Bag directory for the recorder (must not exist).
        config_path: Graph YAML whose stand-in is taken (default: ``config/graph_sim.yaml``).
    """
    sim = load_graph_config(config_path or default_config_path())
    stand_in = dataclasses.replace(sim.node(STAND_IN), namespace=LOAD_NAMESPACE, use_sim_time=False)
    recorder = NodeSpec(name="recorder", package="mm_bringup", executable="recorder", module="mm_bringup.recorder",
                        arguments=("--out", str(bag), "--all"), use_sim_time=False, required=True)
    return GraphConfig(nodes=(stand_in, recorder), name="bench_load", ready_timeout_s=60.0, stop_timeout_s=10.0)


class BenchLoad:
    """Context manager: the load runs inside the ``with`` block; CPU of each process is sampled.

    Raises:
        BenchLoadError: on entry, a process did not come up; :meth:`check` and on exit, one died.
    """

    def __init__(self, settle_s: float = 2.0) -> None:
        """Prepare the load; nothing starts before ``with``.

        Args:
            settle_s: Wait after the processes are visible, before the benchmarks start [s]
                (the stand-in's first steps and the recorder's subscriptions are not steady).
        """
        from mm_bringup.bench_graph import ensure_loopback_env

        ensure_loopback_env()  # the load and the benchmarks in one domain, on loopback
        self.settle_s = settle_s
        self._dir = Path(tempfile.mkdtemp(prefix="mm-bench-load-"))
        self.graph = Graph(load_graph(self._dir / "bag"), log_dir=self._dir / "logs")
        self._processes: dict[str, Any] = {}
        self._cpu_t0 = 0.0

    def __enter__(self) -> BenchLoad:
        import psutil

        from mm_bringup.launcher import GraphError

        try:
            self.graph.start()
            self.graph.wait_ready()
        except GraphError as error:
            self.graph.stop()
            raise BenchLoadError(f"bench load did not come up: {error}") from error
        time.sleep(self.settle_s)
        for name, entry in self.graph.nodes.items():
            process = psutil.Process(entry.pid)
            process.cpu_percent(None)
            self._processes[name] = process
        self._cpu_t0 = time.monotonic()
        return self

    def check(self) -> None:
        """Raise if a load process died (the figures would not be loaded ones)."""
        dead = [name for name, entry in self.graph.nodes.items() if not entry.alive()]
        if dead:
            raise BenchLoadError(f"bench load: {', '.join(dead)} died; logs in {self._dir / 'logs'}")

    def figures(self) -> dict[str, Any]:
        """CPU of each load process since entry [% of one core], and how long the load ran [s]."""
        out: dict[str, Any] = {f"load_{name}_cpu_pct": round(p.cpu_percent(None), 1)
                               for name, p in self._processes.items()}
        out["load_seconds"] = round(time.monotonic() - self._cpu_t0, 1)
        return out

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                self.check()
        finally:
            self.graph.stop()
            shutil.rmtree(self._dir, ignore_errors=True)
