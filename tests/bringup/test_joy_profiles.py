"""Joy profiles: determinism, ranges, shapes, file round trips and failure paths (pure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_bringup.joy_profiles import (
    AXIS_RANGE,
    JoyProfileError,
    load_profile_file,
    make_profile,
    write_csv,
)


def _axes(profile, rate_hz=50.0):
    return np.array([axes for _t, axes, _b in profile.iter_samples(rate_hz)])


def test_seeded_human_is_deterministic_per_seed_and_differs_across_seeds() -> None:
    a = _axes(make_profile("seeded_human", seed=7, duration=20.0))
    b = _axes(make_profile("seeded_human", seed=7, duration=20.0))
    c = _axes(make_profile("seeded_human", seed=8, duration=20.0))
    np.testing.assert_array_equal(a, b)
    assert a.shape == c.shape == (1001, 6)
    assert np.abs(a - c).max() > 0.1


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_seeded_human_is_human_like(seed: int) -> None:
    axes = _axes(make_profile("seeded_human", seed=seed, duration=30.0), rate_hz=100.0)
    assert np.abs(axes).max() <= AXIS_RANGE
    assert np.abs(axes).max() > 0.3  # it does move, strongly
    assert np.allclose(axes[0], 0.0) and np.allclose(axes[-1], 0.0)  # starts and ends at rest
    step = np.abs(np.diff(axes, axis=0)).max()
    assert step < 0.1  # smooth at 100 Hz: a level change (up to 1.4) spread over >= 0.25 s
    # mostly one or two dominant axes: the third largest is small beside the largest
    moving = np.abs(axes).max(axis=1) > 0.2
    ranked = np.sort(np.abs(axes[moving]), axis=1)
    assert np.median(ranked[:, -3] / ranked[:, -1]) < 0.3
    # direction changes: the dominant axis or its sign changes over the run
    dominant = np.argmax(np.abs(axes[moving]), axis=1) * np.sign(axes[moving][np.arange(moving.sum()),
                                                                            np.argmax(np.abs(axes[moving]), axis=1)])
    assert len(set(dominant.tolist())) >= 3


def test_straight_line_shape() -> None:
    profile = make_profile("straight_line", axis=1, level=-0.6, start_delay=1.0, duration=4.0, ramp=0.5, tail=2.0)
    assert profile.duration == pytest.approx(7.0)
    assert profile.sample(0.5).axes == (0.0,) * 6
    assert profile.sample(3.0).axes == (0.0, -0.6, 0.0, 0.0, 0.0, 0.0)
    assert abs(profile.sample(1.1).axes[1]) < 0.6  # ramping up
    assert profile.sample(6.0).axes == (0.0,) * 6
    assert profile.sample(100.0).axes == (0.0,) * 6


def test_hold_still_is_zeros() -> None:
    axes = _axes(make_profile("hold_still", duration=2.0))
    assert axes.shape == (101, 6) and not axes.any()


@pytest.mark.parametrize(("name", "params", "match"), [
    ("straight_line", {"level": 0.9}, "outside"),
    ("straight_line", {"axis": 6}, "axis"),
    ("straight_line", {"duration": 1.0, "ramp": 0.8}, "half"),
    ("straight_line", {"speed": 1.0}, "unknown parameter"),
    ("seeded_human", {"max_level": 1.0}, "max_level"),
    ("circle", {}, "unknown joy profile"),
])
def test_bad_parameters_are_rejected(name: str, params: dict, match: str) -> None:
    with pytest.raises(JoyProfileError, match=match):
        make_profile(name, **params)


def test_csv_round_trip(tmp_path) -> None:
    profile = make_profile("seeded_human", seed=5, duration=5.0)
    path = write_csv(profile, tmp_path / "joy.csv", rate_hz=50.0)
    loaded = load_profile_file(path)
    original = list(profile.iter_samples(50.0))
    assert loaded.duration == pytest.approx(profile.duration)
    for t, axes, buttons in original:
        sample = loaded.sample(t + 1e-6)  # zero-order hold: the sample at t
        assert sample.axes == pytest.approx(axes, abs=1e-12)
        assert sample.buttons == buttons


def test_yaml_named_and_sampled(tmp_path) -> None:
    named = tmp_path / "named.yaml"
    named.write_text("profile: straight_line\naxis: 0\nlevel: 0.4\nstart_delay: 0.0\nduration: 2.0\n")
    assert load_profile_file(named).sample(1.0).axes[0] == pytest.approx(0.4)
    sampled = tmp_path / "sampled.yaml"
    sampled.write_text("samples:\n  - {t: 0.0, axes: [0, 0, 0, 0, 0, 0]}\n"
                       "  - {t: 1.0, axes: [0, 0, 0.5, 0, 0, 0], buttons: [1, 0]}\n"
                       "  - {t: 2.0, axes: [0, 0, 0, 0, 0, 0]}\n")
    profile = load_profile_file(sampled)
    assert profile.sample(1.5).axes[2] == 0.5 and profile.sample(1.5).buttons == (1, 0)
    assert profile.sample(0.5).axes[2] == 0.0


def test_bad_files_name_the_file(tmp_path) -> None:
    bad_header = tmp_path / "bad.csv"
    bad_header.write_text("time,x\n0,0\n")
    with pytest.raises(JoyProfileError, match="bad.csv: CSV header"):
        load_profile_file(bad_header)
    short = tmp_path / "short.csv"
    short.write_text("t,ax0,ax1,ax2,ax3,ax4,ax5,b0,b1\n0,0,0,0\n")
    with pytest.raises(JoyProfileError, match="short.csv:2: expected 9 columns"):
        load_profile_file(short)
    unordered = tmp_path / "unordered.csv"
    unordered.write_text("t,ax0,ax1,ax2,ax3,ax4,ax5,b0,b1\n1,0,0,0,0,0,0,0,0\n0.5,0,0,0,0,0,0,0,0\n")
    with pytest.raises(JoyProfileError, match="unordered.csv: sample times must increase"):
        load_profile_file(unordered)
    nan = tmp_path / "nan.csv"
    nan.write_text("t,ax0,ax1,ax2,ax3,ax4,ax5,b0,b1\n0,nan,0,0,0,0,0,0,0\n")
    with pytest.raises(JoyProfileError, match="nan.csv:2: axis value nan"):
        load_profile_file(nan)
    with pytest.raises(JoyProfileError, match="missing.yaml: no such"):
        load_profile_file(tmp_path / "missing.yaml")
    both = tmp_path / "both.yaml"
    both.write_text("profile: hold_still\nsamples: []\n")
    with pytest.raises(JoyProfileError, match="both.yaml: give exactly one"):
        load_profile_file(both)


def test_profile_from_a_recorded_bag(tmp_path) -> None:
    from rosbags.typesys import Stores, get_typestore

    from mm_bringup.recorder import ChunkedBagWriter

    store = get_typestore(Stores.ROS2_JAZZY)
    Joy, Header, Time = (store.types[n] for n in ("sensor_msgs/msg/Joy", "std_msgs/msg/Header",
                                                  "builtin_interfaces/msg/Time"))
    writer = ChunkedBagWriter(tmp_path / "bag")
    writer.open()
    conn = writer.add_connection("/spacenav/joy", "sensor_msgs/msg/Joy", [])
    for i in range(50):
        msg = Joy(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
                  axes=np.array([0.0, 0.01 * i, 0.0, 0.0, 0.0, 0.0], dtype=np.float32),
                  buttons=np.array([0, i % 2], dtype=np.int32))
        writer.write(conn, 5_000_000_000 + i * 20_000_000, store.serialize_cdr(msg, "sensor_msgs/msg/Joy"))
    writer.close()
    profile = load_profile_file(tmp_path / "bag")
    assert profile.duration == pytest.approx(49 * 0.02)
    sample = profile.sample(10 * 0.02 + 1e-6)
    assert sample.axes[1] == pytest.approx(0.1, abs=1e-6) and sample.buttons == (0, 0)
    with pytest.raises(JoyProfileError, match="bag has no /spacenav/joy topic"):
        empty = ChunkedBagWriter(tmp_path / "other")
        empty.open()
        empty.add_connection("/other", "sensor_msgs/msg/Joy", [])
        empty.close()
        load_profile_file(tmp_path / "other")


def test_segments_hold_levels_with_smooth_blends_and_end_at_rest() -> None:
    profile = make_profile("segments", segments=[[2.0, 0.5, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0, 0],
                                                 [2.0, -0.5, 0, 0.2, 0, 0, 0.3]],
                           ramp=0.3, start_delay=1.0, tail=1.0)
    assert profile.duration == pytest.approx(1.0 + 5.0 + 0.3 + 1.0)
    assert profile.sample(0.9).axes == (0.0,) * 6
    assert profile.sample(2.0).axes == (0.5, 0.0, 0.0, 0.0, 0.0, 0.0)  # held
    assert 0.0 < profile.sample(1.15).axes[0] < 0.5  # blending up from rest
    assert profile.sample(3.5).axes == (0.0,) * 6  # a pause
    assert profile.sample(5.0).axes == (-0.5, 0.0, 0.2, 0.0, 0.0, 0.3)  # the reversal, with z and yaw
    assert profile.sample(6.3).axes == (0.0,) * 6 and profile.sample(7.0).axes == (0.0,) * 6  # back at rest
    axes = _axes(profile, rate_hz=100.0)
    assert np.abs(np.diff(axes, axis=0)).max() < 0.06  # smooth: no level jumps at 100 Hz


def test_arc_turns_its_direction_at_the_turn_rate() -> None:
    profile = make_profile("arc", level=0.6, heading=0.5, turn_rate=0.4, yaw=0.3, start_delay=1.0,
                           duration=10.0, ramp=0.5, tail=1.0)
    assert profile.duration == pytest.approx(12.0)
    for tau in (1.0, 4.0, 9.0):
        axes = profile.sample(1.0 + tau).axes
        assert math.atan2(axes[1], axes[0]) == pytest.approx(math.remainder(0.5 + 0.4 * tau, 2 * math.pi), abs=1e-9)
        assert math.hypot(axes[0], axes[1]) == pytest.approx(0.6) and axes[2] == 0.0
        assert axes[5] == pytest.approx(0.3)
    assert profile.sample(0.5).axes == (0.0,) * 6 and profile.sample(11.5).axes == (0.0,) * 6
    assert np.abs(_axes(profile)).max() <= AXIS_RANGE


@pytest.mark.parametrize(("params", "match"), [
    ({"segments": [[1.0, 0.8, 0, 0, 0, 0, 0]]}, "outside"),
    ({"segments": [[1.0, 0.5, 0, 0]]}, "1 \\+ 6 numbers"),
    ({"segments": [[0.0, 0.5, 0, 0, 0, 0, 0]]}, "must be > 0"),
    ({"segments": []}, "at least one"),
    ({"ramp": -1.0}, "ramp_s"),
])
def test_bad_segments_are_rejected(params: dict, match: str) -> None:
    with pytest.raises(JoyProfileError, match=match):
        make_profile("segments", **params)


def test_bad_arcs_are_rejected() -> None:
    with pytest.raises(JoyProfileError, match="level"):
        make_profile("arc", level=0.9)
    with pytest.raises(JoyProfileError, match="yaw"):
        make_profile("arc", yaw=-0.8)
    with pytest.raises(JoyProfileError, match="half"):
        make_profile("arc", duration=1.0, ramp=0.6)


def test_segments_and_arc_run_through_a_scenario(tmp_path) -> None:
    from mm_bringup.scenario import Scenario

    for profile, params in (("segments", {"segments": [[2.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0]]}),
                            ("arc", {"level": 0.5, "duration": 3.0})):
        scenario = Scenario.from_mapping({"scenario": {"name": f"t_{profile}", "duration_s": 5.0,
                                                       "teleop": {"profile": profile, "params": params}}})
        stream = list(scenario.joy_stream())
        assert len(stream) == 251 and max(max(abs(a) for a in axes) for _t, axes, _b in stream) > 0.3
