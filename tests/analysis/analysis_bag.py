"""Write small synthetic rosbag2 (MCAP) bags with the real message types (shared by the tests).

The run: the base drives at 0.2 m/s along its heading theta = 0.3 rad, standing still during the
base block [2, 3] s; the arm holds ``Q_ARM``. Sim time starts at ``T0``; unstamped topics are
received on a clock ``WALL_OFFSET_S`` ahead of sim time, and ``/clock`` maps one onto the other.
The plan is the EE path itself shifted ``OFFSET_M`` sideways (left of the heading) and turned
``YAW_OFFSET_RAD`` about z, so the contour and time errors are ``OFFSET_M`` and the yaw error is
``YAW_OFFSET_RAD`` at every sample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mm_description import robot_params

TS = get_typestore(Stores.ROS2_JAZZY)
T0 = 100.0  # s, sim time of the first sample
WALL_OFFSET_S = 5000.0  # s, receive clock - sim time
DURATION_S = 5.0
SPEED = 0.2  # m/s
HEADING = 0.3  # rad
OFFSET_M = 0.02
YAW_OFFSET_RAD = 0.05
BLOCK = (2.0, 3.0)  # s after T0
Q_ARM = np.array([0.1, 0.6, -0.2, 1.2, 0.3, 0.9, -0.4])  # rad
CMD_V, CMD_W, CMD_JOINT3 = 0.3, -0.1, 0.7

M = TS.types  # message classes by name


def travelled(tau: np.ndarray) -> np.ndarray:
    """Distance along the heading at tau = t - T0 [m] (stopped during BLOCK)."""
    tau = np.asarray(tau, dtype=float)
    moving = np.clip(tau, 0.0, BLOCK[0]) + np.clip(tau - BLOCK[1], 0.0, None)
    return SPEED * moving


def base_pose(tau: np.ndarray) -> np.ndarray:
    d = travelled(tau)
    return np.column_stack([d * np.cos(HEADING), d * np.sin(HEADING), np.full(d.shape, HEADING)])


def _time(seconds: float):
    sec = int(np.floor(seconds))
    return M["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def _header(seconds: float, frame: str = "odom"):
    return M["std_msgs/msg/Header"](stamp=_time(seconds), frame_id=frame)


def _quat(rotation: np.ndarray):
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return M["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))


def _multiarray(dims: list[tuple[str, int, int]], data: np.ndarray, offset: int = 0):
    layout = M["std_msgs/msg/MultiArrayLayout"](
        dim=[M["std_msgs/msg/MultiArrayDimension"](label=l, size=s, stride=st) for l, s, st in dims],
        data_offset=offset)
    return M["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.asarray(data, dtype=np.float64))


def _odometry(seconds: float, pose: np.ndarray):
    vec = M["geometry_msgs/msg/Vector3"]
    return M["nav_msgs/msg/Odometry"](
        header=_header(seconds), child_frame_id="base_link",
        pose=M["geometry_msgs/msg/PoseWithCovariance"](
            pose=M["geometry_msgs/msg/Pose"](
                position=M["geometry_msgs/msg/Point"](x=float(pose[0]), y=float(pose[1]), z=0.0),
                orientation=_quat(pin.utils.rotate("z", float(pose[2])))),
            covariance=np.zeros(36)),
        twist=M["geometry_msgs/msg/TwistWithCovariance"](
            twist=M["geometry_msgs/msg/Twist"](linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36)))


def ee_poses(tau: np.ndarray) -> list[pin.SE3]:
    """Independent FK of the synthetic motion: Pinocchio on the URDF, wheels locked at 0."""
    from mm_description import urdf_path

    params = robot_params()
    model = pin.buildModelFromUrdf(str(urdf_path()), pin.JointModelPlanar())
    data = model.createData()
    fid = model.getFrameId(params.ee_link)
    out = []
    for pose in base_pose(tau):
        q = pin.neutral(model)
        q[:4] = [pose[0], pose[1], np.cos(pose[2]), np.sin(pose[2])]
        for name, value in zip(params.arm_joints, Q_ARM):
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        out.append(data.oMf[fid].copy())
    return out


def write_bag(path: Path, *, skip: tuple[str, ...] = (), odom_topic: str = "/ground_truth/odom",
              chunk_rows: int = 40, drop_joint: str | None = None) -> Path:
    """Write the synthetic run into the bag directory ``path`` (must not exist); returns it."""
    params = robot_params()
    rate = 100.0  # Hz, joint states
    tau = np.arange(0.0, DURATION_S + 1e-9, 1.0 / rate)
    poses = base_pose(tau)
    # Names in a shuffled order, wheels mixed in.
    names = list(params.arm_joints[::-1]) + list(params.wheel_joints)
    positions = list(Q_ARM[::-1]) + [0.0] * len(params.wheel_joints)
    if drop_joint is not None:
        i = names.index(drop_joint)
        del names[i], positions[i]

    # Plan: EE path shifted left of the heading and turned about z, one row per 20 ms.
    tau_plan = np.arange(0.0, DURATION_S + 1e-9, 0.02)
    ee = ee_poses(tau_plan)
    normal = np.array([-np.sin(HEADING), np.cos(HEADING), 0.0])
    fields = ["t", "s", "foo", "ee_x", "ee_y", "ee_z", "ee_qx", "ee_qy", "ee_qz", "ee_qw"]
    rows = []
    for k, pose in enumerate(ee):
        p = pose.translation + OFFSET_M * normal
        q = pin.Quaternion(pin.utils.rotate("z", YAW_OFFSET_RAD) @ pose.rotation).coeffs()
        rows.append([T0 + tau_plan[k], travelled(tau_plan[k]), 42.0, *p, *q])
    rows_arr = np.array(rows)
    # travelled() stands still during the block: plan s must still be non-decreasing (it is) and
    # the plan's time follows the motion, so the time error equals the contour error.

    def wall_ns(seconds: float) -> int:
        return int(round((seconds + WALL_OFFSET_S) * 1e9))

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}

        def conn(topic: str, msgtype: str):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            return conns[topic]

        def write(topic: str, msgtype: str, seconds: float, msg) -> None:
            if topic in skip:
                return
            writer.write(conn(topic, msgtype), wall_ns(seconds), TS.serialize_cdr(msg, msgtype))

        for k in range(0, len(rows_arr), chunk_rows):  # the plan, then repeated (a restart)
            chunk = rows_arr[k:k + chunk_rows]
            msg = _multiarray([("rows", len(chunk), chunk.size), (",".join(fields), len(fields), len(fields))],
                              chunk.ravel(), offset=k)
            write("/mm/plan", "std_msgs/msg/Float64MultiArray", T0, msg)
        msg = _multiarray([("rows", 5, 50), (",".join(fields), 10, 10)], rows_arr[:5].ravel(), offset=0)
        write("/mm/plan", "std_msgs/msg/Float64MultiArray", T0 + 0.5, msg)

        for k, tk in enumerate(tau):
            now = T0 + tk
            write("/clock", "rosgraph_msgs/msg/Clock", now, M["rosgraph_msgs/msg/Clock"](clock=_time(now)))
            js = M["sensor_msgs/msg/JointState"](header=_header(now, ""), name=names,
                                                 position=np.array(positions, dtype=float),
                                                 velocity=np.zeros(len(names)), effort=np.zeros(0))
            write("/joint_states", "sensor_msgs/msg/JointState", now + 0.003, js)
            if k % 2 == 0:  # odometry at 50 Hz, stamped
                write(odom_topic, "nav_msgs/msg/Odometry", now + 0.004, _odometry(now, poses[k]))
                vec = M["geometry_msgs/msg/Vector3"]
                twist = M["geometry_msgs/msg/Twist"](linear=vec(x=CMD_V * (k > 0), y=0.0, z=0.0),
                                                      angular=vec(x=0.0, y=0.0, z=CMD_W))
                write("/cmd_vel", "geometry_msgs/msg/Twist", now, twist)
                cmd = np.zeros(7)
                cmd[2] = CMD_JOINT3
                arm = M["sensor_msgs/msg/JointState"](header=_header(0.0, ""), name=list(params.arm_joints[::-1]),
                                                      position=np.zeros(0), velocity=cmd[::-1].copy(),
                                                      effort=np.zeros(0))
                write("/arm/joint_velocity_command", "sensor_msgs/msg/JointState", now, arm)
                s = travelled(tk)
                ref = _multiarray([("stamp,s_star,s_b,s_a,s_plan_end,reason", 6, 6)],
                                  np.array([now, s, s + 0.01, s + 0.02, 1.0, 0.0]))
                write("/mm/perceptive_reference", "std_msgs/msg/Float64MultiArray", now, ref)
            if k % 10 == 0:
                blocked = BLOCK[0] <= tk < BLOCK[1]
                values = [M["diagnostic_msgs/msg/KeyValue"](key="base_blocked", value=str(blocked).lower()),
                          M["diagnostic_msgs/msg/KeyValue"](key="arm_blocked", value="false")]
                status = M["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name="sim", message="", hardware_id="",
                                                                   values=values)
                write("/sim/status", "diagnostic_msgs/msg/DiagnosticArray", now,
                      M["diagnostic_msgs/msg/DiagnosticArray"](header=_header(now, ""), status=[status]))
            if k % 20 == 0:  # the controller's status at 5 Hz: s_ref to 0.1 mm; WARN (safe state) at 4.0 s
                values = [M["diagnostic_msgs/msg/KeyValue"](key="s_ref", value=f"{travelled(tk):.4f}"),
                          M["diagnostic_msgs/msg/KeyValue"](key="plan_t0", value=repr(float(T0)))]
                status = M["diagnostic_msgs/msg/DiagnosticStatus"](level=1 if k == 400 else 0,
                                                                   name="mm/coordination_controller", message="",
                                                                   hardware_id="mm", values=values)
                write("/mm/status", "diagnostic_msgs/msg/DiagnosticArray", now,
                      M["diagnostic_msgs/msg/DiagnosticArray"](header=_header(now, ""), status=[status]))
            pose = ee[min(k // 2, len(ee) - 1)]
            desired = M["geometry_msgs/msg/PoseStamped"](header=_header(now), pose=M["geometry_msgs/msg/Pose"](
                position=M["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=float(tk)), orientation=_quat(np.eye(3))))
            write("/mm/ee_pose_desired", "geometry_msgs/msg/PoseStamped", now, desired)
    return path
