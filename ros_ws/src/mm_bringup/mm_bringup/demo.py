"""The main job (``scripts/demo``): E1 and E2 with the three methods through the node graph on the
PyBullet stand-in, each recorded to a bag and scored from it, a 3D replay page per run
(``replay.html``), then the side-by-side report, which links every replay.

The output directory is replaced on each run, but only one the demo made (it holds ``MARKER``):
another existing, non-empty directory is refused unless ``--force``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from mm_bringup.experiment import METHODS, run_experiment
from mm_bringup.replay import write_replay
from mm_bringup.report import render_report

SCENARIOS = ("e1_straight_line_obstacle", "e2_spaceball_arbitrary")
MARKER = ".mm-demo-output"  # written into the output directory: the demo may replace it next time


def prepare_out(out: Path, force: bool) -> bool:
    """Empty ``out`` for a new demo; False (nothing touched) if it is someone else's directory."""
    if out.exists():
        ours = (out / MARKER).is_file() or (out.is_dir() and not any(out.iterdir()))
        if not (ours or force):
            return False
        if out.is_dir():
            shutil.rmtree(out)
        else:
            out.unlink()
    out.mkdir(parents=True)
    (out / MARKER).write_text("made by scripts/demo (mm_bringup.demo); replaced by the next demo\n")
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="demo", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("out/demo"),
                        help="output directory (replaced if an earlier demo made it)")
    parser.add_argument("--force", action="store_true", help="replace --out even if the demo did not make it")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--runner", choices=("graph", "inprocess"), default="graph")
    args = parser.parse_args(argv)
    if not prepare_out(args.out, args.force):
        print(f"demo: {args.out} exists and was not made by the demo: not deleting it (choose another "
              "directory, or --force to replace it)", file=sys.stderr)
        return 2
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
            if (run_dir / "bag").is_dir():  # graph runs: a 3D replay page beside the bag
                write_replay(run_dir / "bag", run_dir)
            runs.append(run_dir)
    report_dir = args.out / "report"
    render_report(runs, report_dir)
    print(f"[demo] done in {time.monotonic() - started:.0f} s; bags under {args.out}/<scenario>/<method>/bag")
    print(f"[demo] report: {(report_dir / 'report.md').resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
