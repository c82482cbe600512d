"""The measured state: odometry jumps are rejected; the first pose after a silence is a driver
restart, a silence the node slept through is not."""

from __future__ import annotations

import math

import pytest
from nav_msgs.msg import Odometry

from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.convert import MessageError
from mm_coordination.nodes.state import MeasuredState

ARM = WholeBodyModel().params.arm_joints


def _odom(x: float, yaw: float = 0.0) -> Odometry:
    msg = Odometry()
    msg.pose.pose.position.x = x
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    return msg


def test_a_jumped_stream_stays_rejected_however_long_it_lasts() -> None:
    state = MeasuredState(ARM)
    state.on_odom(_odom(1.5), 0.0)
    for k in range(1, 300):  # 3 s of a 2 m jump at 100 Hz: never a silence
        with pytest.raises(MessageError, match="jumped"):
            state.on_odom(_odom(3.5), 0.01 * k)
    assert state.base_pose[0] == 1.5 and state.odom_restarts == 0
    assert state.plan_in_frame(-100.0)  # no restart: every plan is in the frame


def _stream(state: MeasuredState, x: float, t0: float, n: int = 10) -> None:
    for k in range(n):
        state.on_odom(_odom(x), t0 + 0.01 * k)


def _awake(state: MeasuredState, t0: float, t1: float, period_s: float = 0.01) -> None:
    """The node's timer ticks from ``t0`` until before ``t1`` [s]: it is awake to hear /odom."""
    for k in range(int(round((t1 - t0) / period_s))):
        state.tick(t0 + period_s * k)


def test_a_jump_after_a_silence_is_an_odometry_restart() -> None:
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    _stream(state, 1.5, -0.2)
    state.on_odom(_odom(1.5, yaw=3.0), 0.0)
    state.on_odom(_odom(1.6, yaw=-3.0), 0.01)  # small steps: yaw stays unwrapped (continuous)
    assert state.base_pose[2] == pytest.approx(2.0 * math.pi - 3.0)
    _awake(state, 0.01, 0.9)
    with pytest.raises(MessageError):
        state.on_odom(_odom(0.0), 0.9)  # 0.89 s of silence: still a jump
    _awake(state, 0.9, 2.0)
    state.on_odom(_odom(0.0, yaw=0.1), 2.0)  # the driver restarted at its origin
    assert state.odom_restarts == 1 and state.t_odom_restart == 2.0
    assert state.base_pose.tolist() == pytest.approx([0.0, 0.0, 0.1])  # taken as is, not unwrapped
    assert state.t_frame_start == 0.9  # the last message before the silence (a rejected one counts)
    assert not state.plan_in_frame(0.5)  # begun in the old frame (even at the same place)
    assert state.plan_in_frame(1.6) and state.plan_in_frame(2.02)  # begun with the restart (late seen here)
    state.on_odom(_odom(0.01), 2.01)
    assert state.odom_restarts == 1


def test_any_pose_after_a_silence_is_a_restart_even_without_a_jump() -> None:
    """A robot near its odometry origin: the restart's jump is small, the old frame gone all the same."""
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    _stream(state, 0.2, 0.0)
    _awake(state, 0.09, 1.5)
    state.on_odom(_odom(0.0), 1.5)
    assert state.odom_restarts == 1 and not state.plan_in_frame(0.0)


def test_nodes_that_end_the_silence_on_different_messages_agree_on_the_frame() -> None:
    """A restarted driver sends one message, waits 1.5 s, then streams. One node got the lone
    message (restart at 10.0), the other did not (restart at 11.5): a plan motion_plan began at its
    restart (10.02) counts for both, a plan of the old frame (8.0) for neither."""
    early, late = MeasuredState(ARM), MeasuredState(ARM)
    for state in (early, late):
        _stream(state, 1.0, 8.0)  # the old stream, last message at 8.09
        _awake(state, 8.09, 11.5)
    early.on_odom(_odom(0.0), 10.0)
    _stream(early, 0.0, 11.5)
    _stream(late, 0.0, 11.5)
    assert early.odom_restarts == late.odom_restarts == 1
    for state in (early, late):
        assert state.plan_in_frame(10.02) and not state.plan_in_frame(8.0)


def test_a_lone_message_before_the_stream_is_no_restart() -> None:
    """A driver (the stand-in) that publishes once at start-up, then waits before its stream."""
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    state.on_odom(_odom(0.0), 0.0)
    _stream(state, 0.0, 3.0)
    assert state.odom_restarts == 0


def test_the_silence_is_measured_between_receive_times_not_callbacks() -> None:
    """Behind a backlog, the callbacks of the silence's last message and of the driver's first new
    one run 10 ms apart; they were received 1.5 s apart: an odometry restart, not a jump."""
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    for k in range(10):
        state.on_odom(_odom(1.2), 5.0 + 0.01 * k, received_s=3.5 + 0.01 * k)
    state.on_odom(_odom(0.0), 5.1, received_s=5.09)
    assert state.odom_restarts == 1 and state.base_pose[0] == 0.0
    assert state.t_frame_start == pytest.approx(3.59)  # the frame began at the silence, as received


def test_a_stall_of_the_node_itself_is_no_odometry_restart() -> None:
    """The node did not run for 1.5 s (a busy machine, SIGSTOP) while the driver streamed on: the
    first pose it hears after is the robot 0.3 m on, no restart; the plans held stay in the frame."""
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    _stream(state, 1.0, 0.0, n=50)
    state.on_odom(_odom(1.3), 1.99)  # no tick since 0.49 s
    assert state.odom_restarts == 0 and state.base_pose[0] == 1.3 and state.plan_in_frame(0.0)
    _awake(state, 2.0, 3.2)  # awake and nothing heard for 1.2 s: the driver's silence
    state.on_odom(_odom(0.0), 3.2)
    assert state.odom_restarts == 1 and not state.plan_in_frame(0.0)


def test_a_stall_cut_into_short_gaps_by_a_lagging_clock_is_no_restart() -> None:
    """After a stall on sim time the node's clock catches up late: the first callback runs on the
    stale clock (its wall age puts the message 2.5 s before the previous one), the next on the
    caught-up clock. Receive times never run backwards, so the silence is what the node slept."""
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    for k in range(50):
        state.on_odom(_odom(1.0), 0.01 * k, received_s=0.01 * k)
    state.on_odom(_odom(1.0), 0.5, received_s=-2.0)  # stale now 0.5, wall age 2.5 s
    state.on_odom(_odom(1.5), 3.0, received_s=2.99)  # the clock caught up: 2.5 s slept
    assert state.odom_restarts == 0 and state.base_pose[0] == 1.5


def test_a_message_received_before_a_stall_and_taken_after_it_makes_no_silence() -> None:
    """The node took a message in at 0.49 s and stalled for 2.5 s before its callback ran; a tick
    ended the stall before that callback. The sleep lies between that message and the next one."""
    state = MeasuredState(ARM, odom_restart_gap_s=1.0)
    for k in range(50):
        state.on_odom(_odom(1.0), 0.01 * k, received_s=0.01 * k)
    state.tick(3.0)  # the stall ends (a timer)
    state.on_odom(_odom(1.0), 3.0, received_s=0.495)  # received before the stall
    state.on_odom(_odom(1.5), 3.01, received_s=3.0)
    assert state.odom_restarts == 0 and state.base_pose[0] == 1.5


def test_received_on_clock_is_now_less_the_wall_time_since_the_message_arrived() -> None:
    import time

    import rclpy

    from mm_coordination.nodes.lifecycle import received_on_clock

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("received_on_clock_test", context=context)
        now = node.get_clock().now().nanoseconds * 1e-9
        received = received_on_clock(node, {"received_timestamp": int((time.time() - 0.4) * 1e9)})
        assert now - 0.45 < received < now - 0.35
        assert received_on_clock(node, {}) >= now  # no receive time: now
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize("info, expected", [
    ({"received_timestamp": 1_700_000_000_123_456_789}, 1_700_000_000_123_456_789),
    ({"received_timestamp": 0}, None),  # an rmw that leaves it unset
    ({}, None),
    (None, None),
    ({"received_timestamp": "garbage"}, None),
])
def test_received_wall_ns_reads_the_receive_time_or_says_there_is_none(info: object, expected: int | None) -> None:
    from mm_coordination.nodes.lifecycle import received_wall_ns

    assert received_wall_ns(info) == expected
