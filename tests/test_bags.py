"""Bags of a lab's own robot: written here with rosbags from the real trials (and the 1 kHz simulator),
in every storage and message layout, then imported back."""

from __future__ import annotations

import numpy as np
import pytest

from contactbench.data.bags import BagOptions, bag_typestore, gap_count, read_bag
from contactbench.data.errors import FormatError, UnknownRobotError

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
        message, header=_header(store, stamp),
        measured_joint_state=_joint_state(store, stamp, names, recording.q[k], recording.dq[k], recording.tau_J[k]),
        desired_joint_state=_joint_state(store, stamp, names, recording.q_d[k], recording.dq_d[k], recording.tau_J_d[k]),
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


@pytest.fixture(scope="module")
def a4(real_trials):
    return real_trials["a4"].slice(0, 900)


def _same_signals(ours, source, rows=None):
    rows = slice(None) if rows is None else rows
    for name in ("q", "dq", "tau_J", "q_d", "dq_d", "tau_J_d", "tau_ext"):
        expected = getattr(source, name)
        if expected is None or getattr(ours, name) is None:
            continue
        np.testing.assert_array_equal(getattr(ours, name), expected[rows], err_msg=name)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_franka_ros2_robot_state_with_a_namespace(tmp_path, a4, storage):
    bag = write_ros2_bag(tmp_path / "fr3bag", a4, layout="robot_state", storage=storage, namespace="/fr3")
    [recording] = read_bag(bag)
    assert recording.meta.robot == "fr3" and recording.meta.extra["joint_names"][0] == "fr3_joint1"
    assert recording.meta.extra["namespace"] == "/fr3" and recording.meta.extra["start_time_ns"] == EPOCH
    assert recording.n_samples == a4.n_samples and recording.meta.extra["gaps"] == gap_count(a4)  # the trial's own
    _same_signals(recording, a4)
    np.testing.assert_allclose(recording.t, a4.t - a4.t[0], atol=1e-9)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_convenience_topics_with_drops_keep_gaps(tmp_path, a4, storage):
    rng = np.random.default_rng(0)
    dropped = set(rng.choice(np.arange(5, a4.n_samples - 5), size=a4.n_samples // 100, replace=False).tolist())
    names = [f"panda_joint{j}" for j in range(1, 8)]
    bag = write_ros2_bag(tmp_path / "bag", a4, layout="convenience", storage=storage, names=names,
                         drop={"desired_joint_states": dropped}, labels=True)
    [recording] = read_bag(bag)
    kept = np.array([k for k in range(a4.n_samples) if k not in dropped])
    assert recording.meta.robot == "panda" and recording.n_samples == kept.size
    assert recording.meta.extra["incomplete_samples_dropped"] == len(dropped)
    _same_signals(recording, a4, kept)
    np.testing.assert_array_equal(recording.contact, a4.contact[kept])  # labels from the std_msgs topic


def test_ros1_franka_state_bag_takes_the_same_path(tmp_path, a4):
    bag = write_ros1_bag(tmp_path / "trial.bag", a4)
    [recording] = read_bag(bag)
    assert recording.meta.robot == "panda" and recording.meta.extra["bag_layout"] == "franka_ros franka_states"
    _same_signals(recording, a4)


def test_one_khz_joint_states_of_another_robot(tmp_path):
    from contactbench.data.sim import DatasetSpec, SimulationConfig, simulate_job

    spec = DatasetSpec(seed=4, poses=("1",), gestures=("P",), recordings_per_gesture=1, touches_per_recording=2,
                       free_motion_recordings=0, config=SimulationConfig(fs_record=1000.0))
    source = simulate_job(spec, spec.jobs()[0])
    names = [f"j2s6s200_joint_{j}" for j in range(1, 8)]  # a 7-name list the table does not know
    bag = write_ros2_bag(tmp_path / "khz", source, layout="joint_states", storage="mcap", names=names)
    with pytest.raises(UnknownRobotError, match="give --robot"):
        read_bag(bag)
    [recording] = read_bag(bag, BagOptions(robot="panda"))
    assert abs(recording.fs - 1000.0) < 1.0 and recording.q_d is None and recording.tau_ext is None
    assert recording.meta.extra["joint_names"] == names  # kept, not renamed
    _same_signals(recording, source)


def test_a_long_gap_splits_and_several_robots_need_a_namespace(tmp_path, a4):
    from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: F401 (the helper writes one robot per call)

    late = a4.replace(t=np.where(np.arange(a4.n_samples) >= 400, a4.t + 1.0, a4.t))
    [first, second] = read_bag(write_ros2_bag(tmp_path / "gap", late, layout="robot_state", storage="mcap"))
    assert first.n_samples == 400 and second.n_samples == a4.n_samples - 400 and first.name.endswith("-1")
    with pytest.raises(FormatError, match="no robot state topic under namespace"):
        read_bag(tmp_path / "gap", BagOptions(namespace="/left"))


def test_compare_import_and_score_match_the_csv_path(tmp_path, real_trials):
    """The bag path gives the figures of the CSV path on the same real trials."""
    from typer.testing import CliRunner

    from conftest import trial_csv
    from contactbench.compare.cli import app

    runner = CliRunner()
    bags = tmp_path / "bags"
    bags.mkdir()
    for name in ("a4", "b6"):
        write_ros2_bag(bags / name, real_trials[name], layout="robot_state", storage="mcap", labels=True,
                       names=[f"panda_joint{j}" for j in range(1, 8)])
    imported = runner.invoke(app, ["import", str(bags), "--out", str(tmp_path / "from-bags"), "--pose", "1"])
    assert imported.exit_code == 0, imported.output
    runner.invoke(app, ["import", str(trial_csv("a4")), str(trial_csv("b6")), "--out", str(tmp_path / "from-csv")])
    scores = {}
    for source in ("from-bags", "from-csv"):
        out = tmp_path / f"{source}.json"
        result = runner.invoke(app, ["score", "franka-threshold", "--data", str(tmp_path / source), "--leave-one-out",
                                     "--json", str(out)])
        assert result.exit_code == 0, result.output
        import json

        scores[source] = json.loads(out.read_text())["summary"]["contact"]["pooled"]
    assert scores["from-bags"] == scores["from-csv"]
    inspect = runner.invoke(app, ["inspect", str(tmp_path / "from-bags" / "a4.mcap")])
    assert f"gaps        {gap_count(real_trials['a4'])} steps" in inspect.output and "starts at" in inspect.output
