"""The shared contract, run over every registered detector with `contactbench.testing.check_detector`."""

import pytest

from contactbench.compare import registry
from contactbench.testing import CHECKS, check_detector

NAMES = registry.names()


def _data(name, request):
    """Real recordings, or simulated ones with gesture labels for detectors that classify."""
    cls = registry.entry(name).load()
    fixture = "gesture_contract_data" if cls.get_tag("classifies_gestures") else "real_contract_data"
    return request.getfixturevalue(fixture)


def _detector(name):
    return registry.make(name, **registry.entry(name).load()._test_params())


@pytest.mark.parametrize("name", NAMES)
def test_contract(name, request):
    train, test = _data(name, request)
    assert check_detector(_detector(name), train=train, test=test) == [c.__name__ for c in CHECKS]


@pytest.mark.parametrize("name", [n for n in NAMES if registry.entry(n).load().get_tag("family") != "learned"])
def test_detects_real_contact(name, request):
    """Every model-based detector finds most of the real touches in the contract data.

    (Learned detectors trained for a few epochs on this tiny set need not; tests/test_learned.py
    trains them properly.)
    """
    train, test = _data(name, request)
    out = _detector(name).fit(train).process(test)
    assert out.contact[test.contact == 1].mean() > 0.5


def test_check_detector_catches_a_broken_detector():
    """The contract is not vacuous: a detector whose batch path differs from streaming fails it."""
    import numpy as np

    from contactbench.data.detector import Decision, Decisions, Detector

    class Broken(Detector):
        """Streams |tau_J| > 30 Nm but batches the opposite."""

        def __init__(self, *, level: float = 30.0):
            self.level = level

        def _update(self, sample):
            return Decision(t=sample.t, contact=bool(np.abs(sample.tau_J).max() > self.level))

        def _process(self, recording):
            out = Decisions.empty(recording.n_samples)
            out.contact[:] = np.abs(recording.tau_J).max(axis=1) <= self.level
            return out

    with pytest.raises(AssertionError, match="check_stream_equals_batch"):
        check_detector(Broken)
