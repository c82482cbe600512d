"""Benchmark of the coordination core: one controller cycle at several plan lengths, plan generation rate.

Every figure stands beside a floor measured in the same run, because absolute times on a shared
2-core machine swing by half between runs:

- the cycle beside the bare Pinocchio calls it makes (``forwardKinematics`` and
  ``computeFrameJacobian`` on the same model and configurations, counted in one instrumented
  cycle): ``cycle_floor_ratio`` is the cycle's time per unit of the kinematics it cannot avoid;
- the three plan lengths and the floor are measured in interleaved rounds, so a load swing hits
  all of them alike and ``ratio_1e6_1e3`` compares like with like.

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
from typing import Any

import numpy as np
import pinocchio as pin

from mm_coordination import model as model_module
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


class _Measurements:
    """The inputs of a walk along the plan: one measured state per cycle, a little off the plan."""

    def __init__(self, plan: Plan, n_cycles: int, start_index: int) -> None:
        rows = plan.rows
        self.items: list[Measurement] = []
        for k in range(n_cycles):
            row = rows[start_index + k]
            base_pose = row[SL_BASE] + np.array([0.002, -0.001, 0.003])  # m, m, rad
            q_arm = row[SL_Q_ARM] + 0.001  # rad
            self.items.append(Measurement(float(row[COL_T]), base_pose, np.array([0.05, 0.02]),
                                          float(row[COL_D]) - 0.002, q_arm))


def _cycle_times(model: WholeBodyModel, plan: Plan, n_cycles: int, start_index: int) -> np.ndarray:
    """Per-cycle times [us] of estimate + control, walking forward along the plan from start_index."""
    estimator = SStarEstimator(plan, EstimatorConfig())
    controller = make_controller("perceptive", model, ControllerConfig())
    dt = 0.01  # s
    estimator.reset(float(plan.s[start_index]))
    times = np.empty(n_cycles)
    for k, meas in enumerate(_Measurements(plan, n_cycles, start_index).items):
        t_now = meas.t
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


class _CountingPinocchio:
    """Stands in for the ``pin`` module inside ``mm_coordination.model`` and counts the kinematics calls."""

    COUNTED = ("forwardKinematics", "computeFrameJacobian")

    def __init__(self) -> None:
        self.counts = dict.fromkeys(self.COUNTED, 0)

    def __getattr__(self, name: str) -> Any:
        target = getattr(pin, name)
        if name not in self.COUNTED:
            return target

        def counted(*args: Any) -> Any:
            self.counts[name] += 1
            return target(*args)

        return counted


def kinematics_calls_per_cycle(model: WholeBodyModel, plan: Plan, n_cycles: int = 20) -> dict[str, float]:
    """Mean Pinocchio kinematics calls per cycle, counted by instrumenting ``mm_coordination.model``.

    Counted, not assumed: the floor must be what this cycle really calls, whatever the laws become.

    Args:
        model: The model the cycle uses.
        plan: The plan walked (its end, as in :func:`run`).
        n_cycles: Cycles counted [-].

    Returns:
        Calls per cycle by Pinocchio function name [-].
    """
    start = max(len(plan) - n_cycles - 1, 0)
    counter = _CountingPinocchio()
    saved = model_module.pin
    model_module.pin = counter  # type: ignore[assignment]
    try:
        _cycle_times(model, plan, n_cycles, start)
    finally:
        model_module.pin = saved
    return {name: count / n_cycles for name, count in counter.counts.items()}


def kinematics_floor_times(model: WholeBodyModel, plan: Plan, n_cycles: int, start_index: int,
                           calls: dict[str, float]) -> np.ndarray:
    """Per-cycle times [us] of the bare Pinocchio calls a cycle makes, on the same configurations.

    Args:
        model: The model (its Pinocchio model and a fresh data).
        plan: The plan walked.
        n_cycles: Cycles [-].
        start_index: First plan row.
        calls: Calls per cycle (:func:`kinematics_calls_per_cycle`), rounded to whole calls.
    """
    pin_model = model.model
    data = pin_model.createData()
    frame_id = pin_model.getFrameId(model.params.ee_link)
    n_fk = int(round(calls["forwardKinematics"]))
    n_jac = int(round(calls["computeFrameJacobian"]))
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    arm_q = [pin_model.joints[pin_model.getJointId(name)].idx_q for name in model.params.arm_joints]
    configurations = []
    for meas in _Measurements(plan, n_cycles, start_index).items:
        q = pin.neutral(pin_model)
        q[0], q[1] = meas.base_pose[0], meas.base_pose[1]
        q[2], q[3] = np.cos(meas.base_pose[2]), np.sin(meas.base_pose[2])
        q[arm_q] = meas.q_arm
        configurations.append(q)
    times = np.empty(n_cycles)
    for k, q in enumerate(configurations):
        t0 = time.perf_counter()
        for _ in range(n_fk):
            pin.forwardKinematics(pin_model, data, q)
        for _ in range(n_jac):
            pin.computeFrameJacobian(pin_model, data, q, frame_id, frame)
        times[k] = time.perf_counter() - t0
    return times * 1e6


LENGTHS = (("1e3", 1000), ("1e5", 100_000), ("1e6", 1_000_000))


def run(quick: bool = False) -> dict[str, Any]:
    """Run the core benchmark.

    Args:
        quick: Fewer rounds and a shorter plan generation (for tests).

    Returns:
        ``cycle_us_median``, ``cycle_us_p99`` (1e3-sample plan), ``cycle_us_median_1e3``,
        ``cycle_us_median_1e5``, ``cycle_us_median_1e6`` [us]; the floor
        ``cycle_floor_us_median`` [us] (bare Pinocchio FK + Jacobian calls of one cycle, counted in
        ``cycle_floor_fk_calls`` / ``cycle_floor_jacobian_calls``), ``cycle_floor_ratio`` (cycle
        median / floor median) [-]; ``ratio_1e6_1e3`` [-]; ``plan_samples_per_s``; and
        ``load_1min`` (the machine's 1-minute load average at the end).
    """
    model = WholeBodyModel()
    n_gen = 1000 if quick else 3000
    block, rate = _generate(model, n_gen)
    rounds = 3 if quick else 10
    per_round = 100 if quick else 200
    out: dict[str, Any] = {"plan_samples_per_s": round(rate, 1)}
    plans = {label: (_replicate(block, n_rows) if n_rows > len(block) else block) for label, n_rows in LENGTHS}
    calls = kinematics_calls_per_cycle(model, plans["1e3"])
    samples: dict[str, list[np.ndarray]] = {label: [] for label, _ in LENGTHS}
    samples["floor"] = []
    for r in range(rounds + 1):  # round 0 warms up and is dropped
        for label, plan in plans.items():
            cycles = min(per_round, len(plan) - 2)
            start = max(len(plan) - cycles - 1, 0)  # the end of the plan: where a live robot is
            times = _cycle_times(model, plan, cycles, start)
            if r > 0:
                samples[label].append(times)
            if label == "1e3":
                floor = kinematics_floor_times(model, plan, cycles, start, calls)
                if r > 0:
                    samples["floor"].append(floor)
    merged = {label: np.concatenate(parts) for label, parts in samples.items()}
    for label, _ in LENGTHS:
        out[f"cycle_us_median_{label}"] = round(float(np.median(merged[label])), 1)
    out["cycle_us_median"] = out["cycle_us_median_1e3"]
    out["cycle_us_p99"] = round(float(np.percentile(merged["1e3"], 99)), 1)
    floor_median = float(np.median(merged["floor"]))
    out["cycle_floor_us_median"] = round(floor_median, 2)
    out["cycle_floor_fk_calls"] = calls["forwardKinematics"]
    out["cycle_floor_jacobian_calls"] = calls["computeFrameJacobian"]
    out["cycle_floor_ratio"] = round(float(np.median(merged["1e3"])) / floor_median, 2)
    out["ratio_1e6_1e3"] = round(out["cycle_us_median_1e6"] / out["cycle_us_median_1e3"], 3)
    out["cycle_rounds"] = rounds
    out["load_1min"] = round(os.getloadavg()[0], 2)
    return out


def main() -> int:
    """Print the benchmark as one JSON object."""
    print(json.dumps(run(quick="--quick" in sys.argv[1:])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
