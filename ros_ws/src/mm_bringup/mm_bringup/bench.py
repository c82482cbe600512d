"""``scripts/mm bench --json``: the speed benchmarks, each figure beside a floor measured in the same run.

Sections: ``core`` (controller cycle and plan generation, in-process), ``sim`` (stand-in real-time
factor, in-process) and ``graph`` (latency and missed cycles across processes over DDS).

Absolute times on a shared 2-core machine swing by half between runs, so every figure comes with
the floor it cannot go below, measured in the same run on the same machine, and their ratio:

==================  ==============================================  =================================
figure              floor                                           ratio key
==================  ==============================================  =================================
controller cycle    bare Pinocchio FK + Jacobian calls it makes      ``cycle_floor_ratio``
1e6-row plan cycle  1e3-row plan cycle (interleaved rounds)          ``ratio_1e6_1e3``
stand-in RTF        raw PyBullet stepping of the same world          ``sim_overhead_ratio``
graph latency       bare rclpy ping-pong, the same messages          ``graph_latency_ratio_p50/_p99``
==================  ==============================================  =================================

Modes (``--load``): ``idle`` (the benchmarks alone), ``loaded`` (the PyBullet stand-in and the
recorder running beside them as in a real run, :mod:`mm_bringup.bench_load`) or ``both`` (idle,
then loaded, in one run: ``{"idle": {...}, "loaded": {...}}``). Targets are printed beside the
figures for the reader; nothing here asserts on time.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from typing import Any

SECTIONS = {
    "core": "mm_bringup.bench_core",
    "sim": "mm_bringup.bench_sim",
    "graph": "mm_bringup.bench_graph",
}
MODES = ("idle", "loaded", "both")

TARGETS = {
    "cycle_us_median": "<= 100",
    "ratio_1e6_1e3": "<= 1.2",
    "plan_samples_per_s": ">= 10000",
    "sim_real_time_factor": ">= 20",
    "graph_latency_ms_p99": "<= 2",
    "graph_missed_cycles_pct": "< 0.1",
}

#: (label, figure key, floor key, ratio key) of the summary table; the ratio is figure / floor
#: except for the stand-in, whose figure is a rate (its ratio is the floor's rate / the figure's).
SUMMARY: tuple[tuple[str, str, str, str], ...] = (
    ("controller cycle median [us]", "cycle_us_median", "cycle_floor_us_median", "cycle_floor_ratio"),
    ("cycle median, 1e6-row plan [us]", "cycle_us_median_1e6", "cycle_us_median_1e3", "ratio_1e6_1e3"),
    ("stand-in real-time factor [-]", "sim_real_time_factor", "sim_floor_real_time_factor", "sim_overhead_ratio"),
    ("graph latency p50 [ms]", "graph_latency_ms_p50", "graph_floor_latency_ms_p50", "graph_latency_ratio_p50"),
    ("graph latency p99 [ms]", "graph_latency_ms_p99", "graph_floor_latency_ms_p99", "graph_latency_ratio_p99"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``mm bench`` options."""
    parser.add_argument("--json", action="store_true", help="print only the JSON object")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    parser.add_argument(
        "--only", nargs="+", choices=sorted(SECTIONS), default=sorted(SECTIONS),
        help="sections to run (default: all)",
    )
    parser.add_argument("--load", choices=MODES, default="idle",
                        help="idle: the benchmarks alone; loaded: with the stand-in and the recorder "
                             "running as in a real run; both: idle, then loaded (default: idle)")


def collect(sections: list[str], quick: bool, loaded: bool = False) -> dict[str, Any]:
    """Run the benchmark sections and merge their figures into one flat dict.

    Args:
        sections: Section names (keys of :data:`SECTIONS`), run in this order.
        quick: Fewer repetitions.
        loaded: Run them beside the stand-in and the recorder (:class:`~mm_bringup.bench_load.BenchLoad`);
            the load's CPU figures are added (``load_*``).

    Raises:
        BenchLoadError: the load did not come up or died during the benchmarks.
    """
    if not loaded:
        figures = _run_sections(sections, quick)
        figures["mode"] = "idle"
        return figures
    from mm_bringup.bench_load import BenchLoad

    with BenchLoad() as load:
        figures = _run_sections(sections, quick)
        load.check()
        figures.update(load.figures())
    figures["mode"] = "loaded"
    return figures


def _run_sections(sections: list[str], quick: bool) -> dict[str, Any]:
    """The sections in order, each module imported only when it runs (a missing one breaks only itself)."""
    figures: dict[str, Any] = {}
    for name in sections:
        started = time.perf_counter()
        module = importlib.import_module(SECTIONS[name])
        figures.update(module.run(quick=quick))
        figures[f"bench_{name}_wall_s"] = round(time.perf_counter() - started, 2)
    return figures


def summary_rows(figures: dict[str, Any]) -> list[tuple[str, Any, Any, Any]]:
    """(label, figure, floor, ratio) of each summary line whose figure was measured."""
    return [(label, figures[key], figures.get(floor), figures.get(ratio))
            for label, key, floor, ratio in SUMMARY if key in figures]


def _fmt(value: Any) -> str:
    """Three significant figures (whole numbers from 100 up): a table cell, not the record (--json is)."""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    return "" if value is None else str(value)


def _print_table(results: dict[str, dict[str, Any]]) -> None:
    """The summary (value / floor / ratio per mode), then every figure per mode."""
    modes = list(results)
    print(f"{'figure':34s} " + " ".join(f"{m + ': value / floor / ratio':>34s}" for m in modes))
    for label, key, floor, ratio in SUMMARY:
        if not any(key in r for r in results.values()):
            continue
        cells = []
        for mode in modes:
            r = results[mode]
            cells.append(f"{_fmt(r.get(key)) + ' / ' + _fmt(r.get(floor)) + ' / ' + _fmt(r.get(ratio)):>34s}")
        target = TARGETS.get(key, "")
        print(f"{label:34s} " + " ".join(cells) + (f"  target {target}" if target else ""))
    print()
    keys = [k for k in dict.fromkeys(k for r in results.values() for k in r)]
    for key in keys:
        target = TARGETS.get(key, "")
        values = " ".join(f"{_fmt(results[m].get(key)):>14s}" for m in modes)
        print(f"{key:40s} {values}  {('target ' + target) if target else ''}")


def run(args: argparse.Namespace) -> int:
    """``mm bench``: the modes asked for, printed as a table or one JSON object."""
    modes = ["idle", "loaded"] if args.load == "both" else [args.load]
    results = {mode: collect(list(args.only), args.quick, loaded=mode == "loaded") for mode in modes}
    if args.json:
        print(json.dumps(results if len(modes) > 1 else results[modes[0]]))
    else:
        _print_table(results)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="bench")
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
