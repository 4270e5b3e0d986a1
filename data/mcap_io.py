"""Recordings as MCAP files that ROS 2 tools read as they are.

Layout (docs/architecture.md, "Files"): profile ``ros2``, CDR messages with their
``ros2msg`` schema embedded, one message per sample per topic, franka_ros2 topic
names:

- ``/franka_robot_state_broadcaster/measured_joint_states``: sensor_msgs/JointState, position q, velocity dq,
  effort tau_J;
- ``/franka_robot_state_broadcaster/desired_joint_states``: sensor_msgs/JointState, q_d, dq_d, tau_J_d (optional);
- ``/franka_robot_state_broadcaster/external_joint_torques``: sensor_msgs/JointState, effort tau_ext (optional);
- ``/contactbench/labels``: contactbench_msgs/ContactLabel, contact, gesture (optional);
- ``/contactbench/sim_truth``: contactbench_msgs/SimTruth, true tau_ext, link, force (sim).

Labels live on their own topic so that re-labelling never touches sensor data.
The `RecordingMeta` goes into an MCAP metadata record named ``contactbench``.
Reading decodes from the schemas embedded in the file. Writing and reading take whole topics at once
(`data.mcap_columns`: the bytes mcap's Writer writes, the arrays rosbags decodes, with no object per
message); whatever that does not cover goes through rosbags and mcap message by message.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.data.atomic import atomic_output, parse_json
from contactbench.data.errors import ContactbenchError, FormatError, RecordingError
from contactbench.data.recording import GESTURES, Recording, RecordingMeta, Truth, adopting
from contactbench.data.robots import ROBOTS

MEASURED_TOPIC = "/franka_robot_state_broadcaster/measured_joint_states"
DESIRED_TOPIC = "/franka_robot_state_broadcaster/desired_joint_states"
EXTERNAL_TOPIC = "/franka_robot_state_broadcaster/external_joint_torques"
LABEL_TOPIC = "/contactbench/labels"
TRUTH_TOPIC = "/contactbench/sim_truth"
METADATA_NAME = "contactbench"
FORMAT_VERSION = "1"

JOINT_STATE = "sensor_msgs/msg/JointState"
CONTACT_LABEL = "contactbench_msgs/msg/ContactLabel"
SIM_TRUTH = "contactbench_msgs/msg/SimTruth"
DETECTION = "contactbench_msgs/msg/Detection"
DETECTIONS_TOPIC = "/contactbench/detections"

_CONTACT_LABEL_MSG = """\
# Ground-truth contact label of one sample.
std_msgs/Header header
uint8 contact   # 1 while a human touches the robot
int8 gesture    # 0 NC, 1 ST, 2 P, 3 G, 4 DT
"""

_SIM_TRUTH_MSG = """\
# Simulator ground truth of one sample.
std_msgs/Header header
float64[] tau_ext   # true external joint torque, Nm, torque applied to the robot
int16 link          # contacted link (1..7, 8 = hand), 0 when free
float64[3] force    # applied net force in the base frame, N
"""

_DETECTION_MSG = """\
# One detector's decision at one sample.
std_msgs/Header header
bool contact        # the detector says a human touches the robot
int8 gesture        # 0 NC, 1 ST, 2 P, 3 G, 4 DT; -1 when the detector does not classify
float64 score       # detector-specific evidence, > 1 (observers) or a probability (networks) means contact
float64[] channels  # per-joint evidence where the detector has it (bias-free residual, Nm, Franka sign)
int8 link           # the touched body the detector names (1..n links, n + 1 the hand); -1 none
"""


@lru_cache(maxsize=4)
def typestore(extra: tuple[tuple[str, str], ...] = ()):
    """The rosbags type store with ROS 2 Humble types, contactbench's messages and ``extra`` (name, .msg text)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in ((CONTACT_LABEL, _CONTACT_LABEL_MSG), (SIM_TRUTH, _SIM_TRUTH_MSG), (DETECTION, _DETECTION_MSG),
                       *extra):
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _time_ns(recording: Recording) -> np.ndarray:
    start = int(recording.meta.extra.get("start_time_ns", 0))
    return np.round(recording.t * 1e9).astype(np.int64) + start


def joint_names(recording: Recording) -> list[str]:
    """The joint names a recording's messages carry: the robot table's, else ``<robot>_joint<k>``."""
    spec = ROBOTS.get(recording.meta.robot)
    if spec is not None and spec.n_joints == recording.n_joints:
        return list(spec.joints)
    return [f"{recording.meta.robot}_joint{j + 1}" for j in range(recording.n_joints)]


def write_mcap(recording: Recording, path: str | os.PathLike, *, force: bool = False,
               detections: dict[str, Any] | None = None) -> Path:
    """Write a recording as a ROS 2 MCAP file, atomically.

    Parameters
    ----------
    recording : Recording
    path : path-like
        Target file; an existing file is only replaced with ``force=True``.
    detections : dict, optional
        {detector name: `Decisions`} to add on ``/contactbench/detections/<name>``, one message per sample.

    Returns
    -------
    Path
        The written file.
    """
    return _write(recording, path, force=force, detections=detections, columnar=True)


def _write(recording: Recording, path: str | os.PathLike, *, force: bool, detections: dict[str, Any] | None,
           columnar: bool) -> Path:
    """`write_mcap`; ``columnar`` writes whole topics at once (`data.mcap_columns`), else message by message
    through `mcap.writer.Writer` (the same bytes; also where a value does not fit its message field)."""
    path = Path(path)
    store = typestore()
    stamps = _time_ns(recording)
    if stamps[-1] >= 2**31 * 1_000_000_000:
        raise FormatError(f"{path}: recording {recording.name!r} ends beyond 2^31 s, which ROS stamps cannot hold")
    if stamps[0] < 0:
        raise FormatError(
            f"{path}: recording {recording.name!r} starts at {recording.t[0]} s; MCAP stamps cannot be negative "
            "(shift t or set meta.extra['start_time_ns'])"
        )
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]

    def header(stamp: int):
        return Header(stamp=Time(sec=int(stamp // 1_000_000_000), nanosec=int(stamp % 1_000_000_000)), frame_id="")

    time_columns = {"header.stamp.sec": stamps // 1_000_000_000, "header.stamp.nanosec": stamps % 1_000_000_000}
    JointState = store.types[JOINT_STATE]
    names = joint_names(recording)
    empty = np.zeros(0)

    def joint_states(position, velocity, effort):
        def make(k: int):
            return JointState(
                header=header(stamps[k]),
                name=names,
                position=empty if position is None else position[k],
                velocity=empty if velocity is None else velocity[k],
                effort=empty if effort is None else effort[k],
            )

        values = {"position": position, "velocity": velocity, "effort": effort}
        return make, {**time_columns, **{key: v for key, v in values.items() if v is not None}}

    # per topic: (topic, type, message k, {field: values of every message})
    streams: list[tuple[str, str, Any, dict[str, np.ndarray]]] = [
        (MEASURED_TOPIC, JOINT_STATE, *joint_states(recording.q, recording.dq, recording.tau_J)),
    ]
    if recording.q_d is not None:
        streams.append((DESIRED_TOPIC, JOINT_STATE, *joint_states(recording.q_d, recording.dq_d, recording.tau_J_d)))
    if recording.tau_ext is not None:
        streams.append((EXTERNAL_TOPIC, JOINT_STATE, *joint_states(None, None, recording.tau_ext)))
    if recording.contact is not None:
        Label = store.types[CONTACT_LABEL]
        gesture = recording.gesture if recording.gesture is not None else np.zeros(recording.n_samples, np.int8)

        def label(k: int):
            return Label(header=header(stamps[k]), contact=int(recording.contact[k]), gesture=int(gesture[k]))

        streams.append((LABEL_TOPIC, CONTACT_LABEL, label,
                        {**time_columns, "contact": recording.contact, "gesture": gesture}))
    if recording.truth is not None:
        SimTruthMsg = store.types[SIM_TRUTH]
        truth = recording.truth

        def simulated(k: int):
            return SimTruthMsg(header=header(stamps[k]), tau_ext=truth.tau_ext[k], link=int(truth.link[k]),
                               force=truth.force[k])

        streams.append((TRUTH_TOPIC, SIM_TRUTH, simulated,
                        {**time_columns, "tau_ext": truth.tau_ext, "link": truth.link, "force": truth.force}))
    Detection = store.types[DETECTION]
    for name, decisions in (detections or {}).items():
        residual = decisions.diagnostics.get("residual")
        channels = np.zeros((recording.n_samples, 0)) if residual is None else np.atleast_2d(np.asarray(residual).T).T

        def decided(k: int, decisions=decisions, channels=channels):
            return Detection(header=header(stamps[k]), contact=bool(decisions.contact[k]),
                             gesture=int(decisions.gesture[k]), score=float(decisions.score[k]),
                             channels=np.asarray(channels[k], dtype=np.float64), link=int(decisions.link[k]))

        values = {**time_columns, "contact": decisions.contact, "gesture": decisions.gesture,
                  "score": np.asarray(decisions.score, dtype=np.float64), "link": decisions.link}
        if channels.shape[1]:
            values["channels"] = channels
        streams.append((f"{DETECTIONS_TOPIC}/{name}", DETECTION, decided, values))

    metadata = {
        "format_version": FORMAT_VERSION,
        "meta": recording.meta.to_json(),
        # the metadata record has no CRC of its own: a digest catches a flipped bit that still parses
        "meta_sha256": hashlib.sha256(recording.meta.to_json().encode()).hexdigest(),
        "topics": json.dumps(sorted(topic for topic, _, _, _ in streams)),
        "gesture_labels": "true" if recording.gesture is not None else "false",
    }
    topics = _columnar_topics(store, streams, recording.n_samples) if columnar else None
    with atomic_output(path, force=force) as tmp, open(tmp, "wb") as stream:
        if topics is not None:
            from contactbench.data.mcap_columns import ChunkedWriter

            writer: Any = ChunkedWriter(stream)
        else:
            from mcap.writer import CompressionType, Writer

            writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="contactbench")
        schema_ids: dict[str, int] = {}
        channel_ids = []
        for topic, msgtype, _, _ in streams:
            if msgtype not in schema_ids:
                text, _ = store.generate_msgdef(msgtype, ros_version=2)
                schema_ids[msgtype] = writer.register_schema(name=msgtype, encoding="ros2msg", data=text.encode())
            channel_ids.append(writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_ids[msgtype],
                metadata={"gesture_map": json.dumps(GESTURES)} if topic == LABEL_TOPIC else {}))
        if topics is not None:
            for channel_id, topic in zip(channel_ids, topics):
                topic.channel_id = channel_id
            writer.write(stamps, topics, (METADATA_NAME, metadata))
            return path
        # Interleave the topics sample by sample, as a recorder would write them.
        for k, stamp in enumerate(stamps):
            for channel_id, (_, msgtype, make, _) in zip(channel_ids, streams):
                data = bytes(store.serialize_cdr(make(k), msgtype))
                writer.add_message(channel_id=channel_id, log_time=int(stamp), publish_time=int(stamp), data=data)
        writer.add_metadata(METADATA_NAME, metadata)
        writer.finish()
    return path


def _columnar_topics(store, streams, n: int) -> list | None:
    """`data.mcap_columns.Topic` per stream (message 0 serialised by rosbags, the rest filled in by column), or
    None where a stream does not fit (then every message goes through rosbags)."""
    from contactbench.data.mcap_columns import Topic, encode, fits, layout

    topics = []
    for _, msgtype, make, values in streams:
        template = bytes(store.serialize_cdr(make(0), msgtype))
        found = layout(store, msgtype, template)
        if found is None or not fits(found, values, n):
            return None

        def rows(lo: int, hi: int, found=found, template=template, values=values):
            return encode(found, template, values, lo, hi)

        topics.append(Topic(channel_id=0, size=found.size, rows=rows))
    return topics


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The ``contactbench`` metadata record of an MCAP file (empty when absent)."""
    from mcap.reader import make_reader

    path = Path(path)
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            for record in reader.iter_metadata():
                if record.name == METADATA_NAME:
                    return dict(record.metadata)
            summary = reader.get_summary()
            schemas = [s.name for s in summary.schemas.values()] if summary is not None else []
            ours = reader.get_header().library == "contactbench" or any(
                s.startswith("contactbench_msgs/") for s in schemas
            )
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    except Exception as exc:  # mcap raises several types for damaged files
        raise FormatError(f"{path}: not a readable MCAP file ({exc})") from None
    if ours:  # written by contactbench, so it had one: not a bag to read with default metadata
        raise FormatError(f"{path}: a contactbench recording whose metadata record is missing or damaged")
    return {}


def verify_crcs(path: Path) -> None:
    """Check every CRC an MCAP file carries (chunks, data section, summary); rosbags does not.

    A flipped bit inside a chunk that still decompresses would otherwise be read as changed values.
    """
    from mcap.stream_reader import StreamReader

    try:
        with open(path, "rb") as stream:
            for _ in StreamReader(stream, validate_crcs=True).records:
                pass
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    except Exception as exc:  # mcap raises several types for damaged files
        raise FormatError(f"{path}: damaged MCAP file ({type(exc).__name__}: {one_line_error(exc)})") from None


def _decode_topics(path: Path) -> dict[str, dict[str, list]]:
    """Decode every known topic with rosbags, from the schemas embedded in the file."""
    from rosbags.highlevel import AnyReader

    wanted = {MEASURED_TOPIC, DESIRED_TOPIC, EXTERNAL_TOPIC, LABEL_TOPIC, TRUTH_TOPIC}
    columns: dict[str, dict[str, list]] = {}
    with AnyReader([path], default_typestore=typestore()) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            topic = columns.setdefault(connection.topic, {})
            stamp = message.header.stamp
            topic.setdefault("stamp", []).append(stamp.sec * 1_000_000_000 + stamp.nanosec)
            if connection.topic == LABEL_TOPIC:
                fields = ("contact", "gesture")
            elif connection.topic == TRUTH_TOPIC:
                fields = ("tau_ext", "link", "force")
            else:
                fields = ("position", "velocity", "effort")
            for name in fields:
                topic.setdefault(name, []).append(getattr(message, name))
    return columns


_TOPIC_TYPES = {MEASURED_TOPIC: JOINT_STATE, DESIRED_TOPIC: JOINT_STATE, EXTERNAL_TOPIC: JOINT_STATE,
                LABEL_TOPIC: CONTACT_LABEL, TRUTH_TOPIC: SIM_TRUTH}


def _scan_topics(path: Path) -> dict[str, dict[str, Any]] | None:
    """`_decode_topics` as whole columns (`data.mcap_columns.scan_mcap`), or None where the file needs rosbags."""
    from contactbench.data.mcap_columns import TopicColumns, scan_mcap

    store = typestore()
    counts = _message_counts(path)
    decoders = {topic: TopicColumns(store, msgtype, counts.get(topic)) for topic, msgtype in _TOPIC_TYPES.items()}
    if not scan_mcap(path, decoders):
        return None
    columns: dict[str, dict[str, Any]] = {}
    for topic, decoder in decoders.items():
        if not len(decoder):
            continue
        fields = {LABEL_TOPIC: ("contact", "gesture"), TRUTH_TOPIC: ("tau_ext", "link", "force")}.get(
            topic, ("position", "velocity", "effort"))
        stamp = (decoder.column("header.stamp.sec").astype(np.int64) * 1_000_000_000
                 + decoder.column("header.stamp.nanosec").astype(np.int64))
        columns[topic] = {"stamp": stamp, **{name: decoder.column(name) for name in fields}}
        if topic == TRUTH_TOPIC:
            columns[topic]["link"] = columns[topic]["link"].astype(np.int64)  # as rosbags' Python integers
    return columns


def _message_counts(path: Path) -> dict[str, int]:
    """{topic: messages} from the file's summary statistics (empty where it has none): columns are allocated once."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except Exception:  # damaged or without a summary: the counts are only a hint
        return {}
    if summary is None or summary.statistics is None:
        return {}
    topics = {channel_id: channel.topic for channel_id, channel in summary.channels.items()}
    return {topics[k]: n for k, n in summary.statistics.channel_message_counts.items() if k in topics}


def _stack(path: Path, topic: str, field: str, values: list | np.ndarray) -> np.ndarray | None:
    if isinstance(values, np.ndarray):  # a whole column already: one length by construction
        return None if values.shape[1] == 0 else np.asarray(values, dtype=np.float64)
    lengths = {len(v) for v in values}
    if lengths == {0}:
        return None
    if len(lengths) != 1:
        raise FormatError(f"{path}: topic {topic} field {field!r} has varying lengths {sorted(lengths)}")
    return np.asarray(np.stack(values), dtype=np.float64)


def read_mcap(path: str | os.PathLike, *, cache: bool = True) -> Recording:
    """Read a recording written by `write_mcap`, or a franka_ros2 bag with the same topics.

    With ``cache=True`` the decoded arrays are reused from `data.cache` when the
    file's bytes are unchanged (bit-exact; the MCAP file stays the source of truth).

    Raises
    ------
    FormatError
        The file is missing, damaged or truncated, or lacks the measured joint states.
    RecordingError
        The decoded arrays are inconsistent (NaN, non-monotonic time, joint count).
    """
    from contactbench.data.cache import decoded_path, load_decoded, store_decoded

    path = Path(path)
    if cache and path.is_file():
        cached = decoded_path(path)
        recording = load_decoded(cached)
        if recording is None:
            recording = read_mcap(path, cache=False)
            store_decoded(recording, cached)
        return recording
    stored = read_metadata(path)
    if stored and ("meta" not in stored or "format_version" not in stored):
        raise FormatError(f"{path}: the contactbench metadata record is damaged (fields missing)")
    columns = _scan_topics(path)
    if columns is None:
        verify_crcs(path)
        try:
            columns = _decode_topics(path)
        except FormatError:
            raise
        except Exception as exc:
            raise FormatError(f"{path}: cannot decode ({type(exc).__name__}: {exc})") from None
    if MEASURED_TOPIC not in columns:
        raise FormatError(f"{path}: missing topic {MEASURED_TOPIC} (the measured joint states)")
    if "topics" in stored:  # the topics it was written with: one lost to damage is an error, not a missing signal
        written = parse_json(stored["topics"], path, "the contactbench metadata record is damaged: topics")
        # detection topics (`compare detect`'s output) are written beside the recording, never read back into it
        if isinstance(written, list):
            lost = sorted(set(t for t in written if not str(t).startswith(DETECTIONS_TOPIC + "/")) - set(columns))
        else:
            lost = ["?"]
        if lost:
            raise FormatError(f"{path}: topic {lost[0]} is missing or damaged")

    if "meta" in stored:
        digest = stored.get("meta_sha256")
        if digest is not None and digest != hashlib.sha256(stored["meta"].encode()).hexdigest():
            raise FormatError(f"{path}: the metadata record does not match its SHA-256 (damaged or edited)")
        document = parse_json(stored["meta"], path, "the contactbench metadata record is damaged: meta")
        try:
            meta = RecordingMeta.from_dict(document)
        except RecordingError as exc:
            raise FormatError(f"{path}: damaged metadata record ({one_line_error(exc)})") from None
    else:
        meta = RecordingMeta(name=path.stem, source=path.name)
    measured = columns[MEASURED_TOPIC]
    stamps = np.asarray(measured["stamp"], dtype=np.int64)
    for topic, values in columns.items():
        if not np.array_equal(np.asarray(values["stamp"], dtype=np.int64), stamps):
            raise FormatError(f"{path}: topic {topic} is not sample-aligned with {MEASURED_TOPIC}")
    start = int(meta.extra.get("start_time_ns", stamps[0] if "meta" not in stored else 0))
    if "meta" not in stored:
        meta = RecordingMeta.from_dict({**meta.to_dict(), "extra": {**meta.extra, "start_time_ns": start}})
    t = (stamps - start) / 1e9

    signals: dict[str, Any] = {
        "q": _stack(path, MEASURED_TOPIC, "position", measured["position"]),
        "dq": _stack(path, MEASURED_TOPIC, "velocity", measured["velocity"]),
        "tau_J": _stack(path, MEASURED_TOPIC, "effort", measured["effort"]),
    }
    for name in ("q", "dq", "tau_J"):
        if signals[name] is None:
            raise FormatError(f"{path}: topic {MEASURED_TOPIC} carries no {name} values")
    if DESIRED_TOPIC in columns:
        desired = columns[DESIRED_TOPIC]
        signals["q_d"] = _stack(path, DESIRED_TOPIC, "position", desired["position"])
        signals["dq_d"] = _stack(path, DESIRED_TOPIC, "velocity", desired["velocity"])
        signals["tau_J_d"] = _stack(path, DESIRED_TOPIC, "effort", desired["effort"])
    if EXTERNAL_TOPIC in columns:
        signals["tau_ext"] = _stack(path, EXTERNAL_TOPIC, "effort", columns[EXTERNAL_TOPIC]["effort"])
    if LABEL_TOPIC in columns:
        labels = columns[LABEL_TOPIC]
        signals["contact"] = np.asarray(labels["contact"], dtype=np.uint8)
        gesture = np.asarray(labels["gesture"], dtype=np.int8)
        signals["gesture"] = gesture if stored.get("gesture_labels", "false") == "true" else None
    if TRUTH_TOPIC in columns:
        truth = columns[TRUTH_TOPIC]
        signals["truth"] = Truth(
            tau_ext=_stack(path, TRUTH_TOPIC, "tau_ext", truth["tau_ext"]),
            link=np.asarray(truth["link"]),
            force=_stack(path, TRUTH_TOPIC, "force", truth["force"]),
        )
    try:
        with adopting():  # the decoded arrays are this function's own
            return Recording(t=t, meta=meta, **signals)
    except ContactbenchError as exc:  # inconsistent arrays, an unknown robot: name the file
        raise FormatError(f"{path}: {exc}") from None


def one_line_error(exc: BaseException) -> str:
    """An exception's message on one line (JSON and numpy messages carry newlines)."""
    return " ".join(str(exc).split())[:200]
