"""Decision rules: from a bias-free residual (Nm, one row per sample) to contact.

Every rule is a small stateful object whose ``__init__`` holds hyper-parameters
only: `fit` learns noise statistics from no-contact residuals of training
recordings (state ending in ``_``), `reset` starts a recording with a threshold
``scale`` (what `compare tune` sweeps) and `step` returns the score of one
sample; ``score > 1`` means the rule fires before hysteresis and dwell. Any
residual estimator combines with any rule.

Rules (docs/observers.md §3):

- `KSigma`: |r_j| > theta_j, theta given (Nm) or k x the no-contact std.
- `VelocityRule`: theta_j grows with |dq_j| (Sotoudehnejad et al., ICRA 2012):
  theta_j = k (sigma_j + b_j |dq_j|), b_j fitted on the no-contact |r_j| vs |dq_j|.
- `BandRule`: a slow tracker follows the residual (first-order low-pass at
  ``cutoff`` Hz, frozen while in contact) and the rule thresholds r minus the
  tracker: a high-pass that removes slow bias and drift (mc_energy_residual's
  LpfThreshold).
- `CusumRule`: two-sided CUSUM per joint (Page 1954) on x = r / sigma:
  g+ = max(0, g+ + x - nu), g- = max(0, g- - x - nu), fires when either exceeds h;
  both are capped at 2 h so a release is seen within about 2 h / nu samples.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from contactbench.data.errors import DetectorError
from contactbench.data.params import MAX_K, MAX_THRESHOLD, Params, number, positive


def k_sigma_thresholds(noise_std: np.ndarray, *, k: float, floor: float = 0.0) -> np.ndarray:
    """Per-joint thresholds ``max(k * std, floor)`` from the no-contact std (Nm)."""
    return np.maximum(k * noise_std, floor)


def ordered_mean(rows: np.ndarray) -> np.ndarray:
    """Mean of rows summed one by one in time order, as a streaming detector sums them.

    Batch and streaming bias estimates then agree bit for bit (numpy's pairwise
    summation would not).
    """
    total = np.zeros(rows.shape[1:])
    for row in rows:
        total = total + row
    return total / len(rows)


def threshold_score(residual: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Largest per-joint ratio ``|r_j| / theta_j``; one sample (n,) or many (N, n)."""
    return np.max(np.abs(residual) / thresholds, axis=-1)


class DecisionRule(Params, ABC):
    """Base rule. ``fit(residuals, velocities)`` takes lists of (N_i, c) no-contact arrays.

    Parameters
    ----------
    k : float
        Threshold as a multiple of the no-contact std.
    floor : float
        Smallest threshold, Nm.
    thresholds : float or sequence, optional
        Fixed per-channel thresholds in Nm instead of k sigma.
    """

    _constraints = {"k": positive(high=MAX_K), "floor": number(0.0, MAX_THRESHOLD),
                    "thresholds": positive(high=MAX_THRESHOLD, none=True, sequence=True)}

    def __init__(self, *, k: float = 5.0, floor: float = 0.02, thresholds: Any = None):
        self.k = k
        self.floor = floor
        self.thresholds = thresholds

    def fit(self, residuals: Sequence[np.ndarray], velocities: Sequence[np.ndarray]) -> DecisionRule:
        """Learn noise statistics; given ``thresholds`` are kept as they are."""
        self.check_params()
        pooled = np.concatenate(residuals, axis=0)
        self.noise_std_ = np.maximum(pooled.std(axis=0), 1e-9)
        if self.thresholds is None:
            self.thresholds_ = k_sigma_thresholds(self.noise_std_, k=self.k, floor=self.floor)
        else:
            try:
                given = np.broadcast_to(np.asarray(self.thresholds, float), self.noise_std_.shape).copy()
            except (TypeError, ValueError):
                raise DetectorError(
                    f"thresholds must be one number or {self.noise_std_.size} of them, got {self.thresholds!r}"
                ) from None
            if not np.all(np.isfinite(given) & (given > 0)):
                raise DetectorError(f"thresholds must be positive and finite, got {self.thresholds!r}")
            self.thresholds_ = given
        self._fit_more(residuals, velocities)
        return self

    def _fit_more(self, residuals, velocities) -> None:
        """Rule-specific statistics beyond the std."""

    def reset(self, dt: float, *, scale: float = 1.0) -> None:
        """Start a recording sampled every ``dt`` seconds (nominal), every threshold times ``scale``."""
        self.dt = dt
        self.scale = scale

    @abstractmethod
    def step(self, residual: np.ndarray, dq: np.ndarray) -> float:
        """Score of one sample; > 1 means contact."""

    def run(self, residual: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Scores of consecutive samples (N, c) and (N, n), equal to `step` on each in turn.

        Memoryless rules compute them in one array operation, stateful ones in one compiled
        loop (`contactbench.observers.kernels`) that `step` also runs, one sample long.
        """
        return np.array([self.step(r, v) for r, v in zip(residual, dq)], dtype=np.float64).reshape(len(residual))


class KSigma(DecisionRule):
    """Constant per-joint thresholds: score = max_j |r_j| / (scale theta_j), theta_j = k sigma_j or given."""

    def step(self, residual, dq) -> float:
        return float(threshold_score(residual, self.scale * self.thresholds_))

    def run(self, residual, dq) -> np.ndarray:
        return threshold_score(residual, self.scale * self.thresholds_)


class VelocityRule(DecisionRule):
    """Thresholds that grow with joint speed: theta_j = scale k (sigma_j + b_j |dq_j|)."""

    def _fit_more(self, residuals, velocities) -> None:
        r = np.abs(np.concatenate(residuals, axis=0))
        v = np.abs(np.concatenate(velocities, axis=0))
        if r.shape[1] != v.shape[1]:  # a scalar residual: use the fastest joint
            v = v.max(axis=1, keepdims=True)
        slow = v < 0.05
        rest = np.where(slow.sum(axis=0) > 10, np.sqrt((np.where(slow, r, 0) ** 2).sum(0) / np.maximum(slow.sum(0), 1)),
                        self.noise_std_)
        self.rest_std_ = np.maximum(rest, 1e-9)
        # least squares of the excess |r| over the rest level on |dq|, through the origin
        excess = np.maximum(r - self.rest_std_, 0.0)
        self.slope_ = np.maximum((excess * v).sum(0) / np.maximum((v * v).sum(0), 1e-12), 0.0)

    def step(self, residual, dq) -> float:
        return float(self.run(residual[None], dq[None])[0])

    def run(self, residual, dq) -> np.ndarray:
        speed = np.abs(dq) if residual.shape == dq.shape else np.abs(dq).max(axis=-1, keepdims=True)
        theta = self.scale * np.maximum(self.k * (self.rest_std_ + self.slope_ * speed), self.floor)
        return np.max(np.abs(residual) / theta, axis=-1)


class BandRule(DecisionRule):
    """High-pass by a slow tracker frozen during contact: score on r minus the tracker.

    Parameters
    ----------
    cutoff : float
        Corner frequency of the tracker, Hz.
    """

    _constraints = {"cutoff": positive(high=100.0)}

    def __init__(self, *, k: float = 5.0, floor: float = 0.02, thresholds: Any = None, cutoff: float = 0.2):
        super().__init__(k=k, floor=floor, thresholds=thresholds)
        self.cutoff = cutoff

    def reset(self, dt: float, *, scale: float = 1.0) -> None:
        super().reset(dt, scale=scale)
        self.track = None

    def step(self, residual, dq) -> float:
        return float(self.run(np.asarray(residual, dtype=np.float64)[None], dq)[0])

    def run(self, residual, dq) -> np.ndarray:
        from contactbench.observers.kernels import band_scores

        residual = np.ascontiguousarray(residual, dtype=np.float64)
        if self.track is None:
            self.track = residual[0].copy()
        alpha = 1.0 - np.exp(-2 * np.pi * self.cutoff * self.dt)  # follow slow drift only while no contact
        out = np.empty(len(residual))
        band_scores(residual, self.scale * self.thresholds_, float(alpha), self.track, out)
        return out


class CusumRule(DecisionRule):
    """Two-sided CUSUM per channel on r / sigma, with drift nu and alarm level h.

    Parameters
    ----------
    drift : float
        nu, in units of sigma per sample.
    level : float
        h, the alarm level (scaled by the threshold scale).
    """

    _constraints = {"drift": positive(high=MAX_K), "level": positive(high=1e4)}

    def __init__(self, *, k: float = 5.0, floor: float = 0.02, thresholds: Any = None, drift: float = 2.0,
                 level: float = 8.0):
        super().__init__(k=k, floor=floor, thresholds=thresholds)
        self.drift = drift
        self.level = level

    def reset(self, dt: float, *, scale: float = 1.0) -> None:
        super().reset(dt, scale=scale)
        self.up = None
        self.down = None

    def step(self, residual, dq) -> float:
        return float(self.run(np.asarray(residual, dtype=np.float64)[None], dq)[0])

    def run(self, residual, dq) -> np.ndarray:
        from contactbench.observers.kernels import cusum_scores

        x = np.ascontiguousarray(
            residual / np.maximum(self.noise_std_, self.floor / max(self.k, 1e-9)), dtype=np.float64
        )
        if self.up is None:
            self.up = np.zeros(x.shape[1])
            self.down = np.zeros(x.shape[1])
        out = np.empty(len(x))
        cusum_scores(x, float(self.drift), float(self.scale * self.level), self.up, self.down, out)
        return out


class Hysteresis:
    """Hysteresis and minimum dwell on a rule's score, causal.

    Contact starts once the score has exceeded 1 for ``dwell`` consecutive samples
    and ends once it has fallen below ``release`` (a fraction of the threshold).
    """

    def __init__(self, *, release: float = 1.0, dwell: int = 1):
        if isinstance(release, bool) or not isinstance(release, (int, float, np.number)) or not 0 < release <= 1.0:
            raise DetectorError(f"release must lie in (0, 1], got {release!r}")
        if isinstance(dwell, bool) or not isinstance(dwell, (int, np.integer)) or dwell < 1:
            raise DetectorError(f"dwell must be a whole number of samples >= 1, got {dwell!r}")
        self.release = release
        self.dwell = dwell
        self.reset()

    def reset(self) -> None:
        """Start a recording: no contact, no score above 1 yet."""
        self.active = False
        self.streak = 0

    def step(self, score: float) -> bool:
        """Contact after one more score (the compiled `contactbench.observers.kernels.hysteresis_step`)."""
        self.active, self.streak = _hysteresis_step()(self.active, self.streak, float(score), float(self.release),
                                                      self.dwell)
        return self.active

    def run(self, scores: np.ndarray) -> np.ndarray:
        """Contact after each of consecutive scores, as a boolean array (the state carries on after it).

        One compiled loop (`contactbench.observers.kernels.hysteresis_steps`) of the same
        `hysteresis_step` that `step` runs.
        """
        from contactbench.observers.kernels import hysteresis_steps

        out = np.empty(len(scores), dtype=bool)
        self.active, self.streak = hysteresis_steps(np.ascontiguousarray(scores, dtype=np.float64),
                                                    float(self.release), int(self.dwell), bool(self.active),
                                                    int(self.streak), out)
        return out


@lru_cache(maxsize=1)
def _hysteresis_step():
    """`contactbench.observers.kernels.hysteresis_step`, imported once (`Hysteresis.step` runs per sample)."""
    from contactbench.observers.kernels import hysteresis_step

    return hysteresis_step
