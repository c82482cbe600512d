"""Redundancy resolution: task solved, null space harmless, DLS bounded, saturation keeps direction."""

from __future__ import annotations

import numpy as np
import pytest

from mm_coordination.model import WholeBodyModel
from mm_coordination.redundancy import (
    RedundancyResolver,
    ResolverConfig,
    joint_limit_gradient,
    nullspace_gradient,
    saturate_common,
    saturate_whole_body,
    sigma_min_exceeds,
    velocity_limits,
)
from mm_description import robot_params

BASE_COST = (25.0, 25.0) + (1.0,) * 7
CONFIGS = {
    "pinv": ResolverConfig(method="pinv"),
    "weighted": ResolverConfig(method="weighted", weights=BASE_COST),
    "dls": ResolverConfig(method="dls"),
}


@pytest.fixture(scope="module")
def model() -> WholeBodyModel:
    return WholeBodyModel()


def well_conditioned_samples(model: WholeBodyModel, n: int = 30, seed: int = 1):
    """Random base poses and arm configurations near home (sigma_min well above DLS threshold)."""
    rng = np.random.default_rng(seed)
    home = np.array(robot_params().arm_home)
    for _ in range(n):
        base = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi)])
        q_arm = home + rng.uniform(-0.3, 0.3, 7)
        twist = rng.uniform(-0.2, 0.2, 6)
        yield model.jacobian_m(base, q_arm), twist, q_arm


@pytest.mark.parametrize("method", list(CONFIGS))
def test_task_is_solved_when_feasible(model: WholeBodyModel, method: str) -> None:
    resolver = RedundancyResolver(CONFIGS[method])
    for jac, twist, _ in well_conditioned_samples(model):
        u = resolver.solve(jac, twist)
        assert resolver.last_sigma_min() > CONFIGS["dls"].singular_threshold
        np.testing.assert_allclose(jac @ u, twist, atol=1e-10)


def test_pinv_is_the_minimum_norm_solution(model: WholeBodyModel) -> None:
    resolver = RedundancyResolver(CONFIGS["pinv"])
    for jac, twist, _ in well_conditioned_samples(model, n=10):
        np.testing.assert_allclose(resolver.solve(jac, twist), np.linalg.pinv(jac) @ twist, atol=1e-10)
        sv = np.linalg.svd(jac, compute_uv=False)
        assert resolver.last_sigma_min() == pytest.approx(sv.min(), rel=1e-8)


@pytest.mark.parametrize("method", list(CONFIGS))
def test_nullspace_term_does_not_disturb_the_task(model: WholeBodyModel, method: str) -> None:
    resolver = RedundancyResolver(CONFIGS[method])
    rng = np.random.default_rng(4)
    for jac, twist, _ in well_conditioned_samples(model, n=15):
        u0 = rng.uniform(-1, 1, 9)
        u_task = resolver.solve(jac, twist)
        u_both = resolver.solve(jac, twist, u0)
        assert np.linalg.norm(u_both - u_task) > 1e-3  # the secondary motion is really there
        np.testing.assert_allclose(jac @ u_both, twist, atol=1e-10)


def test_nullspace_term_projects_the_secondary_velocity(model: WholeBodyModel) -> None:
    """With no task, pinv returns exactly (I - J^+ J) u0 computed independently with numpy."""
    resolver = RedundancyResolver(CONFIGS["pinv"])
    rng = np.random.default_rng(8)
    for jac, _, _ in well_conditioned_samples(model, n=5):
        u0 = rng.uniform(-1, 1, 9)
        projector = np.eye(9) - np.linalg.pinv(jac) @ jac
        np.testing.assert_allclose(resolver.solve(jac, np.zeros(6), u0), projector @ u0, atol=1e-10)


def test_weighted_pinv_moves_costly_joints_less(model: WholeBodyModel) -> None:
    plain = RedundancyResolver(CONFIGS["pinv"])
    weighted = RedundancyResolver(CONFIGS["weighted"])
    weights = np.array(BASE_COST)
    rng = np.random.default_rng(2)
    for jac, twist, _ in well_conditioned_samples(model, n=20):
        u_plain = plain.solve(jac, twist)
        u_weighted = weighted.solve(jac, twist)
        assert np.linalg.norm(u_weighted[:2]) < np.linalg.norm(u_plain[:2])
        # optimality, checked independently: no other solution has a lower weighted norm
        null_basis = np.linalg.svd(jac)[2][6:].T
        cost = float(u_weighted @ (weights * u_weighted))
        for _ in range(20):
            other = u_weighted + null_basis @ rng.normal(0, 0.1, 3)
            assert float(other @ (weights * other)) >= cost - 1e-12


def test_dls_is_bounded_near_singularity(model: WholeBodyModel) -> None:
    """Arm stretched straight up (q ~ 0): pinv explodes along the lost direction, DLS stays bounded."""
    q_arm = np.array([0.0, 1e-5, 0.0, 1e-5, 0.0, 1e-5, 0.0])
    jac_arm = model.jacobian_arm_in_arm_base(q_arm)
    # demand motion along the direction the singular arm has (almost) lost
    u_svd, sv, _ = np.linalg.svd(jac_arm)
    assert sv.min() < 1e-4
    twist = 0.1 * u_svd[:, -1] + 0.05 * u_svd[:, 0]
    pinv = RedundancyResolver(CONFIGS["pinv"])
    dls = RedundancyResolver(CONFIGS["dls"])
    u_pinv = pinv.solve(jac_arm, twist)
    u_dls = dls.solve(jac_arm, twist)
    assert np.linalg.norm(u_pinv) > 100.0
    lam = dls.last_damping()
    assert lam == pytest.approx(CONFIGS["dls"].damping_max, rel=1e-3)
    # sigma / (sigma^2 + lambda^2) <= 1 / (2 lambda) for every sigma
    assert np.linalg.norm(u_dls) <= np.linalg.norm(twist) / (2.0 * lam) + 1e-12
    assert np.all(np.isfinite(u_dls))
    # whole body at the same arm configuration, and damping grows continuously as sigma_min drops
    jac_m = model.jacobian_m(np.zeros(3), q_arm)
    assert np.linalg.norm(dls.solve(jac_m, 0.1 * np.ones(6))) <= np.linalg.norm(0.1 * np.ones(6)) / (2 * dls.last_damping()) + 1e-12
    damping = []
    for eps in (0.5, 0.05, 0.02, 0.01, 0.001):
        dls.solve(model.jacobian_arm_in_arm_base(np.array([0, eps, 0, eps, 0, eps, 0.0])), twist)
        damping.append(dls.last_damping())
    assert damping[0] == 0.0
    assert all(b >= a for a, b in zip(damping, damping[1:]))


def test_saturation_keeps_direction_and_respects_limits() -> None:
    rng = np.random.default_rng(3)
    limits = rng.uniform(0.5, 2.0, 9)
    for _ in range(200):
        u = rng.normal(0, 2.0, 9)
        scaled, factor = saturate_common(u, limits)
        assert 0.0 < factor <= 1.0
        assert np.all(np.abs(scaled) <= limits + 1e-12)
        np.testing.assert_allclose(scaled, factor * u)  # same direction, one factor
        if np.any(np.abs(u) > limits):
            assert np.max(np.abs(scaled) / limits) == pytest.approx(1.0)  # not over-scaled
        else:
            assert factor == 1.0
    zeros, factor = saturate_common(np.array([1.0, np.nan]), np.ones(2))
    assert factor == 0.0 and np.all(zeros == 0.0)
    with pytest.raises(ValueError, match="positive"):
        saturate_common(np.ones(2), np.array([1.0, 0.0]))


def test_velocity_limits_and_base_caps(model: WholeBodyModel) -> None:
    params = robot_params()
    limits = velocity_limits(model)
    assert limits.shape == (9,)
    np.testing.assert_allclose(limits[2:], params.arm_limits.velocity)
    assert limits[0] <= params.wheel_max_radps
    # straight driving at the wheel limit is exactly the linear cap
    assert model.wheels_to_base(limits[:2])[0] == pytest.approx(params.base_max_linear_mps)
    rng = np.random.default_rng(6)
    for _ in range(200):
        u = rng.normal(0, 3.0, 9)
        scaled, factor = saturate_whole_body(model, u)
        v, w = model.wheels_to_base(scaled[:2])
        assert abs(v) <= params.base_max_linear_mps + 1e-12
        assert abs(w) <= params.base_max_angular_radps + 1e-12
        assert np.all(np.abs(scaled) <= limits + 1e-12)
        np.testing.assert_allclose(scaled, factor * u)


def test_nullspace_gradient_raises_manipulability_and_avoids_limits(model: WholeBodyModel) -> None:
    cfg = ResolverConfig(manipulability_gain=1.0)
    rng = np.random.default_rng(9)
    home = np.array(robot_params().arm_home)
    for _ in range(10):
        q = home + rng.uniform(-0.5, 0.5, 7)
        u0 = nullspace_gradient(model, q, cfg)
        assert u0.shape == (9,) and np.all(u0[:2] == 0.0)
        assert model.manipulability(q + 1e-3 * u0[2:]) > model.manipulability(q)
    # joint-limit term points to the middle of the range (URDF limits are symmetric about 0)
    params = robot_params()
    q_near = 0.9 * np.array(params.arm_limits.upper)
    grad = joint_limit_gradient(model, q_near)
    assert np.all(grad < 0.0)
    u0 = nullspace_gradient(model, q_near, ResolverConfig(joint_limit_gain=2.0))
    np.testing.assert_allclose(u0[2:], 2.0 * grad)
    assert np.all(nullspace_gradient(model, q_near, ResolverConfig()) == 0.0)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="method"):
        ResolverConfig(method="svd")
    with pytest.raises(ValueError, match="weights"):
        ResolverConfig(method="weighted")
    with pytest.raises(ValueError, match="positive"):
        ResolverConfig(method="weighted", weights=(1.0, -1.0))
    with pytest.raises(ValueError, match="damping_max"):
        ResolverConfig(damping_max=float("nan"))
    with pytest.raises(ValueError, match="singular_threshold"):
        ResolverConfig(singular_threshold=0.0)
    resolver = RedundancyResolver(ResolverConfig(method="weighted", weights=(1.0, 2.0)))
    with pytest.raises(ValueError, match="weights"):
        resolver.solve(np.ones((6, 9)), np.zeros(6))
    with pytest.raises(ValueError, match="match"):
        resolver.solve(np.ones((6, 9)), np.zeros(5))


def svd_dls(jac: np.ndarray, twist: np.ndarray, u0: np.ndarray, cfg: ResolverConfig) -> tuple[np.ndarray, float, float]:
    """DLS with the exact null-space projector, written independently through numpy's SVD.

    Returns ``(u, sigma_min, damping)``.
    """
    u_svd, sv, vt = np.linalg.svd(jac, full_matrices=False)
    sigma_min = float(sv.min())
    ratio = sigma_min / cfg.singular_threshold
    lam2 = cfg.damping_max**2 * (1.0 - ratio * ratio) if ratio < 1.0 else 0.0
    u_task = vt.T @ ((sv / (sv * sv + lam2)) * (u_svd.T @ twist))
    projector = np.eye(jac.shape[1]) - np.linalg.pinv(jac) @ jac
    return u_task + projector @ u0, sigma_min, float(np.sqrt(lam2))


def test_dls_matches_an_independent_svd_computation(model: WholeBodyModel) -> None:
    """Undamped (Cholesky shortcut) and damped (eigen-decomposition) branches against the SVD."""
    cfg = CONFIGS["dls"]
    rng = np.random.default_rng(11)
    home = np.array(robot_params().arm_home)
    cases = [(model.jacobian_m(np.zeros(3), home + rng.uniform(-0.5, 0.5, 7)), 9) for _ in range(15)]
    for eps in (0.3, 0.03, 0.01, 3e-3):  # toward the stretched arm: sigma_min crosses the threshold
        cases.append((model.jacobian_arm_in_arm_base(np.array([0, eps, 0, eps, 0, eps, 0.0])), 7))
    resolver = RedundancyResolver(cfg)
    branches = set()
    for jac, n in cases:
        twist, u0 = rng.uniform(-0.2, 0.2, 6), rng.uniform(-0.1, 0.1, n)
        expected, sigma_min, damping = svd_dls(jac, twist, u0, cfg)
        np.testing.assert_allclose(resolver.solve(jac, twist, u0), expected, rtol=1e-7, atol=1e-9)
        assert resolver.last_sigma_min() == pytest.approx(sigma_min, rel=1e-8)
        assert resolver.last_damping() == pytest.approx(damping, abs=1e-12)
        branches.add(damping > 0.0)
    assert branches == {False, True}


def test_sigma_min_threshold_test_agrees_with_eigenvalues() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        jac = rng.normal(size=(6, 7)) * rng.uniform(0.01, 1.0, size=(6, 1))
        gram = jac @ jac.T
        sigma_min = float(np.sqrt(np.linalg.eigvalsh(gram)[0]))
        for threshold in (0.5 * sigma_min, 0.999 * sigma_min, 1.001 * sigma_min, 2.0 * sigma_min):
            assert sigma_min_exceeds(gram, threshold) == (sigma_min > threshold)
