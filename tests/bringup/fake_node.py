"""A tiny node for the launcher tests (run with ``python -m fake_node``, PYTHONPATH = tests/bringup).

Parameters: ``value`` (string published on ``chatter`` at 20 Hz), ``exit_after`` [s] (0: never),
``exit_code``, ``ignore_sigint`` (a hung process, deaf to SIGINT and SIGTERM), ``marker`` (file written on a clean stop).
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import rclpy
import yaml
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String


def _deaf_from_the_start() -> bool:
    """``ignore_sigint`` read from the params file before the node exists: a launcher sees the node
    once it is created, and its stop must not find it still listening to SIGINT."""
    argv = sys.argv
    for i, arg in enumerate(argv[:-1]):
        if arg == "--params-file":
            for params in (yaml.safe_load(Path(argv[i + 1]).read_text(encoding="utf-8")) or {}).values():
                if (params or {}).get("ros__parameters", {}).get("ignore_sigint"):
                    return True
    return False


def main() -> int:
    rclpy.init(args=sys.argv)
    if _deaf_from_the_start():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    node = rclpy.create_node("fake_node")
    value = node.declare_parameter("value", "").value
    exit_after = node.declare_parameter("exit_after", 0.0).value
    exit_code = node.declare_parameter("exit_code", 0).value
    ignore_sigint = node.declare_parameter("ignore_sigint", False).value
    marker = node.declare_parameter("marker", "").value
    if ignore_sigint:  # a hung process: deaf to SIGINT and SIGTERM, only SIGKILL ends it
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    pub = node.create_publisher(String, "chatter", 10)
    node.create_timer(0.05, lambda: pub.publish(String(data=value)))
    start = time.monotonic()
    code = 0
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            if exit_after > 0.0 and time.monotonic() - start > exit_after:
                code = exit_code
                break
        else:
            code = 0
    except (KeyboardInterrupt, ExternalShutdownException):
        if marker:
            Path(marker).write_text("clean", encoding="utf-8")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
