"""Speed benchmark of the PyBullet stand-in beside raw PyBullet stepping of the same world.

``run()`` drives the backend as the experiment runner does (100 Hz control: state read and
commands set every 10 ms; 1 kHz physics in 200 Hz actuator periods) and reports the real-time
factor. Its floor is raw stepping of the *same* world: the same client, bodies and engine
parameters, the motors holding the targets the stand-in last set, and nothing but
``pybullet.stepSimulation`` (one call per actuator period, as the backend makes). The two run in
interleaved rounds, so a load swing on the shared machine hits both alike; their ratio is the
stand-in's own overhead (actuator models, joint reads, odometry, state records), which does not
swing with the machine the way the absolute factor does. ``scripts/mm bench --json`` includes the
result; nothing here asserts on time.
"""

from __future__ import annotations

import math
import time
from typing import Any

__all__ = ["run"]

CONTROL_DT_S = 0.01  # s: the experiment runner's control period


def _standin_round(backend: Any, t0_s: float, n_control: int) -> float:
    """Drive the stand-in for ``n_control`` control periods from sim time ``t0_s``; returns the wall time [s]."""
    start = time.perf_counter()
    for k in range(n_control):
        t = t0_s + k * CONTROL_DT_S
        state = backend.state()
        backend.set_base_velocity(0.3, 0.3 * math.sin(0.5 * t))  # m/s, rad/s
        backend.set_arm_velocities([0.2 * math.sin(t + i) for i in range(7)])  # rad/s
        _ = state.odometry
        backend.step(CONTROL_DT_S)
    return time.perf_counter() - start


def _raw_round(client_id: int, n_steps: int) -> float:
    """``n_steps`` bare ``stepSimulation`` calls on the same client; returns the wall time [s]."""
    import pybullet as pb

    step = pb.stepSimulation
    start = time.perf_counter()
    for _ in range(n_steps):
        step(physicsClientId=client_id)
    return time.perf_counter() - start


def run(quick: bool = False) -> dict[str, Any]:
    """Measure the stand-in's real-time factor and its floor, raw PyBullet stepping.

    Args:
        quick: 4 rounds of 0.5 s of sim time each (2 s) instead of 20 (10 s), for each of the two.

    Returns:
        ``sim_real_time_factor`` (stand-in sim time / wall time [-]), ``sim_floor_real_time_factor``
        (raw stepping, the same world [-]), ``sim_overhead_ratio`` (stand-in wall / raw wall for
        the same sim time [-], >= 1), ``sim_overhead_us_per_actuator_period`` [us] (what the
        stand-in adds per actuator period), ``sim_seconds`` [s] (each), ``wall_seconds`` and
        ``floor_wall_seconds`` [s], ``physics_rate_hz``, ``actuator_rate_hz``, ``control_rate_hz``
        [Hz], ``sim_rounds`` [-].
    """
    from mm_sim_bridge.config import SimConfig
    from mm_sim_bridge.pybullet_backend import PyBulletBackend

    config = SimConfig(physics_rate_hz=1000.0)
    rounds = 4 if quick else 20
    round_s = 0.5  # s of sim time per round, each of the two
    n_control = int(round(round_s / CONTROL_DT_S))
    n_actuator = int(round(round_s / config.actuator_dt_s))
    backend = PyBulletBackend(config)
    wall = floor_wall = 0.0
    try:
        _standin_round(backend, 0.0, n_control)  # warm-up, not counted
        for r in range(rounds):
            wall += _standin_round(backend, (r + 1) * round_s, n_control)
            floor_wall += _raw_round(backend.client_id, n_actuator)
    finally:
        backend.close()
    sim_seconds = rounds * round_s
    n_periods = rounds * n_actuator
    return {
        "sim_real_time_factor": sim_seconds / wall,
        "sim_floor_real_time_factor": sim_seconds / floor_wall,
        "sim_overhead_ratio": wall / floor_wall,
        "sim_overhead_us_per_actuator_period": (wall - floor_wall) / n_periods * 1e6,
        "sim_seconds": sim_seconds,
        "wall_seconds": wall,
        "floor_wall_seconds": floor_wall,
        "physics_rate_hz": config.physics_rate_hz,
        "actuator_rate_hz": config.actuator_rate_hz,
        "control_rate_hz": 1.0 / CONTROL_DT_S,
        "sim_rounds": rounds,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
