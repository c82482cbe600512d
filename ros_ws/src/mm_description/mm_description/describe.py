"""``ros2 run mm_description describe``: print where the description is and the numbers read from it."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from mm_description.resources import robot_params, urdf_path


def main(argv: list[str] | None = None) -> int:
    """Print the URDF path, the URDF itself, or the robot parameters as JSON."""
    parser = argparse.ArgumentParser(prog="describe", description=__doc__)
    parser.add_argument("--urdf", action="store_true", help="print the URDF text instead")
    parser.add_argument("--path", action="store_true", help="print only the URDF path")
    args = parser.parse_args(argv if argv is not None else sys.argv[1:])
    if args.path:
        print(urdf_path())
    elif args.urdf:
        print(urdf_path().read_text(encoding="utf-8"), end="")
    else:
        params = dataclasses.asdict(robot_params())
        print(json.dumps(params, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
