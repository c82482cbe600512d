"""The ``mm`` command line (``scripts/mm``): one entry point for every project command.

Each sub-command lives in its own module, which exposes ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their command runs, so ``mm --help`` is fast
and one broken command never breaks the others.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "graph": ("mm_bringup.launcher", "start the node graph from a YAML graph configuration"),
    "record": ("mm_bringup.recorder", "record graph topics into a rosbag2 (MCAP) directory"),
    "recover": ("mm_bringup.recover", "rebuild a readable bag from a recording that was killed"),
    "experiment": ("mm_bringup.experiment", "run a scenario with one method, record and score it"),
    "analyze": ("mm_bringup.analysis", "recompute metrics and plots from a bag alone"),
    "compare": ("mm_bringup.report", "side-by-side report of several runs"),
    "replay": ("mm_bringup.replay", "a self-contained HTML page that replays a run's bag in 3D"),
    "campaign": ("mm_bringup.campaign", "seeded scenarios x methods in parallel: invariants, summary, failures"),
    "bench": ("mm_bringup.bench", "print the speed benchmarks as JSON"),
    "bench-shift": ("mm_bringup.bench_shift", "memory and cycle time over hours of operator input, in process"),
    "soak": ("mm_bringup.soak", "long run of the full graph with the recorder"),
    "stress-suite": ("mm_bringup.stress_suite", "the whole test suite N times on a fresh clone, failures by test"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mm", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0
    if argv[0] not in COMMANDS:
        print(f"mm: unknown command '{argv[0]}'; the commands are:", file=sys.stderr)
        parser.print_help(sys.stderr)
        return 2
    name = argv[0]
    module_name, help_text = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name == module_name:
            print(f"mm {name}: not available in this build ({module_name} is missing)", file=sys.stderr)
            return 2
        raise
    sub = argparse.ArgumentParser(prog=f"mm {name}", description=help_text)
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
