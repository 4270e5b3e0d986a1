"""KNN's hop-1 scoring: the fitted windows held as float32 (the former model) against float64 (the current one).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/knn_scoring.py [--recordings 3] [--repeats 3]

Fits the `knn` preset on the exp2 training side of the built-in dataset (simulated into the cache on
first use), then classifies every hop-1 window of the first test recordings with two models that
share the fit: the former one (standardised windows kept as float32, 256 windows a call: scikit-learn
widens every training window to float64 on each call of the float64 queries) and the current one (the
same windows held as float64, 4,096 a call: scikit-learn's chunked float64 nearest-neighbour
reduction). The two alternate in one process; the table gives CPU seconds (user + system, robust to
other processes on a shared machine), best of ``--repeats``, and the largest difference of their
class probabilities and whether every window's class agrees.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from long_bags import cpu_name  # noqa: E402


def main() -> None:
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.pipeline import Pipeline

    from contactbench.compare import registry
    from contactbench.compare.protocols import load_protocol
    from contactbench.data.sim.builtin import default_dataset

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=3, help="test recordings scored (default 3)")
    parser.add_argument("--repeats", type=int, default=3, help="alternations; the best is kept (default 3)")
    args = parser.parse_args()
    dataset = default_dataset()
    [fold] = load_protocol("exp2").folds_for(dataset)
    train = [dataset.load(name) for name in fold.train]
    test = [dataset.load(name) for name in fold.test[:args.recordings]]
    current = registry.make("knn").fit(train)
    scaler, knn = current.model_[0], current.model_[-1]
    former = copy.deepcopy(current)
    former._batch = 256
    held32 = KNeighborsClassifier(**current.best_params_).fit(knn._fit_X.astype(np.float32), knn._y)
    former.model_ = Pipeline([("standardscaler", scaler), ("kneighborsclassifier", held32)])
    windows = sum(current.window_probabilities(r)[0].size for r in test)
    print(f"{os.cpu_count()} CPUs: {cpu_name()}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"{knn._fit_X.shape[0]} training windows of {knn._fit_X.shape[1]} values, {current.best_params_}; "
          f"{windows} test windows in {len(test)} recordings")
    seconds: dict[str, list[float]] = {"float32-held, 256 a call": [], "float64-held, 4,096 a call": []}
    probas = {}
    for _ in range(args.repeats):
        for (label, times), detector in zip(seconds.items(), (former, current)):
            start = os.times()
            probas[label] = [detector.window_probabilities(r)[1] for r in test]
            end = os.times()
            times.append(end.user - start.user + end.system - start.system)
    old, new = probas.values()
    difference = max(float(np.max(np.abs(a - b), initial=0.0)) for a, b in zip(old, new))
    same = all(np.array_equal(np.argmax(a, axis=1), np.argmax(b, axis=1)) for a, b in zip(old, new))
    print("\n| model | CPU s (best) | us per window |\n|---|---|---|")
    for label, times in seconds.items():
        print(f"| {label} | {min(times):.2f} | {min(times) / windows * 1e6:.0f} |")
    print(f"\nlargest probability difference {difference:.3g}; every window's class the same: {same} "
          f"({time.strftime('%Y-%m-%d %H:%M')})")


if __name__ == "__main__":
    main()
