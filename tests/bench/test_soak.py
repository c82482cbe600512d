"""Soak script: stream comparison, recorder summary parsing, graph override, and a short real run."""

from __future__ import annotations

import argparse
import json

import pytest
from pathlib import Path

from mm_bringup import soak
from mm_bringup.launcher import default_config_path
from mm_bringup.graph_config import load_graph_config


def test_identical_streams_lose_nothing() -> None:
    row = soak.compare_streams([1, 2, 3, 4], [1, 2, 3, 4])
    assert (row["published"], row["recorded"], row["lost"], row["extra"]) == (4, 4, 0, 0)
    assert row["anchor"]


def test_start_edges_are_aligned_at_a_unique_message() -> None:
    # the counter saw two messages before the recorder subscribed, the recorder one the counter missed
    row = soak.compare_streams([7, 7, 10, 11, 12], [9, 10, 11, 12])
    assert (row["skipped_published"], row["skipped_recorded"]) == (2, 1)
    assert (row["published"], row["lost"], row["extra"]) == (3, 0, 0)


def test_a_message_missing_from_the_bag_is_lost() -> None:
    row = soak.compare_streams([1, 2, 3, 4, 5], [1, 2, 4, 5])
    assert row["lost"] == 1 and row["lost_at"] == [2] and row["extra"] == 0


def test_repeated_identical_messages_are_counted_as_a_multiset() -> None:
    row = soak.compare_streams([1, 0, 0, 0, 2], [1, 0, 0, 2])
    assert row["lost"] == 1
    assert not soak.compare_streams([0, 0], [0, 0])["anchor"]


def test_recorder_summary_lines_are_parsed() -> None:
    text = ("noise\nmm record: /tmp/b: 12 messages\n  /cmd_vel [geometry_msgs/msg/Twist]: received 7, written 7\n"
            "  /odom [nav_msgs/msg/Odometry]: received 5, written 4, FAILED 1\n")
    assert soak.parse_recorder_summary(text) == {
        "/cmd_vel": {"received": 7, "written": 7}, "/odom": {"received": 5, "written": 4}}


def test_soak_graph_drives_joy_player_with_a_long_seeded_profile() -> None:
    config = soak.soak_graph_config(load_graph_config(default_config_path()), 600.0, 3, 200.0)
    joy = dict(config.node("joy_player").parameters)
    assert joy["profile"] == "seeded_human"
    assert json.loads(joy["profile_params"]) == {"seed": 3, "duration": 630.0}
    assert dict(config.node("pybullet_sim").parameters)["state_rate_hz"] == 200.0


def test_existing_output_is_refused(tmp_path: Path) -> None:
    args = argparse.Namespace(minutes=0.1, out=tmp_path, config=None, seed=0, sample_period=5.0, state_rate=200.0)
    assert soak.run(args) == 2


def test_short_soak_writes_its_summary(tmp_path: Path) -> None:
    out = tmp_path / "soak"
    summary = soak.soak(out, minutes=0.1, config_path=default_config_path(), sample_period_s=1.0,
                        state_rate_hz=200.0, verbose=False)
    assert json.loads((out / "soak.json").read_text()) == json.loads(json.dumps(summary))
    for key in ("duration_s", "aggregate_rate_hz", "lost_messages", "topics", "processes"):
        assert key in summary
    assert {"/joint_states", "/cmd_vel", "/arm/joint_velocity_command", "/spacenav/joy"} <= set(summary["topics"])
    assert {"pybullet_sim", "coordination_controller", "recorder"} <= set(summary["processes"])
    assert not summary["node_deaths"]
    for row in summary["processes"].values():
        assert row["rss_max_mb"] >= row["rss_start_mb"] > 0.0


def test_faults_make_the_killed_nodes_respawn() -> None:
    config = soak.soak_graph_config(load_graph_config(default_config_path()), 60.0, 0, None, faults=True)
    for name in ("pybullet_sim", "spaceball_teleop", "motion_plan", "perceptive_reference", "coordination_controller"):
        spec = config.node(name)
        assert spec.respawn and not spec.required, name


def test_time_to_a_safe_stop_counts_from_the_fault_to_lasting_zeros() -> None:
    from mm_bringup.soak_faults import safe_stop_after

    ms = 1_000_000
    # commands every 10 ms: non-zero until 150 ms after the fault at 1000 ms, then zeros
    commands = [(t * ms, t >= 1150) for t in range(900, 2000, 10)]
    assert safe_stop_after(commands, 1000 * ms, 300 * ms, 10_000 * ms) == pytest.approx(0.14)
    # a silence counts as stopped (a dead controller: the stand-in's watchdogs stop the robot)
    silent = [(t * ms, False) for t in range(900, 1050, 10)] + [(1600 * ms, False)]
    assert safe_stop_after(silent, 1000 * ms, 300 * ms, 10_000 * ms) == pytest.approx(0.04)
    # never zero for long enough: no stop
    moving = [(t * ms, t % 200 == 0) for t in range(900, 20_000, 10)]
    assert safe_stop_after(moving, 1000 * ms, 300 * ms, 5_000 * ms) == float("inf")
