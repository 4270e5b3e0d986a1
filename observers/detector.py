"""`ObserverDetector`: any residual estimator combined with any decision rule.

Per recording: the nominal model is built from the recording's metadata (robot,
hand, payload) unless the detector overrides it; the estimator runs from the
first sample; its mean over the second half of the first ``bias_window``
seconds (the observer has settled, the robot must be free) is the static bias
of model error and sensor offset, removed from then on. No contact is reported
during the bias window. The rule turns the bias-free residual into a score,
and hysteresis with a minimum dwell turns the score into contact.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector
from contactbench.data.errors import DetectorError
from contactbench.data.params import (
    MAX_BIAS_WINDOW,
    MAX_DWELL,
    MAX_PAYLOAD_KG,
    MAX_THRESHOLD_SCALE,
    OPTIONAL_BOOLEAN,
    instance,
    number,
    positive,
)
from contactbench.data.recording import Recording, RecordingMeta, Sample
from contactbench.observers.residuals import MomentumObserver, ResidualEstimator
from contactbench.observers.thresholds import DecisionRule, Hysteresis, KSigma, ordered_mean


def _nominal_dt(meta: RecordingMeta) -> float:
    """The nominal sample period of a recording (200 Hz when its metadata does not say)."""
    return 1.0 / meta.fs if meta.fs else 0.005


class ObserverDetector(Detector):
    """A model-based contact detector: residual estimator + decision rule.

    Parameters
    ----------
    estimator : ResidualEstimator, optional
        The residual estimator (default ``MomentumObserver()``), e.g. ``MomentumObserver(gain=25)``.
    rule : DecisionRule, optional
        The decision rule (default ``KSigma()``), e.g. ``KSigma(k=5)`` or ``VelocityRule()``.
    hand : bool, optional
        Model the robot's hand; None takes it from each recording's metadata.
    payload_kg : float, optional
        Payload in the model; None takes it from the metadata.
    bias_window : float
        Seconds at the start of a recording, free of contact, used to settle and take the bias.
    threshold_scale : float
        Multiplies every threshold (what `compare tune` sweeps).
    release : float
        Hysteresis: contact ends when the score drops below this fraction of the threshold.
    dwell : int
        Samples the score must stay above threshold before contact is declared.
    dynamics : str, optional
        An identified-dynamics file (``compare identify``) the nominal model is replaced by
        (`contactbench.data.identified`); None runs on the nominal URDF and friction table.

    Attributes
    ----------
    rule_ : DecisionRule
        The fitted rule (noise statistics, thresholds).
    residual_ : ndarray
        The latest bias-free residual (Nm, Franka sign) while streaming.
    """

    _tags = {"requires_fit": True, "needs_model": True, "family": "model-based", "reusable_estimate": True,
             "cost": 3.0}
    _constraints = {
        "estimator": instance(ResidualEstimator), "rule": instance(DecisionRule), "hand": OPTIONAL_BOOLEAN,
        "payload_kg": number(0.0, MAX_PAYLOAD_KG, none=True), "bias_window": positive(high=MAX_BIAS_WINDOW),
        "threshold_scale": positive(high=MAX_THRESHOLD_SCALE), "release": number(0.0, 1.0, open_low=True),
        "dwell": number(1, MAX_DWELL, integer=True), "dynamics": instance(str),
    }

    def __init__(
        self, *, estimator: ResidualEstimator | None = None, rule: DecisionRule | None = None,
        hand: bool | None = None, payload_kg: float | None = None, bias_window: float = 0.3,
        threshold_scale: float = 1.0, release: float = 1.0, dwell: int = 1, dynamics: str | None = None,
    ):
        self.estimator = estimator
        self.rule = rule
        self.hand = hand
        self.payload_kg = payload_kg
        self.bias_window = bias_window
        self.threshold_scale = threshold_scale
        self.release = release
        self.dwell = dwell
        self.dynamics = dynamics

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"bias_window": 0.2}

    # ---------------------------------------------------------------- building
    def _check(self) -> None:
        self.check_params()

    def model_for(self, meta: RecordingMeta):
        """The robot model of a recording: the nominal one of its metadata (with this detector's hand/payload
        overrides), on the identified ``dynamics`` file when one is given."""
        from contactbench.data.robot import RobotModel

        overrides = {"hand": self.hand, "payload_kg": self.payload_kg}
        given = {k: v for k, v in overrides.items() if v is not None}
        model = RobotModel.for_recording(dataclasses.replace(meta, **given))
        if self.dynamics is None:
            return model
        from contactbench.data.identified import identified_model

        return identified_model(model, self.dynamics)

    def make_estimator(self) -> ResidualEstimator:
        """A fresh, unstarted copy of the estimator (started on a model by its `reset`)."""
        self._check()
        return MomentumObserver() if self.estimator is None else self.estimator.clone()

    def _make_rule(self) -> DecisionRule:
        return KSigma() if self.rule is None else self.rule.clone()

    # ----------------------------------------------------------------- fitting
    def estimate(self, recording: Recording) -> np.ndarray:
        """Raw estimates of a whole recording, (N, channels), bias not removed."""
        return self.make_estimator().run(self.model_for(recording.meta), recording)

    def bias_slices(self, t: np.ndarray) -> tuple[int, int]:
        """Sample indices (start, stop) of the bias average; stop ends the silent window."""
        elapsed = t - t[0]
        start = int(np.searchsorted(elapsed, self.bias_window / 2, side="left"))
        stop = int(np.searchsorted(elapsed, self.bias_window, side="left"))
        return start, stop

    def _unbiased(self, recording: Recording, estimate: np.ndarray) -> tuple[np.ndarray, int]:
        start, stop = self.bias_slices(recording.t)
        if stop >= recording.n_samples or stop <= start:
            raise DetectorError(
                f"recording {recording.name!r}: bias_window {self.bias_window} s does not fit its "
                f"{recording.duration:.3f} s"
            )
        return estimate - ordered_mean(estimate[start:stop]), stop

    def _fit(self, recordings: list[Recording]) -> None:
        self._check()
        residuals, velocities, contact_free = [], [], []
        for recording in recordings:
            residual, stop = self._unbiased(recording, self.estimate(recording))
            free = np.ones(recording.n_samples, bool) if recording.contact is None else recording.contact == 0
            free[:stop] = False
            residuals.append(residual[free])
            velocities.append(recording.dq[free])
            contact_free.append(recording.contact is None or not recording.contact.any())
        self.rule_ = self._make_rule().fit(residuals, velocities, contact_free=contact_free,
                                           periods=[_nominal_dt(r.meta) for r in recordings])

    # --------------------------------------------------------------- streaming
    def _fresh_rule(self, dt: float, scale: float | None = None, channels: int | None = None) -> DecisionRule:
        thresholds = getattr(self.rule_, "thresholds_", None)
        if channels is not None and thresholds is not None and thresholds.size != channels:
            raise DetectorError(f"{type(self).__name__}: fitted for {thresholds.size} residual channels, "
                                f"this recording's robot gives {channels}")
        rule = copy.deepcopy(self.rule_)
        rule.reset(dt, scale=self.threshold_scale if scale is None else scale)
        return rule

    def _reset(self, meta: RecordingMeta | None) -> None:
        if meta is None:
            raise DetectorError(f"{type(self).__name__}.reset needs the recording's metadata (robot model)")
        self._model = self.model_for(meta)
        self._estimator = self.make_estimator()
        self._rule = self._fresh_rule(_nominal_dt(meta), channels=self._estimator.n_channels(self._model))
        self._hysteresis = Hysteresis(release=self.release, dwell=self.dwell)
        self._t0 = None
        self._bias_sum = None
        self._bias_count = 0
        self.__dict__.pop("bias_", None)
        self.__dict__.pop("residual_", None)

    def _update(self, sample: Sample) -> Decision:
        if self._t0 is None:
            self._t0 = sample.t
            raw = self._estimator.reset(self._model, sample.t, sample.q, sample.dq, sample.tau_J)
            self._bias_sum = np.zeros_like(raw)
        else:
            raw = self._estimator.update(sample.t, sample.q, sample.dq, sample.tau_J)
        elapsed = sample.t - self._t0
        if elapsed < self.bias_window:
            if elapsed >= self.bias_window / 2:
                self._bias_sum = self._bias_sum + raw
                self._bias_count += 1
            return Decision(t=sample.t, contact=False)
        if not hasattr(self, "bias_"):
            if self._bias_count == 0:
                raise DetectorError(f"bias_window {self.bias_window} s holds no samples")
            self.bias_ = self._bias_sum / self._bias_count
        self.residual_ = raw - self.bias_
        score = self._rule.step(self.residual_, sample.dq)
        return Decision(t=sample.t, contact=self._hysteresis.step(score), score=score)

    # ------------------------------------------------------------------- batch
    def decide(self, recording: Recording, estimate: np.ndarray, threshold_scale: float | None = None) -> Decisions:
        """Decisions from precomputed raw estimates (lets tuning reuse one estimate per recording)."""
        residual, stop = self._unbiased(recording, estimate)
        rule = self._fresh_rule(_nominal_dt(recording.meta), threshold_scale, channels=residual.shape[1])
        hysteresis = Hysteresis(release=self.release, dwell=self.dwell)
        out = Decisions.empty(recording.n_samples)
        scores = rule.run(residual[stop:], recording.dq[stop:])
        out.score[stop:] = scores
        out.contact[stop:] = hysteresis.run(scores)
        residual[:stop] = 0.0
        out.diagnostics["residual"] = residual
        return out

    def _process(self, recording: Recording) -> Decisions:
        return self.decide(recording, self.estimate(recording))
