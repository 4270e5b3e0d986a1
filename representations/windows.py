"""Windows of joint signals, as Song et al. 2025 feed their models.

Channels are joint-major, ``[e, de, tau_J, tau_ext]`` per joint (paper_code_notes.md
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
