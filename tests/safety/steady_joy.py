"""A steady Joy source for graph tests: the operator's puck, from a process of its own.

The teleop reads a Joy older than 0.25 s as stale and stops the plan (docs/safety.md, operator
stop). A Joy published from the test's own spin loop stops whenever the test process stalls: on
these 2 cores such stalls reached 0.7 s (a full garbage collection while the probe held a module's
worth of messages, or the machine's load), and each one was an operator stop the test had not
asked for (a new plan, s* from 0). This process publishes at a steady wall-clock rate whatever
the test process does; the test only sets what the operator holds. ``RemoteJoy`` is the same operator as a process of
its own started with a command prefix (``ip netns exec ...``: on another host, for the two-host
test), told what is held through its stdin; each Joy is stamped with its send time (wall).
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

JOY_TOPIC = "/spacenav/joy"
N_AXES = 6
N_BUTTONS = 2
# Shared state layout: [on, buttons..., axes...] (on = 0: publish nothing, the publisher is silent).
_STATE_LEN = 1 + N_BUTTONS + N_AXES


def _publish_joy(state: Any, stats: Any, stop: Any, period_s: float) -> None:
    """Child process body: publish the held Joy every ``period_s`` [s] of wall time until ``stop``."""
    import rclpy
    from sensor_msgs.msg import Joy

    rclpy.init(args=[])
    node = rclpy.create_node("steady_joy", start_parameter_services=False)
    pub = node.create_publisher(Joy, JOY_TOPIC, 10)
    next_t = time.monotonic()
    last_sent: float | None = None
    parent = os.getppid()
    try:
        # A test process killed from outside (a timeout) never sets ``stop``: stop with it, or a
        # second Joy publisher outlives the run on the domain.
        while not stop.is_set() and os.getppid() == parent:
            with state.get_lock():
                values = list(state[:])
            if values[0] != 0.0:
                buttons = [int(b) for b in values[1:1 + N_BUTTONS]]
                msg = Joy(axes=[float(a) for a in values[1 + N_BUTTONS:]], buttons=buttons)
                sent_ns = time.time_ns()  # the send time (wall), for tests; the teleop never reads stamps
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sent_ns, 1_000_000_000)
                pub.publish(msg)
                now = time.monotonic()
                with stats.get_lock():
                    stats[0] += 1
                    if last_sent is not None:
                        stats[1] = max(stats[1], now - last_sent)
                last_sent = now
            else:
                last_sent = None
            next_t += period_s
            delay = next_t - time.monotonic()
            if delay < -period_s:  # fell behind (the machine stalled us): no burst to catch up
                next_t = time.monotonic()
                delay = 0.0
            stop.wait(max(delay, 0.0))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _held(axes: Sequence[float] | None, buttons: Sequence[int] | None, current: list[int]
          ) -> tuple[list[float] | None, list[int]]:
    """What ``set(axes, buttons)`` holds: (axes or None, buttons; ``current`` when None).

    Raises:
        ValueError: not N_AXES axes or N_BUTTONS buttons.
    """
    if buttons is not None and len(buttons) != N_BUTTONS:
        raise ValueError(f"need {N_BUTTONS} buttons, got {len(buttons)}")
    if axes is not None and len(axes) != N_AXES:
        raise ValueError(f"need {N_AXES} axes, got {len(axes)}")
    held = current if buttons is None else [int(b) for b in buttons]
    return (None if axes is None else [float(a) for a in axes]), held


class SteadyJoy:
    """The operator: a Joy with ``axes`` and ``buttons`` at ``rate_hz`` from a child process.

    ``set(None)`` silences the publisher (the publisher's process died, as far as the teleop can
    tell); ``set(axes, buttons)`` changes what is held from the next message on (within one period).
    """

    def __init__(self, rate_hz: float = 50.0) -> None:
        ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no fork of a ROS process
        self._state = ctx.Array("d", _STATE_LEN)
        self._stats = ctx.Array("d", 2)  # published count, largest gap between two messages [s]
        self._stop = ctx.Event()
        self._proc = ctx.Process(target=_publish_joy, args=(self._state, self._stats, self._stop, 1.0 / rate_hz),
                                 name="steady_joy", daemon=True)
        self._proc.start()
        self.axes: list[float] | None = None
        self.buttons: list[int] = [0] * N_BUTTONS

    def set(self, axes: Sequence[float] | None, buttons: Sequence[int] | None = None) -> None:
        """Hold ``axes`` (Joy units; NaN/inf are sent as they are) with ``buttons``, or nothing."""
        self.axes, self.buttons = _held(axes, buttons, self.buttons)
        with self._state.get_lock():
            self._state[1:1 + N_BUTTONS] = [float(b) for b in self.buttons]
            if self.axes is not None:
                self._state[1 + N_BUTTONS:] = self.axes
            self._state[0] = 0.0 if self.axes is None else 1.0

    @property
    def published(self) -> int:
        """Messages published so far."""
        return int(self._stats[0])

    @property
    def max_gap_s(self) -> float:
        """The largest wall-time gap between two consecutive messages so far [s] (0 before two)."""
        return float(self._stats[1])

    def alive(self) -> bool:
        return self._proc.is_alive()

    def close(self) -> None:
        """Stop publishing and end the process (SIGKILL after 5 s)."""
        self._stop.set()
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)



def _serve_stdin(rate_hz: float) -> None:
    """``python -m tests.safety.steady_joy``: publish what stdin says is held until it closes.

    Each line is ``off`` (silence) or ``on B0 B1 A0 .. A5`` (buttons, then axes in Joy units).
    """
    state = multiprocessing.Array("d", _STATE_LEN)
    stats = multiprocessing.Array("d", 2)
    stop = threading.Event()

    def read() -> None:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            with state.get_lock():
                if words[0] == "on" and len(words) == _STATE_LEN:
                    state[1:] = [float(w) for w in words[1:]]
                    state[0] = 1.0
                else:
                    state[0] = 0.0
        stop.set()

    threading.Thread(target=read, name="steady_joy_stdin", daemon=True).start()
    _publish_joy(state, stats, stop, 1.0 / rate_hz)


class RemoteJoy:
    """SteadyJoy's operator as a process started with ``prefix`` (e.g. ``ip netns exec NS env ...``,
    another host as far as DDS can tell), told what is held through its stdin; the same ``set``."""

    def __init__(self, prefix: Sequence[str], rate_hz: float = 50.0, log: Any = None) -> None:
        command = [*prefix, sys.executable, "-m", "tests.safety.steady_joy", "--rate", str(rate_hz)]
        self._proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT,
                                      text=True, cwd=Path(__file__).resolve().parents[2])
        self.axes: list[float] | None = None
        self.buttons: list[int] = [0] * N_BUTTONS

    def set(self, axes: Sequence[float] | None, buttons: Sequence[int] | None = None) -> None:
        """Hold ``axes`` with ``buttons``, or nothing (as :meth:`SteadyJoy.set`)."""
        self.axes, self.buttons = _held(axes, buttons, self.buttons)
        words = "off" if self.axes is None else " ".join(["on", *map(str, self.buttons), *map(repr, self.axes)])
        assert self._proc.stdin is not None
        self._proc.stdin.write(words + "\n")
        self._proc.stdin.flush()

    def alive(self) -> bool:
        return self._proc.poll() is None

    def close(self) -> None:
        """Close its stdin (it stops publishing and exits); SIGKILL after 5 s."""
        try:
            if self._proc.stdin is not None:
                self._proc.stdin.close()
        except OSError:
            pass
        try:
            self._proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(5.0)


if __name__ == "__main__":
    import argparse

    _parser = argparse.ArgumentParser(description=_serve_stdin.__doc__.splitlines()[0])
    _parser.add_argument("--rate", type=float, default=50.0, help="publication rate [Hz]")
    _serve_stdin(_parser.parse_args().rate)
