import numpy as np
import pytest

from contactbench.compare import registry
from contactbench.compare.evaluate import evaluate, summarise
from contactbench.data.errors import DetectorError
from contactbench.observers.gestures import FEATURES, _predict_one


def test_gesture_rules_beat_chance(gesture_recordings):
    train, test = gesture_recordings
    summary = summarise(evaluate(registry.make("momentum-gestures"), test, train=train))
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


def test_the_tree_seed_is_named_seed_and_models_kept_with_random_state_still_load(gesture_contract_data, tmp_path):
    """``seed`` (the name a run's seed reaches) sets the tree's tie-breaking; a model file written when the
    parameter was called ``random_state`` loads with that value as ``seed``."""
    import json

    from contactbench.compare.models import load_model, save_model

    train, test = gesture_contract_data
    rules = registry.make("momentum-gestures", seed=7).fit(train)
    assert rules.tree_.random_state == 7 and "random_state" not in rules.get_params()
    path = save_model("momentum-gestures", rules, tmp_path / "rules.json")
    content = json.loads(path.read_text())
    content["params"]["random_state"] = content["params"].pop("seed")  # as the file of an earlier version
    path.write_text(json.dumps(content))
    name, loaded = load_model(path)
    assert name == "momentum-gestures" and loaded.seed == 7
    assert loaded.process(test).equals(rules.process(test))
    with pytest.raises(DetectorError, match="random_state"):
        registry.make("momentum-gestures", random_state=1)
