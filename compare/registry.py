"""The registry of detectors: name -> a preset, built only when used.

``compare run --detectors all`` means every name here. A preset is a small
factory that composes a detector from its parts (estimator, rule, network) with
the parameters that define the name; `make` then applies a user's parameters on
top (``contact__threshold_scale=1.2`` reaches into nested parts). Factories import
their modules lazily, so listing detectors imports neither torch nor Pinocchio.

Detectors of other packages join through the ``contactbench.detectors`` entry-point
group: each entry point names a `Detector` subclass (built with its defaults) or a
function returning a detector; they appear in `names` after the built-in ones.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from contactbench.data.detector import Detector
from contactbench.data.errors import DetectorError

ENTRY_POINT_GROUP = "contactbench.detectors"


@dataclass(frozen=True)
class Entry:
    """One registered detector: its factory and a one-line summary."""

    name: str
    factory: Callable[[], Detector]
    summary: str
    source: str = "contactbench"

    def build(self) -> Detector:
        """A new detector of this preset."""
        detector = self.factory()
        if not isinstance(detector, Detector):
            raise DetectorError(f"detector {self.name!r} ({self.source}): its factory did not return a Detector")
        return detector

    def load(self) -> type[Detector]:
        """The preset's detector class (for its tags and parameter names)."""
        return type(self.build())


_REGISTRY: dict[str, Entry] = {}


def register(name: str, factory: Callable[[], Detector], summary: str, *, source: str = "contactbench") -> None:
    """Add a detector preset under ``name``."""
    if name in _REGISTRY:
        raise DetectorError(f"detector {name!r} is registered twice")
    _REGISTRY[name] = Entry(name=name, factory=factory, summary=summary, source=source)


def _registry() -> dict[str, Entry]:
    _load_plugins()
    return _REGISTRY


@lru_cache(maxsize=1)
def _load_plugins() -> None:
    """Register the detectors of installed packages (entry-point group ``contactbench.detectors``)."""
    from importlib.metadata import entry_points

    for point in entry_points(group=ENTRY_POINT_GROUP):
        source = f"{point.dist.name if point.dist else 'plugin'} ({point.value})"
        if point.name in _REGISTRY:
            raise DetectorError(f"plugin detector {point.name!r} from {source} clashes with a registered name")

        def factory(point=point):
            try:
                target = point.load()
            except Exception as exc:  # a broken plugin must say which one
                raise DetectorError(f"plugin detector {point.name!r} ({point.value}) cannot be loaded: {exc}") from None
            return target()

        register(point.name, factory, _plugin_summary(point), source=source)


def _plugin_summary(point) -> str:
    module, _, attr = point.value.partition(":")
    return f"plugin: {attr or module} from {point.dist.name if point.dist else module}"


def names() -> list[str]:
    """Every registered name: the built-in ones in registration order, then plugins."""
    return list(_registry())


def entry(name: str) -> Entry:
    """The entry of a name; a clear error lists the valid names."""
    try:
        return _registry()[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(_registry()), n=3)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise DetectorError(f"unknown detector {name!r}{hint} (known: {', '.join(_registry())})") from None


def make(name: str, **params: Any) -> Detector:
    """A new detector of a registered name, with ``params`` (``part__name`` for nested ones) over the preset."""
    detector = entry(name).build()
    try:
        if params:
            detector.set_params(**params)
        detector.check_params()  # the boundary: a bad value is refused before any work
    except DetectorError as exc:
        raise DetectorError(f"detector {name!r}: {exc}") from None
    return detector


def listing() -> tuple[list[tuple[str, str, str]], list[str]]:
    """What `compare list` shows: (name, school, summary) of every detector that builds, and one line
    per plugin that does not (a broken plugin must not hide the others; a broken built-in is a bug and raises)."""
    rows, broken = [], []
    for name in names():
        item = entry(name)
        try:
            rows.append((name, item.load().get_tag("family"), summary(name)))
        except Exception as exc:  # a plugin's import or constructor may fail in any way
            if item.source == "contactbench":
                raise
            message = " ".join(str(exc).split()) or type(exc).__name__
            broken.append(message if name in message else f"plugin detector {name!r} ({item.source}): {message}")
    return rows, broken


def summary(name: str) -> str:
    """The one-line summary of a name (a plugin's class docstring where it has one)."""
    item = entry(name)
    if item.source == "contactbench":
        return item.summary
    doc = inspect.getdoc(item.load()) or ""
    return doc.splitlines()[0] if doc else item.summary


# --------------------------------------------------------------------- built-ins
def _franka_threshold() -> Detector:
    from contactbench.observers import FrankaThreshold

    return FrankaThreshold()


def _observer(estimator: str, rule: str = "KSigma", **estimator_params: Any) -> Callable[[], Detector]:
    """A preset ObserverDetector(estimator=<estimator>(**estimator_params), rule=<rule>())."""
    def build() -> Detector:
        from contactbench import observers

        return observers.ObserverDetector(estimator=getattr(observers, estimator)(**estimator_params),
                                          rule=getattr(observers, rule)())
    return build


def _gesture_rules() -> Detector:
    from contactbench.observers import GestureRuleDetector, KSigma, MomentumObserver, ObserverDetector

    return GestureRuleDetector(contact=ObserverDetector(estimator=MomentumObserver(), rule=KSigma()))


def _isolating() -> Detector:
    from contactbench.observers import ContactIsolator, IsolatingDetector, KSigma, MomentumObserver, ObserverDetector
    from contactbench.observers.localisation import SurfaceLocaliser

    return IsolatingDetector(contact=ObserverDetector(estimator=MomentumObserver(), rule=KSigma()),
                             isolator=ContactIsolator(), localiser=SurfaceLocaliser())


def _network(network: str, **params: Any) -> Callable[[], Detector]:
    def build() -> Detector:
        from contactbench.learned import NetworkDetector

        return NetworkDetector(network=network, **params)
    return build


def _hybrid() -> Detector:
    from contactbench.learned import NetworkDetector
    from contactbench.observers import MomentumObserver

    return NetworkDetector(network="stft2dcnn", tau_ext_source=MomentumObserver(gain=25.0))


def _knn() -> Detector:
    from contactbench.learned import KNNDetector

    return KNNDetector()


def _minirocket() -> Detector:
    from contactbench.learned import MiniRocketDetector

    return MiniRocketDetector()


register("franka-threshold", _franka_threshold,
         "vendor baseline: per-joint threshold on the robot's own bias-removed tau_ext")
register(
    "momentum", _observer("MomentumObserver"), "first-order momentum observer (K = 25/s, Euler) + k-sigma thresholds"
)
register("momentum-exact", _observer("MomentumObserver", discretization="exact"),
         "first-order momentum observer, exact discretisation + k-sigma thresholds")
register("momentum2", _observer("SecondOrderMomentumObserver"),
         "second-order (PI) momentum observer (w = 25 rad/s) + k-sigma thresholds")
register("momentum-velocity", _observer("MomentumObserver", "VelocityRule"),
         "momentum observer + thresholds that grow with |dq|")
register("momentum-envelope", _observer("MomentumObserver", "EnvelopeRule"),
         "momentum observer + thresholds that rise in motion to the residual's envelope on contact-free motion")
register("momentum-band", _observer("MomentumObserver", "BandRule"),
         "momentum observer + band rule around a slow tracker (high-pass)")
register("momentum-cusum", _observer("MomentumObserver", "CusumRule"), "momentum observer + two-sided CUSUM")
register("kalman", _observer("KalmanObserver"),
         "Kalman disturbance observer on [p; tau_ext] (filterpy's filter, compiled) + k-sigma thresholds")
register("sliding-mode", _observer("SlidingModeObserver"),
         "super-twisting sliding-mode momentum observer + k-sigma thresholds")
register("energy", _observer("EnergyObserver"), "scalar energy observer (blind at rest) + k-sigma threshold")
register("direct", _observer("DirectResidual"), "quasi-static residual tau_J - g(q) - friction + k-sigma thresholds")
register("momentum-gestures", _gesture_rules,
         "momentum-observer contact + a decision tree on event features (ST/P/G rules)")
register("momentum-isolation", _isolating,
         "momentum-observer contact + the touched point and pushing force on the surface (friction-cone fits "
         "of J_c^T F to the residual; method=rings: the earlier ring isolator)")

for _name, _summary in (
    ("stft2dcnn", "Song et al. 2025 STFT2DCNN: |STFT| 4n x 9 x 13, kernels (4n,3,3)->(1,3,3)"),
    ("stft3dcnn", "Song et al. 2025 STFT3DCNN (7+1, Tables I-II): |STFT| 4n x 9 x 13, kernels (7,3,3)->(1,3,3)"),
    ("stft3dcnn-4+7", "STFT3DCNN 4+7 (the public code's, EXP3): kernels (4,3,3)->(7,3,3)"),
    ("stt2dcnn", "Song et al. 2025 STT2DCNN: pseudo-spectrogram 4n x 16 x 13, kernels (4n,3,3)->(1,3,3)"),
    ("stt3dcnn", "Song et al. 2025 STT3DCNN 4+7: pseudo-spectrogram, kernels (4,3,3)->(7,3,3)"),
    ("stt3dcnn-7+1", "STT3DCNN variant 7+1 (EXP3): kernels (7,3,3)->(1,3,3)"),
    ("rt2dcnn", "Song et al. 2025 RT2DCNN: raw 28 x n x 4, kernel (28,3,3)"),
    ("rt3dcnn", "Song et al. 2025 RT3DCNN: raw 28 x n x 4, kernels (5,3,3)->(5,1,1)"),
    ("lstm", "Song et al. 2025 LSTM: 1 layer, hidden 50, sequence over the n joints (112 features each)"),
):
    register(_name, _network(_name), _summary)
register("stft2dcnn-momentum", _hybrid,
         "hybrid: STFT2DCNN with tau_ext replaced by a momentum-observer residual")
register("knn", _knn, "Song et al. 2025 KNN on flattened standardised windows (k by grouped CV)")
register("minirocket", _minirocket, "peer baseline: MiniRocket (aeon) on raw windows")
