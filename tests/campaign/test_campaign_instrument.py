"""The campaign instrument end to end: a 12-scenario in-process campaign (every stream and event
kind) and two scenarios on the graph; asserts the instrument (schema, recount, determinism,
replay), never the methods' pass rates."""

from __future__ import annotations

import json

import pytest

from mm_bringup import cli
from mm_bringup.campaign import TIMING_KEYS, run_campaign, score_log
from mm_bringup.campaign_gen import EVENT_KINDS, STREAM_KINDS, GeneratorConfig
from mm_bringup.campaign_summary import failure_kinds, summarize, twins
from mm_bringup.inprocess import run_inprocess
from mm_bringup.invariants import INVARIANTS
from mm_bringup.scenario import load_scenario

SEED = 3
METHODS = ("perceptive", "perceptive_paper", "traditional")
SHORT = GeneratorConfig(motion_s=(3.0, 4.0), tail_s=4.0)  # a long block still gets its 7.5 s of motion
RUN_KEYS = {"scenario", "method", "final_path_progress", "completion_time_s", "blocked_time_s",
            "rms_contour_error_m", "max_contour_error_m", "violations", "blocked_intervals", "error"}
SUMMARY_KEYS = {"runs", "deadlocks", "violations", "completion_ok_pct", "ratio_median", "ratio_p90"}


def _untimed(run: dict) -> dict:
    return {k: v for k, v in run.items() if k not in TIMING_KEYS}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> tuple[dict, object]:
    out = tmp_path_factory.mktemp("campaign")
    assert cli.main(["campaign", "--n", "12", "--seed", str(SEED), "--jobs", "2", "--out", str(out),
                     "--motion-s", "3", "4", "--tail-s", "4", "--no-progress"]) == 0
    return json.loads((out / "campaign.json").read_text()), out


def test_schema_and_coverage(campaign) -> None:
    data, out = campaign
    runs = data["runs"]
    assert len(runs) == 12 * len(METHODS)
    assert {r["stream"] for r in runs} == set(STREAM_KINDS) and {r["event"] for r in runs} == set(EVENT_KINDS)
    for r in runs:
        assert RUN_KEYS <= r.keys()
        assert r["error"] is None, r["error"]  # no run of the instrument itself may crash
        assert set(r["violations"]) <= set(INVARIANTS)
        assert len(r["blocks_engaged"]) == len(r["blocked_intervals"])
        for block in r["blocked_intervals"]:
            assert {"start_s", "end_s", "subsystem", "duration_s", "error_growth_m"} <= block.keys()
    for method in METHODS:
        assert SUMMARY_KEYS <= data["summary"][method].keys()
    md = (out / "campaign.md").read_text()
    assert "## Summary" in md and "## Failing runs" in md and "## All runs" in md
    assert data["timing"]["runs_per_min_per_core"] > 0


def test_summary_recounted_from_the_runs_agrees(campaign) -> None:
    data, _ = campaign
    assert summarize(data["runs"], data["methods"]) == data["summary"]


def test_a_failure_file_for_every_failing_run(campaign) -> None:
    data, out = campaign
    twin = twins(data["runs"])
    expected = {f"{r['scenario']}__{r['method']}.yaml" for r in data["runs"]
                if failure_kinds(r, twin.get(r["scenario"]))}
    assert {p.name for p in (out / "failures").glob("*.yaml")} == expected
    for name in expected:
        text = (out / "failures" / name).read_text()
        assert "# expected: " in text and "--runner inprocess" in text and "--runner graph" in text
        load_scenario(out / "failures" / name)


def test_same_seed_same_runs(campaign, tmp_path) -> None:
    data, _ = campaign
    again = run_campaign(12, SEED, tmp_path / "again", jobs=2, methods=METHODS, config=SHORT, progress=False,
                         only=(8,))
    first = {(r["index"], r["method"]): _untimed(r) for r in data["runs"]}
    assert len(again["runs"]) == len(METHODS)
    for r in again["runs"]:
        assert _untimed(r) == first[(r["index"], r["method"])]


def test_a_failure_replays_to_the_same_failure(campaign) -> None:
    """In-process runs are deterministic: replaying a failure file gives the same record. If the
    campaign has no failure, any run's scenario file must replay to its record."""
    data, out = campaign
    twin = twins(data["runs"])
    failing = [r for r in data["runs"] if failure_kinds(r, twin.get(r["scenario"]))]
    chosen = failing[0] if failing else data["runs"][0]
    path = out / ("failures" if failing else "scenarios") / (
        f"{chosen['scenario']}__{chosen['method']}.yaml" if failing else f"{chosen['scenario']}.yaml")
    replay = score_log(run_inprocess(load_scenario(path), chosen["method"]))
    for key in ("final_path_progress", "completion_time_s", "rms_contour_error_m", "max_contour_error_m",
                "violations", "violation_first_s", "blocked_intervals"):
        assert json.loads(json.dumps(replay[key])) == chosen[key], key
    if failing:
        assert failure_kinds({**chosen, **replay}, twin.get(chosen["scenario"])) == failure_kinds(
            chosen, twin.get(chosen["scenario"]))


def test_the_graph_runner_runs_two_scenarios(campaign, tmp_path) -> None:
    data, _ = campaign
    results = []
    for index, method in ((0, "perceptive"), (5, "traditional")):
        graph = run_campaign(12, SEED, tmp_path / f"graph{index}", jobs=1, runner="graph", methods=(method,),
                             config=SHORT, progress=False, only=(index,))
        (run,) = graph["runs"]
        assert run["error"] is None, run["error"]
        assert RUN_KEYS <= run.keys() and run["runner"] == "graph"
        assert run["final_path_progress"] is not None and set(run["violations"]) <= set(INVARIANTS)
        assert (tmp_path / f"graph{index}" / "graph_runs" / f"{run['scenario']}__{method}" / "bag").is_dir()
        results.append(run)
    assert {r["scenario"] for r in results} == {r["scenario"] for r in data["runs"] if r["index"] in (0, 5)}
