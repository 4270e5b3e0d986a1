"""Generalisation studies: their data (random poses, combined parts), their pages and answers."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import REALDATA
from typer.testing import CliRunner

from contactbench.compare.cli import app
from contactbench.data.errors import ContactbenchError
from contactbench.data.robots import PANDA
from contactbench.data.sim.builtin import DatasetSpec, generate_dataset, workspace_poses


def test_workspace_poses_are_seeded_clear_and_within_limits():
    poses = workspace_poses("panda", 6, seed=3)
    assert poses == workspace_poses("panda", 6, seed=3) != workspace_poses("panda", 6, seed=4)
    assert [name for name, _ in poses] == [f"r{k:02d}" for k in range(1, 7)]
    q = np.array([q for _, q in poses])
    assert np.all(q >= np.asarray(PANDA.lower)) and np.all(q <= np.asarray(PANDA.upper))
    near = workspace_poses("panda", 4, seed=3, prefix="n", around=PANDA.poses, radius=(0.3, 0.9))
    training = np.array(list(PANDA.poses.values()))
    distances = [np.min(np.linalg.norm(training - np.array(q), axis=1)) for _, q in near]
    # each pose lies at its radius from one training pose (never farther; nearer only to another one)
    assert np.all(np.array(distances) <= np.linspace(0.3, 0.9, 4) + 1e-3) and distances[0] == pytest.approx(
        0.3, abs=1e-3
    )


def test_extra_poses_and_prefix_shape_names_and_key_but_not_the_builtin_key():
    assert DatasetSpec().key() == DatasetSpec(prefix="", extra_poses=()).key()
    extra = workspace_poses("panda", 1, seed=0)
    spec = DatasetSpec(poses=("r01",), extra_poses=extra, prefix="x-", recordings_per_gesture=1,
                       moving_recordings_per_gesture=0, free_motion_recordings=0)
    assert spec.key() != DatasetSpec(poses=("r01",), extra_poses=extra, recordings_per_gesture=1,
                                     moving_recordings_per_gesture=0, free_motion_recordings=0).key()
    assert {job["name"] for job in spec.jobs()} == {"x-poser01-ST-01", "x-poser01-P-01", "x-poser01-G-01"}
    for bad in ({"extra_poses": (("1", extra[0][1]),)}, {"extra_poses": (("z", (0.0,) * 6),)},
                {"extra_poses": (("z", (9.0,) * 7),)}, {"extra_poses": (("z", (float("nan"),) * 7),)},
                {"prefix": "../x"}, {"seed": -1}, {"seed": 2**32}, {"seed": 1.5}):
        with pytest.raises(ContactbenchError):
            DatasetSpec(**bad)


def test_combined_datasets_hold_every_part_and_refuse_a_name_twice(tmp_path):
    from contactbench.data.dataset import combine_datasets

    small = dict(poses=("1",), gestures=("P",), recordings_per_gesture=1, touches_per_recording=1,
                 free_motion_recordings=0, moving_recordings_per_gesture=0)
    a = generate_dataset(tmp_path / "a", DatasetSpec(**small))
    b = generate_dataset(tmp_path / "b", DatasetSpec(**small, prefix="b-", links=(4,)))
    both = combine_datasets(tmp_path / "ab", [a, b])
    assert [e.name for e in both.entries] == ["pose1-P-01", "b-pose1-P-01"]
    assert both.load("b-pose1-P-01").n_samples == b.entries[0].n_samples
    with pytest.raises(ContactbenchError, match="also in another part"):
        combine_datasets(tmp_path / "aa", [a, a])
    assert not (tmp_path / "aa").exists()
    with pytest.raises(ContactbenchError, match="already exists"):
        combine_datasets(tmp_path / "ab", [a])


def test_a_small_poses_study_answers_from_its_own_table(tmp_path):
    from contactbench.compare.studies import StudySettings, run_studies

    settings = StudySettings(out=str(tmp_path / "studies"), detectors=("momentum",), size="small", jobs=1,
                             realdata=str(REALDATA))
    for name, answer in (("motion", "An earlier motion answer."), ("robots", 42)):  # the second is not ours
        (tmp_path / "studies" / name).mkdir(parents=True)
        (tmp_path / "studies" / name / "study.json").write_text(
            json.dumps({"name": name, "answer": answer, "seconds": 1})
        )
    index = run_studies(["poses"], settings, echo=lambda text: None)
    text = index.read_text()
    assert "An earlier motion answer." in text and "robots/study.html" not in text
    assert text.index("motion/study.html") < text.index("poses/study.html")
    study = json.loads((tmp_path / "studies" / "poses" / "study.json").read_text())
    assert index.read_text().count("poses/study.html") == 1 and study["answer"] in index.read_text()
    [table] = [body for title, body in study["tables"] if title.startswith("Figures by")]
    head, _, row = (line.strip("|").split("|") for line in table.splitlines()[:3])
    cells = dict(zip((h.strip() for h in head), (c.strip() for c in row)))
    dfr = [cells[key] for key in cells if key.startswith("DFR %")]  # nearest bin first
    near, far = dfr[0], dfr[-1]
    assert re.search(rf"DFR {float(near):.1f} % at .* and {float(far):.1f} % at", study["answer"])
    assert (tmp_path / "studies" / "poses" / "poses" / "report.html").is_file()
    assert (tmp_path / "studies" / "poses" / "figure.png").read_bytes()[:4] == b"\x89PNG"


def test_study_command_refuses_bad_options_with_one_line(tmp_path):
    runner = CliRunner()
    for args, message in (
        (["study", "nowhere"], "one of motion"),
        (["study", "poses", "--size", "huge"], "--size must be one of 'full', 'small', got 'huge'"),
        (["study", "poses", "--max-epochs", "0"], "--max-epochs must be >= 1, got 0"),
        (["study", "poses", "--detectors", "nope"], "nope"),
        (["study", "poses", "--seed", "-1"], "--seed"),
        (["run", "--seed", "-1"], "--seed"),
        (["simulate", "--seed", str(2**32)], "--seed"),
        (["study", "poses", "--realdata", str(tmp_path / "nowhere")], "no such folder"),
    ):
        result = runner.invoke(app, [*args, "--out", str(tmp_path / "s")])
        assert result.exit_code != 0 and message in result.output and "Traceback" not in result.output
    assert not (tmp_path / "s").exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("keep me")
    result = runner.invoke(app, ["study", "poses", "--out", str(tmp_path / "mine")])
    assert result.exit_code != 0 and "not contactbench studies" in result.output
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["thesis.tex"]


def test_study_settings_name_the_setting_not_a_cli_option():
    """The settings are a library object: their errors name the field; the CLI names its own options."""
    from contactbench.compare.studies import StudySettings

    for field, value, problem in (("jobs", 0, "must be >= 1"), ("seed", -1, "must be >= 0"),
                                  ("size", "huge", "must be one of 'full', 'small'"),
                                  ("max_epochs", 0, "must be >= 1"), ("detectors", (), "must name at least one")):
        with pytest.raises(ContactbenchError) as caught:
            StudySettings(**{field: value})
        assert str(caught.value).startswith(f"study setting {field} {problem}") and "--" not in str(caught.value)
    assert StudySettings(jobs=1, seed=2**32 - 1, size="small").size == "small"
