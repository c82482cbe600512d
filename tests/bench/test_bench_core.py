"""The core benchmark: the cycle's floor is the Pinocchio calls the cycle really makes (no speed asserted)."""

from __future__ import annotations

import math

import pinocchio

from mm_bringup import bench_core
from mm_coordination import model as model_module
from mm_coordination.model import WholeBodyModel
from mm_coordination.plan import PlanGenerator

import numpy as np


def _plan(model: WholeBodyModel):
    generator = PlanGenerator(model)
    for _ in range(200):
        generator.push(np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0]), 0.01)  # m/s, s
        generator.set_progress(generator.plan.s_end)
    return generator.plan


def test_calls_are_counted_and_pinocchio_restored() -> None:
    model = WholeBodyModel()
    calls = bench_core.kinematics_calls_per_cycle(model, _plan(model), n_cycles=5)
    assert model_module.pin is pinocchio
    # The cycle needs the measured EE pose (FK) and the controller's Jacobian: both counted, whole numbers.
    assert calls["forwardKinematics"] >= 1.0 and calls["computeFrameJacobian"] >= 1.0
    assert all(float(v).is_integer() for v in calls.values())


def test_counter_counts_each_call_it_passes_on() -> None:
    counter = bench_core._CountingPinocchio()
    model = WholeBodyModel()
    saved = model_module.pin
    model_module.pin = counter
    try:
        pose = model.ee_pose_in_world(np.zeros(3), np.array(model.params.arm_home))
        model.jacobian_m(np.zeros(3), np.array(model.params.arm_home))
        model.jacobian_m(np.zeros(3), np.array(model.params.arm_home))
    finally:
        model_module.pin = saved
    assert counter.counts == {"forwardKinematics": 1, "computeFrameJacobian": 2}
    assert np.allclose(pose.translation, model.ee_pose_in_world(np.zeros(3), np.array(model.params.arm_home)).translation)


def test_quick_run_reports_ratios_computed_from_its_figures() -> None:
    figures = bench_core.run(quick=True)
    for key in ("cycle_us_median", "cycle_floor_us_median", "cycle_floor_ratio", "ratio_1e6_1e3",
                "cycle_us_median_1e6", "cycle_us_median_1e3"):
        assert math.isfinite(figures[key]) and figures[key] > 0.0, (key, figures[key])
    assert figures["cycle_us_median"] == figures["cycle_us_median_1e3"]
    # rounded figures: the ratios are those of the figures, to their rounding
    assert math.isclose(figures["cycle_floor_ratio"], figures["cycle_us_median"] / figures["cycle_floor_us_median"],
                        rel_tol=0.01)
    assert math.isclose(figures["ratio_1e6_1e3"], figures["cycle_us_median_1e6"] / figures["cycle_us_median_1e3"],
                        rel_tol=0.01)
    assert figures["cycle_floor_fk_calls"] >= 1.0 and figures["cycle_floor_jacobian_calls"] >= 1.0
