"""Plan windows (mm_coordination.plan.PlanWindow): a long session at constant memory, and nothing a
cycle reads is lost."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_coordination.model import WholeBodyModel
from mm_coordination.plan import COL_S, COL_T, ROW_SIZE, Plan, PlanConfig, PlanError, PlanWindow, plan_id, same_plan
from mm_coordination.testplant import Scenario, e2_twist_stream, simulate


def _rows(start: int, n: int, ds: float = 0.002, dt: float = 0.02, t0: float = 3.0) -> np.ndarray:
    """Synthetic samples of plan indexes [start, start + n): s and t evenly spaced, the rest an index code."""
    index = np.arange(start, start + n, dtype=float)
    rows = np.tile(index[:, None], (1, ROW_SIZE))
    rows[:, COL_S] = ds * index
    rows[:, COL_T] = t0 + dt * index
    return rows


def test_a_long_session_keeps_a_bounded_window_and_its_name() -> None:
    """Eight hours at 50 samples a second (1.44 million samples), the robot just behind the end:
    the rows held and the storage stay bounded, the plan keeps its name and its plan indexes, and
    the window holds every sample from the margin behind the robot on, unchanged."""
    window = PlanWindow(behind_s=0.5, behind_rows=5000)
    plan = Plan(capacity=1024)
    n_total, block = 8 * 3600 * 50, 500
    peak_rows = peak_bytes = 0
    for start in range(0, n_total, block):
        plan.append_rows(_rows(start, block), start_index=start)
        s_robot = plan.s_end - 0.3  # the backlog bound behind the end
        window.apply(plan, s_robot)
        peak_rows, peak_bytes = max(peak_rows, len(plan)), max(peak_bytes, plan.nbytes)
    assert plan.end_index == n_total and plan_id(plan) == pytest.approx(3.0) and same_plan(plan, 3.0)
    # 0.5 m behind + 0.3 m ahead at 2 mm a sample = 400 samples needed; storage at most 4x that, rounded
    assert peak_rows <= 2048 and peak_bytes <= 2048 * (ROW_SIZE + 2) * 8
    first = plan.first_index
    assert plan.s[0] <= s_robot - 0.5
    np.testing.assert_array_equal(plan.to_rows(first), _rows(first, n_total - first))
    with pytest.raises(PlanError, match="holds them from"):
        plan.to_rows(first - 1)


def test_without_releases_the_plan_grows_and_a_window_never_moves_back() -> None:
    plan = Plan(capacity=64)
    plan.append_rows(_rows(0, 10_000))
    assert len(plan) == 10_000  # nothing released: everything held
    plan.release_before(100.0)  # past the end (s_end = 20 m)
    plan.release_before(1.0)  # a release never moves back
    assert plan.needed_index == plan.end_index - 2  # and never the last two samples
    plan.append_rows(_rows(10_000, 10))
    assert len(plan) == 12 and plan.first_index == 9_998


def test_a_creeping_robot_keeps_at_most_behind_rows() -> None:
    """1 um of s a sample: half a metre behind would be 500 000 samples; the window keeps 100."""
    window = PlanWindow(behind_s=0.5, behind_rows=100)
    plan = Plan(capacity=256)
    peak = 0
    for start in range(0, 20_000, 100):  # blocks of 100: 100 behind + the block are needed
        plan.append_rows(_rows(start, 100, ds=1e-6), start_index=start)
        window.apply(plan, plan.s_end)
        peak = max(peak, plan.nbytes)
    assert peak <= 512 * (ROW_SIZE + 2) * 8


def test_windowed_cycles_command_exactly_as_with_the_whole_plan() -> None:
    """The closed loop through the nodes' cycles, with a window of 5 cm and 20 samples released
    every step and a storage of 64 rows (compacted every few dozen samples), commands bit for bit
    what it commands holding the whole plan: each cycle's ``read_from`` names all it reads."""
    model = WholeBodyModel()
    case = Scenario("e2-like", e2_twist_stream(seed=3, duration_s=12.0, dt_s=0.01), duration_s=12.0)
    whole = simulate(case, "perceptive", model=model)
    windowed = simulate(case, "perceptive", model=model, plan_config=PlanConfig(capacity=64),
                        window=PlanWindow(behind_s=0.05, behind_rows=20))
    assert windowed.plan.end_index == whole.plan.end_index > 500
    assert windowed.plan.first_index > 0  # it was trimmed (and compacted: a storage of 64 rows had to)
    for a, b in zip(whole.commands, windowed.commands):
        assert a.status == b.status
        np.testing.assert_array_equal(a.u_wheels, b.u_wheels)
        np.testing.assert_array_equal(a.qdot_arm, b.qdot_arm)
    np.testing.assert_array_equal(whole.s_star, windowed.s_star)
    np.testing.assert_array_equal(whole.s_ref, windowed.s_ref)
    assert math.isfinite(windowed.s_star[-1])
