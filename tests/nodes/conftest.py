"""Helpers for node-level tests: start a node as a subprocess on loopback, in this run's domain."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def node_env() -> dict[str, str]:
    """Environment for a child ROS process: loopback discovery and the test run's domain."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["ROS_DOMAIN_ID"] = os.environ["ROS_DOMAIN_ID"]
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture(scope="module")
def start_node(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., subprocess.Popen]]:
    """Factory: ``start_node("mm_coordination.nodes.spaceball_teleop", {"rate_hz": 50.0})``.

    Starts ``python -m MODULE --ros-args -p name:=value ...``; stdout/stderr go to files in
    a per-module temporary directory (read ``proc.log_path`` on failure). Module-scoped, so one
    node can serve a whole test module; every process started is terminated (SIGINT, then SIGKILL
    after 5 s) when the module's tests are done.
    """
    tmp_path = tmp_path_factory.mktemp("nodes")
    procs: list[subprocess.Popen] = []

    def start(module: str, params: dict[str, object] | None = None, extra_args: list[str] | None = None):
        args = [sys.executable, "-m", module, "--ros-args"]
        for name, value in (params or {}).items():
            if isinstance(value, bool):
                text = "true" if value else "false"
            elif isinstance(value, (list, tuple)):
                text = "[" + ",".join(str(v) for v in value) + "]"
            else:
                text = str(value)
            args += ["-p", f"{name}:={text}"]
        args += extra_args or []
        log_path = tmp_path / f"{module.rsplit('.', 1)[-1]}_{len(procs)}.log"
        log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed at teardown
        proc = subprocess.Popen(args, env=node_env(), cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        proc.log_path = log_path  # type: ignore[attr-defined]
        proc.log_file = log  # type: ignore[attr-defined]
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(subprocess.signal.SIGINT)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        proc.log_file.close()  # type: ignore[attr-defined]
