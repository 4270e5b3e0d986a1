"""README "Extending contactbench": an observer added the way the table says works end to end.

The table's steps for an observer: a `ResidualEstimator` subclass, its name exported by
``observers/__init__.py`` (the registry's ``_observer("Name")`` looks it up there), one
``register(...)`` line in ``compare/registry.py``. Here the registry is a test-local copy, so the
real one is untouched.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactbench import observers
from contactbench.compare import registry
from contactbench.data.errors import DetectorError
from contactbench.data.params import positive
from contactbench.observers.residuals import ResidualEstimator
from contactbench.testing import CHECKS, check_detector


class SmoothedDirect(ResidualEstimator):
    """First-order low-pass of the quasi-static residual tau_J - g(q) - tau_f(dq) (Franka sign, Nm).

    Parameters
    ----------
    cutoff : float
        Corner frequency of the low-pass, Hz.
    """

    _constraints = {"cutoff": positive()}

    def __init__(self, *, cutoff: float = 20.0, friction: bool = True):
        self.cutoff = cutoff
        self.friction = friction

    def _raw(self, tau_J, terms) -> np.ndarray:
        _, _, g, tau_f = terms
        return tau_J - g - tau_f if self.friction else tau_J - g

    def _reset(self, q, dq, tau_J, terms) -> None:
        self._level = self._raw(tau_J, terms)

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        keep = np.exp(-2.0 * np.pi * self.cutoff * dt)
        self._level = keep * self._level + (1.0 - keep) * self._raw(tau_J, terms)
        return self._level.copy()


@pytest.fixture
def local_registry(monkeypatch):
    """A copy of the registry that the test may extend."""
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._registry()))
    return registry


def test_an_observer_added_as_the_readme_says(local_registry, monkeypatch, real_contract_data):
    local_registry.register("smoothed-direct", local_registry._observer("SmoothedDirect"),
                            "low-passed quasi-static residual + k-sigma thresholds")
    # without the observers/__init__.py step the preset cannot find its estimator
    with pytest.raises(AttributeError, match="SmoothedDirect"):
        local_registry.make("smoothed-direct")
    monkeypatch.setattr(observers, "SmoothedDirect", SmoothedDirect, raising=False)  # the __init__.py step

    assert "smoothed-direct" in local_registry.names()
    detector = local_registry.make("smoothed-direct", estimator__cutoff=10.0, bias_window=0.2)
    assert detector.get_params()["estimator__cutoff"] == 10.0
    with pytest.raises(DetectorError, match="cutoff"):
        local_registry.make("smoothed-direct", estimator__cutoff=-1.0)

    train, test = real_contract_data
    assert check_detector(detector, train=train, test=test) == [c.__name__ for c in CHECKS]
    decisions = detector.clone().fit(train).process(test)
    assert decisions.contact[test.contact == 1].mean() > 0.5  # it finds the real touches


def test_a_plugin_declares_how_it_is_kept_and_swept_by_tags(real_contract_data):
    """`compare.models` and `compare.operating` read a detector's class tags, never its class: a plugin
    detector that declares ``model_format`` / ``sweeps_contact_threshold`` is treated as declared."""
    from contactbench.compare.models import is_network, model_suffix, save_model
    from contactbench.compare.operating import sweepable
    from contactbench.learned import KNNDetector, NetworkDetector

    observer = registry.make("direct")  # plugins built on the observer detector, with their own tags
    plain = type("PlainPlugin", (type(observer),), {})
    torch_like = type("TorchPlugin", (type(observer),), {"_tags": {"model_format": "torch"}})
    skops_like = type("SkopsPlugin", (type(observer),), {"_tags": {"model_format": "skops"}})
    odd = type("OddPlugin", (type(observer),), {"_tags": {"model_format": "pickle"}})
    params = observer.get_params(deep=False)
    assert (model_suffix(plain(**params)), is_network(plain(**params))) == (".json", False)
    assert (model_suffix(torch_like(**params)), is_network(torch_like(**params))) == (".pt", True)
    assert model_suffix(skops_like(**params)) == ".skops"
    with pytest.raises(DetectorError, match="OddPlugin: model_format tag 'pickle'"):
        model_suffix(odd(**params))
    assert model_suffix(NetworkDetector(network="lstm")) == ".pt" and model_suffix(KNNDetector()) == ".skops"
    assert sweepable(plain(**params)) == "threshold_scale" and sweepable(KNNDetector()) == "contact_threshold"

    train, _ = real_contract_data
    fitted = skops_like(**params).fit(train)
    with pytest.raises(DetectorError, match=r"kept as a skops file: name the file \*\.skops"):
        save_model("skops-like", fitted, "model.json")
