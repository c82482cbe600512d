"""Spaceball (spacenav Joy) to desired end-effector twist: the pure filter behind ``spaceball_teleop``.

Joy axes follow the spacenav driver: ``[lin x, lin y, lin z, ang x, ang y, ang z]``, scaled by 1/512
so that the real range is about +-0.7; the driver repeats zeros while the puck is still and sends
nothing when no device is present. The pipeline, per output axis ``k``:

1. validate the message (enough axes, all finite, the deadman button present, or no button at all:
   spacenav_node's empty ``buttons`` before the first press read as every button up): a bad
   message gives a zero twist and a reason;
2. ``a = sign_k * axes[axis_map[k]]``, clamped to ``+-full_deflection`` (a 1.4 becomes full);
3. deadband with rescaling: ``n = sign(a) (|a| - deadband) / (full_deflection - deadband)`` in [-1, 1];
4. optional dominant-axis filter: only the largest ``|n|`` survives;
5. scale: ``n * axis_gain_k * max_linear_mps`` (axes 0-2) or ``max_angular_radps`` (axes 3-5), and
   the linear and angular vectors are clamped in norm to those caps (a diagonal stays under them);
6. first-order low-pass (time constant ``lowpass_time_constant_s``), then a slew-rate limit on the
   linear and angular vectors (``max_linear_accel_mps2``, ``max_angular_accel_radps2``).

Safety policy: while the deadman is not satisfied, the input is stale (no message for
``stale_timeout_s``, measured from the last message of any kind: a stream of zeros is not stale),
or the last message was bad, the output is exactly zero and the filter state is reset, so motion
restarts from zero through the slew limit. A stop is never slew-limited. In ``toggle`` mode any
fault also disables, and the operator must toggle again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

__all__ = [
    "DEADMAN_POLICIES",
    "FRAMES",
    "TeleopConfig",
    "TeleopFilter",
    "TeleopOutput",
]

DEADMAN_POLICIES = ("none", "hold", "toggle")
FRAMES = ("odom", "ee_link")
_MAX_STEP_S = 0.1  # s, longest filter step (a longer gap is treated as this long)


@dataclass(frozen=True)
class TeleopConfig:
    """Configuration of :class:`TeleopFilter`.

    Attributes:
        axis_map: For each output axis ``[vx, vy, vz, wx, wy, wz]``, the Joy axis index it reads.
        axis_signs: +1 or -1 per output axis.
        axis_gains: Per output axis multiplier in [0, 1] of the cap (0 disables an axis).
        full_deflection: Raw axis magnitude that commands the full speed [Joy units, ~0.7].
        deadband: Raw axis magnitude below which the axis reads zero [Joy units].
        max_linear_mps: Linear speed at full deflection, and cap on the linear norm [m/s].
        max_angular_radps: Angular speed at full deflection, and cap on the angular norm [rad/s].
        frame: ``"odom"`` (world) or ``"ee_link"`` (tool): the frame the twist is expressed in.
        dominant_axis: Keep only the most deflected axis.
        lowpass_time_constant_s: First-order low-pass time constant, 0 = off [s].
        max_linear_accel_mps2: Slew-rate limit on the linear vector [m/s^2].
        max_angular_accel_radps2: Slew-rate limit on the angular vector [rad/s^2].
        deadman: ``"none"``, ``"hold"`` (button held) or ``"toggle"`` (each press toggles).
        deadman_button: Button index used by ``hold`` / ``toggle``.
        stale_timeout_s: No message for this long gives a zero twist [s].
    """

    axis_map: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    axis_signs: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    axis_gains: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    full_deflection: float = 0.7
    deadband: float = 0.05
    max_linear_mps: float = 0.1
    max_angular_radps: float = 0.3
    frame: str = "odom"
    dominant_axis: bool = False
    lowpass_time_constant_s: float = 0.05
    max_linear_accel_mps2: float = 0.5
    max_angular_accel_radps2: float = 1.5
    deadman: str = "none"
    deadman_button: int = 0
    stale_timeout_s: float = 0.25

    def __post_init__(self) -> None:
        for name in ("axis_map", "axis_signs", "axis_gains"):
            value = tuple(getattr(self, name))
            if len(value) != 6:
                raise ValueError(f"{name} must have 6 entries, got {len(value)}")
            object.__setattr__(self, name, value)
        if any(int(i) != i or i < 0 for i in self.axis_map):
            raise ValueError(f"axis_map entries must be non-negative integers, got {self.axis_map}")
        object.__setattr__(self, "axis_map", tuple(int(i) for i in self.axis_map))
        if any(s not in (1.0, -1.0) for s in self.axis_signs):
            raise ValueError(f"axis_signs must be +1 or -1, got {self.axis_signs}")
        if any(not (math.isfinite(g) and 0.0 <= g <= 1.0) for g in self.axis_gains):
            raise ValueError(f"axis_gains must be in [0, 1], got {self.axis_gains}")
        positive = (
            "full_deflection",
            "max_linear_mps",
            "max_angular_radps",
            "max_linear_accel_mps2",
            "max_angular_accel_radps2",
            "stale_timeout_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.deadband) and 0.0 <= self.deadband < self.full_deflection):
            raise ValueError(f"deadband must be in [0, full_deflection), got {self.deadband}")
        if not (math.isfinite(self.lowpass_time_constant_s) and self.lowpass_time_constant_s >= 0.0):
            raise ValueError(f"lowpass_time_constant_s must be >= 0, got {self.lowpass_time_constant_s}")
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        if self.deadman not in DEADMAN_POLICIES:
            raise ValueError(f"deadman must be one of {DEADMAN_POLICIES}, got {self.deadman!r}")
        if int(self.deadman_button) != self.deadman_button or self.deadman_button < 0:
            raise ValueError(f"deadman_button must be a non-negative integer, got {self.deadman_button}")

    @property
    def min_axes(self) -> int:
        """Fewest Joy axes a message must carry."""
        return max(self.axis_map) + 1


class TeleopOutput(NamedTuple):
    """One output of the filter.

    Attributes:
        twist: (6,) desired EE twist ``[vx, vy, vz, wx, wy, wz]`` [m/s, rad/s] in ``frame_id``.
        frame_id: ``"odom"`` or ``"ee_link"``.
        enabled: The deadman policy allows motion.
        fresh: A message arrived within the stale timeout.
        reason: Empty when the output follows the puck; otherwise why it is zero (or the last
            rejected message's fault), e.g. ``"stale input"``, ``"deadman released"``.
    """

    twist: np.ndarray
    frame_id: str
    enabled: bool
    fresh: bool
    reason: str


class TeleopFilter:
    """Stateful Joy -> EE twist filter; pure Python, time passed in by the caller.

    Call :meth:`update` for every Joy message and :meth:`tick` at the output rate; both return the
    current output. Times are seconds on any monotonic clock (wall or sim time).

    Attributes:
        messages: Joy messages seen.
        rejected: Messages rejected as bad (short, non-finite, missing button).
    """

    def __init__(self, config: TeleopConfig) -> None:
        """Args: config: the filter's configuration."""
        self.config = config
        self.messages = 0
        self.rejected = 0
        self._target = np.zeros(6)
        self._state = np.zeros(6)  # low-pass output [m/s, rad/s]
        self._output = np.zeros(6)  # after slew limit
        self._last_message_s: float | None = None
        self._last_step_s: float | None = None
        self._enabled = config.deadman == "none"
        self._button_was_down = False
        self._reason = "no input yet"
        caps = np.array([config.max_linear_mps] * 3 + [config.max_angular_radps] * 3)
        self._scale = caps * np.array(config.axis_gains) * np.array(config.axis_signs)

    # ------------------------------------------------------------------ inputs
    def update(self, axes: Sequence[float], buttons: Sequence[int], stamp_s: float) -> TeleopOutput:
        """Take one Joy message.

        Args:
            axes: Joy axes (spacenav order, about +-0.7).
            buttons: Joy buttons (0 / 1).
            stamp_s: Time the message was received [s].

        Returns:
            The output after this message.
        """
        cfg = self.config
        self.messages += 1
        self._last_message_s = stamp_s
        fault = self._validate(axes, buttons)
        if fault is None:
            self._apply_deadman(buttons)
            if not self._enabled:
                fault = "deadman released" if cfg.deadman == "hold" else "deadman not toggled on"
        else:
            if fault != "device unplugged (empty message)":
                self.rejected += 1
            self._enabled = cfg.deadman == "none"
            self._button_was_down = False
        if fault is not None:
            self._stop(fault)
        else:
            self._reason = ""
            self._target = self._map(axes)
        return self._advance(stamp_s)

    def tick(self, now_s: float) -> TeleopOutput:
        """Advance the filter to ``now_s`` and apply the stale timeout.

        Args:
            now_s: Current time [s].
        """
        if self._last_message_s is None:
            self._stop("no input yet")
        elif now_s - self._last_message_s > self.config.stale_timeout_s:
            self._stop("stale input")
            if self.config.deadman == "toggle":
                self._enabled = False
        return self._advance(now_s)

    @property
    def output(self) -> TeleopOutput:
        """The current output, without advancing time."""
        return self._make_output()

    # --------------------------------------------------------------- internals
    def _validate(self, axes: Sequence[float], buttons: Sequence[int]) -> str | None:
        cfg = self.config
        if len(axes) == 0 and len(buttons) == 0:
            return "device unplugged (empty message)"
        if len(axes) < cfg.min_axes:
            return f"too few axes: {len(axes)} < {cfg.min_axes}"
        try:
            values = [float(axes[i]) for i in cfg.axis_map]
        except (TypeError, ValueError):
            return "axis is not a number"
        if not all(math.isfinite(v) for v in values):
            return "non-finite axis (NaN or inf)"
        # spacenav_node sends an empty ``buttons`` until the first press: no button is down yet,
        # which reads as a released deadman below, not as a bad message.
        if cfg.deadman != "none" and 0 < len(buttons) <= cfg.deadman_button:
            return f"deadman button {cfg.deadman_button} out of range ({len(buttons)} buttons)"
        return None

    def _apply_deadman(self, buttons: Sequence[int]) -> None:
        cfg = self.config
        if cfg.deadman == "none":
            self._enabled = True
            return
        down = bool(buttons[cfg.deadman_button]) if len(buttons) > cfg.deadman_button else False
        if cfg.deadman == "hold":
            self._enabled = down
        elif down and not self._button_was_down:
            self._enabled = not self._enabled
        self._button_was_down = down

    def _map(self, axes: Sequence[float]) -> np.ndarray:
        cfg = self.config
        raw = np.array([float(axes[i]) for i in cfg.axis_map])
        raw = np.clip(raw, -cfg.full_deflection, cfg.full_deflection)
        magnitude = np.maximum(np.abs(raw) - cfg.deadband, 0.0) / (cfg.full_deflection - cfg.deadband)
        normalized = np.sign(raw) * magnitude
        if cfg.dominant_axis and np.any(normalized != 0.0):
            keep = int(np.argmax(np.abs(normalized)))
            only = np.zeros(6)
            only[keep] = normalized[keep]
            normalized = only
        return _clamp_norms(normalized * self._scale, cfg.max_linear_mps, cfg.max_angular_radps)

    def _stop(self, reason: str) -> None:
        self._reason = reason
        self._target[:] = 0.0
        self._state[:] = 0.0
        self._output[:] = 0.0

    def _advance(self, now_s: float) -> TeleopOutput:
        cfg = self.config
        dt = 0.0 if self._last_step_s is None else now_s - self._last_step_s
        self._last_step_s = now_s
        dt = min(max(dt, 0.0), _MAX_STEP_S)  # time running backwards (sim reset) = no step
        if self._reason == "" and dt > 0.0:
            tau = cfg.lowpass_time_constant_s
            alpha = 1.0 if tau == 0.0 else 1.0 - math.exp(-dt / tau)
            self._state += alpha * (self._target - self._state)
            change = self._state - self._output
            change[:3] = _clamp_norm(change[:3], cfg.max_linear_accel_mps2 * dt)
            change[3:] = _clamp_norm(change[3:], cfg.max_angular_accel_radps2 * dt)
            self._output = _clamp_norms(self._output + change, cfg.max_linear_mps, cfg.max_angular_radps)
        return self._make_output()

    def _make_output(self) -> TeleopOutput:
        fresh = self._reason not in ("stale input", "no input yet")
        return TeleopOutput(self._output.copy(), self.config.frame, self._enabled, fresh, self._reason)


def _clamp_norm(vector: np.ndarray, cap: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector * (cap / norm) if norm > cap else vector


def _clamp_norms(twist: np.ndarray, linear_cap: float, angular_cap: float) -> np.ndarray:
    out = np.empty(6)
    out[:3] = _clamp_norm(twist[:3], linear_cap)
    out[3:] = _clamp_norm(twist[3:], angular_cap)
    return out
