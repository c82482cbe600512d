"""The project launcher: start a graph from its YAML, one process per node (``scripts/mm graph``).

Python API (tests, experiment runner)::

    config = load_graph_config("config/graph_sim.yaml")
    with Graph(config, log_dir=out / "logs") as graph:   # start()
        graph.wait_ready(timeout=30.0)                    # every node visible in the ROS graph
        ...                                               # graph.poll() reports deaths/respawns
    # stop(): SIGINT, wait, SIGTERM, wait, SIGKILL; no orphans

Each node runs as ``python -m MODULE --ros-args -r __node:=NAME -p use_sim_time:=... --params-file
...`` with stdout and stderr in ``LOG_DIR/NAME.log``, in its own process group (so a Ctrl-C in the
terminal reaches the launcher only, which then stops the nodes in reverse order) and with a
parent-death signal (SIGTERM), so a launcher killed with SIGKILL still takes its nodes down.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from mm_bringup.graph_config import (
    GraphConfig,
    GraphConfigError,
    NodeSpec,
    load_graph_config,
    node_command,
    resolve_share_dir,
    write_inline_params,
)

__all__ = ["Graph", "GraphError", "NodeProcess", "add_arguments", "default_config_path", "run"]

_PR_SET_PDEATHSIG = 1
JOY_PLAYER = "joy_player"  # the node that `mm graph --joy none` leaves out


class GraphError(RuntimeError):
    """A graph failed to start, to come up in time, or lost a required node."""


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class NodeProcess:
    """A started node.

    Attributes:
        spec: Its configuration.
        log_path: Its stdout/stderr log file.
        process: The running process (None before start).
        starts: How many times it was started.
        exit_code: The last exit code seen (None while running).
    """

    spec: NodeSpec
    log_path: Path
    process: subprocess.Popen | None = None
    starts: int = 0
    exit_code: int | None = None
    _log: TextIO | None = field(default=None, repr=False)
    _died_at: float | None = field(default=None, repr=False)

    @property
    def pid(self) -> int | None:
        """Process id, or None."""
        return self.process.pid if self.process is not None else None

    def alive(self) -> bool:
        """Whether the process runs."""
        return self.process is not None and self.process.poll() is None

    def log_tail(self, lines: int = 15) -> str:
        """The last lines of its log."""
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])


class Graph:
    """A running graph of node processes.

    Args:
        config: The graph configuration.
        log_dir: Directory for per-node logs and generated parameter files (a new temporary
            directory if None).
        python: Interpreter that runs the nodes (default: the running one).
        env: Extra environment for every node (on top of ``os.environ`` and each node's ``env``).
        verbose: Print status lines on stdout.
    """

    def __init__(self, config: GraphConfig, log_dir: Path | str | None = None, python: str | None = None,
                 env: dict[str, str] | None = None, verbose: bool = False) -> None:
        self.config = config
        self.log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="mm-graph-"))
        self.python = python or sys.executable
        self.env = dict(env or {})
        self.verbose = verbose
        self.nodes: dict[str, NodeProcess] = {}
        self._observer: Any = None
        self._context: Any = None

    # -- life cycle ---------------------------------------------------------------------------
    def start(self) -> Graph:
        """Start every enabled node (does not wait for them to come up).

        Raises:
            GraphError: already started, or a process cannot be spawned.
        """
        if self.nodes:
            raise GraphError(f"graph {self.config.name} is already started")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            for spec in self.config.enabled_nodes:
                entry = NodeProcess(spec, self.log_dir / f"{spec.name}.log")
                self.nodes[spec.name] = entry
                self._spawn(entry)
        except BaseException:
            self.stop()
            raise
        self._say(f"started {len(self.nodes)} node(s); logs in {self.log_dir}")
        return self

    def _spawn(self, entry: NodeProcess) -> None:
        spec = entry.spec
        params_file = write_inline_params(spec, self.log_dir)
        command = node_command(spec, self.python, params_file)
        env = dict(os.environ)
        env.update(self.env)
        env.update(dict(spec.env))
        env.setdefault("PYTHONUNBUFFERED", "1")
        if entry._log is None:
            entry._log = entry.log_path.open("a", encoding="utf-8")
        entry._log.write(f"# {time.strftime('%H:%M:%S')} start {entry.starts + 1}: {' '.join(command)}\n")
        entry._log.flush()
        try:
            entry.process = subprocess.Popen(
                command, stdin=subprocess.DEVNULL, stdout=entry._log, stderr=subprocess.STDOUT, env=env,
                start_new_session=True, preexec_fn=_die_with_parent)
        except OSError as error:
            raise GraphError(f"node {spec.name}: cannot start {command[0]}: {error}") from error
        entry.starts += 1
        entry.exit_code = None
        entry._died_at = None

    def wait_ready(self, timeout: float | None = None) -> float:
        """Wait until every started node is visible in the ROS graph.

        Args:
            timeout: Time allowed [s] (default: the configuration's ``ready_timeout``).

        Returns:
            The time it took [s].

        Raises:
            GraphError: a node died or did not appear in time (names it, with its log's tail).
        """
        timeout = self.config.ready_timeout_s if timeout is None else timeout
        start = time.monotonic()
        pending = set(self.nodes)
        while True:
            for name in sorted(pending):
                entry = self.nodes[name]
                if not entry.alive():
                    code = entry.process.returncode if entry.process is not None else None
                    raise GraphError(f"node {name} exited with code {code} before it came up; "
                                     f"log {entry.log_path}:\n{entry.log_tail()}")
            pending -= self.visible_nodes()
            if not pending:
                break
            if time.monotonic() - start > timeout:
                names = ", ".join(sorted(pending))
                tails = "\n".join(f"--- {n} ({self.nodes[n].log_path}):\n{self.nodes[n].log_tail(5)}"
                                  for n in sorted(pending))
                raise GraphError(f"graph {self.config.name}: node(s) {names} not visible in the ROS graph "
                                 f"after {timeout:.1f} s\n{tails}")
            time.sleep(0.1)
        elapsed = time.monotonic() - start
        listing = ", ".join(f"{n} (pid {e.pid})" for n, e in self.nodes.items())
        self._say(f"up in {elapsed:.1f} s: {listing}")
        return elapsed

    def visible_nodes(self) -> set[str]:
        """Names of graph nodes currently seen in the ROS graph, in their namespace (another robot's
        node of the same name, under another namespace, does not count)."""
        observer = self._observer_node()
        seen = {(namespace.rstrip("/"), name) for name, namespace in observer.get_node_names_and_namespaces()}
        return {name for name, entry in self.nodes.items() if (entry.spec.namespace, name) in seen}

    def _observer_node(self) -> Any:
        if self._observer is None:
            import rclpy
            from rclpy.signals import SignalHandlerOptions

            self._context = rclpy.Context()
            rclpy.init(args=[], context=self._context, signal_handler_options=SignalHandlerOptions.NO)
            self._observer = rclpy.create_node(f"mm_graph_observer_{os.getpid()}_{id(self):x}", context=self._context,
                                               start_parameter_services=False)
        return self._observer

    def poll(self) -> list[str]:
        """Check the processes: respawn those configured so, report deaths.

        Returns:
            Event lines (empty when nothing happened).

        Raises:
            GraphError: a required node died (the others are still running: call :meth:`stop`).
        """
        events: list[str] = []
        now = time.monotonic()
        for name, entry in self.nodes.items():
            if entry.process is None or entry.alive():
                continue
            if entry.exit_code is None:
                entry.exit_code = entry.process.returncode
                entry._died_at = now
                events.append(f"node {name} (pid {entry.pid}) exited with code {entry.exit_code}")
                if entry.spec.required:
                    self._say(events[-1])
                    raise GraphError(f"required node {name} exited with code {entry.exit_code}; "
                                     f"log {entry.log_path}:\n{entry.log_tail()}")
            if entry.spec.respawn and entry._died_at is not None and now - entry._died_at >= entry.spec.respawn_delay_s:
                self._spawn(entry)
                events.append(f"node {name} respawned (pid {entry.pid}, start {entry.starts})")
        for line in events:
            self._say(line)
        return events

    def stop(self, timeout: float | None = None) -> dict[str, int | None]:
        """Stop every node: SIGINT, then SIGTERM, then SIGKILL, ``timeout`` s apart.

        Args:
            timeout: Wait per step [s] (default: the configuration's ``stop_timeout``).

        Returns:
            Exit code per node (negative: killed by that signal).
        """
        timeout = self.config.stop_timeout_s if timeout is None else timeout
        entries = list(reversed(list(self.nodes.values())))
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            running = [e for e in entries if e.alive()]
            if not running:
                break
            for entry in running:
                self._signal(entry, sig)
            deadline = time.monotonic() + timeout
            for entry in running:
                try:
                    entry.process.wait(timeout=max(deadline - time.monotonic(), 0.0))  # type: ignore[union-attr]
                except subprocess.TimeoutExpired:
                    pass
            if sig != signal.SIGINT:
                late = [e.spec.name for e in running]
                self._say(f"sent {signal.Signals(sig).name} to {', '.join(late)}")
        codes: dict[str, int | None] = {}
        for entry in entries:
            if entry.process is not None:
                self._signal_group_leftovers(entry)
                entry.exit_code = entry.process.returncode
            if entry._log is not None:
                entry._log.close()
                entry._log = None
            codes[entry.spec.name] = entry.exit_code
        if self._observer is not None:
            import rclpy

            self._observer.destroy_node()
            rclpy.try_shutdown(context=self._context)
            self._observer = None
        if codes:
            self._say("stopped: " + ", ".join(f"{n} ({c})" for n, c in codes.items()))
        return codes

    @staticmethod
    def _signal(entry: NodeProcess, sig: int) -> None:
        try:
            os.killpg(entry.process.pid, sig)  # type: ignore[union-attr]
        except (ProcessLookupError, PermissionError):
            pass

    @staticmethod
    def _signal_group_leftovers(entry: NodeProcess) -> None:
        """Kill what is left of a node's process group (children it spawned)."""
        try:
            os.killpg(entry.process.pid, signal.SIGKILL)  # type: ignore[union-attr]
        except (ProcessLookupError, PermissionError):
            pass

    def _say(self, text: str) -> None:
        if self.verbose:
            print(f"[mm graph {self.config.name}] {text}", flush=True)

    def __enter__(self) -> Graph:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def default_config_path() -> Path:
    """``config/graph_sim.yaml`` of mm_bringup."""
    return resolve_share_dir("mm_bringup") / "config" / "graph_sim.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm graph``."""
    parser.add_argument("--config", type=Path, default=None, help="graph YAML (default: config/graph_sim.yaml)")
    parser.add_argument("--log-dir", type=Path, default=None, help="per-node logs (default: a new temp dir)")
    parser.add_argument("--ready-timeout", type=float, default=None, help="time allowed to come up [s]")
    parser.add_argument("--namespace", default=None, metavar="NS",
                        help="start every node in namespace NS, e.g. /robot1 (default: the config's, else /)")
    parser.add_argument("--joy", choices=("player", "none"), default="player",
                        help="'player': the graph's Joy player drives it (default); 'none': no Joy player, "
                             "so your spaceball (spacenav_node on spacenav/joy) drives it")
    parser.add_argument("--host", choices=("all", "robot", "operator"), default="all",
                        help="two machines (README, 'Operator station and robot on two machines'): 'operator' "
                             "starts only the --operator-nodes, 'robot' every other node; default 'all'")
    parser.add_argument("--operator-nodes", default="spaceball_teleop", metavar="NAMES",
                        help="comma-separated nodes of the operator station for --host (default "
                             "spaceball_teleop; '' when the station runs only the spaceball driver)")


def apply_options(config: GraphConfig, namespace: str | None, joy: str, host: str = "all",
                  operator_nodes: tuple[str, ...] = ()) -> GraphConfig:
    """The graph as ``mm graph`` starts it: in ``namespace``, with or without the Joy player, and
    on one ``host`` of two (``operator``: only ``operator_nodes``; ``robot``: every other node).

    Raises:
        GraphConfigError: a bad namespace, or an operator node the graph does not have.
    """
    if namespace is not None:
        config = config.with_namespace(namespace)
    if joy == "none" and any(n.name == JOY_PLAYER for n in config.nodes):
        config = config.with_enabled(JOY_PLAYER, False)
    if host != "all":
        from mm_bringup.two_hosts import split_graph

        try:
            operator, robot = split_graph(config, operator_nodes)
        except KeyError as error:
            raise GraphConfigError(f"--operator-nodes: the graph has no node {error}") from error
        config = operator if host == "operator" else robot
    return config


def run(args: argparse.Namespace) -> int:
    """``mm graph``: start, wait until up, supervise until Ctrl-C/SIGTERM; 0 clean, 1 failure, 2 bad config."""
    try:
        operator_nodes = tuple(n for n in getattr(args, "operator_nodes", "").split(",") if n)
        config = apply_options(load_graph_config(args.config or default_config_path()),
                               getattr(args, "namespace", None), getattr(args, "joy", "player"),
                               getattr(args, "host", "all"), operator_nodes)
    except GraphConfigError as error:
        print(f"mm graph: {error}", file=sys.stderr)
        return 2
    stop = {"signal": 0, "ready": False}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = signum
        if not stop["ready"]:
            raise KeyboardInterrupt  # leave wait_ready() at once; `finally` stops the nodes

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    graph = Graph(config, log_dir=args.log_dir, verbose=True)
    code = 0
    try:
        graph.start()
        graph.wait_ready(args.ready_timeout)
        stop["ready"] = True
        print(f"[mm graph {config.name}] running; Ctrl-C stops every node", flush=True)
        if not any(n.name == JOY_PLAYER for n in config.enabled_nodes):
            where = config.nodes[0].namespace + "/spacenav/joy"
            print(f"[mm graph {config.name}] no Joy player: publish sensor_msgs/Joy on {where} (e.g. "
                  "spacenav_node) to drive it; exactly one publisher, or the teleop refuses motion", flush=True)
        while not stop["signal"]:
            graph.poll()
            time.sleep(0.2)
        print(f"[mm graph {config.name}] {signal.Signals(stop['signal']).name}: stopping", flush=True)
    except GraphError as error:
        print(f"mm graph: {error}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        print(f"[mm graph {config.name}] interrupted while starting: stopping", flush=True)
    finally:
        graph.stop()
    return code


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="mm graph", description=__doc__.splitlines()[0])
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
