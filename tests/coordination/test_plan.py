"""Plan store, path parameter and streaming generator (mm_coordination.plan, mm_coordination.path)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from mm_coordination.model import WholeBodyModel
from mm_coordination.path import distance_to_polyline, matrix_from_quat, path_increment, quat_from_matrix, quat_slerp
from mm_coordination.plan import (
    COL_D,
    COL_S,
    COL_T,
    ROW_SIZE,
    SL_BASE,
    SL_P_EE_A,
    SL_P_EE_W,
    SL_Q_ARM,
    SL_QUAT_EE_A,
    SL_QUAT_EE_W,
    Plan,
    PlanConfig,
    PlanError,
    PlanGenerator,
    plan_id,
    same_plan,
)


@pytest.fixture(scope="module")
def model() -> WholeBodyModel:
    return WholeBodyModel()


@pytest.fixture(scope="module")
def lateral_plan(model: WholeBodyModel) -> Plan:
    """E1-like: 3 s of EE motion along world y with a slow yaw, at 100 Hz."""
    gen = PlanGenerator(model)
    for k in range(300):
        ramp = min(k / 50.0, 1.0)
        gen.push(np.array([0.0, 0.1 * ramp, 0.0, 0.0, 0.0, 0.1 * ramp]), 0.01)
        gen.set_progress(gen.plan.s_end)
    return gen.plan


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3))


def test_quat_from_matrix_matches_pinocchio() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        rot = random_rotation(rng)
        ours = quat_from_matrix(rot)
        ref = pin.Quaternion(rot).coeffs()  # (x, y, z, w)
        assert min(np.abs(ours - ref).max(), np.abs(ours + ref).max()) < 1e-12
        np.testing.assert_allclose(matrix_from_quat(ours), rot, atol=1e-12)


def test_slerp_constant_angular_speed() -> None:
    rng = np.random.default_rng(3)
    r0 = random_rotation(rng)
    step = pin.exp3(np.array([0.0, 0.9, 0.3]))
    q0, q1 = quat_from_matrix(r0), quat_from_matrix(step @ r0)
    for alpha in (0.0, 0.25, 0.5, 1.0):
        r_alpha = matrix_from_quat(quat_slerp(q0, q1, alpha))
        expected = pin.exp3(alpha * np.array([0.0, 0.9, 0.3])) @ r0
        np.testing.assert_allclose(r_alpha, expected, atol=1e-12)


def test_path_increment_counts_rotation_through_length() -> None:
    assert path_increment(np.zeros(3), np.array([0.0, 0.0, 0.5]), 0.3) == pytest.approx(0.15)
    assert path_increment(np.array([0.03, 0.04, 0.0]), np.zeros(3), 0.3) == pytest.approx(0.05)
    assert path_increment(np.array([0.3, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), 0.4) == pytest.approx(0.5)


def test_distance_to_polyline_known_geometry() -> None:
    verts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    pts = np.array([[0.5, 0.2, 0.0], [1.3, 0.5, 0.0], [-1.0, 0.0, 0.0], [2.0, 2.0, 0.0]])
    np.testing.assert_allclose(distance_to_polyline(pts, verts), [0.2, 0.3, 1.0, math.sqrt(2.0)], atol=1e-12)


def test_pure_rotation_advances_s(model: WholeBodyModel) -> None:
    gen = PlanGenerator(model, PlanConfig(characteristic_length_m=0.3))
    omega = 0.2  # rad/s about world z
    for _ in range(100):
        result = gen.push(np.array([0.0, 0.0, 0.0, 0.0, 0.0, omega]), 0.01)
        gen.set_progress(gen.plan.s_end)
        assert result.appended
    scale = np.prod([1.0])  # no saturation expected at this rate
    assert gen.plan.s_end == pytest.approx(0.3 * omega * 1.0 * scale, rel=1e-9)
    p = gen.plan.rows[:, SL_P_EE_W]
    assert np.abs(p - p[0]).max() < 1e-9  # the position did not move


def test_plan_replay_through_fk_reproduces_reference(model: WholeBodyModel, lateral_plan: Plan) -> None:
    rows = lateral_plan.rows
    assert len(lateral_plan) == 300  # the first push (ramp 0) is a zero twist: no sample
    for i in range(0, len(rows), 7):
        row = rows[i]
        pose = model.ee_pose_in_world(row[SL_BASE], row[SL_Q_ARM])
        assert np.linalg.norm(pose.translation - row[SL_P_EE_W]) < 1e-3  # m
        rot_ref = matrix_from_quat(row[SL_QUAT_EE_W])
        assert np.linalg.norm(pin.log3(rot_ref @ pose.rotation.T)) < 2e-3  # rad
        pose_a = model.ee_pose_in_arm_base(row[SL_Q_ARM])
        np.testing.assert_allclose(pose_a.translation, row[SL_P_EE_A], atol=1e-12)
        np.testing.assert_allclose(matrix_from_quat(row[SL_QUAT_EE_A]), pose_a.rotation, atol=1e-12)
    # the reference path itself is the integrated operator twist: a straight line along y
    p = rows[:, SL_P_EE_W]
    assert np.abs(p[:, 0] - p[0, 0]).max() < 1e-12 and np.abs(p[:, 2] - p[0, 2]).max() < 1e-12
    expected_y = sum(0.1 * min(k / 50.0, 1.0) * 0.01 for k in range(300))
    assert p[-1, 1] - p[0, 1] == pytest.approx(expected_y, abs=1e-12)  # no saturation at this speed


def test_base_plan_is_nonholonomic_and_d_is_signed_distance(lateral_plan: Plan) -> None:
    rows = lateral_plan.rows
    base = rows[:, SL_BASE]
    dx, dy = np.diff(base[:, 0]), np.diff(base[:, 1])
    mid = 0.5 * (base[1:, 2] + base[:-1, 2])
    lateral = dx * np.sin(mid) - dy * np.cos(mid)
    assert np.abs(lateral).max() < 1e-8
    dd = np.diff(rows[:, COL_D])
    np.testing.assert_allclose(dd, dx * np.cos(mid) + dy * np.sin(mid), atol=1e-9)


def test_interpolation_exact_at_samples_and_linear_between(lateral_plan: Plan) -> None:
    rows = lateral_plan.rows
    for i in (0, 17, 150, len(rows) - 1):
        point = lateral_plan.at(float(rows[i, COL_S]))
        np.testing.assert_allclose(point.row[:27], rows[i, :27], atol=1e-12)
    i = 120
    s_mid = 0.5 * (rows[i, COL_S] + rows[i + 1, COL_S])
    point = lateral_plan.at(s_mid)
    np.testing.assert_allclose(point.p_ee_in_world, 0.5 * (rows[i, SL_P_EE_W] + rows[i + 1, SL_P_EE_W]), atol=1e-12)
    np.testing.assert_allclose(point.q_arm, 0.5 * (rows[i, SL_Q_ARM] + rows[i + 1, SL_Q_ARM]), atol=1e-12)
    r0 = matrix_from_quat(rows[i, SL_QUAT_EE_W])
    r1 = matrix_from_quat(rows[i + 1, SL_QUAT_EE_W])
    rm = matrix_from_quat(point.quat_ee_in_world)
    half = 0.5 * pin.log3(r1 @ r0.T)
    np.testing.assert_allclose(rm, pin.exp3(half) @ r0, atol=1e-9)
    # clamped outside
    assert lateral_plan.at(-1.0).s == rows[0, COL_S]
    assert lateral_plan.at(1e3).s == rows[-1, COL_S]


def test_velocity_columns_are_segment_differences(lateral_plan: Plan) -> None:
    rows = lateral_plan.rows
    i = 200
    dt = rows[i + 1, COL_T] - rows[i, COL_T]
    point = lateral_plan.at(0.5 * (rows[i, COL_S] + rows[i + 1, COL_S]))
    np.testing.assert_allclose(point.qdot_arm, (rows[i + 1, SL_Q_ARM] - rows[i, SL_Q_ARM]) / dt, atol=1e-9)
    assert point.sdot == pytest.approx((rows[i + 1, COL_S] - rows[i, COL_S]) / dt, rel=1e-9)
    np.testing.assert_allclose(point.base_velocity[0], (rows[i + 1, COL_D] - rows[i, COL_D]) / dt, atol=1e-9)


def test_rows_round_trip_and_rebuild_from_chunks(lateral_plan: Plan) -> None:
    flat_chunks = [(start, lateral_plan.to_rows(start, start + 64).ravel()) for start in range(0, len(lateral_plan), 50)]
    rebuilt = Plan(capacity=4)
    for start, flat in flat_chunks:  # chunks of 64 every 50: overlapping, as a re-sent stream would be
        rebuilt.append_rows(flat, start_index=start)
    assert len(rebuilt) == len(lateral_plan)
    np.testing.assert_array_equal(rebuilt.rows, lateral_plan.rows)
    with pytest.raises(PlanError, match="gap"):
        Plan().append_rows(lateral_plan.to_rows(10, 20), start_index=10)
    with pytest.raises(PlanError, match="strictly increasing"):
        rebuilt.append_rows(lateral_plan.to_rows(0, 3))
    with pytest.raises(PlanError, match="multiple"):
        Plan().append_rows(np.zeros(ROW_SIZE + 1))
    bad = lateral_plan.to_rows(0, 2)
    bad[1, 5] = np.nan
    with pytest.raises(PlanError, match="non-finite"):
        Plan().append_rows(bad)


def test_a_plan_forgets_the_rows_behind_and_keeps_its_indices_name_and_values(model: WholeBodyModel) -> None:
    gen = PlanGenerator(model, PlanConfig(capacity=64))
    full = Plan()
    window = Plan(capacity=64)
    name = None
    s_probe = []
    for k in range(6000):  # 60 s at 100 Hz, one plan
        gen.push(np.array([0.05 * math.cos(k / 700.0), 0.05, 0.0, 0.0, 0.0, 0.05]), 0.01)
        gen.set_progress(gen.plan.s_end)
        full.append_rows(gen.plan.to_rows(full.end_index), start_index=full.end_index)
        window.append_rows(gen.plan.to_rows(window.end_index), start_index=window.end_index)
        gen.plan.forget_before(gen.plan.s_end)  # the generator needs only its last row
        keep = window.s_end - 0.2
        window.forget_before(keep)
        name = name if name is not None else plan_id(window)
        s_probe.append(keep + 0.05)
        assert window.s[0] <= max(keep, 0.0)  # the segment containing s stays
    assert plan_id(window) == name == plan_id(full) and same_plan(window, name)
    assert window.name == full.rows[0, COL_T] == name  # the name outlives row 0
    assert window.end_index == full.end_index == len(full) > 5000
    assert len(window) < 1000 and window.first_index == full.end_index - len(window)
    assert window.nbytes < full.nbytes / 4 and len(gen.plan) <= 600
    # the rows held are the plan's own, at their own indices
    np.testing.assert_array_equal(window.rows, full.rows[window.first_index:])
    np.testing.assert_array_equal(window.to_rows(full.end_index - 3), full.rows[-3:])
    for s in s_probe[-50:]:
        np.testing.assert_array_equal(window.at(s).row, full.at(s).row)
    with pytest.raises(PlanError, match="forgotten"):
        window.to_rows(0, 10)
    # a re-sent chunk of forgotten rows is harmless; a gap is still a gap
    assert window.append_rows(full.to_rows(0, 100), start_index=0) == 0
    with pytest.raises(PlanError, match="gap"):
        window.append_rows(full.to_rows(0, 1), start_index=full.end_index + 1)



def test_a_plan_begun_mid_plan_holds_its_rows_at_their_indices_under_the_name_given(
        model: WholeBodyModel) -> None:
    """A reader joining mid-plan never sees row 0: its copy begins at the chunk's index, named."""
    gen = PlanGenerator(model, t0=3.5)
    for _ in range(40):
        gen.push(np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.02)
    joined = Plan(first_index=25, name=plan_id(gen.plan))
    assert len(joined) == 0 and joined.end_index == 25 and same_plan(joined, 3.5)
    assert joined.append_rows(gen.plan.to_rows(20), start_index=20) == gen.plan.end_index - 25
    assert joined.first_index == 25 and plan_id(joined) == 3.5 != joined.rows[0, COL_T]
    np.testing.assert_array_equal(joined.rows, gen.plan.rows[25:])
    np.testing.assert_array_equal(joined.at(joined.s[3] + 1e-4).row, gen.plan.at(joined.s[3] + 1e-4).row)
    with pytest.raises(PlanError, match="name"):
        Plan(first_index=25)
    assert math.isnan(plan_id(Plan())) and not same_plan(Plan(), math.nan)

def test_zero_twist_appends_nothing_and_time_reference_holds(model: WholeBodyModel) -> None:
    gen = PlanGenerator(model)
    move = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(20):
        gen.push(move, 0.01)
    n, s_end = len(gen.plan), gen.plan.s_end
    for _ in range(50):
        result = gen.push(np.zeros(6), 0.01)
        assert result.accepted and not result.appended and result.reason == "idle"
    assert len(gen.plan) == n and gen.plan.s_end == s_end
    assert gen.t == pytest.approx(0.7)
    for _ in range(20):
        gen.push(move, 0.01)
    plan = gen.plan
    # during the pause the time-indexed reference stands at the last sample before it, no feed-forward
    p_pause = plan.at_time(0.45)
    np.testing.assert_allclose(p_pause.p_ee_in_world, plan.rows[n - 1, SL_P_EE_W], atol=1e-12)
    assert np.all(p_pause.twist_ee_in_world == 0.0)
    # and it resumes: 5 ms into the first segment after the pause, half-way along it
    p_resume = plan.at_time(0.705)
    np.testing.assert_allclose(p_resume.p_ee_in_world, 0.5 * (plan.rows[n - 1, SL_P_EE_W] + plan.rows[n, SL_P_EE_W]), atol=1e-9)


def test_backlog_bounded_and_reported(model: WholeBodyModel) -> None:
    cfg = PlanConfig(max_lead_s=0.05)
    gen = PlanGenerator(model, cfg)
    twist = np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    reasons = [gen.push(twist, 0.01).reason for _ in range(200)]  # nobody reports progress
    assert "backlog" in reasons
    assert gen.plan.s_end <= cfg.max_lead_s + 0.1 * 0.01 + 1e-9
    assert gen.holding and gen.refused_count == reasons.count("backlog") > 100
    gen.set_progress(gen.plan.s_end)  # the robot caught up: input accepted again
    assert gen.push(twist, 0.01).reason == "ok"
    gen.set_progress(-5.0)  # progress never decreases
    assert gen.backlog_s < 0.01


def test_invalid_inputs(model: WholeBodyModel) -> None:
    gen = PlanGenerator(model)
    assert gen.push(np.array([np.nan, 0, 0, 0, 0, 0]), 0.01).reason == "invalid"
    assert gen.push(np.zeros(6), 0.0).reason == "invalid"
    assert gen.push(np.zeros(5), 0.01).reason == "invalid"
    with pytest.raises(ValueError, match="max_lead_s"):
        PlanConfig(max_lead_s=0.0)
    with pytest.raises(PlanError, match="empty"):
        Plan().at(0.0)


def test_append_keeps_quaternions_continuous(model: WholeBodyModel) -> None:
    gen = PlanGenerator(model)
    for _ in range(400):  # a full turn and more of the tool about z
        gen.push(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.0]), 0.01)
        gen.set_progress(gen.plan.s_end)
    q = gen.plan.rows[:, SL_QUAT_EE_W]
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0.0)
    qa = gen.plan.rows[:, SL_QUAT_EE_A]
    assert np.all(np.einsum("ij,ij->i", qa[1:], qa[:-1]) > 0.0)


def test_planned_joints_stay_inside_their_limits_and_the_base_takes_over(model: WholeBodyModel) -> None:
    """An EE turned about its own axis for longer than the wrist's range: the planned joints stay
    ``joint_margin_rad`` inside their limits, and the planned whole body still puts the EE where
    the plan has it (the base and the other joints take over what the wrist cannot give)."""
    gen = PlanGenerator(model)
    axis = model.ee_pose_in_world(np.zeros(3), gen.plan.rows[0, SL_Q_ARM]).rotation[:, 2]
    dt = 0.02
    for k in range(int(12.0 / dt)):  # 0.5 rad/s for 12 s: 6 rad, the wrist has 2 x 3.14
        gen.push(np.concatenate([np.zeros(3), 0.5 * min(k * dt, 1.0) * axis]), dt)
        gen.set_progress(gen.plan.s_end)
    rows = gen.plan.rows
    margin = gen.config.joint_margin_rad
    q = rows[:, SL_Q_ARM]
    assert np.all(q >= model.arm_lower + margin - 1e-9) and np.all(q <= model.arm_upper - margin + 1e-9)
    position_error = [np.linalg.norm(model.ee_pose_in_world(row[SL_BASE], row[SL_Q_ARM]).translation - row[SL_P_EE_W])
                      for row in rows[::25]]
    assert max(position_error) < 0.005  # m
    assert gen.plan.s_end > 0.9 * 0.3 * 5.75  # the reference kept turning (L = 0.3 m per rad)
