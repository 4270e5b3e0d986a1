"""Decision rules that turn a per-joint residual (Nm) into contact decisions.

A residual is any estimate of the external joint torque, shape (N, n). The rules
here are stateless and vectorised; streaming detectors call them on one row.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def noise_thresholds(
    residuals: Sequence[np.ndarray], *, k: float, floor: float = 0.0
) -> np.ndarray:
    """Per-joint thresholds ``max(k * std, floor)`` from no-contact residuals.

    Parameters
    ----------
    residuals : sequence of ndarray, each (N_i, n)
        No-contact residual samples (Nm), pooled over recordings.
    k : float
        Multiple of the per-joint standard deviation.
    floor : float
        Smallest threshold in Nm (keeps near-silent joints from alarming on drift).

    Returns
    -------
    ndarray, shape (n,)
    """
    pooled = np.concatenate([np.asarray(r, dtype=np.float64) for r in residuals], axis=0)
    if pooled.shape[0] < 2:
        raise ValueError("need at least two no-contact samples to estimate noise")
    return np.maximum(k * pooled.std(axis=0), floor)


def threshold_score(residual: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Largest per-joint ratio ``|r_j| / theta_j``; contact where it exceeds 1.

    Works on one sample (n,) or many (N, n).
    """
    return np.max(np.abs(residual) / thresholds, axis=-1)
