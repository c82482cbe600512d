"""Joy -> EE twist filter: mapping, deadband, caps, filters, deadman, stale timeout, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mm_coordination.teleop import TeleopConfig, TeleopFilter

RATE_S = 0.02  # 50 Hz Joy stream


def raw_only(**overrides) -> TeleopConfig:
    """No dynamics: the output equals the mapped target after one step."""
    base = dict(
        lowpass_time_constant_s=0.0,
        max_linear_accel_mps2=1e9,
        max_angular_accel_radps2=1e9,
        deadband=0.0,
    )
    base.update(overrides)
    return TeleopConfig(**base)


def feed(filt: TeleopFilter, axes, buttons=(0, 0), t0: float = 0.0, n: int = 5):
    out = None
    for k in range(n):
        out = filt.update(list(axes), list(buttons), t0 + k * RATE_S)
    return out


def test_full_deflection_maps_to_configured_speed_per_axis() -> None:
    cfg = raw_only(max_linear_mps=0.2, max_angular_radps=0.6)
    for k in range(6):
        axes = [0.0] * 6
        axes[k] = -0.7
        out = feed(TeleopFilter(cfg), axes)
        expected = np.zeros(6)
        expected[k] = -(0.2 if k < 3 else 0.6)
        np.testing.assert_allclose(out.twist, expected, atol=1e-12)
        assert out.reason == "" and out.frame_id == "odom"


def test_half_deflection_is_linear_outside_the_deadband() -> None:
    cfg = raw_only(deadband=0.1, max_linear_mps=0.3)
    # (0.4 - 0.1) / (0.7 - 0.1) = 0.5 of full speed
    assert feed(TeleopFilter(cfg), [0.4, 0, 0, 0, 0, 0]).twist[0] == pytest.approx(0.15)
    assert feed(TeleopFilter(cfg), [0.09, -0.099, 0.1, 0, 0, 0]).twist[:3] == pytest.approx([0, 0, 0])


def test_axis_map_signs_and_gains() -> None:
    cfg = raw_only(axis_map=(1, 0, 2, 3, 4, 5), axis_signs=(1, -1, 1, 1, 1, -1), axis_gains=(1, 1, 0.5, 1, 1, 1))
    out = feed(TeleopFilter(cfg), [0.35, 0.7, 0.7, 0.0, 0.0, 0.7])
    lin, ang = cfg.max_linear_mps, cfg.max_angular_radps
    # norm clamp of the linear part: (1, -0.5, 0.5) * lin has norm 1.22 lin
    expected_lin = np.array([lin, -0.5 * lin, 0.5 * lin])
    expected_lin *= lin / np.linalg.norm(expected_lin)
    np.testing.assert_allclose(out.twist[:3], expected_lin, atol=1e-12)
    np.testing.assert_allclose(out.twist[3:], [0, 0, -ang], atol=1e-12)


def test_beyond_range_is_clamped_and_never_above_caps() -> None:
    cfg = raw_only()
    out = feed(TeleopFilter(cfg), [1.4, 0, 0, 0, 0, -1.4])
    assert out.twist[0] == pytest.approx(cfg.max_linear_mps)
    assert out.twist[5] == pytest.approx(-cfg.max_angular_radps)
    out = feed(TeleopFilter(cfg), [1.4, 1.4, 1.4, 1.4, 1.4, 1.4])
    assert np.linalg.norm(out.twist[:3]) == pytest.approx(cfg.max_linear_mps)
    assert np.linalg.norm(out.twist[3:]) == pytest.approx(cfg.max_angular_radps)


def test_tool_frame_flag() -> None:
    assert feed(TeleopFilter(raw_only(frame="ee_link")), [0.0] * 6).frame_id == "ee_link"


def test_dominant_axis_filter_keeps_only_the_largest() -> None:
    cfg = raw_only(dominant_axis=True)
    out = feed(TeleopFilter(cfg), [0.3, -0.5, 0.1, 0.2, 0.0, 0.0])
    np.testing.assert_allclose(out.twist, [0, -0.5 / 0.7 * cfg.max_linear_mps, 0, 0, 0, 0], atol=1e-12)


def test_lowpass_is_first_order() -> None:
    tau = 0.1
    cfg = raw_only(lowpass_time_constant_s=tau)
    filt = TeleopFilter(cfg)
    filt.update([0.0] * 6, [], 0.0)
    times = np.arange(1, 11) * RATE_S
    for t in times:
        out = filt.update([0.7, 0, 0, 0, 0, 0], [], float(t))
    expected = cfg.max_linear_mps * (1.0 - math.exp(-times[-1] / tau))
    assert out.twist[0] == pytest.approx(expected, rel=1e-9)


def test_step_ramps_within_acceleration_limits_and_stays_under_caps() -> None:
    cfg = TeleopConfig(max_linear_mps=0.2, max_linear_accel_mps2=0.5, max_angular_accel_radps2=1.0)
    filt = TeleopFilter(cfg)
    previous = filt.update([0.0] * 6, [], 0.0).twist
    reached_at = None
    for k in range(1, 100):
        t = k * RATE_S
        out = filt.update([0.7, 0.0, 0.0, 0.0, 0.0, 1.4], [], t)
        d_lin = np.linalg.norm(out.twist[:3] - previous[:3])
        d_ang = np.linalg.norm(out.twist[3:] - previous[3:])
        assert d_lin <= cfg.max_linear_accel_mps2 * RATE_S + 1e-12
        assert d_ang <= cfg.max_angular_accel_radps2 * RATE_S + 1e-12
        assert np.linalg.norm(out.twist[:3]) <= cfg.max_linear_mps + 1e-12
        assert np.linalg.norm(out.twist[3:]) <= cfg.max_angular_radps + 1e-12
        if reached_at is None and out.twist[0] > 0.99 * cfg.max_linear_mps:
            reached_at = t
        previous = out.twist
    # 0.2 m/s at 0.5 m/s^2 takes at least 0.4 s, and the low-pass adds a little
    assert reached_at is not None and 0.4 <= reached_at <= 0.8


def test_hold_deadman() -> None:
    filt = TeleopFilter(raw_only(deadman="hold", deadman_button=1))
    assert feed(filt, [0.7, 0, 0, 0, 0, 0], buttons=(0, 1)).twist[0] > 0
    for k in range(5):  # released with the puck deflected: zero, every time
        out = filt.update([0.7, 0, 0, 0, 0, 0], [0, 0], 1.0 + k * RATE_S)
        assert np.all(out.twist == 0.0) and not out.enabled and out.reason == "deadman released"
        assert np.all(filt.tick(1.0 + k * RATE_S + 0.01).twist == 0.0)


def test_toggle_deadman() -> None:
    filt = TeleopFilter(raw_only(deadman="toggle"))
    axes = [0.7, 0, 0, 0, 0, 0]
    assert np.all(feed(filt, axes, buttons=(0, 0)).twist == 0.0)
    filt.update(axes, [1, 0], 1.0)  # press: on
    out = feed(filt, axes, buttons=(0, 0), t0=1.02)  # held state persists after release
    assert out.enabled and out.twist[0] > 0
    filt.update(axes, [1, 0], 2.0)  # press again: off
    out = feed(filt, axes, buttons=(1, 0), t0=2.02)  # still held down: no new edge
    assert not out.enabled and np.all(out.twist == 0.0)


def test_stale_timeout_trips_when_messages_stop_not_on_zero_stream() -> None:
    cfg = raw_only(stale_timeout_s=0.2)
    filt = TeleopFilter(cfg)
    for k in range(100):  # puck held still: driver repeats zeros for 2 s
        filt.update([0.0] * 6, [0, 0], k * RATE_S)
        out = filt.tick(k * RATE_S + 0.01)
        assert out.fresh and out.reason == ""
    t = 2.0
    filt.update([0.7, 0, 0, 0, 0, 0], [0, 0], t)
    assert filt.tick(t + 0.19).twist[0] > 0.0  # still within the timeout
    out = filt.tick(t + 0.21)
    assert np.all(out.twist == 0.0) and not out.fresh and out.reason == "stale input"
    out = filt.update([0.7, 0, 0, 0, 0, 0], [0, 0], t + 0.3)  # stream back: moves again
    assert out.twist[0] > 0.0 and out.fresh


def test_start_up_is_zero() -> None:
    out = TeleopFilter(TeleopConfig()).tick(5.0)
    assert np.all(out.twist == 0.0) and out.reason == "no input yet"


@pytest.mark.parametrize(
    ("axes", "buttons", "reason"),
    [
        ([0.7, 0, float("nan"), 0, 0, 0], [0, 0], "non-finite"),
        ([0.7, 0, 0, float("inf"), 0, 0], [0, 0], "non-finite"),
        ([0.7, 0, 0], [0, 0], "too few axes"),
        ([], [], "unplugged"),
    ],
)
def test_bad_messages_give_zero_and_a_reason(axes, buttons, reason) -> None:
    filt = TeleopFilter(raw_only(deadman="hold", deadman_button=0))
    assert feed(filt, [0.7, 0, 0, 0, 0, 0], buttons=(1, 0)).twist[0] > 0.0  # moving
    out = filt.update(axes, buttons, 1.0)
    assert np.all(out.twist == 0.0)
    assert reason in out.reason
    assert np.all(filt.tick(1.01).twist == 0.0)  # and it stays at zero, not the last velocity
    assert filt.rejected == (0 if reason == "unplugged" else 1)


@pytest.mark.parametrize("deadman", ["hold", "toggle"])
def test_empty_buttons_read_as_a_released_deadman(deadman: str) -> None:
    """spacenav_node sends ``buttons: []`` until the first press: released, not an error."""
    filt = TeleopFilter(raw_only(deadman=deadman, deadman_button=0))
    out = feed(filt, [0.7, 0, 0, 0, 0, 0], buttons=())
    assert np.all(out.twist == 0.0) and "deadman" in out.reason and filt.rejected == 0
    out = feed(filt, [0.7, 0, 0, 0, 0, 0], buttons=(1, 0), t0=1.0)  # the first press: buttons appear
    assert out.twist[0] > 0.0 and out.reason == ""
    if deadman == "hold":  # and an empty list again is a release
        assert np.all(filt.update([0.7, 0, 0, 0, 0, 0], [], 2.0).twist == 0.0)


def test_a_button_list_too_short_for_the_deadman_is_bad() -> None:
    filt = TeleopFilter(raw_only(deadman="hold", deadman_button=2))
    out = filt.update([0.7, 0, 0, 0, 0, 0], [1, 1], 0.0)
    assert np.all(out.twist == 0.0) and "out of range" in out.reason and filt.rejected == 1


def test_nan_stream_after_forward_command_never_keeps_velocity() -> None:
    filt = TeleopFilter(TeleopConfig())
    feed(filt, [0.7, 0, 0, 0, 0, 0], n=50)
    for k in range(50):
        out = filt.update([float("nan")] * 6, [0, 0], 1.0 + k * RATE_S)
        assert np.all(out.twist == 0.0)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="deadman"):
        TeleopConfig(deadman="sometimes")
    with pytest.raises(ValueError, match="frame"):
        TeleopConfig(frame="map")
    with pytest.raises(ValueError, match="deadband"):
        TeleopConfig(deadband=0.7)
    with pytest.raises(ValueError, match="axis_map"):
        TeleopConfig(axis_map=(0, 1, 2))
    with pytest.raises(ValueError, match="axis_signs"):
        TeleopConfig(axis_signs=(1, 1, 1, 1, 1, 0))
    with pytest.raises(ValueError, match="max_linear_mps"):
        TeleopConfig(max_linear_mps=float("nan"))


finite_or_not = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(min_value=-2.0, max_value=2.0),
)


@settings(max_examples=300, deadline=None)
@given(
    messages=st.lists(
        st.tuples(
            st.lists(finite_or_not, max_size=8),
            st.lists(st.integers(min_value=-1, max_value=2), max_size=3),
            st.floats(min_value=0.0, max_value=0.5),
        ),
        max_size=30,
    ),
    deadman=st.sampled_from(["none", "hold", "toggle"]),
)
def test_fuzz_never_raises_never_exceeds_caps(messages, deadman) -> None:
    cfg = TeleopConfig(deadman=deadman)
    filt = TeleopFilter(cfg)
    t = 0.0
    previous = np.zeros(6)
    for axes, buttons, gap in messages:
        t += gap
        for out in (filt.update(axes, buttons, t), filt.tick(t + 0.001)):
            assert np.all(np.isfinite(out.twist))
            assert np.linalg.norm(out.twist[:3]) <= cfg.max_linear_mps + 1e-12
            assert np.linalg.norm(out.twist[3:]) <= cfg.max_angular_radps + 1e-12
            # any increase in speed is bounded by the acceleration limits (stops may be instant)
            if np.linalg.norm(out.twist[:3]) > np.linalg.norm(previous[:3]):
                step = min(max(gap, 0.001), 0.1)
                assert np.linalg.norm(out.twist[:3] - previous[:3]) <= cfg.max_linear_accel_mps2 * step + 1e-9
            previous = out.twist
