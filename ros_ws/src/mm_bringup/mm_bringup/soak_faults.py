"""Drawn faults for ``mm soak --faults``, and what the bag says about them afterwards.

Every few seconds (drawn uniformly in ``period_s``) one fault, drawn with equal odds:

- ``node_kill``: SIGKILL of a coordination node (drawn among ``KILLABLE``); the launcher respawns it;
- ``stand_in_restart``: SIGKILL of the stand-in; respawned (a new world, sim time from 0);
- ``bad_joy_burst``: a second Joy publisher sends 25 bad messages in 0.25 s (NaN, inf, too few
  axes, beyond range), then leaves;
- ``base_block`` / ``arm_block``: the stand-in's obstacle on the base or the arm for 1-4 s.

Network link cuts are not among them: the soak graph runs on loopback (the two-host link cut is
tested by tests/safety/test_two_hosts.py).

From the bag (receive times: the recorder's wall clock) :func:`fault_figures` reports per fault
kind its count and, for the kinds that must stop the robot (``STOPPING``) and hit it mid-motion,
the time from the fault to a *safe stop* (every base and arm command exactly zero, or none at
all, for ``SAFE_QUIET_S``; ``at_rest`` counts those that found the robot still); and over the whole run the non-finite commands, the *runaways* (a command beyond
the robot's operating caps: base speed, arm joint velocity limits) and the supervisor's invariant
violations (rising edges of ``fault`` in ``/mm/controller/state``, by kind).
"""

from __future__ import annotations

import math
import random
import time
from typing import Any

__all__ = ["FAULT_KINDS", "FaultInjector", "KILLABLE", "STOPPING", "fault_figures"]

FAULT_KINDS = ("node_kill", "stand_in_restart", "bad_joy_burst", "base_block", "arm_block")
KILLABLE = ("spaceball_teleop", "motion_plan", "perceptive_reference", "coordination_controller")
#: Faults after which the robot must come to a safe stop (a teleop or stand-in restart is an
#: operator stop; bad Joy is rejected; a dead controller leaves the stand-in's watchdogs).
STOPPING = ("stand_in_restart", "bad_joy_burst", "node_kill:spaceball_teleop", "node_kill:coordination_controller",
            "node_kill:perceptive_reference")
SAFE_QUIET_S = 0.3  # s of exact zeros (or silence) that count as stopped
SAFE_WITHIN_S = 10.0  # s after the fault: a later stop is none
MOVING_BEFORE_NS = 200_000_000  # a fault counts as mid-motion with a non-zero command this long before it
_BAD_AXES = ([math.nan] * 6, [math.inf, 0.0, 0.0, 0.0, 0.0, 0.0], [0.1, 0.2], [5.0, -5.0, 5.0, -5.0, 5.0, -5.0])


class FaultInjector:
    """Applies drawn faults to a running :class:`~mm_bringup.launcher.Graph` (call :meth:`step` often).

    Args:
        graph: The running graph (killable nodes set to respawn).
        seed: Seed of the draws.
        period_s: (shortest, longest) time between two faults [s, wall].
    """

    def __init__(self, graph: Any, seed: int = 0, period_s: tuple[float, float] = (3.0, 8.0)) -> None:
        self.graph = graph
        self.rng = random.Random(seed)
        self.period_s = period_s
        self.events: list[dict[str, Any]] = []
        self._next = time.monotonic() + self.rng.uniform(*period_s)
        self._unblock: list[tuple[float, str]] = []  # (when, service)
        self._context: Any = None
        self._node: Any = None

    def start(self) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import SetBool

        self._context = rclpy.Context()
        rclpy.init(args=[], context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node("mm_soak_faults", context=self._context, start_parameter_services=False)
        self._clients = {name: self._node.create_client(SetBool, f"/sim/{name}") for name in ("block_base", "block_arm")}

    def stop(self) -> None:
        import rclpy

        if self._node is not None:
            for _, service in self._unblock:
                self._call(service, False)
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)
            self._node = None

    def step(self) -> str | None:
        """Apply the fault that is due (and end blocks that are over); returns its label or None."""
        now = time.monotonic()
        for when, service in list(self._unblock):
            if now >= when:
                self._unblock.remove((when, service))
                self._call(service, False)
        if now < self._next:
            return None
        self._next = now + self.rng.uniform(*self.period_s)
        kind = self.rng.choice(FAULT_KINDS)
        label = kind
        if kind == "node_kill":
            name = self.rng.choice(KILLABLE)
            label = f"node_kill:{name}"
            self._kill(name)
        elif kind == "stand_in_restart":
            self._kill("pybullet_sim")
        elif kind == "bad_joy_burst":
            self._bad_joy()
        else:
            service = "block_base" if kind == "base_block" else "block_arm"
            if any(s == service for _, s in self._unblock):
                label += " (already blocked)"
            elif self._call(service, True):
                self._unblock.append((now + self.rng.uniform(1.0, 4.0), service))
            else:
                label += " (service unavailable)"
        self.events.append({"kind": label, "wall_ns": time.time_ns()})
        return label

    def _kill(self, name: str) -> None:
        entry = self.graph.nodes[name]
        if entry.alive():
            entry.process.kill()

    def _bad_joy(self) -> None:
        from sensor_msgs.msg import Joy

        pub = self._node.create_publisher(Joy, "/spacenav/joy", 10)
        try:
            for k in range(25):
                pub.publish(Joy(axes=list(_BAD_AXES[k % len(_BAD_AXES)]), buttons=[0, 0]))
                time.sleep(0.01)
        finally:
            self._node.destroy_publisher(pub)

    def _call(self, service: str, blocked: bool) -> bool:
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import SetBool

        client = self._clients[service]
        if not client.wait_for_service(timeout_sec=2.0):
            return False
        future = client.call_async(SetBool.Request(data=blocked))
        executor = SingleThreadedExecutor(context=self._context)
        executor.add_node(self._node)
        try:
            executor.spin_until_future_complete(future, timeout_sec=5.0)
        finally:
            executor.remove_node(self._node)
        return bool(future.done() and future.result() is not None and future.result().success)


def safe_stop_after(commands: list[tuple[int, bool]], t_ns: int, quiet_ns: int, within_ns: int) -> float:
    """Seconds from ``t_ns`` to the first stretch of ``quiet_ns`` with every command zero (or none).

    Args:
        commands: (receive time [ns], whether the command is exactly zero), in time order.
        t_ns: The fault [ns].
        quiet_ns: How long the zeros (or the silence) must last [ns].
        within_ns: Give up after this long [ns].

    Returns:
        The time to the safe stop [s], or inf when there was none within ``within_ns``.
    """
    start = t_ns
    for t, zero in commands:
        if t < t_ns:
            continue
        if t - start >= quiet_ns:
            break
        if not zero:
            start = t
        if t - t_ns > within_ns:
            return math.inf
    if start - t_ns > within_ns:
        return math.inf
    return (start - t_ns) * 1e-9


def fault_figures(bag: Any, events: list[dict[str, Any]]) -> dict[str, Any]:
    """Per fault kind: count and time to a safe stop; over the run: non-finite commands, runaways,
    supervisor violations (see the module docstring)."""
    from mm_description import robot_params

    from mm_bringup.bagread import read_messages

    from mm_coordination.nodes.convert import table_from_msg
    from mm_coordination.supervisor import FAULTS

    params = robot_params()
    m = read_messages(bag, ("/cmd_vel", "/arm/joint_velocity_command", "/mm/controller/state"))
    commands: list[tuple[int, bool]] = []
    non_finite = runaways = 0
    for t, msg in m["/cmd_vel"]:
        v, w = msg.linear.x, msg.angular.z
        commands.append((t, v == 0.0 and w == 0.0))
        if not (math.isfinite(v) and math.isfinite(w)):
            non_finite += 1
        elif abs(v) > params.base_max_linear_mps + 1e-6 or abs(w) > params.base_max_angular_radps + 1e-6:
            runaways += 1
    limits = dict(zip(params.arm_joints, params.arm_limits.velocity))
    for t, msg in m["/arm/joint_velocity_command"]:
        velocity = list(msg.velocity)
        commands.append((t, all(q == 0.0 for q in velocity)))
        if not all(math.isfinite(q) for q in velocity):
            non_finite += 1
        elif any(abs(q) > limits.get(name, math.inf) + 1e-6 for name, q in zip(msg.name, velocity)):
            runaways += 1
    commands.sort()
    violations: dict[str, int] = {}
    previous = 0.0
    for _, msg in m["/mm/controller/state"]:
        fields, rows, _ = table_from_msg(msg)
        fault = float(rows[-1][fields.index("fault")])
        if fault > 0.0 and previous == 0.0:
            name = FAULTS[int(fault) - 1] if 1 <= int(fault) <= len(FAULTS) else f"fault {int(fault)}"
            violations[name] = violations.get(name, 0) + 1
        previous = fault
    per_kind: dict[str, dict[str, Any]] = {}
    for event in events:
        row = per_kind.setdefault(event["kind"], {"count": 0, "stop_s": [], "at_rest": 0})
        row["count"] += 1
        if event["kind"] not in STOPPING:
            continue
        t = event["wall_ns"]
        if not any(not zero for tc, zero in commands if t - MOVING_BEFORE_NS <= tc < t):
            row["at_rest"] += 1  # nothing to stop: not timed
            continue
        row["stop_s"].append(safe_stop_after(commands, t, int(SAFE_QUIET_S * 1e9), int(SAFE_WITHIN_S * 1e9)))
    for row in per_kind.values():
        stops = row.pop("stop_s")
        if not row["at_rest"]:
            row.pop("at_rest")
        if stops:
            finite = [s for s in stops if math.isfinite(s)]
            row["time_to_safe_stop_s"] = {
                "median": round(sorted(finite)[len(finite) // 2], 3) if finite else None,
                "max": round(max(finite), 3) if finite else None,
                "never_stopped": len(stops) - len(finite),
            }
    return {"faults": dict(sorted(per_kind.items())), "non_finite_commands": non_finite, "runaways": runaways,
            "supervisor_violations": violations}
