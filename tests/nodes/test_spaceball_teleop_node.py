"""spaceball_teleop as a real process: mapping, deadman, stale timeout, NaN, flood, parameters."""

from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import Joy  # noqa: E402

MAX_LIN = 0.2  # m/s
MAX_ANG = 0.5  # rad/s
DEADBAND = 0.05
STALE_S = 0.3  # s
PARAMS = {
    "rate_hz": 50.0,
    "status_rate_hz": 10.0,
    "deadman": "hold",
    "deadman_button": 0,
    "max_linear_mps": MAX_LIN,
    "max_angular_radps": MAX_ANG,
    "deadband": DEADBAND,
    "lowpass_time_constant_s": 0.0,
    "max_linear_accel_mps2": 20.0,
    "max_angular_accel_radps2": 50.0,
    "stale_timeout_s": STALE_S,
}


class Harness:
    """The test's own node: publishes Joy, records twists and status."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("teleop_test_harness", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.joy = self.node.create_publisher(Joy, "/spacenav/joy", 10)
        self.twists: list[tuple[float, TwistStamped]] = []
        self.status: list[DiagnosticArray] = []
        self.node.create_subscription(
            TwistStamped, "/mm/ee_twist_desired", lambda m: self.twists.append((time.monotonic(), m)), 50
        )
        self.node.create_subscription(DiagnosticArray, "/mm/teleop/status", self.status.append, 10)
        self.set_params = self.node.create_client(SetParameters, "/spaceball_teleop/set_parameters")

    def spin_for(self, seconds: float, axes=None, buttons=(1, 0), rate_hz: float = 50.0) -> None:
        """Spin for ``seconds``; publish Joy at ``rate_hz`` when ``axes`` is given."""
        end = time.monotonic() + seconds
        next_pub = time.monotonic()
        while time.monotonic() < end:
            if axes is not None and time.monotonic() >= next_pub:
                self.joy.publish(Joy(axes=[float(a) for a in axes], buttons=list(buttons)))
                next_pub += 1.0 / rate_hz
            self.executor.spin_once(timeout_sec=min(0.005, 1.0 / rate_hz))

    def last_twist(self) -> list[float]:
        t = self.twists[-1][1].twist
        return [t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def harness(start_node):
    proc = start_node("mm_coordination.nodes.spaceball_teleop", PARAMS)
    h = Harness()
    deadline = time.monotonic() + 20.0
    while not h.twists and time.monotonic() < deadline:  # node up and matched
        assert proc.poll() is None, proc.log_path.read_text()
        h.spin_for(0.1)
    assert h.twists, "spaceball_teleop published nothing: " + proc.log_path.read_text()
    h.proc = proc
    yield h
    h.close()


def test_mapping_and_rate(harness: Harness) -> None:
    harness.spin_for(0.6, axes=[0.7, 0.0, 0.0, 0.0, 0.0, -0.35])
    twist = harness.last_twist()
    assert twist[0] == pytest.approx(MAX_LIN, rel=1e-6)
    assert twist[5] == pytest.approx(-(0.35 - DEADBAND) / (0.7 - DEADBAND) * MAX_ANG, rel=1e-5)
    assert twist[1:5] == pytest.approx([0, 0, 0, 0])
    assert harness.twists[-1][1].header.frame_id == "odom"
    # a fixed output rate, independent of the Joy rate (loose: a shared 2-core machine)
    start = len(harness.twists)
    harness.spin_for(1.0, axes=[0.7, 0, 0, 0, 0, 0], rate_hz=10.0)
    assert 35 <= len(harness.twists) - start <= 60


def test_deadman_released_gives_repeated_zeros(harness: Harness) -> None:
    harness.spin_for(0.3, axes=[0.7, 0, 0, 0, 0, 0], buttons=(1, 0))
    assert harness.last_twist()[0] > 0.0
    harness.spin_for(0.1, axes=[0.7, 0, 0, 0, 0, 0], buttons=(0, 0))
    start = len(harness.twists)
    harness.spin_for(0.5, axes=[0.7, 0, 0, 0, 0, 0], buttons=(0, 0))
    zeros = [m for _, m in harness.twists[start:]]
    assert len(zeros) >= 15  # repeated, not sent once
    assert all(m.twist.linear.x == 0.0 for m in zeros)


def test_stale_timeout_trips_only_when_messages_stop(harness: Harness) -> None:
    harness.spin_for(1.0, axes=[0.0] * 6)  # driver repeating zeros: not stale
    assert harness.status[-1].status[0].message == "following the spaceball"
    harness.spin_for(0.3, axes=[0.7, 0, 0, 0, 0, 0])
    assert harness.last_twist()[0] > 0.0
    stop = time.monotonic()
    harness.spin_for(STALE_S + 0.3)  # publisher goes quiet
    zero_at = next(t for t, m in harness.twists if t > stop and m.twist.linear.x == 0.0)
    assert zero_at - stop <= STALE_S + 0.15
    assert harness.last_twist() == [0.0] * 6
    assert harness.status[-1].status[0].message == "stale input"


def test_nan_axes_give_zero_and_a_reported_error(harness: Harness) -> None:
    harness.spin_for(0.3, axes=[0.7, 0, 0, 0, 0, 0])
    assert harness.last_twist()[0] > 0.0
    harness.spin_for(0.5, axes=[0.7, float("nan"), 0, 0, 0, 0])
    assert harness.last_twist() == [0.0] * 6
    assert "non-finite" in harness.status[-1].status[0].message
    harness.spin_for(0.4, axes=[0.0, 0.0, 0.0])  # too few axes
    assert harness.last_twist() == [0.0] * 6
    assert "too few axes" in harness.status[-1].status[0].message


def test_flood_is_absorbed(harness: Harness) -> None:
    """1 kHz Joy (as fast as this process can publish): output rate stays fixed, node keeps up."""
    start = len(harness.twists)
    harness.spin_for(1.0, axes=[0.7, 0, 0, 0, 0, 0], rate_hz=1000.0)
    assert 35 <= len(harness.twists) - start <= 60
    harness.spin_for(0.3)
    values = {kv.key: kv.value for kv in harness.status[-1].status[0].values}
    assert int(values["processed"]) > 0
    assert harness.proc.poll() is None


def test_invalid_parameter_is_refused(harness: Harness) -> None:
    assert harness.set_params.wait_for_service(timeout_sec=5.0)
    request = SetParameters.Request(
        parameters=[
            ParameterMsg(
                name="deadman", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="maybe")
            )
        ]
    )
    future = harness.set_params.call_async(request)
    deadline = time.monotonic() + 5.0
    while not future.done() and time.monotonic() < deadline:
        harness.executor.spin_once(timeout_sec=0.05)
    assert future.done()
    result = future.result().results[0]
    assert not result.successful and "deadman" in result.reason


def test_unplugged_device_is_deadman_released(harness: Harness) -> None:
    harness.spin_for(0.3, axes=[0.7, 0, 0, 0, 0, 0])
    assert harness.last_twist()[0] > 0.0
    harness.spin_for(0.4, axes=[], buttons=())
    assert harness.last_twist() == [0.0] * 6
    assert "unplugged" in harness.status[-1].status[0].message


def test_second_joy_publisher_refuses_motion(harness: Harness) -> None:
    intruder = harness.node.create_publisher(Joy, "/spacenav/joy", 10)
    try:
        harness.spin_for(0.8, axes=[0.7, 0, 0, 0, 0, 0])
        assert harness.last_twist() == [0.0] * 6
        assert "more than one publisher" in harness.status[-1].status[0].message
    finally:
        harness.node.destroy_publisher(intruder)
    harness.spin_for(0.8, axes=[0.7, 0, 0, 0, 0, 0])
    assert harness.last_twist()[0] > 0.0
