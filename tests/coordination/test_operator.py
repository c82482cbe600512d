"""Operator stop events from the teleop's active flag: stop on letting go or silence, start when back."""

from __future__ import annotations

import math

import pytest

from mm_coordination.operator import OperatorWatch


def _events(watch: OperatorWatch, flags: dict[float, bool], until: float, dt: float = 0.02) -> list[tuple[float, str]]:
    """Step every dt up to ``until``, feeding the flag scheduled at each time (if any)."""
    out = []
    for k in range(int(round(until / dt)) + 1):
        t = round(k * dt, 6)
        if t in flags:
            watch.on_flag(flags[t], t)
        event = watch.step(t)
        if event:
            out.append((t, event))
    return out


def test_no_flag_no_events() -> None:
    watch = OperatorWatch(0.3)
    assert [watch.step(t) for t in (0.0, 1.0, 10.0)] == [None, None, None]
    assert not watch.active(1.0)


def test_the_first_press_is_no_start_and_a_release_is_a_stop() -> None:
    watch = OperatorWatch(0.3)
    flags = {round(0.02 * k, 6): k >= 10 for k in range(0, 60)}  # inactive (no input yet), then active
    flags.update({round(0.02 * k, 6): False for k in range(60, 80)})  # deadman released
    flags.update({round(0.02 * k, 6): True for k in range(80, 100)})  # pressed again
    assert _events(watch, flags, 2.0) == [(1.2, "stop"), (1.6, "start")]
    assert watch.stops == 1


def test_silence_is_a_stop_after_the_timeout() -> None:
    watch = OperatorWatch(0.31)  # not a multiple of the step: no float tie
    flags = {round(0.02 * k, 6): True for k in range(0, 50)}  # last flag at 0.98 s, then nothing
    events = _events(watch, flags, 3.0)
    assert events == [(1.3, "stop")]  # the first step with the flag older than 0.31 s
    assert not watch.active(2.0)


def test_a_restarted_teleop_says_inactive_then_active() -> None:
    watch = OperatorWatch(0.31)
    flags = {round(0.02 * k, 6): True for k in range(0, 25)}  # until 0.48 s, then the teleop dies
    flags.update({round(0.02 * k, 6): False for k in range(100, 110)})  # restarted: no input yet
    flags.update({round(0.02 * k, 6): True for k in range(110, 130)})
    assert _events(watch, flags, 2.6) == [(0.8, "stop"), (2.2, "start")]


@pytest.mark.parametrize("timeout", [0.0, -1.0, math.nan, math.inf])
def test_bad_timeout(timeout: float) -> None:
    with pytest.raises(ValueError):
        OperatorWatch(timeout)


def test_a_stall_of_the_watcher_is_no_silence_of_the_teleop() -> None:
    # The caller stepped every 20 ms, then stalled 0.6 s (flags meanwhile queued for it): the step
    # after the stall counts only awake_gap_s of it, and the queued flags then arrive fresh.
    watch = OperatorWatch(0.25)
    flags = {round(0.02 * k, 6): True for k in range(0, 51)}  # flags until 1.0 s
    assert _events(watch, flags, 1.0) == []
    assert watch.step(1.6) is None  # woke up 0.6 s later: 0.125 s counted, the flag still fresh
    assert watch.age_s(1.6) == pytest.approx(0.125)
    watch.on_flag(True, 1.6)  # the queued flags
    assert watch.step(1.62) is None and watch.stops == 0


def test_silence_while_the_watcher_steps_regularly_is_a_stop_within_the_timeout() -> None:
    # a cut network link: the teleop's flags stop while motion_plan keeps stepping at 50 Hz
    watch = OperatorWatch(0.25)
    flags = {round(0.02 * k, 6): True for k in range(0, 51)}  # last flag at 1.0 s
    assert _events(watch, flags, 2.0) == [(1.26, "stop")]  # the first step with the flag 0.25 s old
    # a later stall does not bring it back, and the teleop's return is a start
    assert watch.step(3.0) is None and not watch.active(3.0)
    watch.on_flag(True, 3.01)
    assert watch.step(3.02) == "start"


def test_a_stall_longer_than_the_timeout_still_stops_once_the_silence_is_heard() -> None:
    # the teleop died during the caller's stall: the stop comes timeout_s of awake steps later
    watch = OperatorWatch(0.25)
    watch.on_flag(True, 0.0)
    assert watch.step(0.0) is None
    assert watch.step(5.0) is None  # the stall: 0.125 s counted
    times = [round(5.0 + 0.02 * k, 6) for k in range(1, 20)]
    events = [(t, e) for t in times if (e := watch.step(t))]
    assert events == [(5.14, "stop")]


def test_bad_awake_gap() -> None:
    with pytest.raises(ValueError, match="awake_gap_s"):
        OperatorWatch(0.25, awake_gap_s=0.0)
