"""JoinWait: a restarted estimator waits for the controller's word while news keeps coming."""

from __future__ import annotations

import pytest

from mm_coordination.join_wait import JoinWait


def test_a_silent_graph_is_waited_for_patience_s_from_the_start() -> None:
    wait = JoinWait(1.0)
    assert wait.waiting((0, None), 10.0) and wait.waiting((0, None), 10.99)
    assert not wait.waiting((0, None), 11.0)


def test_each_news_restarts_the_patience() -> None:
    """The controller is seen late, then its word, then the plan's history arrives row by row:
    the wait outlasts a fixed 1 s from the start, and ends 1 s after the last news."""
    wait = JoinWait(1.0)
    assert wait.waiting((0, None, 10), 0.0)
    assert wait.waiting((1, None, 10), 0.9)  # the controller discovered
    assert wait.waiting((1, (5.0, 0.3), 10), 1.8)  # its word
    assert wait.waiting((1, (5.0, 0.3), 40), 2.7)  # the plan's copy grows
    assert wait.waiting((1, (5.0, 0.3), 40), 3.6)
    assert not wait.waiting((1, (5.0, 0.3), 40), 3.7)


def test_negative_patience_is_refused() -> None:
    with pytest.raises(ValueError):
        JoinWait(-0.1)
