"""The campaign's scenario generator: determinism, coverage, validity, event placement (pure)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from mm_bringup.campaign_gen import (
    BLOCK_EVENT_KINDS,
    EVENT_KINDS,
    FORWARD_CONE_RAD,
    LONG_BLOCK_S,
    STREAM_KINDS,
    GeneratorConfig,
    draw_scenarios,
    dump_scenario_yaml,
)
from mm_bringup.joy_profiles import AXIS_RANGE, make_profile
from mm_bringup.runlog import blocked_time_s
from mm_bringup.scenario import Scenario


@pytest.fixture(scope="module")
def drawn() -> list:
    return draw_scenarios(101, 24)


def test_same_seed_same_scenarios_and_a_prefix_does_not_depend_on_n(drawn: list) -> None:
    again = draw_scenarios(101, 24)
    assert [d.mapping for d in again] == [d.mapping for d in drawn]
    assert [d.mapping for d in draw_scenarios(101, 5)] == [d.mapping for d in drawn[:5]]
    other = draw_scenarios(102, 24)
    assert [d.mapping for d in other] != [d.mapping for d in drawn]


@pytest.mark.parametrize("seed", [0, 7, 101, 2024])
def test_twelve_scenarios_hold_every_stream_and_event_kind(seed: int) -> None:
    twelve = draw_scenarios(seed, 12)
    assert {d.stream for d in twelve} == set(STREAM_KINDS)
    assert {d.event for d in twelve} == set(EVENT_KINDS)
    for d in twelve:
        assert d.name == f"c{seed}_{d.index:03d}_{d.stream}_{d.event}"


def test_every_scenario_validates_and_round_trips_through_yaml(drawn: list, tmp_path) -> None:
    for d in drawn:
        scenario = d.scenario()
        assert scenario.name == d.name
        path = tmp_path / f"{d.name}.yaml"
        path.write_text(dump_scenario_yaml(d.mapping, "header line\n"), encoding="utf-8")
        assert yaml.safe_load(path.read_text()) == d.mapping
        loaded = Scenario.from_mapping(yaml.safe_load(path.read_text()), source=path)
        assert loaded.joy == scenario.joy and loaded.events == scenario.events and loaded.sim == scenario.sim


def test_plant_and_levels_stay_in_their_ranges(drawn: list) -> None:
    cfg = GeneratorConfig()
    for d in drawn:
        sc = d.mapping["scenario"]
        assert cfg.base_lag_s[0] <= sc["sim"]["base_lag_s"] <= cfg.base_lag_s[1]
        assert cfg.base_start_delay_s[0] <= sc["sim"]["base_start_delay_s"] <= cfg.base_start_delay_s[1]
        assert -math.pi <= sc["initial"]["base_pose"][2] <= math.pi
        axes = np.array([axes for _t, axes, _b in d.scenario().joy_stream()])
        assert np.abs(axes).max() <= AXIS_RANGE + 1e-12 and np.abs(axes).max() > 0.2
        assert sc["duration_s"] >= cfg.motion_s[0] * 0.3 + cfg.tail_s


def _blocks(d) -> list[tuple[str, float, float]]:
    events = d.mapping["scenario"]["events"]
    out = []
    for sub in ("base", "arm"):
        starts = [e["time_s"] for e in events if e["action"] == f"block_{sub}"]
        ends = [e["time_s"] for e in events if e["action"] == f"unblock_{sub}"]
        out += [(sub, a, b) for a, b in zip(starts, ends)]
    return sorted(out, key=lambda b: b[1])


def test_events_match_their_kind(drawn: list) -> None:
    seen = set()
    for d in draw_scenarios(7, 40):
        blocks = _blocks(d)
        actions = {e["action"] for e in d.mapping["scenario"]["events"]}
        seen.add(d.event)
        if d.stream == "yaw":
            assert d.event not in BLOCK_EVENT_KINDS  # nothing there for an obstacle to block
        if d.event == "none":
            assert actions == set()
        elif d.event in ("base_block", "arm_block"):
            assert [b[0] for b in blocks] == [d.event.split("_")[0]]
        elif d.event == "long":
            assert len(blocks) == 1 and blocks[0][2] - blocks[0][1] >= LONG_BLOCK_S - 1e-9
        elif d.event == "both":
            assert {b[0] for b in blocks} == {"base", "arm"} and blocks[1][1] >= blocks[0][2] + 0.5 - 1e-9
        elif d.event == "overlapping":
            assert {b[0] for b in blocks} == {"base", "arm"} and blocks[0][1] < blocks[1][1] < blocks[0][2]
        elif d.event == "friction":
            values = [e["value"] for e in d.mapping["scenario"]["events"]]
            assert actions == {"wheel_friction"} and values[0] < values[1]
        elif d.event == "yaw_bias":
            values = [e["value"] for e in d.mapping["scenario"]["events"]]
            assert actions == {"yaw_bias"} and values[0] != 0.0 and values[1] == 0.0
    assert seen == set(EVENT_KINDS)


def test_blocks_stand_where_the_stream_drives_into_them() -> None:
    for d in draw_scenarios(11, 40):
        scenario = d.scenario()
        profile = scenario.profile()
        psi = scenario.initial_base_pose[2]
        heading = np.array([math.cos(psi), math.sin(psi)])
        for sub, start, _end in _blocks(d):
            for tau in np.arange(start - 1.0, start + 1e-9, 0.05):  # the second before the block
                axes = np.array(profile.sample(float(tau)).axes)
                if sub == "base":  # the EE is driven within the cone of the base's heading
                    h = axes[:2]
                    assert np.linalg.norm(h) >= 0.25 - 1e-9
                    assert h @ heading >= math.cos(FORWARD_CONE_RAD) * np.linalg.norm(h) - 1e-9
                else:  # the EE is driven: the slab goes across its velocity
                    assert np.linalg.norm(axes[:3]) >= 0.25 - 1e-9


@pytest.mark.parametrize("motion", [(4.0, 6.0), (8.0, 16.0)])
def test_many_seeds_draw_without_failing(motion: tuple[float, float]) -> None:
    config = GeneratorConfig(motion_s=motion)
    for seed in range(15):
        for d in draw_scenarios(seed, 16, config):
            sc = d.mapping["scenario"]
            assert sc["duration_s"] <= motion[1] + 12.0 + config.tail_s + 2.0 + blocked_time_s(d.scenario().blocked_intervals())


def test_blocked_time_is_the_union_of_the_block_intervals() -> None:
    events = [{"time_s": 2.0, "action": "block_arm"}, {"time_s": 3.0, "action": "block_base"},
              {"time_s": 4.0, "action": "unblock_arm"}, {"time_s": 5.5, "action": "unblock_base"},
              {"time_s": 7.0, "action": "yaw_bias", "value": 0.05}, {"time_s": 8.0, "action": "block_base"},
              {"time_s": 9.0, "action": "unblock_base"}]
    mapping = copy.deepcopy(draw_scenarios(11, 1)[0].mapping)
    mapping["scenario"].update(duration_s=20.0, events=events)
    assert blocked_time_s(Scenario.from_mapping(mapping).blocked_intervals()) == pytest.approx(3.5 + 1.0)
    mapping["scenario"]["events"] = []
    assert blocked_time_s(Scenario.from_mapping(mapping).blocked_intervals()) == 0.0


def test_a_scenario_runs_its_blocked_time_longer() -> None:
    """The completion target allows the blocked time; a run cut before it could not meet it."""
    config = GeneratorConfig()
    seen = 0
    for d in draw_scenarios(11, 40, config):
        sc = d.mapping["scenario"]
        blocked = blocked_time_s(d.scenario().blocked_intervals())
        if blocked > 0.0:
            seen += 1
            teleop = sc["teleop"]
            motion = make_profile(teleop["profile"], **teleop["params"]).duration
            assert sc["duration_s"] == pytest.approx(motion + config.tail_s + blocked, abs=0.02)
    assert seen >= 10


def test_bad_ranges_are_rejected() -> None:
    with pytest.raises(ValueError, match="motion_s"):
        GeneratorConfig(motion_s=(8.0, 4.0))
    with pytest.raises(ValueError, match="at least 2 s"):
        GeneratorConfig(motion_s=(1.0, 4.0))
