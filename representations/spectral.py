"""The paper's window representations, vectorised over windows and channels.

Input: windows (W, 4 n, 28) = (windows, channels, time) for n joints. Outputs (per
window; the paper's Panda has n = 7, so 4 n = 28 channels):

==============  ================  ===============================================================
name            shape             what (docs/paper_notes.md §2)
==============  ================  ===============================================================
``stft``        (4n, 9, 13)       |STFT|: scipy.signal.stft semantics, fs 200, nperseg 16, noverlap 15,
                                  Hamming, boundary None ("BoundNone"), padded, scaling "spectrum"
``stt``         (4n, 16, 13)      pseudo-spectrogram: column i = x[i:i+16], i = 0..12
``rt``          (28, n, 4)        raw window as (time, joint, feature)
``lstm``        (n, 112)          per joint: [e, de, tau_J, tau_ext] at t0, then t1, ... t27
``flat``        (112 n,)          the LSTM layout flattened (KNN input)
==============  ================  ===============================================================
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from contactbench.representations.windows import FEATURES, WINDOW

NPERSEG = 16


@lru_cache(maxsize=1)
def _hamming() -> np.ndarray:
    from scipy.signal import get_window

    return get_window("hamming", NPERSEG)  # periodic, as scipy.signal.stft uses it


def stft(windows: np.ndarray) -> np.ndarray:
    """|STFT| of every channel of every window, (W, 4n, 9, 13)."""
    window = _hamming()
    frames = np.lib.stride_tricks.sliding_window_view(windows, NPERSEG, axis=-1)  # (W, C, 13, 16)
    spectrum = np.fft.rfft(frames * window, axis=-1) / window.sum()  # scaling="spectrum"
    return np.abs(spectrum).transpose(0, 1, 3, 2)


def stt(windows: np.ndarray) -> np.ndarray:
    """Pseudo-spectrogram (W, 4n, 16, 13): the 16-sample sub-windows side by side."""
    return np.lib.stride_tricks.sliding_window_view(windows, NPERSEG, axis=-1).transpose(0, 1, 3, 2).copy()


def rt(windows: np.ndarray) -> np.ndarray:
    """Raw time stack (W, 28 time, n joints, 4 features)."""
    w, channels, length = windows.shape
    return windows.transpose(0, 2, 1).reshape(w, length, channels // 4, 4)


def lstm(windows: np.ndarray) -> np.ndarray:
    """(W, n, 112): each joint's 4 features at t0, t1, ..., t27 (a sequence over the joints)."""
    w, channels, length = windows.shape
    per_joint = windows.reshape(w, channels // 4, 4, length)  # (W, joint, feature, time)
    return per_joint.transpose(0, 1, 3, 2).reshape(w, channels // 4, 4 * length)


def flat(windows: np.ndarray) -> np.ndarray:
    """(W, 112 n): the LSTM layout flattened, joint-major."""
    return lstm(windows).reshape(windows.shape[0], -1)


def newest_slice(name: str, recent: np.ndarray) -> np.ndarray:
    """The newest time slice of a representation, from a window's last 16 samples (4n, 16).

    Shaped as one input channel of the networks: ``stft`` (1, 4n, 9) the newest frame,
    ``stt`` (1, 4n) the newest raw sample (the Hankel path streams raw samples), ``rt``
    (1, n, 4) the newest sample. Equal to the matching slice of the whole window's
    representation (the frame is the same transform of the same samples).
    """
    if name == "stft":
        window = _hamming()
        return np.abs(np.fft.rfft(recent * window, axis=-1) / window.sum())[None]
    if name == "stt":
        return recent[None, :, -1]
    if name == "rt":
        return recent[:, -1].reshape(1, -1, 4)
    raise ValueError(f"representation {name!r} has no streaming slice")


REPRESENTATIONS = {"stft": stft, "stt": stt, "rt": rt, "lstm": lstm, "flat": flat}


def shapes(n_joints: int) -> dict[str, tuple[int, ...]]:
    """Per-window shape of every representation for a robot of ``n_joints`` joints."""
    channels, per_joint = len(FEATURES) * n_joints, len(FEATURES) * WINDOW
    frames = WINDOW - NPERSEG + 1
    return {
        "stft": (channels, NPERSEG // 2 + 1, frames), "stt": (channels, NPERSEG, frames),
        "rt": (WINDOW, n_joints, len(FEATURES)), "lstm": (n_joints, per_joint), "flat": (n_joints * per_joint,),
    }
