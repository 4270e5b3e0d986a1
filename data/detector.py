"""The `Detector` contract every contact detector implements.

It lives beside `Recording` because both detector packages (``observers`` and
``learned``) implement it and neither may import ``compare``.

The shape borrows from three libraries:

- scikit-learn: keyword-only hyper-parameters stored verbatim by ``__init__``,
  `get_params` read from the signature (nested parts as ``part__name``), `clone`,
  fitted state ending in ``_`` (`contactbench.data.params.Params`);
- aeon: public methods validate and then call private ``_fit`` / ``_reset`` /
  ``_update`` / ``_process``; capabilities are declared as class tags;
- river: ``update(sample)`` per step, the latest result read from properties.

Subclass checklist: keyword-only ``__init__`` that only stores its arguments,
``_update`` (causal, one sample), optionally ``_fit``, ``_reset`` and a vectorised
``_process`` that must equal streaming, and ``_test_params`` for the contract tests.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from contactbench.data.errors import DetectorError, NotFittedError
from contactbench.data.params import Params
from contactbench.data.recording import Recording, RecordingMeta, Sample


@dataclass(frozen=True)
class Decision:
    """A detector's output at one sample.

    Attributes
    ----------
    t : float
        Time of the newest sample the decision used (s).
    contact : bool
    gesture : int
        Gesture id (`data.recording.GESTURES`), or -1 when the detector does not classify.
    score : float
        Detector-specific evidence (residual over threshold, class probability...),
        larger means more contact.
    link : int
        The touched body the detector names (1..n links, n + 1 the hand), or -1 when
        it names none (no contact, or the detector does not isolate).
    """

    t: float
    contact: bool
    gesture: int = -1
    score: float = 0.0
    link: int = -1


@dataclass(frozen=True)
class Decisions:
    """Per-sample decisions over a whole recording, aligned to ``recording.t``.

    A sample before the detector's first decision (window not yet full) reads
    no contact, gesture -1 and score 0. Between decisions (hop > 1) the latest
    decision holds.
    """

    contact: np.ndarray
    gesture: np.ndarray
    score: np.ndarray
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    #: The named body per sample, -1 where none; left out (None), `__post_init__` fills it with -1.
    link: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.link is None:
            object.__setattr__(self, "link", np.full(np.asarray(self.contact).size, -1, np.int8))

    @classmethod
    def empty(cls, n_samples: int) -> Decisions:
        """No contact anywhere (the state before any decision)."""
        return cls(
            contact=np.zeros(n_samples, bool),
            gesture=np.full(n_samples, -1, np.int8),
            score=np.zeros(n_samples),
        )

    @property
    def isolates(self) -> bool:
        """Whether any sample names a touched body."""
        return bool(np.any(self.link >= 0))

    def __len__(self) -> int:
        return int(self.contact.size)

    def to_pandas(self, t: np.ndarray | None = None):
        """A pandas DataFrame: ``contact``, ``gesture``, ``score`` and each diagnostic (per channel as
        ``<name>_<k>``), one row per sample; with ``t`` (the recording's times, s) as the first column."""
        import pandas as pd

        return pd.DataFrame(self.table_columns(t))

    def table_columns(self, t: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The columns of `to_pandas` (name -> 1-D array, views where they can be)."""
        columns: dict[str, np.ndarray] = {} if t is None else {"t": np.asarray(t)}
        columns.update(contact=self.contact, gesture=self.gesture, score=self.score)
        if self.isolates:
            columns["link"] = self.link
        for name, values in self.diagnostics.items():
            values = np.asarray(values)
            if values.ndim == 1:
                columns[name] = values
            else:
                columns.update({f"{name}_{k + 1}": values[:, k] for k in range(values.shape[1])})
        return columns

    def equals(self, other: Decisions, *, atol: float = 0.0) -> bool:
        """Same contact and gesture everywhere and scores within ``atol``."""
        return (
            np.array_equal(self.contact, other.contact)
            and np.array_equal(self.gesture, other.gesture)
            and np.array_equal(self.link, other.link)
            and np.allclose(self.score, other.score, rtol=0.0, atol=atol, equal_nan=True)
        )


#: The two schools a comparison sets side by side (the ``family`` tag of a detector), and the
#: vendor's own detector beside them.
SCHOOLS = ("model-based", "learned")
BASELINE = "baseline"
FAMILIES = (*SCHOOLS, BASELINE)


class Detector(Params, ABC):
    """Base class of every contact detector.

    Class tags (read with `get_tag`):

    ``requires_fit``
        `fit` must run before `reset`/`update`/`process`.
    ``classifies_gestures``
        ``gesture`` holds class ids rather than -1.
    ``window``, ``hop``
        Samples per decision window and between decisions (1, 1 for observers).
    ``needs_model``
        Uses a robot model (URDF) for dynamics.
    ``needs_gesture_labels``
        `fit` needs gesture labels (cannot train on contact-only recordings).
    ``family``
        ``"model-based"``, ``"learned"`` or ``"baseline"``.
    ``sample_rate``
        The rate (Hz) the detector's windows and settings assume, or None when any rate
        will do (observers integrate with each recording's own time steps).
    ``isolates``
        ``link`` names the touched body during contact (contact isolation); a detector
        whose isolation is optional says so with an ``isolate`` parameter instead.
    ``reusable_estimate``
        ``estimate(recording)`` computes the costly part (the residual) once and
        ``decide(recording, estimate, threshold_scale)`` the decisions at any threshold
        scale, equal to `process` at that scale (the observers; threshold tuning uses it).
    ``sweeps_contact_threshold``
        ``window_probabilities(recording)`` classifies every window once and
        ``contact_at_thresholds(recording, thresholds, windows)`` gives the contact at any
        probability threshold from them (the window classifiers; operating curves use it).
    ``model_format``
        How `contactbench.compare.models.save_model` keeps the fitted detector: ``"json"``
        (parameters and fitted arrays), ``"torch"`` (a weights-only checkpoint of a
        network detector) or ``"skops"`` (a fitted scikit-learn / aeon estimator).
    ``cost``
        Rough CPU seconds of one `compare run` job (fit and scoring on the built-in dataset);
        `expected_cost` may refine it from the parameters. Only the order in which a run
        starts its jobs depends on it (dearest first), never a result.
    """

    _tags: ClassVar[dict[str, Any]] = {
        "requires_fit": False,
        "classifies_gestures": False,
        "window": 1,
        "hop": 1,
        "needs_model": False,
        "needs_gesture_labels": False,
        "family": "model-based",
        "sample_rate": None,
        "isolates": False,
        "reusable_estimate": False,
        "sweeps_contact_threshold": False,
        "model_format": "json",
        "cost": 1.0,
    }

    _ready: bool = False

    # ------------------------------------------------------------- parameters
    def set_params(self, **params: Any) -> Detector:
        """Change hyper-parameters (nested ones as ``part__name``); drops fitted state. Returns self."""
        super().set_params(**params)
        return self

    def clone(self) -> Detector:
        """An unfitted copy with the same hyper-parameters (nested parts cloned)."""
        return super().clone()

    @classmethod
    def get_tag(cls, name: str) -> Any:
        """A class tag, merged along the MRO (subclass values win)."""
        for klass in cls.__mro__:
            tags = klass.__dict__.get("_tags", {})
            if name in tags:
                return tags[name]
        raise KeyError(name)

    @classmethod
    def tags(cls) -> dict[str, Any]:
        """All class tags."""
        merged: dict[str, Any] = {}
        for klass in reversed(cls.__mro__):
            merged.update(klass.__dict__.get("_tags", {}))
        return merged

    def expected_cost(self) -> float:
        """Rough CPU seconds of one `compare run` job of this detector (the ``cost`` tag), for scheduling only."""
        return float(self.get_tag("cost"))

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        """Small, fast parameters for the generic contract tests."""
        return {}

    # ------------------------------------------------------------------ fitting
    @property
    def is_fitted(self) -> bool:
        """Whether `fit` has run (always true for detectors that need no fit)."""
        return not self.get_tag("requires_fit") or getattr(self, "fitted_", False)

    def fit(self, recordings: Sequence[Recording]) -> Detector:
        """Calibrate or train on recordings (never the test recordings). Returns self."""
        recordings = list(recordings)
        if not recordings or not all(isinstance(r, Recording) for r in recordings):
            raise DetectorError(f"{type(self).__name__}.fit needs a non-empty list of Recording objects")
        self.check_params()
        self._forget()
        self._fit(recordings)
        self.fitted_ = True
        return self

    def _fit(self, recordings: list[Recording]) -> None:
        """Override to calibrate; the default does nothing."""

    def _forget(self) -> None:
        super()._forget()
        self._ready = False

    # ---------------------------------------------------------------- streaming
    def reset(self, meta: RecordingMeta | None = None) -> Detector:
        """Start a new recording (clears buffers and integrators). Returns self."""
        if not self.is_fitted:
            raise NotFittedError(f"{type(self).__name__} needs fit() before use")
        self.check_params()
        self._reset(meta)
        self._ready = True
        self._last: Decision | None = None
        return self

    def _reset(self, meta: RecordingMeta | None) -> None:
        """Override to clear per-recording state."""

    def update(self, sample: Sample) -> Decision | None:
        """Feed one sample; return the decision it completes, or None (window not ready)."""
        if not self._ready:
            raise DetectorError(f"{type(self).__name__}: call reset() before update()")
        decision = self._update(sample)
        if decision is not None:
            self._last = decision
        return decision

    @abstractmethod
    def _update(self, sample: Sample) -> Decision | None:
        """One causal step."""

    @property
    def last_decision(self) -> Decision | None:
        """The latest decision since `reset` (river-style result property)."""
        return getattr(self, "_last", None)

    @property
    def contact_detected(self) -> bool:
        """Whether the latest decision says contact."""
        last = self.last_decision
        return bool(last is not None and last.contact)

    # -------------------------------------------------------------------- batch
    def process(self, recording: Recording) -> Decisions:
        """All decisions over a recording; equals streaming it sample by sample."""
        self.reset(recording.meta)
        decisions = self._process(recording)
        if len(decisions) != recording.n_samples:
            raise DetectorError(
                f"{type(self).__name__}: produced {len(decisions)} decisions for {recording.n_samples} samples"
            )
        return decisions

    def _process(self, recording: Recording) -> Decisions:
        """Default batch path: stream every sample. Override with a vectorised equivalent."""
        return stream(self, recording)


def stream(detector: Detector, recording: Recording) -> Decisions:
    """Feed a recording sample by sample (after the caller's `reset`) and collect decisions."""
    out = Decisions.empty(recording.n_samples)
    current: Decision | None = None
    for k, sample in enumerate(recording.samples()):
        decision = detector.update(sample)
        if decision is not None:
            current = decision
        if current is not None:
            out.contact[k] = current.contact
            out.gesture[k] = current.gesture
            out.score[k] = current.score
            out.link[k] = current.link
    return out
