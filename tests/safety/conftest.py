"""Fixtures of the safety tests: child node processes on loopback and an in-test probe node.

Every child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the run's ``ROS_DOMAIN_ID``
(tests/conftest.py); extra environment can be added per process (case 23 adds settings that are
reported but do not widen discovery: ``ROS_LOCALHOST_ONLY=1`` and a loopback static peer).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


def node_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a child ROS process: loopback discovery, this run's domain, ``extra`` on top."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["ROS_DOMAIN_ID"] = os.environ["ROS_DOMAIN_ID"]
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra or {})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    return env


class NodeProc:
    """A node started as ``python -m MODULE --ros-args -p k:=v ...`` with its output in a log file."""

    def __init__(self, module: str, params: dict[str, object], log_path: Path,
                 env: dict[str, str] | None = None) -> None:
        args = [sys.executable, "-m", module, "--ros-args"]
        for name, value in params.items():
            text = ("true" if value else "false") if isinstance(value, bool) else str(value)
            if isinstance(value, (list, tuple)):
                text = "[" + ",".join(str(v) for v in value) + "]"
            args += ["-p", f"{name}:={text}"]
        self.log_path = log_path
        self._log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(args, env=node_env(env), cwd=ROOT, stdout=self._log,
                                     stderr=subprocess.STDOUT)

    def log(self) -> str:
        """The node's output so far."""
        self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        """SIGINT, then SIGKILL after 5 s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._log.close()


@pytest.fixture(scope="module")
def start_proc(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., NodeProc]]:
    """Factory ``start_proc(module, params, env=None)``; every process is stopped after the module."""
    directory = tmp_path_factory.mktemp("safety_nodes")
    procs: list[NodeProc] = []

    def start(module: str, params: dict[str, object] | None = None, env: dict[str, str] | None = None) -> NodeProc:
        proc = NodeProc(module, params or {}, directory / f"{module.rsplit('.', 1)[-1]}_{len(procs)}.log", env)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        proc.stop()


class Probe:
    """The test's own rclpy node, in its own context, with a spin-until helper."""

    def __init__(self, name: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node(name, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], bool], timeout_s: float = 20.0,
                   every: Callable[[], None] | None = None, period_s: float = 0.01) -> bool:
        """Spin (calling ``every`` each ``period_s`` of wall time) until ``condition`` or timeout."""
        deadline = time.monotonic() + timeout_s
        next_call = time.monotonic()
        while time.monotonic() < deadline:
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call += period_s
            self.executor.spin_once(timeout_sec=0.002)
            if condition():
                return True
        return False

    def spin_for(self, seconds: float, every: Callable[[], None] | None = None, period_s: float = 0.01) -> None:
        self.spin_until(lambda: False, seconds, every, period_s)

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def sent_wall_s(info: Any) -> float:
    """When a message was published (its DDS source timestamp, wall) [s]; NaN where none. A probe
    under load hears of messages late: tests that time what a node did read this, not receive time."""
    try:
        return int(info["source_timestamp"]) * 1e-9
    except (KeyError, TypeError, ValueError):
        return math.nan


def status_values(msg: Any) -> dict[str, str]:
    """Key/values of the first status of a DiagnosticArray, plus ``_message`` and ``_level``."""
    status = msg.status[0]
    values = {kv.key: kv.value for kv in status.values}
    values["_message"] = status.message
    values["_level"] = str(int.from_bytes(status.level, "little") if isinstance(status.level, bytes)
                           else int(status.level))
    return values
