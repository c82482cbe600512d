"""``scripts/mm bench-memory``: a shift of driving in process, at constant memory (script, not a test).

    scripts/mm bench-memory [--hours 8] [--seed 0] [--keep-all] [--json]

Drives the graph's cycles in process (:func:`mm_bringup.inprocess.run_loop`: the teleop, the
planning, estimation and control cycles at the graph's rates) on the kinematic stand-in
(``MockBackend``: no physics, so hours of sim time take minutes) through ``--hours`` of sim time of
human-like input (the ``seeded_human`` Joy profile on x, y and yaw, pauses included). Beside the
cycles it runs the plan's wire as the graph does, without DDS: the motion_plan node's
``PlanChunker`` into a history of ``PLAN_HISTORY_DEPTH`` chunks (the publisher's transient-local
history) and a subscriber's ``PlanReceiver`` that keeps its window; at the end a late joiner
receives that history alone.

Per sim minute it takes each holder's memory (bytes allocated for its rows, or the history's
chunks) and the median wall time of one state instant's cycles, with a same-run floor: the median
time of a fixed piece of work (100 FK + Jacobian evaluations) measured in the same minute, so a
slower end on a busier machine shows in the floor too. Prints the first minute against the last
(target: within 10 %), the peaks, the process's RSS, and the late joiner's check. ``--keep-all``
releases nothing (the behaviour before plan windows), for contrast.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mm_bringup.scenario import Scenario
from mm_coordination.cycle import CycleOutput
from mm_coordination.model import WholeBodyModel
from mm_coordination.nodes.plan_wire import PLAN_HISTORY_DEPTH, PlanChunker, PlanReceiver
from mm_coordination.perceptive import Estimate
from mm_coordination.plan import Plan, PlanWindow, same_plan
from mm_sim_bridge.backend import MockBackend, SimState

__all__ = ["MemoryProbe", "add_arguments", "run", "shift_scenario"]

#: The motion_plan node's default chunk period [s].
CHUNK_PERIOD_S = 0.1
#: A window that releases nothing: the behaviour before plan windows.
KEEP_ALL = PlanWindow(behind_s=1e12, behind_rows=10**12)


def shift_scenario(hours: float, seed: int) -> Scenario:
    """A long seeded human-like session: x, y and yaw (no z: hours of random z leave the arm's reach)."""
    duration = hours * 3600.0
    return Scenario.from_mapping({"scenario": {
        "name": f"shift_{hours:g}h_seed_{seed}",
        "description": "bench-memory: a long seeded human-like session",
        "duration_s": duration,
        "teleop": {"profile": "seeded_human", "rate_hz": 50.0, "on_end": "zeros",
                   "params": {"seed": seed, "duration": duration, "max_level": 0.6, "segment_min": 0.4,
                              "segment_max": 3.0, "pause_probability": 0.2, "axes": [0, 1, 5]}},
    }})


def _rss_mb() -> float:
    """The process's resident set now [MB] (Linux /proc)."""
    with open("/proc/self/statm", encoding="ascii") as handle:
        pages = int(handle.read().split()[1])
    return pages * resource.getpagesize() / 2**20


class _Minute:
    """One sim minute's figures."""

    def __init__(self) -> None:
        self.cycle_s: list[float] = []
        self.peak: dict[str, float] = collections.defaultdict(float)
        self.rows: dict[str, int] = collections.defaultdict(int)


class MemoryProbe:
    """Watches a :func:`run_loop`: the holders' memory and the cycles' wall time per sim minute.

    Args:
        model: The model the floor's fixed work evaluates.
        window: What the subscriber's copy keeps (as the nodes do).
    """

    def __init__(self, model: WholeBodyModel, window: PlanWindow) -> None:
        self.model = model
        self.window = window
        self.chunker = PlanChunker(CHUNK_PERIOD_S)
        self.history: collections.deque[Any] = collections.deque(maxlen=PLAN_HISTORY_DEPTH)
        self.history_bytes = 0
        self.receiver = PlanReceiver()
        self.plan: Plan | None = None
        self.plans = 0
        self.longest_plan = 0  # rows, of the longest plan
        self.minutes: list[_Minute] = []
        self.floors_us: list[float] = []
        self.s_star = math.nan
        self._minute = -1

    # ------------------------------------------------------------- observer
    def plan_began(self, plan: Plan) -> None:
        self.plan = plan
        self.plans += 1
        self.chunker.begin()

    def plan_ticked(self, plan: Plan, t: float) -> None:
        msg = self.chunker.chunk(plan, t)
        if msg is None:
            return
        if len(self.history) == self.history.maxlen:
            self.history_bytes -= 8 * len(self.history[0].data)
        self.history.append(msg)
        self.history_bytes += 8 * len(msg.data)
        self.receiver.add(msg)

    def sample(self, t: float, state: SimState, base_true: np.ndarray, model: WholeBodyModel,
               out: CycleOutput | None, estimate: Estimate | None, plan_name: float,
               cycle_wall_s: float) -> None:
        del state, base_true, model
        minute = int(t // 60.0)
        if minute != self._minute:
            self._minute = minute
            self.minutes.append(_Minute())
            self.floors_us.append(self._floor_us())
        now = self.minutes[-1]
        now.cycle_s.append(cycle_wall_s)
        received = self.receiver.plan
        if estimate is not None and out is not None and same_plan(received, plan_name):
            self.s_star = estimate.s_star
            self.window.apply(received, min(estimate.s_star, float(out.command.s_ref)))
        plan = self.plan
        holders = {"cycles_plan": (plan.nbytes, len(plan)) if plan is not None else (0, 0),
                   "subscriber_plan": (received.nbytes, len(received)),
                   "publisher_history": (self.history_bytes, len(self.history))}
        for name, (size, rows) in holders.items():
            now.peak[name] = max(now.peak[name], size / 2**20)
            now.rows[name] = max(now.rows[name], rows)
        if plan is not None:
            self.longest_plan = max(self.longest_plan, plan.end_index)

    def _floor_us(self) -> float:
        """Median time of one FK + Jacobian at a fixed state [us]: the machine's speed this minute."""
        q = np.asarray(self.model.params.arm_home, dtype=float)
        pose = np.zeros(3)
        times = []
        for _ in range(100):
            start = time.perf_counter()
            self.model.kinematics(pose, q)
            times.append(time.perf_counter() - start)
        return float(np.median(times)) * 1e6

    # -------------------------------------------------------------- summary
    def late_joiner(self) -> dict[str, Any]:
        """What a node that joins now receives: the history alone, rebuilt by a fresh receiver."""
        joiner = PlanReceiver()
        for msg in self.history:
            joiner.add(msg)
        plan = joiner.plan
        held = len(plan) > 0
        return {
            "rows": len(plan),
            "names_the_plan": bool(held and self.plan is not None and plan.name == self.plan.name),
            "s_from": round(float(plan.s[0]), 4) if held else math.nan,
            "s_to": round(plan.s_end, 4) if held else math.nan,
            "s_star": round(self.s_star, 4),
            "holds_s_star": bool(held and plan.s[0] <= self.s_star <= plan.s_end),
            "same_end_as_publisher": bool(held and self.plan is not None and plan.end_index == self.plan.end_index),
        }

    def summary(self) -> dict[str, Any]:
        """First minute, last minute, peaks, the late joiner."""
        first, last = self.minutes[0], self.minutes[-1]
        out: dict[str, Any] = {"sim_minutes": len(self.minutes), "plans": self.plans,
                               "longest_plan_rows": self.longest_plan}
        for name in first.peak:
            peak = max(m.peak[name] for m in self.minutes)
            out[name] = {"first_min_mb": round(first.peak[name], 3), "last_min_mb": round(last.peak[name], 3),
                         "peak_mb": round(peak, 3), "peak_rows": max(m.rows[name] for m in self.minutes),
                         "last_over_first": round(last.peak[name] / first.peak[name], 3) if first.peak[name] else math.nan}
        c_first, c_last = float(np.median(first.cycle_s)) * 1e6, float(np.median(last.cycle_s)) * 1e6
        f_first, f_last = self.floors_us[0], self.floors_us[-1]
        out["cycle_us_median"] = {"first_min": round(c_first, 1), "last_min": round(c_last, 1),
                                  "last_over_first": round(c_last / c_first, 3),
                                  "floor_first_min": round(f_first, 1), "floor_last_min": round(f_last, 1),
                                  "floor_last_over_first": round(f_last / f_first, 3)}
        out["late_joiner"] = self.late_joiner()
        return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm bench-memory``."""
    parser.add_argument("--hours", type=float, default=8.0, help="sim time to drive [h] (default 8)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the seeded_human profile")
    parser.add_argument("--method", default="perceptive", help="control method (default perceptive)")
    parser.add_argument("--keep-all", action="store_true", help="release nothing (before plan windows)")
    parser.add_argument("--json", action="store_true", help="print only the JSON object")
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")


def run(args: argparse.Namespace) -> int:
    """``mm bench-memory``: prints the figures; 0 unless the arguments are bad."""
    from mm_bringup.inprocess import run_loop

    if not (math.isfinite(args.hours) and args.hours * 60.0 > 1.0):
        print(f"mm bench-memory: --hours {args.hours} must cover more than a minute", file=sys.stderr)
        return 2
    scenario = shift_scenario(args.hours, args.seed)
    model = WholeBodyModel()
    window = KEEP_ALL if args.keep_all else PlanWindow()
    probe = MemoryProbe(model, window)
    backend = MockBackend(scenario.sim_config())
    rss_start = _rss_mb()
    started = time.perf_counter()

    checkpoints = [0]

    def progress(t: float, duration: float) -> None:
        del duration
        if int((t + 1e-6) // 1800.0) == checkpoints[0] or len(probe.minutes) < 2:
            return
        checkpoints[0] = int((t + 1e-6) // 1800.0)
        # a checkpoint every half hour of sim time: a run stopped early still says what it saw
        figures = probe.summary()
        holders = ("cycles_plan", "subscriber_plan", "publisher_history")
        line = {"sim_h": round(t / 3600.0, 2), "wall_s": round(time.perf_counter() - started), "rss_mb": round(_rss_mb(), 1),
                **{f"{k}_mb_first_last": (figures[k]["first_min_mb"], figures[k]["last_min_mb"]) for k in holders},
                "cycle_us_first_last": (figures["cycle_us_median"]["first_min"], figures["cycle_us_median"]["last_min"]),
                "floor_us_first_last": (figures["cycle_us_median"]["floor_first_min"],
                                        figures["cycle_us_median"]["floor_last_min"])}
        print(f"[bench-memory] {json.dumps(line)}", file=sys.stderr, flush=True)

    run_loop(scenario, args.method, backend, model, probe, progress=progress, events=scenario.event_schedule(),
             window=window)
    summary = {"hours_sim": args.hours, "seed": args.seed, "method": args.method, "keep_all": bool(args.keep_all),
               "wall_s": round(time.perf_counter() - started, 1), **probe.summary(),
               "process_rss_mb": {"start": round(rss_start, 1), "end": round(_rss_mb(), 1),
                                  "max": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)}}
    text = json.dumps(summary, indent=None if args.json else 2)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="mm bench-memory", description=__doc__.splitlines()[0])
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
