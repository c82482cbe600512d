"""Fixtures of the bringup tests: an in-test rclpy node and the interpreter of child processes."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture
def python() -> str:
    """The interpreter that runs the child processes."""
    return sys.executable


@pytest.fixture
def ros_node() -> Iterator[Any]:
    """An rclpy node in the test process, in its own context, and a spin function."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = rclpy.create_node(f"mm_test_{os.getpid()}", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin(timeout: float = 0.02) -> None:
        executor.spin_once(timeout_sec=timeout)

    node.spin = spin  # type: ignore[attr-defined]
    try:
        yield node
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
