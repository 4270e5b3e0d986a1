"""Bags of a lab's own robot: written here with rosbags from the real trials (and the 1 kHz simulator),
in every storage and message layout, then imported back."""

from __future__ import annotations

import numpy as np
import pytest
from bag_writers import EPOCH, write_ros1_bag, write_ros2_bag

from contactbench.data.bags import BagOptions, gap_count, read_bag
from contactbench.data.errors import FormatError, UnknownRobotError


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

    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=4,
        poses=("1",),
        gestures=("P",),
        recordings_per_gesture=1,
        touches_per_recording=2,
        free_motion_recordings=0,
        config=SimulationConfig(fs_record=1000.0),
    )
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
    from conftest import trial_csv
    from typer.testing import CliRunner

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
