"""The shared contract, run over every registered detector (aeon/sklearn style)."""

import pickle

import numpy as np
import pytest

from compare import registry
from data.detector import Decisions, Detector, stream
from data.errors import DetectorError, NotFittedError

NAMES = registry.names()
TAG_KEYS = {"requires_fit", "classifies_gestures", "window", "hop", "needs_model", "family"}


_FITTED: dict[str, Detector] = {}


def fitted(name, contract_data, *, fresh=False):
    """A detector fitted on the contract data; cached per name (tests only read fitted state)."""
    if fresh or name not in _FITTED:
        detector = registry.make(name, **registry.entry(name).load()._test_params())
        train, _ = contract_data
        detector.fit(train)
        if fresh:
            return detector
        _FITTED[name] = detector
    return _FITTED[name]


@pytest.fixture(params=NAMES)
def name(request):
    return request.param


@pytest.fixture()
def contract_data(name, request):
    """Real recordings, or simulated ones with gesture labels for detectors that classify."""
    cls = registry.entry(name).load()
    fixture = "gesture_contract_data" if cls.get_tag("classifies_gestures") else "real_contract_data"
    return request.getfixturevalue(fixture)


def test_registry_builds_a_detector(name):
    detector = registry.make(name)
    assert isinstance(detector, Detector)
    assert TAG_KEYS <= set(detector.tags())
    assert detector.get_tag("window") >= 1 and detector.get_tag("hop") >= 1


def test_params_round_trip_through_clone(name):
    detector = registry.make(name, **registry.entry(name).load()._test_params())
    copy = detector.clone()
    assert type(copy) is type(detector) and copy is not detector
    assert repr(copy.get_params()) == repr(detector.get_params())
    assert set(detector.get_params()) == set(type(detector)._param_names())
    with pytest.raises(DetectorError, match="unknown parameter"):
        detector.clone().set_params(no_such_parameter=1)


def test_clone_is_unfitted(name, contract_data):
    detector = fitted(name, contract_data)
    assert detector.is_fitted
    assert not [k for k in vars(detector.clone()) if k.endswith("_") and not k.startswith("_")]


def test_use_before_fit_or_reset_is_refused(name, contract_data):
    _, test = contract_data
    unfitted = registry.make(name, **registry.entry(name).load()._test_params())
    if not unfitted.is_fitted:
        with pytest.raises(NotFittedError):
            unfitted.process(test)
    detector = fitted(name, contract_data)
    with pytest.raises(DetectorError, match="reset"):
        detector.update(test.sample(0))  # fitted, never reset


def test_decisions_are_well_formed(name, contract_data):
    detector = fitted(name, contract_data)
    _, test = contract_data
    out = detector.process(test)
    assert isinstance(out, Decisions) and len(out) == test.n_samples
    assert out.contact.dtype == bool and out.score.shape == (test.n_samples,)
    if detector.get_tag("classifies_gestures"):
        assert set(np.unique(out.gesture)) <= {-1, 0, 1, 2, 3, 4}
    else:
        assert np.all(out.gesture == -1)


def test_stream_equals_batch(name, contract_data):
    detector = fitted(name, contract_data)
    _, test = contract_data
    batch = detector.process(test)
    detector.reset(test.meta)
    streamed = stream(detector, test)
    assert batch.equals(streamed, atol=detector.tags().get("score_atol", 1e-9))


def test_causal_on_a_prefix(name, contract_data):
    detector = fitted(name, contract_data)
    _, test = contract_data
    full = detector.process(test)
    cut = test.n_samples * 2 // 3
    prefix = detector.process(test.slice(0, cut))
    assert np.array_equal(prefix.contact, full.contact[:cut])
    assert np.array_equal(prefix.gesture, full.gesture[:cut])
    np.testing.assert_allclose(prefix.score, full.score[:cut], atol=detector.tags().get("score_atol", 1e-9))


def test_reset_reruns_identically(name, contract_data):
    detector = fitted(name, contract_data)
    _, test = contract_data
    first, second = detector.process(test), detector.process(test)
    assert first.equals(second)


def test_pickles(name, contract_data):
    detector = fitted(name, contract_data)
    _, test = contract_data
    restored = pickle.loads(pickle.dumps(detector))
    assert restored.process(test).equals(detector.process(test))


def test_fit_is_deterministic(name, contract_data):
    _, test = contract_data
    first = fitted(name, contract_data, fresh=True).process(test)
    assert first.equals(fitted(name, contract_data, fresh=True).process(test))


def test_detects_real_contact(name, contract_data):
    """Every model-based detector must find most of the real touches in the contract data.

    (Learned detectors trained for a few epochs on this tiny set need not; tests/test_learned.py
    trains them properly.)
    """
    detector = fitted(name, contract_data)
    if detector.get_tag("family") == "learned":
        pytest.skip("learned detectors are checked on a real training run in tests/test_learned.py")
    _, test = contract_data
    out = detector.process(test)
    assert out.contact[test.contact == 1].mean() > 0.5
