"""Writers of franka_ros / franka_ros2 / plain joint-state bags from recordings, with rosbags.

Used by tests/test_bags.py and benchmarks/bag_layouts.py to build the bags a lab would record.
"""

from __future__ import annotations

import numpy as np

from contactbench.data.bags import bag_typestore

EPOCH = 1_734_200_000_000_000_000  # ns: a bag recorded in December 2024


def _stamps(recording, start=EPOCH):
    return np.round(recording.t * 1e9).astype(np.int64) + start


def _header(store, stamp):
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    return Header(stamp=Time(sec=int(stamp // 1_000_000_000), nanosec=int(stamp % 1_000_000_000)), frame_id="")


def _joint_state(store, stamp, names, position, velocity, effort):
    empty = np.zeros(0)
    return store.types["sensor_msgs/msg/JointState"](
        header=_header(store, stamp), name=list(names), position=empty if position is None else position,
        velocity=empty if velocity is None else velocity, effort=empty if effort is None else effort)


def write_ros2_bag(path, recording, *, layout, storage, namespace="", names=None, drop=None, labels=False, start=EPOCH):
    """A rosbag2 folder of ``recording`` in one of the franka_ros2 layouts.

    ``drop``: {topic ending: sample indices left out} (best-effort losses).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = bag_typestore()
    names = names or [f"fr3_joint{j}" for j in range(1, recording.n_joints + 1)]
    stamps = _stamps(recording, start)
    drop = drop or {}
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    base = f"{namespace}/franka_robot_state_broadcaster" if layout != "joint_states" else namespace
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        def add(topic, msgtype):
            return writer.add_connection(topic, msgtype, typestore=store)

        def put(connection, msgtype, stamp, message):
            writer.write(connection, int(stamp), bytes(store.serialize_cdr(message, msgtype)))

        if layout == "robot_state":
            msgtype = "franka_msgs/msg/FrankaRobotState"
            connection = add(f"{base}/robot_state", msgtype)
            blank = store.types[msgtype]
            for k, stamp in enumerate(stamps):
                message = _robot_state(store, blank, stamp, names, recording, k)
                put(connection, msgtype, stamp, message)
        else:
            topics = {"measured_joint_states": (recording.q, recording.dq, recording.tau_J)}
            if layout == "convenience":
                topics["desired_joint_states"] = (recording.q_d, recording.dq_d, recording.tau_J_d)
                topics["external_joint_torques"] = (None, None, recording.tau_ext)
            else:
                topics = {"joint_states": topics["measured_joint_states"]}
            connections = {t: add(f"{base}/{t}", "sensor_msgs/msg/JointState") for t in topics}
            for k, stamp in enumerate(stamps):
                for topic, (pos, vel, eff) in topics.items():
                    if k in drop.get(topic, ()):
                        continue
                    message = _joint_state(store, stamp, names, *(None if v is None else v[k] for v in (pos, vel, eff)))
                    put(connections[topic], "sensor_msgs/msg/JointState", stamp, message)
        if labels:
            connection = add(f"{namespace}/contact", "std_msgs/msg/UInt8")
            UInt8 = store.types["std_msgs/msg/UInt8"]
            for k in np.flatnonzero(np.r_[True, np.diff(recording.contact) != 0]):  # label changes only
                put(connection, "std_msgs/msg/UInt8", stamps[k], UInt8(data=int(recording.contact[k])))
    return path


def zero_message(store, msgtype):
    """A message of ``msgtype`` with every field zero (from the type store's field definitions)."""
    from rosbags.typesys.store import Nodetype

    def zero(node):
        kind, desc = node
        if kind == Nodetype.NAME:
            return zero_message(store, desc)
        if kind == Nodetype.BASE:
            name = desc[0]
            return "" if name == "string" else False if name == "bool" else 0.0 if name.startswith("float") else 0
        inner, size = desc
        if inner[0] == Nodetype.BASE and inner[1][0] not in ("string",):
            dtype = bool if inner[1][0] == "bool" else np.float64 if inner[1][0].startswith("float") else np.int64
            return np.zeros(size if kind == Nodetype.ARRAY else 0, dtype=dtype)
        return [zero(inner) for _ in range(size if kind == Nodetype.ARRAY else 0)]

    _, fields = store.fielddefs[msgtype]
    return store.types[msgtype](**{name: zero(node) for name, node in fields})


def _robot_state(store, Message, stamp, names, recording, k):
    """A FrankaRobotState with the recording's joint states and every other field zero."""
    import dataclasses

    message = zero_message(store, Message.__msgtype__)
    return dataclasses.replace(
        message,
        header=_header(store, stamp),
        measured_joint_state=_joint_state(store, stamp, names, recording.q[k], recording.dq[k], recording.tau_J[k]),
        desired_joint_state=_joint_state(
            store, stamp, names, recording.q_d[k], recording.dq_d[k], recording.tau_J_d[k]
        ),
        tau_ext_hat_filtered=_joint_state(store, stamp, names, None, None, recording.tau_ext[k]),
    )


def write_ros1_bag(path, recording, *, start=EPOCH):
    """A franka_ros (ROS 1) bag with FrankaState on /franka_state_controller/franka_states."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from contactbench.data.bags import FRANKA_MSGS

    store = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    for name in ("franka_msgs/msg/Errors", "franka_msgs/msg/FrankaState"):
        types.update(get_types_from_msg(FRANKA_MSGS[name], name))
    store.register(types)
    msgtype = "franka_msgs/msg/FrankaState"
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    import dataclasses

    blank = zero_message(store, msgtype)
    with Writer(path) as writer:
        connection = writer.add_connection("/franka_state_controller/franka_states", msgtype, typestore=store)
        for k, stamp in enumerate(_stamps(recording, start)):
            message = dataclasses.replace(
                blank, q=recording.q[k], dq=recording.dq[k], q_d=recording.q_d[k], dq_d=recording.dq_d[k],
                tau_J=recording.tau_J[k], tau_J_d=recording.tau_J_d[k], tau_ext_hat_filtered=recording.tau_ext[k],
                header=Header(seq=k, stamp=Time(sec=int(stamp // 1_000_000_000), nanosec=int(stamp % 1_000_000_000)),
                              frame_id=""))
            writer.write(connection, int(stamp), bytes(store.serialize_ros1(message, msgtype)))
    return path


def write_label_bag(path, recording, topic, values):
    """A ROS 2 joint-states bag of ``recording`` with an Int64 label topic: ``values`` at samples 0, 10, 20."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = bag_typestore()
    stamps = np.round(recording.t * 1e9).astype(np.int64) + EPOCH
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    State, Int64 = store.types["sensor_msgs/msg/JointState"], store.types["std_msgs/msg/Int64"]
    names = [f"panda_joint{j}" for j in range(1, recording.n_joints + 1)]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        labels = writer.add_connection(topic, "std_msgs/msg/Int64", typestore=store)
        for k, stamp in enumerate(stamps):
            header = Header(stamp=Time(sec=int(stamp // 10**9), nanosec=int(stamp % 10**9)), frame_id="")
            message = State(header=header, name=names, position=recording.q[k], velocity=recording.dq[k],
                            effort=recording.tau_J[k])
            writer.write(joints, int(stamp), bytes(store.serialize_cdr(message, "sensor_msgs/msg/JointState")))
        for k, value in zip((0, 10, 20), values):
            writer.write(labels, int(stamps[k]), bytes(store.serialize_cdr(Int64(data=value), "std_msgs/msg/Int64")))
    return path
