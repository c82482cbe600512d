"""The seeded scenario generator of ``mm campaign`` (pure: no rclpy, no simulator).

:func:`draw_scenarios` returns scenario mappings in the scenario-YAML format (docs/scenarios.md),
each validated by :meth:`Scenario.from_mapping`. What is drawn (docs/campaign.md):

- the operator stream, one of :data:`STREAM_KINDS`: ``human`` (``seeded_human`` with a drawn seed,
  level and pauses), ``line`` (a straight line in a drawn 3-D direction), ``yaw`` (pure yaw),
  ``arc`` (arcs and circles with yaw), ``stop_and_go`` (moves in one direction with pauses),
  ``reversal`` (a direction, then its opposite); levels up to the puck's range ``AXIS_RANGE``;
- the events, one of :data:`EVENT_KINDS`: ``none``, ``base_block``, ``arm_block``, ``both``
  (a base and an arm block, apart), ``overlapping`` (both, overlapping in time), ``long`` (one
  block of at least ``LONG_BLOCK_S``), ``friction`` (a wheel friction drop, restored later),
  ``yaw_bias`` (a differential wheel bias, removed later), at drawn times within the motion;
- the plant: base lag and dead start from ranges, the initial base yaw.

Kinds are stratified, not drawn independently: every run of 6 consecutive scenarios (from index 0)
holds each stream kind once and every run of 8 each event kind once, so any campaign of 12 or more
scenarios has them all. A base block is only drawn where the stream drives the EE within
``FORWARD_CONE_RAD`` of the base's initial heading for a second before it (the wall stands ahead
of the base: a base driving backward would never touch it), an arm block only where the EE moves
(the slab is placed across the EE's velocity); pure yaw gets neither. Whether a block did block
something in a run is judged afterwards from the run (see :mod:`mm_bringup.campaign`).

Scenario ``i`` of a seed does not depend on how many are drawn: ``draw_scenarios(s, 30)[:4] ==
draw_scenarios(s, 4)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from mm_bringup.joy_profiles import AXIS_RANGE, make_profile
from mm_bringup.runlog import blocked_time_s
from mm_bringup.scenario import Scenario
from mm_sim_bridge.params import parameter_defaults

__all__ = [
    "BLOCK_EVENT_KINDS",
    "DrawnScenario",
    "EVENT_KINDS",
    "FORWARD_CONE_RAD",
    "GeneratorConfig",
    "LONG_BLOCK_S",
    "STREAM_KINDS",
    "draw_scenario",
    "draw_scenarios",
    "dump_scenario_yaml",
]

STREAM_KINDS: tuple[str, ...] = ("human", "line", "yaw", "arc", "stop_and_go", "reversal")
EVENT_KINDS: tuple[str, ...] = ("none", "base_block", "arm_block", "both", "overlapping", "long", "friction",
                                "yaw_bias")
#: Event kinds that place an obstacle (not drawn for pure yaw: nothing there to block).
BLOCK_EVENT_KINDS: frozenset[str] = frozenset({"base_block", "arm_block", "both", "overlapping", "long"})
#: A long block lasts at least this [s].
LONG_BLOCK_S = 5.0
#: A base block needs the stream to drive the EE within this angle of the base heading [rad].
FORWARD_CONE_RAD = math.radians(60.0)
_START_DELAY_S = 1.0  # s of still puck before every stream (but ``human``, which starts at once)
_MOVING_LEVEL = 0.25  # Joy units: a linear deflection this large moves the EE (deadband 0.05)
_LEAD_IN_S = 1.0  # s the stream must already move (forward, for a base block) before a block
_SAMPLE_HZ = 20.0  # Hz at which the generator inspects a stream
_ATTEMPTS = 100  # draws of a stream before giving up on placing its events


@dataclass(frozen=True)
class GeneratorConfig:
    """Ranges of the draw.

    Attributes:
        motion_s: Range of the operator's motion time [s] (a long block needs at least
            ``LONG_BLOCK_S + 2.5`` s and gets it; a stream that offers no place for its events is
            drawn again, 1 s longer every 10 tries).
        tail_s: Still puck after the motion [s]: time to finish the plan, settle and be judged
            (``moves_after_stop`` looks 2 s past the stop); a scenario with blocks runs their
            blocked time longer (:func:`mm_bringup.runlog.blocked_time_s`).
        base_lag_s: Range of the base drive's first-order lag [s].
        base_start_delay_s: Range of the base drive's dead start [s].
        base_wall_gap_m: Free distance from the base's front to a base-block wall [m] (small: the
            wall stops a forward-driving base at the event time).
        max_z_travel_m: Largest EE travel along z a line or a stop-and-go stream asks for [m]
            (the arm's reach; the base cannot lift).
        controller: coordination_controller parameter overrides for every scenario (a parameter
            study judged on the whole campaign), validated as a scenario's ``controller`` section.
        plan: motion_plan parameter overrides for every scenario, likewise.
    """

    motion_s: tuple[float, float] = (8.0, 16.0)
    tail_s: float = 6.0
    base_lag_s: tuple[float, float] = (0.1, 0.8)
    base_start_delay_s: tuple[float, float] = (0.0, 0.8)
    base_wall_gap_m: float = 0.002
    max_z_travel_m: float = 0.25
    controller: tuple[tuple[str, Any], ...] = ()
    plan: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        for name in ("motion_s", "base_lag_s", "base_start_delay_s"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high):
                raise ValueError(f"GeneratorConfig.{name}: need 0 <= low <= high, got {(low, high)}")
        if self.motion_s[0] < 2.0:
            raise ValueError(f"GeneratorConfig.motion_s: at least 2 s of motion, got {self.motion_s}")
        if not (math.isfinite(self.tail_s) and self.tail_s >= 0.0):
            raise ValueError(f"GeneratorConfig.tail_s must be >= 0 s, got {self.tail_s}")


@dataclass(frozen=True)
class DrawnScenario:
    """One drawn scenario.

    Attributes:
        name: ``c<seed>_<index>_<stream>_<event>``.
        index: Position in the campaign.
        stream: One of :data:`STREAM_KINDS`.
        event: One of :data:`EVENT_KINDS`.
        mapping: The scenario YAML document (``{"scenario": {...}}``).
    """

    name: str
    index: int
    stream: str
    event: str
    mapping: dict[str, Any]

    def scenario(self) -> Scenario:
        """The validated scenario."""
        return Scenario.from_mapping(self.mapping)


# --------------------------------------------------------------------------- kind assignment
def _rng(seed: int, *path: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), *path]))


def _stream_kind(seed: int, index: int) -> str:
    block, pos = divmod(index, len(STREAM_KINDS))
    order = _rng(seed, 0, block).permutation(len(STREAM_KINDS))
    return STREAM_KINDS[int(order[pos])]


def _event_kind(seed: int, index: int) -> str:
    """The event kind: a permutation per block of 8, swapped within the block so that no pure yaw
    stream gets a block (there are at most 2 yaw streams and 3 block-free kinds in a block)."""
    n = len(EVENT_KINDS)
    block, pos = divmod(index, n)
    kinds = [EVENT_KINDS[int(k)] for k in _rng(seed, 1, block).permutation(n)]
    streams = [_stream_kind(seed, block * n + j) for j in range(n)]
    for i in range(n):
        if streams[i] == "yaw" and kinds[i] in BLOCK_EVENT_KINDS:
            j = next(j for j in range(n) if streams[j] != "yaw" and kinds[j] not in BLOCK_EVENT_KINDS)
            kinds[i], kinds[j] = kinds[j], kinds[i]
    return kinds[pos]


# --------------------------------------------------------------------------- streams
def _r(value: float, digits: int = 4) -> float:
    return float(round(float(value), digits))


def _direction(rng: np.random.Generator, psi: float, forward: bool, max_elevation: float) -> np.ndarray:
    """A unit direction (world): azimuth relative to the base heading psi, bounded elevation."""
    rel = rng.uniform(-0.6, 0.6) if forward else rng.uniform(-math.pi, math.pi)
    elevation = rng.uniform(-max_elevation, max_elevation)
    return np.array([math.cos(psi + rel) * math.cos(elevation), math.sin(psi + rel) * math.cos(elevation),
                     math.sin(elevation)])


def _levels(direction: np.ndarray, level: float) -> list[float]:
    axes = [0.0] * 6
    for k in range(3):
        axes[k] = _r(level * float(direction[k]))
    return axes


def _z_limited(duration: float, level: float, direction: np.ndarray, cfg: GeneratorConfig) -> float:
    """Shorten a move so that its z travel stays within the arm's reach (0.1 m/s at 0.7)."""
    vz = 0.1 * min(abs(level * float(direction[2])) / 0.7, 1.0)  # m/s
    return min(duration, cfg.max_z_travel_m / vz) if vz > 1e-9 else duration


def _stream(kind: str, rng: np.random.Generator, motion: float, psi: float, forward: bool,
            cfg: GeneratorConfig) -> tuple[str, dict[str, Any]]:
    """(profile name, params) of a stream of about ``motion`` s."""
    start = _START_DELAY_S
    if kind == "human":
        return "seeded_human", {
            "seed": int(rng.integers(0, 2 ** 31 - 1)), "duration": _r(motion + 1.5, 2),
            "max_level": _r(rng.uniform(0.35, AXIS_RANGE), 3), "pause_probability": _r(rng.uniform(0.1, 0.3), 3),
            "segment_min": 0.4, "segment_max": _r(rng.uniform(1.5, 3.0), 2)}
    if kind == "line":
        direction = _direction(rng, psi, forward, 0.3 if forward else 0.5 * math.pi)
        level = rng.uniform(0.3, AXIS_RANGE)
        length = _z_limited(motion, level, direction, cfg)
        return "segments", {"segments": [[_r(length, 2), *_levels(direction, level)]], "ramp": 0.4,
                            "start_delay": start, "tail": 0.0}
    if kind == "yaw":
        segments, t = [], 0.0
        while t < motion - 1.0:
            length = min(rng.uniform(2.0, 5.0), motion - t)
            level = rng.uniform(0.3, AXIS_RANGE) * rng.choice((-1.0, 1.0))
            segments.append([_r(length, 2), 0.0, 0.0, 0.0, 0.0, 0.0, _r(level)])
            t += length
            if rng.random() < 0.4 and t < motion - 2.0:
                pause = rng.uniform(0.5, 1.5)
                segments.append([_r(pause, 2), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
                t += pause
        return "segments", {"segments": segments, "ramp": 0.4, "start_delay": start, "tail": 0.0}
    if kind == "arc":
        turn = rng.uniform(0.15, 0.3 if forward else 0.6) * rng.choice((-1.0, 1.0))
        rel = rng.uniform(-0.35, 0.35) if forward else rng.uniform(-math.pi, math.pi)
        if rng.random() < 0.5:  # the EE's heading follows the tangent: yaw rate = turn rate
            yaw = math.copysign(min(0.05 + 0.65 * abs(turn) / 0.3, AXIS_RANGE), turn)
        else:
            yaw = rng.uniform(-0.5, 0.5)
        return "arc", {"level": _r(rng.uniform(0.45, AXIS_RANGE)), "heading": _r(psi + rel),
                       "turn_rate": _r(turn), "yaw": _r(yaw), "start_delay": start, "duration": _r(motion, 2),
                       "ramp": 0.5, "tail": 0.0}
    if kind in ("stop_and_go", "reversal"):
        direction = _direction(rng, psi, forward, 0.3)
        level = rng.uniform(0.35, AXIS_RANGE)
        segments, t, sign = [], 0.0, 1.0
        while t < motion - 1.5:
            if kind == "stop_and_go":
                length = min(rng.uniform(1.5, 3.0), motion - t)
            else:
                length = min(rng.uniform(2.5, 4.0), motion - t)
            segments.append([_r(length, 2), *_levels(sign * direction, level)])
            t += length
            if t >= motion - 1.5:
                break
            pause = rng.uniform(0.5, 2.0) if kind == "stop_and_go" else (
                rng.uniform(0.2, 0.8) if rng.random() < 0.5 else 0.0)
            if pause > 0.0:
                segments.append([_r(pause, 2), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
                t += pause
            if kind == "reversal":
                sign = -sign
        if kind == "reversal" and len([s for s in segments if any(s[1:])]) < 2:
            segments.append([_r(max(motion - t, 2.0), 2), *_levels(-direction, level)])
        return "segments", {"segments": segments, "ramp": 0.4, "start_delay": start, "tail": 0.0}
    raise ValueError(f"unknown stream kind {kind!r}")


# --------------------------------------------------------------------------- events
@dataclass(frozen=True)
class _Windows:
    """When a stream moves the EE (sampled at _SAMPLE_HZ)."""

    t: np.ndarray
    moving: np.ndarray  # linear deflection >= _MOVING_LEVEL
    forward: np.ndarray  # ... and its horizontal part within FORWARD_CONE_RAD of the base heading
    motion_end_s: float

    def holds(self, mask: np.ndarray, start: float, end: float) -> bool:
        inside = (self.t >= start - 1e-9) & (self.t <= end + 1e-9)
        return bool(np.any(inside) and np.all(mask[inside]))


def _windows(profile_name: str, params: dict[str, Any], psi: float) -> _Windows:
    profile = make_profile(profile_name, **params)
    t = np.arange(0.0, profile.duration + 1e-9, 1.0 / _SAMPLE_HZ)
    axes = np.array([profile.sample(float(x)).axes for x in t])
    linear = np.linalg.norm(axes[:, :3], axis=1)
    horizontal = axes[:, :2]
    along = horizontal @ np.array([math.cos(psi), math.sin(psi)])
    norm_h = np.linalg.norm(horizontal, axis=1)
    forward = (norm_h >= _MOVING_LEVEL) & (along >= math.cos(FORWARD_CONE_RAD) * norm_h)
    moving = linear >= _MOVING_LEVEL
    ends = t[np.flatnonzero(moving)]
    return _Windows(t, moving, forward, float(ends[-1]) if ends.size else 0.0)


def _block_start(rng: np.random.Generator, windows: _Windows, subsystem: str, duration: float,
                 earliest: float, latest: float) -> float | None:
    """A drawn block start in [earliest, latest] at which the stream suits the block, or None."""
    mask = windows.forward if subsystem == "base" else windows.moving
    candidates = [float(x) for x in windows.t
                  if earliest <= x <= latest and windows.holds(mask, x - _LEAD_IN_S, x + min(0.3, duration))]
    if not candidates:
        return None
    return candidates[int(rng.integers(0, len(candidates)))]


def _events(kind: str, rng: np.random.Generator, windows: _Windows, motion_start: float,
            duration: float) -> list[dict[str, Any]] | None:
    """The event entries of a kind, or None if the stream offers no place for them."""
    earliest = motion_start + 1.5
    end = windows.motion_end_s - 0.3  # s: blocks end before the operator stops
    if kind == "none":
        return []
    if kind in ("friction", "yaw_bias"):
        t0 = rng.uniform(motion_start + 1.0, max(windows.motion_end_s - 2.0, motion_start + 1.0))
        t1 = min(t0 + rng.uniform(2.0, 6.0), duration)
        if kind == "friction":
            value = rng.uniform(0.15, 0.4)
            restore = float(parameter_defaults()["wheel_friction"])
            return [{"time_s": _r(t0, 2), "action": "wheel_friction", "value": _r(value, 3)},
                    {"time_s": _r(t1, 2), "action": "wheel_friction", "value": restore}]
        value = rng.uniform(0.02, 0.1) * rng.choice((-1.0, 1.0))
        return [{"time_s": _r(t0, 2), "action": "yaw_bias", "value": _r(value, 3)},
                {"time_s": _r(t1, 2), "action": "yaw_bias", "value": 0.0}]

    def block(subsystem: str, length: float, lo: float, hi: float) -> tuple[float, float] | None:
        start = _block_start(rng, windows, subsystem, length, lo, min(hi, end - length))
        return None if start is None else (_r(start, 2), _r(start + length, 2))

    plan: list[tuple[str, tuple[float, float]]] = []
    if kind in ("base_block", "arm_block"):
        sub = kind.split("_")[0]
        got = block(sub, rng.uniform(1.0, 3.0), earliest, end)
        if got is None:
            return None
        plan.append((sub, got))
    elif kind == "long":
        sub = "base" if rng.random() < 0.5 else "arm"
        length = rng.uniform(LONG_BLOCK_S, LONG_BLOCK_S + 2.0)
        got = block(sub, length, earliest, end) or block(sub, LONG_BLOCK_S, earliest, end)
        if got is None:
            return None
        plan.append((sub, got))
    else:  # both / overlapping: a base block and an arm block, in drawn order
        first, second = ("base", "arm") if rng.random() < 0.5 else ("arm", "base")
        a = block(first, rng.uniform(1.0, 2.5), earliest, end)
        if a is None:
            return None
        length = rng.uniform(1.0, 2.5)
        if kind == "both":  # apart: the second begins at least 0.5 s after the first ends
            b = block(second, length, a[1] + 0.5, end)
            if b is None:  # no room after it: try before it
                b = block(second, length, earliest, a[0] - 0.5 - length)
                if b is not None and b[1] > a[0] - 0.5:
                    b = None
        else:  # overlapping: the second begins while the first is in place
            b = block(second, length, a[0] + 0.3, a[1] - 0.3)
        if b is None:
            return None
        plan += [(first, a), (second, b)]
    events = []
    for sub, (t0, t1) in plan:
        events += [{"time_s": t0, "action": f"block_{sub}"}, {"time_s": t1, "action": f"unblock_{sub}"}]
    return sorted(events, key=lambda e: e["time_s"])


# --------------------------------------------------------------------------- scenarios
def draw_scenario(seed: int, index: int, config: GeneratorConfig | None = None) -> DrawnScenario:
    """Scenario ``index`` of the campaign drawn from ``seed``.

    Raises:
        RuntimeError: no stream of the drawn kind offered a place for the drawn events in 100 tries
            (the motion grows by 1 s every 10 tries; a generator bug if it happens).
    """
    cfg = config or GeneratorConfig()
    stream, event = _stream_kind(seed, index), _event_kind(seed, index)
    rng = _rng(seed, 2, index)
    psi = rng.uniform(-math.pi, math.pi)
    lag = rng.uniform(*cfg.base_lag_s)
    dead_start = rng.uniform(*cfg.base_start_delay_s)
    low, high = cfg.motion_s
    if event == "long":
        low = max(low, LONG_BLOCK_S + 2.5)
        high = max(high, low)
    needs_forward = event in ("base_block", "both", "overlapping", "long")
    for attempt in range(_ATTEMPTS):
        stretch = 1.0 * (attempt // 10)  # s: a stream too short for its events grows, 1 s per 10 tries
        motion = rng.uniform(low, high) + stretch
        profile, params = _stream(stream, rng, motion, psi, needs_forward, cfg)
        windows = _windows(profile, params, psi)
        total = make_profile(profile, **params).duration + cfg.tail_s
        motion_start = 0.0 if stream == "human" else _START_DELAY_S
        events = _events(event, rng, windows, motion_start, total)
        if events is not None:
            break
    else:
        raise RuntimeError(f"campaign seed {seed} index {index}: no place for {event} events in a {stream} stream "
                           f"in {_ATTEMPTS} tries")
    name = f"c{seed}_{index:03d}_{stream}_{event}"
    description = (f"campaign seed {seed}, scenario {index}: {stream} stream ({profile}), events {event}; "
                   f"base lag {lag:.2f} s, dead start {dead_start:.2f} s, initial yaw {psi:.2f} rad")
    mapping = {"scenario": {
        "name": name,
        "description": description,
        "duration_s": _r(total, 2),
        "teleop": {"profile": profile, "params": params, "rate_hz": 50.0, "on_end": "zeros"},
        "initial": {"base_pose": [0.0, 0.0, _r(psi)], "arm_q": "home"},
        "sim": {"base_lag_s": _r(lag, 3), "base_start_delay_s": _r(dead_start, 3),
                "base_wall_gap_m": cfg.base_wall_gap_m},
        "plan": dict(cfg.plan),
        "controller": dict(cfg.controller),
        "events": events,
    }}
    drawn = DrawnScenario(name, index, stream, event, mapping)
    # A robot that waits out its blocks has that much more to finish (the blocks end before the
    # motion does, so the motion's duration does not clip them). The completion target allows the
    # traditional run's time plus the blocked time (the seed's method waits out a block, then
    # follows the plan at its pace): cut at the tail, a long block would read as a deadlock of a
    # robot still on its way.
    mapping["scenario"]["duration_s"] = _r(total + blocked_time_s(drawn.scenario().blocked_intervals()), 2)
    drawn.scenario()  # validates
    return drawn


def draw_scenarios(seed: int, n: int, config: GeneratorConfig | None = None) -> list[DrawnScenario]:
    """The first ``n`` scenarios of the campaign drawn from ``seed`` (see the module docstring)."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    return [draw_scenario(seed, i, config) for i in range(n)]


class _Dumper(yaml.SafeDumper):
    """Block style, but lists of scalars in flow style (segment rows, poses)."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(v, (list, dict)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def dump_scenario_yaml(mapping: dict[str, Any], header: str = "") -> str:
    """A scenario document as YAML text, with ``header`` lines as comments before it."""
    comments = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comments + yaml.dump(mapping, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=110)
