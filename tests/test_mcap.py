import numpy as np
import pytest
from conftest import make_recording

from contactbench.data.errors import FormatError, OutputExistsError
from contactbench.data.mcap_io import (
    DESIRED_TOPIC,
    EXTERNAL_TOPIC,
    LABEL_TOPIC,
    MEASURED_TOPIC,
    TRUTH_TOPIC,
    read_mcap,
    write_mcap,
)
from contactbench.data.recording import JOINT_SIGNALS, RecordingMeta, Truth

SIGNALS = ("t", *JOINT_SIGNALS, "contact", "gesture")


def assert_bit_equal(a, b):
    for name in SIGNALS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), f"{name} differs after the round trip"


@pytest.fixture()
def sim_like():
    n = 60
    rng = np.random.default_rng(3)
    contact = np.zeros(n, np.uint8)
    contact[20:35] = 1
    return make_recording(
        n=n, fs=200.0,
        t=np.arange(n) * 0.005 + rng.uniform(0, 1e-4, n),  # jittered stamps
        q_d=rng.normal(size=(n, 7)), dq_d=rng.normal(size=(n, 7)), tau_J_d=rng.normal(size=(n, 7)),
        tau_ext=rng.normal(size=(n, 7)) * 1e-7,
        contact=contact, gesture=contact * 3,
        truth=Truth(tau_ext=rng.normal(size=(n, 7)), link=contact * 7, force=rng.normal(size=(n, 3))),
        meta=RecordingMeta(name="sim-0", pose="2", source="sim", seed=11, fs=200.0, extra={"note": "x"}),
    )


@pytest.mark.parametrize("cache", [False, True])
def test_round_trip_is_bit_exact(sim_like, tmp_path, cache):
    path = write_mcap(sim_like, tmp_path / "sim.mcap")
    for _ in range(2):  # with the cache: a miss that decodes, then a hit
        back = read_mcap(path, cache=cache)
        assert_bit_equal(sim_like, back)
        assert back.meta == sim_like.meta
        for key in ("tau_ext", "link", "force"):
            assert getattr(back.truth, key).tobytes() == getattr(sim_like.truth, key).tobytes()


def test_cache_follows_the_file_content(sim_like, tmp_path):
    path = write_mcap(sim_like, tmp_path / "sim.mcap")
    assert read_mcap(path).n_samples == sim_like.n_samples
    write_mcap(sim_like.slice(0, 20), path, force=True)  # same name, new bytes
    assert read_mcap(path).n_samples == 20


def test_round_trip_of_a_real_trial(real_trials, tmp_path):
    rec = real_trials["a4"]
    back = read_mcap(write_mcap(rec, tmp_path / "a4.mcap"))
    assert_bit_equal(rec, back)
    assert back.gesture is None and back.truth is None and back.meta == rec.meta


def test_absent_signals_stay_absent(free_motion, tmp_path):
    rec = free_motion.slice(0, 500)
    back = read_mcap(write_mcap(rec, tmp_path / "free.mcap"))
    assert back.q_d is None and back.tau_ext is None and back.tau_J_d is None
    assert_bit_equal(rec, back)


def test_file_is_plain_ros2(sim_like, tmp_path):
    from mcap.reader import make_reader

    path = write_mcap(sim_like, tmp_path / "sim.mcap")
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == {MEASURED_TOPIC, DESIRED_TOPIC, EXTERNAL_TOPIC, LABEL_TOPIC, TRUTH_TOPIC}
    assert all(c.message_encoding == "cdr" for c in topics.values())
    schemas = {summary.schemas[c.schema_id].name: summary.schemas[c.schema_id] for c in topics.values()}
    assert "sensor_msgs/msg/JointState" in schemas
    assert all(s.encoding == "ros2msg" for s in schemas.values())
    counts = summary.statistics.channel_message_counts
    assert set(counts.values()) == {sim_like.n_samples}  # one message per sample per topic


def test_rosbags_and_mcap_ros2_read_the_same_arrays(sim_like, tmp_path):
    """Decode one file with both independent readers and compare."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = write_mcap(sim_like, tmp_path / "sim.mcap")
    ours = read_mcap(path, cache=False)  # rosbags
    decoded: dict[str, list] = {}
    with open(path, "rb") as stream:
        for item in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(item.channel.topic, []).append(item.decoded_message)
    measured = decoded[MEASURED_TOPIC]
    np.testing.assert_array_equal(np.array([m.position for m in measured]), ours.q)
    np.testing.assert_array_equal(np.array([m.velocity for m in measured]), ours.dq)
    np.testing.assert_array_equal(np.array([m.effort for m in measured]), ours.tau_J)
    desired = decoded[DESIRED_TOPIC]
    np.testing.assert_array_equal(np.array([m.position for m in desired]), ours.q_d)
    np.testing.assert_array_equal(np.array([m.effort for m in desired]), ours.tau_J_d)
    np.testing.assert_array_equal(np.array([m.effort for m in decoded[EXTERNAL_TOPIC]]), ours.tau_ext)
    labels = decoded[LABEL_TOPIC]
    np.testing.assert_array_equal([m.contact for m in labels], ours.contact)
    np.testing.assert_array_equal([m.gesture for m in labels], ours.gesture)
    truth = decoded[TRUTH_TOPIC]
    np.testing.assert_array_equal(np.array([m.tau_ext for m in truth]), ours.truth.tau_ext)
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in measured])
    np.testing.assert_array_equal(stamps / 1e9, ours.t)
    assert list(measured[0].name) == [f"panda_joint{j}" for j in range(1, 8)]


def test_existing_file_is_not_overwritten(sim_like, tmp_path):
    path = write_mcap(sim_like, tmp_path / "sim.mcap")
    before = path.read_bytes()
    with pytest.raises(OutputExistsError, match="sim.mcap"):
        write_mcap(sim_like.slice(0, 10), path)
    assert path.read_bytes() == before
    write_mcap(sim_like.slice(0, 10), path, force=True)
    assert read_mcap(path).n_samples == 10
    assert [p.name for p in tmp_path.iterdir()] == ["sim.mcap"]  # no temp file left


def test_truncated_file_gives_a_clear_error(sim_like, tmp_path):
    path = write_mcap(sim_like, tmp_path / "sim.mcap")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="cut.mcap"):
        read_mcap(cut)


def test_not_an_mcap_and_missing_file(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello")
    with pytest.raises(FormatError, match="bad.mcap"):
        read_mcap(bad)
    with pytest.raises(FormatError, match="not found"):
        read_mcap(tmp_path / "nope.mcap")


def test_missing_measured_topic(tmp_path):
    from mcap.writer import Writer

    from contactbench.data.mcap_io import typestore

    store = typestore()
    path = tmp_path / "other.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2")
        text, _ = store.generate_msgdef("sensor_msgs/msg/JointState", ros_version=2)
        schema = writer.register_schema("sensor_msgs/msg/JointState", "ros2msg", text.encode())
        channel = writer.register_channel("/joint_states", "cdr", schema)
        msg = store.types["sensor_msgs/msg/JointState"](
            header=store.types["std_msgs/msg/Header"](
                stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
            name=[], position=np.zeros(7), velocity=np.zeros(7), effort=np.zeros(7),
        )
        writer.add_message(channel, 0, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState")), 0)
        writer.finish()
    with pytest.raises(FormatError, match="missing topic /franka_robot_state_broadcaster/measured_joint_states"):
        read_mcap(path)
