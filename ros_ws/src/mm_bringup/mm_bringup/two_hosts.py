"""Two hosts on one machine: an operator station and a robot in network namespaces, joined by a veth.

Used by the two-host test (tests/safety/test_two_hosts.py) and by ``mm soak --faults`` (link
cuts). Everything it makes lives inside the two namespaces: the addresses (``10.213.0.1/30`` for
the operator, ``10.213.0.2/30`` for the robot) exist only there, and :meth:`TwoHosts.close`
deletes both namespaces (and with them both veth ends), also after a failure.

DDS settings of each side (:meth:`TwoHosts.env`):

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``: multicast discovery on the host's interfaces, which
  inside a namespace are its loopback and the veth, nothing else;
- ``ROS_STATIC_PEERS=<the other host's address>``: unicast discovery of the other host as well
  (what two real machines use with ``LOCALHOST``, see below);
- ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: no shared-memory transport. Two namespaces on one machine
  share ``/dev/shm``, and Fast DDS took some operator/robot pairs for one host and carried their
  data through shared memory, past the cut link (measured: Joy and twists kept arriving at the
  robot while the link was down). ``LOCALHOST`` cannot be used here for that reason: with it the
  RMW always adds the shared-memory transport;
- the run's ``ROS_DOMAIN_ID``, the same on both hosts, and ``FASTRTPS_DEFAULT_PROFILES_FILE`` as on
  loopback (config/fastdds.xml changes only the participant lease and sets no transport).

On two real machines there is no shared memory between them: there ``LOCALHOST`` plus
``ROS_STATIC_PEERS=<the other machine>`` keeps multicast on each machine's loopback and reaches the
other machine by unicast only (README, "Operator station and robot on two machines").

The nodes log ``DISCOVERY NOT LOCALHOST-ONLY: ROS_STATIC_PEERS ...`` at start: a static peer is
a widening of discovery, here the intended one.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import tempfile
from dataclasses import replace
from pathlib import Path

from mm_bringup.graph_config import GraphConfig

__all__ = ["OPERATOR", "ROBOT", "TwoHosts", "TwoHostsError", "namespaces_refused", "split_graph"]

OPERATOR, ROBOT = "operator", "robot"
SIDES = (OPERATOR, ROBOT)
#: Address of each side on the veth (a /30: the two hosts and nothing else).
ADDRESSES = {OPERATOR: "10.213.0.1", ROBOT: "10.213.0.2"}
PREFIX_LEN = 30


class TwoHostsError(RuntimeError):
    """The namespaces could not be made, or a command inside them failed."""


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


def namespaces_refused() -> str | None:
    """Why this machine cannot make network namespaces, or None when it can (tries one and removes it)."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) on this machine"
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"mmprobe{os.getpid()}"
    made = _ip("netns", "add", name)
    if made.returncode != 0:
        return f"`ip netns add` refused: {made.stderr.strip()}"
    try:
        veth = _ip("-n", name, "link", "add", "mmp0", "type", "veth", "peer", "name", "mmp1")
        if veth.returncode != 0:
            return f"veth pairs refused: {veth.stderr.strip()}"
    finally:
        _ip("netns", "delete", name)
    return None


class TwoHosts:
    """Two network namespaces, ``operator`` and ``robot``, joined by a veth pair.

    Args:
        tag: Makes the namespace names unique on the machine (default: this process id).
        domain_id: ``ROS_DOMAIN_ID`` of both sides (default: this process's).
        profiles_file: ``FASTRTPS_DEFAULT_PROFILES_FILE`` of both sides (default: this process's).
        workdir: Where :meth:`python` writes its scripts (default: a temporary directory that
            :meth:`close` removes).
    """

    def __init__(self, tag: str | None = None, domain_id: str | None = None, profiles_file: str | None = None,
                 workdir: Path | None = None) -> None:
        tag = tag or str(os.getpid())
        self.netns = {OPERATOR: f"mm-op-{tag}", ROBOT: f"mm-rb-{tag}"}
        self.device = {OPERATOR: f"mmop{tag}"[:15], ROBOT: f"mmrb{tag}"[:15]}
        self.domain_id = domain_id or os.environ.get("ROS_DOMAIN_ID", "0")
        self.profiles_file = profiles_file or os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")
        self._dir: Path | None = workdir
        self._own_dir = workdir is None
        self.cuts = 0
        self.up = False
        self._batch: subprocess.Popen | None = None

    # -- life cycle ---------------------------------------------------------------------------
    def open(self) -> TwoHosts:
        """Make both namespaces, the veth pair and its addresses; bring the link up.

        Raises:
            TwoHostsError: a step failed (what was made is removed again).
        """
        try:
            for side in SIDES:
                self._run("netns", "add", self.netns[side])
            op, rb = self.device[OPERATOR], self.device[ROBOT]
            self._run("-n", self.netns[OPERATOR], "link", "add", op, "type", "veth", "peer", "name", rb,
                      "netns", self.netns[ROBOT])
            for side in SIDES:
                ns = self.netns[side]
                self._run("-n", ns, "addr", "add", f"{ADDRESSES[side]}/{PREFIX_LEN}", "dev", self.device[side])
                self._run("-n", ns, "link", "set", "lo", "up")
                self._run("-n", ns, "link", "set", self.device[side], "up")
            self.up = True
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Delete both namespaces (their veth ends go with them); never raises."""
        if self._batch is not None:
            if self._batch.stdin is not None:
                self._batch.stdin.close()
            try:
                self._batch.wait(5.0)
            except subprocess.TimeoutExpired:
                self._batch.kill()
            self._batch = None
        for side in SIDES:
            _ip("netns", "delete", self.netns[side])
        if self._dir is not None and self._own_dir:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
        self.up = False

    def __enter__(self) -> TwoHosts:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def exists(self) -> bool:
        """Whether either namespace still exists."""
        listing = _ip("netns", "list").stdout
        return any(line.split()[0] in self.netns.values() for line in listing.splitlines() if line.split())

    # -- the link -----------------------------------------------------------------------------
    def cut(self) -> None:
        """Take the link down (the robot's end: both ends lose carrier); returns once it is down."""
        self._link("down")
        self.up = False
        self.cuts += 1

    def restore(self) -> None:
        """Bring the link up again; returns once it is up."""
        self._link("up")
        self.up = True

    def _link(self, state: str) -> None:
        """``ip link set DEV STATE`` through one ``ip -batch`` process kept running, so that the link
        changes within a scheduling delay of the call, not after a process start (0.1-0.7 s on a
        loaded machine); the ``link show`` after it says when it has been done."""
        device = self.device[ROBOT]
        if self._batch is None or self._batch.poll() is not None:
            self._batch = subprocess.Popen(
                ["stdbuf", "-oL", "ip", "-n", self.netns[ROBOT], "-o", "-force", "-batch", "-"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        assert self._batch.stdin is not None and self._batch.stdout is not None
        self._batch.stdin.write(f"link set dev {device} {state}\nlink show dev {device}\n")
        self._batch.stdin.flush()
        line = self._batch.stdout.readline()
        if f"{device}" not in line or ("UP" in line.split(">")[0]) != (state == "up"):
            raise TwoHostsError(f"ip link set dev {device} {state}: {line.strip() or 'no answer'}")

    # -- processes inside -----------------------------------------------------------------------
    def env(self, side: str) -> dict[str, str]:
        """The DDS environment of ``side`` (see the module's docstring)."""
        peer = ADDRESSES[ROBOT if side == OPERATOR else OPERATOR]
        env = {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
            "ROS_STATIC_PEERS": peer,
            "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
            "ROS_DOMAIN_ID": self.domain_id,
        }
        if self.profiles_file:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = self.profiles_file
        return env

    def command(self, side: str, argv: list[str]) -> list[str]:
        """``argv`` run inside ``side``'s namespace with its DDS environment."""
        env = [f"{k}={v}" for k, v in self.env(side).items()]
        return ["ip", "netns", "exec", self.netns[side], "env", "-u", "ROS_LOCALHOST_ONLY", *env, *argv]

    def python(self, side: str, interpreter: str) -> str:
        """A path that runs ``interpreter`` inside ``side``'s namespace (for ``Graph(python=...)``):
        a small script in ``workdir``."""
        if self._dir is None:
            self._dir = Path(tempfile.mkdtemp(prefix="mm-two-hosts-"))
        path = self._dir / f"python-{side}"
        words = " ".join(_quote(w) for w in self.command(side, [interpreter]))
        path.write_text(f"#!/bin/sh\nexec {words} \"$@\"\n", encoding="utf-8")
        path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        return str(path)

    def _run(self, *args: str) -> None:
        done = _ip(*args)
        if done.returncode != 0:
            raise TwoHostsError(f"ip {' '.join(args)}: {done.stderr.strip()}")


def _quote(word: str) -> str:
    return "'" + word.replace("'", "'\\''") + "'"


def split_graph(config: GraphConfig, operator_nodes: tuple[str, ...]) -> tuple[GraphConfig, GraphConfig]:
    """The graph as two hosts run it: the operator station's nodes, and the robot's (the rest).

    Args:
        config: The whole graph.
        operator_nodes: The nodes that run at the operator station (e.g. ``("spaceball_teleop",)``).

    Returns:
        ``(operator, robot)`` graphs, each with the other's nodes disabled.

    Raises:
        KeyError: a named node is not in the graph.
    """
    for name in operator_nodes:
        config.node(name)
    operator = replace(config, name=f"{config.name}-operator", nodes=tuple(
        replace(n, enabled=n.enabled and n.name in operator_nodes) for n in config.nodes))
    robot = replace(config, name=f"{config.name}-robot", nodes=tuple(
        replace(n, enabled=n.enabled and n.name not in operator_nodes) for n in config.nodes))
    return operator, robot
