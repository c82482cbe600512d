"""A person reads each figure and table at a glance: labels per scenario (no "perceptive
(perceptive)"), colours by method in every figure, log error axes, a top view per subject, errors
in mm; and the command line says what is wrong before it touches anything."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from analysis_synth import straight_line_log
from matplotlib.figure import Figure

from mm_bringup import cli, plots
from mm_bringup.analysis import write_run
from mm_bringup.report import ReportError, render_report
from mm_bringup.runlog import RunLog


def _demo_like(tmp_path: Path) -> list[Path]:
    """Two scenarios x two methods, laid out as the demo does (<scenario>/<method>)."""
    dirs = []
    for scenario in ("e1_x", "e2_y"):
        for method, offset in (("traditional", 0.05), ("perceptive", 0.001)):
            log = straight_line_log(offset=(offset, 0.0, 0.0), method=method)
            log = RunLog(**{**log.__dict__, "scenario": scenario})
            d = tmp_path / scenario / method
            write_run(log, d, plots=False)
            dirs.append(d)
    return dirs


def test_labels_are_the_method_in_every_scenario_and_errors_read_in_mm(tmp_path: Path) -> None:
    md = render_report(_demo_like(tmp_path), tmp_path / "report")["markdown"].read_text()
    assert "(perceptive)" not in md and "(traditional)" not in md, md
    assert md.count("| metric | traditional (INCOMPLETE) | perceptive (INCOMPLETE) |") == 2  # both scenarios
    row = next(line for line in md.splitlines() if line.startswith("| rms_contour_error [mm] |"))
    assert float(row.split("|")[2]) == pytest.approx(50.0, rel=0.05)  # 0.05 m shown as 50 mm


def test_two_runs_of_one_method_in_one_scenario_get_told_apart(tmp_path: Path) -> None:
    dirs = []
    for name in ("a", "b"):
        d = tmp_path / name / "perceptive"
        write_run(RunLog(**{**straight_line_log(method="perceptive").__dict__, "scenario": "s"}), d, plots=False)
        dirs.append(d)
    md = render_report(dirs, tmp_path / "report")["markdown"].read_text()
    assert "| metric | perceptive (a/perceptive) (INCOMPLETE) | perceptive (b/perceptive) (INCOMPLETE) |" in md


def test_figures_colour_by_method_and_scale_each_panel_to_be_read(tmp_path: Path, monkeypatch) -> None:
    logs = [straight_line_log(offset=(0.05, 0.0, 0.0), method="traditional"),
            straight_line_log(offset=(0.001, 0.0, 0.0), method="perceptive")]
    figures: list[Figure] = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig) or path)
    plots.write_plots(logs, tmp_path, labels=["trad run", "per run"])
    errors, _perceptive, top, _commands = figures
    contour = errors.axes[0]
    assert contour.get_yscale() == "log"  # 1 mm and 50 mm both readable
    colours = {line.get_label(): line.get_color() for line in contour.get_lines()}
    assert colours == {"trad run": "tab:orange", "per run": "tab:blue"}  # the method's colour, any label
    ee_ax, base_ax = top.axes[:2]
    assert "EE" in ee_ax.get_title() and "base" in base_ax.get_title()  # one panel each, own scale


def test_unknown_command_says_so(capsys) -> None:
    assert cli.main(["frobnicate"]) == 2
    captured = capsys.readouterr()
    assert "unknown command 'frobnicate'" in captured.err and "COMMAND" in captured.out + captured.err


def test_record_usage_shows_out_as_required() -> None:
    result = subprocess.run([sys.executable, "-m", "mm_bringup.cli", "record", "--help"], capture_output=True,
                            text=True, check=True)
    usage = result.stdout.split("\n\n")[0]
    assert "--out OUT" in usage and "[--out OUT]" not in usage and "[-o OUT]" not in usage, usage


def test_compare_creates_nothing_when_a_run_is_unusable(tmp_path: Path) -> None:
    good = _demo_like(tmp_path)[0]
    with pytest.raises(ReportError):
        render_report([good, tmp_path / "missing"], tmp_path / "report")
    assert not (tmp_path / "report").exists()
    assert cli.main(["compare", str(good), str(tmp_path / "missing"), "--out", str(tmp_path / "r2")]) == 2
    assert not (tmp_path / "r2").exists()


def test_demo_refuses_a_directory_it_did_not_make(tmp_path: Path, capsys) -> None:
    from mm_bringup import demo

    mine = tmp_path / "precious"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    assert demo.main(["--out", str(mine)]) == 2  # refused before any run
    assert (mine / "thesis.tex").is_file() and "not made by the demo" in capsys.readouterr().err
    made = tmp_path / "made"
    assert demo.prepare_out(made, force=False) and (made / demo.MARKER).is_file()
    (made / "old").write_text("a previous demo's file")
    assert demo.prepare_out(made, force=False) and not (made / "old").exists()  # its own: replaced
    assert demo.prepare_out(mine, force=True) and not (mine / "thesis.tex").exists()  # --force


def test_the_report_links_each_runs_replay(tmp_path: Path) -> None:
    dirs = _demo_like(tmp_path)
    (dirs[0] / "replay.html").write_text("<html></html>")
    paths = render_report(dirs, tmp_path / "report")
    md, page = paths["markdown"].read_text(), paths["html"].read_text()
    assert "[traditional](../e1_x/traditional/replay.html)" in md
    assert "href='../e1_x/traditional/replay.html'" in page
