"""``mm stress-suite``: the report parsing, the tally, the domain ids, and a whole run against a
tiny fake repository whose ``scripts/test`` fails on every other run (the real suite never runs)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mm_bringup import cli, stress_suite
from mm_bringup.stress_suite import RunResult, domain_ids, parse_junit, tally, node_id

REPORT = """<?xml version="1.0" encoding="utf-8"?>
<testsuites><testsuite name="pytest" errors="1" failures="1" skipped="1" tests="5">
<testcase classname="tests.safety.test_graph_faults" name="test_case16_kill[perceptive_reference]" time="9">
  <failure message="assert">...</failure></testcase>
<testcase classname="tests.safety.test_graph_faults" name="test_case18" time="1"/>
<testcase classname="tests.nodes.test_x.TestGroup" name="test_in_a_class" time="1">
  <error message="fixture">...</error></testcase>
<testcase classname="tests.nodes.test_x" name="test_skipped" time="0"><skipped message="no"/></testcase>
<testcase classname="tests.nodes.test_x" name="test_xfail" time="0"><skipped type="pytest.xfail"/></testcase>
</testsuite></testsuites>
"""

FAKE_TEST = """#!/usr/bin/env bash
# Fake suite: fails test_b when ROS_DOMAIN_ID is even; writes the JUnit report pytest would.
set -euo pipefail
report=""
for arg in "$@"; do case "$arg" in --junitxml=*) report="${arg#--junitxml=}";; esac; done
echo "$ROS_DOMAIN_ID $*" >> "$(dirname "$0")/../calls.txt"
if [ $((ROS_DOMAIN_ID % 2)) -eq 0 ]; then
  b='<testcase classname="tests.test_fake" name="test_b"><failure message="x"/></testcase>'; code=1
else
  b='<testcase classname="tests.test_fake" name="test_b"/>'; code=0
fi
echo "<testsuites><testsuite><testcase classname=\\"tests.test_fake\\" name=\\"test_a\\"/>$b</testsuite></testsuites>" > "$report"
exit $code
"""


def test_test_id_finds_the_module_file_in_the_dotted_class_name() -> None:
    files = {"tests/safety/test_graph_faults.py", "tests/nodes/test_x.py"}
    assert node_id("tests.safety.test_graph_faults", "test_a[p]", files.__contains__) == \
        "tests/safety/test_graph_faults.py::test_a[p]"
    assert node_id("tests.nodes.test_x.TestGroup", "test_b", files.__contains__) == \
        "tests/nodes/test_x.py::TestGroup::test_b"
    assert node_id("elsewhere.mod", "test_c", files.__contains__) == "elsewhere.mod::test_c"


def test_parse_junit_lists_failures_and_errors(tmp_path: Path) -> None:
    (tmp_path / "tests/safety").mkdir(parents=True)
    (tmp_path / "tests/nodes").mkdir(parents=True)
    (tmp_path / "tests/safety/test_graph_faults.py").touch()
    (tmp_path / "tests/nodes/test_x.py").touch()
    report = tmp_path / "r.xml"
    report.write_text(REPORT)
    failed, counts = parse_junit(report, tmp_path)
    assert failed == ["tests/safety/test_graph_faults.py::test_case16_kill[perceptive_reference]",
                      "tests/nodes/test_x.py::TestGroup::test_in_a_class"]
    assert counts == {"tests": 5, "failures": 1, "errors": 1, "skipped": 2}


def test_tally_counts_failures_by_test_and_green_streaks() -> None:
    runs = [RunResult(1, 60, 0), RunResult(2, 61, 1, ["t::a"]), RunResult(3, 62, 0), RunResult(4, 63, 0),
            RunResult(5, 64, 0), RunResult(6, 65, 1, ["t::a", "t::b"]), RunResult(7, 66, 2), RunResult(8, 67, 0)]
    summary = tally(runs)
    assert summary["runs"] == 8 and summary["green"] == 5
    assert summary["longest_green_streak"] == 3 and summary["final_green_streak"] == 1
    # a run that exited non-zero without a failed test (a crash, a timeout) still counts as red
    assert summary["failures_by_test"] == {"t::a": 2, "t::b": 1, "(run exited 2, no test failed)": 1}


def test_domain_ids_cycle_through_the_range() -> None:
    assert domain_ids("60-62", 5) == [60, 61, 62, 60, 61]
    assert domain_ids("70", 2) == [70, 70]
    ids = domain_ids(None, 3, pid=12345)
    assert ids == [ids[0], ids[0] + 1, ids[0] + 2] and 1 <= ids[0] and ids[0] + 39 <= 100
    for bad in ("0-10", "99-60", "200-300"):
        with pytest.raises(ValueError):
            domain_ids(bad, 1)


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_stress_suite_clones_head_and_tallies_runs(tmp_path: Path, capsys) -> None:
    repo = _fake_repo(tmp_path, FAKE_TEST)
    (repo / "scripts/test").write_text("#!/bin/sh\nexit 3\n")  # not committed: not in the clone
    out = tmp_path / "out"
    parser = argparse.ArgumentParser()
    stress_suite.add_arguments(parser)
    args = parser.parse_args(["3", "--source", str(repo), "--domains", "61-62", "--out", str(out),
                              "--keep-clone", "--pytest-args=-p randomly"])
    assert stress_suite.run(args) == 1
    summary = json.loads((out / "tally.json").read_text())
    assert [r["domain_id"] for r in summary["results"]] == [61, 62, 61]
    assert [r["green"] for r in summary["results"]] == [True, False, True]
    assert summary["failures_by_test"] == {"tests.test_fake::test_b": 1}
    assert summary["longest_green_streak"] == 1 and summary["pytest_args"] == ["-p", "randomly"]
    text = (out / "tally.txt").read_text()
    assert "2 of 3 runs green" in text and "tests.test_fake::test_b" in text
    printed = capsys.readouterr().out
    clone = Path(printed.split("clone kept in ")[1].split()[0])
    calls = (clone / "calls.txt").read_text().splitlines()
    assert calls[0] == "setup" and len(calls) == 4
    assert calls[1].startswith("61 -p no:cacheprovider --junitxml=") and calls[1].endswith("-p randomly")


def _fake_repo(root: Path, test_script: str) -> Path:
    repo = root / "repo"
    (repo / "scripts").mkdir(parents=True)
    (repo / "scripts/setup").write_text("#!/usr/bin/env bash\necho setup >> \"$(dirname \"$0\")/../calls.txt\"\n")
    (repo / "scripts/test").write_text(test_script)
    for name in ("setup", "test"):
        (repo / "scripts" / name).chmod(0o755)
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "fake")
    return repo


def test_sigterm_stops_the_running_suite_and_writes_the_tally(tmp_path: Path) -> None:
    pid_file = tmp_path / "suite.pid"
    repo = _fake_repo(tmp_path, f"#!/usr/bin/env bash\necho $$ > {pid_file}\nexec sleep 60\n")
    out = tmp_path / "out"
    stress = subprocess.Popen([sys.executable, "-m", "mm_bringup.cli", "stress-suite", "2", "--source", str(repo),
                               "--domains", "61", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30.0
    while not (pid_file.exists() and pid_file.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    suite_pid = int(pid_file.read_text())
    stress.send_signal(signal.SIGTERM)
    output = stress.communicate(timeout=30.0)[0].decode()
    assert stress.returncode != 0, output
    with pytest.raises(ProcessLookupError):
        os.kill(suite_pid, 0)  # the suite it was running is gone too
    assert "0 of 0 runs green" in (out / "tally.txt").read_text(), output


def test_a_stop_while_the_suite_is_being_started_still_stops_it(tmp_path: Path, monkeypatch) -> None:
    """A SIGTERM that arrives while ``Popen`` is still starting the suite (the suite already runs)
    is taken once the suite is ours, and stops it: raised from inside ``Popen`` it left the suite
    running with nothing to stop it."""
    import threading

    from mm_bringup import stress_suite

    real_popen = subprocess.Popen
    started: list[int] = []

    def popen_then_sigterm(*args, **kwargs):
        child = real_popen(*args, **kwargs)
        started.append(child.pid)
        # to this thread, so that no other thread of the test process takes it
        signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)
        time.sleep(0.1)  # s: a handler that could run here would raise here
        return child

    monkeypatch.setattr(stress_suite.subprocess, "Popen", popen_then_sigterm)
    previous = signal.signal(signal.SIGTERM, stress_suite._raise_exit)
    try:
        with open(tmp_path / "log", "w", encoding="utf-8") as log, pytest.raises(SystemExit):
            stress_suite._run_child(["sleep", "60"], tmp_path, dict(os.environ), log)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert started
    with pytest.raises(ProcessLookupError):
        os.kill(started[0], 0)  # stopped and reaped
    assert signal.SIGTERM not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # the stops unblocked again


def test_cli_knows_the_command() -> None:
    assert cli.COMMANDS["stress-suite"][0] == "mm_bringup.stress_suite"
