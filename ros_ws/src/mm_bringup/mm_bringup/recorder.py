"""Record graph topics into a rosbag2 directory (MCAP + metadata.yaml) with rosbags.

``scripts/mm record --out DIR [topics...]`` or the ``recorder`` executable (as a graph node, give
its command line in the graph YAML: ``arguments: [--out, DIR, /topic, ...]``; ``--ros-args`` after
it are honoured, e.g. the ``__node`` remapping).

- Topic types are discovered from the ROS graph at run time; topics are subscribed as they
  appear, late ones included. Subscriptions are raw (serialized CDR bytes, no deserialization).
- QoS adapts to the publishers, as ``ros2 bag record`` does: reliable if every publisher is
  reliable, transient-local if every publisher is (latched topics such as ``/mm/plan`` then
  deliver their history to the recorder). The publishers' offered QoS go into the metadata.
- Messages are stamped with their receive time [ns]: the time DDS received them, not the time
  the recorder's callback ran, so a recorder that falls behind still stamps each message when it
  arrived (mm_bringup/receive_time.py). System time, or ROS time with ``--use-sim-time``: record a
  simulated run on sim time, so that receive times and header stamps are on one clock and plots
  by either line up; ``/clock`` is then always subscribed (recorded only if asked for), and a
  message's time is that of the newest ``/clock`` received before it. Chunks are zstd-compressed.
- SIGINT and SIGTERM set a flag; the spin loop ends, pending messages are drained and the
  writer is closed normally (MCAP summary, footer, metadata.yaml). The rosbags ``with`` block
  is not used, since rosbags aborts the bag when the block exits by an exception. The bag
  closed, a node teardown that hangs in the middleware does not keep the recorder: after
  ``SHUTDOWN_GRACE_S`` it says so and exits (0: the bag is complete).
- SIGKILL: the MCAP chunk being filled is lost, nothing else. Chunks are closed and flushed to
  the OS every ``chunk_kib`` KiB (mcap's chunking) or ``flush_period_s`` seconds (mcap's
  ``Writer.flush``), whichever comes first;
  ``scripts/mm recover DIR`` rebuilds a readable bag from what is on disk.
- An existing output path is an error (exit code 2); nothing is overwritten.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness
from rosbags.interfaces import QosReliability, QosTime

from mm_bringup.mcapbag import BagError, McapBagWriter
from mm_bringup.receive_time import SimTimeAt

__all__ = [
    "DEFAULT_TOPICS",
    "BagError",
    "ChunkedBagWriter",
    "RecorderConfig",
    "TopicStats",
    "add_arguments",
    "attach_recording",
    "main",
    "run",
]

#: The graph's topics (docs/interfaces.md), recorded when no topic is named.
DEFAULT_TOPICS: tuple[str, ...] = (
    "/spacenav/joy",
    "/mm/ee_twist_desired",
    "/cmd_vel",
    "/arm/joint_velocity_command",
    "/joint_group_velocity_controller/commands",
    "/joint_states",
    "/odom",
    "/ground_truth/odom",
    "/clock",
    "/mm/plan",
    "/mm/perceptive_reference",
    "/mm/ee_pose_desired",
    "/mm/ee_pose_measured",
    "/mm/status",
    "/mm/controller/state",
    "/mm/controller/last_s_star",
    "/mm/motion_plan/status",
    "/mm/perceptive_reference/status",
    "/mm/teleop/status",
    "/mm/teleop/active",
    "/mm/markers",
    "/robot_description",
    "/sim/status",
    "/sim/obstacles",
    "/diagnostics",
    "/rosout",
)
#: Topics that stay absolute under ``--namespace`` (one per domain, by ROS convention).
GLOBAL_TOPICS: tuple[str, ...] = ("/diagnostics", "/rosout")

#: The simulator's clock: on sim time, the source of every log time.
CLOCK_TOPIC = "/clock"

SHUTDOWN_GRACE_S = 5.0  # s: the node's teardown after the bag is closed, before the recorder leaves anyway
#: Never recorded with ``--all`` (ROS infrastructure).
EXCLUDED_WITH_ALL: tuple[str, ...] = ("/parameter_events",)


def namespaced(topics: tuple[str, ...], namespace: str) -> tuple[str, ...]:
    """The graph's topics as a robot in ``namespace`` (``/robot1``) publishes them."""
    namespace = namespace.rstrip("/")
    return tuple(t if t in GLOBAL_TOPICS or not namespace else namespace + t for t in topics)


@dataclass(frozen=True)
class RecorderConfig:
    """Recorder settings.

    Attributes:
        out: Bag directory to create; must not exist.
        topics: Topics to record (absolute names).
        all_topics: Record every topic that appears (except /rosout, /parameter_events).
        chunk_kib: MCAP chunk size [KiB]; a SIGKILL loses at most one chunk.
        flush_period_s: Close and flush the current chunk at least this often [s] (0: only by size).
        discovery_period_s: Period of the graph scan for new topics [s].
        depth: Subscription history depth [messages] (keep-last).
        use_sim_time: Stamp messages with ROS time (``/clock``) instead of system time.
        duration_s: Stop by itself after this long [s] (0: run until signalled).
    """

    out: Path
    topics: tuple[str, ...] = DEFAULT_TOPICS
    all_topics: bool = False
    chunk_kib: int = 128
    flush_period_s: float = 1.0
    discovery_period_s: float = 0.25
    depth: int = 1000
    use_sim_time: bool = False
    duration_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "topics", tuple(self.topics))
        for topic in self.topics:
            if not topic.startswith("/") or " " in topic:
                raise BagError(f"{self.out}: topic {topic!r} must be an absolute ROS name")
        if not self.topics and not self.all_topics:
            raise BagError(f"{self.out}: no topic to record")
        if not 1 <= self.chunk_kib <= 65536:
            raise BagError(f"{self.out}: chunk_kib {self.chunk_kib} outside [1, 65536] KiB")
        if self.flush_period_s < 0.0:
            raise BagError(f"{self.out}: flush_period_s {self.flush_period_s} must be >= 0 s")
        if self.discovery_period_s <= 0.0:
            raise BagError(f"{self.out}: discovery_period_s {self.discovery_period_s} must be > 0 s")
        if self.depth < 1:
            raise BagError(f"{self.out}: depth {self.depth} must be >= 1")
        if self.duration_s < 0.0:
            raise BagError(f"{self.out}: duration_s {self.duration_s} must be >= 0 s")

    def wants(self, topic: str) -> bool:
        """Whether ``topic`` is to be recorded."""
        if self.all_topics:
            return topic not in EXCLUDED_WITH_ALL
        return topic in self.topics


@dataclass
class TopicStats:
    """Per-topic counters.

    Attributes:
        msgtype: ROS type name, e.g. ``sensor_msgs/msg/Joy``.
        received: Messages handed to the callback.
        written: Messages written to the bag.
    """

    msgtype: str
    received: int = 0
    written: int = 0


#: The recorder's bag writer (zstd chunks, flushed early; public mcap APIs only).
ChunkedBagWriter = McapBagWriter


def qos_to_rosbags(profile: Any) -> Qos:
    """Convert an rclpy ``QoSProfile`` into a rosbags ``Qos`` (enum values coincide)."""

    def qtime(duration: Any) -> QosTime:
        ns = int(duration.nanoseconds)
        return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=qtime(profile.deadline),
        lifespan=qtime(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=qtime(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def import_message_class(msgtype: str) -> type:
    """``sensor_msgs/msg/Joy`` → the generated Python class.

    Raises:
        BagError: the type is not installed.
    """
    parts = msgtype.split("/")
    if len(parts) != 3:
        raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Name")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as error:
        raise BagError(f"message type {msgtype} is not installed: {error}") from error


def _clock_from_cdr(data: bytes) -> tuple[int, int]:
    """(sec, nanosec) of a serialized ``rosgraph_msgs/msg/Clock`` (CDR, either byte order)."""
    if len(data) < 12:
        raise BagError(f"a /clock message of {len(data)} bytes")
    order = "<" if data[1] == 1 else ">"
    sec, nanosec = struct.unpack_from(order + "iI", data, 4)
    return sec, nanosec


def attach_recording(config: RecorderConfig, bag: McapBagWriter, node: Any) -> dict[str, "TopicStats"]:
    """Attach discovery and recording to an rclpy node; returns the stats table."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from mm_coordination.nodes.lifecycle import received_wall_ns

    def receive_time(info: dict[str, Any]) -> int:
        """When DDS received a message [ns, wall] (now, where the rmw gives no receive time)."""
        received = received_wall_ns(info)
        return received if received is not None else time.time_ns()

    stats: dict[str, TopicStats] = {}
    warned: set[str] = set()
    subscriptions: list[Any] = []
    clock = node.get_clock()
    sim_time = SimTimeAt()
    subscribed: set[str] = set()
    clock_source: list[Any] = []  # the /clock subscription, once there is a publisher (sim time)

    def take_clock_until(received_ns: int) -> None:
        """Take the /clock samples waiting in their queue up to the first one received after
        ``received_ns``: the sim time then is known exactly, whatever order the executor serves
        the queues in."""
        sub = clock_source[0]
        while sim_time.newest_received_ns is None or sim_time.newest_received_ns <= received_ns:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            sub.callback(*taken)

    def stamp(info: dict[str, Any]) -> int:
        """The log time of a message DDS received at ``info['received_timestamp']`` (wall)."""
        received = receive_time(info)
        if not config.use_sim_time:
            return received
        if clock_source:
            take_clock_until(received)
        sim = sim_time.at(received)
        return clock.now().nanoseconds if sim is None else sim  # before the first /clock: the node's

    def warn_once(topic: str, text: str) -> None:
        if topic not in warned:
            warned.add(topic)
            node.get_logger().warning(f"{topic}: {text}; not recorded")

    def subscribe(topic: str, msgtype: str, publishers: list[Any]) -> None:
        try:
            cls = import_message_class(msgtype)
        except BagError as error:
            warn_once(topic, str(error))
            return
        if not bag.knows(msgtype):
            warn_once(topic, f"type {msgtype} has no definition in the ROS 2 Jazzy type store")
            return
        record_it = config.wants(topic)
        profiles = [info.qos_profile for info in publishers]
        reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
        latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=config.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        is_clock = config.use_sim_time and topic == CLOCK_TOPIC
        connection = bag.add_connection(topic, msgtype, [qos_to_rosbags(p) for p in profiles]) if record_it else None
        entry = TopicStats(msgtype)
        subscribed.add(topic)
        if record_it:
            stats[topic] = entry

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            entry.received += 1
            if is_clock:  # the sim time from its receive time on (Clock's CDR: 4 header bytes, sec, nanosec)
                sec, nanosec = _clock_from_cdr(data)
                sim_time.add(receive_time(info), sec * 1_000_000_000 + nanosec)
            if connection is None:
                return
            try:
                bag.write(connection, stamp(info), data)
            except Exception as error:  # noqa: BLE001 - never raise out of a callback; counted
                warn_once(topic + " (write)", f"write failed: {error}")
                return
            entry.written += 1

        subscription = node.create_subscription(cls, topic, on_message, qos, raw=True)
        subscriptions.append(subscription)
        if is_clock:
            clock_source.append(subscription)
        node.get_logger().info(
            f"{'recording' if record_it else 'following'} {topic} [{msgtype}] "
            f"({'reliable' if reliable else 'best effort'}{', transient local' if latched else ''})")

    def discover() -> None:
        for topic, types in node.get_topic_names_and_types():
            if topic in subscribed or not (config.wants(topic) or (config.use_sim_time and topic == CLOCK_TOPIC)):
                continue
            if len(types) != 1:
                warn_once(topic, f"has several types {types}")
                continue
            publishers = node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            subscribe(topic, types[0], publishers)

    node.create_timer(config.discovery_period_s, discover)
    discover()
    return stats


def record(config: RecorderConfig, ros_args: list[str] | None = None, node_name: str = "mm_recorder") -> dict[str, TopicStats]:
    """Record until SIGINT/SIGTERM (or ``duration_s``); returns per-topic counts.

    Args:
        config: Recorder settings.
        ros_args: Extra ROS arguments (``--ros-args ...``), e.g. from a launcher.
        node_name: Default node name (a ``__node`` remapping overrides it).

    Raises:
        BagError: the output exists, or the bag cannot be written.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    bag = McapBagWriter(config.out, chunk_bytes=config.chunk_kib * 1024)
    stop = {"flag": False}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["flag"] = True

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.Context()
    rclpy.init(args=ros_args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    stats: dict[str, TopicStats] = {}
    try:
        node = rclpy.create_node(
            node_name, context=context,
            parameter_overrides=[Parameter("use_sim_time", value=config.use_sim_time)])
        bag.open()
        stats = attach_recording(config, bag, node)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        started = time.monotonic()
        last_flush = started
        while not stop["flag"]:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if config.flush_period_s > 0.0 and now - last_flush >= config.flush_period_s:
                bag.flush()
                last_flush = now
            if config.duration_s > 0.0 and now - started >= config.duration_s:
                break
        drain_until = time.monotonic() + 0.2  # s: take what DDS already delivered
        while time.monotonic() < drain_until:
            executor.spin_once(timeout_sec=0.01)
        executor.remove_node(node)
    finally:
        closed = False
        try:
            bag.close()
            closed = True
        finally:
            watchdog = _leave_if_stuck(config, stats, closed)
            try:
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown(context=context)
            finally:
                watchdog.cancel()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return stats


def _leave_if_stuck(config: RecorderConfig, stats: dict[str, TopicStats], closed: bool) -> threading.Timer:
    """A timer that ends the process if tearing the node down takes over ``SHUTDOWN_GRACE_S``.

    The bag is closed by then. The teardown can hang inside the middleware (a stress run saw a
    recorder deaf to SIGINT and SIGTERM for 40 s right after the graph's nodes went away), and a
    recorder that cannot exit holds up whoever stopped it; so it says so, prints its summary and
    leaves, with the exit code the bag deserves (0 complete, 2 not).
    """
    def leave() -> None:
        print(_summary(config, stats), flush=True)
        print(f"mm record: the ROS middleware did not shut down within {SHUTDOWN_GRACE_S:.0f} s; "
              f"leaving anyway (the bag was {'closed' if closed else 'NOT closed'})", file=sys.stderr, flush=True)
        os._exit(0 if closed else 2)

    timer = threading.Timer(SHUTDOWN_GRACE_S, leave)
    timer.daemon = True
    timer.start()
    return timer


def _summary(config: RecorderConfig, stats: dict[str, TopicStats]) -> str:
    lines = [f"mm record: {config.out}: {sum(s.written for s in stats.values())} messages"]
    for topic, entry in sorted(stats.items()):
        lost = entry.received - entry.written
        lines.append(f"  {topic} [{entry.msgtype}]: received {entry.received}, written {entry.written}"
                     + (f", FAILED {lost}" if lost else ""))
    missing = [t for t in config.topics if t not in stats] if not config.all_topics else []
    if missing:
        lines.append("  never seen: " + ", ".join(missing))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm record`` and of the ``recorder`` executable."""
    parser.add_argument("topics", nargs="*", help="topics to record (default: every graph topic)")
    parser.add_argument("--out", "-o", type=Path, required=True, help="bag directory to create (must not exist)")
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="record the graph topics of the robot in namespace NS (e.g. /robot1)")
    parser.add_argument("--all", action="store_true", dest="all_topics", help="record every topic that appears")
    parser.add_argument("--chunk-kib", type=int, default=128, help="MCAP chunk size [KiB] (default 128)")
    parser.add_argument("--flush-period", type=float, default=1.0,
                        help="close and flush a chunk at least this often [s] (default 1.0)")
    parser.add_argument("--use-sim-time", action="store_true", help="stamp with /clock time")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this long [s] (default: on signal)")


def run(args: argparse.Namespace, ros_args: list[str] | None = None) -> int:
    """``mm record``: 0 on success, 2 on a bad argument or an existing output."""
    if args.out is None:  # argparse requires it; a caller of run() may still leave it out
        print("mm record: --out DIR is required", file=sys.stderr)
        return 2
    try:
        topics = tuple(args.topics) or namespaced(DEFAULT_TOPICS, getattr(args, "namespace", "") or "")
        config = RecorderConfig(
            out=args.out, topics=topics, all_topics=args.all_topics,
            chunk_kib=args.chunk_kib, flush_period_s=args.flush_period, use_sim_time=args.use_sim_time,
            duration_s=args.duration)
        if config.out.exists():
            raise BagError(f"{config.out}: output path exists already; not overwriting (choose a new --out)")
        stats = record(config, ros_args)
    except BagError as error:
        print(f"mm record: {error}", file=sys.stderr)
        return 2
    print(_summary(config, stats), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """The ``recorder`` executable; accepts ``--ros-args`` after its own arguments."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        index = argv.index("--ros-args")
        argv, ros_args = argv[:index], argv[index:]
    parser = argparse.ArgumentParser(prog="recorder", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run(args, ["recorder", *ros_args] if ros_args else None)


if __name__ == "__main__":
    sys.exit(main())
