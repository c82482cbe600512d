"""The main job (``scripts/demo``): E1 and E2 with the three methods through the node graph on the
PyBullet stand-in, each recorded to a bag and scored from it, then the side-by-side report.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from mm_bringup.experiment import METHODS, run_experiment
from mm_bringup.report import render_report

SCENARIOS = ("e1_straight_line_obstacle", "e2_spaceball_arbitrary")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="demo", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (replaced)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--runner", choices=("graph", "inprocess"), default="graph")
    args = parser.parse_args(argv)
    if args.out.exists():
        shutil.rmtree(args.out)
    started = time.monotonic()
    runs = []
    total = len(args.scenarios) * len(METHODS)
    for scenario in args.scenarios:
        for method in METHODS:
            index = len(runs) + 1
            print(f"[demo {index}/{total}] {scenario} with {method} ({args.runner})", flush=True)
            run_dir = args.out / scenario / method
            run_experiment(scenario, method, run_dir, args.runner,
                           progress=lambda text: print(f"[demo {index}/{total}]   {text}", flush=True))
            runs.append(run_dir)
    report_dir = args.out / "report"
    render_report(runs, report_dir)
    print(f"[demo] done in {time.monotonic() - started:.0f} s; bags under {args.out}/<scenario>/<method>/bag")
    print(f"[demo] report: {(report_dir / 'report.md').resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
