import numpy as np
import pytest

from contactbench.compare import registry
from contactbench.compare.evaluate import evaluate, summarize
from contactbench.data.errors import DetectorError
from contactbench.observers.gestures import FEATURES, _predict_one


def test_gesture_rules_beat_chance(gesture_contract_data):
    train, _ = gesture_contract_data
    from contactbench.data.sim.builtin import DatasetSpec, simulate_job

    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=5,
        poses=("1",),
        recordings_per_gesture=2,
        touches_per_recording=4,
        free_motion_recordings=0,
    )
    test = [simulate_job(spec, job) for job in spec.jobs() if job["name"].endswith("-02")]
    summary = summarize(evaluate(registry.make("momentum-gestures"), test, train=train))
    assert summary["gesture"]["pooled"]["gesture_acc_pct"] > 45.0  # three classes: chance is 33 %


def test_contact_is_the_observers_and_gestures_only_inside_it(gesture_contract_data):
    train, test = gesture_contract_data
    rules = registry.make("momentum-gestures").fit(train)
    plain = registry.make("momentum").fit(train)
    out = rules.process(test)
    np.testing.assert_array_equal(out.contact, plain.process(test).contact)
    assert np.all(out.gesture[~out.contact] == 0) and np.all(out.gesture[out.contact] > 0)
    assert rules.tree_.n_features_in_ == len(FEATURES)


def test_single_row_prediction_matches_scikit_learn(gesture_contract_data):
    train, _ = gesture_contract_data
    rules = registry.make("momentum-gestures").fit(train)
    rows = np.random.default_rng(0).uniform(0, 30, (500, len(FEATURES)))
    expected = rules.tree_.predict(rows)
    assert [(_predict_one(rules.tree_, row)) for row in rows] == list(expected)


def test_needs_gesture_labels(real_trials):
    with pytest.raises(DetectorError, match="gesture labels"):
        registry.make("momentum-gestures").fit([real_trials["a4"]])
