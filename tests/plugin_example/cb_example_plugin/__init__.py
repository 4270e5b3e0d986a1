"""A third-party detector: contact where tau_J leaves its starting level by more than k sigma."""

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector


class TauJStep(Detector):
    """Contact where any joint's tau_J departs from its first-sample level by more than k no-contact sigmas.

    Parameters
    ----------
    k : float
        Threshold in no-contact standard deviations.
    """

    _tags = {"requires_fit": True, "family": "baseline"}

    def __init__(self, *, k: float = 8.0):
        self.k = k

    def _fit(self, recordings):
        quiet = [r.tau_J[r.contact == 0] - r.tau_J[0] for r in recordings if r.contact is not None]
        self.sigma_ = np.maximum(np.concatenate(quiet).std(axis=0), 1e-6)

    def _reset(self, meta):
        self._start = None

    def _update(self, sample):
        if self._start is None:
            self._start = sample.tau_J.copy()
        score = float(np.max(np.abs(sample.tau_J - self._start) / (self.k * self.sigma_)))
        return Decision(t=sample.t, contact=score > 1.0, score=score)

    def _process(self, recording):
        score = np.max(np.abs(recording.tau_J - recording.tau_J[0]) / (self.k * self.sigma_), axis=1)
        out = Decisions.empty(recording.n_samples)
        out.contact[:] = score > 1.0
        out.score[:] = score
        return out
