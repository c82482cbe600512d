"""Scenario files: the shipped cases load, every malformed key fails with the file and key named."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from mm_bringup.joy_profiles import StraightLine, write_csv
from mm_bringup.scenario import (
    CONTROLLER_PARAMETERS,
    PLAN_PARAMETERS,
    Scenario,
    ScenarioError,
    available_scenarios,
    load_scenario,
    scenario_dir,
)
from mm_description import robot_params
from mm_sim_bridge.events import EventSchedule

SHIPPED = ("e1_straight_line_obstacle", "e2_spaceball_arbitrary", "tiny_straight_line")


def _minimal() -> dict:
    return {"scenario": {"name": "t", "duration_s": 3.0,
                         "teleop": {"profile": "straight_line", "params": {"duration": 1.0}}}}


def _write(tmp_path: Path, data: dict, name: str = "case.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_by_name_and_path(name: str) -> None:
    by_name = load_scenario(name)
    assert by_name.name == name
    assert by_name.source == (scenario_dir() / f"{name}.yaml").resolve()
    assert load_scenario(scenario_dir() / f"{name}.yaml") == by_name
    assert by_name.duration_s > 0.0
    assert set(SHIPPED) <= set(available_scenarios())


def test_e1_is_lateral_with_the_obstacle_schedule() -> None:
    sc = load_scenario("e1_straight_line_obstacle")
    assert sc.joy.profile == "straight_line" and dict(sc.joy.profile_params)["axis"] == 1  # world y
    assert sc.initial_base_pose == (0.0, 0.0, 0.0)  # base faces +x: the line is lateral
    blocks = sc.blocked_intervals()
    assert [(b.start_s, b.end_s, b.subsystem) for b in blocks] == [(6.5, 8.0, "base")]
    assert sc.sim_config().base.lag_time_constant_s == pytest.approx(0.6)
    assert sc.sim_config().base.start_delay_s == pytest.approx(0.6)


def test_unknown_name_lists_the_available_ones() -> None:
    with pytest.raises(ScenarioError, match="no scenario named 'nope'.*e1_straight_line_obstacle"):
        load_scenario("nope")


def test_missing_file_and_invalid_yaml_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="missing.yaml: cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: [unclosed\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="bad.yaml: invalid YAML"):
        load_scenario(bad)


def _mutate(path_keys: tuple[str, ...], value: object) -> dict:
    data = _minimal()
    node = data["scenario"]
    for key in path_keys[:-1]:
        node = node.setdefault(key, {})
    node[path_keys[-1]] = value
    return data


@pytest.mark.parametrize(
    ("keys", "value", "match"),
    [
        (("extra",), 1, r"scenario: unknown key\(s\) \['extra'\]"),
        (("duration_s",), -1.0, r"scenario.duration_s: must be > 0"),
        (("duration_s",), "long", r"scenario.duration_s: must be a finite number"),
        (("teleop", "file"), "x.csv", r"scenario.teleop: give exactly one of 'profile'"),
        (("teleop", "params", "speed"), 1.0, r"scenario.teleop.params: .*unknown parameter"),
        (("teleop", "params", "level"), 0.9, r"scenario.teleop.params: .*level 0.9"),
        (("teleop", "rate_hz"), 0.0, r"scenario.teleop.rate_hz: must be >= 1"),
        (("teleop", "on_end"), "loop", r"scenario.teleop.on_end: must be one of"),
        (("teleop", "deadman_button"), 5, r"scenario.teleop.deadman_button: must be an integer"),
        (("teleop", "teleop", "deadband"), 0.9, r"scenario.teleop.teleop: deadband"),
        (("teleop", "teleop", "max_speed"), 0.9, r"scenario.teleop.teleop: unknown key"),
        (("initial", "base_pose"), [0.0, 0.0], r"scenario.initial.base_pose: need \[x, y, yaw\]"),
        (("initial", "base_pose"), [0.0, 0.0, 4.0], r"scenario.initial.base_pose\[2\]: yaw 4"),
        (("initial", "arm_q"), [0.0, 2.5, 0, 0, 0, 0, 0], r"scenario.initial.arm_q\[1\]: 2.5 rad outside"),
        (("initial", "arm_q"), "folded", r"scenario.initial.arm_q: 'home' or a list"),
        (("sim", "base_lagg_s"), 0.5, r"scenario.sim.base_lagg_s: unknown pybullet_sim parameter"),
        (("sim", "base_lag_s"), 9.0, r"scenario.sim.base_lag_s must be <= 5"),
        (("sim", "initial_x_m"), 1.0, r"scenario.sim.initial_x_m: set the initial state in scenario.initial"),
        (("sim", "actuator_rate_hz"), 300.0, r"scenario.sim: .*must divide physics_rate_hz"),
        (("plan", "gain"), 1.0, r"scenario.plan: unknown key"),
        (("plan", "max_lead_s"), 0.0, r"scenario.plan.max_lead_s: must be >= 0.01"),
        (("controller", "method"), "traditional", r"scenario.controller.method: the method is chosen per run"),
        (("controller", "gain_base_per_s"), 1000.0, r"scenario.controller.gain_base_per_s: must be <= 100"),
        (("controller", "trigger"), "sometimes", r"scenario.controller.trigger: must be one of"),
        (("events",), [{"time_s": 1.0, "action": "explode"}], r"scenario.events: event 0: unknown event action"),
        (("events",), [{"time_s": 1.0, "action": "yaw_bias"}], r"scenario.events: event 0: .*needs a value"),
        (("events",), [{"time_s": 9.0, "action": "block_base"}], r"scenario.events\[0\]: time_s 9 s is after"),
        (("events",), {"time_s": 1.0}, r"scenario.events: must be a list"),
    ],
)
def test_validation_errors_name_file_and_key(tmp_path: Path, keys: tuple[str, ...], value: object, match: str) -> None:
    path = _write(tmp_path, _mutate(keys, value))
    with pytest.raises(ScenarioError, match=match) as info:
        load_scenario(path)
    assert str(path.name) in str(info.value)


def test_structure_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="exactly one top-level key 'scenario'"):
        load_scenario(_write(tmp_path, {"name": "x"}))
    data = _minimal()
    del data["scenario"]["teleop"]
    with pytest.raises(ScenarioError, match=r"scenario.teleop: missing \(required\)"):
        load_scenario(_write(tmp_path, data))


def test_joy_file_relative_to_the_scenario(tmp_path: Path) -> None:
    write_csv(StraightLine(axis=0, level=0.5, start_delay_s=0.1, move_s=0.5, ramp_s=0.0, tail_s=0.1),
              tmp_path / "joy.csv", rate_hz=50.0)
    data = {"scenario": {"name": "rec", "duration_s": 1.0, "teleop": {"file": "joy.csv", "rate_hz": 50.0}}}
    sc = load_scenario(_write(tmp_path, data))
    stream = list(sc.joy_stream())
    assert stream[0][0] == 0.0 and math.isclose(stream[-1][0], 1.0)
    assert any(axes[0] == pytest.approx(0.5) for _, axes, _ in stream)
    missing = {"scenario": {"name": "rec", "duration_s": 1.0, "teleop": {"file": "nope.csv"}}}
    with pytest.raises(ScenarioError, match=r"scenario.teleop.file: .*nope.csv"):
        load_scenario(_write(tmp_path, missing, "missing_joy.yaml"))
    with_params = {"scenario": {"name": "rec", "duration_s": 1.0,
                                "teleop": {"file": "joy.csv", "params": {"level": 0.1}}}}
    with pytest.raises(ScenarioError, match=r"scenario.teleop.params: only with 'profile'"):
        load_scenario(_write(tmp_path, with_params, "params.yaml"))


def test_joy_stream_rate_deadman_and_end(tmp_path: Path) -> None:
    data = _minimal()
    data["scenario"]["teleop"].update(rate_hz=10.0, deadman_button=1, on_end="zeros",
                                      params={"axis": 2, "level": 0.5, "start_delay": 0.0, "duration": 1.0,
                                              "ramp": 0.0, "tail": 0.0})
    sc = load_scenario(_write(tmp_path, data))
    stream = list(sc.joy_stream())
    assert len(stream) == 31  # 0 .. 3 s at 10 Hz
    assert all(buttons == (0, 1) for _, _, buttons in stream)
    assert stream[5][1][2] == pytest.approx(0.5) and stream[-1][1] == (0.0,) * 6
    stop = dataclasses.replace(sc, joy=dataclasses.replace(sc.joy, on_end="stop"))
    assert max(t for t, _, _ in stop.joy_stream()) == pytest.approx(1.0)


def test_events_yaml_round_trip_and_intervals(tmp_path: Path) -> None:
    data = _minimal()
    data["scenario"]["events"] = [
        {"time_s": 2.5, "action": "block_arm"},
        {"time_s": 0.5, "action": "block_base"},
        {"time_s": 0.7, "action": "block_base"},
        {"time_s": 1.0, "action": "unblock_base"},
        {"time_s": 1.5, "action": "unblock_arm"},
        {"time_s": 1.2, "action": "wheel_friction", "value": 0.3},
    ]
    sc = load_scenario(_write(tmp_path, data))
    written = sc.events_yaml(tmp_path / "out" / "events.yaml")
    assert EventSchedule.from_yaml(written).events == sc.events
    assert [e.time_s for e in sc.events] == sorted(e.time_s for e in sc.events)
    intervals = [(b.start_s, b.end_s, b.subsystem) for b in sc.blocked_intervals()]
    assert intervals == [(0.5, 1.0, "base"), (2.5, 3.0, "arm")]  # an unblock before its block is ignored


def test_configs_follow_the_overrides(tmp_path: Path) -> None:
    data = _minimal()
    sc_data = data["scenario"]
    sc_data["teleop"]["teleop"] = {"max_linear_mps": 0.05, "axis_gains": [1, 1, 0, 0, 0, 1], "rate_hz": 25.0}
    sc_data["plan"] = {"max_lead_s": 0.2, "characteristic_length_m": 0.5}
    sc_data["controller"] = {"gain_base_per_s": 3.0, "lead_max_s": 0.005, "lead_ramp_s": 0.01}
    sc_data["sim"] = {"wheel_friction": 0.8, "odometry_slip_factor": 1.3, "base_dead_time_s": 0.05}
    sc_data["initial"] = {"base_pose": [1.0, -2.0, 0.5], "arm_q": [0.1] * 7}
    sc = load_scenario(_write(tmp_path, data))
    assert sc.teleop_config().max_linear_mps == 0.05 and sc.teleop_config().axis_gains[2] == 0.0
    assert sc.teleop_rate_hz() == 25.0
    assert sc.plan_config().max_lead_s == 0.2 and sc.plan_config().characteristic_length_m == 0.5
    cc = sc.controller_config()
    assert cc.gain_base_per_s == 3.0 and cc.lead_ramp_s == cc.lead_max_s == 0.005  # as the node clamps it
    cfg = sc.sim_config()
    assert cfg.ground.wheel_friction == 0.8 and cfg.odometry.slip_factor == 1.3 and cfg.base.dead_time_s == 0.05
    params = sc.node_parameters("perceptive_paper", events_file="/tmp/ev.yaml")
    assert params["coordination_controller"]["method"] == "perceptive_paper"
    assert params["perceptive_reference"] == {"method": "perceptive_paper", "characteristic_length_m": 0.5}
    sim = params["pybullet_sim"]
    assert (sim["initial_x_m"], sim["initial_y_m"], sim["initial_yaw_rad"]) == (1.0, -2.0, 0.5)
    assert sim["initial_arm_q"] == [0.1] * 7 and sim["event_schedule_file"] == "/tmp/ev.yaml"
    assert yaml.safe_load(params["joy_player"]["profile_params"]) == {"duration": 1.0}
    assert params["spaceball_teleop"]["axis_gains"] == [1, 1, 0, 0, 0, 1]


def test_home_is_the_description_home() -> None:
    sc = Scenario.from_mapping(_minimal())
    assert sc.initial_arm_q == tuple(robot_params().arm_home)
    assert sc.where == "scenario 't'"


def _node_table(module: str) -> dict:
    pytest.importorskip("rclpy")
    import importlib

    params = importlib.import_module(module).PARAMS
    return {p.name: p for p in params}


@pytest.mark.parametrize(("module", "table"), [
    ("mm_coordination.nodes.motion_plan", PLAN_PARAMETERS),
    ("mm_coordination.nodes.coordination_controller", CONTROLLER_PARAMETERS),
])
def test_override_tables_match_the_nodes(module: str, table: dict) -> None:
    node = _node_table(module)
    for name, spec in table.items():
        assert name in node, f"{module} has no parameter {name}"
        assert node[name].default == spec[0], name
        if isinstance(spec[0], str):
            assert tuple(node[name].choices) == tuple(spec[1]), name
        elif not isinstance(spec[0], bool):
            assert (node[name].low, node[name].high) == (spec[1], spec[2]), name
