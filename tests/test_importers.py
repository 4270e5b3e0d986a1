import gzip
import json
import shutil

import numpy as np
import pytest
from conftest import FREE_MOTION, STATIC, TRIALS, trial_csv

from contactbench.data.dataset import Dataset, import_sources
from contactbench.data.errors import FormatError, OutputExistsError
from contactbench.data.importers import TRIAL_LINK, read_paper_csv


def test_all_real_trials_import(real_trials):
    total = sum(r.n_samples for r in real_trials.values())
    dropped = sum(r.meta.extra["repeated_rows_dropped"] for r in real_trials.values())
    # the README's count of CSV rows; the repeated rows go (111 in all)
    assert total + dropped == 30_978 and dropped == 111
    assert sum(len(r.contact_events()) for r in real_trials.values()) == 152
    for name, rec in real_trials.items():
        assert rec.fs == 200.0 and rec.n_joints == 7
        assert rec.meta.extra["touched_link"] == TRIAL_LINK[name[0]]
        assert rec.meta.pose == "configuration1"
        assert 0.40 < rec.contact.mean() < 0.57
        # static pose: q_d constant, dq_d = 0, tau_J_d = 0
        assert np.ptp(rec.q_d, axis=0).max() == 0 and not rec.dq_d.any() and not rec.tau_J_d.any()
        np.testing.assert_allclose(rec.q_d[0], [0.062, 0.688, -0.079, -1.621, 0.028, 2.288, 0.847], atol=2e-3)


def test_trial_link_letters():
    assert TRIAL_LINK["a"] == 7 and TRIAL_LINK["g"] == 1


def test_plain_and_gzip_csv_give_the_same_recording(tmp_path, real_trials):
    plain = tmp_path / "c3" / "labeled_data.csv"  # the repository's own layout
    plain.parent.mkdir()
    with gzip.open(trial_csv("c3"), "rb") as src, open(plain, "wb") as dst:
        shutil.copyfileobj(src, dst)
    rec = read_paper_csv(plain)
    assert rec.name == "c3"
    np.testing.assert_array_equal(rec.tau_ext, real_trials["c3"].tau_ext)


def test_bad_csv_names_the_file_and_problem(tmp_path):
    wrong = tmp_path / "x1_labeled_data.csv"
    wrong.write_text("a,b\n1,2\n")
    with pytest.raises(FormatError, match=r"x1_labeled_data.csv: not the paper's 73-column"):
        read_paper_csv(wrong)
    text = gzip.open(trial_csv("f3"), "rt").read().splitlines()
    fields = text[5].split(",")
    fields[30] = "nan"
    text[5] = ",".join(fields)
    broken = tmp_path / "f3_labeled_data.csv"
    broken.write_text("\n".join(text))
    with pytest.raises(FormatError, match=r"column 'q_d0' has a missing or non-numeric value at data row 5"):
        read_paper_csv(broken)
    truncated = tmp_path / "t_labeled_data.csv.gz"
    truncated.write_bytes(trial_csv("f3").read_bytes()[:5000])
    with pytest.raises(FormatError, match="t_labeled_data.csv.gz"):
        read_paper_csv(truncated)


def test_gaz_free_motion_log(free_motion):
    rec = free_motion
    assert rec.n_samples == 20_544 and rec.fs == 1000.0
    assert rec.q_d is None and rec.dq_d is None and rec.tau_J_d is None and rec.tau_ext is None
    assert not rec.contact.any() and rec.meta.hand is False
    assert 20.9 < rec.duration < 21.1
    assert np.abs(rec.dq).max() > 1.0  # it really moves


def test_import_writes_mcap_and_index(tmp_path):
    out = tmp_path / "real"
    dataset = import_sources([STATIC, FREE_MOTION], out)
    assert len(dataset) == 11
    index = json.loads((out / "dataset.json").read_text())
    assert index["format"] == "contactbench-dataset"
    entries = {e["name"]: e for e in index["recordings"]}
    assert set(entries) == {*TRIALS, "gaz2019_exciting_trajectory"}
    assert entries["a4"]["labels"]["contact_events"] == 15 and entries["a4"]["pose"] == "configuration1"
    assert entries["gaz2019_exciting_trajectory"]["labels"]["contact_events"] == 0
    reopened = Dataset.open(out)
    assert reopened.load("b8").n_samples == entries["b8"]["n_samples"]


def test_import_never_overwrites_silently(tmp_path):
    out = tmp_path / "real"
    import_sources([trial_csv("a4")], out)
    before = (out / "a4.mcap").read_bytes()
    with pytest.raises(OutputExistsError, match="'a4'"):
        import_sources([trial_csv("a5"), trial_csv("a4")], out)
    # nothing written by the refused call
    assert (out / "a4.mcap").read_bytes() == before and not (out / "a5.mcap").exists()
    import_sources([trial_csv("a5")], out)
    assert {e.name for e in Dataset.open(out).entries} == {"a4", "a5"}
    import_sources([trial_csv("a4")], out, force=True)


def test_import_rejects_unknown_sources(tmp_path):
    with pytest.raises(FormatError, match="no such file"):
        import_sources([tmp_path / "missing"], tmp_path / "out")
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(FormatError, match="notes.txt: not a recognised log"):
        import_sources([other], tmp_path / "out")


def test_damaged_index_is_reported(tmp_path):
    (tmp_path / "dataset.json").write_text("{not json")
    with pytest.raises(FormatError, match="dataset.json: not valid JSON"):
        Dataset.open(tmp_path)
