"""A lab's own bags: franka_ros / franka_ros2 / plain ``/joint_states`` recordings into `Recording` objects.

Read with rosbags, whatever the container: a ROS 2 bag folder (``metadata.yaml``
with sqlite3 ``.db3`` or ``.mcap`` storage), a bare ``.db3`` or ``.mcap`` file, or a
ROS 1 ``.bag``. The message layouts recognised, by topic (any namespace in front):

- ``.../franka_robot_state_broadcaster/robot_state``: franka_msgs/msg/FrankaRobotState (measured/desired joint
  state, tau_ext_hat_filtered);
- ``.../franka_robot_state_broadcaster/measured_joint_states`` (+ ``desired_joint_states``,
  ``external_joint_torques``): sensor_msgs/msg/JointState, the broadcaster's convenience topics;
- ``.../franka_state_controller/franka_states``: franka_msgs/FrankaState (ROS 1; flat q, dq, q_d, dq_d, tau_J,
  tau_J_d, tau_ext_hat_filtered);
- ``.../joint_states``: sensor_msgs/msg/JointState (q, dq, tau_J only: other robots);
- ``.../contactbench/labels``, ``.../contact``, ``.../gesture``: contactbench or std_msgs integers/bools (labels,
  where present).

Samples are aligned by header stamp (the log time where a message has no header).
A sample is kept only where every signal topic has a message at its stamp: a
message dropped by best-effort transport leaves a gap, never an invented sample.
Gaps are counted (``meta.extra["gaps"]``, ``"missing_samples"``); a gap longer than
``max_gap`` splits the bag into several recordings. Stamps stay absolute
(``meta.extra["start_time_ns"]``). The robot comes from the joint names where it
can (``fr3_joint*`` is the FR3, ``panda_joint*`` or franka_ros2's ``fer_joint*`` the
Panda) or from ``robot``/``urdf``; names are kept (``meta.extra["joint_names"]``),
never renamed.

MCAP storage is read by whole topics (`data.mcap_columns.scan_mcap`, chunk by chunk, no object per
message) where every message of a topic has one layout; other storage and other bags go through
rosbags message by message, with the same samples, labels and errors.

franka_msgs definitions are registered from the field lists of franka_ros2 (v2.5.0)
and franka_ros for bags that do not embed their own; definitions a bag carries
always win.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.data.errors import FormatError, RecordingError, UnknownRobotError
from contactbench.data.recording import Recording, RecordingMeta, adopting
from contactbench.data.robots import DEFAULT_ROBOT, ROBOTS, RobotSpec, robot_for_joint_names, robot_spec, spec_for_urdf

ROBOT_STATE = "franka_robot_state_broadcaster/robot_state"
MEASURED = "franka_robot_state_broadcaster/measured_joint_states"
DESIRED = "franka_robot_state_broadcaster/desired_joint_states"
EXTERNAL = "franka_robot_state_broadcaster/external_joint_torques"
FRANKA_STATES = "franka_state_controller/franka_states"
JOINT_STATES = "joint_states"
LABELS = "contactbench/labels"
LABEL_ENDINGS = {"contact": "contact", "contact_label": "contact", "gesture": "gesture", "gesture_label": "gesture"}
STD_LABEL_TYPES = ("std_msgs/msg/Bool", "std_msgs/msg/UInt8", "std_msgs/msg/Int8", "std_msgs/msg/Int32",
                   "std_msgs/msg/UInt32", "std_msgs/msg/Int64")

DEFAULT_MAX_GAP = 0.05  # s

# franka_msgs definitions (field lists of franka_ros2 v2.5.0 and franka_ros), the fallback for bags without them
_ERRORS_FIELDS = (
    "joint_position_limits_violation cartesian_position_limits_violation self_collision_avoidance_violation "
    "joint_velocity_violation cartesian_velocity_violation force_control_safety_violation joint_reflex "
    "cartesian_reflex max_goal_pose_deviation_violation max_path_pose_deviation_violation "
    "cartesian_velocity_profile_safety_violation joint_position_motion_generator_start_pose_invalid "
    "joint_motion_generator_position_limits_violation joint_motion_generator_velocity_limits_violation "
    "joint_motion_generator_velocity_discontinuity joint_motion_generator_acceleration_discontinuity "
    "cartesian_position_motion_generator_start_pose_invalid cartesian_motion_generator_elbow_limit_violation "
    "cartesian_motion_generator_velocity_limits_violation cartesian_motion_generator_velocity_discontinuity "
    "cartesian_motion_generator_acceleration_discontinuity cartesian_motion_generator_elbow_sign_inconsistent "
    "cartesian_motion_generator_start_elbow_invalid cartesian_motion_generator_joint_position_limits_violation "
    "cartesian_motion_generator_joint_velocity_limits_violation "
    "cartesian_motion_generator_joint_velocity_discontinuity "
    "cartesian_motion_generator_joint_acceleration_discontinuity cartesian_position_motion_generator_invalid_frame "
    "force_controller_desired_force_tolerance_violation controller_torque_discontinuity start_elbow_sign_inconsistent "
    "communication_constraints_violation power_limit_violation joint_p2p_insufficient_torque_for_planning "
    "tau_j_range_violation instability_detected"
).split()
FRANKA_MSGS: dict[str, str] = {
    "franka_msgs/msg/Errors": "\n".join(f"bool {name}" for name in _ERRORS_FIELDS),
    "franka_msgs/msg/CollisionIndicators": "\n".join([
        *(f"geometry_msgs/Vector3 is_cartesian_{kind}" for kind in
          ("linear_collision", "angular_collision", "linear_contact", "angular_contact")),
        "float64[7] is_joint_collision", "float64[7] is_joint_contact",
    ]),
    "franka_msgs/msg/Elbow": "\n".join(f"float64[2] {name}" for name in (
        "position", "desired_position", "commanded_position", "commanded_velocity", "commanded_acceleration")),
    "franka_msgs/msg/FrankaRobotState": "\n".join([
        "std_msgs/Header header", "CollisionIndicators collision_indicators",
        "sensor_msgs/JointState measured_joint_state", "sensor_msgs/JointState desired_joint_state",
        "sensor_msgs/JointState measured_joint_motor_state", "float64[7] ddq_d", "float64[7] dtau_j",
        "sensor_msgs/JointState tau_ext_hat_filtered", "Elbow elbow",
        "geometry_msgs/WrenchStamped k_f_ext_hat_k", "geometry_msgs/WrenchStamped o_f_ext_hat_k",
        "geometry_msgs/InertiaStamped inertia_ee", "geometry_msgs/InertiaStamped inertia_load",
        "geometry_msgs/InertiaStamped inertia_total",
        *(f"geometry_msgs/PoseStamped {name}" for name in ("o_t_ee", "o_t_ee_d", "o_t_ee_c", "f_t_ee", "ee_t_k")),
        "geometry_msgs/TwistStamped o_dp_ee_d", "geometry_msgs/TwistStamped o_dp_ee_c",
        "geometry_msgs/AccelStamped o_ddp_ee_c", "float64 time", "float64 control_command_success_rate",
        "uint8 robot_mode", "Errors current_errors", "Errors last_motion_errors",
    ]),
    "franka_msgs/msg/FrankaState": "\n".join([
        "std_msgs/Header header", "float64[6] cartesian_collision", "float64[6] cartesian_contact",
        *(f"float64[7] {name}" for name in ("q", "q_d", "dq", "dq_d", "theta", "dtheta", "tau_J", "dtau_J", "tau_J_d")),
        "float64[6] K_F_ext_hat_K", "float64[2] elbow", "float64[2] elbow_d", "float64[7] joint_collision",
        "float64[7] joint_contact", "float64[6] O_F_ext_hat_K", "float64[7] tau_ext_hat_filtered", "float64 m_ee",
        "float64[3] F_x_Cee", "float64[9] I_ee", "float64 m_load", "float64[3] F_x_Cload", "float64[9] I_load",
        "float64 m_total", "float64[3] F_x_Ctotal", "float64[9] I_total",
        *(f"float64[16] {name}" for name in ("O_T_EE", "O_T_EE_d", "F_T_EE", "EE_T_K")),
        "float64 time", "float64 control_command_success_rate", "uint8 robot_mode",
        "franka_msgs/Errors current_errors", "franka_msgs/Errors last_motion_errors",
    ]),
}


def bag_typestore():
    """ROS 2 Humble types, contactbench's messages and franka_msgs (the fallback definitions)."""
    from contactbench.data.mcap_io import typestore

    return typestore(tuple(FRANKA_MSGS.items()))


@dataclass(frozen=True)
class BagOptions:
    """How to read a bag: which robot, which namespace, and what the user says about the trial.

    Parameters
    ----------
    namespace : str, optional
        The robot's topic namespace when the bag holds several (e.g. ``"/fr3"``).
    robot : str, optional
        A robot of the table; default: from the joint names.
    urdf : str, optional
        Any robot's URDF instead of a table entry.
    hand : bool, optional
        Whether a hand is mounted (default: the table's).
    payload_kg : float
        Payload beyond the hand, kg.
    pose, trial, name : str, optional
        Metadata of the recording (``name`` defaults to the bag's file name).
    max_gap : float
        Seconds: a longer gap between samples splits the recording.
    """

    namespace: str | None = None
    robot: str | None = None
    urdf: str | None = None
    hand: bool | None = None
    payload_kg: float = 0.0
    pose: str | None = None
    trial: str | None = None
    name: str | None = None
    max_gap: float = DEFAULT_MAX_GAP


def is_bag(path: Path) -> bool:
    """A ROS 2 bag folder, a ROS 1 ``.bag`` or a bare ``.db3`` (a bare ``.mcap`` is told apart by `read_mcap`)."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or (
        path.is_file() and path.suffix in (".bag", ".db3")
    )


def read_bag(path: str | Path, options: BagOptions = BagOptions()) -> list[Recording]:
    """The recordings of a bag (several where a gap longer than ``options.max_gap`` splits it)."""
    from rosbags.highlevel import AnyReader

    from contactbench.data.mcap_io import verify_crcs

    path = Path(path)
    if not path.exists():
        raise FormatError(f"{path}: no such bag")
    try:  # whole topics from the MCAP chunks where the bag allows it; anything else, errors included, below
        with AnyReader([path], default_typestore=bag_typestore()) as reader:
            layout, namespace, roles = _choose_layout(path, reader.connections, options.namespace)
            columns = _scan(path, reader, roles)
    except Exception:
        columns = None
    if columns is None:
        for part in ([path] if path.suffix == ".mcap" else sorted(path.glob("*.mcap")) if path.is_dir() else []):
            verify_crcs(part)
        try:
            with AnyReader([path], default_typestore=bag_typestore()) as reader:
                layout, namespace, roles = _choose_layout(path, reader.connections, options.namespace)
                streams = _decode(path, reader, roles)
        except (FormatError, UnknownRobotError):
            raise
        except Exception as exc:  # rosbags raises several types for damaged or foreign files
            raise FormatError(f"{path}: not a readable bag ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    try:
        if columns is not None:
            return _columnar_recordings(path, layout, namespace, columns, options)
        return _recordings(path, layout, namespace, streams, options)
    except RecordingError as exc:  # values beyond the robot, time going back: name the bag
        raise FormatError(f"{path}: {exc}") from None


# --------------------------------------------------------------------- topics
def _split(topic: str, ending: str) -> str | None:
    """The namespace in front of ``ending`` in ``topic`` (``""`` for none), or None when it does not end so."""
    topic = "/" + topic.strip("/")
    if topic == "/" + ending:
        return ""
    if topic.endswith("/" + ending):
        return topic[: -len(ending) - 1]
    return None


def _choose_layout(path: Path, connections, wanted: str | None):
    """The richest layout the bag holds, its namespace, and {role: connection}."""
    wanted = None if wanted is None else "/" + wanted.strip("/") if wanted.strip("/") else ""
    layouts = (
        ("franka_ros2 robot_state", {"state": ROBOT_STATE}),
        ("franka_ros franka_states", {"state": FRANKA_STATES}),
        ("franka_ros2 joint-state topics", {"measured": MEASURED, "desired": DESIRED, "external": EXTERNAL}),
        ("joint_states", {"measured": JOINT_STATES}),
    )
    for layout, roles in layouts:
        found: dict[str, dict[str, Any]] = {}
        for connection in connections:
            for role, ending in roles.items():
                namespace = _split(connection.topic, ending)
                if namespace is not None:
                    found.setdefault(namespace, {})[role] = connection
        key = "state" if "state" in roles else "measured"
        found = {ns: r for ns, r in found.items() if key in r}
        if not found:
            continue
        if wanted is not None:
            if wanted not in found:
                continue
            namespace = wanted
        elif len(found) > 1:
            names = ", ".join(repr(ns or "/") for ns in sorted(found))
            raise FormatError(f"{path}: several robots ({names}); pick one with --namespace")
        else:
            namespace = next(iter(found))
        chosen = found[namespace]
        for connection in connections:  # labels under the same namespace, or at the root
            for ending, role in (*((LABELS, "labels"),), *((e, r) for e, r in LABEL_ENDINGS.items())):
                ns = _split(connection.topic, ending)
                if ns in (namespace, "") and (role == "labels" or connection.msgtype in STD_LABEL_TYPES):
                    chosen.setdefault(role, connection)
        return layout, namespace, chosen
    topics = ", ".join(sorted({c.topic for c in connections})) or "none"
    where = f" under namespace {wanted!r}" if wanted is not None else ""
    raise FormatError(f"{path}: no robot state topic{where} (topics: {topics}); expected robot_state, "
                      "franka_states, measured_joint_states or joint_states")


def _stamp(message, log_time: int) -> int:
    header = getattr(message, "header", None)
    if header is None:
        return int(log_time)
    stamp = header.stamp
    value = int(getattr(stamp, "sec", 0)) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))
    return value if value > 0 else int(log_time)


def _joint_state(message) -> dict[str, Any]:
    return {"names": tuple(message.name), "position": np.asarray(message.position, dtype=np.float64),
            "velocity": np.asarray(message.velocity, dtype=np.float64),
            "effort": np.asarray(message.effort, dtype=np.float64)}


def _decode(path: Path, reader, roles: dict[str, Any]) -> dict[str, dict[int, dict[str, Any]]]:
    """{role: {stamp: fields}} for the chosen connections; a repeated stamp keeps its first message."""
    by_id = {id(c): role for role, c in roles.items()}
    streams: dict[str, dict[int, dict[str, Any]]] = {role: {} for role in roles}
    duplicates = 0
    for connection, log_time, raw in reader.messages(connections=list(roles.values())):
        role = by_id[id(connection)]
        message = reader.deserialize(raw, connection.msgtype)
        stamp = _stamp(message, log_time)
        if stamp in streams[role]:
            duplicates += 1
            continue
        streams[role][stamp] = _fields(role, connection.msgtype, message)
    streams["_duplicates"] = {0: {"count": duplicates}}
    return streams


#: Fields of the columnar path per message type: {our name: field path in the message}.
_COLUMNS = {
    "sensor_msgs/msg/JointState": {"position": "position", "velocity": "velocity", "effort": "effort"},
    "franka_msgs/msg/FrankaRobotState": {
        "q": "measured_joint_state.position", "dq": "measured_joint_state.velocity",
        "tau_J": "measured_joint_state.effort", "q_d": "desired_joint_state.position",
        "dq_d": "desired_joint_state.velocity", "tau_J_d": "desired_joint_state.effort",
        "tau_ext": "tau_ext_hat_filtered.effort"},
    "contactbench_msgs/msg/ContactLabel": {"contact": "contact", "gesture": "gesture"},
    **{msgtype: {"data": "data"} for msgtype in STD_LABEL_TYPES},
}
_NAMES = {"sensor_msgs/msg/JointState": ("name", "names"),
          "franka_msgs/msg/FrankaRobotState": ("measured_joint_state.name", "names")}


@dataclass
class _Role:
    """One role's messages as columns: stamps (sorted, unique; the first message of a repeated stamp kept)."""

    stamps: np.ndarray
    values: dict[str, np.ndarray]
    names: tuple[str, ...]
    desired_names: tuple[str, ...] = ()


def _scan(path: Path, reader, roles: dict[str, Any]) -> dict[str, Any] | None:
    """The chosen connections as `_Role` columns, straight from the MCAP chunks (`data.mcap_columns.scan_mcap`).

    None (the message-by-message `_decode` then reads the bag) unless the bag is MCAP storage whose
    chosen topics are one connection each, of types `_COLUMNS` knows, every message of a topic one
    layout, log times increasing, and as many messages as the bag's index counts.
    """
    from contactbench.data.mcap_columns import TopicColumns, scan_mcap

    files = [path] if path.suffix == ".mcap" else sorted(path.glob("*.mcap")) if path.is_dir() else []
    if not files or any(c.msgtype not in _COLUMNS for c in roles.values()):
        return None
    topics = [c.topic for c in roles.values()]
    if len(set(topics)) != len(topics) or sum(c.topic in topics for c in reader.connections) != len(topics):
        return None
    counts = {c.topic: c.msgcount if len(files) == 1 else None for c in roles.values()}
    types = {c.topic: c.msgtype for c in roles.values()}
    parts: dict[str, list[TopicColumns]] = {topic: [] for topic in topics}
    for file in files:
        found = {topic: TopicColumns(reader.typestore, types[topic], counts[topic]) for topic in topics}
        if not scan_mcap(file, found):
            return None
        for topic, decoder in found.items():
            if len(decoder):
                parts[topic].append(decoder)
    result: dict[str, Any] = {"_duplicates": 0}
    for role, connection in roles.items():
        pieces = parts[connection.topic]
        if sum(map(len, pieces)) != connection.msgcount or any(
            p.layout.size != pieces[0].layout.size or p.strings != pieces[0].strings for p in pieces):
            return None
        if not pieces:
            result[role] = _Role(np.zeros(0, np.int64), {}, ())
            continue
        def joined(field: str, pieces=pieces) -> np.ndarray:
            return pieces[0].column(field) if len(pieces) == 1 else np.concatenate([p.column(field) for p in pieces])

        log_times = np.concatenate([p.times() for p in pieces])
        if not np.all(np.diff(log_times) > 0):
            return None  # files out of time order: rosbags merges them
        column = {name: joined(field) for name, field in _COLUMNS[connection.msgtype].items()}
        strings = pieces[0].strings
        if "header.stamp.sec" in pieces[0].layout.leaves:
            stamps = joined("header.stamp.sec").astype(np.int64) * 1_000_000_000
            stamps += joined("header.stamp.nanosec")
            stamps = np.where(stamps > 0, stamps, log_times)
        else:
            stamps = log_times
        unique, first = np.unique(stamps, return_index=True)
        result["_duplicates"] += int(stamps.size - unique.size)

        def names_of(prefix: str, strings=strings) -> tuple[str, ...]:
            return tuple(strings[key] for key in sorted(
                (k for k in strings if k.startswith(prefix + "[")), key=lambda k: int(k[len(prefix) + 1 : -1])))

        name_field = _NAMES.get(connection.msgtype, ("", ""))[0]
        kept = None if first.size == stamps.size else first  # stamps increase already: every message, no copy
        values = {name: v if kept is None else v[kept] for name, v in column.items()}
        if connection.msgtype in STD_LABEL_TYPES:
            values = {role: values["data"].astype(np.int64)}
        elif role == "labels":
            values = {name: v.astype(np.int64) for name, v in values.items()}
        result[role] = _Role(unique, values, names_of(name_field) if name_field else (),
                             names_of("desired_joint_state.name") if role == "state" else ())
    return result


def _fields(role: str, msgtype: str, message) -> dict[str, Any]:
    if role in ("measured", "desired", "external"):
        return _joint_state(message)
    if role == "labels":
        return {"contact": int(message.contact), "gesture": int(message.gesture)}
    if role in ("contact", "gesture"):
        return {role: int(message.data)}
    if msgtype.endswith("FrankaRobotState"):
        measured = _joint_state(message.measured_joint_state)
        desired = _joint_state(message.desired_joint_state)
        external = _joint_state(message.tau_ext_hat_filtered)
        return {"names": measured["names"], "q": measured["position"], "dq": measured["velocity"],
                "tau_J": measured["effort"], "q_d": desired["position"], "dq_d": desired["velocity"],
                "tau_J_d": desired["effort"], "tau_ext": external["effort"], "desired_names": desired["names"]}

    def get(*names):  # franka_ros spells tau_J, an older franka_ros2 FrankaState tau_j
        for name in names:
            if hasattr(message, name):
                return np.asarray(getattr(message, name), dtype=np.float64)
        return np.zeros(0)

    return {"names": (), "q": get("q"), "dq": get("dq"), "q_d": get("q_d"), "dq_d": get("dq_d"),
            "tau_J": get("tau_J", "tau_j"), "tau_J_d": get("tau_J_d", "tau_j_d"),
            "tau_ext": get("tau_ext_hat_filtered")}


# --------------------------------------------------------------- recordings
def _robot(path: Path, names: tuple[str, ...], n_joints: int, options: BagOptions) -> tuple[RobotSpec, str | None]:
    if options.urdf:
        spec = spec_for_urdf(options.urdf)
        return spec, str(Path(options.urdf).resolve())
    if options.robot:
        spec = robot_spec(options.robot)
    elif names:
        spec = robot_for_joint_names(names)
        if spec is None:
            raise UnknownRobotError(f"{path}: cannot tell the robot from joint names {', '.join(names)}; "
                                    f"give --robot ({', '.join(ROBOTS)}) or --urdf FILE")
    else:
        spec = robot_spec(DEFAULT_ROBOT)  # franka_ros's FrankaState carries no names; a Panda unless --robot says
    if spec.n_joints != n_joints:
        raise UnknownRobotError(f"{path}: {n_joints} joints in the bag, robot {spec.name!r} has {spec.n_joints}")
    return spec, None


def _columns(
    path: Path, rows: list[dict[str, Any]], key: str, order: list[int] | None, topic: str
) -> np.ndarray | None:
    values = [row[key] for row in rows]
    lengths = {v.size for v in values}
    if lengths == {0}:
        return None
    if len(lengths) != 1:
        raise FormatError(f"{path}: {topic} field {key!r} changes length ({sorted(lengths)})")
    array = np.stack(values)
    return array if order is None else array[:, order]


def _order(path: Path, names: tuple[str, ...], reference: tuple[str, ...], topic: str) -> list[int] | None:
    """Column order that puts ``names`` into the order of ``reference`` (None when already so)."""
    if not names or names == reference or not reference:
        return None
    if sorted(names) != sorted(reference):
        raise FormatError(f"{path}: {topic} names joints {list(names)}, the measured state {list(reference)}")
    return [names.index(n) for n in reference]


def _recordings(path: Path, layout: str, namespace: str, streams, options: BagOptions) -> list[Recording]:
    duplicates = streams.pop("_duplicates")[0]["count"]
    signal_roles = [r for r in ("state", "measured", "desired", "external") if r in streams]
    key = "state" if "state" in streams else "measured"
    if not streams[key]:
        raise FormatError(f"{path}: the robot state topic holds no messages")
    stamps_all = np.array(sorted(streams[key]), dtype=np.int64)
    present = np.ones(stamps_all.size, bool)
    for role in signal_roles:
        if role != key:
            present &= np.isin(stamps_all, np.fromiter(streams[role], dtype=np.int64, count=len(streams[role])))
    stamps = stamps_all[present]
    missing = int((~present).sum())
    if stamps.size < 2:
        raise FormatError(f"{path}: fewer than two complete samples")
    rows = {role: [streams[role][int(s)] for s in stamps] for role in signal_roles}
    first = rows[key][0]
    names = tuple(first["names"])
    for row in rows[key]:
        if tuple(row["names"]) != names and row["names"]:
            raise FormatError(f"{path}: joint names change within the bag ({list(names)} then {list(row['names'])})")

    signals: dict[str, np.ndarray | None] = {}
    if key == "state":
        order = None
        for field in ("q", "dq", "tau_J", "q_d", "dq_d", "tau_J_d", "tau_ext"):
            signals[field] = _columns(path, rows["state"], field, order, "robot state")
    else:
        signals["q"] = _columns(path, rows["measured"], "position", None, "measured joint states")
        signals["dq"] = _columns(path, rows["measured"], "velocity", None, "measured joint states")
        signals["tau_J"] = _columns(path, rows["measured"], "effort", None, "measured joint states")
        if "desired" in rows:
            order = _order(path, tuple(rows["desired"][0]["names"]), names, "desired joint states")
            signals["q_d"] = _columns(path, rows["desired"], "position", order, "desired joint states")
            signals["dq_d"] = _columns(path, rows["desired"], "velocity", order, "desired joint states")
            signals["tau_J_d"] = _columns(path, rows["desired"], "effort", order, "desired joint states")
        if "external" in rows:
            order = _order(path, tuple(rows["external"][0]["names"]), names, "external joint torques")
            signals["tau_ext"] = _columns(path, rows["external"], "effort", order, "external joint torques")
    labels = {}
    for role in ("labels", "contact", "gesture"):
        if role in streams:
            times = sorted(streams[role])
            fields = ("contact", "gesture") if role == "labels" else (role,)
            labels[role] = _Role(np.array(times, dtype=np.int64), {
                f: np.array([streams[role][t][f] for t in times], dtype=np.int64) for f in fields}, ())
    return _assemble(path, layout, namespace, stamps, missing, duplicates, names, signals, labels, options)


def _columnar_recordings(path: Path, layout: str, namespace: str, roles: dict[str, Any],
                         options: BagOptions) -> list[Recording]:
    """`_recordings` from `_Role` columns: the same checks, samples and errors, without a row per message."""
    duplicates = roles.pop("_duplicates")
    signal_roles = [r for r in ("state", "measured", "desired", "external") if r in roles]
    key = "state" if "state" in roles else "measured"
    if not roles[key].stamps.size:
        raise FormatError(f"{path}: the robot state topic holds no messages")
    stamps_all = roles[key].stamps
    present = np.ones(stamps_all.size, bool)
    for role in signal_roles:
        if role != key:
            present &= np.isin(stamps_all, roles[role].stamps)
    stamps = stamps_all[present]
    missing = int((~present).sum())
    if stamps.size < 2:
        raise FormatError(f"{path}: fewer than two complete samples")
    names = roles[key].names

    def column(role: str, field: str, order: list[int] | None) -> np.ndarray | None:
        values = roles[role].values[field]
        if values.shape[1] == 0:
            return None
        if len(values) != stamps.size:  # unique stamps in order: the same length means every message, no copy
            values = values[np.searchsorted(roles[role].stamps, stamps)]
        return values if order is None else values[:, order]

    signals: dict[str, np.ndarray | None] = {}
    if key == "state":
        for field in ("q", "dq", "tau_J", "q_d", "dq_d", "tau_J_d", "tau_ext"):
            signals[field] = column("state", field, None)
    else:
        signals["q"] = column("measured", "position", None)
        signals["dq"] = column("measured", "velocity", None)
        signals["tau_J"] = column("measured", "effort", None)
        if "desired" in roles:
            order = _order(path, roles["desired"].names, names, "desired joint states")
            signals["q_d"] = column("desired", "position", order)
            signals["dq_d"] = column("desired", "velocity", order)
            signals["tau_J_d"] = column("desired", "effort", order)
        if "external" in roles:
            order = _order(path, roles["external"].names, names, "external joint torques")
            signals["tau_ext"] = column("external", "effort", order)
    labels = {role: roles[role] for role in ("labels", "contact", "gesture") if role in roles}
    return _assemble(path, layout, namespace, stamps, missing, duplicates, names, signals, labels, options)


def _assemble(path: Path, layout: str, namespace: str, stamps: np.ndarray, missing: int, duplicates: int,
              names: tuple[str, ...], signals: dict[str, np.ndarray | None], labels: dict[str, Any],
              options: BagOptions) -> list[Recording]:
    """Recordings from the complete samples' stamps and signals: the robot, labels, gaps and splits."""
    for field in ("q", "dq", "tau_J"):
        if signals.get(field) is None:
            raise FormatError(f"{path}: the robot state carries no {field} values")
    if signals.get("q_d") is None or signals.get("dq_d") is None:
        signals["q_d"] = signals["dq_d"] = None
    n_joints = signals["q"].shape[1]
    spec, urdf = _robot(path, names, n_joints, options)
    _check_label_values(path, labels)
    contact, gesture = _labels(labels, stamps)

    step = float(np.median(np.diff(stamps))) / 1e9
    dt = np.diff(stamps) / 1e9
    gaps = dt > 1.5 * step
    splits = np.flatnonzero(dt > options.max_gap) + 1
    bounds = [0, *splits.tolist(), stamps.size]
    base = options.name or _bag_name(path)
    recordings = []
    for k, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        if hi - lo < 2:
            continue
        part = slice(lo, hi)
        inner = dt[lo:hi - 1]
        extra = {
            "format": "bag",
            "bag_layout": layout,
            "namespace": namespace or "/",
            "joint_names": list(names or spec.joints),
            "start_time_ns": int(stamps[lo]),
            "gaps": int(gaps[lo : hi - 1].sum()),
            "missing_samples": int(np.maximum(np.round(inner / step) - 1, 0).sum()),
            "incomplete_samples_dropped": missing if k == 0 else 0,
            "duplicate_stamps_dropped": duplicates if k == 0 else 0,
        }
        if len(bounds) > 2:
            extra["segment"] = k + 1
        meta = RecordingMeta(
            name=base if len(bounds) == 2 else f"{base}-{k + 1}", robot=spec.name, urdf=urdf,
            hand=spec.hand if options.hand is None else options.hand, payload_kg=float(options.payload_kg),
            pose=options.pose, source=path.name, trial=options.trial or base, fs=round(1.0 / step, 6), extra=extra,
        )
        with adopting():  # the decoded arrays are this function's own
            recordings.append(Recording(
                t=(stamps[part] - stamps[lo]) / 1e9, meta=meta,
                contact=None if contact is None else contact[part], gesture=None if gesture is None else gesture[part],
                **{name: None if values is None else values[part] for name, values in signals.items()},
            ))
    if not recordings:
        raise FormatError(f"{path}: every segment between gaps longer than {options.max_gap} s is a single sample")
    return recordings


def _bag_name(path: Path) -> str:
    from contactbench.data.recording import safe_name

    return safe_name(path.stem if path.is_file() else path.name)


def _check_label_values(path: Path, labels: dict[str, Any]) -> None:
    """Refuse label messages outside the label ranges: contact 0 or 1, gesture one of `GESTURES` (a -1 or a 2^40
    would otherwise become 0 or wrap when stored)."""
    from contactbench.data.recording import GESTURES

    allowed = {"contact": (0, 1), "gesture": tuple(GESTURES)}
    for role, fields in (("labels", ("contact", "gesture")), ("contact", ("contact",)), ("gesture", ("gesture",))):
        if role not in labels:
            continue
        bad = np.zeros(labels[role].stamps.size, bool)
        for field in fields:
            bad |= ~np.isin(labels[role].values[field], allowed[field])
        if bad.any():
            k = int(np.argmax(bad))
            for field in fields:
                value = int(labels[role].values[field][k])
                if value not in allowed[field]:
                    raise FormatError(f"{path}: {field} label {value!r} at stamp {int(labels[role].stamps[k])} ns "
                                      f"is not one of {', '.join(map(str, allowed[field]))}")


def _labels(labels: dict[str, Any], stamps: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Labels at each sample: the latest label message at or before it (sample and hold)."""
    def held(role: str, field: str) -> np.ndarray | None:
        if role not in labels or not labels[role].stamps.size:
            return None
        times, values = labels[role].stamps, labels[role].values[field]
        index = np.searchsorted(times, stamps, side="right") - 1
        return np.where(index >= 0, values[np.maximum(index, 0)], 0)

    contact = held("labels", "contact")
    gesture = held("labels", "gesture")
    if contact is None:
        contact = held("contact", "contact")
        gesture = held("gesture", "gesture")
    if contact is None and gesture is not None:
        contact = (gesture > 0).astype(np.uint8)
    if contact is None:
        return None, None
    contact = (np.asarray(contact) > 0).astype(np.uint8)
    if gesture is not None:
        gesture = np.where(contact == 1, np.asarray(gesture), 0).astype(np.int8)
        if not np.any(gesture):
            gesture = None
    return contact, gesture


def nominal_step(recording: Recording) -> float:
    """The median sample period (s)."""
    return float(np.median(np.diff(recording.t)))


def gap_count(recording: Recording) -> int:
    """Steps longer than 1.5 nominal periods: samples lost in transport."""
    step = nominal_step(recording)
    return int((np.diff(recording.t) > 1.5 * step).sum()) if math.isfinite(step) else 0
