"""How long a restarted estimator, joining a plan under way, waits for the controller's word.

It resumes from the last s* the controller received; that word comes once the controller is
discovered, as a latched sample, and the plan's history arrives in a burst of its own. On a
loaded machine all that takes seconds after the node's start, and a fixed wait from start-up
gave up before the word came (stress run of 2026-12-18, case 16: s* recomputed from the EE).
So the wait lasts while news keeps coming: it ends ``patience_s`` after the last change of
what the node knows (the controller seen, its word, the plan's copy still growing towards the
controller's s*), and at once when that is enough to resume.
"""

from __future__ import annotations

from collections.abc import Hashable

__all__ = ["JoinWait"]


class JoinWait:
    """Wait while news keeps coming; give up ``patience_s`` after the last news.

    Args:
        patience_s: How long to wait after the last change of ``news`` [s, node clock].
    """

    def __init__(self, patience_s: float) -> None:
        if patience_s < 0.0:
            raise ValueError(f"patience_s {patience_s} must be >= 0")
        self.patience_s = float(patience_s)
        self._news: Hashable = None
        self._t_news: float | None = None

    def waiting(self, news: Hashable, now_s: float) -> bool:
        """Whether to go on waiting at ``now_s`` [s], ``news`` being what is known now (any
        hashable summary: a change restarts the patience)."""
        if self._t_news is None or news != self._news:
            self._news, self._t_news = news, now_s
        return now_s - self._t_news < self.patience_s
