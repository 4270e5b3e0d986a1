"""The classical baselines: k-nearest neighbours (the paper's KNN) and MiniRocket, as window classifiers."""

from __future__ import annotations

from typing import Any

import numpy as np

from contactbench.data.params import number
from contactbench.learned.windowed import WindowedDetector
from contactbench.observers.residuals import ResidualEstimator


class KNNDetector(WindowedDetector):
    """k-nearest neighbours on flattened, standardised windows (the paper's KNN).

    k in 1..20 and the weighting are chosen by 5-fold grid search on the training
    windows, folds grouped by recording (the paper's random folds leak overlapping
    windows).
    """

    representation = "flat"
    _tags = {"model_format": "skops", "cost": 60.0}  # the fitted scikit-learn estimator, kept with skops
    _constraints = {"max_k": number(1, 1000, integer=True)}
    #: scikit-learn computes the training windows' norms and splits the work anew per call; every query's
    #: neighbours are its own, so a bigger batch decides alike (tests: within 1e-12 of the float32-held model)
    _batch = 4096

    def __init__(self, *, hop: int = 1, vote: int = 3, contact_threshold: float | None = None,
                 binary: bool | None = None, label_mode: str = "paper",
                 tau_ext_source: str | ResidualEstimator = "robot", static_level: str = "none",
                 standardize: bool = False, max_k: int = 20, seed: int = 0):
        self.hop = hop
        self.vote = vote
        self.contact_threshold = contact_threshold
        self.binary = binary
        self.label_mode = label_mode
        self.tau_ext_source = tau_ext_source
        self.static_level = static_level
        self.standardize = standardize
        self.max_k = max_k
        self.seed = seed

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"max_k": 5, "hop": 2}

    def _train(self, X, y, groups) -> None:
        from sklearn.model_selection import GroupKFold
        from sklearn.neighbors import KNeighborsClassifier
        from sklearn.pipeline import Pipeline
        from sklearn.preprocessing import StandardScaler

        folds = min(5, len(np.unique(groups)))
        best = {"n_neighbors": 5, "weights": "uniform"}
        if folds >= 2:
            candidates = [(k, weights) for k in range(1, self.max_k + 1) for weights in ("uniform", "distance")]
            scores = np.zeros(len(candidates))
            for train, test in GroupKFold(n_splits=folds).split(X, y, groups):
                scaler = StandardScaler().fit(X[train])
                knn = KNeighborsClassifier(n_neighbors=min(self.max_k, len(train))).fit(scaler.transform(X[train]),
                                                                                       y[train])
                distances, neighbours = knn.kneighbors(scaler.transform(X[test]))
                labels = np.searchsorted(knn.classes_, y[train])[neighbours]  # (queries, max_k) class indices
                for c, (k, weights) in enumerate(candidates):
                    predicted = knn.classes_[_neighbour_vote(labels[:, :k], distances[:, :k], weights,
                                                             len(knn.classes_))]
                    scores[c] += np.mean(predicted == y[test]) / folds
            best = dict(zip(("n_neighbors", "weights"), candidates[int(np.argmax(scores))]))
        # the standardised windows as float32 (the training tensors' precision), held as float64 so the float64
        # queries take scikit-learn's chunked distance kernel instead of a conversion of every window per call
        scaler = StandardScaler().fit(X)
        knn = KNeighborsClassifier(**best).fit(scaler.transform(X).astype(np.float64), y)
        self.model_ = Pipeline([("standardscaler", scaler), ("kneighborsclassifier", knn)])
        self.best_params_ = best

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        proba = np.zeros((len(X), len(self.classes_)))
        proba[:, self.model_.classes_] = self.model_.predict_proba(X.astype(np.float64))
        return proba


def _neighbour_vote(labels: np.ndarray, distances: np.ndarray, weights: str, n_classes: int) -> np.ndarray:
    """The class index scikit-learn's KNeighborsClassifier predicts from given neighbours (ties: the lowest).

    One k-nearest query with the largest k then scores every (k, weights) of the grid search
    (GridSearchCV refits and queries once per candidate and fold): uniform votes count, distance
    votes weigh 1 / d, and a neighbour at distance 0 takes all the weight.
    """
    if weights == "uniform":
        votes = np.ones(labels.shape)
    else:
        with np.errstate(divide="ignore"):
            votes = 1.0 / distances
        exact = np.isinf(votes)
        rows = exact.any(axis=1)
        votes[rows] = exact[rows]
    tally = np.zeros((len(labels), n_classes))
    for column in range(labels.shape[1]):
        tally[np.arange(len(labels)), labels[:, column]] += votes[:, column]
    return np.argmax(tally, axis=1)


class MiniRocketDetector(WindowedDetector):
    """MiniRocket (Dempster et al. 2021; aeon) on the raw 4n-channel windows: the peer baseline.

    Parameters
    ----------
    n_kernels : int
        Convolution kernels (aeon default 10,000; 2,000 fits about 3x faster: most of the fit is the ridge
        classifier on the features).
    """

    representation = "raw"
    _tags = {"model_format": "skops", "cost": 100.0}  # the fitted aeon estimator, kept with skops
    _constraints = {"n_kernels": number(84, 10**5, integer=True)}  # MiniRocket's 84 kernels at least once
    #: aeon checks and converts its input per call (about a sixth of hop-1 scoring at 256 windows per call);
    #: every window is transformed on its own and classified by the ridge's argmax (tests: the same decisions)
    _batch = 1024

    def __init__(self, *, hop: int = 1, vote: int = 3, contact_threshold: float | None = None,
                 binary: bool | None = None, label_mode: str = "paper",
                 tau_ext_source: str | ResidualEstimator = "robot", static_level: str = "none",
                 standardize: bool = False, n_kernels: int = 2000, seed: int = 0):
        self.hop = hop
        self.vote = vote
        self.contact_threshold = contact_threshold
        self.binary = binary
        self.label_mode = label_mode
        self.tau_ext_source = tau_ext_source
        self.static_level = static_level
        self.standardize = standardize
        self.n_kernels = n_kernels
        self.seed = seed

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"n_kernels": 200, "hop": 2}

    def _represent(self, batch: np.ndarray) -> np.ndarray:
        return batch.astype(np.float32)  # (W, 4n channels, 28 time): aeon's (n_cases, n_channels, n_timepoints)

    def _train(self, X, y, groups) -> None:
        from aeon.classification.convolution_based import MiniRocketClassifier

        self.model_ = MiniRocketClassifier(n_kernels=self.n_kernels, random_state=self.seed, n_jobs=1)
        self.model_.fit(X.astype(np.float64), y)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.model_.predict_proba(X.astype(np.float64))
