"""The recorder as a process: SIGINT/SIGTERM close the bag, SIGKILL + recover, existing output (cases 19-21)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from bringup_helpers import ros_child_env, wait_for
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mm_bringup.recover import recover_bag

pytestmark = pytest.mark.timeout(120)

TOPICS = {"/test/string": "std_msgs/msg/String", "/test/joint_states": "sensor_msgs/msg/JointState",
          "/test/joy": "sensor_msgs/msg/Joy", "/test/odom": "nav_msgs/msg/Odometry"}
RATE_HZ = 200.0
DURATION_S = 2.0
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def start_recorder(python: str, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([python, "-m", "mm_bringup.recorder", "--out", str(out), *extra, *TOPICS],
                            env=ros_child_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def publish_all(node, recorder: subprocess.Popen) -> int:
    """Publish every topic at RATE_HZ for DURATION_S once the recorder subscribed; returns per-topic count.

    Message i carries i: String.data, and header.stamp.nanosec of the stamped types.
    """
    from nav_msgs.msg import Odometry
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Joy, JointState
    from std_msgs.msg import String

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    classes = {"/test/string": String, "/test/joint_states": JointState, "/test/joy": Joy, "/test/odom": Odometry}
    pubs = {topic: node.create_publisher(cls, topic, qos) for topic, cls in classes.items()}
    assert wait_for(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()) or recorder.poll() is not None,
                    timeout=30.0, spin=node.spin), "recorder never subscribed"
    assert recorder.poll() is None, recorder.stdout.read()
    n = int(RATE_HZ * DURATION_S)
    start = time.monotonic()
    for i in range(n):
        for topic, pub in pubs.items():
            msg = classes[topic]()
            if topic == "/test/string":
                msg.data = str(i)
            else:
                msg.header.stamp.nanosec = i
                msg.header.frame_id = "odom"
            if topic == "/test/joint_states":
                msg.name = [f"arm_joint_{k}" for k in range(1, 8)]
                msg.position = [0.1 * k for k in range(7)]
            if topic == "/test/joy":
                msg.axes = [0.5, 0.0, 0.0, 0.0, 0.0, 0.1]
                msg.buttons = [0, 1]
            pub.publish(msg)
        delay = start + (i + 1) / RATE_HZ - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
    for pub in pubs.values():
        pub.wait_for_all_acked(Duration(seconds=10))
    return n


def sequence(topic: str, msg) -> int:
    return int(msg.data) if topic == "/test/string" else int(msg.header.stamp.nanosec)


def read_with_rosbags(bag: Path) -> dict[str, list[int]]:
    seqs: dict[str, list[int]] = {t: [] for t in TOPICS}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        for connection, _timestamp, raw in reader.messages():
            seqs[connection.topic].append(sequence(connection.topic, reader.deserialize(raw, connection.msgtype)))
    return seqs


def read_with_mcap(bag: Path) -> dict[str, list[int]]:
    seqs: dict[str, list[int]] = {t: [] for t in TOPICS}
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_summary() is not None  # the summary section was written on close
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            msg = TYPESTORE.deserialize_cdr(message.data, schema.name)
            seqs[channel.topic].append(sequence(channel.topic, msg))
    return seqs


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_a_complete_readable_bag(tmp_path: Path, python: str, ros_node, sig: int) -> None:
    bag = tmp_path / "bag"
    recorder = start_recorder(python, bag)
    try:
        n = publish_all(ros_node, recorder)
        time.sleep(0.5)  # s: let the recorder take the last acknowledged samples
        recorder.send_signal(sig)
        output, _ = recorder.communicate(timeout=30.0)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, output
    assert (bag / "metadata.yaml").is_file()
    expected = {t: list(range(n)) for t in TOPICS}
    assert read_with_rosbags(bag) == expected
    assert read_with_mcap(bag) == expected
    assert f"received {n}, written {n}" in output
    metadata = (bag / "metadata.yaml").read_text()
    assert "offered_qos_profiles" in metadata and "reliability: reliable" in metadata


def test_sigkill_then_recover_loses_at_most_the_last_chunk(tmp_path: Path, python: str, ros_node) -> None:
    bag = tmp_path / "bag"
    chunk_kib = 16
    recorder = start_recorder(python, bag, "--chunk-kib", str(chunk_kib), "--flush-period", "0")
    try:
        n = publish_all(ros_node, recorder)
        time.sleep(0.5)  # s
        recorder.send_signal(signal.SIGKILL)
        recorder.communicate(timeout=30.0)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert not (bag / "metadata.yaml").exists()  # killed: nothing was closed
    with pytest.raises(Exception):  # noqa: B017 - rosbags refuses the bag (no metadata.yaml)
        with AnyReader([bag], default_typestore=TYPESTORE):
            pass
    report = recover_bag(bag)
    assert report.output == tmp_path / "bag.recovered"
    assert report.truncated and report.chunks > 0
    seqs = read_with_rosbags(report.output)
    assert read_with_mcap(report.output) == seqs
    lost = 0
    for topic, got in seqs.items():
        assert got == list(range(len(got))), f"{topic}: recovered messages are not a prefix"
        lost += n - len(got)
    # one chunk holds at most chunk_kib KiB; the smallest record here (a String) is > 40 bytes
    print(f"SIGKILL with {chunk_kib} KiB chunks: lost {lost} of {4 * n} messages")
    assert lost <= chunk_kib * 1024 // 40, f"lost {lost} of {4 * n} messages"
    assert sum(len(s) for s in seqs.values()) > 0.8 * 4 * n


def test_existing_output_is_an_error_and_untouched(tmp_path: Path, python: str) -> None:
    existing = tmp_path / "bag"
    existing.mkdir()
    (existing / "keep.txt").write_text("precious")
    result = subprocess.run([python, "-m", "mm_bringup.recorder", "--out", str(existing), "/x"],
                            env=ros_child_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "exists already; not overwriting" in result.stderr and str(existing) in result.stderr
    assert sorted(p.name for p in existing.iterdir()) == ["keep.txt"]
    assert (existing / "keep.txt").read_text() == "precious"
    a_file = tmp_path / "file"
    a_file.write_text("x")
    result = subprocess.run([python, "-m", "mm_bringup.cli", "record", "--out", str(a_file)],
                            env=ros_child_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "exists already" in result.stderr
    assert a_file.read_text() == "x"


def test_a_middleware_teardown_that_hangs_does_not_keep_the_recorder(tmp_path: Path, python: str) -> None:
    """The bag closed, a node teardown that never returns (as the middleware once did under load,
    deaf to SIGINT and SIGTERM): the recorder says so and leaves with exit code 0 within its grace."""
    from mm_bringup.recorder import SHUTDOWN_GRACE_S

    out = tmp_path / "bag"
    script = ("import time, rclpy, mm_bringup.recorder as r\n"
              "rclpy.try_shutdown = lambda **kw: time.sleep(3600)\n"
              f"raise SystemExit(r.main(['--out', {str(out)!r}, '--duration', '0.5', '/test/string']))\n")
    start = time.monotonic()
    done = subprocess.run([python, "-c", script], env=ros_child_env(), capture_output=True, text=True,
                          timeout=60)
    took = time.monotonic() - start
    assert done.returncode == 0, done.stdout + done.stderr
    assert "did not shut down" in done.stderr and "the bag was closed" in done.stderr
    assert (out / "metadata.yaml").exists()
    assert took < SHUTDOWN_GRACE_S + 30.0  # start-up, 0.5 s of recording, the grace
