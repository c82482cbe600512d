"""Controllers (mm_coordination.control): interface, safe state, limits, governor, the arm laws."""

from __future__ import annotations

import numpy as np
import pytest

from mm_coordination.control import Command, ControllerConfig, Measurement, PerceptiveController, dls_solve, make_controller
from mm_coordination.model import WholeBodyModel
from mm_coordination.perceptive import Estimate
from mm_coordination.plan import (COL_D, COL_SDOT, COL_T, SL_BASE, SL_Q_ARM, SL_TWIST_EE_W, SL_V_W, Plan,
                                  PlanGenerator)
from mm_coordination.redundancy import RedundancyResolver, ResolverConfig, saturate_whole_body, velocity_limits


@pytest.fixture(scope="module")
def model() -> WholeBodyModel:
    return WholeBodyModel()


def ramped_plan(model: WholeBodyModel, twist: tuple[float, ...]) -> Plan:
    """3 s of plan for an EE twist reached over its first 0.3 s."""
    gen = PlanGenerator(model)
    for k in range(300):
        gen.push(np.asarray(twist) * min(k / 30.0, 1.0), 0.01)
        gen.set_progress(gen.plan.s_end)
    return gen.plan


@pytest.fixture(scope="module")
def plan(model: WholeBodyModel) -> Plan:
    return ramped_plan(model, (0.0, 0.1, 0.0, 0.0, 0.0, 0.05))


def measurement_at(plan: Plan, i: int, t: float | None = None, offset: float = 0.0) -> Measurement:
    row = plan.rows[i]
    return Measurement(
        float(row[COL_T]) if t is None else t,
        row[SL_BASE] + offset,
        np.array([0.05, 0.02]),
        float(row[COL_D]) - offset,
        row[SL_Q_ARM] + offset,
    )


def estimate(s: float, t: float | None) -> Estimate:
    return Estimate(s, s, s, "tracking", 1.0, t, 0.0, 0.0)


def test_dls_solve_matches_the_resolver(model: WholeBodyModel) -> None:
    rng = np.random.default_rng(4)
    cfg = ResolverConfig(method="dls", damping_max=0.05, singular_threshold=0.02)
    resolver = RedundancyResolver(cfg)
    home = np.array(model.params.arm_home)
    configs = [home + rng.normal(scale=0.3, size=7) for _ in range(20)]
    configs.append(np.array([0.0, 0.0, 0.0, 1e-3, 0.0, 0.3, 0.0]))  # nearly stretched: damped
    damped = 0
    for q in configs:
        jac = model.jacobian_arm_world(np.zeros(3), q)
        twist, u0 = rng.normal(size=6), rng.normal(size=7)
        expected = resolver.solve(jac, twist, u0)
        damped += resolver.last_damping() > 0.0
        np.testing.assert_allclose(dls_solve(cfg, jac, twist, u0), expected, rtol=1e-7, atol=1e-9)
    assert damped >= 1  # the damped branch was exercised


def test_saturation_matches_saturate_whole_body(model: WholeBodyModel) -> None:
    ctrl = make_controller("perceptive", model)
    rng = np.random.default_rng(5)
    for scale in (0.1, 1.0, 10.0, 100.0):
        u = rng.normal(scale=scale, size=9)
        ours, f_ours = ctrl._saturate(u)
        ref, f_ref = saturate_whole_body(model, u, velocity_limits(model))
        np.testing.assert_allclose(ours, ref, atol=1e-12)
        assert f_ours == pytest.approx(f_ref)


@pytest.mark.parametrize("method", ["traditional", "perceptive", "perceptive_paper"])
def test_safe_state_on_stale_or_missing_inputs(model: WholeBodyModel, plan: Plan, method: str) -> None:
    ctrl = make_controller(method, model)
    t = float(plan.rows[100, COL_T])
    ok = ctrl.step(plan, measurement_at(plan, 100), estimate(float(plan.s[100]), t), t, 0.01)
    assert not ok.safe_stop
    stale = ctrl.step(plan, measurement_at(plan, 100, t=t - 1.0), estimate(float(plan.s[100]), t), t, 0.01)
    missing = ctrl.step(plan, None, estimate(float(plan.s[100]), t), t, 0.01)
    empty = ctrl.step(Plan(), measurement_at(plan, 100), estimate(0.0, t), t, 0.01)
    bad_dt = ctrl.step(plan, measurement_at(plan, 100), estimate(float(plan.s[100]), t), t, float("nan"))
    for cmd in (stale, missing, empty, bad_dt):
        assert cmd.safe_stop and cmd.v == 0.0 and cmd.omega == 0.0
        assert not np.any(cmd.u_wheels) and not np.any(cmd.qdot_arm)
    assert stale.status == "stale_measurement" and empty.status == "no_plan" and bad_dt.status == "invalid_dt"
    if method != "traditional":
        no_est = ctrl.step(plan, measurement_at(plan, 100), None, t, 0.01)
        old_est = ctrl.step(plan, measurement_at(plan, 100), estimate(float(plan.s[100]), t - 1.0), t, 0.01)
        assert no_est.safe_stop and no_est.status == "no_estimate" and old_est.safe_stop


@pytest.mark.parametrize("method", ["traditional", "perceptive", "perceptive_paper"])
def test_commands_finite_limited_and_acceleration_limited(model: WholeBodyModel, plan: Plan, method: str) -> None:
    ctrl = make_controller(method, model, ControllerConfig(gain_ee_per_s=50.0))
    params = model.params
    limits = velocity_limits(model)
    previous = np.zeros(9)
    dt = 0.01
    for i in range(50, 120):
        t = float(plan.rows[i, COL_T])
        cmd = ctrl.step(plan, measurement_at(plan, i, offset=0.05), estimate(float(plan.s[i]), t), t, dt)
        u = np.concatenate((cmd.u_wheels, cmd.qdot_arm))
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= limits + 1e-12)
        assert abs(cmd.v) <= params.base_max_linear_mps + 1e-12 and abs(cmd.omega) <= params.base_max_angular_radps + 1e-12
        np.testing.assert_allclose(model.J_u @ cmd.u_wheels, [cmd.v, cmd.omega], atol=1e-12)
        dvw = model.J_u @ (u[:2] - previous[:2])
        assert abs(dvw[0]) <= params.base_max_linear_accel_mps2 * dt + 1e-12
        assert abs(dvw[1]) <= params.base_max_angular_accel_radps2 * dt + 1e-12
        assert np.abs(u[2:] - previous[2:]).max() <= params.arm_max_joint_accel_radps2 * dt + 1e-12
        previous = u
    assert cmd.accel_limited or cmd.saturated  # with a 0.05 offset and gain 50, a limit is active


@pytest.mark.parametrize("method", ["traditional", "perceptive"])
def test_limiter_continues_from_what_was_sent(model: WholeBodyModel, plan: Plan, method: str) -> None:
    """A zero sent between cycles (the node's watchdog) is followed by a ramp, not a step back."""
    ctrl = make_controller(method, model, ControllerConfig(gain_ee_per_s=50.0))
    params = model.params
    dt = 0.01
    for i in range(50, 120):  # up to speed, acceleration-limited
        t = float(plan.rows[i, COL_T])
        cmd = ctrl.step(plan, measurement_at(plan, i, offset=0.05), estimate(float(plan.s[i]), t), t, dt)
    assert abs(cmd.v) > 2.0 * params.base_max_linear_accel_mps2 * dt  # moving: a step back would show
    ctrl.sent(np.zeros(9))
    t = float(plan.rows[120, COL_T])
    cmd = ctrl.step(plan, measurement_at(plan, 120, offset=0.05), estimate(float(plan.s[120]), t), t, dt)
    assert abs(cmd.v) <= params.base_max_linear_accel_mps2 * dt + 1e-12
    assert np.abs(cmd.qdot_arm).max() <= params.arm_max_joint_accel_radps2 * dt + 1e-12
    with pytest.raises(ValueError):
        ctrl.sent(np.full(9, np.nan))


def test_compensated_arm_cancels_measured_base_motion(model: WholeBodyModel, plan: Plan) -> None:
    """J_b J_adm (v, w)_meas + J_a qdot = desired EE twist: the arm absorbs the base's real motion."""
    cfg = ControllerConfig(acceleration_limits=False, gain_arm_nullspace_per_s=0.0)
    ctrl = PerceptiveController(model, cfg, compensate=True)
    i = 150
    t = float(plan.rows[i, COL_T])
    meas = measurement_at(plan, i, offset=0.01)
    ctrl.sent(np.concatenate((model.base_to_wheels(2.0 * meas.base_velocity), np.zeros(7))))  # it lags its command
    s = float(plan.s[i])
    cmd = ctrl.step(plan, meas, estimate(s, t), t, 0.01)
    point = plan.at(cmd.s_ref)
    scale = (min(ctrl.s_ref, plan.s_end) - s) / 0.01 / point.sdot
    pose = model.ee_pose_in_world(meas.base_pose, meas.q_arm)
    import pinocchio as pin

    rot_d = point.pose_ee_in_world().rotation
    error = np.concatenate((point.p_ee_in_world - pose.translation, pin.log3(rot_d @ pose.rotation.T)))
    desired = point.twist_ee_in_world * scale + cfg.gain_ee_per_s * error
    achieved = model.jacobian_base_adm(meas.base_pose, meas.q_arm) @ meas.base_velocity + model.jacobian_arm_world(meas.base_pose, meas.q_arm) @ cmd.qdot_arm
    np.testing.assert_allclose(achieved, desired, atol=1e-9)


@pytest.mark.parametrize("told, previous, measured, own", [
    ((0.2, 0.4), (0.0, 0.0), (0.1, 0.3), (0.1, 0.3)),  # lagging its command: all its own
    ((0.2, 0.4), (0.0, 0.0), (0.5, 0.9), (0.2, 0.4)),  # outrunning it: pushed beyond it
    ((0.2, 0.4), (0.0, 0.0), (-0.3, -0.9), (0.0, 0.0)),  # against it: pushed (the arm pinned)
    ((0.1, 0.0), (0.4, 0.3), (0.35, 0.2), (0.35, 0.2)),  # coasting down from where it was
    ((-0.1, -0.2), (0.3, 0.2), (0.25, 0.1), (0.25, 0.1)),  # a reversal it has not followed yet
    ((0.1, 0.0), (0.3, 0.2), (0.45, 0.3), (0.3, 0.2)),  # speeding up again, past its command
])
def test_the_arm_feeds_forward_only_the_base_motion_its_commands_explain(
        model: WholeBodyModel, told: tuple[float, float], previous: tuple[float, float],
        measured: tuple[float, float], own: tuple[float, float]) -> None:
    """Motion beyond or against the command is imposed on the base (by the arm, pinned by an
    obstacle): compensated, it would close a loop of gain one through the obstacle."""
    ctrl = PerceptiveController(model, ControllerConfig(), compensate=True)
    ctrl.sent(np.concatenate((model.base_to_wheels(np.array(previous)), np.zeros(7))))
    ctrl._own_base_motion(np.array(previous))  # last cycle: the base did as it was told
    ctrl.sent(np.concatenate((model.base_to_wheels(np.array(told)), np.zeros(7))))
    np.testing.assert_allclose(ctrl._own_base_motion(np.array(measured)), own, atol=1e-12)


def test_governor_holds_within_lead_and_resumes(model: WholeBodyModel, plan: Plan) -> None:
    cfg = ControllerConfig(lead_max_s=0.03, lead_ramp_s=0.01)
    ctrl = make_controller("perceptive", model, cfg)
    s_star = float(plan.s[50])
    t = float(plan.rows[50, COL_T])
    refs = []
    for k in range(200):  # s* frozen (a subsystem is blocked)
        cmd = ctrl.step(plan, measurement_at(plan, 50, t=t + 0.01 * k), estimate(s_star, t + 0.01 * k), t + 0.01 * k, 0.01)
        refs.append(cmd.s_ref)
    assert max(refs) <= s_star + cfg.lead_max_s + 1e-12
    assert refs[-1] - refs[-50] < 1e-6 and cmd.status == "governed"  # stopped (< 1 um in 0.5 s)
    cmd = ctrl.step(plan, measurement_at(plan, 50, t=t + 2.0), estimate(s_star + 0.02, t + 2.0), t + 2.0, 0.01)
    assert cmd.s_ref > refs[-1]  # released: moves on by itself


@pytest.fixture(scope="module")
def forward_plan(model: WholeBodyModel) -> Plan:
    """The EE driven straight ahead of the base: the plan drives the base forward."""
    return ramped_plan(model, (0.1, 0.0, 0.0, 0.0, 0.0, 0.0))


def test_lead_shrinks_to_lead_blocked_while_the_slower_subsystem_does_not_move(model: WholeBodyModel,
                                                                               forward_plan: Plan) -> None:
    """s* frozen in both runs; a base that moves as its plan asks (a lag) lets the reference lead by
    up to lead_max_s, a base that does not move at all (a wall) holds it within lead_blocked_s."""
    plan = forward_plan
    cfg = ControllerConfig(lead_max_s=0.02, lead_ramp_s=0.01, lead_blocked_s=0.008)
    s_star = float(plan.s[50])
    t = float(plan.rows[50, COL_T])
    asked = plan.rows[50, SL_V_W].copy()
    assert np.hypot(asked[0], cfg.characteristic_length_m * asked[1]) > cfg.block_min_speed
    leads = {}
    for label, velocity in (("lagging", asked), ("blocked", np.zeros(2))):
        ctrl = make_controller("perceptive", model, cfg)
        for k in range(300):
            m = measurement_at(plan, 50, t=t + 0.01 * k)._replace(base_velocity=velocity)
            cmd = ctrl.step(plan, m, estimate(s_star, t + 0.01 * k), t + 0.01 * k, 0.01)
        leads[label] = cmd.s_ref - s_star
    assert cfg.lead_max_s - cfg.lead_ramp_s <= leads["lagging"] <= cfg.lead_max_s + 1e-12, leads
    # the reference moves on at the plan's pace while the filter learns the block (block_filter_s)
    sdot = float(plan.rows[50, COL_SDOT])
    assert leads["blocked"] <= cfg.lead_blocked_s + 2.0 * sdot * cfg.block_filter_s, (leads, sdot)
    assert leads["blocked"] < leads["lagging"] - 0.005, leads


def test_a_base_its_law_asks_to_stand_still_does_not_hold_the_reference(model: WholeBodyModel, plan: Plan) -> None:
    """s* frozen at a base that stands where its law wants it (it asks less than block_min_speed of
    it) while its plan moves it: that base is not blocked, and the reference leads by up to
    lead_max_s, so the law's target moves on and the base with it. Judged by its plan alone, the
    base would hold the reference within lead_blocked_s, its law would ask nothing, and both would
    wait for good (a base off its plan sideways, where s_b and the law disagree on where it is)."""
    cfg = ControllerConfig(lead_max_s=0.02, lead_ramp_s=0.01, lead_blocked_s=0.008, gain_base_per_s=0.1)
    s_star = float(plan.s[50])
    t = float(plan.rows[50, COL_T])
    asked = plan.rows[50, SL_V_W]
    assert np.hypot(asked[0], cfg.characteristic_length_m * asked[1]) > cfg.block_min_speed
    ctrl = make_controller("perceptive", model, cfg)
    for k in range(300):
        m = measurement_at(plan, 50, t=t + 0.01 * k)._replace(base_velocity=np.zeros(2))
        cmd = ctrl.step(plan, m, estimate(s_star, t + 0.01 * k), t + 0.01 * k, 0.01)
    assert np.hypot(cmd.v, cfg.characteristic_length_m * cmd.omega) < cfg.block_min_speed
    assert cmd.s_ref - s_star >= cfg.lead_max_s - cfg.lead_ramp_s, cmd.s_ref - s_star


def test_an_arm_held_by_an_obstacle_presses_only_lead_arm_blocked_ahead(model: WholeBodyModel, plan: Plan) -> None:
    """The arm's progress frozen at its measured EE (friction holds it) while the base moves as
    asked: after a second the arm is commanded from a reference lead_arm_blocked_s ahead of the
    EE, not lead_arm_s (its EE error, hence the joint command that shoves the base, shrinks)."""
    s_held = float(plan.s[50])
    t = float(plan.rows[50, COL_T])
    ee_error, qdot = {}, {}
    for label, blocked_lead in (("shrinking", 0.001), ("fixed", 0.01)):
        cfg = ControllerConfig(lead_arm_s=0.01, lead_arm_blocked_s=blocked_lead)
        ctrl = make_controller("perceptive", model, cfg)
        m0 = measurement_at(plan, 50)
        p_ee = model.ee_pose_in_world(m0.base_pose, m0.q_arm).translation
        for k in range(100):
            m = measurement_at(plan, 50, t=t + 0.01 * k)._replace(base_velocity=np.zeros(2))
            cmd = ctrl.step(plan, m, Estimate(s_held + 0.05, s_held, s_held, "tracking", 1.0, t + 0.01 * k, 0.0, 0.0),
                            t + 0.01 * k, 0.01)
        ee_error[label] = float(np.linalg.norm(cmd.p_ee_desired_in_world - p_ee))
        qdot[label] = float(np.abs(cmd.qdot_arm).max())
    assert ee_error["shrinking"] < 0.0025 < 0.005 < ee_error["fixed"], ee_error
    assert qdot["shrinking"] < 0.4 * qdot["fixed"], qdot


def test_an_arm_pushed_back_behind_its_progress_presses_only_its_lead(model: WholeBodyModel, plan: Plan) -> None:
    """An obstacle pushed the EE back 2 cm behind s_a (which never decreases) and holds it there:
    the arm presses along the path only its lead deep, as an arm held right at s_a does, instead of
    2 cm deep (which, with the EE pinned, moves the joints and shoves the base)."""
    s0 = float(plan.s[50])
    t = float(plan.rows[50, COL_T])
    qdot, along = {}, {}
    for label, behind in (("at s_a", 0.0), ("pushed back", 0.02)):
        ctrl = make_controller("perceptive", model, ControllerConfig())
        s_a = s0 + behind
        for k in range(100):
            m = measurement_at(plan, 50, t=t + 0.01 * k)._replace(base_velocity=np.zeros(2))
            cmd = ctrl.step(plan, m, Estimate(s_a + 0.05, s_a, s_a, "tracking", 1.0, t + 0.01 * k, 0.0, 0.0),
                            t + 0.01 * k, 0.01)
        jac = model.jacobian_arm_world(m.base_pose, m.q_arm)[:3]  # EE linear velocity of the arm joints
        tangent = plan.rows[50, SL_TWIST_EE_W][:3] / np.linalg.norm(plan.rows[50, SL_TWIST_EE_W][:3])
        along[label] = float(tangent @ (jac @ cmd.qdot_arm))
        qdot[label] = float(np.abs(cmd.qdot_arm).max())
    assert qdot["pushed back"] < 1.5 * qdot["at s_a"], qdot
    assert 0.0 < along["pushed back"] < 1.5 * along["at s_a"], along


def test_an_arm_whose_ee_moves_on_along_the_plan_keeps_its_lead(model: WholeBodyModel, plan: Plan) -> None:
    """s_a frozen (as at a reversal's cusp, where the EE moves on along the next leg before the
    estimate can tell the legs apart) while the measured EE moves along the plan: the arm is not
    held, so its reference stays lead_arm_s ahead of s_a (a shrunk lead could not carry it across)."""
    cfg = ControllerConfig(lead_arm_s=0.01, lead_arm_blocked_s=0.001)
    ctrl = make_controller("perceptive", model, cfg)
    s_held = float(plan.s[50])
    t = float(plan.rows[50, COL_T])
    for k in range(60):
        m = measurement_at(plan, 50 + k, t=t + 0.01 * k)._replace(base_velocity=np.zeros(2))
        cmd = ctrl.step(plan, m, Estimate(s_held + 0.05, s_held, s_held, "tracking", 1.0, t + 0.01 * k, 0.0, 0.0),
                        t + 0.01 * k, 0.01)
    expected = plan.at(min(s_held + cfg.lead_arm_s, cmd.s_ref)).p_ee_in_world
    assert np.linalg.norm(cmd.p_ee_desired_in_world - expected) < 2e-4, (cmd.p_ee_desired_in_world, expected)


def test_a_lagging_drive_is_commanded_its_shortfall_as_well(model: WholeBodyModel, plan: Plan) -> None:
    """gain_base_velocity k: the base command is the law's (v, omega) plus k times what the measured
    motion falls short of it; a drive that already does what the law asks gets the law's command."""
    t = float(plan.rows[50, COL_T])
    est = estimate(float(plan.s[50]), t)

    def base_command(k: float, measured: np.ndarray) -> np.ndarray:
        ctrl = make_controller("perceptive", model, ControllerConfig(gain_base_velocity=k, acceleration_limits=False))
        cmd = ctrl.step(plan, measurement_at(plan, 50, t=t)._replace(base_velocity=measured), est, t, 0.01)
        return np.array([cmd.v, cmd.omega])

    law = base_command(0.0, np.zeros(2))
    assert abs(law[0]) > 0.01, law
    np.testing.assert_allclose(base_command(1.0, np.zeros(2)), 2.0 * law, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(base_command(1.0, law), law, rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="gain_base_velocity"):
        ControllerConfig(gain_base_velocity=-1.0)


def test_unknown_method_and_config_validation(model: WholeBodyModel) -> None:
    with pytest.raises(ValueError, match="unknown control method"):
        make_controller("teleport", model)
    with pytest.raises(ValueError, match="lead_ramp_s"):
        ControllerConfig(lead_max_s=0.01, lead_ramp_s=0.02)
    with pytest.raises(ValueError, match="gain_ee_per_s"):
        ControllerConfig(gain_ee_per_s=0.0)
    with pytest.raises(ValueError, match="lead_arm_blocked_s"):
        ControllerConfig(lead_arm_s=0.01, lead_arm_blocked_s=0.02)


@pytest.mark.parametrize("method", ["perceptive", "perceptive_paper"])
def test_missing_estimate_brakes_within_the_acceleration_limits(model: WholeBodyModel, plan: Plan, method: str) -> None:
    """s* lost while the robot is measured (perceptive_reference restarting, a new plan): a
    controlled stop, not a step of a heavy base to zero; then the zero safe state."""
    ctrl = make_controller(method, model, ControllerConfig(gain_ee_per_s=50.0))
    params = model.params
    dt = 0.01
    for i in range(50, 120):
        t = float(plan.rows[i, COL_T])
        cmd = ctrl.step(plan, measurement_at(plan, i, offset=0.05), estimate(float(plan.s[i]), t), t, dt)
    assert abs(cmd.v) > 2.0 * params.base_max_linear_accel_mps2 * dt
    previous = np.concatenate((cmd.u_wheels, cmd.qdot_arm))
    ctrl.new_plan()  # e.g. motion_plan restarted: its s* has yet to come, the robot is still moving
    assert ctrl.s_ref is None
    statuses = []
    for k in range(200):
        cmd = ctrl.step(plan, measurement_at(plan, 120, t=t + k * dt, offset=0.05), None, t + k * dt, dt)
        u = np.concatenate((cmd.u_wheels, cmd.qdot_arm))
        dvw = model.J_u @ (u[:2] - previous[:2])
        assert abs(dvw[0]) <= params.base_max_linear_accel_mps2 * dt + 1e-12
        assert abs(dvw[1]) <= params.base_max_angular_accel_radps2 * dt + 1e-12
        assert np.abs(u[2:] - previous[2:]).max() <= params.arm_max_joint_accel_radps2 * dt + 1e-12
        statuses.append(cmd.status)
        previous = u
    assert statuses[0] == "braking: no_estimate"
    assert cmd.safe_stop and cmd.status == "no_estimate" and not np.any(previous)


def test_rest_at_the_plan_end_is_exact_and_stays(model: WholeBodyModel, plan: Plan) -> None:
    """At the end of a stopped plan a settled robot gets exactly zero, and keeps it whatever it
    drifts (no re-correction); a robot that cannot settle rests at the deadline all the same."""
    ctrl = make_controller("perceptive", model)
    end = len(plan) - 1
    s_end = plan.s_end
    t = float(plan.rows[end, COL_T])

    def at_end(offset: np.ndarray, k: int):
        row = plan.rows[end]
        m = Measurement(t + 0.01 * k, row[SL_BASE].copy(), np.zeros(2), float(row[COL_D]), row[SL_Q_ARM] + offset)
        return ctrl.step(plan, m, estimate(s_end, t + 0.01 * k), t + 0.01 * k, 0.01)

    for k in range(300):  # s_ref reaches the end from wherever it starts
        cmd = at_end(np.zeros(7), k)
    assert cmd.status == "at_rest" and ctrl.resting
    assert cmd.v == 0.0 and cmd.omega == 0.0 and not np.any(cmd.qdot_arm)
    large = np.zeros(7)
    large[3] = 0.03  # elbow: centimetres at the EE
    cmd = at_end(large, 301)
    assert cmd.status == "at_rest" and not np.any(cmd.qdot_arm)
    # a robot that never settles (an offset the law keeps correcting) rests at the deadline
    other = make_controller("perceptive", model)
    statuses = []
    for k in range(400):
        row = plan.rows[end]
        m = Measurement(t + 0.01 * k, row[SL_BASE].copy(), np.zeros(2), float(row[COL_D]), row[SL_Q_ARM] + large)
        statuses.append(other.step(plan, m, estimate(s_end, t + 0.01 * k), t + 0.01 * k, 0.01).status)
    first_rest = statuses.index("at_rest")
    stopped_at = ControllerConfig().rest_hold_s  # the plan end has stood still from k = 0
    assert "end_of_plan" in statuses[:first_rest]
    assert first_rest * 0.01 <= stopped_at + ControllerConfig().rest_deadline_s + 0.3
    assert all(status == "at_rest" for status in statuses[first_rest:])


def _stretched_measurement(plan: Plan, i: int) -> tuple[float, Measurement]:
    """The robot at plan row ``i`` with the elbow opened: the EE farther out than planned."""
    t = float(plan.rows[i, COL_T])
    row = plan.rows[i]
    q = row[SL_Q_ARM].copy()
    q[3] -= 0.4
    return t, Measurement(t, row[SL_BASE].copy(), np.zeros(2), float(row[COL_D]), q)


def test_guarded_arm_makes_the_base_unstretch_it(model: WholeBodyModel, plan: Plan) -> None:
    """When the singularity guard holds the arm, s* can stall: the base then drives toward the
    EE (here: an arm reaching farther forward than planned) instead of waiting at its planned pose."""
    i = 150
    t, m = _stretched_measurement(plan, i)
    free = make_controller("perceptive", model, ControllerConfig(acceleration_limits=False))
    guarded = make_controller("perceptive", model, ControllerConfig(acceleration_limits=False))
    guarded.arm_guarded(True)
    s = float(plan.s[i])
    cmd_free = free.step(plan, m, estimate(s, t), t, 0.01)
    cmd_guarded = guarded.step(plan, m, estimate(s, t), t, 0.01)
    assert cmd_guarded.v > cmd_free.v + 0.02, (cmd_free.v, cmd_guarded.v)
    guarded.arm_guarded(False)
    again = guarded.step(plan, m, estimate(s, t), t + 0.01, 0.01)
    assert abs(again.v - cmd_free.v) < 0.02


def test_guarded_arm_does_not_scale_the_base_to_nothing(model: WholeBodyModel, plan: Plan) -> None:
    """Near the singularity the arm's demand is huge; while guarded it is saturated on its own, so
    the unstretching base command keeps its size (one common factor would shrink it to nothing)."""
    i = 150
    t = float(plan.rows[i, COL_T])
    row = plan.rows[i]
    q = row[SL_Q_ARM].copy()
    q[3] = 1e-3  # elbow nearly straight: the arm is stretched
    m = Measurement(t, row[SL_BASE].copy(), np.zeros(2), float(row[COL_D]), q)
    ctrl = make_controller("perceptive", model, ControllerConfig(acceleration_limits=False, gain_ee_per_s=50.0))
    ctrl.arm_guarded(True)
    cmd = ctrl.step(plan, m, estimate(float(plan.s[i]), t), t, 0.01)
    limits = velocity_limits(model)
    assert np.all(np.abs(cmd.qdot_arm) <= limits[2:] + 1e-12)
    assert abs(cmd.v) + abs(cmd.omega) > 0.02, (cmd.v, cmd.omega)


def _step_with_a_joint_held(model: WholeBodyModel, plan: Plan, joint: int | None,
                            offset: float = 0.0) -> tuple[Measurement, Command, Command, int]:
    """One perceptive step unbounded, and one with ``joint`` (None: the fastest) held where the
    unbounded step moves it: (measurement, free command, bounded command, the joint)."""
    i = 150
    t = float(plan.rows[i, COL_T])
    m = measurement_at(plan, i, offset=offset)
    s = float(plan.s[i])
    config = ControllerConfig(acceleration_limits=False, gain_base_velocity=0.0)
    cmd_free = make_controller("perceptive", model, config).step(plan, m, estimate(s, t), t, 0.01)
    j = int(np.argmax(np.abs(cmd_free.qdot_arm))) if joint is None else joint
    assert abs(cmd_free.qdot_arm[j]) > 1e-3
    low, high = np.full(7, -np.inf), np.full(7, np.inf)
    if cmd_free.qdot_arm[j] > 0.0:
        high[j] = 0.0
    else:
        low[j] = 0.0
    bounded = make_controller("perceptive", model, config)
    bounded.arm_bounds(low, high)
    cmd = bounded.step(plan, m, estimate(s, t), t, 0.01)
    assert cmd.qdot_arm[j] == 0.0
    assert bounded.held_joints == (j,)
    return m, cmd_free, cmd, j


def _ee_twist(model: WholeBodyModel, m: Measurement, cmd: Command) -> np.ndarray:
    """The EE twist of the command's arm joints and base (v, omega) at the measurement."""
    jac, _ = model._jacobian_and_pose(m.base_pose, m.q_arm)
    return jac[:, model._arm_idx_v] @ cmd.qdot_arm + jac[:, 0:3:2] @ np.array([cmd.v, cmd.omega])


def test_arm_resolution_keeps_the_joint_bounds_and_the_task(model: WholeBodyModel, plan: Plan) -> None:
    """A joint held at its bound (a joint at its limit) leaves the task to the other joints and the
    base: the EE twist is the same as without the bound, and the held joint stays within it. (The
    base is at rest: the arm's twist is net of no base motion of its own.)"""
    m, cmd_free, cmd, _ = _step_with_a_joint_held(model, plan, None)
    jac_arm = model.jacobian_arm_world(m.base_pose, m.q_arm)
    np.testing.assert_allclose(_ee_twist(model, m, cmd), jac_arm @ cmd_free.qdot_arm, atol=1e-9)
    assert np.abs(cmd.qdot_arm - cmd_free.qdot_arm).max() > 1e-3  # the other joints took over


def test_a_joint_held_at_its_limit_hands_what_the_others_cannot_give_to_the_base(model: WholeBodyModel,
                                                                                plan: Plan) -> None:
    """The elbow is the one joint that changes the wrist's distance from the shoulder: held at its
    bound, the other joints cannot give the EE's motion along that line, and a base waiting at its
    planned pose would wait for good (a skid-steer off its plan sideways where the plan stands
    still cannot correct itself). Arm and base together give the EE the unbounded arm's twist."""
    m, cmd_free, cmd, elbow = _step_with_a_joint_held(model, plan, 3, offset=0.02)
    jac_arm = model.jacobian_arm_world(m.base_pose, m.q_arm)
    arm_only = jac_arm @ cmd_free.qdot_arm
    others = np.delete(jac_arm, elbow, axis=1)
    reached = others @ np.linalg.lstsq(others, arm_only, rcond=None)[0]
    assert np.linalg.norm(reached - arm_only) > 1e-3 * np.linalg.norm(arm_only)  # the arm alone falls short
    np.testing.assert_allclose(_ee_twist(model, m, cmd), arm_only, atol=1e-6)
    assert abs(cmd.v - cmd_free.v) + abs(cmd.omega - cmd_free.omega) > 1e-4  # the base moved for it


def test_a_stretching_arm_turns_the_base_toward_centring_it(model: WholeBodyModel, plan: Plan) -> None:
    """Short of the singularity guard, the base already works in part to unstretch the arm: its
    command lies between pure pose tracking and the guarded (fully centring) law."""
    i = 150
    t, m = _stretched_measurement(plan, i)
    s = float(plan.s[i])
    commands = {}
    for name, config in (("tracking", ControllerConfig(acceleration_limits=False, centre_cond_from=999.0)),
                         ("default", ControllerConfig(acceleration_limits=False)),
                         ("guarded", ControllerConfig(acceleration_limits=False))):
        ctrl = make_controller("perceptive", model, config)
        ctrl.arm_guarded(name == "guarded")
        commands[name] = ctrl.step(plan, m, estimate(s, t), t, 0.01).v
    assert commands["tracking"] + 1e-3 < commands["default"] < commands["guarded"] - 1e-3, commands
