"""What the signals allow: oracle gesture classifiers that are told where every touch is.

An oracle knows each touch's true onset and classifies the touch from simple
statistics of a signal over a prefix of it, so its accuracy bounds what a detector
that must also find the touch can reach from that signal and that much time.

Signals (``source``):

- ``"truth"``: the simulator's true external joint torque (no noise, no model error);
- ``"measured"``: tau_J and tau_ext minus the recording's own static level (their
  mean over the first `STATIC_SECONDS`, before any touch), as a detector sees them.

Features per joint and channel over the prefix: mean, peak (signed value of the
largest magnitude), standard deviation, last value, mean slope and the prefix itself
resampled to `SHAPE_POINTS` points (its shape). A seeded random
forest (scikit-learn) is fitted on the training recordings' touches and scored on
the test recordings'. The prefix is ``k`` `ONSET_BIN` s from the onset (k = 1..6,
the same bins as a detector's accuracy since onset), or the whole touch
(``prefix_bins=None``, not causal: the bound per event).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from contactbench.compare.metrics import ONSET_BIN, ONSET_BINS, majority
from contactbench.data.errors import DetectorError
from contactbench.data.recording import GESTURES, Recording, label_runs

STATIC_SECONDS = 0.3  # s of contact-free start every built-in recording has (its first touch comes later)
SOURCES = ("truth", "measured")


def _signal(recording: Recording, source: str) -> np.ndarray:
    if source == "truth":
        if recording.truth is None:
            raise DetectorError(f"recording {recording.name!r}: no simulator truth for the 'truth' oracle")
        return recording.truth.tau_ext
    if source != "measured":
        raise DetectorError(f"oracle source must be one of {', '.join(SOURCES)}, got {source!r}")
    channels = [recording.tau_J] + ([recording.tau_ext] if recording.tau_ext is not None else [])
    stacked = np.concatenate(channels, axis=1)
    start = max(1, int(np.searchsorted(recording.t, recording.t[0] + STATIC_SECONDS)))
    return stacked - stacked[:start].mean(axis=0)


SHAPE_POINTS = 8  # the prefix resampled to this many points per channel: its shape, not only its statistics


def _features(segment: np.ndarray, dt: float) -> np.ndarray:
    peak = segment[np.argmax(np.abs(segment), axis=0), np.arange(segment.shape[1])]
    slope = (segment[-1] - segment[0]) / max(dt * (len(segment) - 1), dt)
    at = np.linspace(0, len(segment) - 1, SHAPE_POINTS)
    shape = np.stack([np.interp(at, np.arange(len(segment)), column) for column in segment.T]).ravel()
    return np.concatenate([segment.mean(axis=0), peak, segment.std(axis=0), segment[-1], slope, shape])


@dataclass(frozen=True)
class Touches:
    """Feature rows of touches (one per touch) and their true gestures."""

    features: np.ndarray
    gestures: np.ndarray


def touch_features(recordings: Sequence[Recording], source: str, prefix_bins: int | None) -> Touches:
    """One feature row per labelled touch of the recordings (see module docstring)."""
    rows, labels = [], []
    for recording in recordings:
        if recording.gesture is None:
            raise DetectorError(f"recording {recording.name!r}: no gesture labels")
        signal = _signal(recording, source)
        dt = float(np.median(np.diff(recording.t)))
        for s, e in label_runs(recording.contact.astype(np.int8), value=1):
            stop = e if prefix_bins is None else s + max(1, int(round(prefix_bins * ONSET_BIN / dt)))
            rows.append(_features(signal[s:min(stop, recording.n_samples)], dt))
            labels.append(majority(recording.gesture[s:e], len(GESTURES)))
    width = rows[0].size if rows else 0
    return Touches(np.asarray(rows, dtype=np.float64).reshape(-1, width), np.asarray(labels, dtype=np.int64))


def oracle_predictions(train: Sequence[Recording], test: Sequence[Recording], *, source: str,
                       prefix_bins: int | None, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(true, predicted) gesture of every test touch, the forest fitted on the training touches."""
    from sklearn.ensemble import RandomForestClassifier

    fit_on, score_on = touch_features(train, source, prefix_bins), touch_features(test, source, prefix_bins)
    if len(np.unique(fit_on.gestures)) < 2 or len(score_on.gestures) == 0:
        raise DetectorError("the oracle needs touches of two gestures or more to train on and touches to score")
    forest = RandomForestClassifier(n_estimators=200, random_state=seed, n_jobs=1)
    return score_on.gestures, forest.fit(fit_on.features, fit_on.gestures).predict(score_on.features)


def accuracy_by_gesture(truth: np.ndarray, predicted: np.ndarray) -> dict[str, float]:
    """Accuracy (%): ``all`` and one entry per true gesture."""
    right = predicted == truth
    out = {"all": 100.0 * float(right.mean())}
    for g in np.unique(truth):
        out[GESTURES[int(g)]] = 100.0 * float(right[truth == g].mean())
    return out


def oracle_accuracy(train: Sequence[Recording], test: Sequence[Recording], *, source: str,
                    prefix_bins: int | None, seed: int = 0) -> dict[str, float]:
    """Oracle gesture accuracy on the test touches, %: ``all`` and one entry per true gesture."""
    return accuracy_by_gesture(*oracle_predictions(train, test, source=source, prefix_bins=prefix_bins, seed=seed))


def oracle_since_onset(train: Sequence[Recording], test: Sequence[Recording], *, source: str = "truth",
                       seed: int = 0) -> list[float]:
    """Oracle accuracy (%, all gestures) with the first k `ONSET_BIN` s of every touch, k = 1..`ONSET_BINS`."""
    return [oracle_accuracy(train, test, source=source, prefix_bins=k, seed=seed)["all"]
            for k in range(1, ONSET_BINS + 1)]
