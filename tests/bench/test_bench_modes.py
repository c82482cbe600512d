"""The bench's idle and loaded modes: the load is the stand-in and the recorder, up and measured (no speed asserted)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from mm_bringup import bench, bench_load


def test_load_graph_is_the_namespaced_stand_in_and_a_recorder_of_everything(tmp_path: Path) -> None:
    config = bench_load.load_graph(tmp_path / "bag")
    stand_in, recorder = config.node("pybullet_sim"), config.node("recorder")
    assert stand_in.namespace == bench_load.LOAD_NAMESPACE  # its joint_states never reach the controller under test
    assert stand_in.module == "mm_sim_bridge.node"
    assert "--all" in recorder.arguments and str(tmp_path / "bag") in recorder.arguments


def test_summary_rows_pair_each_measured_figure_with_its_floor() -> None:
    figures = {"cycle_us_median": 300.0, "cycle_floor_us_median": 2.0, "cycle_floor_ratio": 150.0,
               "sim_real_time_factor": 14.0}
    rows = bench.summary_rows(figures)
    assert rows[0] == ("controller cycle median [us]", 300.0, 2.0, 150.0)
    assert rows[1] == ("stand-in real-time factor [-]", 14.0, None, None)  # its floor was not measured
    assert len(rows) == 2


def test_both_modes_in_one_run(capsys: pytest.CaptureFixture[str]) -> None:
    args = argparse.Namespace(json=True, quick=True, only=["sim"], load="both")
    assert bench.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"idle", "loaded"}
    assert out["idle"]["mode"] == "idle" and out["loaded"]["mode"] == "loaded"
    assert not any(key.startswith("load_") for key in out["idle"])
    loaded = out["loaded"]
    # the stand-in steps physics at real time and the recorder takes its messages: both use CPU
    assert loaded["load_pybullet_sim_cpu_pct"] > 0.0 and loaded["load_recorder_cpu_pct"] > 0.0
    assert loaded["load_seconds"] > 0.0
    for mode in out.values():
        assert math.isfinite(mode["sim_overhead_ratio"])


def test_text_table_shows_value_floor_and_ratio_per_mode(capsys: pytest.CaptureFixture[str]) -> None:
    idle = {"sim_real_time_factor": 14.0, "sim_floor_real_time_factor": 19.6, "sim_overhead_ratio": 1.4, "mode": "idle"}
    loaded = {"sim_real_time_factor": 10.0, "sim_floor_real_time_factor": 15.0, "sim_overhead_ratio": 1.5,
              "mode": "loaded", "load_recorder_cpu_pct": 12.0}
    bench._print_table({"idle": idle, "loaded": loaded})
    out = capsys.readouterr().out
    line = next(row for row in out.splitlines() if row.startswith("stand-in real-time factor"))
    assert "14 / 19.6 / 1.4" in line and "10 / 15 / 1.5" in line and "target >= 20" in line
    assert "load_recorder_cpu_pct" in out
