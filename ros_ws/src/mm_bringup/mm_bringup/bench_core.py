"""Benchmark of the coordination core: one controller cycle at several plan lengths, plan generation rate.

One cycle is what the perceptive graph does per control period: forward kinematics of the measured
state, the s* estimate (windowed search in the plan), and the ``perceptive`` controller step (its
own FK + Jacobians, the governed reference, the base law and the arm law). Long plans are built by
replicating a generated block of rows with s, t, d shifted, so the search sees a realistic plan.
Prints nothing itself; ``scripts/mm bench --json`` prints the dict :func:`run` returns.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

from mm_coordination.control import ControllerConfig, Measurement, make_controller
from mm_coordination.model import WholeBodyModel
from mm_coordination.perceptive import EstimatorConfig, SStarEstimator
from mm_coordination.plan import COL_D, COL_S, COL_T, SL_BASE, SL_Q_ARM, Plan, PlanGenerator
from mm_coordination.testplant import e2_twist_stream

__all__ = ["run"]


def _generate(model: WholeBodyModel, n_samples: int) -> tuple[Plan, float]:
    """Generate a plan from a seeded E2-like stream; returns (plan, samples per second)."""
    generator = PlanGenerator(model)
    dt = 0.01  # s
    twist = e2_twist_stream(seed=7, duration_s=n_samples * dt + 1.0, dt_s=dt)
    start = time.perf_counter()
    for k in range(n_samples):
        generator.push(twist(k * dt), dt)
        generator.set_progress(generator.plan.s_end)
    elapsed = time.perf_counter() - start
    return generator.plan, len(generator.plan) / elapsed


def _replicate(block: Plan, n_rows: int) -> Plan:
    """A plan of n_rows rows made of copies of ``block`` shifted in s, t and d (continuous)."""
    rows = block.rows[1:]
    ds = block.s_end - block.s[0]
    dt = block.t_end - block.t[0]
    dd = float(block.rows[-1, COL_D] - block.rows[0, COL_D])
    plan = Plan(n_rows + 1)
    plan.append_rows(block.rows[:1])
    k = 0
    while len(plan) < n_rows:
        chunk = rows[: n_rows - len(plan)].copy()
        chunk[:, COL_S] += k * ds
        chunk[:, COL_T] += k * dt
        chunk[:, COL_D] += k * dd
        plan.append_rows(chunk)
        k += 1
    return plan


def _cycle_times(model: WholeBodyModel, plan: Plan, n_cycles: int, start_index: int) -> np.ndarray:
    """Per-cycle times [us] of estimate + control, walking forward along the plan from start_index."""
    estimator = SStarEstimator(plan, EstimatorConfig())
    controller = make_controller("perceptive", model, ControllerConfig())
    dt = 0.01  # s
    rows = plan.rows
    estimator.reset(float(plan.s[start_index]))
    times = np.empty(n_cycles)
    for k in range(n_cycles):
        i = start_index + k
        row = rows[i]
        base_pose = row[SL_BASE] + np.array([0.002, -0.001, 0.003])  # a little off the plan
        q_arm = row[SL_Q_ARM] + 0.001
        t_now = float(row[COL_T])
        meas = Measurement(t_now, base_pose, np.array([0.05, 0.02]), float(row[COL_D]) - 0.002, q_arm)
        t0 = time.perf_counter()
        pose = model.ee_pose_in_world(meas.base_pose, meas.q_arm)
        estimate = estimator.update(
            (meas.d, meas.base_pose[2]),
            None,
            meas.q_arm,
            t_now,
            position_ee_in_world=pose.translation,
            rotation_ee_in_world=pose.rotation,
        )
        controller.step(plan, meas, estimate, t_now, dt)
        times[k] = time.perf_counter() - t0
    return times * 1e6


def run(quick: bool = False) -> dict:
    """Run the core benchmark.

    Args:
        quick: Fewer cycles and no 1e6-sample plan build beyond what is needed (for tests).

    Returns:
        ``cycle_us_median``, ``cycle_us_p99`` (1e3-sample plan), ``cycle_us_median_1e3``,
        ``cycle_us_median_1e5``, ``cycle_us_median_1e6`` [us], ``plan_samples_per_s``,
        ``ratio_1e6_1e3`` and ``load_1min`` (the machine's 1-minute load average at the end: the
        figures are wall-clock times on a shared machine).
    """
    model = WholeBodyModel()
    n_gen = 1000 if quick else 3000
    block, rate = _generate(model, n_gen)
    n_cycles = 300 if quick else 2000
    out: dict[str, float] = {"plan_samples_per_s": round(rate, 1)}
    for label, n_rows in (("1e3", 1000), ("1e5", 100_000), ("1e6", 1_000_000)):
        plan = _replicate(block, n_rows) if n_rows > len(block) else block
        cycles = min(n_cycles, len(plan) - 2)
        start = max(len(plan) - cycles - 1, 0)  # the end of the plan: where a live robot is
        _cycle_times(model, plan, min(50, cycles), start)  # warm-up
        times = _cycle_times(model, plan, cycles, start)
        out[f"cycle_us_median_{label}"] = round(float(np.median(times)), 1)
        if label == "1e3":
            out["cycle_us_median"] = round(float(np.median(times)), 1)
            out["cycle_us_p99"] = round(float(np.percentile(times, 99)), 1)
    out["ratio_1e6_1e3"] = round(out["cycle_us_median_1e6"] / out["cycle_us_median_1e3"], 3)
    out["load_1min"] = round(os.getloadavg()[0], 2)
    return out


def main() -> int:
    """Print the benchmark as one JSON object."""
    print(json.dumps(run(quick="--quick" in sys.argv[1:])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
