"""The campaign summary recounted by hand from constructed runs, and its markdown (pure)."""

from __future__ import annotations

import pytest

from mm_bringup.campaign_summary import failure_kinds, render_markdown, summarize, twins

METHODS = ("perceptive", "traditional")


def _run(scenario: str, method: str, progress: float | None = 1.0, completion: float | None = 10.0,
         rms: float | None = 0.002, blocked: float = 0.0, violations: list[str] | None = None,
         error: str | None = None, length: float = 1.0) -> dict:
    return {"scenario": scenario, "method": method, "runner": "inprocess", "final_path_progress": progress,
            "completion_time_s": completion, "blocked_time_s": blocked, "rms_contour_error_m": rms,
            "max_contour_error_m": rms, "path_length_s": length, "violations": violations or [],
            "violation_first_s": {v: 1.0 for v in violations or []}, "blocked_intervals": [],
            "blocks_engaged": [], "error": error, "timing": None}


@pytest.fixture()
def runs() -> list[dict]:
    return [
        # a: both complete; perceptive within the allowance (10 + 2 blocked + 1.5 = 13.5)
        _run("a", "perceptive", completion=13.5, rms=0.001, blocked=2.0), _run("a", "traditional", rms=0.004, blocked=2.0),
        # b: perceptive stalls (deadlock), its plan took 40 % of the operator's motion
        _run("b", "perceptive", progress=0.3, completion=None, rms=0.0001, length=0.4), _run("b", "traditional"),
        # c: the twin itself stalls: no deadlock, no completion or ratio figure
        _run("c", "perceptive", progress=0.5, completion=None), _run("c", "traditional", progress=0.6, completion=None,
                                                                      violations=["off_path"]),
        # d: perceptive completes late, with two violations
        _run("d", "perceptive", completion=12.0, rms=0.003, violations=["moves_after_stop", "retrace"]),
        _run("d", "traditional", completion=10.0, rms=0.002),
        # e: perceptive crashed
        _run("e", "perceptive", progress=None, completion=None, rms=None, error="crashed: worker died"),
        _run("e", "traditional"),
    ]


def test_summary_recounts_the_definitions(runs: list[dict]) -> None:
    s = summarize(runs, METHODS)
    per, trad = s["perceptive"], s["traditional"]
    assert per["runs"] == 5 and per["crashed"] == 1
    assert per["incomplete"] == 2  # b and c (the crashed run counts as crashed)
    assert per["deadlocks"] == 1  # b only: c's twin stalled too, e crashed
    assert per["violations"] == 1 and per["violations_by_name"]["retrace"] == 1
    assert per["violations_by_name"]["moves_after_stop"] == 1 and per["violations_by_name"]["off_path"] == 0
    # completion ok over the runs whose twin completed (a, b, d, e): a only
    assert per["completion_ok_over"] == 4 and per["completion_ok_pct"] == pytest.approx(25.0)
    # ratios on pairs that both completed (a: 0.25, d: 1.5)
    assert per["ratio_over"] == 2
    assert per["ratio_median"] == pytest.approx(0.875) and per["ratio_p90"] == pytest.approx(0.25 + 0.9 * 1.25)
    assert per["path_length_ratio_median"] == pytest.approx(1.0)  # a, b (0.4), c, d: median of 1, 0.4, 1, 1
    assert trad["deadlocks"] == 0 and trad["violations"] == 1 and trad["incomplete"] == 1
    assert trad["completion_ok_pct"] == pytest.approx(100.0) and trad["completion_ok_over"] == 4
    assert trad["ratio_median"] == pytest.approx(1.0)


def test_failure_kinds_and_missing_baseline(runs: list[dict]) -> None:
    twin = twins(runs)
    by = {(r["scenario"], r["method"]): r for r in runs}
    assert failure_kinds(by[("b", "perceptive")], twin["b"]) == ["deadlock"]
    assert failure_kinds(by[("c", "perceptive")], twin["c"]) == []
    assert failure_kinds(by[("d", "perceptive")], twin["d"]) == ["moves_after_stop", "retrace"]
    assert failure_kinds(by[("e", "perceptive")], twin["e"]) == ["crash"]
    alone = summarize([r for r in runs if r["method"] == "perceptive"], ("perceptive",))["perceptive"]
    assert alone["deadlocks"] == 0 and alone["completion_ok_pct"] is None and alone["ratio_median"] is None


def test_markdown_puts_the_worst_first_and_marks_incomplete_runs(runs: list[dict]) -> None:
    campaign = {"seed": 1, "runner": "inprocess", "methods": list(METHODS), "runs": runs,
                "summary": summarize(runs, METHODS), "timing": {}}
    md = render_markdown(campaign)
    failing = md[md.index("## Failing runs"):md.index("## Completion misses")]
    rows = [line for line in failing.splitlines() if line.startswith("| ") and not line.startswith("| scenario")]
    # crashes, then the most failures, then the least progress
    assert [r.split(" | ")[0:2] for r in rows] == [["| e", "perceptive"], ["| d", "perceptive"],
                                                   ["| b", "perceptive"], ["| c", "traditional"]]
    assert "**0.300 INCOMPLETE**" in failing and "CRASHED" in failing
    assert "25 % of 4" in md and "0.875 / 1.38 over 2" in md
    misses = md[md.index("## Completion misses"):md.index("## RMS contour ratio")]
    assert "| b | perceptive |" in misses and "never" in misses and "| a | perceptive |" not in misses
