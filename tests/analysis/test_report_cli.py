"""mm analyze and mm compare end to end on synthetic runs (real files in tmp_path)."""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import numpy as np
import pytest

import analysis_bag as ab
from analysis_synth import blocked_log, straight_line_log
from mm_bringup import cli
from mm_bringup.analysis import write_run
from mm_bringup.metrics import compute_metrics
from mm_bringup.plots import PLOT_FILES
from mm_bringup.report import render_report, target_checks
from mm_bringup.runlog import RunLog

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_analyze_cli_writes_metrics_runlog_and_plots(tmp_path, capsys) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    ab.write_bag(run_dir / "bag")
    (run_dir / "run.json").write_text(json.dumps({"scenario": "e1_straight_line_obstacle", "method": "perceptive"}))
    out = tmp_path / "analysis"
    assert cli.main(["analyze", str(run_dir / "bag"), "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "perceptive" and metrics["scenario"] == "e1_straight_line_obstacle"
    assert metrics["rms_contour_error_m"] == pytest.approx(ab.OFFSET_M, abs=1e-9)
    # The saved run log gives the same metrics again (JSON null for completion).
    again = compute_metrics(RunLog.load(out / "runlog.npz"))
    assert again["rms_time_error_m"] == pytest.approx(metrics["rms_time_error_m"], abs=1e-12)
    assert metrics["completion_time_s"] is None
    for name in PLOT_FILES.values():
        width, height = _png_size(out / name)
        assert width > 300 and height > 300
    assert "RMS contour 20.00 mm" in capsys.readouterr().out


def test_analyze_cli_missing_topic_exits_2_and_names_it(tmp_path, capsys) -> None:
    bag = ab.write_bag(tmp_path / "bag", skip=("/mm/plan",))
    assert cli.main(["analyze", str(bag), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "/mm/plan" in err and str(bag) in err
    assert not (tmp_path / "out" / "metrics.json").exists()


def _completing(log: RunLog) -> RunLog:
    """The log's EE with its offset only before 8 s, then on the path up to its end (it completes)."""
    ee = log.ee_pose_measured.copy()
    late = log.t >= 8.0
    ee[late, 0], ee[late, 2] = 1.0, 0.5
    return RunLog(**{**log.__dict__, "ee_pose_measured": ee})


def _two_runs(tmp_path, scenario: str = "e1_test", complete: bool = True) -> list:
    kwargs = {"lag_m": 0.0, "ee_yaw": 0.0, "t_end": 12.0} if complete else {}
    trad = straight_line_log(offset=(0.03, 0.0, 0.04), method="traditional", **kwargs)  # 50 mm contour early
    per = straight_line_log(offset=(0.006, 0.0, 0.008), method="perceptive", **kwargs)  # 10 mm contour early
    dirs = []
    for log in (trad, per):
        log = RunLog(**{**log.__dict__, "scenario": scenario})
        if complete:
            log = _completing(log)
        d = tmp_path / log.method
        write_run(log, d, plots=False)
        dirs.append(d)
    return dirs


def test_compare_renders_table_ratios_and_figures(tmp_path) -> None:
    dirs = _two_runs(tmp_path)
    out = tmp_path / "report"
    assert cli.main(["compare", *map(str, dirs), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "| metric | traditional | perceptive |" in md and "(INCOMPLETE)" not in md
    lines = md.splitlines()
    table = lines.index("| metric | traditional | perceptive |")
    assert lines[table + 2].startswith("| final_path_progress | 1 | 1 |")  # progress, then completion, first
    assert lines[table + 3].startswith("| completion_time_s | 8.95 | 8.95 |")  # y = 1.99 m at 9.95 s, log from 1 s
    row = next(line for line in md.splitlines() if line.startswith("| rms_contour_error [mm] |"))  # errors in mm
    trad_rms, per_rms = (float(v) for v in row.strip("|").split("|")[1:3])
    assert per_rms == pytest.approx(0.2 * trad_rms, rel=1e-3)
    ratios = md[md.index("Ratios to traditional"):]
    assert re.search(r"\| rms_contour_error_m \| 0\.2 \|", ratios)
    assert "| RMS contour error perceptive / traditional | ≤ 0.3 | 0.2 | pass |" in md
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(images) == sorted(f"e1_test/{n}" for n in PLOT_FILES.values())
    for rel in images:
        _png_size(out / rel)
    page = (out / "report.html").read_text()
    assert page.count("<img ") == len(PLOT_FILES) and "<td>0.2</td>" in page


def test_compare_marks_incomplete_runs_and_takes_no_ratio_with_them(tmp_path) -> None:
    dirs = _two_runs(tmp_path, complete=False)  # both stop 0.1 m short of the end
    paths = render_report(dirs, tmp_path / "report")
    md = paths["markdown"].read_text()
    assert "| metric | traditional (INCOMPLETE) | perceptive (INCOMPLETE) |" in md
    assert "INCOMPLETE (never reached the end of its path" in md
    ratios = md[md.index("Ratios to traditional"):]
    assert "| rms_contour_error_m | — (incomplete) |" in ratios
    row = next(line for line in md.splitlines() if line.startswith("| RMS contour error perceptive / traditional"))
    assert "INCOMPLETE: no ratio" in row and row.endswith("| n/a |")


def test_analyze_prints_progress_and_completion_beside_the_errors(tmp_path, capsys) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    ab.write_bag(run_dir / "bag")
    assert cli.main(["analyze", str(run_dir / "bag"), "--out", str(tmp_path / "a"), "--no-plots"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "RMS contour" in x)
    assert re.search(r"progress [0-9.]+, INCOMPLETE \(never reached the end\); RMS contour 20\.00 mm", line)


def test_target_checks_flag_misses() -> None:
    trad = {"method": "traditional", "rms_contour_error_m": 0.01, "completion_time_s": 10.0}
    per = {"method": "perceptive", "rms_contour_error_m": 0.006, "completion_time_s": 14.0, "blocked_time_s": 2.0,
           "blocked_intervals": [{"subsystem": "base", "start_s": 6.5, "end_s": 8.5, "error_growth_m": 0.0005,
                                  "rest_latency_s": 0.7, "resume_latency_s": None}]}
    runs = [SimpleNamespace(metrics=m) for m in (trad, per)]
    rows = {r[0]: r for r in target_checks("e2_x", runs)}
    assert rows["RMS contour error perceptive / traditional"][2:] == ("0.6", "MISS")
    assert rows["base block at 6.50 s: EE error growth"][3] == "pass"
    assert rows["base block at 6.50 s: both at rest"][3] == "MISS"
    assert rows["base block at 6.50 s: resumes after removal"][3] == "MISS"
    assert rows["completion time perceptive"][3] == "MISS"  # 14 > 10 + 2 + 1.5


def test_compare_without_runlog_and_bad_dir(tmp_path, capsys) -> None:
    dirs = _two_runs(tmp_path, scenario="other")
    (dirs[1] / "runlog.npz").unlink()
    paths = render_report(dirs, tmp_path / "r")
    md = paths["markdown"].read_text()
    assert "No run log for perceptive" in md
    assert "RMS contour error perceptive / traditional" not in md  # no e1/e2 target for "other"
    assert cli.main(["compare", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r2")]) == 2
    assert "no metrics.json" in capsys.readouterr().err


def test_plots_of_a_blocked_run(tmp_path) -> None:
    result = write_run(blocked_log(), tmp_path / "b")
    assert set(result.plots) == set(PLOT_FILES)
    for path in result.plots.values():
        _png_size(path)
    assert np.isclose(result.metrics["blocked_time_s"], 2.0)
