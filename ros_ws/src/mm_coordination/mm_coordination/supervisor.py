"""The supervisor: the last line of safety, independent of the control laws (pure).

Every control cycle, after the law and the guards, :class:`Supervisor` checks the invariants the
campaign judges (docs/campaign.md), for every method alike, with bounds inside the campaign's (a
tube of 0.07 m and 0.2 rad against 0.10 m and 0.3 rad, a grace of 1.9 s against 2 s), so that a
robot it stops is stopped before it breaks them:

- ``non_finite_command``: a command with a NaN or an infinity;
- ``off_path``: no sample of the plan's EE path within ``tube_position_m`` and ``tube_angle_rad``
  of the measured EE (the campaign's definition; a tracked match decides in the common case);
- ``overspeed``: the base measured and commanded faster, or turning faster, than the plan itself
  ever asks near the EE's place on it, plus a margin: a base driven on where the plan stands still;
- ``moves_after_stop``: a command that is not exactly zero ``stop_grace_s`` after the plan
  stopped (it has not grown, and the reference stands at its end).

A fault is latched for the plan: the cycle then brakes the robot to zero within the acceleration
limits (``moves_after_stop``: zero at once, the grace is over), reports ``fault: <name>``, and the
plan ends; the operator's next input begins a new one at the robot. The laws must not need it:
the campaign counts its faults as violations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mm_coordination.control import Command, Measurement
from mm_coordination.model import WholeBodyModel
from mm_coordination.path import quat_from_matrix
from mm_coordination.perceptive import match_ahead
from mm_coordination.plan import ROW_SIZE, SL_P_EE_W, SL_QUAT_EE_W, SL_V_W, Plan

__all__ = ["FAULTS", "Supervisor", "SupervisorConfig"]

#: The faults, in the order they are checked.
FAULTS = ("non_finite_command", "off_path", "overspeed", "moves_after_stop")
_EE_COLS = slice(SL_P_EE_W.start, SL_P_EE_W.start + 7)  # p (3) then quat (4)


@dataclass(frozen=True)
class SupervisorConfig:
    """Bounds of :class:`Supervisor` (the campaign's invariants, docs/campaign.md).

    Attributes:
        tube_position_m: Largest distance of the EE from the plan's path [m].
        tube_angle_rad: Largest angle of the EE from the plan's path [rad].
        speed_margin_mps: Allowed base speed above the plan's own nearby [m/s].
        turn_margin_radps: Allowed base turn rate above the plan's own nearby [rad/s].
        window_behind_s: The plan's own speeds are taken this far behind the EE's match [m of s] ...
        window_ahead_s: ... and this far ahead of it [m of s] (also the match's search window).
        stop_grace_s: Every command is exactly zero this long after the plan stopped [s].
        end_tolerance_s: The reference stands at the plan's end within this [m of s].
        characteristic_length_m: L of the path metric (rotation weight) [m].
    """

    tube_position_m: float = 0.07
    tube_angle_rad: float = 0.2
    speed_margin_mps: float = 0.1
    turn_margin_radps: float = 0.3
    window_behind_s: float = 0.1
    window_ahead_s: float = 0.3
    stop_grace_s: float = 1.9
    end_tolerance_s: float = 1e-4
    characteristic_length_m: float = 0.3

    def __post_init__(self) -> None:
        for name in ("tube_position_m", "tube_angle_rad", "speed_margin_mps", "turn_margin_radps",
                     "window_behind_s", "window_ahead_s", "stop_grace_s", "end_tolerance_s",
                     "characteristic_length_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")


def _angles(quats: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """The angles between the orientations ``quats`` (k, 4) and ``quat`` (4,): 2 acos |<q1, q2>| [rad].

    The plan's quaternions are normalised here (an interpolated row need not be unit).
    """
    dots = np.abs(quats @ quat) / (np.linalg.norm(quats, axis=1) * np.linalg.norm(quat))
    return 2.0 * np.arccos(np.clip(dots, 0.0, 1.0))


class Supervisor:
    """Watches one plan at a time; :meth:`check` each cycle, :meth:`new_plan` when the plan changes.

    Args:
        model: The kinematic model (the EE's forward kinematics).
        config: The bounds.
    """

    def __init__(self, model: WholeBodyModel, config: SupervisorConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else SupervisorConfig()
        length = self.config.characteristic_length_m
        self._weights = (1.0, 1.0, 1.0) + (4.0 * length * length,) * 4
        self._row = np.empty(ROW_SIZE)
        self.new_plan()

    def new_plan(self) -> None:
        """Forget the plan watched: no match, no stop, no fault."""
        self.fault = ""
        self._s_match = 0.0
        self._s_end_seen = math.nan
        self._t_stopped: float | None = None  # since when the plan stands stopped [s]

    @property
    def oldest_s(self) -> float:
        """The smallest s the next check reads [m]: the tracked match less the overspeed check's
        look-back (the whole-plan search of :meth:`_off_path` sees the rows still held)."""
        return self._s_match - self.config.window_behind_s

    # ---------------------------------------------------------------- checks
    def _off_path(self, plan: Plan, position: np.ndarray, rotation: np.ndarray) -> bool:
        """Whether no sample of the plan lies within the tube of the EE (position and angle at one sample).

        The tracked match (forwards along the plan, as the estimator's) is tried first: it is the
        nearest in the common case. Only when it is outside does every row held decide, as the
        campaign's ``off_path`` decides on the whole plan, so that an EE where no tracker expected
        it (a reversal beyond the window, a measurement that jumps along the path) is off the path
        only when it is off every part of it; the tracker then continues from the nearest sample
        inside. The rows held reach a margin behind the oldest s the cycle reads
        (``Plan.forget_unread``): a part of the path the robot left metres behind no longer counts.
        """
        cfg = self.config
        quat = quat_from_matrix(rotation)
        feature = np.concatenate([position, quat])
        match = match_ahead(plan, _EE_COLS, feature, self._weights, self._s_match, window_s=cfg.window_ahead_s,
                            max_samples=1000, ambiguity_m=0.005, tolerance_m=0.0, quat=True)
        self._s_match = match.s_best
        row = plan.at(match.s_best, self._row).row
        if (float(np.linalg.norm(row[SL_P_EE_W] - position)) <= cfg.tube_position_m
                and float(_angles(row[None, SL_QUAT_EE_W], quat)[0]) <= cfg.tube_angle_rad):
            return False
        rows = plan.rows
        distance = np.linalg.norm(rows[:, SL_P_EE_W] - position, axis=1)
        near = np.flatnonzero(distance <= cfg.tube_position_m)
        if near.size:
            inside = near[_angles(rows[near, SL_QUAT_EE_W], quat) <= cfg.tube_angle_rad]
            if inside.size:
                self._s_match = float(plan.s[inside[np.argmin(distance[inside])]])
                return False
        return True

    def _overspeed(self, plan: Plan, base_velocity: np.ndarray, command: Command) -> bool:
        """Whether the base drives on faster than the plan nearby: measured *and* commanded beyond it.

        A base that coasts on its lag under a smaller command is being braked (a new plan begun
        at a robot still slowing from a fault is no new fault), and a command the base does not
        follow (blocked) moves nothing: the fault is the robot driven faster than its plan.
        """
        cfg = self.config
        speed = min(abs(float(base_velocity[0])), abs(command.v))
        turn = min(abs(float(base_velocity[1])), abs(command.omega))
        s = plan.s
        lo = int(s.searchsorted(self._s_match - cfg.window_behind_s, side="left"))
        hi = int(s.searchsorted(self._s_match + cfg.window_ahead_s, side="right"))
        hi = max(min(hi, len(plan)), min(lo + 2, len(plan)))
        planned = np.abs(plan.rows[lo:hi, SL_V_W]).max(axis=0)
        return speed > planned[0] + cfg.speed_margin_mps or turn > planned[1] + cfg.turn_margin_radps

    def _stopped_for(self, plan: Plan, s_ref: float, safe_stop: bool, t_now: float) -> float:
        """How long the plan has stood stopped [s] (0 while it moves)."""
        s_end = plan.s_end
        if s_end != self._s_end_seen:  # the plan grew
            self._s_end_seen = s_end
            self._t_stopped = None
        at_end = safe_stop or s_ref >= s_end - self.config.end_tolerance_s
        if not at_end:
            self._t_stopped = None
        elif self._t_stopped is None:
            self._t_stopped = t_now
        return t_now - self._t_stopped if self._t_stopped is not None else 0.0

    def check(self, plan: Plan, measurement: Measurement, command: Command, t_now: float) -> str:
        """The fault this cycle finds ('' for none); once found it stays until :meth:`new_plan`.

        Args:
            plan: The plan the command follows (not empty).
            measurement: The measurement the command was computed from.
            command: The guarded command about to go out.
            t_now: Now [s].
        """
        if self.fault or len(plan) < 2:
            return self.fault
        if not (np.isfinite(command.u_wheels).all() and np.isfinite(command.qdot_arm).all()
                and math.isfinite(command.v) and math.isfinite(command.omega)):
            self.fault = "non_finite_command"
            return self.fault
        pose = self.model.ee_pose_in_world(measurement.base_pose, measurement.q_arm)
        if self._off_path(plan, pose.translation, pose.rotation):
            self.fault = "off_path"
        elif self._overspeed(plan, measurement.base_velocity, command):
            self.fault = "overspeed"
        elif (self._stopped_for(plan, command.s_ref, command.safe_stop, t_now) >= self.config.stop_grace_s
              and (command.v != 0.0 or command.omega != 0.0 or np.any(command.qdot_arm))):
            self.fault = "moves_after_stop"
        return self.fault
