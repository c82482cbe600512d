"""The stand-in benchmark: its floor steps the same world, and the ratios are computed from the run (no speed asserted)."""

from __future__ import annotations

import math

import numpy as np

from mm_bringup import bench_sim


def test_quick_run_reports_the_figure_beside_its_floor() -> None:
    figures = bench_sim.run(quick=True)
    for key in ("sim_real_time_factor", "sim_floor_real_time_factor", "sim_overhead_ratio",
                "sim_overhead_us_per_actuator_period", "wall_seconds", "floor_wall_seconds"):
        assert math.isfinite(figures[key]), (key, figures[key])
    assert figures["sim_seconds"] == 4 * 0.5  # s: quick = 4 rounds of 0.5 s, each of the two
    assert figures["wall_seconds"] > 0.0 and figures["floor_wall_seconds"] > 0.0
    assert math.isclose(figures["sim_real_time_factor"], figures["sim_seconds"] / figures["wall_seconds"])
    assert math.isclose(figures["sim_floor_real_time_factor"], figures["sim_seconds"] / figures["floor_wall_seconds"])
    assert math.isclose(figures["sim_overhead_ratio"], figures["wall_seconds"] / figures["floor_wall_seconds"])


def test_the_floor_steps_the_same_moving_world() -> None:
    """Raw stepping advances the stand-in's own bodies: the robot keeps moving under the held targets."""
    from mm_sim_bridge.config import SimConfig
    from mm_sim_bridge.pybullet_backend import PyBulletBackend

    with PyBulletBackend(SimConfig(physics_rate_hz=1000.0)) as backend:
        bench_sim._standin_round(backend, 0.0, 50)  # 0.5 s: base and arm moving
        backend.step(n_steps=1)  # refresh the state the backend reads
        before = backend.state()
        bench_sim._raw_round(backend.client_id, 100)  # 0.5 s of bare stepSimulation
        backend.step(n_steps=1)
        after = backend.state()
    moved_m = float(np.linalg.norm(after.position_base_in_world[:2] - before.position_base_in_world[:2]))
    assert moved_m > 0.02  # m: the base drove on during the raw round (0.3 m/s commanded)
    assert not np.allclose(after.q_arm_rad, before.q_arm_rad)
