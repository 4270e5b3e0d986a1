"""The vendor baseline: a per-joint threshold on the robot's own ``tau_ext``.

A Franka reports ``tau_ext_hat_filtered``, its own low-pass filtered external-torque
estimate (tau_J minus its model torque). Its static bias at a pose is a few tenths of
Nm (franka_ros issue #404; docs/observers.md §4.3), so the bias is taken as
the mean over the first ``bias_window`` seconds of each recording, which must be
free of contact, and removed. Contact is declared where any joint's unbiased
estimate exceeds its threshold. Every report compares against this detector.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector
from contactbench.data.errors import DetectorError
from contactbench.data.params import (
    MAX_BIAS_WINDOW,
    MAX_K,
    MAX_THRESHOLD,
    MAX_THRESHOLD_SCALE,
    number,
    per_joint,
    positive,
)
from contactbench.data.recording import Recording, RecordingMeta, Sample
from contactbench.observers.thresholds import k_sigma_thresholds, ordered_mean, threshold_score


class FrankaThreshold(Detector):
    """Per-joint threshold on the robot's bias-removed ``tau_ext``.

    Parameters
    ----------
    thresholds : float or sequence of float, optional
        Per-joint thresholds in Nm (a scalar applies to every joint). When None,
        `fit` sets them to ``k`` times the per-joint std of the no-contact,
        bias-removed estimate on the training recordings.
    k : float
        Multiple of the no-contact std used by `fit`.
    floor : float
        Smallest fitted threshold, Nm.
    bias_window : float
        Seconds at the start of each recording used to estimate the bias; no
        contact is reported during it.
    threshold_scale : float
        Multiplies the thresholds (what `compare tune` sweeps).

    Attributes
    ----------
    thresholds_ : ndarray, shape (n,)
        Thresholds in use (Nm).
    noise_std_ : ndarray, shape (n,)
        Fitted no-contact std per joint (Nm); only after `fit`.
    bias_ : ndarray, shape (n,)
        Bias of the current recording, once its bias window is over.
    residual_ : ndarray, shape (n,)
        Bias-removed estimate at the latest sample (Nm).
    """

    _tags = {"requires_fit": True, "family": "baseline"}
    _constraints = {"thresholds": positive(high=MAX_THRESHOLD, none=True, sequence=True), "k": positive(high=MAX_K),
                    "floor": number(0.0, MAX_THRESHOLD), "bias_window": positive(high=MAX_BIAS_WINDOW),
                    "threshold_scale": positive(high=MAX_THRESHOLD_SCALE)}

    def __init__(self, *, thresholds: Any = None, k: float = 5.0, floor: float = 0.05, bias_window: float = 0.1,
                 threshold_scale: float = 1.0):
        self.thresholds = thresholds
        self.k = k
        self.floor = floor
        self.bias_window = bias_window
        self.threshold_scale = threshold_scale

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"k": 4.0, "bias_window": 0.05}

    @property
    def is_fitted(self) -> bool:
        return self.thresholds is not None or getattr(self, "fitted_", False)

    # ------------------------------------------------------------------ helpers
    def _bias_samples(self, t: np.ndarray) -> int:
        return int(np.searchsorted(t - t[0], self.bias_window, side="left"))

    def _estimate(self, recording: Recording) -> tuple[np.ndarray, int]:
        """(bias-removed tau_ext, number of bias samples) of a whole recording."""
        if recording.tau_ext is None:
            raise DetectorError(f"recording {recording.name!r}: no tau_ext, which franka-threshold reads")
        n_bias = self._bias_samples(recording.t)
        if n_bias < 1 or n_bias >= recording.n_samples:
            raise DetectorError(
                f"recording {recording.name!r}: bias_window {self.bias_window} s "
                f"does not fit its {recording.duration:.3f} s"
            )
        return recording.tau_ext - ordered_mean(recording.tau_ext[:n_bias]), n_bias

    def _fit(self, recordings: list[Recording]) -> None:
        if self.thresholds is not None:
            return
        quiet = []
        for recording in recordings:
            residual, n_bias = self._estimate(recording)
            free = np.ones(recording.n_samples, bool) if recording.contact is None else recording.contact == 0
            free[:n_bias] = False
            quiet.append(residual[free])
        self.noise_std_ = np.concatenate(quiet).std(axis=0)
        self.thresholds_ = k_sigma_thresholds(self.noise_std_, k=self.k, floor=self.floor)

    def _thresholds(self, n_joints: int) -> np.ndarray:
        if self.thresholds is not None:
            values = per_joint(self.thresholds, n_joints, "thresholds")
        else:
            values = self.thresholds_
        if values.shape != (n_joints,) or np.any(values <= 0) or not self.threshold_scale > 0:
            raise DetectorError(f"franka-threshold: thresholds must be {n_joints} positive values, got {values}")
        return values * self.threshold_scale

    # ---------------------------------------------------------------- streaming
    def _reset(self, meta: RecordingMeta | None) -> None:
        if not self.bias_window > 0:
            raise DetectorError(f"franka-threshold: bias_window must be > 0 s, got {self.bias_window}")
        self._t0: float | None = None
        self._sum: np.ndarray | None = None
        self._count = 0
        self._active: np.ndarray | None = None
        for name in ("bias_", "residual_"):
            self.__dict__.pop(name, None)

    def _update(self, sample: Sample) -> Decision:
        if sample.tau_ext is None:
            raise DetectorError("franka-threshold: sample has no tau_ext")
        if self._t0 is None:
            self._t0 = sample.t
            self._sum = np.zeros_like(sample.tau_ext)
            self._active = self._thresholds(sample.tau_ext.size)
        if not hasattr(self, "bias_"):
            if sample.t - self._t0 < self.bias_window:
                self._sum = self._sum + sample.tau_ext
                self._count += 1
                return Decision(t=sample.t, contact=False)
            self.bias_ = self._sum / self._count
        self.residual_ = sample.tau_ext - self.bias_
        score = float(threshold_score(self.residual_, self._active))
        return Decision(t=sample.t, contact=score > 1.0, score=score)

    # -------------------------------------------------------------------- batch
    def _process(self, recording: Recording) -> Decisions:
        residual, n_bias = self._estimate(recording)
        score = threshold_score(residual, self._thresholds(recording.n_joints))
        score[:n_bias] = 0.0
        residual[:n_bias] = 0.0
        return Decisions(
            contact=score > 1.0,
            gesture=np.full(recording.n_samples, -1, np.int8),
            score=score,
            diagnostics={"residual": residual},
        )
