"""A lab's path: label a recording, fit and keep a model, run it on unlabelled recordings, read the decisions
in Foxglove (MCAP) and pandas, split by folders, and keep detectors to the rate they were built for."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO, trial_csv
from typer.testing import CliRunner

from contactbench.compare.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    """Two imported real trials to train on and one to test on."""
    root = tmp_path_factory.mktemp("real")
    for folder, names in (("train", ("a4", "b6")), ("test", ("c2",))):
        result = runner.invoke(app, ["import", *(str(trial_csv(n)) for n in names), "--out", str(root / folder)])
        assert result.exit_code == 0, result.output
    return root


@pytest.mark.parametrize("name, suffix", [("momentum", "json"), ("franka-threshold", "json"),
                                          ("momentum-gestures", "json"), ("stft2dcnn", "pt"), ("knn", "skops"),
                                          ("minirocket", "skops")])
def test_a_kept_model_decides_as_the_fitted_one(real, tmp_path, gesture_contract_data, name, suffix):
    from contactbench.compare import registry
    from contactbench.compare.models import load_model, save_model

    if name in ("momentum-gestures", "stft2dcnn", "knn", "minirocket"):
        train, test = gesture_contract_data
    else:
        from contactbench.data.dataset import load_recordings

        train, [test] = load_recordings([real / "train"]), load_recordings([real / "test"])
    params = {"stft2dcnn": {"max_epochs": 2, "hop": 2}, "knn": {"max_k": 3, "hop": 4},
              "minirocket": {"n_kernels": 200, "hop": 4}}.get(name, {})
    fitted = registry.make(name, **params).fit(train)
    path = save_model(name, fitted, tmp_path / f"model.{suffix}")
    loaded_name, loaded = load_model(path)
    assert loaded_name == name
    assert loaded.process(test).equals(fitted.process(test), atol=1e-6)


def test_a_damaged_json_model_is_refused(real, tmp_path):
    from contactbench.compare.models import load_model
    from contactbench.data.errors import FormatError

    result = runner.invoke(app, ["fit", "momentum", "--train", str(real / "train"), "--out", str(tmp_path / "m.json")])
    assert result.exit_code == 0, result.output
    content = json.loads((tmp_path / "m.json").read_text())
    content["state"]["rule_"]["state"]["thresholds_"]["array"][0] *= 2  # an edited threshold
    (tmp_path / "bad.json").write_text(json.dumps(content))
    with pytest.raises(FormatError, match="SHA-256"):
        load_model(tmp_path / "bad.json")
    wrong = runner.invoke(app, ["fit", "stft2dcnn", "--train", str(real / "train"), "--out", str(tmp_path / "n.json")])
    assert wrong.exit_code == 2 and "*.pt" in wrong.output


def test_detect_writes_mcap_parquet_and_csv_that_tools_open(real, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    model = tmp_path / "franka.json"
    runner.invoke(app, ["fit", "franka-threshold", "--train", str(real / "train"), "--out", str(model)])
    out = tmp_path / "decisions"
    result = runner.invoke(app, ["detect", "momentum", "--train", str(real / "train"), "--model", str(model),
                                 "--data", str(real / "test"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    path = out / "c2.mcap"
    with open(path, "rb") as stream:  # mcap + mcap-ros2-support
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        for _, channel, _, message in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/contactbench/detections/momentum":
                assert len(message.channels) == 7 and message.link == -1  # momentum names no body
    from contactbench.data.mcap_io import read_mcap

    source = read_mcap(real / "test" / "c2.mcap")
    assert (
        counts["/contactbench/detections/momentum"]
        == counts["/contactbench/detections/franka-threshold"]
        == source.n_samples
    )
    assert counts["/franka_robot_state_broadcaster/measured_joint_states"] == source.n_samples
    from rosbags.highlevel import AnyReader  # and rosbags, from the schemas in the file

    with AnyReader([path]) as reader:
        topics = {c.topic for c in reader.connections}
        assert {"/contactbench/detections/momentum", "/contactbench/labels"} <= topics
    import pandas as pd

    table = pd.read_parquet(out / "c2.parquet")
    assert len(table) == source.n_samples and {"momentum.contact", "franka-threshold.score", "tau_J_1"} <= set(table)
    assert (pd.read_csv(out / "c2.csv")["momentum.contact"] == table["momentum.contact"]).all()
    again = runner.invoke(app, ["detect", "--model", str(model), "--data", str(real / "test"), "--out", str(out)])
    assert again.exit_code == 2 and "already exists" in again.output


def test_label_intervals_and_pandas_round_trip(real, tmp_path):
    from contactbench.data.mcap_io import read_mcap
    from contactbench.data.recording import Recording

    source = real / "test" / "c2.mcap"
    intervals = tmp_path / "touches.csv"
    intervals.write_text("start_s,end_s,gesture\n2.0,2.5,P\n4.0,4.1,ST\n")
    out = tmp_path / "labelled.mcap"
    result = runner.invoke(app, ["label", str(source), "--intervals", str(intervals), "--out", str(out)])
    assert result.exit_code == 0, result.output
    labelled = read_mcap(out)
    inside = (labelled.t >= 2.0) & (labelled.t < 2.5)
    assert labelled.contact[inside].all() and labelled.gesture[inside].tolist() == [2] * int(inside.sum())
    original = read_mcap(source)
    np.testing.assert_array_equal(labelled.tau_J, original.tau_J)  # sensor data untouched
    bad = tmp_path / "bad.csv"
    bad.write_text("start_s,end_s,gesture\n2.0,1.0,P\n")
    refused = runner.invoke(app, ["label", str(source), "--intervals", str(bad), "--out", str(tmp_path / "x.mcap")])
    assert refused.exit_code == 2 and "bad.csv" in refused.output and "start_s < end_s" in refused.output
    frame = labelled.to_pandas()
    back = Recording.from_pandas(frame, labelled.meta)
    for name in ("t", "q", "tau_J", "tau_ext", "contact", "gesture"):
        np.testing.assert_array_equal(getattr(back, name), getattr(labelled, name))


def test_run_on_folders_of_my_own_and_load_run(real, tmp_path):
    from contactbench.compare import load_run

    out = tmp_path / "mine"
    result = runner.invoke(app, ["run", "-d", "momentum", "-d", "franka-threshold", "--train", str(real / "train"),
                                 "--test", str(real / "test"), "--out", str(out), "--save-models"])
    assert result.exit_code == 0, result.output
    frame = load_run(out)
    acc = frame[(frame.detector == "momentum") & (frame.recording == "c2") & (frame.metric == "acc_pct")]["value"]
    assert len(acc) == 1 and acc.iloc[0] > 90
    assert (out / "models" / "momentum--user-split.json").is_file()


def test_a_detector_refuses_a_recording_at_another_rate(tmp_path):
    from contactbench.data.sim import DatasetSpec, SimulationConfig, generate_dataset

    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=6,
        poses=("1",),
        recordings_per_gesture=1,
        touches_per_recording=3,
        free_motion_recordings=0,
        config=SimulationConfig(fs_record=1000.0),
    )
    data = generate_dataset(tmp_path / "khz", spec).root
    args = ["score", "lstm", "--param", "max_epochs=1", "--leave-one-out", "--data", str(data)]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2 and "1000.0 Hz" in refused.output and "--resample" in refused.output
    converted = runner.invoke(app, [*args, "--resample"])
    assert converted.exit_code == 0, converted.output
    observer = runner.invoke(app, ["score", "momentum", "--leave-one-out", "--data", str(data)])
    assert observer.exit_code == 0, observer.output  # observers take any rate


def test_resampling_keeps_the_signal_and_the_labels(real_trials):
    from contactbench.data.resample import resample

    source = real_trials["a4"]
    fast = resample(source, 1000.0)
    assert abs(fast.fs - 1000.0) < 1e-6 and abs(fast.duration - source.duration) < 0.01
    back = resample(fast, 200.0)
    inner = slice(20, back.n_samples - 20)
    error = back.tau_J[inner, 0] - np.interp(back.t[inner], source.t, source.tau_J[:, 0])
    assert np.percentile(np.abs(error), 99) < 0.5 and np.abs(error).max() < 2.0
    assert abs(fast.contact.mean() - source.contact.mean()) < 0.01


def test_the_shipped_foxglove_layout_is_current(tmp_path):
    from contactbench.compare.detect import foxglove_layout

    shipped = (REPO / "compare" / "foxglove_layout.json").read_text()
    assert shipped == foxglove_layout()
    layout = json.loads(shipped)
    paths = [p["value"] for plot in layout["configById"].values() for p in plot["paths"]]
    assert "/contactbench/detections/momentum.contact" in paths and "/contactbench/labels.contact" in paths
    result = runner.invoke(app, ["foxglove-layout", "--out", str(tmp_path / "layout.json")])
    assert result.exit_code == 0 and (tmp_path / "layout.json").read_text() == shipped


class NotOurs:
    """A type no contactbench model holds."""


def test_a_skops_model_with_untrusted_types_is_refused(tmp_path):
    import skops.io

    from contactbench.compare.models import load_model
    from contactbench.data.errors import FormatError

    path = tmp_path / "evil.skops"
    skops.io.dump({"format": "contactbench-model", "version": 1, "detector": "knn", "state": {"x_": NotOurs()}}, path)
    with pytest.raises(FormatError, match="does not load"):
        load_model(path)


def test_unlabelled_recordings_work_with_inspect_detect_and_bench(real, tmp_path):
    from contactbench.compare.bench import bench
    from contactbench.data.dataset import import_sources
    from contactbench.data.mcap_io import read_mcap, write_mcap

    source = read_mcap(real / "test" / "c2.mcap").replace(contact=None)
    write_mcap(source, tmp_path / "c2.mcap")
    data = import_sources([tmp_path / "c2.mcap"], tmp_path / "unlabelled").root
    shown = runner.invoke(app, ["inspect", str(data / "c2.mcap")])
    assert shown.exit_code == 0 and "labels      none" in shown.output
    scored = runner.invoke(app, ["score", "momentum", "--train", str(real / "train"), "--data", str(data)])
    assert scored.exit_code == 2 and "without labels" in scored.output and "c2" in scored.output
    detected = runner.invoke(app, ["detect", "momentum", "--train", str(real / "train"), "--data", str(data),
                                   "--out", str(tmp_path / "out"), "--no-tables"])
    assert detected.exit_code == 0, detected.output
    rows = {row["detector"]: row for row in bench(["momentum", "lstm"], data)}
    assert rows["momentum"]["median_us"] > 0 and "no labels" in rows["lstm"]["skipped"]


def test_detections_in_mcap_carry_the_named_body(real_trials, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from contactbench.data.detector import Decisions
    from contactbench.data.mcap_io import write_mcap

    recording = real_trials["b8"]
    decisions = Decisions.empty(recording.n_samples)
    decisions.contact[:] = recording.contact == 1
    decisions.link[decisions.contact] = 6
    path = write_mcap(recording, tmp_path / "b8.mcap", detections={"isolating": decisions})
    links = []
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, message in reader.iter_decoded_messages(topics=["/contactbench/detections/isolating"]):
            links.append(message.link)
    assert np.array_equal(np.array(links), np.where(recording.contact == 1, 6, -1))
