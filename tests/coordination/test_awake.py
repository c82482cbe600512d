"""AwakeClock: a gap between ticks counts as awake up to awake_gap_s, the rest as asleep."""

from __future__ import annotations

import math

import pytest

from mm_coordination.awake import AwakeClock


def test_regular_ticks_are_awake_and_a_stall_is_asleep_beyond_the_gap() -> None:
    clock = AwakeClock(0.2)
    for k in range(101):  # 1 s of ticks at 100 Hz
        clock.tick(0.01 * k)
    assert clock.awake_s(1.0) == pytest.approx(1.0) and clock.asleep_between(-math.inf, 1.0) == 0.0
    clock.tick(2.5)  # 1.5 s without a tick: 0.2 s of it awake, asleep from 1.2 s to 2.5 s
    assert clock.awake_s(2.5) == pytest.approx(1.2)
    assert clock.asleep_between(0.0, 3.0) == pytest.approx(1.3)


def test_asleep_time_is_taken_within_the_interval_asked() -> None:
    """A message received at 0.99 s, just before the stall, and one received at 2.5 s: the sleep
    lies between them, whichever callbacks ran after the stall."""
    clock = AwakeClock(0.2)
    clock.tick(1.0)
    clock.tick(2.5)
    assert clock.asleep_between(0.9, 0.99) == 0.0
    assert clock.asleep_between(0.99, 2.5) == pytest.approx(1.3)
    assert clock.asleep_between(2.0, 3.0) == pytest.approx(0.5)


def test_the_awake_time_since_the_last_tick_is_counted_without_committing_it() -> None:
    clock = AwakeClock(0.5)
    assert clock.awake_s(10.0) == 0.0  # before the first tick
    clock.tick(1.0)
    assert clock.awake_s(1.3) == pytest.approx(0.3) and clock.awake_s(3.0) == pytest.approx(0.5)
    clock.tick(1.2)
    assert clock.awake_s(1.2) == pytest.approx(0.2)


def test_a_tick_earlier_than_the_last_counts_nothing() -> None:
    clock = AwakeClock(0.5)
    clock.tick(2.0)
    clock.tick(1.0)  # a callback that ran on a lagging clock
    assert clock.awake_s(2.0) == 0.0 and clock.asleep_between(0.0, 3.0) == 0.0
    assert clock.awake_s(2.1) == pytest.approx(0.1)


@pytest.mark.parametrize("gap", [0.0, -1.0, float("nan"), float("inf")])
def test_the_gap_must_be_finite_and_positive(gap: float) -> None:
    with pytest.raises(ValueError, match="awake_gap_s"):
        AwakeClock(gap)
