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
- `EnvelopeRule`: KSigma at rest; in motion theta_j rises to the envelope of |r_j| against
  the held speed, learned on contact-free motion recordings only.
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
from contactbench.data.params import BOOLEAN, MAX_K, MAX_THRESHOLD, Params, number, positive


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

    def fit(self, residuals: Sequence[np.ndarray], velocities: Sequence[np.ndarray], *,
            contact_free: Sequence[bool] | None = None, periods: Sequence[float] | None = None) -> DecisionRule:
        """Learn noise statistics; given ``thresholds`` are kept as they are.

        ``contact_free`` (one flag per recording: the whole recording is free of contact) and
        ``periods`` (each recording's nominal sample period, s) are used by the rules that
        learn from contact-free motion (`EnvelopeRule`); the others ignore them.
        """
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


class EnvelopeRule(DecisionRule):
    """Thresholds that rise in motion to the residual's envelope learned on contact-free motion.

    At rest (the held speed below ``rest_speed``) the rule is `KSigma` with its statistics taken
    from the slow samples only; in motion each joint's threshold is the larger of that and
    ``margin`` times an envelope e_j(s) of |r_j|:

        theta_j = max(scale k sigma_j (or the given thresholds, at least floor), margin e_j(s)),

    where s is the fastest joint's speed max_i |dq_i| held at its peak and decaying with time
    constant ``hold`` (causal: the model's error outlasts a stop and does not vanish while one
    joint reverses). e_j is piecewise linear in s: zero at ``rest_speed``, then the ``quantile``
    of |r_j| in each of ``bins`` equal-count speed bins (at the bin's median speed), made
    non-decreasing, constant beyond the last bin. It is fitted only on recordings that hold no
    contact at all (``contact_free``), never on the contact-free parts of recordings with touches;
    an unlabelled recording counts as contact-free (a free-motion log such as Gaz et al.'s), so fit
    on unlabelled recordings only those that hold no touch. Without such a recording e_j is zero
    and the rule is `KSigma`. A residual's error that a
    model cannot predict (identification's remainder, 0.3-0.5 Nm RMS on the Gaz et al. log) does
    not grow with any joint's own speed or acceleration, but is there whenever the arm moves.
    The threshold ``scale`` (`compare tune`) scales the at-rest thresholds only: the envelope's
    false alarms are set by ``quantile`` and ``margin`` on the motion it was learned from, and a
    scale tuned on static trials (often below 1) would otherwise shrink it
    (``scale_envelope=True`` scales both).

    Parameters
    ----------
    quantile : float
        Quantile of |r_j| per speed bin that sets the envelope, in [0.5, 1].
    margin : float
        The envelope's multiple in the threshold.
    rest_speed : float
        Held speed below which the arm is at rest, rad/s.
    hold : float
        Decay time constant of the held speed, s (0: no hold).
    bins : int
        Equal-count speed bins of the envelope.
    scale_envelope : bool
        Multiply the envelope by the threshold scale too.

    Attributes
    ----------
    knots_ : ndarray, (bins + 1,)
        Held speeds of the envelope's corners, rad/s (the first is ``rest_speed``).
    levels_ : ndarray, (bins + 1, channels)
        The envelope e_j at those speeds, Nm (the first row zero).
    """

    _constraints = {"quantile": number(0.5, 1.0), "margin": positive(high=MAX_K), "rest_speed": positive(high=10.0),
                    "hold": number(0.0, 60.0), "bins": number(1, 100, integer=True), "scale_envelope": BOOLEAN}

    def __init__(self, *, k: float = 5.0, floor: float = 0.02, thresholds: Any = None, quantile: float = 0.999,
                 margin: float = 1.0, rest_speed: float = 0.05, hold: float = 0.2, bins: int = 4,
                 scale_envelope: bool = False):
        super().__init__(k=k, floor=floor, thresholds=thresholds)
        self.quantile = quantile
        self.margin = margin
        self.rest_speed = rest_speed
        self.hold = hold
        self.bins = bins
        self.scale_envelope = scale_envelope

    def _decay(self, dt: float) -> float:
        return float(np.exp(-dt / self.hold)) if self.hold > 0 else 0.0

    def held(self, dq: np.ndarray, dt: float) -> np.ndarray:
        """The held speed s (rad/s) of one recording's consecutive velocities (N, n), from rest."""
        from contactbench.observers.kernels import held_speed

        out = np.empty(len(dq))
        held_speed(np.ascontiguousarray(dq, dtype=np.float64), self._decay(dt), np.zeros(1), out)
        return out

    def fit(self, residuals, velocities, *, contact_free=None, periods=None) -> EnvelopeRule:
        """KSigma statistics on the slow samples, the envelope on the contact-free recordings' motion."""
        self.check_params()
        if periods is None or len(periods) != len(residuals):
            raise DetectorError("EnvelopeRule.fit needs each recording's sample period (periods=...)")
        free = [True] * len(residuals) if contact_free is None else [bool(f) for f in contact_free]
        if len(free) != len(residuals):
            raise DetectorError(f"contact_free holds {len(free)} flags for {len(residuals)} recordings")
        speeds = [self.held(v, float(dt)) for v, dt in zip(velocities, periods)]
        slow = [s <= self.rest_speed for s in speeds]
        if sum(int(m.sum()) for m in slow) > 10:
            super().fit([r[m] for r, m in zip(residuals, slow)], [v[m] for v, m in zip(velocities, slow)])
        else:  # no rest at all: the pooled statistics
            super().fit(residuals, velocities)
        moving = [(np.abs(r[~m]), s[~m]) for r, s, m, f in zip(residuals, speeds, slow, free) if f]
        size = sum(len(s) for _, s in moving)
        self.motion_samples_ = size
        channels = self.thresholds_.size
        if size < self.bins:
            self.knots_ = np.array([self.rest_speed, self.rest_speed + 1.0])
            self.levels_ = np.zeros((2, channels))
            return self
        r = np.concatenate([a for a, _ in moving], axis=0)
        s = np.concatenate([b for _, b in moving])
        order = np.argsort(s, kind="stable")
        parts = np.array_split(order, self.bins)
        centres = np.array([np.median(s[p]) for p in parts])
        levels = np.maximum.accumulate(np.array([np.quantile(r[p], self.quantile, axis=0) for p in parts]), axis=0)
        keep = np.concatenate([[True], np.diff(centres) > 0]) & (centres > self.rest_speed)
        centres, levels = centres[keep], levels[keep]
        if centres.size == 0:
            centres, levels = np.array([self.rest_speed + 1.0]), np.zeros((1, channels))
        self.knots_ = np.concatenate([[self.rest_speed], centres])
        self.levels_ = np.vstack([np.zeros((1, channels)), levels])
        return self

    def envelope(self, speed: np.ndarray) -> np.ndarray:
        """e_j at held speeds (N,), (N, channels), Nm."""
        return np.stack([np.interp(speed, self.knots_, self.levels_[:, j]) for j in range(self.levels_.shape[1])],
                        axis=-1)

    def reset(self, dt: float, *, scale: float = 1.0) -> None:
        super().reset(dt, scale=scale)
        self.speed = np.zeros(1)

    def step(self, residual, dq) -> float:
        return float(self.run(np.asarray(residual, dtype=np.float64)[None], np.asarray(dq)[None])[0])

    def run(self, residual, dq) -> np.ndarray:
        from contactbench.observers.kernels import envelope_scores

        out = np.empty(len(residual))
        envelope_scores(np.ascontiguousarray(residual, dtype=np.float64), np.ascontiguousarray(dq, dtype=np.float64),
                        self._decay(self.dt), np.ascontiguousarray(self.knots_, dtype=np.float64),
                        np.ascontiguousarray(self.levels_, dtype=np.float64),
                        np.ascontiguousarray(self.thresholds_, dtype=np.float64), float(self.scale),
                        float((self.scale if self.scale_envelope else 1.0) * self.margin), self.speed, out)
        return out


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
