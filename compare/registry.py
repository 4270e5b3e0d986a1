"""The registry of detectors: name -> class, imported only when used.

``compare run --detectors all`` means every name here. Entries name their class
as ``"module:Class"`` so that listing detectors imports neither torch nor Pinocchio.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from data.detector import Detector
from data.errors import DetectorError


@dataclass(frozen=True)
class Entry:
    """One registered detector: its class path, fixed parameters and a one-line summary."""

    name: str
    target: str
    summary: str
    params: dict[str, Any] = field(default_factory=dict)

    def load(self) -> type[Detector]:
        """Import and return the detector class."""
        module, _, attr = self.target.partition(":")
        return getattr(importlib.import_module(module), attr)


_REGISTRY: dict[str, Entry] = {}


def register(name: str, target: str, summary: str, **params: Any) -> None:
    """Add a detector under ``name``; ``params`` are fixed defaults of that name."""
    if name in _REGISTRY:
        raise DetectorError(f"detector {name!r} is registered twice")
    _REGISTRY[name] = Entry(name=name, target=target, summary=summary, params=params)


def names() -> list[str]:
    """Every registered name, in registration order."""
    return list(_REGISTRY)


def entry(name: str) -> Entry:
    """The entry of a name; a clear error lists the valid names."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise DetectorError(f"unknown detector {name!r} (known: {', '.join(_REGISTRY)})") from None


def make(name: str, **params: Any) -> Detector:
    """A new detector of a registered name, with ``params`` over the name's defaults."""
    item = entry(name)
    cls = item.load()
    merged = {**item.params, **params}
    valid = set(cls._param_names())
    unknown = sorted(set(merged) - valid)
    if unknown:
        raise DetectorError(f"detector {name!r}: unknown parameter(s) {', '.join(unknown)} (valid: {', '.join(sorted(valid))})")
    return cls(**merged)


# --------------------------------------------------------------------- built-ins
register(
    "franka-threshold", "observers.franka_threshold:FrankaThreshold",
    "vendor baseline: per-joint threshold on the robot's own bias-removed tau_ext",
)

_OBSERVER = "observers.detector:ObserverDetector"
register("momentum", _OBSERVER, "first-order momentum observer (K = 25/s, Euler) + k-sigma thresholds")
register("momentum-exact", _OBSERVER, "first-order momentum observer, exact discretisation + k-sigma thresholds",
         estimator_params={"discretization": "exact"})
register("momentum2", _OBSERVER, "second-order (PI) momentum observer (w = 25 rad/s) + k-sigma thresholds",
         estimator="momentum2")
register("momentum-velocity", _OBSERVER, "momentum observer + thresholds that grow with |dq|", rule="velocity")
register("momentum-band", _OBSERVER, "momentum observer + band rule around a slow tracker (high-pass)", rule="band")
register("momentum-cusum", _OBSERVER, "momentum observer + two-sided CUSUM", rule="cusum")
register("kalman", _OBSERVER, "Kalman disturbance observer on [p; tau_ext] (filterpy) + k-sigma thresholds",
         estimator="kalman")
register("sliding-mode", _OBSERVER, "super-twisting sliding-mode momentum observer + k-sigma thresholds",
         estimator="sliding-mode")
register("energy", _OBSERVER, "scalar energy observer (blind at rest) + k-sigma threshold", estimator="energy")
register("direct", _OBSERVER, "quasi-static residual tau_J - g(q) - friction + k-sigma thresholds", estimator="direct")
register("momentum-gestures", "observers.gestures:GestureRuleDetector",
         "momentum-observer contact + a decision tree on event features (ST/P/G rules)")

_NETWORK = "learned.detector:NetworkDetector"
for _name, _summary in (
    ("stft2dcnn", "Song et al. 2025 STFT2DCNN: |STFT| 28x9x13, kernels (28,3,3)->(1,3,3)"),
    ("stft3dcnn", "Song et al. 2025 STFT3DCNN (7+1, Tables I-II): |STFT| 28x9x13, kernels (7,3,3)->(1,3,3)"),
    ("stft3dcnn-4+7", "STFT3DCNN 4+7 (the public code's, EXP3): kernels (4,3,3)->(7,3,3)"),
    ("stt2dcnn", "Song et al. 2025 STT2DCNN: pseudo-spectrogram 28x16x13, kernels (28,3,3)->(1,3,3)"),
    ("stt3dcnn", "Song et al. 2025 STT3DCNN 4+7: pseudo-spectrogram, kernels (4,3,3)->(7,3,3)"),
    ("stt3dcnn-7+1", "STT3DCNN variant 7+1 (EXP3): kernels (7,3,3)->(1,3,3)"),
    ("rt2dcnn", "Song et al. 2025 RT2DCNN: raw 28x7x4, kernel (28,3,3)"),
    ("rt3dcnn", "Song et al. 2025 RT3DCNN: raw 28x7x4, kernels (5,3,3)->(5,1,1)"),
    ("lstm", "Song et al. 2025 LSTM: 1 layer, hidden 50, sequence over the 7 joints (112 features)"),
):
    register(_name, _NETWORK, _summary, network=_name)
register("stft2dcnn-momentum", _NETWORK, "hybrid: STFT2DCNN with tau_ext replaced by a momentum-observer residual",
         network="stft2dcnn", tau_ext_source="momentum")
register("knn", "learned.detector:KNNDetector", "Song et al. 2025 KNN on flattened standardised windows (k by grouped CV)")
register("minirocket", "learned.detector:MiniRocketDetector", "peer baseline: MiniRocket (aeon) on raw windows")
