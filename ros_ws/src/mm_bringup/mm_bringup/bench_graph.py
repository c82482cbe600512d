"""Graph benchmark: ``/joint_states`` → arm command latency and missed cycles across processes.

The real ``coordination_controller`` runs as a subprocess (``trigger: state``, wall clock, i.e.
``use_sim_time: false``); this process plays the robot and the rest of the graph over DDS on
loopback: it publishes a small valid plan on ``/mm/plan`` (made by ``PlanGenerator``, sent with
``plan_chunk_msg``, transient-local), ``/mm/perceptive_reference`` (latched, re-sent at 20 Hz with
a fresh stamp so that s* never goes stale), ``/odom`` at 100 Hz and ``/joint_states`` at 250 Hz
(sensor-data QoS for both, as the node subscribes), and receives ``/arm/joint_velocity_command``
and ``/mm/ee_pose_measured`` (reliable, as published).

Matching a command to the state it was computed from (echo, not sequence)
    ``/joint_states`` is best effort, so a lost sample would shift a sequence count. Instead
    every state carries a unique arm configuration: ``arm_joint_1`` is offset by
    ``(k mod N - N/2) * step`` from home for the k-th state. In the cycle that state triggers,
    the controller publishes the arm command and then ``/mm/ee_pose_measured``, the forward
    kinematics of that measured state, both stamped with the *same* node-clock time ``now``
    taken at the start of the cycle. The benchmark precomputes the N EE positions with the same
    model (the base pose in ``/odom`` is held constant), so a measured pose identifies
    ``k mod N`` (nearest neighbour, tolerance far below the spacing), and its stamp identifies
    the arm command of the same cycle. Among the states with that residue the one sent last
    before the controller's stamp is the source (unambiguous while latency < N periods = 4 s at
    N = 1000). Latency = receive time of the arm command in this process − time just before
    ``publish()`` of the state (both ``CLOCK_REALTIME``, one host). Since the controller stamps
    with the same clock, the latency splits into "state → controller cycle start" and
    "cycle start → command received back".

Missed cycles
    ``graph_missed_cycles_pct``: states sent in the measurement window for which no arm command
    came back (lost by DDS, skipped or never answered). ``graph_late_cycles_pct`` in addition
    counts answers that arrived more than one period (4 ms) after the state was sent.

Send side
    One sender thread keeps absolute deadlines (``t0 + k / rate``) and sleeps to each one; its
    lateness is reported as send jitter. The receive side spins a separate executor thread. This
    process's own garbage collector is disabled during the measurement window (it is the
    instrument, not the system under test); the controller runs unmodified.

The floor (``peer="echo"``)
    The same sender, receiver and window with :mod:`mm_bringup.bench_echo` in the controller's
    place: a bare rclpy node that answers each state with one cycle's messages (same types, sizes,
    order and QoS), computing nothing, and stamps its arm command with the state's stamp (matched
    directly). ``run`` alternates rounds of the floor and the controller and pools each; the ratios
    ``graph_latency_ratio_p50`` / ``_p99`` (controller / floor) are what the controller adds over
    what rclpy and DDS cost on this machine in that minute, which absolute figures cannot say on a
    shared machine.

``run(quick)`` is what ``scripts/mm bench --json`` calls; ``python -m mm_bringup.bench_graph
--help`` offers the diagnosis variants (controller with GC disabled, other executor, rate).
Nothing here asserts on time.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BenchGraphConfig", "BenchGraphError", "measure", "measure_with_samples", "pooled", "run", "with_floor"]

CONTROLLER_MODULE = "mm_coordination.nodes.coordination_controller"
ECHO_MODULE = "mm_bringup.bench_echo"
PEERS = ("controller", "echo")
ARM_COMMAND_TOPIC = "/arm/joint_velocity_command"
MEASURED_POSE_TOPIC = "/mm/ee_pose_measured"


class BenchGraphError(RuntimeError):
    """The graph benchmark could not run (controller died or never became ready)."""


@dataclass(frozen=True)
class BenchGraphConfig:
    """Settings of one graph benchmark run.

    Attributes:
        duration_s: Measurement window [s] (after the warm-up).
        warmup_s: States sent before the window opens [s] (not counted).
        state_rate_hz: ``/joint_states`` rate [Hz].
        odom_rate_hz: ``/odom`` rate [Hz].
        reference_rate_hz: Re-send rate of the perceptive reference [Hz].
        n_unique: Distinct arm configurations cycled through (echo identity modulo N) [-].
        q_step_rad: Offset of ``arm_joint_1`` between consecutive configurations [rad].
        method: Controller ``method`` parameter.
        controller_gc: False: run the controller with Python's garbage collector disabled
            (diagnosis only; the node itself is unchanged).
        executor: Executor of the receive side: ``single`` or ``events`` (rclpy experimental).
        ready_timeout_s: Time allowed for the controller to come up with the plan [s].
        peer: What answers the states: ``controller`` (the system under test) or ``echo`` (the
            floor, :mod:`mm_bringup.bench_echo`).
    """

    duration_s: float = 10.0
    warmup_s: float = 2.0
    state_rate_hz: float = 250.0
    odom_rate_hz: float = 100.0
    reference_rate_hz: float = 20.0
    n_unique: int = 1000
    q_step_rad: float = 1e-4
    method: str = "perceptive"
    controller_gc: bool = True
    executor: str = "single"
    ready_timeout_s: float = 30.0
    peer: str = "controller"

    def __post_init__(self) -> None:
        for name in ("duration_s", "state_rate_hz", "odom_rate_hz", "reference_rate_hz", "q_step_rad",
                     "ready_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise BenchGraphError(f"bench_graph: {name} = {value} must be > 0")
        if not (math.isfinite(self.warmup_s) and self.warmup_s >= 0.0):
            raise BenchGraphError(f"bench_graph: warmup_s = {self.warmup_s} must be >= 0 s")
        if self.n_unique < 10:
            raise BenchGraphError(f"bench_graph: n_unique = {self.n_unique} must be >= 10")
        if self.executor not in ("single", "events"):
            raise BenchGraphError(f"bench_graph: executor {self.executor!r} must be 'single' or 'events'")
        if self.peer not in PEERS:
            raise BenchGraphError(f"bench_graph: peer {self.peer!r} must be one of {PEERS}")


@dataclass
class _Log:
    """What the threads record (appends only; read after the threads stopped)."""

    state_send_ns: list[int] = field(default_factory=list)  # k -> time just before publish()
    state_stamp_ns: list[int] = field(default_factory=list)  # k -> the state's header stamp
    state_deadline_ns: list[int] = field(default_factory=list)
    arm: dict[int, int] = field(default_factory=dict)  # controller stamp [ns] -> receive time [ns]
    arm_nonzero: dict[int, bool] = field(default_factory=dict)
    poses: list[tuple[int, float, float, float]] = field(default_factory=list)  # stamp, x, y, z
    status: dict[str, str] = field(default_factory=dict)


# ------------------------------------------------------------------------------------ helpers
def ros_env() -> dict[str, str]:
    """Environment for the controller: loopback discovery and this process's domain."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ensure_loopback_env() -> None:
    """Make this process's own DDS stay on loopback, in a domain of its own if none is set."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))


def _percentile_ms(values_ns: np.ndarray, q: float) -> float:
    return float(np.percentile(values_ns, q) * 1e-6) if values_ns.size else math.nan


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _make_plan() -> tuple[Any, Any, list[Any]]:
    """A 2 s plan along world y (0.05 m/s) from home, as wire chunks of 100 rows."""
    from mm_coordination.model import WholeBodyModel
    from mm_coordination.nodes.plan_wire import plan_chunk_msg
    from mm_coordination.plan import PlanGenerator

    model = WholeBodyModel()
    generator = PlanGenerator(model)
    twist = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])  # m/s, rad/s
    for _ in range(200):
        generator.push(twist, 0.01)  # s
        generator.set_progress(generator.plan.s_end)
    plan = generator.plan
    chunks = [plan_chunk_msg(plan, start, min(start + 100, len(plan))) for start in range(0, len(plan), 100)]
    return model, plan, chunks


def _arm_configurations(model: Any, n: int, step_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, 7) arm configurations around home and their (n, 3) EE positions with the base at 0."""
    home = np.asarray(model.params.arm_home, dtype=float)
    q = np.repeat(home[None, :], n, axis=0)
    q[:, 0] += (np.arange(n) - n // 2) * step_rad
    base = np.zeros(3)
    positions = np.array([model.ee_pose_in_world(base, qk).translation for qk in q])
    return q, positions


def _controller_command(config: BenchGraphConfig) -> list[str]:
    if config.peer == "echo":
        return [sys.executable, "-m", ECHO_MODULE, "--ros-args"]
    ros_args = ["--ros-args", "-p", "trigger:=state", "-p", "use_sim_time:=false",
                "-p", f"method:={config.method}"]
    if config.controller_gc:
        return [sys.executable, "-m", CONTROLLER_MODULE, *ros_args]
    code = ("import gc, runpy, sys; gc.disable(); sys.argv = ['coordination_controller'] + sys.argv[1:]; "
            f"runpy.run_module('{CONTROLLER_MODULE}', run_name='__main__')")
    return [sys.executable, "-c", code, *ros_args]


def _stop_process(proc: subprocess.Popen) -> int | None:
    """SIGINT, then SIGTERM, then SIGKILL, 5 s apart; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            break
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            continue
    return proc.poll()


def _match_controller(log: _Log, send: np.ndarray, ee_table: np.ndarray, tolerance_m: float,
                      n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Each state's arm command by the echo of its configuration (see the module docstring).

    Returns:
        (k -> receive time [ns] or -1, k -> controller stamp [ns] or -1, unidentified echoes).
    """
    answered = np.full(send.size, -1, dtype=np.int64)
    stamp_of = np.full(send.size, -1, dtype=np.int64)
    unidentified = 0
    for stamp, x, y, z in log.poses:
        distance = np.linalg.norm(ee_table - np.array([x, y, z]), axis=1)
        r = int(np.argmin(distance))
        if distance[r] > tolerance_m or stamp not in log.arm:
            unidentified += 1
            continue
        candidates = np.arange(r, send.size, n)
        candidates = candidates[send[candidates] <= stamp]
        if candidates.size == 0:
            unidentified += 1
            continue
        k = int(candidates[-1])
        if answered[k] < 0:
            answered[k] = log.arm[stamp]
            stamp_of[k] = stamp
    return answered, stamp_of, unidentified


def _match_echo(log: _Log, n_sent: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Each state's answer from the echo peer, which stamps it with the state's own stamp.

    Returns:
        (k -> receive time [ns] or -1, k -> the state's stamp [ns] or -1, answers matching no state).
    """
    answered = np.full(n_sent, -1, dtype=np.int64)
    stamp_of = np.full(n_sent, -1, dtype=np.int64)
    k_of = {stamp: k for k, stamp in enumerate(log.state_stamp_ns[:n_sent])}
    unidentified = 0
    for stamp, received in log.arm.items():
        k = k_of.get(stamp)
        if k is None:
            unidentified += 1
            continue
        answered[k] = received
        stamp_of[k] = stamp
    return answered, stamp_of, unidentified


# ------------------------------------------------------------------------------------ measure
def measure(config: BenchGraphConfig) -> dict[str, Any]:
    """Run the controller (or echo) subprocess and the benchmark graph; returns the figures.

    Raises:
        BenchGraphError: the controller died or did not come up with the plan in time.
    """
    return measure_with_samples(config)[0]


def measure_with_samples(config: BenchGraphConfig) -> tuple[dict[str, Any], np.ndarray]:
    """:func:`measure`, and the window's latencies [ns] (one per answered state), for pooling rounds.

    Raises:
        BenchGraphError: the controller died or did not come up with the plan in time.
    """
    import psutil

    ensure_loopback_env()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from mm_coordination.nodes.convert import s_to_stamp, table_msg
    from mm_coordination.nodes.perceptive_reference import REFERENCE_FIELDS, REFERENCE_TOPIC
    from mm_coordination.nodes.plan_wire import LATCHED_QOS, PLAN_QOS, PLAN_TOPIC, plan_id
    from mm_coordination.perceptive import REASONS

    model, plan, chunks = _make_plan()
    q_table, ee_table = _arm_configurations(model, config.n_unique, config.q_step_rad)
    spacing = float(np.min(np.linalg.norm(np.diff(ee_table, axis=0), axis=1)))
    tolerance_m = spacing / 100.0
    arm_joints = list(model.params.arm_joints)
    joint_names = list(model.params.wheel_joints) + arm_joints
    n_wheels = len(joint_names) - len(arm_joints)

    log_dir = Path(tempfile.mkdtemp(prefix="mm-bench-graph-"))
    log_path = log_dir / "coordination_controller.log"
    log_file = log_path.open("w", encoding="utf-8")
    proc = subprocess.Popen(_controller_command(config), stdin=subprocess.DEVNULL, stdout=log_file,
                            stderr=subprocess.STDOUT, env=ros_env(), start_new_session=True)
    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"mm_bench_graph_{os.getpid()}", context=context, start_parameter_services=False)
    log = _Log()
    stop_spin = threading.Event()
    stop_send = threading.Event()
    lock = threading.Lock()

    def on_arm(msg: JointState) -> None:
        t = time.time_ns()
        stamp = _stamp_ns(msg.header.stamp)
        log.arm[stamp] = t
        log.arm_nonzero[stamp] = any(v != 0.0 for v in msg.velocity)

    def on_pose(msg: PoseStamped) -> None:
        p = msg.pose.position
        log.poses.append((_stamp_ns(msg.header.stamp), p.x, p.y, p.z))

    def on_status(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "mm/coordination_controller":
                log.status = {kv.key: kv.value for kv in status.values}
                log.status["message"] = status.message

    out_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, ARM_COMMAND_TOPIC, on_arm, out_qos)
    node.create_subscription(PoseStamped, MEASURED_POSE_TOPIC, on_pose, out_qos)
    node.create_subscription(DiagnosticArray, "/mm/status", on_status, 10)
    pub_joints = node.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
    pub_odom = node.create_publisher(Odometry, "/odom", qos_profile_sensor_data)
    pub_plan = node.create_publisher(Float64MultiArray, PLAN_TOPIC, PLAN_QOS)
    pub_ref = node.create_publisher(Float64MultiArray, REFERENCE_TOPIC, LATCHED_QOS)
    for chunk in chunks:
        pub_plan.publish(chunk)
    plan_rows = len(plan)

    if config.executor == "events":
        from rclpy.experimental import EventsExecutor

        executor: Any = EventsExecutor(context=context)
    else:
        executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin() -> None:
        while not stop_spin.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, name="bench-graph-spin", daemon=True)
    spinner.start()

    joints = JointState()
    joints.name = joint_names
    joints.velocity = [0.0] * len(joint_names)
    odom = Odometry()
    odom.header.frame_id = "odom"
    odom.child_frame_id = "base_link"
    odom.pose.pose.orientation.w = 1.0
    reason_tracking = float(REASONS.index("tracking"))
    s_end = plan.s_end
    plan_t0 = plan_id(plan)

    def send_reference(now_s: float) -> None:
        row = np.array([[now_s, 0.0, 0.0, 0.0, s_end, reason_tracking, plan_t0]])
        pub_ref.publish(table_msg(REFERENCE_FIELDS, row))

    def send_odom(now_s: float) -> None:
        s_to_stamp(now_s, odom.header.stamp)
        pub_odom.publish(odom)

    def sender() -> None:
        period_ns = int(round(1e9 / config.state_rate_hz))
        odom_ns = int(round(1e9 / config.odom_rate_hz))
        ref_ns = int(round(1e9 / config.reference_rate_hz))
        t0 = time.time_ns() + 20_000_000
        k = 0
        next_odom, next_ref = t0, t0
        while not stop_send.is_set():
            deadline = t0 + k * period_ns
            wait = (deadline - time.time_ns()) * 1e-9
            if wait > 0.0:
                time.sleep(wait)
            now = time.time_ns()
            if now >= next_ref:
                send_reference(now * 1e-9)
                next_ref += ref_ns
            if now >= next_odom:
                send_odom(now * 1e-9)
                next_odom += odom_ns
            joints.position = [0.0] * n_wheels + q_table[k % config.n_unique].tolist()
            s_to_stamp(now * 1e-9, joints.header.stamp)
            stamp = _stamp_ns(joints.header.stamp)
            sent = time.time_ns()
            pub_joints.publish(joints)
            with lock:
                log.state_deadline_ns.append(deadline)
                log.state_send_ns.append(sent)
                log.state_stamp_ns.append(stamp)
            k += 1

    cpu: dict[str, float] = {}
    loads: list[tuple[float, float, float]] = [os.getloadavg()]
    sender_thread = threading.Thread(target=sender, name="bench-graph-send", daemon=True)
    try:
        deadline = time.monotonic() + config.ready_timeout_s
        # Ready: the controller sees our topics, and reports the whole plan in its status.
        while True:
            if proc.poll() is not None:
                raise BenchGraphError(f"{config.peer} exited with code {proc.returncode}; "
                                      f"log {log_path}:\n{_tail(log_path)}")
            if config.peer == "echo":  # a recorder may subscribe too: look for the echo's own subscription
                echo_listens = any(info.node_name == "bench_echo"
                                   for info in node.get_subscriptions_info_by_topic("/joint_states"))
                if node.count_publishers(ARM_COMMAND_TOPIC) >= 1 and echo_listens:
                    break
            elif (node.count_publishers(ARM_COMMAND_TOPIC) >= 1 and node.count_subscribers("/joint_states") >= 1
                    and log.status.get("plan_samples") == str(plan_rows)):
                break
            if time.monotonic() > deadline:
                raise BenchGraphError(f"{config.peer} not ready after {config.ready_timeout_s:.0f} s "
                                      f"(status {log.status}); log {log_path}:\n{_tail(log_path)}")
            time.sleep(0.1)
        sender_thread.start()
        time.sleep(config.warmup_s)
        controller = psutil.Process(proc.pid)
        me = psutil.Process()
        gc.collect()
        gc.disable()
        with lock:
            k_start = len(log.state_send_ns)
        controller.cpu_percent(None)
        me.cpu_percent(None)
        psutil.cpu_percent(None)
        cpu_t0 = time.monotonic()
        time.sleep(config.duration_s)
        with lock:
            k_stop = len(log.state_send_ns)
        cpu["controller"] = controller.cpu_percent(None)
        cpu["bench"] = me.cpu_percent(None)
        cpu["host"] = psutil.cpu_percent(None)
        window_s = time.monotonic() - cpu_t0
        loads.append(os.getloadavg())
        time.sleep(0.5)  # answers to the last states of the window
        stop_send.set()
        sender_thread.join(timeout=2.0)
        time.sleep(0.1)
        status = dict(log.status)
    finally:
        gc.enable()
        stop_send.set()
        stop_spin.set()
        spinner.join(timeout=2.0)
        exit_code = _stop_process(proc)
        log_file.close()
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    # ---------------------------------------------------------------------------- analysis
    send = np.asarray(log.state_send_ns, dtype=np.int64)
    jitter = send[k_start:k_stop] - np.asarray(log.state_deadline_ns[k_start:k_stop], dtype=np.int64)
    if config.peer == "echo":
        answered, stamp_of, unidentified = _match_echo(log, send.size)
    else:
        answered, stamp_of, unidentified = _match_controller(log, send, ee_table, tolerance_m, config.n_unique)
    window = np.arange(k_start, k_stop)
    got = window[answered[window] >= 0]
    latency = answered[got] - send[got]
    to_controller = stamp_of[got] - send[got]
    back = answered[got] - stamp_of[got]
    period_ns = 1e9 / config.state_rate_hz
    sent_count = int(window.size)
    missed = sent_count - int(got.size)
    late = missed + int(np.count_nonzero(latency > period_ns))
    window_stamps = set(int(s) for s in stamp_of[got])
    nonzero = sum(1 for s in window_stamps if log.arm_nonzero.get(s, False))
    figures = {
        "graph_latency_ms_p50": _percentile_ms(latency, 50),
        "graph_latency_ms_p99": _percentile_ms(latency, 99),
        "graph_latency_ms_max": float(latency.max() * 1e-6) if latency.size else math.nan,
        "graph_state_to_cycle_ms_p50": _percentile_ms(to_controller, 50),
        "graph_state_to_cycle_ms_p99": _percentile_ms(to_controller, 99),
        "graph_cycle_to_received_ms_p50": _percentile_ms(back, 50),
        "graph_cycle_to_received_ms_p99": _percentile_ms(back, 99),
        "graph_missed_cycles_pct": 100.0 * missed / sent_count if sent_count else math.nan,
        "graph_late_cycles_pct": 100.0 * late / sent_count if sent_count else math.nan,
        "graph_states_sent": sent_count,
        "graph_missed_cycles": missed,
        "graph_late_cycles": late,
        "graph_commands_matched": int(got.size),
        "graph_nonzero_commands_pct": 100.0 * nonzero / len(window_stamps) if window_stamps else math.nan,
        "graph_unidentified_echoes": unidentified,
        "graph_state_rate_hz": sent_count / window_s if window_s > 0 else math.nan,
        "graph_window_s": round(window_s, 3),
        "graph_send_jitter_ms_p50": _percentile_ms(jitter, 50),
        "graph_send_jitter_ms_p99": _percentile_ms(jitter, 99),
        "graph_send_jitter_ms_max": float(jitter.max() * 1e-6) if jitter.size else math.nan,
        "graph_controller_cpu_pct": cpu.get("controller", math.nan),
        "graph_bench_cpu_pct": cpu.get("bench", math.nan),
        "graph_host_cpu_pct": cpu.get("host", math.nan),
        "graph_host_cores": psutil.cpu_count(),
        "graph_load_1min": round((loads[0][0] + loads[-1][0]) / 2.0, 2),
        "graph_controller_status": status.get("status", status.get("message", "")),
        "graph_controller_exit_code": exit_code,
        "graph_controller_gc": config.controller_gc,
        "graph_executor": config.executor,
        "graph_peer": config.peer,
    }
    return figures, latency


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


FLOOR_KEYS = ("graph_latency_ms_p50", "graph_latency_ms_p99", "graph_latency_ms_max", "graph_missed_cycles_pct",
              "graph_late_cycles_pct", "graph_commands_matched", "graph_unidentified_echoes",
              "graph_controller_cpu_pct", "graph_host_cpu_pct")


def with_floor(figures: dict[str, Any], floor: dict[str, Any]) -> dict[str, Any]:
    """The controller's figures with the echo floor's beside them and their ratios.

    Args:
        figures: :func:`measure` with ``peer="controller"``.
        floor: :func:`measure` with ``peer="echo"``, run in the same minute.

    Returns:
        ``figures`` plus ``graph_floor_*`` (the floor's latency [ms], missed/late [%], matched,
        its peer's and the host's CPU [%]) and ``graph_latency_ratio_p50`` / ``_p99`` (controller
        latency / floor latency [-]).
    """
    out = dict(figures)
    for key in FLOOR_KEYS:
        name = key.replace("graph_", "graph_floor_", 1).replace("_controller_", "_peer_")
        out[name] = floor.get(key, math.nan)
    for q in ("p50", "p99"):
        base = floor.get(f"graph_latency_ms_{q}", math.nan)
        value = figures.get(f"graph_latency_ms_{q}", math.nan)
        out[f"graph_latency_ratio_{q}"] = value / base if base > 0.0 else math.nan
    return out


def pooled(rounds: list[tuple[dict[str, Any], np.ndarray]]) -> dict[str, Any]:
    """One set of figures from several rounds of one peer: latencies and counts pooled, CPU averaged.

    Args:
        rounds: (figures, latencies [ns]) of each round (:func:`measure_with_samples`).

    Returns:
        The last round's figures with ``graph_latency_ms_*``, ``graph_missed_cycles_pct``,
        ``graph_late_cycles_pct`` and the counts over all rounds, the CPU figures their mean, and
        ``graph_rounds``.
    """
    out = dict(rounds[-1][0])
    latency = np.concatenate([samples for _, samples in rounds])
    for q in (50, 99):
        out[f"graph_latency_ms_p{q}"] = _percentile_ms(latency, q)
    out["graph_latency_ms_max"] = float(latency.max() * 1e-6) if latency.size else math.nan
    for key in ("graph_states_sent", "graph_missed_cycles", "graph_late_cycles", "graph_commands_matched",
                "graph_unidentified_echoes"):
        out[key] = sum(int(figures[key]) for figures, _ in rounds)
    sent = out["graph_states_sent"]
    out["graph_missed_cycles_pct"] = 100.0 * out["graph_missed_cycles"] / sent if sent else math.nan
    out["graph_late_cycles_pct"] = 100.0 * out["graph_late_cycles"] / sent if sent else math.nan
    for key in ("graph_controller_cpu_pct", "graph_bench_cpu_pct", "graph_host_cpu_pct"):
        out[key] = float(np.mean([figures[key] for figures, _ in rounds]))
    out["graph_rounds"] = len(rounds)
    return out


def run(quick: bool = False) -> dict[str, Any]:
    """The ``graph`` section of ``scripts/mm bench``: the floor (echo peer) and the controller, alternating.

    The two alternate in rounds (floor, controller, floor, ...) so that a change of the machine's
    load during the run hits both; each one's rounds are pooled (:func:`pooled`).

    Args:
        quick: One round of each with a 3 s window (1 s warm-up), instead of three with 4 s
            (2 s warm-up).

    Returns:
        ``graph_latency_ms_p50`` / ``_p99`` / ``_max`` [ms] (state published → arm command
        received), the split ``graph_state_to_cycle_ms_*`` / ``graph_cycle_to_received_ms_*`` [ms]
        (last round), ``graph_missed_cycles_pct`` [%] (no answer at all), ``graph_late_cycles_pct``
        [%] (no answer within one period), send jitter [ms], counts, ``graph_controller_cpu_pct``
        and ``graph_bench_cpu_pct`` [% of one core], ``graph_host_cpu_pct`` (whole machine, % of
        all cores, other users included), the 1-minute load average [-], and the floor's figures
        and the ratios (:func:`with_floor`).
    """
    config = BenchGraphConfig(duration_s=3.0, warmup_s=1.0) if quick else BenchGraphConfig(duration_s=4.0)
    n_rounds = 1 if quick else 3
    floor_rounds, controller_rounds = [], []
    for _ in range(n_rounds):
        floor_rounds.append(measure_with_samples(dataclasses.replace(config, peer="echo")))
        controller_rounds.append(measure_with_samples(config))
    return with_floor(pooled(controller_rounds), pooled(floor_rounds))


def main(argv: list[str] | None = None) -> int:
    """``python -m mm_bringup.bench_graph``: repeated runs and diagnosis variants, JSON lines."""
    parser = argparse.ArgumentParser(prog="bench_graph", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="measurement window [s]")
    parser.add_argument("--repeat", type=int, default=1, help="runs (one JSON line each)")
    parser.add_argument("--rate", type=float, default=250.0, help="/joint_states rate [Hz]")
    parser.add_argument("--no-controller-gc", action="store_true", help="controller with gc disabled")
    parser.add_argument("--executor", choices=("single", "events"), default="single",
                        help="receive-side executor of the benchmark")
    parser.add_argument("--method", default="perceptive", help="controller method")
    parser.add_argument("--peer", choices=PEERS, default="controller",
                        help="what answers the states: the controller, or the bare echo (the floor)")
    args = parser.parse_args(argv)
    config = BenchGraphConfig(duration_s=args.duration, state_rate_hz=args.rate,
                              controller_gc=not args.no_controller_gc, executor=args.executor,
                              method=args.method, peer=args.peer)
    for _ in range(args.repeat):
        print(json.dumps(measure(config)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
