"""The detector contract as one function: `check_detector` runs it on any detector, ours or a plugin's.

    from contactbench.testing import check_detector
    check_detector(MyDetector)             # or an instance, with train=/test= recordings of your own

Each check raises ``AssertionError`` naming the check and what failed; the function
returns the names of the checks that passed. Without recordings it uses a small
simulated dataset with gesture labels (pose 1 of the Panda, 6 recordings, seeded).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

TAG_KEYS = ("requires_fit", "classifies_gestures", "window", "hop", "needs_model", "family")


def contract_dataset(seed: int = 5):
    """The contract's simulated recordings with gesture labels: (training recordings, test recordings).

    Pose 1 of the Panda, two recordings per gesture of four touches each, no free motion:
    the ``-01`` recording of each gesture trains, the ``-02`` one tests. Seeded, so every
    call (the contract, the project's own tests) gives the same recordings.
    """
    from contactbench.data.sim import DatasetSpec, simulate_job

    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=seed,
        poses=("1",),
        recordings_per_gesture=2,
        touches_per_recording=4,
        free_motion_recordings=0,
    )
    recordings = [simulate_job(spec, job) for job in spec.jobs()]
    train = [r for r in recordings if r.name.endswith("-01")]
    test = [r for r in recordings if r.name.endswith("-02")]
    return train, test


def contract_recordings(seed: int = 5, *, dataset=None):
    """The data `check_detector` uses by default: `contract_dataset`'s training recordings and one test recording.

    ``dataset``: the (train, test) of `contract_dataset` when already simulated, to reuse it.
    """
    train, test = contract_dataset(seed) if dataset is None else dataset
    return train, test[1]


def check_detector(detector: Any, *, train: Sequence | None = None, test: Any = None) -> list[str]:
    """Run every contract check on a detector class or instance; returns the names of the passed checks.

    Parameters
    ----------
    detector : Detector subclass or instance
        A class is built with its ``_test_params()``.
    train, test : optional
        Training recordings and one test recording (default: `contract_recordings`).
    """
    from contactbench.data.detector import Detector

    if isinstance(detector, type):
        if not issubclass(detector, Detector):
            raise AssertionError(f"{detector.__name__} is not a contactbench Detector subclass")
        detector = detector(**detector._test_params())
    if not isinstance(detector, Detector):
        raise AssertionError(f"{detector!r} is not a contactbench Detector")
    if train is None or test is None:
        train, test = contract_recordings()
    passed = []
    fitted: dict[str, Any] = {}

    def fit_once():
        if "detector" not in fitted:
            fitted["detector"] = detector.clone().fit(train)
        return fitted["detector"]

    for check in CHECKS:
        try:
            check(detector, fit_once, list(train), test)
        except AssertionError as exc:
            raise AssertionError(f"{type(detector).__name__}: {check.__name__} failed: {exc}") from exc
        passed.append(check.__name__)
    return passed


# ---------------------------------------------------------------------- checks
def check_parameters(detector, fit_once, train, test) -> None:
    """Keyword-only hyper-parameters, stored verbatim; tags complete."""
    cls = type(detector)
    assert set(detector.get_params(deep=False)) == set(cls._param_names()), "get_params() differs from __init__'s"
    missing = [k for k in TAG_KEYS if k not in detector.tags()]
    assert not missing, f"missing tags {missing}"
    assert detector.get_tag("window") >= 1 and detector.get_tag("hop") >= 1, "window and hop must be >= 1"


def check_clone(detector, fit_once, train, test) -> None:
    """`clone` gives an equal, separate, unfitted copy; an unknown parameter is refused."""
    from contactbench.data.errors import DetectorError

    copy = detector.clone()
    assert type(copy) is type(detector) and copy is not detector
    assert repr(copy.get_params()) == repr(detector.get_params()), "clone changed the parameters"
    try:
        detector.clone().set_params(no_such_parameter=1)
    except DetectorError:
        pass
    else:
        raise AssertionError("set_params accepted an unknown parameter")


def check_use_before_fit_and_reset(detector, fit_once, train, test) -> None:
    """Using an unfitted detector, or updating before reset, is a clear error."""
    from contactbench.data.errors import DetectorError, NotFittedError

    unfitted = detector.clone()
    if not unfitted.is_fitted:
        try:
            unfitted.process(test)
        except NotFittedError:
            pass
        else:
            raise AssertionError("process() ran before fit()")
    model = fit_once()  # this check runs before any other uses it: never reset yet
    try:
        model.update(test.sample(0))
    except DetectorError:
        pass
    else:
        raise AssertionError("update() ran before reset()")


def check_fitted_state(detector, fit_once, train, test) -> None:
    """Fitted state ends in ``_`` and a clone of a fitted detector carries none of it."""
    model = fit_once()
    assert model.is_fitted, "is_fitted is false after fit()"
    leftovers = [k for k in vars(model.clone()) if k.endswith("_") and not k.startswith("_")]
    assert not leftovers, f"clone keeps fitted state {leftovers}"


def check_decisions(detector, fit_once, train, test) -> None:
    """Decisions align to the recording: bool contact, gesture ids or -1, one score per sample."""
    from contactbench.data.detector import Decisions

    out = fit_once().process(test)
    assert isinstance(out, Decisions) and len(out) == test.n_samples
    assert out.contact.dtype == bool and out.score.shape == (test.n_samples,)
    if detector.get_tag("classifies_gestures"):
        assert set(np.unique(out.gesture)) <= {-1, 0, 1, 2, 3, 4}, "unknown gesture ids"
    else:
        assert np.all(out.gesture == -1), "a detector that does not classify must report gesture -1"
    if detector.get_tag("isolates") or detector.get_params().get("isolate") is True:  # the tag, or isolate=True
        named = out.link[out.link >= 0]
        assert np.all((named >= 1) & (named <= test.n_joints + 1)), "a named body must be 1..n + 1"
        assert np.all(out.contact[out.link >= 0]), "a body is named only during contact"
    else:
        assert np.all(out.link == -1), "a detector that does not isolate must report link -1"


def check_stream_equals_batch(detector, fit_once, train, test) -> None:
    """`process` equals streaming the recording sample by sample."""
    from contactbench.data.detector import stream

    model = fit_once()
    batch = model.process(test)
    model.reset(test.meta)
    assert batch.equals(stream(model, test), atol=model.tags().get("score_atol", 1e-9)), "stream != batch"


def check_causal(detector, fit_once, train, test) -> None:
    """A decision uses past samples only: a prefix of the recording gives the same decisions."""
    model = fit_once()
    full = model.process(test)
    cut = test.n_samples * 2 // 3
    prefix = model.process(test.slice(0, cut))
    assert np.array_equal(prefix.contact, full.contact[:cut]), "contact depends on the future"
    assert np.array_equal(prefix.gesture, full.gesture[:cut]), "gesture depends on the future"
    assert np.array_equal(prefix.link, full.link[:cut]), "the named body depends on the future"
    np.testing.assert_allclose(prefix.score, full.score[:cut], atol=model.tags().get("score_atol", 1e-9))


def check_reset_reruns(detector, fit_once, train, test) -> None:
    """`reset` clears every buffer: two runs give the same decisions."""
    model = fit_once()
    assert model.process(test).equals(model.process(test)), "a second run differs"


def check_pickles(detector, fit_once, train, test) -> None:
    """A fitted detector survives pickling (worker processes, caches) unchanged."""
    model = fit_once()
    assert pickle.loads(pickle.dumps(model)).process(test).equals(model.process(test)), "unpickled detector differs"


def check_fit_deterministic(detector, fit_once, train, test) -> None:
    """Two fits with the same parameters give the same decisions (every random choice is seeded)."""
    first = detector.clone().fit(train).process(test)
    assert first.equals(detector.clone().fit(train).process(test)), "two fits differ"


CHECKS: tuple[Callable, ...] = (
    check_parameters, check_clone, check_use_before_fit_and_reset, check_fitted_state, check_decisions,
    check_stream_equals_batch, check_causal, check_reset_reruns, check_pickles, check_fit_deterministic,
)
