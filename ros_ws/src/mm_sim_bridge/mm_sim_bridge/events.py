"""Scenario events of the stand-in: the schedule (pure) and the obstacle bodies (PyBullet).

A schedule is a YAML file (or a list of dicts) of events in simulation time::

    events:
      - {time_s: 6.5, action: block_base}         # wall in front of the base
      - {time_s: 8.0, action: unblock_base}
      - {time_s: 3.0, action: block_arm}          # slab in the end effector's way
      - {time_s: 3.5, action: unblock_arm}
      - {time_s: 1.0, action: yaw_bias, value: 0.05}      # rad/s differential wheel bias, 0 = off
      - {time_s: 2.0, action: wheel_friction, value: 0.3} # wheel-ground friction [-] from then on
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pybullet as pb
import yaml

ACTIONS: dict[str, bool] = {  # action -> needs a value
    "block_base": False,
    "unblock_base": False,
    "block_arm": False,
    "unblock_arm": False,
    "yaw_bias": True,
    "wheel_friction": True,
}


class EventScheduleError(ValueError):
    """A schedule file or entry is malformed; the message names the file and the entry."""


@dataclass(frozen=True)
class Event:
    """One scheduled action.

    Attributes:
        time_s: Simulation time at which it fires [s].
        action: One of ``ACTIONS``.
        value: The action's value (yaw_bias [rad/s], wheel_friction [-]); unused otherwise.
    """

    time_s: float
    action: str
    value: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_s) and self.time_s >= 0.0):
            raise EventScheduleError(f"event time_s must be finite and >= 0, got {self.time_s}")
        if self.action not in ACTIONS:
            raise EventScheduleError(
                f"unknown event action {self.action!r}; known: {', '.join(sorted(ACTIONS))}"
            )
        if not math.isfinite(self.value):
            raise EventScheduleError(f"event value must be finite, got {self.value}")


class EventSchedule:
    """Events sorted by time; :meth:`due` hands out each one once, when its time has come."""

    def __init__(self, events: Iterable[Event] = ()) -> None:
        self.events: tuple[Event, ...] = tuple(sorted(events, key=lambda e: e.time_s))
        self._next = 0

    @classmethod
    def from_entries(cls, entries: Sequence[dict[str, Any]], source: str = "<list>") -> EventSchedule:
        """Build from dicts ``{time_s, action, value?}``.

        Raises:
            EventScheduleError: a malformed entry (the message names ``source`` and the index).
        """
        events = []
        for index, entry in enumerate(entries):
            try:
                if not isinstance(entry, dict):
                    raise EventScheduleError("entry is not a mapping")
                unknown = set(entry) - {"time_s", "action", "value"}
                if unknown:
                    raise EventScheduleError(f"unknown keys {sorted(unknown)}")
                action = str(entry["action"])
                if ACTIONS.get(action) and "value" not in entry:
                    raise EventScheduleError(f"action {action!r} needs a value")
                events.append(Event(float(entry["time_s"]), action, float(entry.get("value", 0.0))))
            except (KeyError, TypeError, ValueError) as error:
                raise EventScheduleError(f"{source}: event {index}: {error}") from error
        return cls(events)

    @classmethod
    def from_yaml(cls, path: str | Path) -> EventSchedule:
        """Load a schedule file (top-level key ``events``).

        Raises:
            EventScheduleError: unreadable file or malformed content, naming the file.
        """
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as error:
            raise EventScheduleError(f"{path}: cannot read event schedule: {error}") from error
        if not isinstance(data, dict) or not isinstance(data.get("events", []), list):
            raise EventScheduleError(f"{path}: expected a mapping with a list under 'events'")
        return cls.from_entries(data.get("events") or [], source=str(path))

    def reset(self) -> None:
        """Rewind: every event fires again."""
        self._next = 0

    def due(self, time_s: float) -> list[Event]:
        """Events with ``time_s <=`` the given time not handed out yet, in order."""
        out = []
        while self._next < len(self.events) and self.events[self._next].time_s <= time_s + 1e-9:
            out.append(self.events[self._next])
            self._next += 1
        return out


def quaternion_z_to(direction: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) rotating the z axis onto a unit direction."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    c = float(np.dot(z, d))
    if s < 1e-9:
        return (0.0, 0.0, 0.0, 1.0) if c > 0.0 else (1.0, 0.0, 0.0, 0.0)
    angle = math.atan2(s, c)
    axis = axis / s * math.sin(0.5 * angle)
    return (float(axis[0]), float(axis[1]), float(axis[2]), math.cos(0.5 * angle))


class ObstacleBodies:
    """Static box bodies (mass 0) created in and removed from a PyBullet world."""

    def __init__(self, client_id: int) -> None:
        self.client_id = client_id
        self._bodies: dict[str, int] = {}
        self._boxes: dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = {}

    def present(self, name: str) -> bool:
        """Whether the named obstacle exists."""
        return name in self._bodies

    def place(self, name: str, half_extents_m: Sequence[float], position_in_world: Sequence[float],
              orientation_in_world: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
              friction: float = 0.5) -> int:
        """Create (or move) a static box.

        Args:
            name: Key, e.g. ``"base"``.
            half_extents_m: Box half sizes [m], (3,).
            position_in_world: Box centre [m], (3,).
            orientation_in_world: Quaternion (x, y, z, w).
            friction: Coulomb friction coefficient of the box surface [-].

        Returns:
            The body id.
        """
        self.remove(name)
        cid = self.client_id
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half_extents_m),
                                        physicsClientId=cid)
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=list(half_extents_m),
                                      rgbaColor=[0.8, 0.2, 0.1, 1.0], physicsClientId=cid)
        body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                                  baseVisualShapeIndex=visual,
                                  basePosition=list(position_in_world),
                                  baseOrientation=list(orientation_in_world),
                                  physicsClientId=cid)
        pb.changeDynamics(body, -1, lateralFriction=float(friction), physicsClientId=cid)
        self._bodies[name] = body
        self._boxes[name] = (tuple(float(v) for v in half_extents_m), tuple(float(v) for v in position_in_world),
                             tuple(float(v) for v in orientation_in_world))
        return body

    def boxes(self) -> dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]]:
        """Name -> (half extents [m], centre in world [m], quaternion x, y, z, w): what to draw."""
        return dict(self._boxes)

    def body(self, name: str) -> int:
        """The PyBullet body id of the named obstacle (KeyError when it is not placed)."""
        return self._bodies[name]

    def remove(self, name: str) -> None:
        """Remove the named obstacle if present."""
        body = self._bodies.pop(name, None)
        self._boxes.pop(name, None)
        if body is not None:
            pb.removeBody(body, physicsClientId=self.client_id)

    def clear(self) -> None:
        """Remove all obstacles."""
        for name in list(self._bodies):
            self.remove(name)
