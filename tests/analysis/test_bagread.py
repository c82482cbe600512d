"""Bag -> RunLog on a synthetic MCAP bag with a known motion (see analysis_bag)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import analysis_bag as ab
from mm_bringup.bagread import BagReadError, read_bag
from mm_bringup.metrics import compute_metrics


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return ab.write_bag(tmp_path_factory.mktemp("bags") / "bag")


def test_bag_rebuilds_the_known_motion(bag) -> None:
    log = read_bag(bag)
    n = int(round(ab.DURATION_S * 100)) + 1
    np.testing.assert_allclose(log.t, ab.T0 + np.arange(n) * 0.01, atol=1e-9)
    tau = log.t - ab.T0
    np.testing.assert_allclose(log.base_pose, ab.base_pose(tau), atol=1e-9)  # odom at 50 Hz, interpolated
    np.testing.assert_allclose(log.q_arm, np.tile(ab.Q_ARM, (n, 1)), atol=0)  # names were shuffled
    expected = ab.ee_poses(tau)
    np.testing.assert_allclose(log.ee_pose_measured[:, :3], [p.translation for p in expected], atol=1e-9)
    np.testing.assert_allclose(log.s_star, ab.travelled(tau), atol=1e-9)
    np.testing.assert_allclose(log.s_a - log.s_star, 0.02, atol=1e-9)
    # Unstamped /cmd_vel mapped through /clock: zero at the first command, 0.3 m/s from T0 + 0.02 s on.
    np.testing.assert_allclose(log.cmd_base[:4, 0], [0.0, 0.0, ab.CMD_V, ab.CMD_V])
    np.testing.assert_allclose(log.cmd_arm[5], [0, 0, ab.CMD_JOINT3, 0, 0, 0, 0])
    np.testing.assert_allclose(log.ee_pose_desired[:, 2], tau, atol=1e-9)
    # 5 s at 20 ms rows; the repeated first chunk (a restart) adds no rows.
    assert log.ref_s.size == 251
    assert [(b.start_s, b.end_s, b.subsystem) for b in log.blocked_intervals] == [
        (pytest.approx(ab.T0 + 2.0), pytest.approx(ab.T0 + 3.0), "base")]


def test_controller_s_ref_is_held_from_its_status_and_nan_on_its_safe_state(bag) -> None:
    log = read_bag(bag)
    tau = log.t - ab.T0
    held = np.round(ab.travelled(np.floor(tau / 0.2 + 1e-9) * 0.2), 4)  # 5 Hz, printed to 0.1 mm
    safe = (tau >= 4.0 - 1e-9) & (tau < 4.2 - 1e-9)
    np.testing.assert_allclose(log.s_ref[~safe], held[~safe], atol=1e-12)
    assert np.all(np.isnan(log.s_ref[safe]))


def test_bag_metrics_match_the_construction(bag) -> None:
    metrics = compute_metrics(read_bag(bag))
    assert metrics["rms_contour_error_m"] == pytest.approx(ab.OFFSET_M, abs=1e-9)
    assert metrics["max_contour_error_m"] == pytest.approx(ab.OFFSET_M, abs=1e-9)
    assert metrics["rms_time_error_m"] == pytest.approx(ab.OFFSET_M, abs=1e-9)
    assert metrics["max_yaw_error_rad"] == pytest.approx(ab.YAW_OFFSET_RAD, abs=1e-9)
    assert metrics["max_cmd_linear_mps"] == pytest.approx(ab.CMD_V)
    assert metrics["max_cmd_angular_radps"] == pytest.approx(abs(ab.CMD_W))
    assert metrics["max_cmd_joint_radps"] == pytest.approx(ab.CMD_JOINT3)
    assert metrics["final_path_progress"] == pytest.approx(1.0)
    assert metrics["path_length_s"] == pytest.approx(ab.SPEED * 4.0)
    (block,) = metrics["blocked_intervals"]
    assert block["error_growth_m"] == pytest.approx(0.0, abs=1e-9)
    assert block["rest_latency_s"] == pytest.approx(0.01, abs=0.005)  # a step stop, one sample of differencing
    assert block["resume_latency_s"] == pytest.approx(0.0, abs=0.005)


def test_run_json_next_to_the_bag_names_scenario_and_method(tmp_path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    ab.write_bag(run / "bag", skip=("/sim/status", "/cmd_vel", "/mm/perceptive_reference"))
    (run / "run.json").write_text(json.dumps({"scenario": "e1_straight_line_obstacle", "method": "perceptive"}))
    log = read_bag(run / "bag")
    assert (log.scenario, log.method) == ("e1_straight_line_obstacle", "perceptive")
    assert log.blocked_intervals == ()
    assert np.all(np.isnan(log.cmd_base)) and np.all(np.isnan(log.s_star))


def test_odom_is_used_without_ground_truth(tmp_path) -> None:
    log = read_bag(ab.write_bag(tmp_path / "bag", odom_topic="/odom"))
    np.testing.assert_allclose(log.base_pose, ab.base_pose(log.t - ab.T0), atol=1e-9)


@pytest.mark.parametrize(
    ("skip", "match"),
    [
        (("/mm/plan",), r"bag: topic /mm/plan is missing"),
        (("/joint_states",), r"bag: topic /joint_states is missing"),
        (("/ground_truth/odom",), r"topic /odom is missing or empty \(base pose; /ground_truth/odom"),
    ],
)
def test_missing_topic_names_topic_and_bag(tmp_path, skip, match) -> None:
    bag = ab.write_bag(tmp_path / "bag", skip=skip)
    with pytest.raises(BagReadError, match=match) as info:
        read_bag(bag)
    assert str(bag) in str(info.value)


def test_not_a_bag_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(BagReadError, match="no such bag directory"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagReadError, match=r"empty: not a readable rosbag2 bag"):
        read_bag(tmp_path / "empty")


def test_missing_arm_joint_is_named(tmp_path) -> None:
    bag = ab.write_bag(tmp_path / "bag", drop_joint="arm_joint_4")
    with pytest.raises(BagReadError, match=r"topic /joint_states has fewer than 2 messages .*arm_joint_4"):
        read_bag(bag)


def test_arguments_override_run_json(tmp_path, bag) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(bag, copy)
    (tmp_path / "run.json").write_text(json.dumps({"scenario": "from_json", "method": "perceptive"}))
    log = read_bag(copy, scenario="x", method="traditional")
    assert (log.scenario, log.method) == ("x", "traditional")


def test_fallback_fk_agrees_with_the_default_fk() -> None:
    from mm_bringup.bagread import _default_fk, _pinocchio_fk

    rng = np.random.default_rng(5)
    default, fallback = _default_fk(), _pinocchio_fk()
    for _ in range(5):
        base = rng.uniform([-2, -2, -np.pi], [2, 2, np.pi])
        q = rng.uniform(-1.5, 1.5, 7)
        a, b = default(base, q), fallback(base, q)
        np.testing.assert_allclose(a[:3], b[:3], atol=1e-12)
        assert abs(abs(np.dot(a[3:], b[3:])) - 1.0) < 1e-12  # same rotation (q or -q)
    # Independent check of the base part: moving the base by (dx, dy) moves the EE by (dx, dy).
    q = rng.uniform(-1.5, 1.5, 7)
    shift = fallback(np.array([0.7, -0.2, 0.4]), q)[:3] - fallback(np.array([0.0, 0.0, 0.4]), q)[:3]
    np.testing.assert_allclose(shift, [0.7, -0.2, 0.0], atol=1e-12)


def test_plans_of_operator_stops_are_joined_each_cut_where_the_robot_left_it(tmp_path) -> None:
    """Two plans (an operator stop between them): the first is cut just past the s* reached on it,
    the second continues s; s* of each plan lands on the joined path."""
    from mm_bringup import bagread
    from mm_coordination.nodes.convert import table_msg
    from mm_coordination.nodes.perceptive_reference import REFERENCE_FIELDS
    from mm_coordination.nodes.plan_wire import PLAN_FIELDS, plan_chunk_msg
    from mm_coordination.plan import Plan

    def plan(t0: float, n: int, x0: float) -> Plan:
        rows = np.zeros((n, len(PLAN_FIELDS)))
        rows[:, PLAN_FIELDS.index("s")] = 0.01 * np.arange(n)
        rows[:, PLAN_FIELDS.index("t")] = t0 + 0.1 * np.arange(n)
        rows[:, PLAN_FIELDS.index("ee_x")] = x0 + 0.01 * np.arange(n)
        rows[:, PLAN_FIELDS.index("ee_qw")] = 1.0
        out = Plan()
        out.append_rows(rows)
        return out

    first, second = plan(1.0, 30, 0.0), plan(5.0, 10, 0.105)  # the robot stopped at x = 0.105
    messages = [bagread._Message(0, plan_chunk_msg(first, 0, 20)), bagread._Message(0, plan_chunk_msg(first, 20)),
                bagread._Message(0, plan_chunk_msg(second, 0))]

    def reference(stamp: float, s_star: float, plan_t0: float):
        row = np.array([[stamp, s_star, s_star, s_star, 0.0, 0.0, plan_t0]])
        return bagread._Message(int(stamp * 1e9), table_msg(REFERENCE_FIELDS, row))

    refs = [reference(2.0, 0.05, 1.0), reference(3.0, 0.095, 1.0), reference(6.0, 0.02, 5.0)]
    def clock(receive_ns: int) -> float:  # the rows carry stamps: not called
        return receive_ns * 1e-9
    ref_times, ref_rows = bagread._labelled_rows(refs, clock)
    reached = bagread._reached(ref_rows)
    assert reached == {1.0: 0.095, 5.0: 0.02}
    s, t, pose, offsets = bagread._plan(messages, tmp_path, reached)
    assert len(s) == 11 + 10  # rows 0..10 of the first plan (s 0..0.10), all of the second
    assert np.all(np.diff(s) > 0) and np.all(np.diff(t) > 0)
    assert pose[10, 0] == pytest.approx(0.10) and pose[11, 0] == pytest.approx(0.105)
    assert offsets[0] == (1.0, 0.0) and offsets[1][1] == pytest.approx(0.10 + 1e-6)
    out = bagread._perceptive(ref_times, ref_rows, np.array([2.0, 3.0, 6.0]), offsets)
    assert out["s_star"].tolist() == pytest.approx([0.05, 0.095, 0.02 + 0.10 + 1e-6])


def test_window_resends_in_a_bag_begin_no_plan_and_unnamed_chunks_still_read(tmp_path) -> None:
    """motion_plan re-sends its window when a reader matches (the recorder hears each): rows it
    already has, of the same plan. A recorder that joined mid-plan begins with a window, named by
    the plan's start, not its first row's t. Bags of chunks without names read as before."""
    from mm_bringup import bagread
    from mm_coordination.nodes.convert import table_msg
    from mm_coordination.nodes.plan_wire import PLAN_FIELDS, plan_chunk_msg
    from mm_coordination.plan import Plan

    def plan(t0: float, n: int) -> Plan:
        rows = np.zeros((n, len(PLAN_FIELDS)))
        rows[:, PLAN_FIELDS.index("s")] = 0.01 * np.arange(n)
        rows[:, PLAN_FIELDS.index("t")] = t0 + 0.1 * np.arange(n)
        out = Plan()
        out.append_rows(rows)
        return out

    def unnamed(p: Plan, start: int, stop: int | None = None):
        return bagread._Message(0, table_msg(PLAN_FIELDS, p.to_rows(start, stop), first_row=start))

    def chunk(p: Plan, start: int, stop: int | None = None, window: bool = False):
        return bagread._Message(0, plan_chunk_msg(p, start, stop, window=window))

    first, second = plan(1.0, 30), plan(5.0, 10)
    named = [chunk(first, 0, 20), chunk(first, 5, 20, window=True), chunk(first, 20),
             chunk(first, 12, 30, window=True), chunk(second, 0, 4), chunk(second, 0, 4, window=True),
             chunk(second, 4)]
    old = [unnamed(first, 0, 20), unnamed(first, 20), unnamed(second, 0, 4), unnamed(second, 4)]
    for messages in (named, old):
        plans = bagread._plans(messages, tmp_path)
        assert [(name, len(rows)) for name, rows in plans] == [(1.0, 30), (5.0, 10)]
        assert [row["t"] for row in plans[0][1]] == pytest.approx(1.0 + 0.1 * np.arange(30))
    late = bagread._plans([chunk(first, 10, 30, window=True), chunk(second, 0)], tmp_path)
    assert [(name, len(rows)) for name, rows in late] == [(1.0, 20), (5.0, 10)]
