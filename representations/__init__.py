"""Windowing of recordings and the paper's representations (STFT, STT, RT, LSTM layout)."""

from contactbench.data._lazy import lazy_exports

_NAMES = {
    "channel_matrix": "windows", "window_ends": "windows", "windows": "windows", "window_labels": "windows",
    "WINDOW": "windows", "FEATURES": "windows", "REPRESENTATIONS": "spectral", "shapes": "spectral",
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
