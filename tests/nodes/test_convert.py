"""Message conversions: round trips, any joint order, and every rejection path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mm_coordination.nodes.convert import (
    MessageError,
    base_from_odom,
    joints_from_msg,
    s_to_stamp,
    stamp_to_s,
    table_from_msg,
    table_label,
    table_msg,
)


def test_joints_in_any_order_with_extra_joints() -> None:
    msg = JointState(name=["w", "b", "a"], position=[9.0, 2.0, 1.0], velocity=[0.0, 0.2, 0.1])
    position, velocity = joints_from_msg(msg, ["a", "b"])
    assert position.tolist() == [1.0, 2.0]
    assert velocity.tolist() == [0.1, 0.2]


@pytest.mark.parametrize(
    "msg, match",
    [
        (JointState(name=["a"], position=[1.0]), "missing joints b"),
        (JointState(name=["a", "b"], position=[1.0]), "2 names but 1 positions"),
        (JointState(name=["a", "b"], position=[1.0, math.nan]), "non-finite position"),
        (JointState(name=["a", "b"], position=[1.0, 2.0], velocity=[0.0, math.inf]), "non-finite velocity"),
    ],
)
def test_bad_joint_states_are_rejected(msg: JointState, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        joints_from_msg(msg, ["a", "b"])


def test_odometry_pose_and_twist() -> None:
    msg = Odometry()
    msg.pose.pose.position.x, msg.pose.pose.position.y = 1.0, -2.0
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(0.4), math.cos(0.4)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = 0.3, -0.1
    pose, twist = base_from_odom(msg)
    assert pose == pytest.approx([1.0, -2.0, 0.8])
    assert twist == pytest.approx([0.3, -0.1])
    msg.pose.pose.orientation.w = 0.0
    msg.pose.pose.orientation.z = 0.0
    with pytest.raises(MessageError, match="quaternion norm"):
        base_from_odom(msg)
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = math.nan
    with pytest.raises(MessageError, match="non-finite"):
        base_from_odom(msg)


def test_table_round_trip_and_layout_checks() -> None:
    rows = np.arange(12.0).reshape(4, 3)
    msg = table_msg(["s", "t", "x"], rows, first_row=17)
    fields, decoded, first = table_from_msg(msg)
    assert fields == ["s", "t", "x"] and first == 17
    assert np.array_equal(decoded, rows)
    msg.data = msg.data[:-1]
    with pytest.raises(MessageError, match="do not fill"):
        table_from_msg(msg)
    with pytest.raises(MessageError, match="layout"):
        table_from_msg(Float64MultiArray())



def test_a_table_label_rides_in_a_third_dimension_of_size_one() -> None:
    msg = table_msg(["s", "t"], np.ones((3, 2)), first_row=4, label="plan_t0=0.25")
    assert [(d.size, d.stride) for d in msg.layout.dim] == [(3, 6), (2, 2), (1, 1)]
    fields, decoded, first = table_from_msg(msg)
    assert fields == ["s", "t"] and decoded.shape == (3, 2) and first == 4
    assert table_label(msg) == "plan_t0=0.25" and table_label(table_msg(["s"], np.ones((1, 1)))) == ""
    msg.layout.dim[2].size = 2
    with pytest.raises(MessageError, match="layout"):
        table_from_msg(msg)

def test_stamp_round_trip() -> None:
    msg = JointState()
    s_to_stamp(12.345678901, msg.header.stamp)
    assert stamp_to_s(msg.header.stamp) == pytest.approx(12.345678901, abs=1e-9)
