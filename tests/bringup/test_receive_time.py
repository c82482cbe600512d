"""Log times are receive times: a recorder that falls behind stamps each message when DDS received
it, on wall time and on sim time (mm_bringup/receive_time.py)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from bringup_helpers import wait_for
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from mm_bringup.receive_time import SimTimeAt

pytestmark = pytest.mark.timeout(120)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def test_sim_time_at_is_the_newest_clock_received_before() -> None:
    times = SimTimeAt(keep=4)
    assert times.at(10) is None and times.newest_received_ns is None
    for received, sim in [(100, 5), (200, 6), (300, 7)]:
        times.add(received, sim)
    assert [times.at(t) for t in (50, 100, 199, 200, 250, 300, 10**9)] == [5, 5, 5, 6, 6, 7, 7]
    times.add(400, 0)  # the simulator restarted: sim time from 0, from this receive time on
    assert times.at(399) == 7 and times.at(400) == 0
    times.add(350, 1)  # the system clock stepped back: taken as received with the newest
    assert times.newest_received_ns == 400 and times.at(400) == 1
    for k in range(10):  # only the newest pairs are kept; earlier times get the oldest kept
        times.add(500 + k, 100 + k)
    assert len(times) <= 8 and times.at(0) == times.at(times.newest_received_ns - len(times) + 1)
    with pytest.raises(ValueError):
        SimTimeAt(keep=0)


@pytest.mark.parametrize("use_sim_time", [False, True], ids=["wall", "sim"])
def test_a_recorder_that_falls_behind_stamps_each_message_when_it_arrived(
        tmp_path: Path, use_sim_time: bool) -> None:
    """The recorder's node is not spun for 1 s while stamped Joy (and, on sim time, /clock) are
    published at 100 Hz; DDS receives them meanwhile. Stamping when the callback ran, as the
    recorder once did, gave up to 1 s of lag here (on sim time, the newest /clock for all)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Joy

    from mm_bringup.mcapbag import McapBagWriter
    from mm_bringup.recorder import RecorderConfig, attach_recording

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    config = RecorderConfig(out=tmp_path / "bag", topics=("/test/joy",), use_sim_time=use_sim_time)
    bag = McapBagWriter(config.out)
    recorder = rclpy.create_node("mm_test_recorder", context=context,
                                 parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)])
    source = rclpy.create_node("mm_test_source", context=context)
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    joy_pub = source.create_publisher(Joy, "/test/joy", reliable)
    clock_pub = source.create_publisher(Clock, "/clock", reliable)
    sim_epoch_ns = 1_000 * 10**9  # sim time far from wall time: a mix-up of the two shows
    t0 = time.time_ns()

    def now_ns() -> int:  # the source's time, on the recorder's clock
        return sim_epoch_ns + time.time_ns() - t0 if use_sim_time else time.time_ns()

    def publish(n: int) -> None:
        for _ in range(n):
            t = now_ns()
            if use_sim_time:
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(t, 10**9)
                clock_pub.publish(clock)
            joy = Joy(axes=[0.0] * 6, buttons=[0, 0])
            joy.header.stamp.sec, joy.header.stamp.nanosec = divmod(t, 10**9)
            joy_pub.publish(joy)
            time.sleep(0.01)

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)
    try:
        bag.open()
        stats = attach_recording(config, bag, recorder)
        wanted = [joy_pub] + ([clock_pub] if use_sim_time else [])

        def subscribed() -> bool:
            publish(1)
            return all(p.get_subscription_count() >= 1 for p in wanted)

        assert wait_for(subscribed, timeout=30.0, spin=lambda: executor.spin_once(timeout_sec=0.05)), \
            "the recorder never subscribed"
        for _ in range(20):  # what the recorder was sent so far: taken now
            executor.spin_once(timeout_sec=0.01)
        publish(100)  # 1 s that the recorder's callbacks do not run (a backlog)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert stats["/test/joy"].written >= 100
    finally:
        bag.close()
        executor.shutdown()
        recorder.destroy_node()
        source.destroy_node()
        rclpy.try_shutdown(context=context)
    (mcap_file,) = config.out.glob("*.mcap")
    lags = []
    with mcap_file.open("rb") as stream:
        for schema, _channel, message in make_reader(stream).iter_messages():
            stamp = TYPESTORE.deserialize_cdr(message.data, schema.name).header.stamp
            lags.append((message.log_time - (stamp.sec * 10**9 + stamp.nanosec)) * 1e-9)
    backlog = lags[-100:]
    # delivery on one host takes well under a millisecond; on sim time the log time is the newest
    # /clock before the message, sent just before it; 50 ms leaves room for a busy machine
    assert min(backlog) >= -0.001 and max(backlog) < 0.05, (
        f"log time - stamp over the backlog: {min(backlog):.4f} .. {max(backlog):.4f} s")
