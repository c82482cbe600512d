"""``scripts/mm bench --json``: the speed benchmarks, as one JSON object of measured figures.

Sections: ``core`` (controller cycle and plan generation, in-process), ``sim`` (stand-in real-time
factor, in-process) and ``graph`` (latency and missed cycles across processes over DDS). Targets
are printed beside the figures for the reader; nothing here asserts on time.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from typing import Any

SECTIONS = {
    "core": "mm_bringup.bench_core",
    "sim": "mm_bringup.bench_sim",
    "graph": "mm_bringup.bench_graph",
}

TARGETS = {
    "cycle_us_median": "<= 100",
    "cycle_ratio_1e6_1e3": "<= 1.2",
    "plan_samples_per_s": ">= 10000",
    "sim_real_time_factor": ">= 20",
    "graph_latency_ms_p99": "<= 2",
    "graph_missed_cycles_pct": "< 0.1",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print only the JSON object")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    parser.add_argument(
        "--only", nargs="+", choices=sorted(SECTIONS), default=sorted(SECTIONS),
        help="sections to run (default: all)",
    )


def collect(sections: list[str], quick: bool) -> dict[str, Any]:
    """Run the benchmark sections and merge their figures into one flat dict."""
    figures: dict[str, Any] = {}
    for name in sections:
        started = time.perf_counter()
        module = importlib.import_module(SECTIONS[name])
        figures.update(module.run(quick=quick))
        figures[f"bench_{name}_wall_s"] = round(time.perf_counter() - started, 2)
    if figures.get("cycle_us_median_1e3") and figures.get("cycle_us_median_1e6"):
        figures["cycle_ratio_1e6_1e3"] = round(
            figures["cycle_us_median_1e6"] / figures["cycle_us_median_1e3"], 3
        )
    return figures


def run(args: argparse.Namespace) -> int:
    figures = collect(list(args.only), args.quick)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            target = TARGETS.get(key, "")
            print(f"{key:32s} {value!s:>14}  {('target ' + target) if target else ''}")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="bench")
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
