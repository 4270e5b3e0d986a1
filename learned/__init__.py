"""Learned detectors: the networks of Song et al. 2025, KNN, MiniRocket, training and checkpoints.

    from contactbench.learned import NetworkDetector
    detector = NetworkDetector(network="stft2dcnn", max_epochs=150)
"""

from contactbench.data._lazy import lazy_exports

_NAMES = {
    "WindowedDetector": "windowed", "NetworkDetector": "network_detector", "KNNDetector": "classical",
    "MiniRocketDetector": "classical",
    "ARCHITECTURES": "models", "Architecture": "models", "build_network": "models",
    "save_checkpoint": "checkpoint", "load_checkpoint": "checkpoint",
    "TrainingConfig": "training", "train_network": "training",
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
