"""Whole-topic MCAP reading and writing (data/mcap_columns.py) against the message-by-message path it replaces.

The columnar path must write the very bytes `mcap.writer.Writer` writes from rosbags' serialised
messages, read the arrays rosbags decodes (bags of every franka_ros2 layout, gaps and labels
included), fall back where it does not apply, and `compare detect`'s CSV must be pandas' text.
"""

import numpy as np
import pytest
from bag_writers import write_label_bag, write_ros2_bag

from contactbench.data import bags, mcap_io
from contactbench.data.recording import JOINT_SIGNALS, Recording, Truth

SIGNALS = ("t", *JOINT_SIGNALS, "contact", "gesture")


def repeated(trial: Recording, times: int) -> Recording:
    """``trial`` played ``times`` times in a row, one sample period between the copies."""
    step = float(np.median(np.diff(trial.t)))
    span = trial.t[-1] - trial.t[0] + step
    arrays = {name: None if getattr(trial, name) is None else np.concatenate([getattr(trial, name)] * times)
              for name in SIGNALS[1:]}
    t = np.concatenate([trial.t - trial.t[0] + k * span for k in range(times)])
    return Recording(t=t, meta=trial.meta, **arrays)


def assert_same_recordings(ours, theirs):
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        assert a.meta == b.meta
        for name in SIGNALS:
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None), name
            if x is not None:
                assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
        assert (a.truth is None) == (b.truth is None)
        if a.truth is not None:
            for key in ("tau_ext", "link", "force"):
                got, want = getattr(a.truth, key), getattr(b.truth, key)
                assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), key


@pytest.fixture(scope="module")
def long_trial(real_trials):
    """Three copies of a real trial (9,000+ samples: the file spans several 1 MiB chunks) with labels and truth."""
    recording = repeated(real_trials["a4"], 3)
    rng = np.random.default_rng(5)
    truth = Truth(tau_ext=rng.normal(size=(recording.n_samples, 7)), link=recording.contact.astype(np.int64) * 7,
                  force=rng.normal(size=(recording.n_samples, 3)))
    return recording.replace(truth=truth, gesture=recording.contact.astype(np.int8) * 2)


@pytest.fixture(scope="module")
def decisions(real_trials, long_trial):
    from contactbench.compare import registry

    detector = registry.make("momentum").fit([real_trials["a5"]])
    return detector.process(long_trial)


def test_columnar_writer_writes_the_bytes_of_mcaps_writer(long_trial, decisions, tmp_path):
    detections = {"momentum": decisions, "again": decisions}
    ours = mcap_io._write(long_trial, tmp_path / "ours.mcap", force=False, detections=detections, columnar=True)
    theirs = mcap_io._write(long_trial, tmp_path / "theirs.mcap", force=False, detections=detections, columnar=False)
    data = ours.read_bytes()
    assert data.count(b"zstd") > 3  # several chunks, so their boundaries and indexes are compared too
    assert data == theirs.read_bytes()
    # a file with detections reads back as the recording it was written from (its detections left aside)
    again = mcap_io.read_mcap(ours, cache=False)
    assert np.array_equal(again.tau_J, long_trial.tau_J) and again.n_samples == long_trial.n_samples


def test_a_value_outside_its_message_field_takes_rosbags_path(real_trials, tmp_path):
    from contactbench.data.mcap_columns import fits, layout

    recording = real_trials["a4"]
    truth = Truth(tau_ext=np.zeros((recording.n_samples, 7)), link=np.full(recording.n_samples, 2**20),
                  force=np.zeros((recording.n_samples, 3)))  # link is an int16 field
    store = mcap_io.typestore()
    message = store.types[mcap_io.SIM_TRUTH](header=store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""), tau_ext=np.zeros(7), link=1,
        force=np.zeros(3))
    found = layout(store, mcap_io.SIM_TRUTH, bytes(store.serialize_cdr(message, mcap_io.SIM_TRUTH)))
    n = recording.n_samples
    assert fits(found, {"link": np.ones(n, np.int64), "force": np.zeros((n, 3))}, n)
    assert not fits(found, {"link": truth.link}, n)
    assert not fits(found, {"force": np.zeros((n, 4))}, n)
    ours = mcap_io.write_mcap(recording.replace(truth=truth), tmp_path / "ours.mcap")
    theirs = mcap_io._write(recording.replace(truth=truth), tmp_path / "theirs.mcap", force=False, detections=None,
                            columnar=False)
    assert ours.read_bytes() == theirs.read_bytes()


def test_columnar_reader_reads_what_rosbags_decodes(long_trial, tmp_path, monkeypatch):
    path = mcap_io.write_mcap(long_trial, tmp_path / "long.mcap")
    ours = mcap_io.read_mcap(path, cache=False)
    monkeypatch.setattr(mcap_io, "_scan_topics", lambda path: None)
    theirs = mcap_io.read_mcap(path, cache=False)
    assert_same_recordings([ours], [theirs])
    assert_same_recordings([ours], [long_trial])


@pytest.mark.parametrize("layout", ["robot_state", "convenience", "joint_states", "labels"])
def test_bags_read_by_columns_as_by_messages(real_trials, tmp_path, monkeypatch, layout):
    trial = real_trials["b8"]
    rng = np.random.default_rng(1)
    dropped = set(rng.choice(np.arange(5, trial.n_samples - 5), size=40, replace=False).tolist())
    path = tmp_path / layout
    if layout == "labels":
        write_label_bag(path, trial, "/gesture", (0, 2, 0))
    else:
        names = [f"fr3_joint{j}" for j in range(1, 8)] if layout == "robot_state" else None
        write_ros2_bag(path, trial.replace(t=trial.t + np.where(np.arange(trial.n_samples) > 900, 0.2, 0.0)),
                       layout=layout, storage="mcap", namespace="/fr3" if names else "", names=names, labels=True,
                       drop={"desired_joint_states": dropped} if layout == "convenience" else None)
    used = []
    scan = bags._scan
    monkeypatch.setattr(bags, "_scan", lambda *args: used.append(scan(*args)) or used[-1])
    ours = bags.read_bag(path)
    monkeypatch.setattr(bags, "_scan", lambda *args: None)
    theirs = bags.read_bag(path)
    assert used and used[0] is not None  # the columnar path read it
    assert len(ours) == (1 if layout == "labels" else 2)  # the 0.2 s gap splits the recording
    assert_same_recordings(ours, theirs)


def test_sqlite_bags_and_damaged_chunks_take_the_other_path(real_trials, tmp_path):
    from contactbench.data.errors import FormatError
    from contactbench.data.mcap_columns import TopicColumns, scan_mcap

    trial = real_trials["a4"]
    path = write_ros2_bag(tmp_path / "db", trial, layout="joint_states", storage="sqlite3")
    assert bags.read_bag(path)[0].n_samples == trial.n_samples
    file = mcap_io.write_mcap(trial, tmp_path / "a4.mcap")
    data = bytearray(file.read_bytes())
    data[len(data) // 3] ^= 0x40  # inside the chunk's compressed data
    file.write_bytes(bytes(data))
    decoders = {mcap_io.MEASURED_TOPIC: TopicColumns(mcap_io.typestore(), mcap_io.JOINT_STATE)}
    assert not scan_mcap(file, decoders)
    with pytest.raises(FormatError, match="a4.mcap"):
        mcap_io.read_mcap(file, cache=False)


def test_detection_tables_are_pandas_text(long_trial, decisions, tmp_path):
    from contactbench.data.csv_text import write_csv

    frame = long_trial.to_pandas()
    table = decisions.to_pandas()
    frame = frame.join(table.rename(columns={c: f"momentum.{c}" for c in table.columns}))
    frame["extremes"] = np.r_[5e-324, 1e16, -0.0, 1e-5, np.inf, np.nan, np.zeros(len(frame) - 6)]
    assert write_csv(list(frame.columns), [frame[c].to_numpy() for c in frame.columns], tmp_path / "ours.csv",
                     rows=1000)
    frame.to_csv(tmp_path / "pandas.csv", index=False)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
    assert not write_csv(["text"], [np.array(["x"] * 3, object)], tmp_path / "text.csv")  # left to pandas


def test_detection_tables_read_back_to_the_arrays(long_trial, decisions, tmp_path, monkeypatch):
    import pandas as pd

    from contactbench.compare import detect

    monkeypatch.setattr(detect, "PARQUET_GROUP", 1000)  # several row groups
    columns = long_trial.table_columns()
    columns.update({f"momentum.{c}": v for c, v in decisions.table_columns().items()})
    parquet, csv = (detect._atomic_table(columns, tmp_path / f"table.{kind}") for kind in ("parquet", "csv"))
    typed, text = pd.read_parquet(parquet), pd.read_csv(csv, float_precision="round_trip")
    assert list(typed.columns) == list(text.columns) == list(columns)
    for name, values in columns.items():
        assert typed[name].dtype == values.dtype and typed[name].to_numpy().tobytes() == values.tobytes(), name
        # CSV holds no types: integers come back as int64, bit for bit the same values
        assert text[name].to_numpy().astype(values.dtype).tobytes() == values.tobytes(), name
        assert (text[name].dtype == np.float64) == (values.dtype == np.float64), name


@pytest.mark.parametrize("expected", [None, 100, 10**6])
def test_columns_allocated_from_a_wrong_count_are_still_every_message(long_trial, tmp_path, expected):
    from contactbench.data.mcap_columns import TopicColumns, scan_mcap

    path = mcap_io.write_mcap(long_trial, tmp_path / "long.mcap")
    decoder = TopicColumns(mcap_io.typestore(), mcap_io.JOINT_STATE, expected)
    assert scan_mcap(path, {mcap_io.MEASURED_TOPIC: decoder})
    assert len(decoder) == long_trial.n_samples
    assert decoder.column("position").tobytes() == long_trial.q.tobytes()
    assert decoder.column("effort").tobytes() == long_trial.tau_J.tobytes()


def test_readers_adopt_their_decoded_arrays_and_nothing_else(long_trial):
    from contactbench.data.recording import adopting

    q = np.array(long_trial.q)
    strided = np.asfortranarray(long_trial.dq)
    with adopting():
        adopted = long_trial.replace(q=q, dq=strided)
    assert np.shares_memory(adopted.q, q) and not adopted.q.flags.writeable
    assert not np.shares_memory(adopted.dq, strided)  # not C-ordered: copied
    assert np.array_equal(adopted.dq, long_trial.dq)
    assert not np.shares_memory(long_trial.replace(q=q).q, q)  # outside `adopting`: a copy, as always


def test_two_recordings_of_one_name_are_refused_before_any_file(real_trials, tmp_path):
    from contactbench.compare.detect import write_detections
    from contactbench.data.errors import ContactbenchError

    trial = real_trials["a4"]
    with pytest.raises(ContactbenchError, match="two recordings would write .*a4"):
        write_detections({}, [trial, trial.replace(tau_J=trial.tau_J + 0.0)], tmp_path / "out")
    assert not (tmp_path / "out").exists()
