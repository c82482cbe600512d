"""Smoke test of ``mm bench-memory``: 65 s of sim time give every figure (no speed asserted),
and a node joining at the end receives a window that holds the robot's s*."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from mm_bringup import bench_memory
from mm_bringup.soak import joy_moving_fraction


def test_a_minute_gives_every_figure_and_a_late_joiner_holds_s_star(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    args = argparse.Namespace(hours=65.0 / 3600.0, seed=1, method="perceptive", keep_all=False, json=True, out=out)
    assert bench_memory.run(args) == 0
    figures = json.loads(out.read_text())
    assert figures["sim_minutes"] == 2 and figures["plans"] >= 1  # the first minute and the last 5 s
    for holder in ("cycles_plan", "subscriber_plan", "publisher_history"):
        assert figures[holder]["peak_mb"] > 0.0 and figures[holder]["peak_rows"] > 0, holder
    assert math.isfinite(figures["cycle_us_median"]["last_over_first"])
    joiner = figures["late_joiner"]
    assert joiner["names_the_plan"] and joiner["holds_s_star"] and joiner["same_end_as_publisher"], joiner


def test_the_soak_profile_moves_the_puck_most_of_the_time() -> None:
    assert 0.5 < joy_moving_fraction(seed=0, duration_s=120.0) < 1.0
