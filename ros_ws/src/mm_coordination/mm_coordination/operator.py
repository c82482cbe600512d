"""Whether the operator is commanding, as the motion plan sees it: an operator stop ends the plan.

The teleop says on every output tick whether it follows the puck (``/mm/teleop/active``). When the
operator lets go (deadman released, the Joy stream gone stale or rejected, the teleop itself gone),
the robot must stop where it is: it must not finish the plan's backlog (up to ``max_lead_s`` ahead,
more behind a blocked base), and it must never catch that backlog up later. So motion_plan ends
the plan at the robot (a new plan that has not moved: the controller ramps to exact zeros within
its acceleration limits) and, once the operator is back, begins the next plan at the robot again.
Pure bookkeeping, times passed in by the caller.
"""

from __future__ import annotations

import math
from typing import Literal

from mm_coordination.awake import AwakeClock

Event = Literal["stop", "start"]


class OperatorWatch:
    """Turns the teleop's ``active`` flag and its age into stop/start events.

    Until the first flag arrives there are no events (a graph without the teleop, fed twists by
    another node, keeps the plan as it is). A flag older than ``timeout_s`` counts as inactive.

    The age counts only time the watcher was awake to hear a flag (:class:`AwakeClock`: of a gap
    between two steps longer than ``awake_gap_s``, the caller itself stalled, only ``awake_gap_s``
    counts). So a short timeout does not turn a stall of the caller into an operator stop, while a
    silent teleop (its output gone, a network link cut) is a stop ``timeout_s`` after its last flag
    when the caller steps regularly.

    Args:
        timeout_s: An older flag means the operator is gone [s].
        awake_gap_s: The longest gap between two steps counted in full [s] (default: half the
            timeout).
    """

    def __init__(self, timeout_s: float, awake_gap_s: float | None = None) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"timeout_s must be finite and > 0, got {timeout_s}")
        self.timeout_s = timeout_s
        self._clock = AwakeClock(0.5 * timeout_s if awake_gap_s is None else awake_gap_s)
        self._flag: bool | None = None
        self._flag_awake_s = 0.0  # the clock's awake time when the latest flag came [s]
        self._active: bool | None = None  # as last reported by step()
        self.stops = 0

    def on_flag(self, active: bool, now_s: float) -> None:
        """Take one ``/mm/teleop/active`` message received at ``now_s`` [s]."""
        self._clock.tick(now_s)
        self._flag, self._flag_awake_s = bool(active), self._clock.awake_s(now_s)

    def age_s(self, now_s: float) -> float:
        """The latest flag's age at ``now_s`` [s], over the time the watcher was awake (inf before any)."""
        if self._flag is None:
            return math.inf
        return self._clock.awake_s(now_s) - self._flag_awake_s

    def active(self, now_s: float) -> bool:
        """The operator commands: the latest flag says so and is fresh."""
        return bool(self._flag) and self.age_s(now_s) <= self.timeout_s

    def step(self, now_s: float) -> Event | None:
        """``"stop"`` when the operator has just let go, ``"start"`` when back after a stop."""
        if self._flag is None:
            return None
        active = self.active(now_s)
        self._clock.tick(now_s)
        previous, self._active = self._active, active
        if previous is None or active == previous:
            return None
        if not active:
            self.stops += 1
            return "stop"
        return "start" if self.stops else None
