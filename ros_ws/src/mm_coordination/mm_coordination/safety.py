"""Safety checks shared by the nodes (pure: no rclpy): discovery settings, joint limits,
singularities, one publisher per command topic.

The nodes call these and turn the verdicts into log lines, statuses and zero commands; the
policies are documented in docs/safety.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol
from xml.etree import ElementTree

import numpy as np

__all__ = [
    "JointLimitGuard",
    "LimitVerdict",
    "SingularityGuard",
    "SingularityVerdict",
    "condition_number",
    "discovery_warnings",
    "publisher_count_problem",
    "warn_discovery",
]


# ------------------------------------------------------------------------------------ discovery
def discovery_warnings(env: Mapping[str, str]) -> list[str]:
    """Why the ROS discovery settings in ``env`` could reach beyond this machine (case 23).

    The project's default is ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (set by scripts/env.sh and
    the tests), no static peers and a non-default domain id. Anything else is reported.

    Args:
        env: The process environment (``os.environ``).

    Returns:
        One sentence per problem; empty when discovery stays on loopback.
    """
    problems: list[str] = []
    scope = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    localhost_only = env.get("ROS_LOCALHOST_ONLY", "").strip()
    if localhost_only:
        problems.append(
            f"ROS_LOCALHOST_ONLY={localhost_only} is set: it is deprecated since Jazzy and ignored by "
            "some tools; use ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (scripts/env.sh) instead"
        )
    if scope in ("", "SYSTEM_DEFAULT"):
        if localhost_only != "1":
            problems.append(
                "ROS_AUTOMATIC_DISCOVERY_RANGE is " + (f"{scope}" if scope else "unset")
                + ": discovery reaches the whole subnet; set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
            )
    elif scope == "SUBNET":
        problems.append("ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: discovery reaches the whole subnet; "
                        "set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
    elif scope not in ("LOCALHOST", "OFF"):
        problems.append(f"ROS_AUTOMATIC_DISCOVERY_RANGE={scope} is not a known value (the middleware may "
                        "fall back to subnet discovery); set LOCALHOST")
    peers = env.get("ROS_STATIC_PEERS", "").strip()
    if peers:
        problems.append(f"ROS_STATIC_PEERS={peers}: discovery also reaches these hosts")
    domain = env.get("ROS_DOMAIN_ID", "").strip()
    if domain in ("", "0"):
        problems.append("ROS_DOMAIN_ID is " + (domain or "unset")
                        + " (the default domain every ROS machine shares); use a project domain id")
    for name in ("CYCLONEDDS_URI", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                 "FASTDDS_ENVIRONMENT_FILE", "NDDSHOME_QOS_PROFILES"):
        value = env.get(name, "").strip()
        if not value:
            continue
        why = "may widen discovery (peers, interfaces)"
        if name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
            why = fastdds_profile_problem(value) or ""
        if why:
            problems.append(f"{name} is set: a middleware profile {why}")
    return problems


# The Fast DDS profile elements that cannot widen discovery: only a participant's lease (the
# project's config/fastdds.xml). Anything else (peers, locators, interfaces, transports, discovery
# servers) is reported.
_LEASE_ONLY = {"profiles", "participant", "rtps", "builtin", "discovery_config", "leaseDuration",
               "leaseAnnouncement", "sec", "nanosec"}


def fastdds_profile_problem(path: str) -> str | None:
    """Why the Fast DDS XML profile at ``path`` may widen discovery, or None if it sets only the
    participant lease."""
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as error:
        return f"cannot be read ({error.__class__.__name__}), so it may widen discovery"
    extra = sorted({element.tag.rsplit("}", 1)[-1] for element in root.iter()} - _LEASE_ONLY)
    if extra:
        return f"sets {', '.join(extra[:4])}{' ...' if len(extra) > 4 else ''}: it may widen discovery"
    return None


class _Logger(Protocol):
    def warning(self, message: str) -> object: ...


def warn_discovery(logger: _Logger, env: Mapping[str, str]) -> list[str]:
    """Log every problem of :func:`discovery_warnings` as one loud warning each (node start-up).

    Args:
        logger: An rclpy logger (anything with ``warning(str)``).
        env: The process environment.

    Returns:
        The problems logged.
    """
    problems = discovery_warnings(env)
    for problem in problems:
        logger.warning(f"DISCOVERY NOT LOCALHOST-ONLY: {problem}")
    return problems


# ------------------------------------------------------------------------- one publisher per topic
def publisher_count_problem(topic: str, count: int, allowed: int = 1) -> str | None:
    """The verdict of the one-publisher rule on a command topic (case 13).

    Args:
        topic: Topic name.
        count: Publishers seen in the ROS graph.
        allowed: Largest acceptable count.

    Returns:
        A message for the log and the status when motion must be refused, else None.
    """
    if count > allowed:
        return f"{count} publishers on {topic} (at most {allowed} allowed): motion refused until resolved"
    return None


# -------------------------------------------------------------------------------- joint limits
@dataclass(frozen=True)
class LimitVerdict:
    """Result of :meth:`JointLimitGuard.apply`.

    Attributes:
        qdot: (n,) filtered joint velocities [rad/s].
        stopped: Indices of the joints whose motion toward a limit was reduced.
    """

    qdot: np.ndarray
    stopped: tuple[int, ...]


class JointLimitGuard:
    """Stops motion toward a joint limit at a margin inside it (case 9).

    A joint may move toward its limit at most at ``(distance to the margin) / braking_time_s``, so
    it brakes exponentially and comes to rest at the margin; inside the margin motion toward the
    limit is zero. Motion away from the limit is never reduced, so the robot can always leave.

    Args:
        lower: (n,) lower position limits [rad].
        upper: (n,) upper position limits [rad].
        margin_rad: Distance from each limit where motion stops [rad].
        braking_time_s: Time constant of the approach to the margin [s].

    Raises:
        ValueError: inconsistent limits or a non-positive margin or braking time.
    """

    def __init__(self, lower: Sequence[float], upper: Sequence[float], margin_rad: float = 0.05,
                 braking_time_s: float = 0.1) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        if self.lower.shape != self.upper.shape or not np.all(self.upper - self.lower > 2.0 * margin_rad):
            raise ValueError("joint limits must have one shape and leave room for both margins")
        if not (math.isfinite(margin_rad) and margin_rad > 0.0):
            raise ValueError(f"margin_rad must be finite and > 0, got {margin_rad}")
        if not (math.isfinite(braking_time_s) and braking_time_s > 0.0):
            raise ValueError(f"braking_time_s must be finite and > 0, got {braking_time_s}")
        self.margin_rad = float(margin_rad)
        self.braking_time_s = float(braking_time_s)

    def bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(low, high): the joint velocities [rad/s] this guard lets through at the positions ``q``
        (finite ``q``); low <= 0 <= high."""
        q = np.asarray(q, dtype=float)
        high = np.maximum((self.upper - self.margin_rad - q) / self.braking_time_s, 0.0)
        low = np.minimum((self.lower + self.margin_rad - q) / self.braking_time_s, 0.0)
        return low, high

    def apply(self, q: np.ndarray, qdot: np.ndarray) -> LimitVerdict:
        """Filter a joint velocity command.

        Args:
            q: (n,) measured joint positions [rad].
            qdot: (n,) commanded joint velocities [rad/s].

        Returns:
            The filtered command and the joints that were stopped. A non-finite ``q`` or ``qdot``
            gives a zero command with every joint reported.
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        if q.shape != self.lower.shape or qdot.shape != self.lower.shape or not (
            np.all(np.isfinite(q)) and np.all(np.isfinite(qdot))
        ):
            return LimitVerdict(np.zeros(self.lower.shape), tuple(range(self.lower.size)))
        low, high = self.bounds(q)
        out = np.clip(qdot, low, high)
        # Report a joint only when it is close to its margin (the braking zone), not for every
        # small clip far from the limit.
        near = (q >= self.upper - 2.0 * self.margin_rad) | (q <= self.lower + 2.0 * self.margin_rad)
        stopped = tuple(int(i) for i in np.flatnonzero((out != qdot) & near))
        return LimitVerdict(out, stopped)


# --------------------------------------------------------------------------------- singularities
def condition_number(jacobian: np.ndarray) -> float:
    """Condition number sigma_max / sigma_min of a Jacobian (inf when rank deficient or not finite)."""
    jacobian = np.asarray(jacobian, dtype=float)
    if not np.all(np.isfinite(jacobian)):
        return math.inf
    sigma = np.linalg.svd(jacobian, compute_uv=False)
    if sigma[-1] <= 1e-12 * max(sigma[0], 1e-300):
        return math.inf
    return float(sigma[0] / sigma[-1])


@dataclass(frozen=True)
class SingularityVerdict:
    """Result of :meth:`SingularityGuard.factor`.

    Attributes:
        scale: Factor for the part of the arm command that raises the condition number, in [0, 1].
        state: ``"ok"``, ``"slowing"`` or ``"halted"``.
        condition: The current condition number.
    """

    scale: float
    state: str
    condition: float


class SingularityGuard:
    """Slows, then halts, motion that drives the arm into a singularity (case 10).

    While the condition number rises (the commanded motion increases it), the motion that raises
    it is scaled by ``(cond_halt - cond) / (cond_halt - cond_slow)`` clipped to [0, 1]: full speed
    below ``cond_slow``, zero at and beyond ``cond_halt``. Motion that lowers the condition number
    is not scaled, so the robot can always back out. (``ControlCycle`` applies the scale to the
    command's component along the condition number's gradient.)

    Args:
        cond_slow: Condition number where slowing starts [-].
        cond_halt: Condition number where motion into the singularity stops [-].

    Raises:
        ValueError: ``cond_slow`` is not in [1, cond_halt).
    """

    def __init__(self, cond_slow: float = 50.0, cond_halt: float = 150.0) -> None:
        if not (math.isfinite(cond_slow) and math.isfinite(cond_halt) and 1.0 <= cond_slow < cond_halt):
            raise ValueError(f"need 1 <= cond_slow < cond_halt, got {cond_slow}, {cond_halt}")
        self.cond_slow = float(cond_slow)
        self.cond_halt = float(cond_halt)

    def factor(self, cond_now: float, cond_next: float) -> SingularityVerdict:
        """The scale for a command.

        Args:
            cond_now: Condition number at the measured configuration [-].
            cond_next: Condition number a short time ahead along the command [-].

        Returns:
            The verdict; NaN inputs count as a singularity (halted).
        """
        if math.isnan(cond_now) or math.isnan(cond_next):
            return SingularityVerdict(0.0, "halted", math.inf)
        if cond_now <= self.cond_slow or cond_next < cond_now:
            return SingularityVerdict(1.0, "ok", cond_now)
        scale = (self.cond_halt - cond_now) / (self.cond_halt - self.cond_slow)
        scale = min(1.0, max(0.0, scale))
        return SingularityVerdict(scale, "halted" if scale == 0.0 else "slowing", cond_now)
