"""``mm stress-suite N``: the whole test suite N times on a fresh clone, failures tallied by test.

A suite that passes once on a developer's machine can still fail on a fresh machine under load
(CI runs on 2 busy cores). This command clones the current checkout's HEAD into a new directory
(uncommitted changes are not in it), lets that clone's ``scripts/test`` set itself up as a new
user's would, and runs it N times, each run in a ROS domain of its own, with pytest's JUnit XML
report. It prints and writes (``tally.json``, ``tally.txt`` in ``--out``) the failures by test
id, the longest run of consecutive green runs, each run's time and the machine's load average, and
exits 1 if any run failed.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["RunResult", "add_arguments", "domain_ids", "parse_junit", "run", "tally", "node_id"]

DOMAIN_SPAN = 40  # ids in the default range (a pid-based block within the valid 1-100)
STOP_GRACE_S = 20.0  # s an interrupted suite has after each signal before the next (SIGINT, SIGTERM, SIGKILL)


@dataclass
class RunResult:
    """One run of the suite.

    Attributes:
        index: 1-based run number.
        domain_id: Its ROS_DOMAIN_ID.
        exit_code: pytest's exit code (0 green).
        failures: Ids of the tests that failed or errored.
        counts: tests, failures, errors, skipped from the report.
        wall_s: Its wall time [s].
        load_before: 1-minute load average when it started.
        load_after: 1-minute load average when it ended.
        log: Its output file.
    """

    index: int
    domain_id: int
    exit_code: int
    failures: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    load_before: float = 0.0
    load_after: float = 0.0
    log: str = ""

    @property
    def green(self) -> bool:
        return self.exit_code == 0 and not self.failures


def domain_ids(spec: str | None, n: int, pid: int | None = None) -> list[int]:
    """``n`` ROS domain ids, one per run, cycling through ``spec`` ("60-99") or, without one, a
    block of DOMAIN_SPAN ids chosen from the process id (so two stress runs rarely share one).

    Raises:
        ValueError: a malformed range or one outside 1-232 (0 is the shared default domain).
    """
    if spec:
        low_text, _, high_text = spec.partition("-")
        low, high = int(low_text), int(high_text or low_text)
        if not 1 <= low <= high <= 232:
            raise ValueError(f"domain range {spec!r}: need 1 <= low <= high <= 232")
    else:
        low = 1 + ((os.getpid() if pid is None else pid) % (100 - DOMAIN_SPAN))
        high = low + DOMAIN_SPAN - 1
    span = high - low + 1
    return [low + (i % span) for i in range(n)]


def node_id(classname: str, name: str, exists: Callable[[str], bool] = os.path.exists) -> str:
    """pytest's node id from a JUnit test case: ``tests.safety.test_x.TestY`` + ``test_z[p]`` ->
    ``tests/safety/test_x.py::TestY::test_z[p]`` (the longest dotted prefix that is a file)."""
    parts = classname.split(".") if classname else []
    for cut in range(len(parts), 0, -1):
        path = "/".join(parts[:cut]) + ".py"
        if exists(path):
            return "::".join([path, *parts[cut:], name])
    return f"{classname}::{name}" if classname else name


def parse_junit(path: Path, root: Path | None = None) -> tuple[list[str], dict[str, int]]:
    """Failed test ids and the totals of one pytest JUnit XML report.

    Args:
        path: The report.
        root: The checkout the ids' paths are relative to (default: the current directory).

    Returns:
        (ids of the tests with a failure or an error, totals: tests, failures, errors, skipped).
    """
    tree = ET.parse(path)
    exists = (lambda p: (root / p).exists()) if root is not None else os.path.exists
    failed: list[str] = []
    counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for case in tree.iter("testcase"):
        counts["tests"] += 1
        kinds = {child.tag for child in case}
        if "skipped" in kinds:
            counts["skipped"] += 1
        if kinds & {"failure", "error"}:
            counts["failures" if "failure" in kinds else "errors"] += 1
            tid = node_id(case.get("classname", ""), case.get("name", ""), exists)
            if tid not in failed:
                failed.append(tid)
    return failed, counts


def tally(results: Sequence[RunResult]) -> dict[str, object]:
    """Failures by test id (how many runs each failed in), green runs, the longest and the last
    streak of consecutive green runs, and the runs' times."""
    by_test: Counter[str] = Counter()
    for result in results:
        if result.green:
            continue
        by_test.update(result.failures or [f"(run exited {result.exit_code}, no test failed)"])
    longest = streak = 0
    for result in results:
        streak = streak + 1 if result.green else 0
        longest = max(longest, streak)
    times = [r.wall_s for r in results]
    return {
        "runs": len(results),
        "green": sum(r.green for r in results),
        "longest_green_streak": longest,
        "final_green_streak": streak,
        "failures_by_test": dict(by_test.most_common()),
        "wall_s": {"min": min(times, default=0.0), "max": max(times, default=0.0),
                   "mean": sum(times) / len(times) if times else 0.0},
    }


def format_tally(results: Sequence[RunResult], summary: dict[str, object]) -> str:
    """The tally as text: one line per run, then the failures by test."""
    lines = [f"{'run':>4} {'domain':>6} {'exit':>4} {'tests':>6} {'failed':>6} {'wall s':>7} {'load':>11}  result"]
    for r in results:
        lines.append(f"{r.index:>4} {r.domain_id:>6} {r.exit_code:>4} {r.counts.get('tests', 0):>6} "
                     f"{len(r.failures):>6} {r.wall_s:>7.0f} {r.load_before:>5.1f}-{r.load_after:<5.1f}  "
                     f"{'green' if r.green else 'RED ' + ', '.join(r.failures)}")
    lines.append(f"{summary['green']} of {summary['runs']} runs green; longest streak of consecutive green runs "
                 f"{summary['longest_green_streak']}, final streak {summary['final_green_streak']}")
    failures = summary["failures_by_test"]
    assert isinstance(failures, dict)
    if failures:
        lines.append("failures by test (runs):")
        lines.extend(f"  {count:>3}  {tid}" for tid, count in failures.items())
    else:
        lines.append("no test failed")
    return "\n".join(lines)


def fresh_clone(source: Path, destination: Path) -> str:
    """Clone ``source``'s HEAD (a commit, detached) into ``destination``; returns the commit."""
    head = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()
    common = subprocess.run(["git", "-C", str(source), "rev-parse", "--path-format=absolute", "--git-common-dir"],
                            check=True, capture_output=True, text=True).stdout.strip()
    subprocess.run(["git", "clone", "--quiet", "--no-checkout", common, str(destination)], check=True)
    subprocess.run(["git", "-C", str(destination), "checkout", "--quiet", "--detach", head], check=True)
    return head


def _dirty(source: Path) -> bool:
    status = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
                            capture_output=True, text=True)
    return bool(status.stdout.strip())


def clone_env(domain_id: int) -> dict[str, str]:
    """This environment without what points into another checkout (the clone's scripts set their
    own venv, root and DDS profile), with loopback discovery and ``domain_id``."""
    env = dict(os.environ)
    for name in ("MM_VENV", "MM_ROOT", "VIRTUAL_ENV", "PYTHONPATH", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        env.pop(name, None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


#: The stops this command obeys (Ctrl-C, SIGTERM).
STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})


def _default_signals() -> None:  # runs in the child between fork and exec
    # A command started in the background by a shell inherits SIGINT ignored, and Python then
    # installs no KeyboardInterrupt handler: the suite could not be stopped cleanly. The stops
    # blocked while the child was started must not stay blocked in it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def _run_child(command: Sequence[str], cwd: Path, env: dict[str, str], log: Any) -> int:
    """Run ``command`` in a session of its own; if this process is interrupted (Ctrl-C, SIGTERM),
    stop the whole run first (SIGINT, so pytest stops its graphs; then SIGTERM and SIGKILL,
    STOP_GRACE_S apart), so no suite is left running without its tally.

    A stop that arrives while the child is being started waits until the child is ours (the
    stops are blocked around ``Popen``): raised from inside ``Popen``, it once left the child
    running with nothing to stop it (the stress-suite's own SIGTERM test, under load).
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        child = subprocess.Popen(list(command), cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=_default_signals)
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        raise
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)  # a stop that came meanwhile is taken here
        return child.wait()
    except BaseException:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(child.pid, sig)
            except ProcessLookupError:
                break
            try:
                child.wait(STOP_GRACE_S)
                break
            except subprocess.TimeoutExpired:
                continue
        raise


def _raise_exit(signum: int, _frame: Any) -> None:
    raise SystemExit(128 + signum)


def run_suite(clone: Path, index: int, domain_id: int, out: Path, pytest_args: Sequence[str],
              test_command: Sequence[str] = ("scripts/test",)) -> RunResult:
    """One run of the clone's test command with its own domain id and a JUnit report in ``out``."""
    report = out / f"run-{index:02d}.xml"
    log = out / f"run-{index:02d}.log"
    env = clone_env(domain_id)
    command = [*test_command, "-p", "no:cacheprovider", f"--junitxml={report}", *pytest_args]
    load_before = os.getloadavg()[0]
    start = time.monotonic()
    with open(log, "w", encoding="utf-8") as handle:
        code = _run_child(command, clone, env, handle)
    result = RunResult(index=index, domain_id=domain_id, exit_code=code, wall_s=time.monotonic() - start,
                       load_before=load_before, load_after=os.getloadavg()[0], log=str(log))
    if report.exists():
        result.failures, result.counts = parse_junit(report, clone)
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm stress-suite``."""
    parser.add_argument("runs", type=int, help="how many full runs of the suite")
    parser.add_argument("--source", type=Path, default=None,
                        help="checkout to clone (default: the one this command runs from)")
    parser.add_argument("--domains", default=None, metavar="LOW-HIGH",
                        help="ROS_DOMAIN_ID range the runs cycle through (default: a pid-based block of 40)")
    parser.add_argument("--out", type=Path, default=None,
                        help="reports, logs and the tally (default: a new directory under the temp dir)")
    parser.add_argument("--keep-clone", action="store_true", help="leave the clone (with its .venv) in place")
    parser.add_argument("--stop-on-failure", action="store_true", help="stop after the first red run")
    parser.add_argument("--pytest-args", default="", metavar="ARGS",
                        help='arguments for every run\'s pytest, one string (e.g. --pytest-args="-p randomly")')


def run(args: argparse.Namespace) -> int:
    """``mm stress-suite``: 0 when every run was green, 1 otherwise, 2 on bad arguments."""
    if args.runs < 1:
        print("mm stress-suite: need at least one run", file=sys.stderr)
        return 2
    try:
        domains = domain_ids(args.domains, args.runs)
    except ValueError as error:
        print(f"mm stress-suite: {error}", file=sys.stderr)
        return 2
    source = (args.source or Path(os.environ.get("MM_ROOT") or Path(__file__).resolve().parents[4])).resolve()
    out = (args.out or Path(tempfile.mkdtemp(prefix="mm-stress-"))).resolve()
    out.mkdir(parents=True, exist_ok=True)
    pytest_args = shlex.split(args.pytest_args)
    work = Path(tempfile.mkdtemp(prefix="mm-stress-clone-"))
    clone = work / "mm"
    if _dirty(source):
        print(f"mm stress-suite: {source} has uncommitted changes; they are not in the clone", file=sys.stderr)
    head = fresh_clone(source, clone)
    print(f"mm stress-suite: {args.runs} run(s) of {head[:12]} in {clone}, domains {domains[0]}..{max(domains)}; "
          f"output in {out}", flush=True)
    results: list[RunResult] = []
    setup_s = 0.0
    signal.signal(signal.SIGTERM, _raise_exit)  # a SIGTERM stops the current run and writes the tally
    try:
        # Set up once, as scripts/test would on its first run, so that the runs' times compare.
        start = time.monotonic()
        with open(out / "setup.log", "w", encoding="utf-8") as handle:
            code = _run_child(["scripts/setup"], clone, clone_env(domains[0]), handle)
        setup_s = time.monotonic() - start
        print(f"mm stress-suite: scripts/setup of the clone took {setup_s:.0f} s (exit {code})", flush=True)
        if code != 0:
            print(f"mm stress-suite: setup failed; see {out / 'setup.log'}", file=sys.stderr)
            return 1
        for index, domain_id in enumerate(domains, start=1):
            result = run_suite(clone, index, domain_id, out, pytest_args)
            results.append(result)
            print(f"run {index}/{args.runs}: {'green' if result.green else 'RED'} in {result.wall_s:.0f} s "
                  f"(domain {domain_id}, load {result.load_before:.1f}-{result.load_after:.1f})"
                  + ("" if result.green else f": {', '.join(result.failures) or f'exit {result.exit_code}'}"),
                  flush=True)
            if args.stop_on_failure and not result.green:
                break
    finally:
        summary = tally(results)
        summary.update(commit=head, source=str(source), pytest_args=pytest_args, cpus=os.cpu_count(), setup_s=setup_s,
                       results=[{**asdict(r), "green": r.green} for r in results])
        (out / "tally.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        text = format_tally(results, summary)
        (out / "tally.txt").write_text(text + "\n", encoding="utf-8")
        print(text, flush=True)
        if args.keep_clone:
            print(f"mm stress-suite: clone kept in {clone}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    return 0 if results and all(r.green for r in results) and len(results) == args.runs else 1
