"""s* estimator (eq. 15) and the travelled-distance integrator: the traps of docs/method.md §4."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_coordination.perceptive import Estimate, EstimatorConfig, SStarEstimator, TravelledDistance
from mm_coordination.plan import COL_D, COL_S, COL_SDOT, COL_T, ROW_SIZE, SL_BASE, SL_P_EE_W, SL_QUAT_EE_W, Plan

IDENTITY = np.eye(3)
QUAT_ID = np.array([0.0, 0.0, 0.0, 1.0])


def synthetic_plan(p_ee: np.ndarray, d: np.ndarray, theta: np.ndarray) -> Plan:
    """A plan with EE positions p_ee (N, 3), fixed tool orientation, base (d, theta); s = EE arc length."""
    n = p_ee.shape[0]
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(p_ee, axis=0), axis=1))))
    rows = np.zeros((n, ROW_SIZE))
    rows[:, COL_S] = s
    rows[:, COL_T] = np.arange(n) * 0.01
    rows[:, SL_P_EE_W] = p_ee
    rows[:, SL_QUAT_EE_W] = QUAT_ID
    rows[:, SL_BASE.start + 2] = theta
    rows[:, COL_D] = d
    rows[:, COL_SDOT] = 0.1
    plan = Plan(capacity=n)
    plan.append_rows(rows)
    return plan


def figure_eight(n: int = 801) -> np.ndarray:
    u = np.linspace(0.0, 2.0 * math.pi, n)
    return np.stack([0.5 * np.sin(u), 0.25 * np.sin(2.0 * u), np.zeros(n)], axis=1)


def update_at(est: SStarEstimator, d: float, theta: float, p: np.ndarray, t: float | None = None) -> Estimate:
    return est.update((d, theta), None, None, t, position_ee_in_world=p, rotation_ee_in_world=IDENTITY)


def test_figure_eight_does_not_jump() -> None:
    p = figure_eight()
    plan = synthetic_plan(p, d=np.linspace(0.0, 3.0, len(p)), theta=np.zeros(len(p)))
    est = SStarEstimator(plan)
    s_true = plan.s
    crossing = int(np.argmin(np.abs(np.linspace(0.0, 2.0 * math.pi, len(p)) - math.pi)))  # the self-intersection
    assert np.linalg.norm(p[crossing] - p[0]) < 1e-9  # the path really crosses itself there
    previous = 0.0
    for i in range(0, len(p)):
        e = update_at(est, float(plan.rows[i, COL_D]), 0.0, p[i])
        assert abs(e.s_a - s_true[i]) < 1e-6  # follows the true branch, at the crossing too
        assert e.s_a - previous < 0.02
        previous = e.s_a
    assert abs(s_true[crossing] - s_true[0]) > 1.0  # a global argmin could have jumped by > 1 m of s


def test_refines_between_samples_and_respects_plan_end() -> None:
    p = np.stack([np.linspace(0.0, 1.0, 11), np.zeros(11), np.zeros(11)], axis=1)
    plan = synthetic_plan(p, d=np.linspace(0.0, 1.0, 11), theta=np.zeros(11))
    est = SStarEstimator(plan, EstimatorConfig(window_ahead_s=0.5, base_tolerance_m=0.0))
    for s in (0.0, 0.03, 0.155, 0.29, 0.333):
        e = update_at(est, s, 0.0, np.array([s, 0.01, 0.0]))  # a little off the path: projected
        assert e.s_a == pytest.approx(s, abs=1e-12) and e.s_b == pytest.approx(s, abs=1e-12)
    for s in np.linspace(0.4, 1.5, 30):  # run past the end
        e = update_at(est, s, 0.0, np.array([s, 0.0, 0.0]))
        assert e.s_star <= plan.s_end
    assert e.s_star == pytest.approx(1.0) and e.reason == "end_of_plan"


@pytest.mark.parametrize("tolerance", [0.0, 0.02])
def test_stationary_base_segment_does_not_deadlock(tolerance: float) -> None:
    """The base waits in its plan over s in [0.2, 0.5] while the EE moves: s_b is the run's far end
    (exactly, with no tolerance; within the tolerance and one sample beyond it, with one)."""
    n = 101
    p = np.stack([np.linspace(0.0, 1.0, n), np.zeros(n), np.zeros(n)], axis=1)
    s = np.linspace(0.0, 1.0, n)
    d = np.where(s < 0.2, s, np.where(s < 0.5, 0.2, s - 0.3))
    plan = synthetic_plan(p, d=d, theta=np.zeros(n))
    est = SStarEstimator(plan, EstimatorConfig(base_tolerance_m=tolerance))
    for s_arm in np.linspace(0.0, 0.45, 46):
        e = update_at(est, min(s_arm, 0.2), 0.0, np.array([s_arm, 0.0, 0.0]))
    assert 0.5 - 1e-9 <= e.s_b <= 0.5 + tolerance + 1e-9  # largest consistent s, not 0.2
    assert e.s_star == pytest.approx(0.45, abs=1e-9)  # min(s_b, s_a) follows the arm: no deadlock
    assert e.reason == "arm_lagging"  # the arm is the one behind (the base may go on up to 0.5)


def test_base_tolerance_is_measured_from_the_best_match_and_does_not_creep() -> None:
    """A base standing still on a plan that moves it: s_b settles within the tolerance of the true
    projection and stays there over many updates (the band is measured from the local best match,
    not from the previous answer), and follows the base when it moves on."""
    n = 401
    p = np.stack([np.linspace(0.0, 2.0, n), np.zeros(n), np.zeros(n)], axis=1)
    plan = synthetic_plan(p, d=np.linspace(0.0, 2.0, n), theta=np.zeros(n))
    tol = 0.02
    est = SStarEstimator(plan, EstimatorConfig(base_tolerance_m=tol, window_ahead_s=0.5))
    for _ in range(200):
        e = update_at(est, 0.3, 0.0, np.array([0.6, 0.0, 0.0]))  # EE far ahead: s_b decides
    assert 0.3 + tol - 0.005 - 1e-9 <= e.s_b <= 0.3 + tol + 1e-9
    assert e.s_star == pytest.approx(e.s_b)
    for d in np.linspace(0.3, 0.5, 41):
        e = update_at(est, d, 0.0, np.array([0.6, 0.0, 0.0]))
    assert 0.5 + tol - 0.005 - 1e-9 <= e.s_b <= 0.5 + tol + 1e-9


def test_a_base_off_its_plan_by_more_than_the_tolerance_follows_a_long_still_stretch() -> None:
    """The plan holds the base still over s in [0.1, 0.6] (three search windows) while the EE moves,
    then drives it on; the base is 9 mm (L x 0.03 rad) off its plan throughout, more than the
    tolerance. Its progress crosses the still stretch and follows it when it moves: the search
    goes along with a tie that carries the progress past the best match, instead of staying a
    window behind it for good (s_b stuck at 0.29 and s* with it: a deadlock)."""
    n = 1001
    s = np.linspace(0.0, 1.0, n)
    p = np.stack([s, np.zeros(n), np.zeros(n)], axis=1)
    d = np.where(s < 0.1, s, np.where(s < 0.6, 0.1, s - 0.5))
    plan = synthetic_plan(p, d=d, theta=np.zeros(n))
    est = SStarEstimator(plan)  # window 0.15 m of s, base tolerance 5 mm, L = 0.3 m
    for k in range(0, n, 5):
        e = update_at(est, float(d[k]), 0.03, p[k])
        assert e.s_b >= s[k] - 0.01  # never behind where the base is (up to the match's slack)
    assert e.s_star == pytest.approx(1.0, abs=1e-6)


def test_s_star_monotone_when_a_subsystem_goes_back() -> None:
    n = 201
    p = np.stack([np.linspace(0.0, 2.0, n), np.zeros(n), np.zeros(n)], axis=1)
    plan = synthetic_plan(p, d=np.linspace(0.0, 2.0, n), theta=np.zeros(n))
    est = SStarEstimator(plan)
    history = []
    path = list(np.linspace(0.0, 0.5, 50)) + list(np.linspace(0.5, 0.42, 10)) + list(np.linspace(0.42, 0.8, 40))
    for s in path:
        e = update_at(est, s, 0.0, np.array([s, 0.0, 0.0]))
        history.append(e.s_star)
    assert np.all(np.diff(history) >= 0.0)
    assert min(e.s_b, e.s_a) == pytest.approx(0.8, abs=1e-9) and history[-1] == pytest.approx(0.8, abs=1e-9)


def test_orientation_counts_through_characteristic_length() -> None:
    """A pure tool rotation: the plan's EE stands still, only the orientation moves."""
    n = 51
    angles = np.linspace(0.0, 1.0, n)  # rad about z
    rows = np.zeros((n, ROW_SIZE))
    rows[:, COL_S] = 0.3 * angles
    rows[:, SL_QUAT_EE_W] = np.stack([np.zeros(n), np.zeros(n), np.sin(angles / 2), np.cos(angles / 2)], axis=1)
    rows[:, COL_D] = 0.0
    plan = Plan()
    plan.append_rows(rows)
    est = SStarEstimator(plan, EstimatorConfig(characteristic_length_m=0.3, window_ahead_s=1.0))
    for angle in (0.1, 0.37, 0.62):
        rot = np.array([[math.cos(angle), -math.sin(angle), 0.0], [math.sin(angle), math.cos(angle), 0.0], [0.0, 0.0, 1.0]])
        e = est.update((0.0, 0.0), None, None, None, position_ee_in_world=np.zeros(3), rotation_ee_in_world=rot)
        # the chord metric of the quaternion is not exactly linear in the angle: within 1e-4 m of s
        assert e.s_a == pytest.approx(0.3 * angle, abs=1e-4)


def test_blocked_reason_after_stall_and_no_plan() -> None:
    assert SStarEstimator(Plan()).update((0.0, 0.0), None, None, 0.0, position_ee_in_world=np.zeros(3), rotation_ee_in_world=IDENTITY).reason == "no_plan"
    n = 101
    p = np.stack([np.linspace(0.0, 1.0, n), np.zeros(n), np.zeros(n)], axis=1)
    plan = synthetic_plan(p, d=np.linspace(0.0, 1.0, n), theta=np.zeros(n))
    est = SStarEstimator(plan, EstimatorConfig(stall_time_s=0.3))
    reasons = [update_at(est, 0.3, 0.0, np.array([0.3 + 0.05 * min(k, 1), 0.0, 0.0]), t=0.01 * k).reason for k in range(50)]
    assert reasons[5] == "base_lagging" and reasons[-1] == "blocked"


def test_cost_is_bounded_by_window_not_plan_length() -> None:
    """Counting plan rows read: an update reads three search windows (the base's and the EE's
    matches, the base's tolerance scan) whatever the plan length."""
    n = 200_001
    p = np.stack([np.linspace(0.0, 200.0, n), np.zeros(n), np.zeros(n)], axis=1)
    plan = synthetic_plan(p, d=np.linspace(0.0, 200.0, n), theta=np.zeros(n))

    class CountingRows(np.ndarray):
        reads = 0

        def __getitem__(self, key):  # type: ignore[no-untyped-def]
            out = super().__getitem__(key)
            if isinstance(key, tuple) and isinstance(key[0], slice):
                CountingRows.reads += out.shape[0]
            return out

    plan._rows = plan._rows.view(CountingRows)
    est = SStarEstimator(plan)
    est.reset(150.0)
    update_at(est, 150.0, 0.0, np.array([150.0, 0.0, 0.0]))
    window_rows = int(EstimatorConfig().window_ahead_s / 0.001) + 2  # samples 1 mm apart
    assert 0 < CountingRows.reads <= 3 * window_rows


def test_travelled_distance_integrator() -> None:
    td = TravelledDistance()
    radius = 2.0
    for k in range(101):  # a quarter circle forward, then 0.5 m straight back
        a = 0.5 * math.pi * k / 100
        td.update_from_pose(np.array([radius * math.sin(a), radius * (1 - math.cos(a)), a]))
    assert td.d == pytest.approx(radius * 0.5 * math.pi, rel=1e-4)
    x, y = radius, radius
    for k in range(1, 51):
        td.update_from_pose(np.array([x, y - 0.01 * k, 0.5 * math.pi]))
    assert td.d == pytest.approx(radius * 0.5 * math.pi - 0.5, rel=1e-4)
    other = TravelledDistance(1.0)
    other.update_from_speed(-0.2, 0.5)
    assert other.d == pytest.approx(0.9)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="method"):
        EstimatorConfig(method="joints")
    with pytest.raises(ValueError, match="window_ahead_s"):
        EstimatorConfig(window_ahead_s=-1.0)


def test_reversal_is_followed_leg_by_leg() -> None:
    """An operator reversal: the EE path runs out along x and back over itself. The estimate stays
    on the leg being driven (the out leg ahead in s is taken before the return leg that passes the
    same points), and follows the return leg after the turn."""
    out = np.linspace(0.0, 0.3, 61)
    back = np.linspace(0.3, 0.1, 41)[1:]
    x = np.concatenate([out, back])
    p = np.stack([x, 0.001 * np.arange(x.size) / x.size, np.zeros(x.size)], axis=1)  # a hair apart
    plan = synthetic_plan(p, d=np.zeros(x.size), theta=np.zeros(x.size))
    est = SStarEstimator(plan)
    for i in range(0, x.size, 2):
        e = update_at(est, 0.0, 0.0, p[i])
        assert e.s_a == pytest.approx(plan.s[i], abs=2e-3), i


def test_a_cut_corner_does_not_hold_the_estimate() -> None:
    """A subsystem that cut a sharp corner of its path (its lag) is found past the corner: the
    search takes the best match of the window, not the first local minimum at the corner."""
    leg1 = np.stack([np.linspace(0.0, 0.1, 51), np.zeros(51), np.zeros(51)], axis=1)
    leg2 = np.stack([np.full(50, 0.1), np.linspace(0.002, 0.1, 50), np.zeros(50)], axis=1)
    p = np.concatenate([leg1, leg2])
    plan = synthetic_plan(p, d=np.zeros(len(p)), theta=np.zeros(len(p)))
    est = SStarEstimator(plan)
    update_at(est, 0.0, 0.0, p[45])
    e = update_at(est, 0.0, 0.0, np.array([0.098, 0.05, 0.0]))  # inside the corner, 2 mm off leg 2
    assert e.s_a == pytest.approx(0.15, abs=2e-3)
