"""ROS 2 bags as a bench records them, written by rosbags (not by softmpc), for the tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_HUMBLE)


def _stamp(ns: int) -> object:
    time = STORE.types["builtin_interfaces/msg/Time"]
    return STORE.types["std_msgs/msg/Header"](
        stamp=time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""
    )


def write_bag(
    folder: Path,
    record: object,
    *,
    storage: StoragePlugin = StoragePlugin.SQLITE3,
    joint_topics: tuple[str, ...] = ("/finger/joint_states",),
    names: tuple[str, ...] = ("bend_a", "bend_b"),
    input_topic: str = "/finger/effort_commands",
    origin_ns: int = 1_766_000_000 * 10**9,
) -> None:
    """A bag as a ROS 2 bench records it: JointState (stamped from an epoch origin, received
    0.1 ms later) and Float64MultiArray commands, received 0.2 ms after each sample."""
    joint_state = STORE.types["sensor_msgs/msg/JointState"]
    array = STORE.types["std_msgs/msg/Float64MultiArray"]
    layout = STORE.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    t, q, u, dq = record.t, record.q, record.u, record.dq  # type: ignore[attr-defined]
    with Writer(folder, version=9, storage_plugin=storage) as writer:
        joints = [writer.add_connection(topic, joint_state.__msgtype__, typestore=STORE)
                  for topic in joint_topics]  # fmt: skip
        command = writer.add_connection(input_topic, array.__msgtype__, typestore=STORE)
        for k in range(t.shape[0]):
            ns = origin_ns + round(t[k] * 1e9)
            received = origin_ns + round(t[0] * 1e9) + k * 1_000_000 + 100_000
            state = joint_state(
                header=_stamp(ns),
                name=list(names),
                position=q[k],
                velocity=dq[k],
                effort=np.empty(0),
            )
            data = STORE.serialize_cdr(state, joint_state.__msgtype__)
            for connection in joints:
                writer.write(connection, received, data)
            sent = array(layout=layout, data=u[k])
            writer.write(command, received + 100_000, STORE.serialize_cdr(sent, array.__msgtype__))
