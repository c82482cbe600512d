"""``scripts/mm soak``: a long run of the full simulated graph with the recorder (script, not a test).

    scripts/mm soak [--minutes 10] [--out DIR] [--config FILE] [--seed 0] [--sample-period 5]
                    [--state-rate 200] [--faults]

What it does, in order:

1. Starts a *counting subscriber* in this process: it discovers the recorder's topics
   (``recorder.DEFAULT_TOPICS``) as publishers appear and subscribes to each one raw, with the QoS
   the recorder chooses (reliable if every publisher is, transient-local if every publisher is,
   keep-last 1000); it keeps an 8-byte BLAKE2 digest of every serialized message, in order.
2. Starts the recorder (``mm_bringup.recorder``, bag in ``OUT/bag``) as its own process through the
   launcher, then the graph of ``config/graph_sim.yaml`` with ``joy_player`` switched to a
   ``seeded_human`` profile as long as the run (plus 30 s) and the stand-in's state rate at
   ``--state-rate`` (200 Hz: the YAML's 100 Hz only just reaches the 1 kHz aggregate target).
3. Every ``--sample-period`` s samples RSS and CPU of every process (graph nodes, recorder, this
   process) with psutil, and polls the graph (a dead required node ends the run early).
4. After N minutes stops the graph first (every publisher gone), waits 1 s, stops the recorder
   (SIGINT: it drains and closes the bag), then the counting subscriber.
5. Reads the bag back and compares, per topic, the bag with the counting subscriber.

"Published counts" are the messages the counting subscriber received: an independent reader of
every publisher, with the recorder's QoS, that outlives the graph. Both readers subscribe when they
discover a publisher, so each may miss a few messages at start-up that the other has; the two
streams are therefore aligned at the first message whose digest occurs exactly once in each, and
from there on ``lost`` = messages the counter holds and the bag does not (multiset difference),
``extra`` = the reverse. The recorder's own ``received`` / ``written`` counts (from its summary
line) are reported beside them. The aggregate rate is the bag's messages stamped (recorder receive
time) while the graph ran, divided by that time.

With ``--faults`` (a benchmark, not a CI test) the coordination nodes and the stand-in respawn
when they die, and drawn faults hit the graph every 3-8 s (mm_bringup.soak_faults: node kills,
stand-in restarts, bad Joy bursts, base and arm blocks); the summary adds, from the bag, each
fault kind's count and time to a safe stop, the non-finite commands, the runaways and the
supervisor's invariant violations.

Output: a JSON summary on stdout and in ``OUT/soak.json`` (duration, aggregate rate, per-topic
counts, lost messages, RSS start/end/max and slope per process, CPU). Exit code 0 when no message
was lost and no node died, 1 otherwise, 2 on a bad argument or an existing ``--out``.
"""

from __future__ import annotations

import argparse
import array
import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from mm_bringup.graph_config import GraphConfig, GraphConfigError, NodeSpec, load_graph_config
from mm_bringup.launcher import Graph, GraphError, default_config_path
from mm_bringup.recorder import DEFAULT_TOPICS, import_message_class

__all__ = ["SoakError", "add_arguments", "compare_streams", "run"]

#: Stand-in state rate of the soak [Hz]: the YAML's 100 Hz gives ~1.0-1.1 kHz in all, only just
#: the 1 kHz target and below it as soon as the stand-in falls behind real time on a loaded machine.
DEFAULT_STATE_RATE_HZ = 200.0
#: Aggregate message rate the soak must reach [Hz].
TARGET_RATE_HZ = 1000.0

_RECORDER_LINE = re.compile(r"^\s+(/\S+) \[(\S+)\]: received (\d+), written (\d+)")


class SoakError(RuntimeError):
    """The soak run could not be set up."""


# ------------------------------------------------------------------------- counting subscriber
def _digest(data: bytes) -> int:
    return int.from_bytes(hashlib.blake2b(data, digest_size=8).digest(), "little")


class CountingSubscriber:
    """Raw subscriptions to ``topics`` in a context of its own, spun by a background thread.

    Args:
        topics: Topics to count (absolute names).
        depth: Keep-last depth [messages].
        discovery_period_s: Graph scan period [s].
    """

    def __init__(self, topics: tuple[str, ...], depth: int = 1000, discovery_period_s: float = 0.25) -> None:
        self.topics = topics
        self.depth = depth
        self.discovery_period_s = discovery_period_s
        self.digests: dict[str, array.array] = {}
        self.types: dict[str, str] = {}
        self._subscriptions: list[Any] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._context: Any = None
        self._node: Any = None
        self._executor: Any = None

    def start(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._context = rclpy.Context()
        rclpy.init(args=[], context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node(f"mm_soak_counter_{os.getpid()}", context=self._context,
                                       start_parameter_services=False)
        self._node.create_timer(self.discovery_period_s, self._discover)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, name="soak-counter", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self._context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def _discover(self) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        node = self._node
        for topic, types in node.get_topic_names_and_types():
            if topic in self.digests or topic not in self.topics or len(types) != 1:
                continue
            publishers = node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            try:
                cls = import_message_class(types[0])
            except Exception:  # noqa: BLE001 - the recorder reports the same topic as not recorded
                continue
            profiles = [info.qos_profile for info in publishers]
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                reliability=(ReliabilityPolicy.RELIABLE
                             if all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
                             else ReliabilityPolicy.BEST_EFFORT),
                durability=(DurabilityPolicy.TRANSIENT_LOCAL
                            if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
                            else DurabilityPolicy.VOLATILE),
            )
            store = array.array("Q")
            self.digests[topic] = store
            self.types[topic] = types[0]

            def on_message(data: bytes, store: array.array = store) -> None:
                store.append(_digest(data))

            self._subscriptions.append(node.create_subscription(cls, topic, on_message, qos, raw=True))

    def stop(self, drain_s: float = 0.5) -> None:
        """Take what DDS still delivers for ``drain_s`` s, then shut down."""
        import rclpy

        time.sleep(drain_s)
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self._node is not None:
            self._executor.remove_node(self._node)
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)
            self._node = None

    def total(self) -> int:
        """Messages counted so far."""
        return sum(len(v) for v in self.digests.values())


# ------------------------------------------------------------------------------- comparison
def compare_streams(published: list[int], recorded: list[int]) -> dict[str, Any]:
    """Compare two digest streams of one topic after aligning their starts.

    Args:
        published: Digests in the counting subscriber's receive order.
        recorded: Digests in the bag's order.

    Returns:
        ``published`` and ``recorded`` (counts from the anchor on), ``lost`` (published, not
        recorded), ``extra`` (recorded, not published), ``skipped_published`` /
        ``skipped_recorded`` (messages before the anchor) and ``anchor`` (found or not).
    """
    once_p = {h for h, n in Counter(published).items() if n == 1}
    once_r = {h for h, n in Counter(recorded).items() if n == 1}
    both = once_p & once_r
    i_r = next((i for i, h in enumerate(recorded) if h in both), None)
    if i_r is None:  # nothing unique (a topic of identical messages): compare whole streams
        i_p, i_r, anchored = 0, 0, False
    else:
        i_p, anchored = published.index(recorded[i_r]), True
    tail_p, tail_r = Counter(published[i_p:]), Counter(recorded[i_r:])
    missing, surplus = tail_p - tail_r, tail_r - tail_p
    return {
        "published": len(published) - i_p,
        "recorded": len(recorded) - i_r,
        "lost": sum(missing.values()),
        "extra": sum(surplus.values()),
        # where the differences sit (index from the anchor), to tell start/end edges from losses
        "lost_at": [i - i_p for i, h in enumerate(published) if i >= i_p and h in missing][:10],
        "extra_at": [i - i_r for i, h in enumerate(recorded) if i >= i_r and h in surplus][:10],
        "skipped_published": i_p,
        "skipped_recorded": i_r,
        "anchor": anchored,
    }


def read_bag_digests(bag: Path, window_ns: tuple[int, int]) -> tuple[dict[str, list[int]], dict[str, int]]:
    """Digests per topic in bag order, and per-topic counts stamped inside ``window_ns``."""
    from rosbags.rosbag2 import Reader

    digests: dict[str, list[int]] = {}
    in_window: dict[str, int] = {}
    with Reader(bag) as reader:
        for connection, timestamp, rawdata in reader.messages():
            digests.setdefault(connection.topic, []).append(_digest(bytes(rawdata)))
            if window_ns[0] <= timestamp <= window_ns[1]:
                in_window[connection.topic] = in_window.get(connection.topic, 0) + 1
    return digests, in_window


def parse_recorder_summary(text: str) -> dict[str, dict[str, int]]:
    """``/topic [type]: received N, written M`` lines of the recorder's summary."""
    out: dict[str, dict[str, int]] = {}
    for line in text.splitlines():
        match = _RECORDER_LINE.match(line)
        if match:
            out[match.group(1)] = {"received": int(match.group(3)), "written": int(match.group(4))}
    return out


# ---------------------------------------------------------------------------------- sampling
class ProcessSampler:
    """RSS [MB] and CPU [% of one core] of named processes, sampled on demand."""

    def __init__(self) -> None:
        import psutil

        self._psutil = psutil
        self.samples: dict[str, list[tuple[float, float, float]]] = {}  # name -> (t, rss_mb, cpu_pct)
        self._procs: dict[str, Any] = {}

    def track(self, name: str, pid: int | None) -> None:
        if pid is None:
            return
        proc = self._psutil.Process(pid)
        proc.cpu_percent(None)
        self._procs[name] = proc

    def sample(self, t: float) -> None:
        for name, proc in self._procs.items():
            try:
                with proc.oneshot():
                    rss = proc.memory_info().rss / 2**20
                    cpu = proc.cpu_percent(None)
            except self._psutil.Error:
                continue
            self.samples.setdefault(name, []).append((t, rss, cpu))

    def summary(self, warmup_s: float) -> dict[str, dict[str, float]]:
        """Per process: RSS start/end/max [MB], slope after the warm-up [MB/min], mean CPU [%]."""
        out: dict[str, dict[str, float]] = {}
        for name, rows in self.samples.items():
            t = np.array([r[0] for r in rows])
            rss = np.array([r[1] for r in rows])
            cpu = np.array([r[2] for r in rows[1:]]) if len(rows) > 1 else np.array([math.nan])
            steady = t >= warmup_s
            slope = (float(np.polyfit(t[steady] / 60.0, rss[steady], 1)[0])
                     if np.count_nonzero(steady) >= 3 else math.nan)
            out[name] = {
                "rss_start_mb": round(float(rss[0]), 1),
                "rss_end_mb": round(float(rss[-1]), 1),
                "rss_max_mb": round(float(rss.max()), 1),
                "rss_slope_mb_per_min": round(slope, 3),
                "cpu_mean_pct": round(float(np.nanmean(cpu)), 1),
            }
        return out


# ------------------------------------------------------------------------------------ graph
def soak_graph_config(config: GraphConfig, duration_s: float, seed: int, state_rate_hz: float | None,
                      faults: bool = False) -> GraphConfig:
    """``config`` with joy_player on a long seeded_human profile (and the stand-in's state rate);
    with ``faults`` the nodes that faults kill respawn 1 s after they die instead of ending the run."""
    from mm_bringup.soak_faults import KILLABLE

    nodes = []
    for spec in config.nodes:
        if faults and spec.name in (*KILLABLE, "pybullet_sim"):
            spec = dataclasses.replace(spec, required=False, respawn=True, respawn_delay_s=1.0)
        params = dict(spec.parameters)
        if spec.name == "joy_player":
            params.update(profile="seeded_human",
                          profile_params=json.dumps({"seed": seed, "duration": round(duration_s + 30.0, 1)}),
                          on_end="zeros")
        if spec.name == "pybullet_sim" and state_rate_hz is not None:
            params["state_rate_hz"] = float(state_rate_hz)
        nodes.append(dataclasses.replace(spec, parameters=tuple(params.items())))
    if "joy_player" not in {n.name for n in nodes}:
        raise SoakError(f"{config.source}: the graph has no joy_player node to drive it")
    return dataclasses.replace(config, nodes=tuple(nodes))


def recorder_graph(bag: Path, stop_timeout_s: float) -> GraphConfig:
    """A one-node graph: the recorder writing ``bag``."""
    spec = NodeSpec(name="recorder", package="mm_bringup", executable="recorder", module="mm_bringup.recorder",
                    arguments=("--out", str(bag)), use_sim_time=False, required=True)
    return GraphConfig(nodes=(spec,), name="recorder", ready_timeout_s=30.0, stop_timeout_s=stop_timeout_s)


def _ros_env() -> None:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))


def soak(out: Path, minutes: float, config_path: Path, seed: int = 0, sample_period_s: float = 5.0,
         state_rate_hz: float | None = None, verbose: bool = True, faults: bool = False) -> dict[str, Any]:
    """Run the soak; returns the summary (also written to ``out/soak.json``).

    Args:
        out: Output directory to create (bag, logs, soak.json).
        minutes: Run length once the graph is up [min].
        config_path: Graph YAML.
        seed: Seed of the joy profile.
        sample_period_s: Process sampling period [s].
        state_rate_hz: Override of the stand-in's ``state_rate_hz`` [Hz] (None: the YAML's).
        verbose: Print progress on stderr.
        faults: Inject drawn faults (mm_bringup.soak_faults) and report them.

    Raises:
        SoakError: bad configuration or existing output.
        GraphError: the graph or the recorder did not come up.
    """
    def say(text: str) -> None:
        if verbose:
            print(f"[mm soak] {text}", file=sys.stderr, flush=True)

    if out.exists():
        raise SoakError(f"{out}: output path exists already; not overwriting (choose a new --out)")
    try:
        base_config = load_graph_config(config_path)
    except GraphConfigError as error:
        raise SoakError(str(error)) from error
    duration_s = minutes * 60.0
    config = soak_graph_config(base_config, duration_s, seed, state_rate_hz, faults)
    _ros_env()
    out.mkdir(parents=True)
    bag = out / "bag"
    logs = out / "logs"
    counter = CountingSubscriber(DEFAULT_TOPICS)
    counter.start()
    recorder = Graph(recorder_graph(bag, stop_timeout_s=30.0), log_dir=logs)
    graph = Graph(config, log_dir=logs)
    injector = None
    if faults:
        from mm_bringup.soak_faults import FaultInjector

        injector = FaultInjector(graph, seed=seed)
    sampler = ProcessSampler()
    sampler.track("mm_soak", os.getpid())
    died: list[str] = []
    loads = [os.getloadavg()]
    t_start = t_stop = time.time_ns()
    try:
        recorder.start()
        recorder.wait_ready()
        sampler.track("recorder", recorder.nodes["recorder"].pid)
        graph.start()
        graph.wait_ready()
        for name, entry in graph.nodes.items():
            sampler.track(name, entry.pid)
        t_start = time.time_ns()
        t0 = time.monotonic()
        say(f"graph up; running {minutes:g} min; recording into {bag}" + (" with faults" if injector else ""))
        if injector is not None:
            injector.start()
        next_sample = t0
        next_report = t0 + 60.0
        while (now := time.monotonic()) - t0 < duration_s:
            if now >= next_sample:
                sampler.sample(now - t0)
                next_sample += sample_period_s
            if now >= next_report:
                say(f"{(now - t0) / 60.0:.1f} min, {counter.total()} messages counted")
                next_report += 60.0
            if injector is not None and (label := injector.step()):
                say(f"fault: {label}")
            try:
                graph.poll()
                recorder.poll()
            except GraphError as error:
                died.append(str(error).splitlines()[0])
                say(died[-1])
                break
            time.sleep(min(0.5, max(next_sample - time.monotonic(), 0.01)))
        sampler.sample(time.monotonic() - t0)
        t_stop = time.time_ns()
        loads.append(os.getloadavg())
    finally:
        if injector is not None:
            injector.stop()
        say("stopping the graph, then the recorder")
        graph_codes = graph.stop()
        time.sleep(1.0)  # s: the recorder and the counter take what is in flight
        recorder_codes = recorder.stop()
        counter.stop()
    elapsed_s = (t_stop - t_start) * 1e-9
    say("reading the bag back")
    recorder_log = (logs / "recorder.log").read_text(encoding="utf-8", errors="replace")
    recorder_counts = parse_recorder_summary(recorder_log)
    bag_digests, in_window = read_bag_digests(bag, (t_start, t_stop))
    topics: dict[str, dict[str, Any]] = {}
    for topic in sorted(set(counter.digests) | set(bag_digests)):
        row = compare_streams(list(counter.digests.get(topic, [])), bag_digests.get(topic, []))
        row["bag_total"] = len(bag_digests.get(topic, []))
        row["bag_rate_hz"] = round(in_window.get(topic, 0) / elapsed_s, 2) if elapsed_s > 0 else math.nan
        row.update({f"recorder_{k}": v for k, v in recorder_counts.get(topic, {}).items()})
        topics[topic] = row
    lost = sum(r["lost"] for r in topics.values())
    write_failures = sum(r.get("recorder_received", 0) - r.get("recorder_written", 0) for r in topics.values())
    summary: dict[str, Any] = {
        "duration_s": round(elapsed_s, 1),
        "aggregate_rate_hz": round(sum(in_window.values()) / elapsed_s, 1) if elapsed_s > 0 else math.nan,
        "aggregate_rate_target_hz": TARGET_RATE_HZ,
        "messages_published": sum(r["published"] for r in topics.values()),
        "messages_recorded": sum(r["recorded"] for r in topics.values()),
        "lost_messages": lost,
        "extra_messages": sum(r["extra"] for r in topics.values()),
        "recorder_write_failures": write_failures,
        "topics_never_seen": sorted(set(DEFAULT_TOPICS) - set(topics)),
        "topics": topics,
        "processes": sampler.summary(warmup_s=min(60.0, 0.25 * elapsed_s)),
        "exit_codes": {**graph_codes, **recorder_codes},
        "node_deaths": died,
        "load_avg_1min": [round(loads[0][0], 2), round(loads[-1][0], 2)],
        "graph_config": str(config_path),
        "joy_seed": seed,
        "state_rate_hz": state_rate_hz,
        "bag": str(bag),
    }
    if injector is not None:
        from mm_bringup.soak_faults import fault_figures

        summary["fault_events"] = len(injector.events)
        summary["fault_log"] = injector.events
        summary.update(fault_figures(bag, injector.events))
    (out / "soak.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


# ------------------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm soak``."""
    parser.add_argument("--minutes", type=float, default=10.0, help="run length once the graph is up [min]")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory to create (default: ./soak-YYYYmmdd-HHMMSS)")
    parser.add_argument("--config", type=Path, default=None, help="graph YAML (default: config/graph_sim.yaml)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the seeded_human joy profile")
    parser.add_argument("--sample-period", type=float, default=5.0, help="RSS/CPU sampling period [s]")
    parser.add_argument("--state-rate", type=float, default=DEFAULT_STATE_RATE_HZ,
                        help="the stand-in's /joint_states, /odom rate [Hz] (default "
                             f"{DEFAULT_STATE_RATE_HZ:g}; 0: the graph YAML's)")
    parser.add_argument("--faults", action="store_true",
                        help="drawn faults every 3-8 s (node kills, stand-in restarts, bad Joy, blocks) and their figures")


def run(args: argparse.Namespace) -> int:
    """``mm soak``: 0 when nothing was lost and no node died, 1 otherwise, 2 on bad arguments."""
    if not (math.isfinite(args.minutes) and args.minutes > 0.0):
        print(f"mm soak: --minutes {args.minutes} must be > 0", file=sys.stderr)
        return 2
    if not (math.isfinite(args.sample_period) and args.sample_period > 0.0):
        print(f"mm soak: --sample-period {args.sample_period} must be > 0 s", file=sys.stderr)
        return 2
    out = args.out or Path(f"soak-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        summary = soak(out, args.minutes, args.config or default_config_path(), seed=args.seed,
                       sample_period_s=args.sample_period, state_rate_hz=args.state_rate or None,
                       faults=getattr(args, "faults", False))
    except SoakError as error:
        print(f"mm soak: {error}", file=sys.stderr)
        return 2
    except GraphError as error:
        print(f"mm soak: {error}", file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2))
    ok = (summary["lost_messages"] == 0 and not summary["node_deaths"] and not summary["recorder_write_failures"]
          and not summary.get("runaways") and not summary.get("non_finite_commands"))
    return 0 if ok else 1


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="mm soak", description=__doc__.splitlines()[0])
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
