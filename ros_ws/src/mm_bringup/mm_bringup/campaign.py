"""``mm campaign``: seeded scenarios × methods, run in parallel, judged, summarised (docs/campaign.md).

    scripts/mm campaign --n N --seed S --jobs J --out DIR [--runner inprocess|graph]
                        [--methods m1,m2,...] [--motion-s LOW HIGH] [--tail-s T]

Draws N scenarios (:mod:`mm_bringup.campaign_gen`), runs each with every method in J worker
processes (:mod:`mm_bringup.campaign_pool`; a run that raises, crashes its process or hangs is
recorded as a crashed run with its error), scores every run (``metrics.compute_metrics``), judges
its invariants (:mod:`mm_bringup.invariants`) and writes:

- ``DIR/campaign.json``: ``runs`` (one per scenario and method) and ``summary`` (per method,
  :mod:`mm_bringup.campaign_summary`), plus the draw's settings and the timing;
- ``DIR/campaign.md``: the same as tables, worst cases first;
- ``DIR/scenarios/<scenario>.yaml``: every drawn scenario;
- ``DIR/failures/<scenario>__<method>.yaml``: every failing run as a scenario file whose header
  says the expected failure and the replay command (``scripts/mm experiment --scenario FILE``).

In-process runs are deterministic: the same seed gives the same runs (timing fields aside).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mm_bringup.campaign_gen import DrawnScenario, GeneratorConfig, draw_scenarios, dump_scenario_yaml
from mm_bringup.campaign_pool import PoolTask, ProgressBar, run_pool
from mm_bringup.campaign_summary import BASELINE, PROGRESS_DONE, failure_kinds, render_markdown, summarize, twins
from mm_bringup.runlog import RunLog

__all__ = ["BASE_FORWARD_MPS", "CAMPAIGN_FILE", "add_arguments", "block_engagement",
           "run", "run_campaign", "run_one", "score_log"]

CAMPAIGN_FILE = "campaign.json"
METHODS = ("perceptive", "perceptive_paper", "traditional")
#: A base block engaged the base when the controller commanded it forward faster than this [m/s] ...
BASE_FORWARD_MPS = 0.01
#: ... for at least this long during the block [s].
BASE_FORWARD_HOLD_S = 0.2
#: An arm block engaged the EE when the EE moved faster than this at the block [m/s] (the stand-in
#: places the slab across the EE's velocity only above it).
ARM_MOVING_MPS = 0.01
#: Keys of a run that depend on the machine, not on the run (left out of determinism checks).
TIMING_KEYS = ("timing",)


# --------------------------------------------------------------------------- one run
def block_engagement(log: RunLog) -> list[bool]:
    """For each blocked interval: did the obstacle stand in the robot's way?

    A base block (a wall ahead of the base) engaged if the controller commanded the base forward
    (``v > BASE_FORWARD_MPS``) for ``BASE_FORWARD_HOLD_S`` of the interval; an arm block (a slab
    across the EE's velocity) if the EE moved faster than ``ARM_MOVING_MPS`` over the 0.1 s before
    the block. Either may block nothing, e.g. a base driving backward.
    """
    t = log.t
    dt = np.gradient(t)
    ee = log.ee_positions
    out = []
    for block in log.blocked_intervals:
        inside = (t >= block.start_s) & (t <= block.end_s)
        if block.subsystem == "base":
            forward = inside & np.isfinite(log.cmd_base[:, 0]) & (log.cmd_base[:, 0] > BASE_FORWARD_MPS)
            out.append(bool(float(np.sum(dt[forward])) >= BASE_FORWARD_HOLD_S - 1e-9))
        else:
            before = np.flatnonzero((t >= block.start_s - 0.1 - 1e-9) & (t <= block.start_s + 1e-9))
            if before.size < 2:
                out.append(False)
                continue
            a, b = before[0], before[-1]
            speed = float(np.linalg.norm(ee[b] - ee[a]) / max(t[b] - t[a], 1e-9))
            out.append(bool(speed > ARM_MOVING_MPS))
    return out


def score_log(log: RunLog) -> dict[str, Any]:
    """The campaign's record of one run log: metrics, invariants, block engagement."""
    from mm_bringup.invariants import judge_details
    from mm_bringup.metrics import compute_metrics

    metrics = compute_metrics(log)
    verdict = judge_details(log)
    return {
        "final_path_progress": metrics["final_path_progress"],
        "completion_time_s": metrics["completion_time_s"],
        "blocked_time_s": metrics["blocked_time_s"],
        "rms_contour_error_m": metrics["rms_contour_error_m"],
        "max_contour_error_m": metrics["max_contour_error_m"],
        "path_length_s": metrics["path_length_s"],
        "violations": list(verdict.violations),
        "violation_first_s": {k: round(v, 6) for k, v in verdict.first_s.items()},
        "after_stop_s": round(verdict.after_stop_s, 6),
        "after_stop_max_command": verdict.after_stop_max_command,
        "blocked_intervals": metrics["blocked_intervals"],
        "blocks_engaged": block_engagement(log),
        "supervisor_faults": supervisor_faults(log),
    }


def supervisor_faults(log: RunLog) -> list[str]:
    """The faults the controller's supervisor raised during the run, in order (the last line of
    safety stopped the robot: the laws needed it)."""
    from mm_coordination.supervisor import FAULTS

    codes = log.fault[np.isfinite(log.fault)].astype(int)
    out: list[str] = []
    previous = 0
    for code in codes.tolist():
        if code and code != previous:
            out.append(FAULTS[code - 1])
        previous = code
    return out


def _clean(value: Any) -> Any:
    """JSON-ready: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(float(value)) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def run_one(payload: dict[str, Any]) -> dict[str, Any]:
    """Run and score one scenario with one method (the worker function; no exception handling:
    the pool records a raising run as crashed).

    Args:
        payload: ``mapping`` (scenario YAML document), ``method``, ``runner`` and, for the graph
            runner, ``scenario_file`` and ``out_dir``.
    """
    from mm_bringup.scenario import Scenario

    wall0, cpu0 = time.monotonic(), time.process_time()
    method = payload["method"]
    if payload["runner"] == "inprocess":
        from mm_bringup.inprocess import run_inprocess

        log = run_inprocess(Scenario.from_mapping(payload["mapping"]), method)
    else:
        from mm_bringup.experiment import run_experiment

        log = run_experiment(payload["scenario_file"], method, Path(payload["out_dir"]), runner="graph",
                             progress=lambda _text: None)
    record = score_log(log)
    record["timing"] = {"wall_s": time.monotonic() - wall0, "cpu_s": time.process_time() - cpu0}
    return _clean(record)


# --------------------------------------------------------------------------- files
def _expected(run: dict[str, Any], twin: dict[str, Any] | None, kinds: list[str]) -> str:
    parts = []
    for kind in kinds:
        if kind == "crash":
            parts.append(f"crash: {(run.get('error') or '').splitlines()[0]}")
        elif kind == "deadlock":
            parts.append(f"deadlock: final_path_progress {run['final_path_progress'] if run['final_path_progress'] is not None else 'null'}"
                         f" < {PROGRESS_DONE} (traditional reached {twin['final_path_progress']:.3f})")
        else:
            parts.append(f"{kind} (first at {run['violation_first_s'][kind]:.2f} s)")
    return "; ".join(parts)


def _write_failures(out: Path, drawn: dict[str, DrawnScenario], runs: list[dict[str, Any]]) -> list[Path]:
    folder = out / "failures"
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob("*.yaml"):
        stale.unlink()
    twin_of = twins(runs)
    written = []
    for r in runs:
        twin = twin_of.get(r["scenario"])
        kinds = failure_kinds(r, twin)
        if not kinds:
            continue
        path = folder / f"{r['scenario']}__{r['method']}.yaml"
        header = "\n".join([
            f"mm campaign failure: scenario {r['scenario']} with method {r['method']} ({r['runner']} runner)",
            f"expected: {_expected(r, twin, kinds)}",
            f"violations (invariants): {', '.join(r.get('violations') or []) or 'none'}",
            f"final_path_progress {r.get('final_path_progress')}, completion_time_s {r.get('completion_time_s')}",
            f"replay: scripts/mm experiment --scenario {path} --method {r['method']} --runner inprocess --out out/replay/{path.stem}",
            f"on the graph: scripts/mm experiment --scenario {path} --method {r['method']} --runner graph --out out/replay/{path.stem}_graph",
            "(a deadlock is relative to the traditional run of the same scenario: replay that with --method traditional)",
            "",
        ])
        path.write_text(dump_scenario_yaml(drawn[r["scenario"]].mapping, header), encoding="utf-8")
        written.append(path)
    return written


# --------------------------------------------------------------------------- the campaign
def _timeout_s(duration_s: float, runner: str) -> float:
    return 60.0 + 10.0 * duration_s if runner == "inprocess" else 180.0 + 6.0 * duration_s


def run_campaign(n: int, seed: int, out: Path, jobs: int, runner: str = "inprocess",
                 methods: tuple[str, ...] = METHODS, config: GeneratorConfig | None = None,
                 progress: bool = True, only: tuple[int, ...] | None = None) -> dict[str, Any]:
    """Draw, run, judge and summarise a campaign; writes ``out`` and returns campaign.json's content.

    Args:
        n: Number of scenarios.
        seed: Seed of the draw.
        out: Output directory (created; its campaign files and failures/ are replaced).
        jobs: Worker processes.
        runner: ``inprocess`` or ``graph`` (real time; worker k uses ROS_DOMAIN_ID base + k).
        methods: Control methods; each scenario runs with every one.
        config: Ranges of the draw.
        progress: Show a progress bar on stderr.
        only: Run only these scenario indices (a subset of range(n); the rest are still drawn).
    """
    cfg = config or GeneratorConfig()
    out.mkdir(parents=True, exist_ok=True)
    drawn_all = draw_scenarios(seed, n, cfg)
    chosen = [d for d in drawn_all if only is None or d.index in only]
    scen_dir = out / "scenarios"
    scen_dir.mkdir(exist_ok=True)
    for d in chosen:
        (scen_dir / f"{d.name}.yaml").write_text(
            dump_scenario_yaml(d.mapping, f"mm campaign seed {seed}, scenario {d.index} "
                                          f"({d.stream} stream, {d.event} events)\n"), encoding="utf-8")
    tasks = []
    for d in chosen:
        for method in methods:
            run_dir = out / "graph_runs" / f"{d.name}__{method}"
            if runner == "graph" and run_dir.exists():  # a campaign run again into DIR: a fresh recording
                shutil.rmtree(run_dir)
            payload = {"mapping": d.mapping, "method": method, "runner": runner,
                       "scenario_file": str(scen_dir / f"{d.name}.yaml"), "out_dir": str(run_dir)}
            tasks.append(PoolTask((d.index, method), payload,
                                  _timeout_s(float(d.mapping["scenario"]["duration_s"]), runner)))
    envs = None
    if runner == "graph":
        base = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        envs = [{"ROS_DOMAIN_ID": str(base + k)} for k in range(jobs)]
    bar = ProgressBar(len(tasks), label=f"mm campaign ({runner}, {jobs} job{'s' if jobs > 1 else ''}) ") \
        if progress else None
    by_key: dict[tuple[int, str], dict[str, Any]] = {}
    started = time.monotonic()
    for key, status, value in run_pool(run_one, tasks, jobs, envs):
        if status == "ok":
            by_key[key] = {**value, "error": None}
        else:
            by_key[key] = {"error": f"{status}: {value}".strip(), "violations": []}
        if bar is not None:
            bar.update(failed=status != "ok")
    wall = time.monotonic() - started
    index_of = {d.index: d for d in chosen}
    runs = []
    for d in chosen:
        for method in methods:
            record = by_key[(d.index, method)]
            base = {"scenario": d.name, "index": d.index, "stream": d.stream, "event": d.event,
                    "method": method, "runner": runner}
            fields = {k: record.get(k) for k in (
                "final_path_progress", "completion_time_s", "blocked_time_s", "rms_contour_error_m",
                "max_contour_error_m", "path_length_s")}
            runs.append({**base, **fields,
                         "violations": record.get("violations") or [],
                         "violation_first_s": record.get("violation_first_s") or {},
                         "after_stop_s": record.get("after_stop_s"),
                         "after_stop_max_command": record.get("after_stop_max_command"),
                         "blocked_intervals": record.get("blocked_intervals") or [],
                         "blocks_engaged": record.get("blocks_engaged") or [],
                         "supervisor_faults": record.get("supervisor_faults") or [],
                         "error": record.get("error"),
                         "timing": record.get("timing")})
    cpu = sum((r["timing"] or {}).get("cpu_s", 0.0) for r in runs)
    timing = {"runs": len(runs), "jobs": jobs, "wall_s": wall, "cpu_s": cpu,
              "runs_per_min_per_core": len(runs) / (wall / 60.0) / jobs if wall > 0 else None,
              "runs_per_cpu_min": len(runs) / (cpu / 60.0) if cpu > 0 else None}
    campaign = {
        "format": "mm_campaign", "version": 1, "seed": seed, "n": n,
        "indices": sorted(index_of) if only is not None else None,
        "runner": runner, "methods": list(methods),
        "generator": {"motion_s": list(cfg.motion_s), "tail_s": cfg.tail_s, "base_lag_s": list(cfg.base_lag_s),
                      "base_start_delay_s": list(cfg.base_start_delay_s), "base_wall_gap_m": cfg.base_wall_gap_m},
        "runs": runs,
        "summary": summarize(runs, methods),
        "timing": timing,
    }
    campaign = _clean(campaign)
    (out / CAMPAIGN_FILE).write_text(json.dumps(campaign, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    (out / "campaign.md").write_text(render_markdown(campaign) + "\n", encoding="utf-8")
    _write_failures(out, {d.name: d for d in chosen}, runs)
    return campaign


# --------------------------------------------------------------------------- CLI
def _assignments(items: list[str]) -> tuple[tuple[str, Any], ...]:
    """``NAME=VALUE`` items as (name, YAML value) pairs."""
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"expected NAME=VALUE, got {item!r}")
        out.append((name.strip(), yaml.safe_load(value)))
    return tuple(out)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm campaign``."""
    parser.add_argument("--n", type=int, required=True, help="number of scenarios to draw")
    parser.add_argument("--seed", type=int, required=True, help="seed of the draw (>= 0)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="worker processes (default: 2 in-process, 1 on the graph: it runs in real time)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--runner", choices=("inprocess", "graph"), default="inprocess")
    parser.add_argument("--methods", default=",".join(METHODS),
                        help=f"comma-separated control methods (default: {','.join(METHODS)})")
    default = GeneratorConfig()
    parser.add_argument("--motion-s", type=float, nargs=2, metavar=("LOW", "HIGH"), default=list(default.motion_s),
                        help="range of the operator's motion time per scenario [s] (default: %(default)s)")
    parser.add_argument("--tail-s", type=float, default=default.tail_s,
                        help="still puck after the motion [s] (default: %(default)s)")
    parser.add_argument("--only", default="", help="comma-separated scenario indices to run (default: all)")
    parser.add_argument("--controller", action="append", default=[], metavar="NAME=VALUE",
                        help="coordination_controller parameter for every scenario (repeatable): a "
                             "parameter study on the whole campaign")
    parser.add_argument("--plan", action="append", default=[], metavar="NAME=VALUE",
                        help="motion_plan parameter for every scenario (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """``mm campaign``: 0 when it ran (whatever the runs' verdicts), 2 on bad arguments."""
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    unknown = [m for m in methods if m not in METHODS]
    if not methods or unknown:
        print(f"mm campaign: unknown method(s) {unknown}; known: {', '.join(METHODS)}", file=sys.stderr)
        return 2
    if args.n < 1 or args.seed < 0:
        print("mm campaign: need --n >= 1 and --seed >= 0", file=sys.stderr)
        return 2
    jobs = args.jobs if args.jobs is not None else (2 if args.runner == "inprocess" else 1)
    if jobs < 1:
        print("mm campaign: --jobs must be >= 1", file=sys.stderr)
        return 2
    try:
        config = GeneratorConfig(motion_s=tuple(args.motion_s), tail_s=args.tail_s,
                                 controller=_assignments(args.controller), plan=_assignments(args.plan))
        only = tuple(int(i) for i in args.only.split(",") if i.strip()) or None
        if only is not None and not all(0 <= i < args.n for i in only):
            raise ValueError(f"--only indices must be in [0, {args.n - 1}], got {list(only)}")
    except ValueError as error:
        print(f"mm campaign: {error}", file=sys.stderr)
        return 2
    if BASELINE not in methods:
        print("mm campaign: note: without traditional there are no deadlock, completion or ratio figures",
              file=sys.stderr)
    campaign = run_campaign(args.n, args.seed, args.out, jobs, args.runner, methods, config,
                            progress=not args.no_progress, only=only)
    for method, s in campaign["summary"].items():
        ok = "—" if s["completion_ok_pct"] is None else f"{s['completion_ok_pct']:.0f} % of {s['completion_ok_over']}"
        ratio = "—" if s["ratio_median"] is None else f"{s['ratio_median']:.3g} / {s['ratio_p90']:.3g} over {s['ratio_over']}"
        print(f"mm campaign: {method:16s} runs {s['runs']}, crashed {s['crashed']}, incomplete {s['incomplete']}, "
              f"deadlocks {s['deadlocks']}, with violations {s['violations']}, "
              f"stopped by the supervisor {s['supervisor_faults']}, completion ok {ok}, "
              f"RMS contour ratio median / p90 {ratio}")
    t = campaign["timing"]
    print(f"mm campaign: {t['runs']} runs in {t['wall_s']:.0f} s wall on {t['jobs']} job(s): "
          f"{t['runs_per_min_per_core']:.1f} runs per minute per core "
          f"({t['runs_per_cpu_min']:.1f} per CPU-minute of the runs)")
    print(f"mm campaign: wrote {args.out / CAMPAIGN_FILE}, {args.out / 'campaign.md'}, "
          f"{len(list((args.out / 'failures').glob('*.yaml')))} failure file(s) in {args.out / 'failures'}")
    return 0
