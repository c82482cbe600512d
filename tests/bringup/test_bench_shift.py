"""A shift in process: the plan's holders forget what their readers passed, and nothing changes.

``scripts/mm bench-shift`` reports memory and cycle time over hours (a benchmark, not a test);
this drives two simulated minutes of it with the window and again with every row kept.
"""

from __future__ import annotations

import pytest

from mm_bringup.bench_shift import HOLDERS, ShiftConfig, run_shift
from mm_coordination.plan import Plan


def test_minutes_of_operator_input_run_the_same_on_the_plan_window_as_on_the_whole_plan(
        monkeypatch: pytest.MonkeyPatch) -> None:
    config = ShiftConfig(hours=2.0 / 60.0, seed=3)  # the writer's window (1 m of s behind s*) needs two
    windowed = run_shift(config)
    monkeypatch.setattr(Plan, "forget_before", lambda self, s: 0)
    whole = run_shift(config)
    generated = windowed["rows_generated"]
    assert generated == whole["rows_generated"] > 4000
    held = {name: windowed["series"][f"{name}_rows"][-1] for name in HOLDERS}
    for name in HOLDERS:
        assert held[name] < generated - 500, (name, held, generated)  # rows were forgotten
        assert whole["series"][f"{name}_rows"][-1] >= generated - 10
    # the robot did exactly the same: no reader ever needed a row its holder forgot
    assert windowed["final_base_pose"] == whole["final_base_pose"]
    assert windowed["final_q_arm"] == whole["final_q_arm"]
    assert windowed["supervisor_faults"] == whole["supervisor_faults"]


def test_the_command_writes_its_figures(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    from mm_bringup.cli import main

    out = tmp_path / "shift.json"
    assert main(["bench-shift", "--hours", "0.005", "--json", str(out)]) == 0
    import json

    figures = json.loads(out.read_text())
    assert figures["rows_generated"] > 500 and set(figures["peak_plan_bytes"]) == set(HOLDERS)
    assert "plan rows generated" in capsys.readouterr().out
    assert main(["bench-shift", "--hours", "0"]) == 2
