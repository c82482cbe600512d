"""Experiment scenarios as data: one YAML file holds a whole case (format: docs/scenarios.md).

A scenario gives the operator input (a named Joy profile or a Joy recording), the initial robot
state, the stand-in's parameters (``pybullet_sim`` names), overrides of the plan generator, the
controller and the teleop filter (their node parameter names), and an event schedule in sim
time. Both runners read the same object: the in-process runner (:mod:`mm_bringup.inprocess`)
builds the cores from it, the graph runner takes :meth:`Scenario.node_parameters` and
:meth:`Scenario.events_yaml`. A new case needs no code::

    scenario = load_scenario("e1_straight_line_obstacle")     # or a path to a .yaml file
    for t, axes, buttons in scenario.joy_stream(): ...

Every validation error is a :class:`ScenarioError` whose message starts with the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mm_bringup.joy_player import ON_END, JoyPlayerConfig
from mm_bringup.joy_profiles import N_BUTTONS, JoyProfile, JoyProfileError
from mm_bringup.runlog import BlockedInterval
from mm_coordination.control import ControllerConfig
from mm_coordination.cycle import ControlCycleConfig
from mm_coordination.plan import PlanConfig
from mm_coordination.planning import PlanningConfig
from mm_coordination.teleop import TeleopConfig
from mm_description import robot_params
from mm_description.resources import find_share_dir
from mm_sim_bridge.config import SimConfig, SimConfigError
from mm_sim_bridge.events import Event, EventSchedule, EventScheduleError
from mm_sim_bridge.params import INITIAL_STATE_PARAMETERS, check_sim_params, sim_config_from_params

__all__ = [
    "CONTROLLER_PARAMETERS",
    "PLAN_PARAMETERS",
    "TELEOP_NODE_PARAMETERS",
    "Scenario",
    "ScenarioError",
    "available_scenarios",
    "load_scenario",
    "scenario_dir",
]


class ScenarioError(ValueError):
    """A scenario file is missing or malformed; the message names the file and the key."""


# Overridable node parameters: name -> (default, low, high) for numbers, (default, choices) for
# strings. Names, defaults and ranges are those of the node tables (checked in the tests).
PLAN_PARAMETERS: dict[str, tuple[Any, ...]] = {
    "rate_hz": (50.0, 1.0, 1000.0),  # Hz
    "chunk_period_s": (0.1, 0.01, 5.0),  # s (graph only)
    "twist_timeout_s": (0.3, 0.01, 10.0),  # s
    "operator_timeout_s": (0.25, 0.05, 10.0),  # s
    "characteristic_length_m": (0.3, 0.01, 5.0),  # m
    "max_lead_s": (0.3, 0.01, 100.0),  # m of s
    "gain_per_s": (5.0, 0.1, 100.0),  # 1/s
    "joint_margin_rad": (0.1, 0.0, 1.0),  # rad
    "status_period_s": (0.5, 0.05, 10.0),  # s (graph only)
    "limit_backlog": (True,),
}
CONTROLLER_PARAMETERS: dict[str, tuple[Any, ...]] = {
    "trigger": ("state", ("state", "timer")),
    "control_rate_hz": (100.0, 1.0, 1000.0),  # Hz
    "arm_command": ("joint_state", ("joint_state", "float64_array", "both")),
    "gain_ee_per_s": (5.0, 0.1, 100.0),  # 1/s
    "gain_base_per_s": (2.0, 0.1, 100.0),  # 1/s
    "gain_base_lateral_per_m2": (16.0, 0.0, 10000.0),  # 1/m^2
    "gain_base_velocity": (1.0, 0.0, 10.0),  # -
    "lead_max_s": (0.02, 0.001, 10.0),  # m of s
    "lead_ramp_s": (0.01, 0.001, 10.0),  # m of s
    "lead_arm_s": (0.01, 0.001, 10.0),  # m of s
    "lead_arm_blocked_s": (0.001, 0.0001, 10.0),  # m of s
    "lead_blocked_s": (0.008, 0.0, 10.0),  # m of s
    "measurement_timeout_s": (0.2, 0.01, 5.0),  # s
    "estimate_timeout_s": (0.2, 0.01, 5.0),  # s
    "status_period_s": (0.2, 0.02, 10.0),  # s (graph only)
}
#: spaceball_teleop parameters that are not TeleopConfig fields.
TELEOP_NODE_PARAMETERS: dict[str, tuple[Any, ...]] = {
    "rate_hz": (50.0, 1.0, 1000.0),  # Hz, the filter's output rate
    "status_rate_hz": (2.0, 0.1, 100.0),  # Hz (graph only)
    "refuse_multiple_publishers": (True,),
}
_TELEOP_FIELDS = {f.name: f for f in dataclasses.fields(TeleopConfig)}
_TOP_KEYS = {"name", "description", "duration_s", "teleop", "initial", "sim", "plan", "controller", "events"}
_TELEOP_KEYS = {"profile", "file", "params", "rate_hz", "on_end", "deadman_button", "teleop"}
_INITIAL_KEYS = {"base_pose", "arm_q"}


def scenario_dir() -> Path:
    """The ``scenarios/`` directory of the installed mm_bringup share directory."""
    return find_share_dir("mm_bringup", __file__) / "scenarios"


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios (``scenarios/*.yaml`` without the suffix), sorted."""
    folder = scenario_dir()
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


# --------------------------------------------------------------------------- validation helpers
def _mapping(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{where}: must be a mapping, got {type(value).__name__}")
    return {str(k): v for k, v in value.items()}


def _unknown(section: Mapping[str, Any], known: set[str], where: str) -> None:
    extra = sorted(set(section) - known)
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {extra}; known: {sorted(known)}")


def _number(value: Any, where: str, low: float | None = None, high: float | None = None,
            positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ScenarioError(f"{where}: must be a finite number, got {value!r}")
    number = float(value)
    if positive and number <= 0.0:
        raise ScenarioError(f"{where}: must be > 0, got {number:g}")
    if low is not None and number < low:
        raise ScenarioError(f"{where}: must be >= {low:g}, got {number:g}")
    if high is not None and number > high:
        raise ScenarioError(f"{where}: must be <= {high:g}, got {number:g}")
    return number


def _check_table(values: Mapping[str, Any], table: Mapping[str, tuple[Any, ...]], where: str) -> dict[str, Any]:
    """Validate node parameter overrides against a (default, range | choices) table."""
    _unknown(values, set(table), where)
    out: dict[str, Any] = {}
    for name, value in values.items():
        spec = table[name]
        default = spec[0]
        key = f"{where}.{name}"
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ScenarioError(f"{key}: must be true or false, got {value!r}")
            out[name] = value
        elif isinstance(default, str):
            if value not in spec[1]:
                raise ScenarioError(f"{key}: must be one of {list(spec[1])}, got {value!r}")
            out[name] = value
        else:
            out[name] = _number(value, key, spec[1], spec[2])
    return out


def _teleop_overrides(values: Mapping[str, Any], where: str) -> dict[str, Any]:
    """spaceball_teleop overrides: TeleopConfig fields plus the node's own parameters."""
    _unknown(values, set(_TELEOP_FIELDS) | set(TELEOP_NODE_PARAMETERS), where)
    node = {k: v for k, v in values.items() if k in TELEOP_NODE_PARAMETERS}
    out = _check_table(node, TELEOP_NODE_PARAMETERS, where)
    fields_ = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in _TELEOP_FIELDS}
    try:
        TeleopConfig(**fields_)
    except (TypeError, ValueError) as error:
        raise ScenarioError(f"{where}: {error}") from error
    out.update(fields_)
    return out


# --------------------------------------------------------------------------- the scenario
@dataclass(frozen=True)
class Scenario:
    """One experiment case, validated (build it with :func:`load_scenario` or :meth:`from_mapping`).

    Attributes:
        name: Scenario name (e.g. ``e1_straight_line_obstacle``).
        description: Free text.
        duration_s: Length of a run in sim time [s].
        joy: The Joy player's settings (profile or file, parameters, rate [Hz], on_end, deadman).
        teleop: spaceball_teleop overrides (TeleopConfig fields and ``rate_hz`` [Hz]).
        initial_base_pose: Initial base pose (x [m], y [m], yaw [rad]) in odom.
        initial_arm_q: Initial arm joints [rad], arm joint order.
        sim: pybullet_sim parameter overrides (validated names and values).
        plan: motion_plan parameter overrides.
        controller: coordination_controller parameter overrides (not ``method``).
        events: The event schedule [sim time s], sorted.
        source: The file it was read from, or None.
    """

    name: str
    duration_s: float
    joy: JoyPlayerConfig
    description: str = ""
    teleop: Mapping[str, Any] = field(default_factory=dict)
    initial_base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_arm_q: tuple[float, ...] = tuple(robot_params().arm_home)
    sim: Mapping[str, Any] = field(default_factory=dict)
    plan: Mapping[str, Any] = field(default_factory=dict)
    controller: Mapping[str, Any] = field(default_factory=dict)
    events: tuple[Event, ...] = ()
    source: Path | None = None

    def __post_init__(self) -> None:
        where = str(self.source) if self.source is not None else f"scenario {self.name!r}"
        if not isinstance(self.name, str) or not self.name.strip():
            raise ScenarioError(f"{where}: scenario.name: must be a non-empty string")
        _number(self.duration_s, f"{where}: scenario.duration_s", positive=True)
        pose = tuple(float(v) for v in self.initial_base_pose)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ScenarioError(f"{where}: scenario.initial.base_pose: need 3 finite numbers [m, m, rad]")
        object.__setattr__(self, "initial_base_pose", pose)
        limits = robot_params().arm_limits
        q = tuple(float(v) for v in self.initial_arm_q)
        if len(q) != len(limits.lower) or not all(math.isfinite(v) for v in q):
            raise ScenarioError(f"{where}: scenario.initial.arm_q: need {len(limits.lower)} finite joint values [rad]")
        for i, (value, low, high) in enumerate(zip(q, limits.lower, limits.upper)):
            if not low <= value <= high:
                raise ScenarioError(
                    f"{where}: scenario.initial.arm_q[{i}]: {value:g} rad outside the joint limits [{low:g}, {high:g}]")
        object.__setattr__(self, "initial_arm_q", q)
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.time_s)))
        for i, event in enumerate(self.events):
            if event.time_s > self.duration_s:
                raise ScenarioError(f"{where}: scenario.events[{i}]: time_s {event.time_s:g} s is after "
                                    f"duration_s {self.duration_s:g} s (it would never fire)")
        for name in ("teleop", "sim", "plan", "controller"):
            object.__setattr__(self, name, dict(getattr(self, name)))
        try:
            sim_config_from_params(self.sim)
        except SimConfigError as error:
            raise ScenarioError(f"{where}: scenario.sim: {error}") from error

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_mapping(cls, data: Any, source: Path | None = None) -> Scenario:
        """Build from the parsed YAML (the whole document, with its top-level ``scenario`` key).

        Args:
            data: Parsed YAML.
            source: The file, for messages and for resolving a relative ``teleop.file``.

        Raises:
            ScenarioError: anything malformed, naming the file and the key.
        """
        where = str(source) if source is not None else "<scenario>"
        top = _mapping(data, where)
        if set(top) != {"scenario"}:
            raise ScenarioError(f"{where}: the document must have exactly one top-level key 'scenario', "
                                f"got {sorted(top)}")
        sc = _mapping(top["scenario"], f"{where}: scenario")
        _unknown(sc, _TOP_KEYS, f"{where}: scenario")
        for key in ("name", "duration_s", "teleop"):
            if key not in sc:
                raise ScenarioError(f"{where}: scenario.{key}: missing (required)")
        name = sc["name"]
        if not isinstance(name, str) or not name.strip():
            raise ScenarioError(f"{where}: scenario.name: must be a non-empty string, got {name!r}")
        description = sc.get("description", "") or ""
        if not isinstance(description, str):
            raise ScenarioError(f"{where}: scenario.description: must be a string")
        duration = _number(sc["duration_s"], f"{where}: scenario.duration_s", positive=True)
        joy, teleop = cls._parse_teleop(sc["teleop"], where, source)
        base_pose, arm_q = cls._parse_initial(sc.get("initial"), where)
        sim = _mapping(sc.get("sim"), f"{where}: scenario.sim")
        for key in sim:
            if key in INITIAL_STATE_PARAMETERS or key == "event_schedule_file":
                raise ScenarioError(f"{where}: scenario.sim.{key}: set the initial state in scenario.initial "
                                    f"and events in scenario.events")
        try:
            sim = check_sim_params(sim, f"{where}: scenario.sim.")
        except SimConfigError as error:
            raise ScenarioError(str(error)) from error
        plan = _check_table(_mapping(sc.get("plan"), f"{where}: scenario.plan"), PLAN_PARAMETERS,
                            f"{where}: scenario.plan")
        controller_raw = _mapping(sc.get("controller"), f"{where}: scenario.controller")
        if "method" in controller_raw:
            raise ScenarioError(f"{where}: scenario.controller.method: the method is chosen per run, not in the scenario")
        controller = _check_table(controller_raw, CONTROLLER_PARAMETERS, f"{where}: scenario.controller")
        entries = sc.get("events") or []
        if not isinstance(entries, list):
            raise ScenarioError(f"{where}: scenario.events: must be a list of {{time_s, action, value}}")
        try:
            events = EventSchedule.from_entries(entries, source=f"{where}: scenario.events").events
        except EventScheduleError as error:
            raise ScenarioError(str(error)) from error
        return cls(name=name, description=description, duration_s=duration, joy=joy, teleop=teleop,
                   initial_base_pose=base_pose, initial_arm_q=arm_q, sim=sim, plan=plan,
                   controller=controller, events=events, source=source)

    @staticmethod
    def _parse_teleop(value: Any, where: str, source: Path | None) -> tuple[JoyPlayerConfig, dict[str, Any]]:
        key = f"{where}: scenario.teleop"
        section = _mapping(value, key)
        _unknown(section, _TELEOP_KEYS, key)
        has_profile, has_file = "profile" in section, "file" in section
        if has_profile == has_file:
            raise ScenarioError(f"{key}: give exactly one of 'profile' (a joy_profiles name) or 'file'")
        params = _mapping(section.get("params"), f"{key}.params")
        if has_file and params:
            raise ScenarioError(f"{key}.params: only with 'profile' (a file carries its own samples)")
        file = ""
        if has_file:
            raw = section["file"]
            if not isinstance(raw, str) or not raw:
                raise ScenarioError(f"{key}.file: must be a path string")
            path = Path(raw)
            if not path.is_absolute() and source is not None:
                path = source.parent / path
            file = str(path)
        profile = section.get("profile", "straight_line")
        if not isinstance(profile, str):
            raise ScenarioError(f"{key}.profile: must be a profile name, got {profile!r}")
        rate = _number(section.get("rate_hz", 50.0), f"{key}.rate_hz", 1.0, 1000.0)
        on_end = section.get("on_end", "zeros")
        deadman = section.get("deadman_button", -1)
        if isinstance(deadman, bool) or not isinstance(deadman, int) or not -1 <= deadman < N_BUTTONS:
            raise ScenarioError(f"{key}.deadman_button: must be an integer in [-1, {N_BUTTONS - 1}] "
                                f"(-1: none), got {deadman!r}")
        if on_end not in ON_END:
            raise ScenarioError(f"{key}.on_end: must be one of {list(ON_END)}, got {on_end!r}")
        try:
            joy = JoyPlayerConfig(profile=profile, profile_params=tuple(sorted(params.items())), file=file,
                                  rate_hz=rate, deadman_button=deadman, on_end=str(on_end))
            joy.build_profile()  # validates the profile parameters or reads the file
        except JoyProfileError as error:
            which = "file" if has_file else "params"
            raise ScenarioError(f"{key}.{which}: {error}") from error
        teleop = _teleop_overrides(_mapping(section.get("teleop"), f"{key}.teleop"), f"{key}.teleop")
        return joy, teleop

    @staticmethod
    def _parse_initial(value: Any, where: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
        key = f"{where}: scenario.initial"
        section = _mapping(value, key)
        _unknown(section, _INITIAL_KEYS, key)
        pose_raw = section.get("base_pose", [0.0, 0.0, 0.0])
        if not isinstance(pose_raw, list) or len(pose_raw) != 3:
            raise ScenarioError(f"{key}.base_pose: need [x, y, yaw] in [m, m, rad], got {pose_raw!r}")
        pose = tuple(_number(v, f"{key}.base_pose[{i}]") for i, v in enumerate(pose_raw))
        if not -math.pi <= pose[2] <= math.pi:
            raise ScenarioError(f"{key}.base_pose[2]: yaw {pose[2]:g} rad outside [-pi, pi]")
        arm_raw = section.get("arm_q", "home")
        if arm_raw == "home":
            arm = tuple(float(v) for v in robot_params().arm_home)
        elif isinstance(arm_raw, list):
            arm = tuple(_number(v, f"{key}.arm_q[{i}]") for i, v in enumerate(arm_raw))
        else:
            raise ScenarioError(f"{key}.arm_q: 'home' or a list of joint values [rad], got {arm_raw!r}")
        return pose, arm

    # ------------------------------------------------------------------ products
    @property
    def where(self) -> str:
        """The file (or name) for messages."""
        return str(self.source) if self.source is not None else f"scenario {self.name!r}"

    def profile(self) -> JoyProfile:
        """The operator input profile (a named profile or the loaded file)."""
        try:
            return self.joy.build_profile()
        except JoyProfileError as error:
            raise ScenarioError(f"{self.where}: scenario.teleop: {error}") from error

    def joy_stream(self) -> Iterator[tuple[float, tuple[float, ...], tuple[int, ...]]]:
        """The Joy messages the player sends, as ``(t [s], axes, buttons)``, t from 0 to duration_s.

        Mirrors ``joy_player``: a message every ``1 / rate_hz`` s, profile time 0 at the first
        message (here: sim time 0); after the profile, zeros (``on_end: zeros``) or nothing
        (``stop``); the deadman button (if any) reads pressed in every message.
        """
        profile = self.profile()
        rate = self.joy.rate_hz
        n = int(math.floor(self.duration_s * rate + 1e-9))
        for i in range(n + 1):
            t = i / rate
            if t > profile.duration and self.joy.on_end == "stop":
                return
            sample = profile.sample(t)
            buttons = list(sample.buttons)
            if self.joy.deadman_button >= 0:
                buttons[self.joy.deadman_button] = 1
            yield t, sample.axes, tuple(buttons)

    def teleop_config(self) -> TeleopConfig:
        """The teleop filter's configuration (defaults + ``teleop.teleop`` overrides)."""
        kwargs = {k: v for k, v in self.teleop.items() if k in _TELEOP_FIELDS}
        return TeleopConfig(**kwargs)

    def teleop_rate_hz(self) -> float:
        """Output rate of spaceball_teleop [Hz]."""
        return float(self.teleop.get("rate_hz", TELEOP_NODE_PARAMETERS["rate_hz"][0]))

    def plan_value(self, name: str) -> Any:
        """A motion_plan parameter (override or the node default)."""
        return self.plan.get(name, PLAN_PARAMETERS[name][0])

    def controller_value(self, name: str) -> Any:
        """A coordination_controller parameter (override or the node default)."""
        return self.controller.get(name, CONTROLLER_PARAMETERS[name][0])

    def plan_config(self) -> PlanConfig:
        """The plan generator's configuration, as motion_plan builds it."""
        return PlanConfig(
            characteristic_length_m=float(self.plan_value("characteristic_length_m")),
            max_lead_s=float(self.plan_value("max_lead_s")),
            gain_per_s=float(self.plan_value("gain_per_s")),
            joint_margin_rad=float(self.plan_value("joint_margin_rad")),
        )

    def planning_config(self, method: str) -> PlanningConfig:
        """motion_plan's cycle as the graph runs it for ``method`` (the baseline's backlog is unbounded)."""
        return PlanningConfig(
            plan=self.plan_config(),
            twist_timeout_s=float(self.plan_value("twist_timeout_s")),
            operator_timeout_s=float(self.plan_value("operator_timeout_s")),
            limit_backlog=method != "traditional",
        )

    def control_cycle_config(self, method: str) -> ControlCycleConfig:
        """coordination_controller's cycle for ``method`` (the node's default guards)."""
        return ControlCycleConfig(method=method, controller=self.controller_config(),
                                  period_s=1.0 / float(self.controller_value("control_rate_hz")))

    def controller_config(self) -> ControllerConfig:
        """The controller's configuration, as coordination_controller builds it."""
        lead_max = float(self.controller_value("lead_max_s"))
        return ControllerConfig(
            gain_ee_per_s=float(self.controller_value("gain_ee_per_s")),
            gain_base_per_s=float(self.controller_value("gain_base_per_s")),
            gain_base_lateral_per_m2=float(self.controller_value("gain_base_lateral_per_m2")),
            gain_base_velocity=float(self.controller_value("gain_base_velocity")),
            lead_max_s=lead_max,
            lead_ramp_s=min(float(self.controller_value("lead_ramp_s")), lead_max),
            lead_arm_s=float(self.controller_value("lead_arm_s")),
            lead_arm_blocked_s=min(float(self.controller_value("lead_arm_blocked_s")),
                                   float(self.controller_value("lead_arm_s"))),
            lead_blocked_s=min(float(self.controller_value("lead_blocked_s")), lead_max),
            measurement_timeout_s=float(self.controller_value("measurement_timeout_s")),
            estimate_timeout_s=float(self.controller_value("estimate_timeout_s")),
        )

    def sim_config(self) -> SimConfig:
        """The stand-in's configuration from the ``sim`` section (pybullet_sim's mapping)."""
        return sim_config_from_params(self.sim, f"{self.where}: scenario.sim.")

    def sim_value(self, name: str) -> Any:
        """A pybullet_sim parameter (override or the table default)."""
        from mm_sim_bridge.params import parameter_defaults

        return self.sim.get(name, parameter_defaults()[name])

    def event_schedule(self) -> EventSchedule:
        """A fresh schedule of the scenario's events."""
        return EventSchedule(self.events)

    def event_entries(self) -> list[dict[str, Any]]:
        """The events as ``{time_s, action[, value]}`` dicts (the EventSchedule file format)."""
        out = []
        for event in self.events:
            entry: dict[str, Any] = {"time_s": event.time_s, "action": event.action}
            if event.action in ("yaw_bias", "wheel_friction"):
                entry["value"] = event.value
            out.append(entry)
        return out

    def events_yaml(self, path: Path | str) -> Path:
        """Write the schedule for the sim node's ``event_schedule_file`` parameter.

        Args:
            path: File to write (parents created).

        Returns:
            The path written.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = f"# Event schedule of scenario {self.name} (sim time [s]); format: mm_sim_bridge.events\n"
        path.write_text(header + yaml.safe_dump({"events": self.event_entries()}, sort_keys=False),
                        encoding="utf-8")
        return path

    def blocked_intervals(self) -> tuple[BlockedInterval, ...]:
        """Blocked intervals implied by the schedule, clipped to [0, duration_s].

        A block with no matching unblock lasts to the end; a repeated block while blocked does not
        start a new interval; an unblock without a block is ignored.
        """
        out: list[BlockedInterval] = []
        start: dict[str, float | None] = {"base": None, "arm": None}
        for event in self.events:
            for sub in ("base", "arm"):
                if event.action == f"block_{sub}" and start[sub] is None:
                    start[sub] = event.time_s
                elif event.action == f"unblock_{sub}" and start[sub] is not None:
                    out.append(BlockedInterval(start[sub], event.time_s, sub))
                    start[sub] = None
        for sub, t0 in start.items():
            if t0 is not None:
                out.append(BlockedInterval(t0, self.duration_s, sub))
        return tuple(sorted(out, key=lambda b: b.start_s))

    def node_parameters(self, method: str, events_file: Path | str | None = None) -> dict[str, dict[str, Any]]:
        """ROS parameters per node for the graph runner (node name -> parameters).

        Args:
            method: ``traditional``, ``perceptive`` or ``perceptive_paper``.
            events_file: Where :meth:`events_yaml` wrote the schedule (None: no schedule).
        """
        sim: dict[str, Any] = dict(self.sim)
        sim.update(initial_x_m=self.initial_base_pose[0], initial_y_m=self.initial_base_pose[1],
                   initial_yaw_rad=self.initial_base_pose[2], initial_arm_q=list(self.initial_arm_q))
        if events_file is not None:
            sim["event_schedule_file"] = str(events_file)
        joy: dict[str, Any] = {"rate_hz": self.joy.rate_hz, "deadman_button": self.joy.deadman_button,
                               "on_end": self.joy.on_end}
        if self.joy.file:
            joy["file"] = self.joy.file
        else:
            joy["profile"] = self.joy.profile
            joy["profile_params"] = yaml.safe_dump(dict(self.joy.profile_params), default_flow_style=True).strip()
        teleop = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.teleop.items()}
        reference: dict[str, Any] = {"method": method}
        if "characteristic_length_m" in self.plan:
            reference["characteristic_length_m"] = self.plan["characteristic_length_m"]
        return {
            "pybullet_sim": sim,
            "joy_player": joy,
            "spaceball_teleop": teleop,
            "motion_plan": {**self.plan, "limit_backlog": method != "traditional"},
            "perceptive_reference": reference,
            "coordination_controller": {**self.controller, "method": method},
        }


def _resolve(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or "/" in text or path.exists():
        return path
    folder = scenario_dir()
    candidate = folder / f"{text}.yaml"
    if not candidate.is_file():
        known = ", ".join(available_scenarios()) or "none"
        raise ScenarioError(f"{candidate}: no scenario named {text!r} in {folder}; available: {known}")
    return candidate


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by name (in mm_bringup's ``scenarios/``) or by path.

    Args:
        name_or_path: A bare name such as ``e1_straight_line_obstacle``, or a .yaml path.

    Raises:
        ScenarioError: unknown name, unreadable file or malformed content (names file and key).
    """
    path = _resolve(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ScenarioError(f"{path}: cannot read the scenario: {error.strerror or error}") from error
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ScenarioError(f"{path}: invalid YAML: {error}") from error
    return Scenario.from_mapping(data, source=path.resolve())
