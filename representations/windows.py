"""Windows of joint signals, as Song et al. 2025 feed their models.

Channels are joint-major, ``[e, de, tau_J, tau_ext]`` per joint (docs/paper_notes.md
§2): channel 4 j + f for joint j and feature f, 4 n channels for n joints (28 on the
paper's Panda). A window
holds the 28 newest samples (140 ms at 200 Hz); the paper trains on windows every
14 samples and deploys one every sample.
"""

from __future__ import annotations

import numpy as np

from contactbench.data.errors import DetectorError
from contactbench.data.recording import Recording

WINDOW = 28  # samples, 140 ms at 200 Hz
TRAIN_HOP = 14
FEATURES = ("e", "de", "tau_J", "tau_ext")


def channel_matrix(recording: Recording, tau_ext: np.ndarray | None = None) -> np.ndarray:
    """The (N, 4 n) joint-major signal matrix ``[e_j, de_j, tau_J_j, tau_ext_j]``.

    Parameters
    ----------
    tau_ext : ndarray (N, n), optional
        Replaces the robot's ``tau_ext`` (e.g. a momentum-observer residual).
    """
    if recording.q_d is None:
        raise DetectorError(f"recording {recording.name!r}: no desired signals (q_d), so no e/de channels")
    external = recording.tau_ext if tau_ext is None else tau_ext
    if external is None:
        raise DetectorError(f"recording {recording.name!r}: no tau_ext channel")
    stacked = np.stack([recording.e, recording.de, recording.tau_J, external], axis=2)  # (N, n, 4)
    return stacked.reshape(recording.n_samples, -1)


def window_ends(n_samples: int, hop: int, length: int = WINDOW) -> np.ndarray:
    """Index of the newest sample of every window: length-1, length-1+hop, ..."""
    return np.arange(length - 1, n_samples, hop)


def windows(matrix: np.ndarray, ends: np.ndarray, length: int = WINDOW) -> np.ndarray:
    """(W, channels, length) windows ending at ``ends`` (a strided view, copied)."""
    view = np.lib.stride_tricks.sliding_window_view(matrix, length, axis=0)  # (N - length + 1, channels, length)
    return view[ends - (length - 1)].copy()


def window_labels(gesture: np.ndarray, ends: np.ndarray, *, mode: str = "paper", length: int = WINDOW) -> np.ndarray:
    """One label per window.

    ``"paper"``: NC only if every sample is NC, else the first non-NC gesture in the
    window (3_labeled_window_dataset.ipynb). ``"causal"``: the newest sample's label.
    """
    if mode == "causal":
        return gesture[ends].astype(np.int64)
    if mode != "paper":
        raise DetectorError(f"window label mode must be 'paper' or 'causal', got {mode!r}")
    view = np.lib.stride_tricks.sliding_window_view(gesture, length)[ends - (length - 1)]
    touched = view != 0
    first = np.argmax(touched, axis=1)
    return np.where(touched.any(axis=1), view[np.arange(view.shape[0]), first], 0).astype(np.int64)


# ---------------------------------------------------------------- conditioning
#: Channels per joint whose static level can be removed: tau_J and tau_ext (they carry the pose's gravity torque).
LEVEL_FEATURES = (2, 3)
LEVEL_MODES = ("none", "start", "tracker")


class StaticLevel:
    """Causal removal of the static level of the torque channels, sample by sample.

    The paper's networks see tau_J as it is: tens of Nm of gravity torque that differ
    from pose to pose. The observers remove a bias first; this does the same for the
    windowed detectors, causally, so batch and streaming agree exactly.

    Parameters
    ----------
    mode : {"none", "start", "tracker"}
        ``"start"``: the level is the mean over the recording's contact-free start
        (the first ``start_seconds``; a running mean until then), then frozen, as the
        observers' bias. ``"tracker"``: the same start, then a slow exponential tracker
        (time constant ``time_constant`` s) that freezes on every sample where a channel
        leaves its level by more than its gate (``gate_sigmas`` times its start-period
        standard deviation, at least ``min_gate`` Nm): a touch does not leak into it.
    n_channels : int
        Channels of a row (4 n, joint-major; only `LEVEL_FEATURES` are levelled).
    dt : float
        Sample period, s.

    Attributes
    ----------
    level : ndarray (n_channels,)
        The level removed from the last row (0 on the unlevelled channels).
    """

    def __init__(self, mode: str, n_channels: int, dt: float, *, start_seconds: float = 0.3,
                 time_constant: float = 2.0, gate_sigmas: float = 6.0, min_gate: float = 0.3):
        if mode not in LEVEL_MODES:
            raise DetectorError(f"static level mode must be one of {', '.join(LEVEL_MODES)}, got {mode!r}")
        self.mode = mode
        self.mask = (np.arange(n_channels) % len(FEATURES)) >= min(LEVEL_FEATURES)
        self.start_samples = max(1, int(round(start_seconds / dt)))
        self.alpha = dt / time_constant
        self.gate_sigmas, self.min_gate = gate_sigmas, min_gate
        self.level = np.zeros(n_channels)
        self._sum = np.zeros(n_channels)
        self._sum_sq = np.zeros(n_channels)
        self._seen = 0
        self._gate = np.full(n_channels, np.inf)

    def update(self, row: np.ndarray) -> np.ndarray:
        """The row with the level removed (the level uses this row and earlier ones only)."""
        if self.mode == "none":
            return row
        if self._seen < self.start_samples:
            self._seen += 1
            self._sum += row
            self._sum_sq += row * row
            self.level = np.where(self.mask, self._sum / self._seen, 0.0)
            if self._seen == self.start_samples:
                spread = np.sqrt(np.maximum(self._sum_sq / self._seen - (self._sum / self._seen) ** 2, 0.0))
                self._gate = np.maximum(self.min_gate, self.gate_sigmas * spread)
        elif self.mode == "tracker":
            deviation = np.where(self.mask, row - self.level, 0.0)
            if np.all(np.abs(deviation) < self._gate):
                self.level = self.level + self.alpha * deviation
        return row - self.level

    def run(self, matrix: np.ndarray) -> np.ndarray:
        """Every row of an (N, n_channels) matrix through `update`, from a fresh state."""
        if self.mode == "none":
            return matrix
        if self.mode == "start":  # vectorised: a running mean over the start, then frozen
            k = min(self.start_samples, len(matrix))
            level = np.cumsum(matrix[:k], axis=0) / np.arange(1, k + 1)[:, None]
            if k < len(matrix):
                level = np.vstack([level, np.broadcast_to(level[-1], (len(matrix) - k, matrix.shape[1]))])
            return matrix - np.where(self.mask, level, 0.0)
        return np.array([self.update(row) for row in matrix]).reshape(matrix.shape)
