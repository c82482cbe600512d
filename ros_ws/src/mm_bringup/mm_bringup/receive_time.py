"""Log times that do not depend on when the recorder gets round to a message.

A recorder that stamps a message with its clock when the callback runs stamps late whenever it
falls behind (a loaded machine, a graph starting up): on sim time worse still, since rclpy's
clock keeps only the newest ``/clock`` while older messages wait in their queues, so a backlog
of 1 s became a log time 1 s after the message's own header stamp. DDS gives every sample the
wall time it was received; on wall time that is the log time. On sim time, the ``/clock``
samples pair wall receive times with sim times, and a message's log time is the sim time of
the newest ``/clock`` received before it (:class:`SimTimeAt`).
"""

from __future__ import annotations

from bisect import bisect_right

__all__ = ["SimTimeAt"]


class SimTimeAt:
    """Sim time [ns] as of a wall receive time [ns], from the ``/clock`` samples received so far.

    Args:
        keep: Pairs kept (the newest); a message received before the oldest kept pair gets that
            pair's sim time. 65536 pairs are minutes of a 200 Hz clock, far more than any backlog
            a recorder queue (1000 messages deep) can hold.
    """

    def __init__(self, keep: int = 65536) -> None:
        if keep < 1:
            raise ValueError(f"keep {keep} must be >= 1")
        self._keep = keep
        self._received: list[int] = []
        self._sim: list[int] = []

    def __len__(self) -> int:
        return len(self._received)

    @property
    def newest_received_ns(self) -> int | None:
        """Receive time of the newest ``/clock`` sample [ns, wall], or None before the first."""
        return self._received[-1] if self._received else None

    def add(self, received_ns: int, sim_ns: int) -> None:
        """One ``/clock`` sample, in the order received. A receive time before the newest one
        (the system clock stepped back) is taken as the newest: the pairs stay ordered. Sim time
        may run backwards (a simulator restarted): each pair holds from its receive time on."""
        if self._received and received_ns < self._received[-1]:
            received_ns = self._received[-1]
        self._received.append(int(received_ns))
        self._sim.append(int(sim_ns))
        if len(self._received) > 2 * self._keep:
            del self._received[:-self._keep]
            del self._sim[:-self._keep]

    def at(self, received_ns: int) -> int | None:
        """Sim time of the newest sample received at or before ``received_ns`` [ns]; the oldest
        kept one's for an earlier time; None before the first sample."""
        if not self._received:
            return None
        i = bisect_right(self._received, received_ns) - 1
        return self._sim[max(i, 0)]
