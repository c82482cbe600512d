"""``mm experiment``: run a scenario with one control method, record it and score it.

``--runner graph`` (default) runs the real node graph on the PyBullet stand-in and records
``DIR/bag``; the run is then scored from the bag alone. ``--runner inprocess`` runs the same core
and the same stand-in without DDS: fast and deterministic, for sweeps. Both write ``DIR/run.json``,
``DIR/metrics.json``, the run log, the plots and ``DIR/invariants.json`` (the violated invariants
of :mod:`mm_bringup.invariants` and when each was first violated), and print the verdict, so a
campaign's failure file (``--scenario DIR/failures/X.yaml``) shows whether it replays.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mm_bringup.analysis import write_run
from mm_bringup.runlog import RunLog
from mm_bringup.scenario import ScenarioError, load_scenario

METHODS = ("perceptive", "perceptive_paper", "traditional")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, help="scenario name (scenarios/*.yaml) or YAML file")
    parser.add_argument("--method", choices=METHODS, default="perceptive", help="control method")
    parser.add_argument("--out", type=Path, required=True, help="output directory (its bag/ must not exist)")
    parser.add_argument("--runner", choices=("graph", "inprocess"), default="graph")
    parser.add_argument("--real-time-factor", type=float, default=1.0,
                        help="graph runner: stand-in speed (1.0 = hardware-like)")


def run_experiment(scenario_name: str, method: str, out: Path, runner: str = "graph",
                   real_time_factor: float = 1.0, progress=print) -> RunLog:
    """Run and score one experiment; returns its run log (also written to ``out``)."""
    scenario = load_scenario(scenario_name)
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    if runner == "inprocess":
        from mm_bringup.inprocess import run_inprocess

        log = run_inprocess(scenario, method)
        (out / "run.json").write_text(json.dumps(
            {"scenario": scenario.name, "method": method, "runner": "inprocess",
             "duration_s": scenario.duration_s}, indent=2))
        write_run(log, out)
    else:
        from mm_bringup.graph_runner import GraphRun, run_graph

        events = scenario.events_yaml(out / "events.yaml")
        run = GraphRun(scenario=scenario.name, method=method, duration_s=scenario.duration_s,
                       overrides=scenario.node_parameters(method, events), real_time_factor=real_time_factor)
        log = run_graph(run, out, progress=progress)
    progress(f"{scenario.name} / {method} ({runner}) done in {time.monotonic() - started:.0f} s wall -> {out}")
    return log


def run(args: argparse.Namespace) -> int:
    from mm_bringup.graph_runner import GraphRunError

    try:
        log = run_experiment(args.scenario, args.method, args.out, args.runner, args.real_time_factor,
                             progress=lambda text: print(f"mm experiment: {text}", flush=True))
    except (ScenarioError, GraphRunError) as error:
        print(f"mm experiment: {error}", file=sys.stderr)
        return 2
    metrics = json.loads((args.out / "metrics.json").read_text())
    print(f"mm experiment: RMS contour {1000 * metrics['rms_contour_error_m']:.2f} mm, "
          f"progress {metrics['final_path_progress']}, completion {metrics['completion_time_s']} s, "
          f"{log.n_samples} samples")
    print(f"mm experiment: violations: {write_verdict(log, args.out)}")
    return 0


def write_verdict(log: RunLog, out: Path) -> str:
    """Judge the run's invariants, write ``out/invariants.json``; returns the verdict in words."""
    from mm_bringup.invariants import InvariantError, judge_details

    try:
        verdict = judge_details(log)
    except InvariantError as error:
        (out / "invariants.json").write_text(json.dumps({"error": str(error)}, indent=2) + "\n")
        return f"not judged ({error})"
    (out / "invariants.json").write_text(json.dumps(
        {"violations": list(verdict.violations), "first_s": verdict.first_s}, indent=2) + "\n")
    return ", ".join(f"{name} (first at {verdict.first_s[name]:.2f} s)" for name in verdict.violations) or "none"
