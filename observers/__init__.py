"""Model-based detectors: residual estimators, decision rules, and the detectors built from them.

Compose a detector from its parts, scikit-learn style::

    from contactbench.observers import ObserverDetector, MomentumObserver, KSigma
    detector = ObserverDetector(estimator=MomentumObserver(gain=25), rule=KSigma(k=5))
"""

from contactbench.data._lazy import lazy_exports

_NAMES = {
    "ResidualEstimator": "residuals", "MomentumObserver": "residuals", "SecondOrderMomentumObserver": "residuals",
    "KalmanObserver": "residuals", "SlidingModeObserver": "residuals", "EnergyObserver": "residuals",
    "DirectResidual": "residuals",
    "DecisionRule": "thresholds", "KSigma": "thresholds", "VelocityRule": "thresholds", "BandRule": "thresholds",
    "EnvelopeRule": "thresholds", "CusumRule": "thresholds", "Hysteresis": "thresholds",
    "ObserverDetector": "detector", "GestureRuleDetector": "gestures", "FrankaThreshold": "franka_threshold",
    "ContactIsolator": "isolation", "IsolatingDetector": "isolation",
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
