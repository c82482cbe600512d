"""``scripts/mm bench-shift --hours 8``: memory and cycle time over an operator's shift, in process.

An operator drives for hours, and every node that holds the plan must stay flat in memory and
time however long the session is: each holder keeps only the window its readers still need
(:meth:`mm_coordination.plan.Plan.forget_before`; the bag keeps the history). This benchmark
drives the nodes' own cycles in process for hours of simulated time on the kinematic test plant,
with the three plan holders of the graph kept apart as the graph keeps them:

- ``motion_plan``: the generator's plan, whose rows go out in chunks every ``CHUNK_PERIOD_S``; it
  keeps the window behind the s* it hears that it re-sends to a reader joining mid-plan;
- ``perceptive_reference``: its copy, rebuilt from those chunks, read by the s* estimator;
- ``coordination_controller``: its copy, read by the control cycle and its supervisor.

Operator input is human-like: smooth random twists (second-order low-passed noise), pauses, and
a slow pull back toward the starting height and orientation, as a person keeps the tool where
they can see it. One plan runs the whole shift unless the supervisor ends it (each end is
counted). Reported per minute of simulated time and compared first minute against last: each
holder's plan bytes and rows, the process's resident memory, and the median times of the
control cycle, the estimator update and the generator push, each beside a floor timed in the same
minute (:func:`_floor_us`): their ratios hold when the machine's speed swings. Target: the last
minute's figures within 10 % of the first minute's. Nothing here asserts on time; the test suite runs a short
shift and checks the held rows (`tests/bringup/test_bench_shift.py`).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import psutil

from mm_coordination.control import ControllerConfig
from mm_coordination.cycle import ControlCycle, ControlCycleConfig
from mm_coordination.estimation import EstimationCycle
from mm_coordination.model import WholeBodyModel
from mm_coordination.perceptive import EstimatorConfig
from mm_coordination.plan import ROW_SIZE, SL_P_EE_W, Plan, plan_id
from mm_coordination.planning import PlanningConfig, PlanningCycle
from mm_coordination.testplant import KinematicPlant, PlantConfig

__all__ = ["HumanShift", "ShiftConfig", "add_arguments", "run", "run_shift"]

CONTROL_DT_S = 0.01  # the controller runs on every state, at 100 Hz
PLAN_EVERY = 2  # the generator and the estimator at 50 Hz
CHUNK_PERIOD_S = 0.1  # motion_plan's chunk period
MINUTE_S = 60.0
HOLDERS = ("motion_plan", "perceptive_reference", "coordination_controller")
TARGET_RATIO = 1.10


@dataclass(frozen=True)
class ShiftConfig:
    """What the shift is.

    Attributes:
        hours: Simulated session length [h].
        method: Control method.
        seed: Seed of the operator's input.
        linear_mps: Typical peak linear EE speed asked [m/s].
        angular_radps: Typical peak angular EE speed asked [rad/s].
        bandwidth_hz: Cut-off of the operator's input [Hz].
        pause_every_s: Mean time between the operator's pauses [s].
        pause_s: Range of a pause's length [s].
        return_gain_per_s: Pull of the EE reference's height and orientation back to the start [1/s].
    """

    hours: float = 8.0
    method: str = "perceptive"
    seed: int = 1
    linear_mps: float = 0.06
    angular_radps: float = 0.1
    bandwidth_hz: float = 0.3
    pause_every_s: float = 60.0
    pause_s: tuple[float, float] = (2.0, 10.0)
    return_gain_per_s: float = 0.3


class HumanShift:
    """Endless human-like operator twists, one per control period (streamed, O(1) memory)."""

    def __init__(self, config: ShiftConfig) -> None:
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._a = math.exp(-2.0 * math.pi * config.bandwidth_hz * CONTROL_DT_S)
        self._y1 = np.zeros(6)
        self._y2 = np.zeros(6)
        # the filter's output spread, so that the typical peak (3 sigma) is the speed asked
        calibrate = np.random.default_rng(config.seed + 1).standard_normal((20000, 6))
        out = np.empty((calibrate.shape[0], 6))
        for k, noise in enumerate(calibrate):
            out[k] = self._low_pass(noise)
        self._y1[:] = 0.0
        self._y2[:] = 0.0
        sigma = out[2000:].std(axis=0)
        peak = np.array([config.linear_mps] * 3 + [config.angular_radps] * 3)
        self._gain = peak / (3.0 * sigma)
        self._peak = peak
        self._pause_until = -math.inf
        self._next_pause = self._rng.exponential(config.pause_every_s)

    def _low_pass(self, noise: np.ndarray) -> np.ndarray:
        """One step of the second-order low-pass filter on ``noise``; returns its output."""
        self._y1 = self._a * self._y1 + (1.0 - self._a) * noise
        self._y2 = self._a * self._y2 + (1.0 - self._a) * self._y1
        return self._y2

    def twist(self, t: float, p_ref: np.ndarray, p_start: np.ndarray, rot_ref: np.ndarray,
              rot_start: np.ndarray) -> np.ndarray:
        """The operator's world-aligned twist at ``t`` [s], given where the EE reference is."""
        cfg = self.config
        filtered = self._low_pass(self._rng.standard_normal(6))
        if t >= self._next_pause:
            self._pause_until = t + self._rng.uniform(*cfg.pause_s)
            self._next_pause = self._pause_until + self._rng.exponential(cfg.pause_every_s)
        if t < self._pause_until:
            return np.zeros(6)
        twist = filtered * self._gain
        twist[2] -= cfg.return_gain_per_s * float(p_ref[2] - p_start[2])
        twist[3:] -= cfg.return_gain_per_s * pin.log3(rot_ref @ rot_start.T)
        return np.clip(twist, -self._peak, self._peak)


@dataclass
class _Minute:
    """Figures of one minute of simulated time."""

    cycle_us: list[float] = field(default_factory=list)
    estimate_us: list[float] = field(default_factory=list)
    push_us: list[float] = field(default_factory=list)
    floor_us: list[float] = field(default_factory=list)


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


FLOOR_EVERY = 20  # control cycles between two timings of the floor


def _floor_us(model: WholeBodyModel, base_pose: np.ndarray, q_arm: np.ndarray) -> float:
    """The machine's speed now: the time [us] of the same kind of work as a cycle's (one FK +
    Jacobian pass through the model, a 6x7 SVD) on fixed inputs, timed between the cycles all
    minute long. Times swing by half on a shared machine; the cycle's ratio to this floor, taken
    over the same minute, does not."""
    began = time.perf_counter_ns()
    jacobian = model.kinematics(base_pose, q_arm).jacobian_arm_world
    np.linalg.svd(jacobian, compute_uv=False)
    return (time.perf_counter_ns() - began) * 1e-3


def run_shift(config: ShiftConfig, model: WholeBodyModel | None = None,
              progress: bool = False) -> dict[str, Any]:
    """Drive one shift; returns the per-minute series and the first / last minute comparison."""
    model = model if model is not None else WholeBodyModel()
    plant = KinematicPlant(model, PlantConfig())
    planning = PlanningCycle(model, PlanningConfig(twist_timeout_s=10.0 * CONTROL_DT_S * PLAN_EVERY,
                                                   limit_backlog=config.method != "traditional"))
    estimation = EstimationCycle(model, EstimatorConfig(
        method="paper" if config.method == "perceptive_paper" else "compensated"))
    control = ControlCycle(model, ControlCycleConfig(method=config.method, controller=ControllerConfig(),
                                                     period_s=CONTROL_DT_S))
    operator = HumanShift(config)
    start = model.ee_pose_in_world(plant.base_pose, plant.q_arm)
    p_start, rot_start = start.translation.copy(), start.rotation.copy()
    copies = {name: Plan() for name in HOLDERS[1:]}
    steps = int(round(config.hours * 3600.0 / CONTROL_DT_S))
    per_minute = int(round(MINUTE_S / CONTROL_DT_S))
    chunk_every = int(round(CHUNK_PERIOD_S / CONTROL_DT_S))
    series: dict[str, list[float]] = {k: [] for k in (
        "minute", "rss_bytes", "cycle_us_median", "estimate_us_median", "push_us_median", "floor_us_median",
        "cycle_floor_ratio", "estimate_floor_ratio", "push_floor_ratio", "rows_generated",
        *(f"{h}_bytes" for h in HOLDERS), *(f"{h}_rows" for h in HOLDERS))}
    peaks = {h: 0 for h in HOLDERS}
    minute = _Minute()
    plans, faults = 1, 0
    rows_of_ended_plans, rows_of_plan = 0, 0
    estimate, estimate_plan = None, math.nan
    clock = time.perf_counter_ns
    process = psutil.Process()
    wall0 = time.perf_counter()
    planning.tick(0.0, plant.base_pose, plant.q_arm)
    floor_base, floor_q = plant.base_pose.copy(), plant.q_arm.copy()
    for k in range(steps):
        t_now = (k + 1) * CONTROL_DT_S
        gen = planning.generator
        if k % PLAN_EVERY == 0:
            if gen is not None:
                p_ref = gen.plan.rows[-1, SL_P_EE_W]
                planning.on_twist(operator.twist(t_now, p_ref, p_start, gen.reference_rotation, rot_start),
                                  "odom", t_now)
            began = clock()
            tick = planning.tick(t_now, plant.base_pose, plant.q_arm)
            minute.push_us.append((clock() - began) * 1e-3)
            if tick.began:
                plans += 1
                rows_of_ended_plans += rows_of_plan
                copies = {name: Plan() for name in HOLDERS[1:]}
        gen = planning.generator
        if gen is None:
            continue
        plan = gen.plan
        rows_of_plan = plan.end_index
        if k % chunk_every == 0 or plan.end_index <= 2:  # the chunks reach both readers
            for copy in copies.values():
                copy.append_rows(plan.to_rows(copy.end_index), start_index=copy.end_index)
            planning.forget_unneeded()  # motion_plan keeps the window a (re)joining reader needs
        measurement = plant.measure()._replace(t=t_now)
        ours = copies["perceptive_reference"]
        if k % PLAN_EVERY == 0 and len(ours):
            began = clock()
            estimate = estimation.step(ours, measurement, t_now)
            minute.estimate_us.append((clock() - began) * 1e-3)
            estimate_plan = plan_id(ours)
            ours.forget_unread(estimation.oldest_s(ours))
            planning.set_progress(estimate.s_star, estimate_plan)
        theirs = copies["coordination_controller"]
        began = clock()
        out = control.step(theirs, estimate, estimate_plan, measurement, t_now)
        minute.cycle_us.append((clock() - began) * 1e-3)
        if out is None:
            continue
        theirs.forget_unread(control.oldest_s(theirs))
        if out.fault:
            faults += 1
            planning.on_fault(plan_id(theirs))
        plant.step(out.command.u_wheels, out.command.qdot_arm, CONTROL_DT_S)
        if k % FLOOR_EVERY == 0:
            minute.floor_us.append(_floor_us(model, floor_base, floor_q))
        for name, held in (("motion_plan", plan), *copies.items()):
            peaks[name] = max(peaks[name], held.nbytes)
        if (k + 1) % per_minute == 0:
            series["minute"].append((k + 1) // per_minute)
            series["rss_bytes"].append(process.memory_info().rss)
            series["cycle_us_median"].append(_median(minute.cycle_us))
            series["estimate_us_median"].append(_median(minute.estimate_us))
            series["push_us_median"].append(_median(minute.push_us))
            floor = _median(minute.floor_us)
            series["floor_us_median"].append(floor)
            for name in ("cycle", "estimate", "push"):
                series[f"{name}_floor_ratio"].append(series[f"{name}_us_median"][-1] / floor)
            series["rows_generated"].append(rows_of_ended_plans + rows_of_plan)
            for name, held in (("motion_plan", plan), *copies.items()):
                series[f"{name}_bytes"].append(held.nbytes)
                series[f"{name}_rows"].append(len(held))
            minute = _Minute()
            if progress:
                done = (k + 1) / steps
                print(f"mm bench-shift: {done * 100:5.1f} %  minute {series['minute'][-1]}, "
                      f"cycle {series['cycle_us_median'][-1]:.0f} us, rss {series['rss_bytes'][-1] / 2**20:.1f} MiB",
                      flush=True)
    result = _summary(config, series, peaks, plans, faults, time.perf_counter() - wall0)
    result["rows_generated"] = rows_of_ended_plans + rows_of_plan
    result["final_base_pose"] = plant.base_pose.tolist()
    result["final_q_arm"] = plant.q_arm.tolist()
    return result


def _summary(config: ShiftConfig, series: dict[str, list[float]], peaks: dict[str, int], plans: int,
             faults: int, wall_s: float) -> dict[str, Any]:
    """First minute against last, per figure, with the series."""
    compared = ["rss_bytes", "cycle_floor_ratio", "estimate_floor_ratio", "push_floor_ratio", "cycle_us_median",
                "estimate_us_median", "push_us_median", "floor_us_median", *(f"{h}_bytes" for h in HOLDERS)]
    rows = {}
    for key in compared:
        values = series[key]
        if len(values) < 2:
            continue
        first, last = float(values[0]), float(values[-1])
        rows[key] = {"first_minute": first, "last_minute": last, "peak": float(max(values)),
                     "ratio": last / first if first > 0 else math.nan}
    return {
        "hours": config.hours, "method": config.method, "seed": config.seed,
        "plans": plans, "supervisor_faults": faults, "wall_s": round(wall_s, 1),
        "peak_plan_bytes": peaks, "compared": rows, "target_ratio": TARGET_RATIO, "series": series,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``mm bench-shift`` options."""
    parser.add_argument("--hours", type=float, default=8.0, help="simulated session length [h] (default: 8)")
    parser.add_argument("--method", default="perceptive", choices=("perceptive", "perceptive_paper", "traditional"))
    parser.add_argument("--seed", type=int, default=1, help="seed of the operator's input")
    parser.add_argument("--json", type=str, default="", help="also write the figures and series to this file")


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.hours) and args.hours > 0.0):
        print(f"mm bench-shift: --hours must be > 0, got {args.hours}")
        return 2
    result = run_shift(ShiftConfig(hours=args.hours, method=args.method, seed=args.seed), progress=True)
    print(f"mm bench-shift: {args.hours} h of {args.method} in {result['wall_s']} s wall: "
          f"{result['rows_generated']} plan rows generated, {result['plans']} plan(s), "
          f"{result['supervisor_faults']} supervisor stop(s)")
    print(f"{'figure':32} {'first minute':>14} {'last minute':>14} {'ratio':>7}  target <= {TARGET_RATIO}")
    for key, row in result["compared"].items():
        print(f"{key:32} {row['first_minute']:14.2f} {row['last_minute']:14.2f} {row['ratio']:7.3f}")
    for name, peak in result["peak_plan_bytes"].items():
        rows = result["series"][f"{name}_rows"]
        print(f"{name:24} peak plan bytes {peak:10d}, rows held at the minutes: max {max(rows, default=0)}")
    print(f"without the window the plan would hold {result['rows_generated']} rows "
          f"({result['rows_generated'] * (ROW_SIZE + 2) * 8 * 3 / 2**20:.1f} MiB in the three holders)")
    if args.json:
        with open(args.json, "w") as out:
            json.dump(result, out, indent=1)
    return 0
