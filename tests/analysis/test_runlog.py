"""RunLog validation and the .npz + JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis_synth import blocked_log
from mm_bringup.runlog import BlockedInterval, RunLog, RunLogError


def test_save_load_round_trip(tmp_path) -> None:
    log = blocked_log()
    npz = log.save(tmp_path / "run" / "runlog")
    assert npz.name == "runlog.npz" and (tmp_path / "run" / "runlog.json").is_file()
    meta = json.loads((tmp_path / "run" / "runlog.json").read_text())
    assert meta["blocked_intervals"] == [{"start_s": 4.0, "end_s": 6.0, "subsystem": "base"}]
    back = RunLog.load(tmp_path / "run" / "runlog.json")
    for name in ("t", "ee_pose_measured", "ee_pose_desired", "base_pose", "q_arm", "cmd_base", "cmd_arm",
                 "s_star", "s_b", "s_a", "ref_s", "ref_t", "ref_pose"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name), err_msg=name)
    assert back.blocked_intervals == (BlockedInterval(4.0, 6.0, "base"),)
    assert (back.scenario, back.method) == ("synthetic_block", "perceptive")
    assert np.all(np.isnan(back.cmd_base)) and back.cmd_base.shape == (log.n_samples, 2)


def test_optional_arrays_default_to_nan_and_arrays_are_read_only() -> None:
    log = blocked_log()
    assert log.ee_pose_desired.shape == (log.n_samples, 7) and np.all(np.isnan(log.ee_pose_desired))
    with pytest.raises(ValueError):
        log.t[0] = 1.0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"t": np.zeros(5)}, "strictly increasing"),
        ({"q_arm": np.zeros((3, 7))}, r"q_arm must have shape"),
        ({"ref_s": np.linspace(3.0, 0.0, 31)}, "ref_s must be finite and non-decreasing"),
        ({"blocked_intervals": ((2.0, 1.0, "base"),)}, "start_s <= end_s"),
        ({"blocked_intervals": ((1.0, 2.0, "wheel"),)}, "subsystem"),
    ],
)
def test_invalid_logs_are_rejected(change: dict, match: str) -> None:
    fields = {**blocked_log().__dict__, **change}
    with pytest.raises(RunLogError, match=match):
        RunLog(**fields)


def test_load_names_the_missing_file(tmp_path) -> None:
    with pytest.raises(RunLogError, match="runlog.npz: run log file not found"):
        RunLog.load(tmp_path / "runlog.npz")
    (tmp_path / "x.npz").write_bytes(b"garbage")
    (tmp_path / "x.json").write_text('{"format": "mm_runlog"}')
    with pytest.raises(RunLogError, match=r"x\.npz"):
        RunLog.load(tmp_path / "x")
