"""Shared fixtures: the real Franka recordings in ../shared/realdata, read once per session."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CONTACTBENCH_SHARED", REPO.parent / "shared"))
REALDATA = SHARED / "realdata"
STATIC = REALDATA / "tactileGestureDetection_configuration1"
STATIC_CSV = STATIC / "labeled_data"
FREE_MOTION = REALDATA / "gaz2019_exciting_trajectory"
TRIALS = ("a4", "a5", "b6", "b8", "c12", "c2", "c3", "d3", "f2", "f3")


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """Tests never read or write the user's cache (decoded recordings, built-in datasets)."""
    previous = os.environ.get("CONTACTBENCH_CACHE")
    os.environ["CONTACTBENCH_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if previous is None:
        os.environ.pop("CONTACTBENCH_CACHE", None)
    else:
        os.environ["CONTACTBENCH_CACHE"] = previous


def trial_csv(name: str) -> Path:
    """Path of one real static trial's labelled CSV."""
    return STATIC_CSV / f"{name}_labeled_data.csv.gz"


@pytest.fixture(scope="session")
def real_trials():
    """All ten real static trials as Recordings, keyed by trial name."""
    from contactbench.data.importers import read_paper_csv

    if not STATIC_CSV.is_dir():
        pytest.fail(f"real data not found at {STATIC_CSV} (set CONTACTBENCH_SHARED)")
    return {name: read_paper_csv(trial_csv(name)) for name in TRIALS}


@pytest.fixture(scope="session")
def free_motion():
    """The real Gaz et al. free-motion log."""
    from contactbench.data.importers import read_gaz_log

    return read_gaz_log(FREE_MOTION)


@pytest.fixture(scope="session")
def real_contract_data(real_trials):
    """Small real training and test recordings for the generic detector contract."""
    train = [real_trials["a4"].slice(0, 900), real_trials["b6"].slice(0, 900)]
    test = real_trials["c2"].slice(0, 700)
    return train, test


@pytest.fixture(scope="session")
def gesture_recordings():
    """The contract's simulated recordings with gesture labels (`contactbench.testing.contract_dataset`)."""
    from contactbench.testing import contract_dataset

    return contract_dataset()


@pytest.fixture(scope="session")
def gesture_contract_data(gesture_recordings):
    """The contract's data for detectors that classify: `contactbench.testing.contract_recordings`."""
    from contactbench.testing import contract_recordings

    return contract_recordings(dataset=gesture_recordings)


def static_sim(seed: int):
    """Pose 1: 3 simulated recordings of 6 touches per gesture, no motion; (training side, the -03 test side)."""
    from contactbench.data.sim.builtin import DatasetSpec, simulate_job

    spec = DatasetSpec(moving_recordings_per_gesture=0, seed=seed, poses=("1",), recordings_per_gesture=3,
                       touches_per_recording=6, free_motion_recordings=0)
    recordings = [simulate_job(spec, job) for job in spec.jobs()]
    return [r for r in recordings if not r.name.endswith("-03")], [r for r in recordings if r.name.endswith("-03")]


def make_recording(n=50, joints=7, fs=100.0, **overrides):
    """A small synthetic recording for validation and format tests."""
    from contactbench.data.recording import Recording, RecordingMeta

    rng = np.random.default_rng(0)
    values = dict(
        t=np.arange(n) / fs,
        q=rng.normal(size=(n, joints)),
        dq=rng.normal(size=(n, joints)),
        tau_J=rng.normal(size=(n, joints)),
        meta=RecordingMeta(name="synthetic", fs=fs),
    )
    values.update(overrides)
    return Recording(**values)
