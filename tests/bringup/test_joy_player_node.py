"""The joy player node: publishes /spacenav/joy, follows /clock on sim time, deadman, stop at the end."""

from __future__ import annotations

import subprocess
import time

import pytest
from bringup_helpers import ros_child_env, wait_for

pytestmark = pytest.mark.timeout(120)


def start_player(python: str, *params: str) -> subprocess.Popen:
    args = [python, "-m", "mm_bringup.joy_player", "--ros-args"]
    for param in params:
        args += ["-p", param]
    return subprocess.Popen(args, env=ros_child_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop(process: subprocess.Popen) -> str:
    process.terminate()
    try:
        output, _ = process.communicate(timeout=20.0)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
    return output


def test_player_follows_sim_time_and_stops_at_the_end(python: str, ros_node) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Joy

    received: list[Joy] = []
    ros_node.create_subscription(Joy, "/spacenav/joy", received.append, 1000)
    clock_pub = ros_node.create_publisher(Clock, "/clock", 10)
    player = start_player(python, "use_sim_time:=true", "profile:=straight_line",
                          'profile_params:="{axis: 2, level: 0.6, start_delay: 0.0, duration: 2.0, ramp: 0.0, tail: 0.0}"',
                          "rate_hz:=50.0", "deadman_button:=1", "on_end:=stop")
    try:
        sim_ns = 100 * 10**9  # sim time starts at 100 s
        step_ns = 10**7  # 10 ms of sim time per /clock message

        def publish_clock() -> None:
            clock_pub.publish(Clock(clock=Time(sec=sim_ns // 10**9, nanosec=sim_ns % 10**9)))

        # the player's clock subscription must be up before sim time starts to run
        assert wait_for(lambda: clock_pub.get_subscription_count() >= 1 and
                        ros_node.count_publishers("/spacenav/joy") >= 1, timeout=30.0, spin=ros_node.spin), stop(player)
        for _ in range(50):  # hold sim time still while the player starts: it publishes at most once
            publish_clock()
            ros_node.spin(0.01)
        wall_start = time.monotonic()
        for _ in range(300):  # 3 s of sim time, ~5 x real time where the player keeps up
            sim_ns += step_ns
            publish_clock()
            ros_node.spin(0.002)
            if received:  # held while the player lags its 50 Hz since its first message (a loaded
                # machine: a sim time that ran on without it once left 56 messages instead of ~101)
                first = received[0].header.stamp.sec + received[0].header.stamp.nanosec * 1e-9
                due = min(100, int((sim_ns * 1e-9 - first) / 0.02 + 1e-6))
                wait_for(lambda due=due: len(received) >= due, timeout=1.0, spin=ros_node.spin)
        wall_s = time.monotonic() - wall_start
        for _ in range(50):  # drain, sim time frozen
            ros_node.spin(0.02)
        count_at_end = len(received)
        for _ in range(50):  # 1 s wall with sim time frozen: nothing more
            ros_node.spin(0.02)
    finally:
        output = stop(player)
    assert len(received) == count_at_end, output
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in received]
    assert all(100.0 <= s <= 103.1 for s in stamps), (stamps[:3], stamps[-3:])  # sim stamps, not wall time
    # 2 s of profile at 50 Hz of sim time: ~101 messages, published in ~wall_s < 2 s of wall time
    assert 70 <= len(received) <= 105, (len(received), wall_s, output)
    assert stamps[-1] - stamps[0] == pytest.approx(2.0, abs=0.1)
    assert all(m.buttons[1] == 1 and m.buttons[0] == 0 for m in received)  # deadman held
    moving = [m for m in received if m.axes[2] != 0.0]
    assert moving and all(m.axes[2] == pytest.approx(0.6) and len(m.axes) == 6 for m in moving)


def test_player_sends_zeros_after_the_end_when_asked(python: str, ros_node) -> None:
    from sensor_msgs.msg import Joy

    received: list[Joy] = []
    ros_node.create_subscription(Joy, "/spacenav/joy", received.append, 1000)
    player = start_player(python, "profile:=hold_still", 'profile_params:="{duration: 0.2}"', "on_end:=zeros",
                          "rate_hz:=20.0")
    try:
        assert wait_for(lambda: len(received) >= 30, timeout=40.0, spin=ros_node.spin), stop(player)
    finally:
        output = stop(player)
    assert "profile ended" in output
    assert all(tuple(m.axes) == (0.0,) * 6 and tuple(m.buttons) == (0, 0) for m in received)


def test_player_rejects_a_bad_profile(python: str, tmp_path) -> None:
    result = subprocess.run([python, "-m", "mm_bringup.joy_player", "--ros-args", "-p",
                             f"file:={tmp_path / 'missing.csv'}"], env=ros_child_env(), capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2 and "missing.csv: no such joy profile file" in result.stderr
