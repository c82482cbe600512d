"""The measured robot state as the nodes see it: latest /joint_states and /odom, validated.

Keeps the yaw unwrapped (plans store a continuous θ) and integrates the base's signed travelled
distance d from successive odometry poses. Pure bookkeeping over converted messages; the nodes
feed it and read it.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from mm_coordination.awake import AwakeClock
from mm_coordination.control import Measurement
from mm_coordination.nodes.convert import MessageError, base_from_odom, joints_from_msg, stamp_to_s
from mm_coordination.perceptive import TravelledDistance


MAX_ODOM_POSITION_M = 1.0e4  # m: farther odometry is a broken driver, not a robot (the laws need sane numbers)


class MeasuredState:
    """Latest validated measurements.

    Args:
        arm_joints: Arm joint names, in model order.
        max_odom_jump_m: An odometry step longer than this is rejected as a jump [m].
        odom_restart_gap_s: After a silence of /odom this long, the next pose is taken as the
            odometry restarting (a base driver restarted: wheel odometry may begin again at its
            origin, by a jump of any size), not checked for a jump; ``odom_restarts`` counts them [s].
            Only time this node was awake counts: a stall of the node itself is no silence of the
            driver (read as one, the node would drop its plan as one of the old frame while the
            others go on with it, and the robot would wait for good).
        awake_gap_s: The longest gap between two ticks (every message and :meth:`tick`) counted
            as awake (:class:`AwakeClock`) [s]. The nodes tick at 50-100 Hz: 0.2 s without a
            tick is the node stalled, and a stall cut into several gaps still counts little.

    Attributes:
        odom_restarts: Odometry restarts taken so far. A node holding a plan made in the old
            odometry frame must not track it any more (see :meth:`plan_in_frame`).
    """

    # A silence ends a stream: before it at least this many messages arrived. A driver that sends
    # one message at start-up and then waits is not restarting when its stream begins.
    STREAM_MIN_MESSAGES = 10

    def __init__(self, arm_joints: Sequence[str], max_odom_jump_m: float = 0.5,
                 odom_restart_gap_s: float = 1.0, awake_gap_s: float = 0.2) -> None:
        self.arm_joints = list(arm_joints)
        self.max_odom_jump_m = max_odom_jump_m
        self.odom_restart_gap_s = odom_restart_gap_s
        self.odom_restarts = 0
        self.t_odom_restart = -math.inf  # receive time of the last restart [s]
        # Receive time of the last /odom before the silence that ended in the last restart: plans
        # begun later are in the current odometry frame [s].
        self.t_frame_start = -math.inf
        self._t_odom_seen = -math.inf  # receive time of the last /odom message, even a rejected one; never decreasing [s]
        self._odom_streak = 0  # /odom messages since the last silence
        self._awake = AwakeClock(awake_gap_s)
        self.q_arm: np.ndarray | None = None
        self.qdot_arm: np.ndarray | None = None
        self.base_pose: np.ndarray | None = None  # (x, y, θ unwrapped)
        self.base_velocity = np.zeros(2)
        self.t_joints: float | None = None  # receive time (node clock) [s]
        self.t_odom: float | None = None
        self.stamp_joints: float | None = None  # header stamp [s]
        self._distance = TravelledDistance()

    @property
    def ready(self) -> bool:
        return self.q_arm is not None and self.base_pose is not None

    @property
    def d(self) -> float:
        return self._distance.d

    def anchor_distance(self, d: float) -> None:
        """Set the travelled distance to ``d`` [m] (the plan's d where the robot is now), so the
        measured d and the plan's d share one origin even when this node started late."""
        self._distance.d = float(d)

    def tick(self, now_s: float) -> None:
        """The node runs at ``now_s`` [s] (call it from a steady timer): it was awake to hear /odom."""
        self._awake.tick(now_s)

    def on_joint_states(self, msg: JointState, now_s: float) -> None:
        """Raises MessageError (the state keeps its previous value)."""
        self.tick(now_s)
        q, qdot = joints_from_msg(msg, self.arm_joints)
        self.q_arm, self.qdot_arm = q, qdot
        self.t_joints = now_s
        self.stamp_joints = stamp_to_s(msg.header.stamp)

    def on_odom(self, msg: Odometry, now_s: float, received_s: float | None = None) -> None:
        """Raises MessageError on bad values or a jump (the state keeps its previous value).

        The first pose after a silence of ``odom_restart_gap_s`` that ended a stream is an odometry
        restart (taken, counted: the plans held lie in the old frame); a jumped stream without a
        silence stays rejected, however long it lasts. The silence is measured between the times
        the messages were received (``received_s``, on the node's clock; default ``now_s``): behind
        a backlog on a loaded machine the callbacks of a silence's last message and of the next
        one run close together, and a restart read as a jump left the controller without a base.
        The time this node slept between the two receive times is no part of the silence (nor is
        a stale clock's: receive times never run backwards)."""
        self.tick(now_s)
        # Messages of one stream arrive in order: a receive time before the previous one is the
        # node's clock lagging (sim time not yet caught up after a stall: the wall age is then
        # taken from a stale now), not the message.
        seen = max(now_s if received_s is None else received_s, self._t_odom_seen)
        previous_seen, self._t_odom_seen = self._t_odom_seen, seen
        slept = self._awake.asleep_between(previous_seen, seen)
        after_silence = seen - previous_seen - slept >= self.odom_restart_gap_s
        restarted = after_silence and self._odom_streak >= self.STREAM_MIN_MESSAGES
        self._odom_streak = 1 if after_silence else self._odom_streak + 1
        pose, twist = base_from_odom(msg)
        if max(abs(pose[0]), abs(pose[1])) > MAX_ODOM_POSITION_M:
            raise MessageError(f"odom: position ({pose[0]:.3g}, {pose[1]:.3g}) m is beyond "
                               f"{MAX_ODOM_POSITION_M:g} m from the origin")
        if self.base_pose is not None and restarted:
            # The odometry restarted. Its jump may be small (a robot near its odometry origin):
            # whatever it is, the old frame is gone.
            self.odom_restarts += 1
            self.t_odom_restart = now_s
            self.t_frame_start = previous_seen
            self._distance = TravelledDistance(self._distance.d)
        elif self.base_pose is not None:
            jump = math.hypot(pose[0] - self.base_pose[0], pose[1] - self.base_pose[1])
            if jump > self.max_odom_jump_m:
                raise MessageError(f"odom: position jumped {jump:.3f} m in one message")
            previous = self.base_pose[2]
            pose[2] = previous + math.remainder(pose[2] - previous, 2.0 * math.pi)
        self.base_pose = pose
        self.base_velocity = twist
        self.t_odom = now_s
        self._distance.update_from_pose(pose)

    def plan_in_frame(self, plan_t0: float) -> bool:
        """Whether the plan named ``plan_t0`` (its start time, this node's clock) is in the current
        odometry frame: it began after the silence that ended in the last odometry restart (or
        there was none). Not after the restart itself: the nodes may each take a different message
        for the end of the silence (one gets the driver's lone start-up message, another not), and a
        plan begun at motion_plan's restart must count for a controller that saw its restart
        later. A plan's position cannot tell: wheel odometry restarts at the origin, where the old
        plan began too."""
        return plan_t0 > self.t_frame_start

    def measurement(self) -> Measurement | None:
        """The controller's view, timed by the older of the two sources; None until both arrived."""
        if not self.ready:
            return None
        assert self.t_joints is not None and self.t_odom is not None
        return Measurement(
            t=min(self.t_joints, self.t_odom),
            base_pose=self.base_pose.copy(),
            base_velocity=self.base_velocity.copy(),
            d=self.d,
            q_arm=self.q_arm.copy(),
        )
