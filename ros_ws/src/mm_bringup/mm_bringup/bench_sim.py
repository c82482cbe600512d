"""Speed benchmark of the PyBullet stand-in: headless, 1 kHz physics, in-process, no ROS.

``run()`` drives the backend as the experiment runner does (100 Hz control: commands set from the
state every 10 ms, 1 kHz physics) and reports the real-time factor. ``scripts/mm bench --json``
includes its result.
"""

from __future__ import annotations

import math
import time


def run(quick: bool = False) -> dict:
    """Measure the stand-in's real-time factor.

    Args:
        quick: Simulate 2 s instead of 10 s.

    Returns:
        ``sim_real_time_factor`` (sim time / wall time [-]), ``sim_seconds`` [s],
        ``wall_seconds`` [s], ``physics_rate_hz`` [Hz], ``control_rate_hz`` [Hz].
    """
    from mm_sim_bridge.config import SimConfig
    from mm_sim_bridge.pybullet_backend import PyBulletBackend

    config = SimConfig(physics_rate_hz=1000.0)
    sim_seconds = 2.0 if quick else 10.0
    control_dt = 0.01  # s
    backend = PyBulletBackend(config)
    try:
        n = int(round(sim_seconds / control_dt))
        start = time.perf_counter()
        for k in range(n):
            t = k * control_dt
            state = backend.state()
            backend.set_base_velocity(0.3, 0.3 * math.sin(0.5 * t))
            backend.set_arm_velocities([0.2 * math.sin(t + i) for i in range(7)])
            _ = state.odometry
            backend.step(control_dt)
        wall = time.perf_counter() - start
    finally:
        backend.close()
    return {
        "sim_real_time_factor": sim_seconds / wall,
        "sim_seconds": sim_seconds,
        "wall_seconds": wall,
        "physics_rate_hz": config.physics_rate_hz,
        "control_rate_hz": 1.0 / control_dt,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
