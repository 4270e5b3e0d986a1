"""contactbench: model-based and learned touch detection on torque-sensing robots, on identical recordings.

The repository root is this package; its subpackages are the top-level folders:

- `contactbench.data`: recordings, the `Detector` contract, MCAP and importers, the robot
  table and rigid-body model, the simulator;
- `contactbench.observers`: residual estimators, decision rules, model-based detectors;
- `contactbench.representations`: windows, STFT, STT, RT and LSTM layouts;
- `contactbench.learned`: the networks of Song et al. 2025, KNN, MiniRocket, training;
- `contactbench.compare`: registry, metrics, protocols, harness, reports, CLI;
- `contactbench.testing`: `check_detector`, the contract any detector must pass.

Importing this package imports nothing heavy.
"""

__all__ = ["__version__"]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("contactbench")
    except PackageNotFoundError:
        return "unknown"


__version__ = _version()
