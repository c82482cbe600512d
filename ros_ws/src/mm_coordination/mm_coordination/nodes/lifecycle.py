"""What every node shares: the ``main()`` body (init, spin, clean shutdown on Ctrl-C or SIGTERM),
the reaction to its clock running backwards (the robot's stand-in restarted), and when a message
was received."""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, TypeVar

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

N = TypeVar("N", bound=Node)

# Sim time only runs backwards when its source restarted (the stand-in's /clock starts at 0 again).
BACKWARD_JUMP = Duration(nanoseconds=-1_000_000)  # 1 ms


def received_wall_ns(info: Any) -> int | None:
    """When DDS received a message [ns, system time], from the message info rclpy passes a
    two-argument callback (``received_timestamp``); None where the rmw gives none."""
    try:
        received_ns = int(info["received_timestamp"])
    except (KeyError, TypeError, ValueError):
        return None
    return received_ns if received_ns > 0 else None


def received_on_clock(node: Node, info: Any) -> float:
    """When DDS received a message, on the node's clock [s]: now less the wall time since then.

    A callback can run long after its message arrived, behind a backlog on a loaded machine; what
    the message tells about time (a silence before it) is read here. On sim time the wall age is
    taken as sim age (exact at a real-time factor of 1). Without a receive time: now.
    """
    now = node.get_clock().now().nanoseconds * 1e-9
    received_ns = received_wall_ns(info)
    if received_ns is None:
        return now
    return now - max(0.0, time.time() - received_ns * 1e-9)


def on_time_reset(node: Node, start_over: Callable[[], None]) -> JumpHandle:
    """Call ``start_over`` when the node's clock jumps backwards, after logging why.

    Under sim time a backward jump means the stand-in restarted: its world (robot pose, arm, time)
    is the initial one again, so every plan, estimate, filter and timestamp held from before
    describes another world. The node starts over from the measured state, as at start-up.
    Keep the returned handle: the callback lives as long as it does.
    """
    def after_jump(jump: TimeJump) -> None:
        node.get_logger().warning(
            f"the clock ran backwards by {-jump.delta.nanoseconds * 1e-9:.3f} s (the robot's stand-in "
            "restarted): starting over from the measured state")
        start_over()

    threshold = JumpThreshold(min_forward=None, min_backward=BACKWARD_JUMP, on_clock_change=False)
    return node.get_clock().create_jump_callback(threshold, post_callback=after_jump)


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
