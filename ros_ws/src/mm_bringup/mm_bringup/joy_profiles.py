"""Spaceball input profiles: what an operator does with the puck, as data (no rclpy).

A profile is a function of time ``t`` [s] → ``JoySample(axes[6], buttons[2])`` in the spacenav
convention: axes = [lin x, lin y, lin z, ang x, ang y, ang z], dimensionless, a real puck reaches
≈ ±0.68-0.75; a still puck reads zeros; buttons are 0/1. Profiles have a duration; past it they
read zeros (the player then stops or keeps sending zeros, see :mod:`mm_bringup.joy_player`).

Named profiles (:func:`make_profile`):

- ``hold_still``: zeros for ``duration`` s.
- ``straight_line``: one axis at ``level`` from ``start_delay`` s for ``duration`` s, then zeros
  until ``start_delay + duration + tail``; ``ramp`` s of smooth rise and fall at both ends.
- ``seeded_human``: seeded human-like motion: smooth segments (0.4-3 s) with large changes of
  speed and direction, pauses, mostly one or two dominant axes with small cross-talk on the
  others; the same seed gives the same stream.
- ``segments``: a list of held axis levels ``[duration, ax0, ..., ax5]`` with smooth blends of
  ``ramp`` s between them (and to rest after the last): lines in any direction (z included), pure
  yaw, stop-and-go (segments of zeros) and reversals (a segment with the opposite levels).
- ``arc``: the linear deflection of constant ``level`` turning in the x-y plane at
  ``turn_rate`` rad/s from ``heading``, with the yaw axis held at ``yaw``: arcs, and circles when
  ``turn_rate * duration >= 2 pi``; world-aligned, so it needs no tool-frame teleop.

Files (:func:`load_profile_file`): CSV (header ``t,ax0,...,ax5,b0,b1``), YAML (a named profile
``{profile: NAME, ...parameters}`` or ``{samples: [{t, axes, buttons}, ...]}``) or a rosbag2
directory holding a ``/spacenav/joy`` topic. Sampled profiles hold each sample until the next
(zero-order hold, like a driver that repeats its last reading).
"""

from __future__ import annotations

import bisect
import csv
import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    "AXIS_RANGE",
    "Arc",
    "N_AXES",
    "N_BUTTONS",
    "HoldStill",
    "JoyProfile",
    "JoyProfileError",
    "JoySample",
    "SampledProfile",
    "SeededHuman",
    "Segments",
    "StraightLine",
    "load_profile_file",
    "make_profile",
    "profile_from_spec",
    "write_csv",
]

N_AXES = 6
N_BUTTONS = 2
AXIS_RANGE = 0.75  # largest |axis| a real spacenav puck reports (≈ 384/512)
CSV_HEADER = ("t", "ax0", "ax1", "ax2", "ax3", "ax4", "ax5", "b0", "b1")


class JoyProfileError(ValueError):
    """A profile's parameters or file are invalid; the message names the file or parameter."""


@dataclass(frozen=True)
class JoySample:
    """One reading of the puck.

    Attributes:
        axes: Six axis values, spacenav order, in [-AXIS_RANGE, AXIS_RANGE].
        buttons: Two buttons, 0 or 1.
    """

    axes: tuple[float, ...]
    buttons: tuple[int, ...] = (0, 0)

    def __post_init__(self) -> None:
        if len(self.axes) != N_AXES:
            raise JoyProfileError(f"a sample needs {N_AXES} axes, got {len(self.axes)}")
        if len(self.buttons) != N_BUTTONS:
            raise JoyProfileError(f"a sample needs {N_BUTTONS} buttons, got {len(self.buttons)}")
        for value in self.axes:
            if not math.isfinite(value) or abs(value) > 1.0:
                raise JoyProfileError(f"axis value {value} is not finite or outside [-1, 1]")
        for button in self.buttons:
            if button not in (0, 1):
                raise JoyProfileError(f"button value {button} is not 0 or 1")


ZERO = JoySample((0.0,) * N_AXES, (0,) * N_BUTTONS)


class JoyProfile(ABC):
    """A spaceball input stream as a function of time."""

    @property
    @abstractmethod
    def duration(self) -> float:
        """Length of the profile [s]; zeros after it."""

    @abstractmethod
    def _sample(self, t: float) -> JoySample:
        """The reading at ``0 <= t <= duration``."""

    def sample(self, t: float) -> JoySample:
        """The reading at time ``t`` [s] from the profile start (zeros outside [0, duration])."""
        if t < 0.0 or t > self.duration:
            return ZERO
        return self._sample(t)

    def iter_samples(self, rate_hz: float) -> Iterator[tuple[float, tuple[float, ...], tuple[int, ...]]]:
        """Yield ``(t, axes, buttons)`` every ``1/rate_hz`` s from 0 to ``duration`` inclusive.

        Args:
            rate_hz: Sample rate [Hz], > 0.
        """
        if not rate_hz > 0.0:
            raise JoyProfileError(f"rate_hz {rate_hz} must be > 0 Hz")
        n = int(math.floor(self.duration * rate_hz + 1e-9))
        for i in range(n + 1):
            t = i / rate_hz
            s = self.sample(t)
            yield t, s.axes, s.buttons


def _check_axis(axis: int, where: str) -> None:
    if not (isinstance(axis, int) and 0 <= axis < N_AXES):
        raise JoyProfileError(f"{where}: axis {axis!r} must be an integer in [0, {N_AXES - 1}]")


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class HoldStill(JoyProfile):
    """The puck untouched: zeros.

    Attributes:
        length_s: Duration [s].
    """

    length_s: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.length_s) and self.length_s >= 0.0):
            raise JoyProfileError(f"hold_still: duration {self.length_s} must be >= 0 s")

    @property
    def duration(self) -> float:
        return self.length_s

    def _sample(self, t: float) -> JoySample:
        return ZERO


@dataclass(frozen=True)
class StraightLine(JoyProfile):
    """One axis held at a level: a straight EE line (or a pure rotation, axes 3-5).

    Attributes:
        axis: Axis index, 0-5 (1 = lin y: world y in E1).
        level: Deflection while moving, |level| <= AXIS_RANGE.
        start_delay_s: Zeros before the motion [s].
        move_s: Time at ``level``, ramps included [s].
        ramp_s: Smooth rise and fall time at each end [s], <= move_s / 2.
        tail_s: Zeros after the motion [s].
    """

    axis: int = 1
    level: float = 0.5
    start_delay_s: float = 1.0
    move_s: float = 10.0
    ramp_s: float = 0.2
    tail_s: float = 2.0

    def __post_init__(self) -> None:
        _check_axis(self.axis, "straight_line")
        if not (math.isfinite(self.level) and abs(self.level) <= AXIS_RANGE):
            raise JoyProfileError(f"straight_line: level {self.level} outside ±{AXIS_RANGE}")
        for name in ("start_delay_s", "move_s", "ramp_s", "tail_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise JoyProfileError(f"straight_line: {name} {value} must be >= 0 s")
        if 2.0 * self.ramp_s > self.move_s:
            raise JoyProfileError(f"straight_line: ramp_s {self.ramp_s} s exceeds half of move_s {self.move_s} s")

    @property
    def duration(self) -> float:
        return self.start_delay_s + self.move_s + self.tail_s

    def _sample(self, t: float) -> JoySample:
        tau = t - self.start_delay_s
        if tau < 0.0 or tau > self.move_s:
            return ZERO
        if self.ramp_s > 0.0:
            gain = _smoothstep(tau / self.ramp_s) * _smoothstep((self.move_s - tau) / self.ramp_s)
        else:
            gain = 1.0
        axes = [0.0] * N_AXES
        axes[self.axis] = self.level * gain
        return JoySample(tuple(axes))


@dataclass(frozen=True)
class _Segment:
    start: float
    length: float
    target: tuple[float, ...]  # axis levels held in the segment
    blend: float  # time to reach target from the previous segment's target [s]


@dataclass(frozen=True)
class SeededHuman(JoyProfile):
    """Seeded human-like spaceball motion.

    The stream is a sequence of segments; each holds a target deflection reached from the previous
    one through a smoothstep blend (a hand does not jump). A segment is a pause (all zeros) with
    probability ``pause_probability``; otherwise one axis (probability 0.6) or two axes dominate,
    at random sign and level in [0.25, 1] × ``max_level``, with cross-talk of up to
    ``crosstalk`` × level on the others, plus a slow tremor. Nothing depends on the sample rate.

    Attributes:
        seed: Random seed; equal seeds give equal streams.
        length_s: Duration [s], the last 1.5 s blend to rest.
        max_level: Largest dominant deflection, <= AXIS_RANGE.
        segment_min_s: Shortest segment [s].
        segment_max_s: Longest segment [s].
        pause_probability: Probability that a segment is a pause.
        axes: Axes that may dominate (default: the three linear ones and yaw).
        crosstalk: Cross-talk on the other axes, as a fraction of the dominant level.
        tremor: Amplitude of a slow tremor added to the moving axes.
    """

    seed: int = 0
    length_s: float = 30.0
    max_level: float = 0.7
    segment_min_s: float = 0.4
    segment_max_s: float = 3.0
    pause_probability: float = 0.2
    axes: tuple[int, ...] = (0, 1, 2, 5)
    crosstalk: float = 0.08
    tremor: float = 0.02
    _segments: tuple[_Segment, ...] = field(init=False, repr=False, compare=False)
    _starts: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _phases: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", tuple(self.axes))
        if not (math.isfinite(self.length_s) and self.length_s > 0.0):
            raise JoyProfileError(f"seeded_human: duration {self.length_s} must be > 0 s")
        if not (0.0 < self.max_level <= AXIS_RANGE):
            raise JoyProfileError(f"seeded_human: max_level {self.max_level} outside (0, {AXIS_RANGE}]")
        if not (0.05 <= self.segment_min_s <= self.segment_max_s):
            raise JoyProfileError(
                f"seeded_human: need 0.05 s <= segment_min_s ({self.segment_min_s}) <= segment_max_s "
                f"({self.segment_max_s})")
        if not 0.0 <= self.pause_probability < 1.0:
            raise JoyProfileError(f"seeded_human: pause_probability {self.pause_probability} outside [0, 1)")
        if not self.axes:
            raise JoyProfileError("seeded_human: axes must name at least one axis")
        for axis in self.axes:
            _check_axis(axis, "seeded_human")
        if not 0.0 <= self.crosstalk <= 0.5 or not 0.0 <= self.tremor <= 0.1:
            raise JoyProfileError("seeded_human: crosstalk must be in [0, 0.5] and tremor in [0, 0.1]")
        rng = np.random.default_rng(self.seed)
        segments: list[_Segment] = []
        t = 0.0
        end_motion = max(self.length_s - 1.5, 0.0)  # s: the stream ends at rest
        while t < end_motion:
            length = min(float(rng.uniform(self.segment_min_s, self.segment_max_s)), end_motion - t)
            target = [0.0] * N_AXES
            if rng.random() >= self.pause_probability:
                n_dominant = 1 if (len(self.axes) == 1 or rng.random() < 0.6) else 2
                dominant = rng.choice(len(self.axes), size=n_dominant, replace=False)
                level = self.max_level * float(rng.uniform(0.25, 1.0))
                for k in dominant:
                    target[self.axes[int(k)]] = level * float(rng.choice((-1.0, 1.0))) * float(rng.uniform(0.6, 1.0))
                for axis in range(N_AXES):
                    if target[axis] == 0.0:
                        target[axis] = level * self.crosstalk * float(rng.uniform(-1.0, 1.0))
            blend = min(length, float(rng.uniform(0.25, 0.7)))  # s: a hand needs time to turn
            segments.append(_Segment(t, length, tuple(target), blend))
            t += length
        segments.append(_Segment(t, self.length_s - t, (0.0,) * N_AXES, min(1.0, self.length_s - t)))
        object.__setattr__(self, "_segments", tuple(segments))
        object.__setattr__(self, "_starts", tuple(s.start for s in segments))
        object.__setattr__(self, "_phases", tuple(float(p) for p in rng.uniform(0.0, 2.0 * math.pi, N_AXES)))

    @property
    def duration(self) -> float:
        return self.length_s

    def _sample(self, t: float) -> JoySample:
        i = max(bisect.bisect_right(self._starts, t) - 1, 0)
        seg = self._segments[i]
        previous = self._segments[i - 1].target if i > 0 else (0.0,) * N_AXES
        w = _smoothstep((t - seg.start) / seg.blend) if seg.blend > 0.0 else 1.0
        axes = []
        for k in range(N_AXES):
            value = previous[k] + w * (seg.target[k] - previous[k])
            if value != 0.0 and self.tremor > 0.0:
                value += self.tremor * abs(value) / self.max_level * math.sin(2.0 * math.pi * 0.9 * t + self._phases[k])
            axes.append(min(max(value, -AXIS_RANGE), AXIS_RANGE))
        return JoySample(tuple(axes))


@dataclass(frozen=True)
class Segments(JoyProfile):
    """Held axis levels, blended smoothly: the general scripted operator.

    Segment ``i`` holds ``levels_i`` for ``duration_i`` s, reached from the previous segment's
    levels (zeros before the first) by a smoothstep blend of ``ramp_s`` (at most the segment's
    duration); after the last segment the levels blend back to zeros over ``ramp_s`` and the
    puck stays still for ``tail_s``. A segment of zeros is a pause; a segment with the opposite
    levels of the previous one is a reversal.

    Attributes:
        segments: ``((duration_s, a0, ..., a5), ...)``: seconds, then six axis levels, each
            ``|level| <= AXIS_RANGE`` (spacenav order: lin x, y, z, ang x, y, z).
        ramp_s: Blend time between levels [s].
        start_delay_s: Zeros before the first segment [s].
        tail_s: Zeros after the final blend to rest [s].
    """

    segments: tuple[tuple[float, ...], ...] = ((5.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0),)
    ramp_s: float = 0.3
    start_delay_s: float = 1.0
    tail_s: float = 1.0
    _starts: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rows = []
        for i, row in enumerate(self.segments):
            try:
                values = tuple(float(v) for v in row)
            except (TypeError, ValueError) as error:
                raise JoyProfileError(f"segments: segment {i} must be [duration, 6 axis levels]: {error}") from error
            if len(values) != 1 + N_AXES:
                raise JoyProfileError(f"segments: segment {i} needs 1 + {N_AXES} numbers "
                                      f"[duration, ax0..ax5], got {len(values)}")
            if not (math.isfinite(values[0]) and values[0] > 0.0):
                raise JoyProfileError(f"segments: segment {i} duration {values[0]} must be > 0 s")
            for level in values[1:]:
                if not (math.isfinite(level) and abs(level) <= AXIS_RANGE):
                    raise JoyProfileError(f"segments: segment {i} level {level} outside ±{AXIS_RANGE}")
            rows.append(values)
        if not rows:
            raise JoyProfileError("segments: need at least one segment")
        object.__setattr__(self, "segments", tuple(rows))
        for name in ("ramp_s", "start_delay_s", "tail_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise JoyProfileError(f"segments: {name} {value} must be >= 0 s")
        starts, t = [], self.start_delay_s
        for row in rows:
            starts.append(t)
            t += row[0]
        object.__setattr__(self, "_starts", tuple(starts))

    @property
    def motion_end_s(self) -> float:
        """End of the last segment [s]; the blend to rest follows."""
        return self._starts[-1] + self.segments[-1][0]

    @property
    def duration(self) -> float:
        return self.motion_end_s + self.ramp_s + self.tail_s

    def _blend(self, previous: tuple[float, ...], target: tuple[float, ...], tau: float, ramp: float) -> JoySample:
        w = _smoothstep(tau / ramp) if ramp > 0.0 else 1.0
        return JoySample(tuple(a + w * (b - a) for a, b in zip(previous, target)))

    def _sample(self, t: float) -> JoySample:
        if t < self._starts[0]:
            return ZERO
        zeros = (0.0,) * N_AXES
        if t >= self.motion_end_s:
            return self._blend(self.segments[-1][1:], zeros, t - self.motion_end_s, self.ramp_s)
        i = bisect.bisect_right(self._starts, t) - 1
        previous = self.segments[i - 1][1:] if i > 0 else zeros
        ramp = min(self.ramp_s, self.segments[i][0])
        return self._blend(previous, self.segments[i][1:], t - self._starts[i], ramp)


@dataclass(frozen=True)
class Arc(JoyProfile):
    """A turning linear deflection: the EE draws an arc (a circle when it turns far enough).

    The linear axes read ``level * (cos phi, sin phi, 0)`` with ``phi = heading + turn_rate * tau``
    (tau: time since the motion began) and the yaw axis reads ``yaw``, all scaled by smooth ramps
    of ``ramp_s`` at both ends. World-aligned (the teleop's ``odom`` frame): the teleop's per-axis
    deadband flattens the circle slightly where a component crosses zero.

    Attributes:
        level: Linear deflection magnitude, ``0 < level <= AXIS_RANGE``.
        heading_rad: Initial direction of motion in the x-y plane [rad].
        turn_rate_radps: Rate at which the direction turns [rad/s] (sign: sense of rotation).
        yaw: Yaw axis level held during the motion, ``|yaw| <= AXIS_RANGE``.
        start_delay_s: Zeros before the motion [s].
        move_s: Motion time, ramps included [s].
        ramp_s: Smooth rise and fall time at each end [s], <= move_s / 2.
        tail_s: Zeros after the motion [s].
    """

    level: float = 0.6
    heading_rad: float = 0.0
    turn_rate_radps: float = 0.4
    yaw: float = 0.0
    start_delay_s: float = 1.0
    move_s: float = 10.0
    ramp_s: float = 0.5
    tail_s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.level) and 0.0 < self.level <= AXIS_RANGE):
            raise JoyProfileError(f"arc: level {self.level} outside (0, {AXIS_RANGE}]")
        if not (math.isfinite(self.yaw) and abs(self.yaw) <= AXIS_RANGE):
            raise JoyProfileError(f"arc: yaw {self.yaw} outside ±{AXIS_RANGE}")
        for name in ("heading_rad", "turn_rate_radps"):
            if not math.isfinite(getattr(self, name)):
                raise JoyProfileError(f"arc: {name} must be finite")
        for name in ("start_delay_s", "move_s", "ramp_s", "tail_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise JoyProfileError(f"arc: {name} {value} must be >= 0 s")
        if 2.0 * self.ramp_s > self.move_s:
            raise JoyProfileError(f"arc: ramp_s {self.ramp_s} s exceeds half of move_s {self.move_s} s")

    @property
    def duration(self) -> float:
        return self.start_delay_s + self.move_s + self.tail_s

    def _sample(self, t: float) -> JoySample:
        tau = t - self.start_delay_s
        if tau < 0.0 or tau > self.move_s:
            return ZERO
        if self.ramp_s > 0.0:
            gain = _smoothstep(tau / self.ramp_s) * _smoothstep((self.move_s - tau) / self.ramp_s)
        else:
            gain = 1.0
        phi = self.heading_rad + self.turn_rate_radps * tau
        linear = gain * self.level
        return JoySample((linear * math.cos(phi), linear * math.sin(phi), 0.0, 0.0, 0.0, gain * self.yaw))


@dataclass(frozen=True)
class SampledProfile(JoyProfile):
    """Recorded or tabulated samples, held until the next (zero-order hold).

    Attributes:
        times: Sample times [s], strictly increasing, the first >= 0.
        samples: One reading per time.
        source: Where the samples came from (for messages).
    """

    times: tuple[float, ...]
    samples: tuple[JoySample, ...]
    source: str = "<samples>"

    def __post_init__(self) -> None:
        object.__setattr__(self, "times", tuple(float(t) for t in self.times))
        object.__setattr__(self, "samples", tuple(self.samples))
        if not self.times:
            raise JoyProfileError(f"{self.source}: no samples")
        if len(self.times) != len(self.samples):
            raise JoyProfileError(f"{self.source}: {len(self.times)} times but {len(self.samples)} samples")
        if self.times[0] < 0.0 or not all(math.isfinite(t) for t in self.times):
            raise JoyProfileError(f"{self.source}: sample times must be finite and >= 0 s")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise JoyProfileError(f"{self.source}: sample times must increase strictly")

    @property
    def duration(self) -> float:
        return self.times[-1]

    def _sample(self, t: float) -> JoySample:
        i = bisect.bisect_right(self.times, t) - 1
        return ZERO if i < 0 else self.samples[i]


_NAMED: dict[str, tuple[type[JoyProfile], dict[str, str]]] = {
    # name -> (class, {YAML parameter name: field name})
    "hold_still": (HoldStill, {"duration": "length_s"}),
    "straight_line": (StraightLine, {"axis": "axis", "level": "level", "start_delay": "start_delay_s",
                                     "duration": "move_s", "ramp": "ramp_s", "tail": "tail_s"}),
    "seeded_human": (SeededHuman, {"seed": "seed", "duration": "length_s", "max_level": "max_level",
                                   "segment_min": "segment_min_s", "segment_max": "segment_max_s",
                                   "pause_probability": "pause_probability", "axes": "axes",
                                   "crosstalk": "crosstalk", "tremor": "tremor"}),
    "segments": (Segments, {"segments": "segments", "ramp": "ramp_s", "start_delay": "start_delay_s",
                            "tail": "tail_s"}),
    "arc": (Arc, {"level": "level", "heading": "heading_rad", "turn_rate": "turn_rate_radps", "yaw": "yaw",
                  "start_delay": "start_delay_s", "duration": "move_s", "ramp": "ramp_s", "tail": "tail_s"}),
}


def make_profile(name: str, **params: Any) -> JoyProfile:
    """Build a named profile from its parameters (times in s).

    ``straight_line(axis, level, start_delay, duration, ramp, tail)``, ``hold_still(duration)``,
    ``seeded_human(seed, duration, max_level, segment_min, segment_max, pause_probability, axes,
    crosstalk, tremor)``, ``segments(segments, ramp, start_delay, tail)`` (segments: a list of
    ``[duration, ax0, ..., ax5]``), ``arc(level, heading, turn_rate, yaw, start_delay, duration,
    ramp, tail)`` (heading [rad], turn_rate [rad/s]).

    Raises:
        JoyProfileError: unknown name or parameter, or an invalid value.
    """
    if name not in _NAMED:
        raise JoyProfileError(f"unknown joy profile {name!r}; known: {', '.join(sorted(_NAMED))}")
    cls, names = _NAMED[name]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise JoyProfileError(f"{name}: unknown parameter(s) {unknown}; known: {sorted(names)}")
    kwargs = {names[k]: (tuple(v) if isinstance(v, list) else v) for k, v in params.items()}
    try:
        return cls(**kwargs)
    except TypeError as error:
        raise JoyProfileError(f"{name}: {error}") from error


def profile_from_spec(spec: Mapping[str, Any], base_dir: Path | None = None, where: str = "<spec>") -> JoyProfile:
    """A profile from a mapping, as found in scenario files.

    Either ``{profile: NAME, <parameters>}``, ``{file: PATH}`` (relative to ``base_dir``) or
    ``{samples: [{t, axes, buttons}, ...]}``.

    Raises:
        JoyProfileError: the mapping is none of these.
    """
    if not isinstance(spec, Mapping):
        raise JoyProfileError(f"{where}: a joy profile must be a mapping, got {type(spec).__name__}")
    keys = {"profile", "file", "samples"} & set(spec)
    if len(keys) != 1:
        raise JoyProfileError(f"{where}: give exactly one of 'profile', 'file' or 'samples'")
    if "profile" in spec:
        params = {k: v for k, v in spec.items() if k != "profile"}
        try:
            return make_profile(str(spec["profile"]), **params)
        except JoyProfileError as error:
            raise JoyProfileError(f"{where}: {error}") from error
    if "file" in spec:
        path = Path(spec["file"])
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return load_profile_file(path)
    return _samples_from_list(spec["samples"], where)


def _samples_from_list(rows: Any, where: str) -> SampledProfile:
    if not isinstance(rows, list) or not rows:
        raise JoyProfileError(f"{where}: 'samples' must be a non-empty list")
    times, samples = [], []
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping) or "t" not in row or "axes" not in row:
            raise JoyProfileError(f"{where}: samples[{i}] needs 't' and 'axes'")
        try:
            times.append(float(row["t"]))
            samples.append(JoySample(tuple(float(a) for a in row["axes"]),
                                     tuple(int(b) for b in row.get("buttons", (0, 0)))))
        except (TypeError, ValueError) as error:
            raise JoyProfileError(f"{where}: samples[{i}]: {error}") from error
    return SampledProfile(tuple(times), tuple(samples), where)


def write_csv(profile: JoyProfile, path: Path | str, rate_hz: float = 50.0) -> Path:
    """Write ``profile`` sampled at ``rate_hz`` [Hz] as CSV (``t,ax0..ax5,b0,b1``)."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as stream:
        out = csv.writer(stream)
        out.writerow(CSV_HEADER)
        for t, axes, buttons in profile.iter_samples(rate_hz):
            out.writerow([repr(round(t, 9))] + [repr(a) for a in axes] + [str(b) for b in buttons])
    return path


def _load_csv(path: Path) -> SampledProfile:
    times, samples = [], []
    with path.open(newline="", encoding="utf-8") as stream:
        rows = csv.reader(stream)
        header = next(rows, None)
        if header is None or tuple(h.strip() for h in header) != CSV_HEADER:
            raise JoyProfileError(f"{path}: CSV header must be {','.join(CSV_HEADER)}, got {header}")
        for line, row in enumerate(rows, start=2):
            if not row:
                continue
            if len(row) != len(CSV_HEADER):
                raise JoyProfileError(f"{path}:{line}: expected {len(CSV_HEADER)} columns, got {len(row)}")
            try:
                times.append(float(row[0]))
                samples.append(JoySample(tuple(float(v) for v in row[1:7]), tuple(int(v) for v in row[7:9])))
            except (ValueError, JoyProfileError) as error:
                raise JoyProfileError(f"{path}:{line}: {error}") from error
    try:
        return SampledProfile(tuple(times), tuple(samples), str(path))
    except JoyProfileError as error:
        raise JoyProfileError(str(error)) from error


def _load_bag(path: Path, topic: str = "/spacenav/joy") -> SampledProfile:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    times, samples = [], []
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                raise JoyProfileError(f"{path}: bag has no {topic} topic")
            t0 = None
            for connection, timestamp, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                if len(msg.axes) < N_AXES:
                    continue  # an unplugged driver's empty message: no reading
                t0 = timestamp if t0 is None else t0
                t = (timestamp - t0) * 1e-9
                if times and t <= times[-1]:
                    continue
                axes = tuple(min(max(float(a), -1.0), 1.0) for a in msg.axes[:N_AXES])
                buttons = tuple(1 if b else 0 for b in (list(msg.buttons[:N_BUTTONS]) + [0, 0])[:N_BUTTONS])
                times.append(t)
                samples.append(JoySample(axes, buttons))
    except JoyProfileError:
        raise
    except Exception as error:  # noqa: BLE001 - rosbags raises several types; translate at the boundary
        raise JoyProfileError(f"{path}: cannot read the bag: {error}") from error
    return SampledProfile(tuple(times), tuple(samples), str(path))


def load_profile_file(path: Path | str) -> JoyProfile:
    """Load a profile from a CSV, YAML or rosbag2 directory.

    Raises:
        JoyProfileError: missing or malformed file (the message names it).
    """
    path = Path(path)
    if path.is_dir():
        return _load_bag(path)
    if not path.is_file():
        raise JoyProfileError(f"{path}: no such joy profile file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _load_csv(path)
    if suffix in (".yaml", ".yml"):
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except yaml.YAMLError as error:
            raise JoyProfileError(f"{path}: invalid YAML: {error}") from error
        return profile_from_spec(data, base_dir=path.parent, where=str(path))
    if suffix == ".mcap":
        return _load_bag(path.parent)
    raise JoyProfileError(f"{path}: unknown joy profile format (use .csv, .yaml or a bag directory)")
