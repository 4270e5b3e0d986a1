"""Model-based gesture rules: observer contact events, classified from event features.

The contact decision is an `ObserverDetector`'s. While an event runs, causal
features of the residual so far feed a shallow decision tree (scikit-learn)
trained on the training recordings' events, so the gesture is named at every
sample from what has been seen up to it:

- ``elapsed``: seconds since the event's onset;
- ``peak``: largest normalised residual so far, max_j |r_j| / sigma_j;
- ``current``: the normalised residual now, and ``current / peak``;
- ``rise``: peak over the time it took to reach it (how sharp the onset was);
- ``consistency``: cosine between the residual vector now and at the peak
  (a push keeps its direction, a grab's squeeze and pull mix);
- ``spread``: share of joints above 3 sigma at the peak.

Song et al. 2025 argue that rule-based methods struggle to tell gestures apart;
this detector lets the model-based school enter the gesture table to test it.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector
from contactbench.data.errors import DetectorError
from contactbench.data.params import SEED, instance, number
from contactbench.data.recording import Recording, RecordingMeta, Sample
from contactbench.observers.detector import ObserverDetector

FEATURES = ("elapsed", "peak", "current", "ratio", "rise", "consistency", "spread")


class _EventFeatures:
    """Running features of the current contact event (reset at each onset)."""

    def __init__(self):
        self.onset = None

    def step(self, t: float, z: np.ndarray, contact: bool) -> np.ndarray | None:
        if not contact:
            self.onset = None
            return None
        magnitude = float(np.max(np.abs(z)))
        if self.onset is None:
            self.onset, self.peak, self.t_peak, self.at_peak = t, magnitude, t, z.copy()
        elif magnitude > self.peak:
            self.peak, self.t_peak, self.at_peak = magnitude, t, z.copy()
        norm = float(np.linalg.norm(z) * np.linalg.norm(self.at_peak))
        consistency = float(z @ self.at_peak) / norm if norm > 0 else 1.0
        return np.array([
            t - self.onset, self.peak, magnitude, magnitude / self.peak if self.peak > 0 else 1.0,
            self.peak / (self.t_peak - self.onset + 0.005), consistency, float(np.mean(np.abs(self.at_peak) > 3.0)),
        ])


def _predict_one(tree, row: np.ndarray) -> int:
    """``tree.predict`` for one row, without scikit-learn's per-call overhead (about 100 us).

    Walks the fitted tree's arrays; features are compared in float32, as ``predict`` does.
    """
    nodes = tree.tree_
    x = row.astype(np.float32)
    node = 0
    while nodes.children_left[node] != -1:
        if x[nodes.feature[node]] <= nodes.threshold[node]:
            node = nodes.children_left[node]
        else:
            node = nodes.children_right[node]
    return int(tree.classes_[int(np.argmax(nodes.value[node][0]))])


class GestureRuleDetector(Detector):
    """Contact from an observer detector; ST / P / G / DT from event features.

    Parameters
    ----------
    contact : ObserverDetector, optional
        The contact detector (default ``ObserverDetector()``: momentum observer, k-sigma
        thresholds); its parameters read as ``contact__...``.
    max_depth : int
        Depth of the decision tree.
    min_samples_leaf : int
        Smallest leaf of the tree (samples).
    seed : int
        Seed of the tree's tie-breaking (a run's ``--seed`` reaches it, as every detector's ``seed``).

    Attributes
    ----------
    contact_ : ObserverDetector
        The fitted contact detector.
    tree_ : sklearn.tree.DecisionTreeClassifier
        The fitted gesture classifier over `FEATURES`.
    """

    _tags = {"requires_fit": True, "classifies_gestures": True, "needs_model": True, "needs_gesture_labels": True,
             "family": "model-based", "cost": 5.0}
    _constraints = {"contact": instance(ObserverDetector), "max_depth": number(1, 64, integer=True),
                    "min_samples_leaf": number(1, 10**6, integer=True),
                    "seed": SEED}

    def __init__(self, *, contact: ObserverDetector | None = None, max_depth: int = 4, min_samples_leaf: int = 20,
                 seed: int = 0):
        self.contact = contact
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.seed = seed

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"contact__bias_window": 0.2, "max_depth": 3}

    def _contact_detector(self) -> ObserverDetector:
        if self.contact is None:
            return ObserverDetector()
        if not isinstance(self.contact, ObserverDetector):
            raise DetectorError(f"contact must be an ObserverDetector, got {self.contact!r}")
        return self.contact.clone()

    def _features(self, recording: Recording, contact: Decisions) -> tuple[np.ndarray, np.ndarray]:
        """Feature rows and their sample indices for every sample inside a detected event."""
        z = contact.diagnostics["residual"] / self.contact_.rule_.noise_std_
        events = _EventFeatures()
        rows, index = [], []
        for k in range(recording.n_samples):
            row = events.step(float(recording.t[k]), z[k], bool(contact.contact[k]))
            if row is not None:
                rows.append(row)
                index.append(k)
        return np.array(rows).reshape(-1, len(FEATURES)), np.array(index, dtype=np.int64)

    def _fit(self, recordings: list[Recording]) -> None:
        from sklearn.tree import DecisionTreeClassifier

        if not any(r.has_gestures for r in recordings):
            raise DetectorError(f"{type(self).__name__} needs training recordings with gesture labels")
        self.contact_ = self._contact_detector().fit(recordings)
        X, y = [], []
        for recording in recordings:
            if recording.gesture is None:
                continue
            rows, index = self._features(recording, self.contact_.process(recording))
            labelled = recording.gesture[index] > 0
            X.append(rows[labelled])
            y.append(recording.gesture[index][labelled])
        X, y = np.concatenate(X), np.concatenate(y)
        if y.size == 0:
            raise DetectorError(
                f"{type(self).__name__}: no training touch was detected, nothing to learn gestures from"
            )
        self.tree_ = DecisionTreeClassifier(
            max_depth=self.max_depth, min_samples_leaf=self.min_samples_leaf, random_state=self.seed
        ).fit(X, y)

    # --------------------------------------------------------------- streaming
    def _reset(self, meta: RecordingMeta | None) -> None:
        self._inner = copy.deepcopy(self.contact_)
        self._inner.reset(meta)
        self._events = _EventFeatures()

    def _update(self, sample: Sample) -> Decision:
        decision = self._inner.update(sample)
        residual = getattr(self._inner, "residual_", None)
        if residual is None or not decision.contact:
            self._events.step(sample.t, np.zeros(1), False)
            return Decision(t=sample.t, contact=decision.contact, gesture=0, score=decision.score)
        row = self._events.step(sample.t, residual / self.contact_.rule_.noise_std_, True)
        gesture = _predict_one(self.tree_, row)
        return Decision(t=sample.t, contact=True, gesture=gesture, score=decision.score)

    # ------------------------------------------------------------------- batch
    def _process(self, recording: Recording) -> Decisions:
        contact = self.contact_.process(recording)
        gesture = np.zeros(recording.n_samples, np.int8)
        rows, index = self._features(recording, contact)
        if index.size:
            gesture[index] = self.tree_.predict(rows)
        return Decisions(contact=contact.contact, gesture=gesture, score=contact.score,
                         diagnostics=contact.diagnostics)
