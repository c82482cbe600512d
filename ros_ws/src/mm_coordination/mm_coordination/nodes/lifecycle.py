"""The one ``main()`` body every node shares: init, spin, clean shutdown on Ctrl-C or SIGTERM."""

from __future__ import annotations

import sys
from typing import Callable, TypeVar

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

N = TypeVar("N", bound=Node)


def spin_node(make_node: Callable[[], N], args: list[str] | None = None,
              on_exit: Callable[[N], None] | None = None) -> int:
    """Create the node, spin it until shutdown, then destroy it.

    Args:
        make_node: Builds the node (after ``rclpy.init``).
        args: Command line (default ``sys.argv``), including ``--ros-args``.
        on_exit: Called with the node before it is destroyed (e.g. to command the robot still);
            its failures are ignored, since the context may already be gone.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RCLError, RuntimeError):
        # A publish or a take racing the shutdown of the context (Ctrl-C, SIGTERM) is not an error:
        # rclpy then raises RuntimeError "Unable to convert call argument" from take_message.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            if on_exit is not None:
                try:
                    on_exit(node)
                except Exception:  # noqa: BLE001 - shutdown path
                    pass
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
