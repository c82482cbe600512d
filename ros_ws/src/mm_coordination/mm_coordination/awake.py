"""How long a node was awake to hear its inputs: a silence it measures across its own stall is not
the sender's.

A node's inputs stop reaching its callbacks in two ways: the sender fell silent (a teleop gone, a
base driver restarting), or the node itself stalled (a busy machine, a debugger, SIGSTOP) while the
sender went on. In the second case the messages sent meanwhile are queued for the node or, past
their history depth, replaced by newer ones; either way the node sees a gap that the sender never
made. The node cannot hear during its own stall, so that time is no evidence of a silence.

The node ticks the clock from every callback it runs (timers run at a steady rate). Of a gap
between two ticks no longer than ``awake_gap_s`` all counts as awake; of a longer gap (the node
stalled) only ``awake_gap_s`` does, and the rest is asleep. So a sender silent while the node ticks
regularly is silent in full, and a stall of the node counts for at most ``awake_gap_s``. Pure
bookkeeping, times passed in by the caller (the node's clock).
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["AwakeClock"]

#: Stalls remembered for :meth:`AwakeClock.asleep_between` (a stall is rare: a few cover any silence).
STALLS_KEPT = 16


class AwakeClock:
    """Splits the time since the first tick into awake and asleep time.

    Args:
        awake_gap_s: The longest gap between two ticks counted as awake in full [s].
    """

    def __init__(self, awake_gap_s: float) -> None:
        if not (math.isfinite(awake_gap_s) and awake_gap_s > 0.0):
            raise ValueError(f"awake_gap_s must be finite and > 0, got {awake_gap_s}")
        self.awake_gap_s = float(awake_gap_s)
        self._t = -math.inf  # the latest tick [s]
        self._awake = 0.0  # awake time up to _t [s]
        # The asleep spans (begin, end) [s] of the latest stalls: a gap's part beyond awake_gap_s.
        self._stalls: deque[tuple[float, float]] = deque(maxlen=STALLS_KEPT)

    def _since_tick(self, now_s: float) -> float:
        return max(now_s - self._t, 0.0) if math.isfinite(self._t) else 0.0

    def awake_s(self, now_s: float) -> float:
        """Awake time from the first tick to ``now_s`` [s] (as if ticked at ``now_s``)."""
        return self._awake + min(self._since_tick(now_s), self.awake_gap_s)

    def asleep_between(self, t0_s: float, t1_s: float) -> float:
        """Asleep time within ``[t0_s, t1_s]`` [s], as ticked so far.

        A message's receive time may lie before a stall whose end ticked before its callback ran
        (it arrived, then the node stalled): the sleep belongs to the interval it falls in, not
        to the callbacks that happen to follow it.
        """
        return sum(max(min(end, t1_s) - max(begin, t0_s), 0.0) for begin, end in self._stalls)

    def tick(self, now_s: float) -> None:
        """The caller runs at ``now_s`` [s]: the time since the last tick is counted."""
        gap = self._since_tick(now_s)
        if gap > self.awake_gap_s:
            self._stalls.append((self._t + self.awake_gap_s, float(now_s)))
        self._awake = self.awake_s(now_s)
        self._t = max(float(now_s), self._t)
