"""Motion plan indexed by the path parameter s, and its streaming generator (eq. 13-14).

A plan is a table of samples, one row of ``ROW_SIZE`` float64 per sample (the same flat layout is
what the ROS graph ships in ``std_msgs/Float64MultiArray`` chunks). Column layout (``COL_*`` and
``SL_*`` below):

==========  =====  ==============================================================  ===========
field       cols   meaning                                                         units
==========  =====  ==============================================================  ===========
s           1      path parameter, strictly increasing                             m
t           1      nominal time at which the reference reached this sample          s
p_ee_w      3      EE reference position in the world (odom)                       m
quat_ee_w   4      EE reference orientation in the world, (x, y, z, w), continuous  -
base        3      ideal base pose (x, y, theta); theta unwrapped (continuous)      m, m, rad
d           1      ideal signed travelled distance of the base                     m
q_arm       7      ideal arm joints                                                rad
p_ee_a      3      ideal EE position in the arm base frame                         m
quat_ee_a   4      ideal EE orientation in the arm base frame                      -
v_w         2      nominal base (v, omega) over the segment ending here            m/s, rad/s
qdot_arm    7      nominal arm joint rates over the segment ending here            rad/s
sdot        1      nominal ds/dt over the segment ending here                      m/s
twist_ee_w  6      nominal EE twist (world-aligned) over the segment ending here   m/s, rad/s
==========  =====  ==============================================================  ===========

Positions, joints and base quantities are interpolated linearly in s, orientations by slerp, so
:meth:`Plan.at` is exact at the samples. Velocity columns describe the segment that *ends* at a
sample (they are exactly ``(row[i+1] - row[i]) / dt``), so they are held constant over a segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from mm_coordination.model import WholeBodyModel
from mm_coordination.path import matrix_from_quat, path_increment, quat_from_matrix, quat_slerp
from mm_coordination.redundancy import (
    RedundancyResolver,
    ResolverConfig,
    joint_limit_gradient,
    saturate_whole_body,
    solve_within,
    velocity_limits,
)

__all__ = [
    "COL_BASE_X",
    "COL_BASE_Y",
    "COL_D",
    "COL_S",
    "COL_SDOT",
    "COL_T",
    "Plan",
    "PlanConfig",
    "PlanError",
    "PlanGenerator",
    "PlanPoint",
    "PLAN_KEPT_BEHIND_S",
    "PushResult",
    "ROW_SIZE",
    "SL_BASE",
    "SL_P_EE_A",
    "SL_P_EE_W",
    "SL_QDOT_ARM",
    "SL_Q_ARM",
    "SL_QUAT_EE_A",
    "SL_QUAT_EE_W",
    "SL_TWIST_EE_W",
    "SL_V_W",
    "integrate_base_pose",
    "plan_id",
    "same_plan",
]

COL_S = 0
COL_T = 1
SL_P_EE_W = slice(2, 5)
SL_QUAT_EE_W = slice(5, 9)
SL_BASE = slice(9, 12)
COL_BASE_X = 9
COL_BASE_Y = 10
COL_THETA = 11
COL_D = 12
SL_Q_ARM = slice(13, 20)
SL_P_EE_A = slice(20, 23)
SL_QUAT_EE_A = slice(23, 27)
SL_V_W = slice(27, 29)
SL_QDOT_ARM = slice(29, 36)
COL_SDOT = 36
SL_TWIST_EE_W = slice(37, 43)
ROW_SIZE = 43
#: Plan rows kept behind the oldest s a consumer still reads (its search seeds, its reference,
#: the supervisor's look-back): margin for what the next cycles may still look at [m of s].
PLAN_KEPT_BEHIND_S = 0.5
# forget_before compacts storage only when at least this many rows go (and more than stay).
_COMPACT_MIN_ROWS = 256
# Columns interpolated by plain lerp (everything up to the velocity block), and the velocity block.
_N_POS = 27
_SL_VEL = slice(27, ROW_SIZE)
_QUAT_STARTS = (SL_QUAT_EE_W.start, SL_QUAT_EE_A.start)


class PlanError(ValueError):
    """A plan operation got rows it cannot accept (shape, ordering, gap); the message says which."""


class PlanPoint:
    """A plan evaluated at one s: a read-only view of one (interpolated) row.

    Attributes are array views into ``row``; see the module docstring for units.
    """

    __slots__ = ("row", "segment")

    def __init__(self, row: np.ndarray, segment: int) -> None:
        self.row = row
        self.segment = segment

    @property
    def s(self) -> float:
        """Path parameter [m]."""
        return float(self.row[COL_S])

    @property
    def t(self) -> float:
        """Nominal time [s]."""
        return float(self.row[COL_T])

    @property
    def p_ee_in_world(self) -> np.ndarray:
        """EE reference position in the world [m]."""
        return self.row[SL_P_EE_W]

    @property
    def quat_ee_in_world(self) -> np.ndarray:
        """EE reference orientation in the world, (x, y, z, w)."""
        return self.row[SL_QUAT_EE_W]

    @property
    def base_pose(self) -> np.ndarray:
        """Ideal base pose (x [m], y [m], theta [rad])."""
        return self.row[SL_BASE]

    @property
    def d(self) -> float:
        """Ideal signed travelled distance [m]."""
        return float(self.row[COL_D])

    @property
    def q_arm(self) -> np.ndarray:
        """Ideal arm joints [rad]."""
        return self.row[SL_Q_ARM]

    @property
    def p_ee_in_arm_base(self) -> np.ndarray:
        """Ideal EE position in the arm base frame [m]."""
        return self.row[SL_P_EE_A]

    @property
    def quat_ee_in_arm_base(self) -> np.ndarray:
        """Ideal EE orientation in the arm base frame, (x, y, z, w)."""
        return self.row[SL_QUAT_EE_A]

    @property
    def base_velocity(self) -> np.ndarray:
        """Nominal (v [m/s], omega [rad/s]) over the segment."""
        return self.row[SL_V_W]

    @property
    def qdot_arm(self) -> np.ndarray:
        """Nominal arm joint rates over the segment [rad/s]."""
        return self.row[SL_QDOT_ARM]

    @property
    def sdot(self) -> float:
        """Nominal ds/dt over the segment [m/s]."""
        return float(self.row[COL_SDOT])

    @property
    def twist_ee_in_world(self) -> np.ndarray:
        """Nominal EE twist over the segment, world-aligned [m/s, rad/s]."""
        return self.row[SL_TWIST_EE_W]

    def pose_ee_in_world(self) -> pin.SE3:
        """EE reference pose in the world as a ``pinocchio.SE3`` (allocates; not for hot paths)."""
        quat = pin.Quaternion(*(float(v) for v in self.quat_ee_in_world[[3, 0, 1, 2]]))
        return pin.SE3(quat.matrix(), self.p_ee_in_world.copy())


class Plan:
    """Table of plan samples, strictly increasing in s; O(1) amortised append.

    A plan held for a whole shift must not grow with it: :meth:`forget_before` drops the rows no
    consumer needs any more (the bag keeps the history), so memory is set by the window held, not
    by the session's length. Row indices are the plan's own (the wire's ``data_offset``): they stay
    valid when rows are forgotten; ``first_index`` is the index of the first row held, and
    :attr:`rows`, :attr:`s`, :attr:`t`, ``len()`` and :meth:`segment_at` see the rows held.

    A plan is named by its start time (:attr:`name`, the ``t`` of row 0). A copy rebuilt by a
    reader that joined mid-plan never sees row 0: it begins at ``first_index`` and is told the name.

    Args:
        capacity: Initial number of rows allocated (grows by doubling).
        first_index: Plan index of the first row to be appended (0: the plan from its start).
        name: The plan's name [s]; required when ``first_index`` > 0, else taken from row 0.

    Raises:
        PlanError: a plan begun past row 0 without a (finite) name.
    """

    def __init__(self, capacity: int = 1024, first_index: int = 0, name: float = math.nan) -> None:
        if first_index < 0 or (first_index > 0 and not math.isfinite(name)):
            raise PlanError(f"a plan begun at row {first_index} needs a first index >= 0 and a finite name")
        capacity = max(int(capacity), 2)
        self._rows = np.empty((capacity, ROW_SIZE))
        self._s = np.empty(capacity)  # contiguous copies for binary search
        self._t = np.empty(capacity)
        self._n = 0
        self._dropped = int(first_index)  # rows forgotten at the front (or never seen)
        self._name = float(name)
        self._out = np.empty(ROW_SIZE)

    # ----------------------------------------------------------------- storage
    def __len__(self) -> int:
        """Number of rows held."""
        return self._n

    @property
    def first_index(self) -> int:
        """Plan index of the first row held (the number of rows forgotten)."""
        return self._dropped

    @property
    def end_index(self) -> int:
        """Plan index one past the last row: the number of rows the plan has had in all."""
        return self._dropped + self._n

    @property
    def name(self) -> float:
        """The plan's name, its start time [s], known when row 0 is gone (NaN: none given, no row yet)."""
        return self._name

    @property
    def nbytes(self) -> int:
        """Bytes allocated for the rows and their s and t copies."""
        return self._rows.nbytes + self._s.nbytes + self._t.nbytes

    def forget_unread(self, oldest_read_s: float) -> int:
        """Its readers read nothing before ``oldest_read_s`` [m] any more: forget what lies more
        than ``PLAN_KEPT_BEHIND_S`` behind it (:meth:`forget_before`); returns the rows forgotten."""
        return self.forget_before(oldest_read_s - PLAN_KEPT_BEHIND_S)

    def forget_before(self, s: float) -> int:
        """No consumer reads the plan behind path parameter ``s`` [m] any more: the rows before the
        segment containing s may go (the segment stays, so the plan at and after s is unchanged).

        They go once they outnumber the rows that stay (and are at least a few hundred), so a call
        per cycle costs O(1) amortised and the storage stays within about twice the window held.

        Returns:
            Number of rows forgotten by this call.
        """
        n = self._n
        if n < 2 or not s > self._s[1]:
            return 0
        k = min(int(self._s[:n].searchsorted(s, side="right")) - 1, n - 1)  # row starting s's segment
        if k < max(n - k, _COMPACT_MIN_ROWS):
            return 0
        kept = n - k
        self._rows[:kept] = self._rows[k:n]
        self._s[:kept] = self._s[k:n]
        self._t[:kept] = self._t[k:n]
        self._n = kept
        self._dropped += k
        return k

    @property
    def rows(self) -> np.ndarray:
        """(n, ROW_SIZE) view of the stored samples (do not modify)."""
        return self._rows[: self._n]

    @property
    def s(self) -> np.ndarray:
        """(n,) path parameters of the samples [m] (view)."""
        return self._s[: self._n]

    @property
    def t(self) -> np.ndarray:
        """(n,) nominal times of the samples [s] (view)."""
        return self._t[: self._n]

    @property
    def s_end(self) -> float:
        """Path parameter of the last sample [m] (0 for an empty plan)."""
        return float(self._s[self._n - 1]) if self._n else 0.0

    @property
    def t_end(self) -> float:
        """Nominal time of the last sample [s] (0 for an empty plan)."""
        return float(self._t[self._n - 1]) if self._n else 0.0

    def _reserve(self, n_total: int) -> None:
        cap = self._rows.shape[0]
        if n_total <= cap:
            return
        new_cap = max(n_total, 2 * cap)
        rows = np.empty((new_cap, ROW_SIZE))
        rows[: self._n] = self._rows[: self._n]
        s = np.empty(new_cap)
        s[: self._n] = self._s[: self._n]
        t = np.empty(new_cap)
        t[: self._n] = self._t[: self._n]
        self._rows, self._s, self._t = rows, s, t

    def append_row(self, row: np.ndarray) -> None:
        """Append one sample (no copy of the plan unless capacity is exceeded).

        Raises:
            PlanError: wrong size, non-finite, or s not beyond the current end.
        """
        if row.shape != (ROW_SIZE,):
            raise PlanError(f"a plan row has {ROW_SIZE} values, got shape {row.shape}")
        s = float(row[COL_S])
        if self._n and not s > self._s[self._n - 1]:
            raise PlanError(f"s must increase: {s} after {self._s[self._n - 1]}")
        if not math.isfinite(s):
            raise PlanError("non-finite s")
        self._reserve(self._n + 1)
        n = self._n
        self._rows[n] = row
        self._s[n] = s
        self._t[n] = row[COL_T]
        self._n = n + 1
        if math.isnan(self._name):
            self._name = float(self._t[0])

    def append_rows(self, rows: np.ndarray, start_index: int | None = None) -> int:
        """Append a block of samples, e.g. a chunk received from the plan topic.

        Args:
            rows: (k, ROW_SIZE) or flat (k * ROW_SIZE,) samples in order.
            start_index: Plan index of ``rows[0]`` when known (chunks carry it). Rows the plan
                already has (held or forgotten) are skipped, so re-sent chunks are harmless; a gap
                raises.

        Returns:
            Number of rows actually appended.

        Raises:
            PlanError: bad shape, non-finite values, s not strictly increasing, or a gap.
        """
        block = np.asarray(rows, dtype=float)
        if block.ndim == 1:
            if block.size % ROW_SIZE:
                raise PlanError(f"flat plan data of {block.size} values is not a multiple of {ROW_SIZE}")
            block = block.reshape(-1, ROW_SIZE)
        if block.ndim != 2 or block.shape[1] != ROW_SIZE:
            raise PlanError(f"plan rows must have {ROW_SIZE} columns, got shape {block.shape}")
        if start_index is not None:
            end = self.end_index
            if start_index > end:
                raise PlanError(f"gap in plan: chunk starts at {start_index}, plan has {end} rows")
            block = block[end - start_index :]
        if block.shape[0] == 0:
            return 0
        if not np.all(np.isfinite(block)):
            raise PlanError("plan rows contain non-finite values")
        s = block[:, COL_S]
        if np.any(np.diff(s) <= 0.0) or (self._n and not s[0] > self._s[self._n - 1]):
            raise PlanError("s must be strictly increasing across the appended rows")
        k = block.shape[0]
        self._reserve(self._n + k)
        self._rows[self._n : self._n + k] = block
        self._s[self._n : self._n + k] = s
        self._t[self._n : self._n + k] = block[:, COL_T]
        self._n += k
        if math.isnan(self._name):
            self._name = float(self._t[0])
        return k

    def to_rows(self, start: int | None = None, stop: int | None = None) -> np.ndarray:
        """Copy of the samples of plan indices ``[start, stop)`` (default: every row held) as a
        (k, ROW_SIZE) array (``ravel()`` it to ship).

        Raises:
            PlanError: ``start`` names a row already forgotten.
        """
        first = self._dropped
        start = first if start is None else start
        if start < first:
            raise PlanError(f"plan rows from {start} asked for, rows before {first} are forgotten")
        stop = self.end_index if stop is None else min(stop, self.end_index)
        return self._rows[start - first : max(stop - first, start - first)].copy()

    # ------------------------------------------------------------ evaluation
    def segment_at(self, s: float) -> tuple[int, float]:
        """Segment ``i`` (samples i, i+1) containing s and the fraction along it, clamped to the plan.

        Returns ``(n - 1, 0.0)`` past the end and ``(0, 0.0)`` before the start. O(log n).

        Raises:
            PlanError: empty plan.
        """
        n = self._n
        if n == 0:
            raise PlanError("empty plan")
        s_all = self._s
        if n == 1 or s <= s_all[0]:
            return 0, 0.0
        if s >= s_all[n - 1]:
            return n - 1, 0.0
        i = int(s_all[:n].searchsorted(s, side="right")) - 1
        s0 = float(s_all[i])
        return i, (s - s0) / (float(s_all[i + 1]) - s0)

    def _segment_near(self, s: float, hint: int) -> tuple[int, float]:
        """:meth:`segment_at`, checking segment ``hint`` and the next one before a binary search."""
        n = self._n
        s_all = self._s
        if 0 <= hint and hint + 2 < n:
            s0, s1, s2 = s_all[hint : hint + 3].tolist()
            if s_all[0] < s < s_all[n - 1]:
                if s0 <= s < s1:
                    return hint, (s - s0) / (s1 - s0)
                if s1 <= s < s2:
                    return hint + 1, (s - s1) / (s2 - s1)
        return self.segment_at(s)

    def _interpolate(self, i: int, alpha: float, out: np.ndarray) -> np.ndarray:
        rows = self._rows
        if i >= self._n - 1 or alpha <= 0.0:
            out[:] = rows[i]
            if i < self._n - 1 or self._n == 1:
                # at a sample that starts a segment: the segment's velocities
                out[_SL_VEL] = rows[min(i + 1, self._n - 1), _SL_VEL]
            return out
        r0 = rows[i]
        r1 = rows[i + 1]
        # lerp the whole row (three vector operations), then the segment's velocities over it
        np.subtract(r1, r0, out=out)
        out *= alpha
        out += r0
        out[_SL_VEL] = r1[_SL_VEL]
        a = r0.tolist()
        b = r1.tolist()
        o = out.tolist()
        for k in _QUAT_STARTS:
            a0, a1, a2, a3 = a[k : k + 4]
            b0, b1, b2, b3 = b[k : k + 4]
            if a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3 < 0.9995:  # a large rotation within one segment: true slerp
                out[k : k + 4] = quat_slerp(r0[k : k + 4], r1[k : k + 4], alpha)
            else:  # normalised lerp: equal to slerp to ~1e-10 at these angles, exact at samples
                o0, o1, o2, o3 = o[k : k + 4]
                out[k : k + 4] /= math.sqrt(o0 * o0 + o1 * o1 + o2 * o2 + o3 * o3)
        return out

    def at(self, s: float, out: np.ndarray | None = None) -> PlanPoint:
        """The plan at path parameter s [m] (clamped to [s_0, s_end]).

        Velocity fields are those of the segment containing s (at the end: the last segment's,
        which the caller scales by its own ds/dt; see :class:`PlanPoint`).

        Args:
            s: Path parameter [m].
            out: Optional (ROW_SIZE,) buffer to write into (the hot path reuses one).
        """
        i, alpha = self.segment_at(s)
        buf = np.empty(ROW_SIZE) if out is None else out
        return PlanPoint(self._interpolate(i, alpha, buf), i)

    def at_time(self, t: float, out: np.ndarray | None = None) -> PlanPoint:
        """The plan at nominal time t [s] (the traditional, time-indexed reference).

        While the operator paused (no samples for a while), the reference holds at the last
        sample: a segment is traversed only during its final ``(s_{i+1} - s_i) / sdot_{i+1}``
        seconds.
        """
        n = self._n
        if n == 0:
            raise PlanError("empty plan")
        buf = np.empty(ROW_SIZE) if out is None else out
        if n == 1 or t <= self._t[0]:
            return PlanPoint(self._interpolate(0, 0.0, buf), 0)
        if t >= self._t[n - 1]:
            self._interpolate(n - 1, 0.0, buf)
            if t > self._t[n - 1] + 1e-6:  # the time-indexed reference stands still after the end
                buf[_SL_VEL] = 0.0
            return PlanPoint(buf, n - 1)
        i = int(np.searchsorted(self._t[:n], t, side="right")) - 1
        ds = self._s[i + 1] - self._s[i]
        sdot = self._rows[i + 1, COL_SDOT]
        duration = ds / sdot if sdot > 0.0 else self._t[i + 1] - self._t[i]
        alpha = 1.0 - (self._t[i + 1] - t) / duration
        if alpha < -1e-6:  # operator pause: hold at sample i, no feed-forward (tolerance: rounding of t)
            self._interpolate(i, 0.0, buf)
            buf[_SL_VEL] = 0.0
            return PlanPoint(buf, i)
        return PlanPoint(self._interpolate(i, min(max(alpha, 0.0), 1.0), buf), i)


class PushResult(NamedTuple):
    """What :meth:`PlanGenerator.push` did.

    Attributes:
        accepted: The twist was used (False: refused for backlog or invalid input).
        appended: A sample was appended (False for a zero twist, where s does not advance).
        backlog_s: Plan end minus the robot's progress s* after the push [m].
        reason: ``"ok"``, ``"idle"`` (zero twist), ``"backlog"`` or ``"invalid"``.
        scale: Time-scaling applied to the twist so that the ideal robot stays within limits.
    """

    accepted: bool
    appended: bool
    backlog_s: float
    reason: str
    scale: float


JOINT_LIMIT_PASSES = 3  # hold-and-resolve passes of a push (each may hold more joints at their limits)

@dataclass(frozen=True)
class PlanConfig:
    """Configuration of :class:`PlanGenerator`.

    Attributes:
        characteristic_length_m: L in ``ds = sqrt(|dp|^2 + (L |dphi|)^2)`` [m].
        max_lead_s: Largest allowed plan end minus robot progress s* [m of s]; beyond it new twists
            are refused and the backlog is reported (B7).
        gain_per_s: Closed-loop gain of the ideal controller on the EE reference [1/s].
        min_ds_m: Increments of s below this are treated as a zero twist [m].
        resolver: Redundancy resolution of the ideal whole-body controller (eq. 11/13).
        nullspace_every: Recompute the null-space gradient every this many pushes (the
            manipulability gradient is the costly part; it varies slowly).
        joint_margin_rad: Planned arm joints stay this far inside their limits, more than the
            controller's joint-limit guard keeps (0.05 rad, approached with braking), so that the
            robot can follow the plan; the base and the other joints take over the rest [rad].
        capacity: Initial plan capacity [samples].
    """

    characteristic_length_m: float = 0.3
    max_lead_s: float = 0.3
    gain_per_s: float = 5.0
    min_ds_m: float = 1e-7
    resolver: ResolverConfig = field(
        default_factory=lambda: ResolverConfig(method="dls", manipulability_gain=10.0, joint_limit_gain=0.2)
    )
    nullspace_every: int = 10
    joint_margin_rad: float = 0.1
    capacity: int = 4096

    def __post_init__(self) -> None:
        for name in ("characteristic_length_m", "max_lead_s", "gain_per_s", "min_ds_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.joint_margin_rad) and self.joint_margin_rad >= 0.0):
            raise ValueError(f"joint_margin_rad must be finite and >= 0, got {self.joint_margin_rad}")
        if self.nullspace_every < 1:
            raise ValueError(f"nullspace_every must be >= 1, got {self.nullspace_every}")
        if self.capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {self.capacity}")


def plan_id(plan: Plan) -> float:
    """The plan's name: its start time, the ``t`` of its row 0 [s] (NaN for an empty plan not yet named).

    An s* estimate carries the name of the plan it was measured on, so that no node applies an s*
    of one plan to another (a new plan after an operator stop or a restart begins at s = 0 again).
    """
    return plan.name


def same_plan(plan: Plan, name: float) -> bool:
    """Whether ``name`` (an estimate's ``plan_t0``) names ``plan``."""
    return abs(plan.name - name) <= 1e-9


def integrate_base_pose(base_pose: np.ndarray, v: float, omega: float, dt: float) -> np.ndarray:
    """Exact unicycle integration over dt at constant (v, omega) (the nonholonomic constraint holds).

    Args:
        base_pose: (x [m], y [m], theta [rad]).
        v: Forward speed [m/s].
        omega: Yaw rate [rad/s].
        dt: Duration [s].

    Returns:
        New (3,) pose; theta is not wrapped.
    """
    x, y, theta = float(base_pose[0]), float(base_pose[1]), float(base_pose[2])
    dtheta = omega * dt
    if abs(dtheta) < 1e-9:
        mid = theta + 0.5 * dtheta
        dx, dy = v * dt * math.cos(mid), v * dt * math.sin(mid)
    else:
        radius = v / omega
        dx = radius * (math.sin(theta + dtheta) - math.sin(theta))
        dy = -radius * (math.cos(theta + dtheta) - math.cos(theta))
    return np.array([x + dx, y + dy, theta + dtheta])


class PlanGenerator:
    """Streaming plan generation: EE twists in, plan samples out (eq. 13-14).

    Each :meth:`push` integrates the EE reference by the twist, runs the whole-body kinematic
    controller (eq. 11-12 with the manipulability null-space term) on the ideal model (no lag, no
    slip, closed loop on the ideal state) and appends one sample. When the ideal robot would exceed
    its velocity limits the twist is time-scaled (the reference advances less), so the plan is
    always feasible for the ideal robot and its EE path is that robot's EE path.

    Zero twists: s does not advance and no sample is appended; nominal time goes on (the next
    sample's ``t`` includes the pause, and :meth:`Plan.at_time` holds during it).

    Args:
        model: Kinematic model (its slip factor is the controller's, not the truth's).
        config: Generator configuration.
        base_pose: Initial base pose (x [m], y [m], theta [rad]) in odom.
        q_arm: Initial arm joints [rad].
        t0: Initial nominal time [s].
        d0: Initial signed travelled distance [m].
    """

    def __init__(
        self,
        model: WholeBodyModel,
        config: PlanConfig | None = None,
        base_pose: np.ndarray | None = None,
        q_arm: np.ndarray | None = None,
        t0: float = 0.0,
        d0: float = 0.0,
    ) -> None:
        self.model = model
        self.config = config if config is not None else PlanConfig()
        self.plan = Plan(self.config.capacity)
        self._resolver = RedundancyResolver(self.config.resolver)
        self._limits = velocity_limits(model)
        self._room_low = np.full(model.n_u, -np.inf)  # joint-range bounds of one push (_joint_room)
        self._room_high = np.full(model.n_u, np.inf)
        self._base = np.zeros(3) if base_pose is None else np.asarray(base_pose, dtype=float).copy()
        self._q = (
            np.asarray(model.params.arm_home, dtype=float).copy()
            if q_arm is None
            else np.asarray(q_arm, dtype=float).copy()
        )
        self._d = float(d0)
        self._t = float(t0)
        self._s = 0.0
        self._progress = 0.0
        self._refused = 0
        self._pushes = 0
        self._u0 = np.zeros(model.n_u)
        self._row = np.empty(ROW_SIZE)
        self._error = np.empty(6)
        ju = model.J_u
        self._ju = (float(ju[0, 0]), float(ju[0, 1]), float(ju[1, 0]), float(ju[1, 1]))
        pose = model.ee_pose_in_world(self._base, self._q)
        self._p_ref = pose.translation.copy()
        self._rot_ref = pose.rotation.copy()
        self._quat_ref = quat_from_matrix(self._rot_ref)
        self._append(np.zeros(2), np.zeros(7), 0.0, np.zeros(6))

    # ------------------------------------------------------------- reporting
    @property
    def backlog_s(self) -> float:
        """Plan end minus the robot's reported progress [m of s] (B7)."""
        return max(0.0, self._s - self._progress)

    @property
    def refused_count(self) -> int:
        """Number of twists refused because of the backlog bound."""
        return self._refused

    @property
    def holding(self) -> bool:
        """True while new twists are refused (backlog at its bound)."""
        return self.backlog_s >= self.config.max_lead_s

    @property
    def t(self) -> float:
        """Nominal time [s]."""
        return self._t

    @property
    def reference_rotation(self) -> np.ndarray:
        """(3, 3) current EE reference orientation in the world (tool-frame twists rotate by it)."""
        return self._rot_ref.copy()

    def set_progress(self, s_star: float) -> None:
        """Tell the generator how far the robot is (s*) [m]; progress never decreases."""
        if math.isfinite(s_star):
            self._progress = max(self._progress, min(float(s_star), self._s))

    # ------------------------------------------------------------------ core
    def _append(
        self, v_w: np.ndarray | tuple[float, float], qdot: np.ndarray, sdot: float, twist: np.ndarray
    ) -> None:
        row = self._row
        row[COL_S] = self._s
        row[COL_T] = self._t
        row[SL_P_EE_W] = self._p_ref
        quat = self._quat_ref
        if self.plan._n and float(quat @ self.plan._rows[self.plan._n - 1, SL_QUAT_EE_W]) < 0.0:
            quat = -quat
        self._quat_ref = quat
        row[SL_QUAT_EE_W] = quat
        row[SL_BASE] = self._base
        row[COL_D] = self._d
        row[SL_Q_ARM] = self._q
        pose_a = self.model.ee_pose_in_arm_base(self._q)
        quat_a = quat_from_matrix(pose_a.rotation)
        if self.plan._n and float(quat_a @ self.plan._rows[self.plan._n - 1, SL_QUAT_EE_A]) < 0.0:
            quat_a = -quat_a
        row[SL_P_EE_A] = pose_a.translation
        row[SL_QUAT_EE_A] = quat_a
        row[SL_V_W] = v_w
        row[SL_QDOT_ARM] = qdot
        row[COL_SDOT] = sdot
        row[SL_TWIST_EE_W] = twist
        self.plan.append_row(row)

    def push(self, twist_world: np.ndarray, dt: float) -> PushResult:
        """Take one operator twist and extend the plan.

        Args:
            twist_world: (6,) desired EE twist ``[v; w]``, world-aligned [m/s, rad/s].
            dt: Time since the previous push [s] (the twist is held over it).

        Returns:
            What happened (see :class:`PushResult`).
        """
        twist = np.asarray(twist_world, dtype=float)
        if twist.shape != (6,) or not np.isfinite(twist).all() or not (math.isfinite(dt) and dt > 0.0):
            return PushResult(False, False, self.backlog_s, "invalid", 0.0)
        self._t += dt
        if self.holding:
            self._refused += 1
            return PushResult(False, False, self.backlog_s, "backlog", 0.0)
        cfg = self.config
        length = cfg.characteristic_length_m
        v0, v1, v2, w0, w1, w2 = twist.tolist()
        ds_nominal = path_increment((v0 * dt, v1 * dt, v2 * dt), (w0 * dt, w1 * dt, w2 * dt), length)
        if ds_nominal < cfg.min_ds_m:
            return PushResult(True, False, self.backlog_s, "idle", 1.0)
        model = self.model
        kin = model.kinematics(self._base, self._q)
        pose = kin.pose_ee_in_world
        error = self._error
        np.subtract(self._p_ref, pose.translation, out=error[:3])
        error[3:] = pin.log3(self._rot_ref @ pose.rotation.T)
        if self._pushes % cfg.nullspace_every == 0:
            self._u0 = self._nullspace_term(kin.jacobian_arm_world)
        self._pushes += 1
        # One solve for feed-forward + feedback; the common saturation factor time-scales the
        # reference (it advances by scale * twist), so the plan stays feasible for the ideal robot.
        error *= cfg.gain_per_s
        error += twist
        # Joints the resolution would drive into their limits are held there, and the base and the
        # other joints take over their part of the task: a plan that clipped them instead had the
        # arm ride a limit the robot cannot reach (its guards stop short of it) while the planned
        # base never moved to make up for it, and the perceptive laws waited there for good.
        u, _ = solve_within(self._resolver.solve, kin.jacobian_m, error, self._u0, *self._joint_room(dt),
                            passes=JOINT_LIMIT_PASSES)
        u, scale = saturate_whole_body(model, u, self._limits)
        scale = min(1.0, max(scale, 0.0))
        applied = scale * twist
        j00, j01, j10, j11 = self._ju
        u_l, u_r = u[:2].tolist()
        v = j00 * u_l + j01 * u_r
        omega = j10 * u_l + j11 * u_r
        self._base = integrate_base_pose(self._base, v, omega, dt)
        self._d += v * dt
        q_old = self._q
        q_new = u[2:] * dt
        q_new += q_old
        np.maximum(q_new, model.arm_lower, out=q_new)  # clip to the joint range
        np.minimum(q_new, model.arm_upper, out=q_new)
        qdot = q_new - q_old
        qdot /= dt
        self._q = q_new
        # Reference: exact integration of the (scaled) world-aligned twist over dt.
        step = applied * dt
        self._p_ref = self._p_ref + step[:3]
        self._rot_ref = pin.exp3(step[3:]) @ self._rot_ref
        self._quat_ref = quat_from_matrix(self._rot_ref)
        self._rot_ref = matrix_from_quat(self._quat_ref)  # stays orthonormal over long runs
        ds = scale * ds_nominal
        if ds < cfg.min_ds_m:
            return PushResult(True, False, self.backlog_s, "idle", scale)
        self._s += ds
        self._append((v, omega), qdot, ds / dt, applied)
        return PushResult(True, True, self.backlog_s, "ok", scale)

    def _joint_room(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocity bounds of the whole body over ``dt`` [s]: the base is free; an arm joint may
        move toward a limit until ``joint_margin_rad`` before it, and always away from it."""
        model, margin = self.model, self.config.joint_margin_rad
        low, high = self._room_low, self._room_high
        np.minimum((model.arm_lower + margin - self._q) / dt, 0.0, out=low[2:])
        np.maximum((model.arm_upper - margin - self._q) / dt, 0.0, out=high[2:])
        return low, high

    def _nullspace_term(self, jacobian_arm: np.ndarray) -> np.ndarray:
        """``nullspace_gradient`` of the current joints, from the arm Jacobian already computed.

        Args:
            jacobian_arm: (6, 7) arm Jacobian at the current configuration (any rotated frame).
        """
        resolver = self.config.resolver
        u0 = np.zeros(self.model.n_u)
        if resolver.manipulability_gain > 0.0:
            u0[2:] += resolver.manipulability_gain * self.model.manipulability_gradient_of_jacobian(jacobian_arm)
        if resolver.joint_limit_gain > 0.0:
            u0[2:] += resolver.joint_limit_gain * joint_limit_gradient(self.model, self._q)
        return u0
