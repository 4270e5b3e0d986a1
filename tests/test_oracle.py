"""The oracle that bounds gesture accuracy: told where each touch is, it classifies it from a signal's prefix."""

import numpy as np
import pytest
from conftest import static_sim

from contactbench.compare.oracle import oracle_accuracy, oracle_since_onset, touch_features
from contactbench.data.errors import DetectorError


@pytest.fixture(scope="module")
def sim():
    """Pose 1, seed 5: 3 recordings of 6 touches per gesture; the -03 ones test."""
    return static_sim(5)


def test_one_feature_row_per_touch_and_its_gesture(sim):
    train, _ = sim
    touches = touch_features(train, "truth", prefix_bins=2)
    assert len(touches.gestures) == sum(len(r.contact_events()) for r in train) == 36
    assert set(touches.gestures) == {1, 2, 3}
    assert np.isfinite(touches.features).all()
    # a longer prefix changes the features; the whole touch is another prefix again
    assert not np.allclose(touches.features, touch_features(train, "truth", prefix_bins=5).features)


def test_the_true_torque_separates_the_gestures(sim):
    train, test = sim
    whole = oracle_accuracy(train, test, source="truth", prefix_bins=None)
    assert whole["all"] > 70 and set(whole) == {"all", "ST", "P", "G"}  # chance is 33 %
    curve = oracle_since_onset(train, test, source="measured")
    assert len(curve) == 6 and all(0 <= v <= 100 for v in curve)


def test_the_truth_oracle_needs_simulator_truth(sim, real_trials):
    from dataclasses import replace

    train, _ = sim
    with pytest.raises(DetectorError, match="no simulator truth"):
        touch_features([replace(train[0], truth=None)], "truth", prefix_bins=1)
    with pytest.raises(DetectorError, match="no gesture labels"):
        touch_features([real_trials["a4"]], "measured", prefix_bins=1)
    with pytest.raises(DetectorError, match="oracle source"):
        touch_features(train, "guess", prefix_bins=1)
