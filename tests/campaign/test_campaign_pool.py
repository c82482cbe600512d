"""The campaign's worker pool: results, and a raising, dying or hanging task recorded alone."""

from __future__ import annotations

import io
import os
import time

from mm_bringup.campaign_pool import PoolTask, ProgressBar, run_pool


def toy(payload: str) -> str:
    """A task: echo, raise, die or hang (module level: the spawned workers import it)."""
    if payload == "raise":
        raise ValueError("bad run")
    if payload == "die":
        os._exit(3)
    if payload == "hang":
        time.sleep(60.0)
    return payload.upper() + os.environ.get("TOY_ENV", "")


def test_every_task_gets_a_result_and_one_failure_does_not_spoil_the_others() -> None:
    names = ["a", "raise", "b", "die", "c", "hang", "d"]
    tasks = [PoolTask(name, name, timeout_s=3.0 if name == "hang" else 30.0) for name in names]
    results = {key: (status, value) for key, status, value in
               run_pool(toy, tasks, jobs=2, envs=[{"TOY_ENV": "!"}, {"TOY_ENV": "!"}])}
    assert set(results) == set(names)
    for name in "abcd":
        assert results[name] == ("ok", name.upper() + "!")
    assert results["raise"][0] == "error" and "ValueError: bad run" in results["raise"][1]
    assert results["die"][0] == "crashed" and "exit code 3" in results["die"][1]
    assert results["hang"][0] == "timeout"


def test_progress_bar_without_a_terminal_writes_lines() -> None:
    stream = io.StringIO()
    bar = ProgressBar(4, label="x ", stream=stream)
    for k in range(4):
        bar.update(failed=k == 2)
    text = stream.getvalue()
    assert "4/4 runs, 1 failed to run" in text and text.count("\n") == 4
