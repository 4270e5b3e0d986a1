"""`NetworkDetector`: one of the paper's networks (torch) as a window classifier.

Training is `learned.training.train_network`; the fast paths of a trained network (a
hop-1 sliding pass over a recording, a stream one slice at a time, the compiled LSTM
cell) are those its module declares (`learned.streaming`). Network scores are computed
in float32: streaming (batch 1) and batch scoring agree to about 1e-6 in probability.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contactbench.data.errors import DetectorError
from contactbench.data.params import BOOLEAN, number, one_of
from contactbench.data.recording import RecordingMeta
from contactbench.learned.models import ARCHITECTURES
from contactbench.learned.streaming import slides, sliding_probas, window_stream
from contactbench.learned.training import MIN_RECORDINGS_FOR_VALIDATION, SPLITS
from contactbench.learned.windowed import BATCH, WindowedDetector
from contactbench.observers.residuals import ResidualEstimator

#: How `NetworkDetector`'s link twin trains (``link_training``): for the body, or as the classifier.
LINK_TRAININGS = ("body", "twin")


def body_strata(y: np.ndarray, groups: np.ndarray) -> dict[str, int] | None:
    """Each recording's most touched body (index into the link classes) for the link twin's validation split,
    or None where some body is touched in fewer than `MIN_RECORDINGS_FOR_VALIDATION` recordings (none held out).

    ``y`` are the touched windows' body indices, ``groups`` their recordings. With a body in few recordings,
    holding any of them out leaves it few or no training touches, and the validation loss then rises from the
    first epoch on (ten real trials: the only link-4 trial is held out in 8 of 10 leave-one-out folds).
    """
    names = np.unique(groups)
    counts = np.zeros(int(y.max()) + 1, np.int64)
    for name in names:
        counts[np.unique(y[groups == name])] += 1
    if counts.min() < MIN_RECORDINGS_FOR_VALIDATION:
        return None
    return {str(name): int(np.bincount(y[groups == name]).argmax()) for name in names}


class NetworkDetector(WindowedDetector):
    """One of the paper's networks (`learned.models.ARCHITECTURES`), trained with `train_network`.

    Parameters
    ----------
    network : str
        Architecture name, e.g. ``"stft2dcnn"``, ``"stt3dcnn"``, ``"lstm"``.
    max_epochs, patience, batch_size, learning_rate, validation_fraction
        Training settings (defaults: the paper's).
    validation : {"recordings", "stratified"}
        Which whole recordings validate early stopping: a seeded random share, or the
        same share of each gesture's recordings (at least one each where a gesture has
        two or more), so that no gesture is validated on alone or never.
    class_weight : {None, "balanced"}
        None as the paper (plain cross-entropy); "balanced" weighs each class by the inverse of
        its share of training windows, for the gesture head and (with ``isolate``) the link head.
    threads : int
        torch threads for training and inference.
    precision : {"float32", "bfloat16", "auto"}
        Training arithmetic: float32 as the paper, or mixed precision (bfloat16 autocast,
        float32 weights and validation; `learned.training`), about 2x faster per step for
        the 4+7 networks on a CPU with AMX and no faster for the small ones; ``"auto"``:
        bfloat16 where the CPU runs it natively. Inference is float32 either way; the
        precision used is ``training_summary_["precision"]``.
    isolate : bool
        Also name the touched body: a twin of the network (same architecture, one class
        per body seen in training) trained on the same windows of contact, labelled by
        the body touched at their newest sample (``link_network_``, ``link_classes_``).
    link_training : {"body", "twin"}
        How that twin trains. ``"body"`` (default): on its own windows, each recording's static
        level removed (`WindowedDetector._link_level`), with balanced class weights, and early
        stopping validated on whole recordings only where every body it names is touched in
        `MIN_RECORDINGS_FOR_VALIDATION` training recordings or more (drawn per body, each
        recording by its most touched body); otherwise it trains all ``max_epochs`` and keeps
        the last weights, as a network with too few recordings to hold any out. ``"twin"``: as
        the classifier, on its windows, with its ``class_weight`` and validation recordings
        (models kept before this option), whose held-out recordings can take every touch of a
        body out of training and then stop it at its first epoch.
    split : {"recording", "leaky-random-windows"}
        How the training windows are split. ``"recording"`` (default): whole recordings
        validate early stopping. ``"leaky-random-windows"``: the paper code's offline split
        (`learned.training.split_random_windows`: windows shuffled across recordings with
        seed 42, 64 / 16 / 20 % train / validation / test), LEAKY because overlapping windows
        of one recording sit on every side; only for reproducing the paper's offline figures.
        The network then trains on 64 % of the windows, and its predictions on the held-out
        20 % are kept in ``leaky_test_windows_``.

    Attributes
    ----------
    network_ : torch.nn.Module
    training_report_ : learned.training.TrainingReport
    leaky_test_windows_ : dict of arrays
        Only with the leaky split: ``labels`` (true class), ``predicted`` (argmax class) and
        ``recordings`` (name) of each held-out window (step `TRAIN_HOP`, the paper's labels).
    """

    _tags = {"model_format": "torch"}  # kept as a weights-only checkpoint (`learned.checkpoint`)

    _constraints = {
        "network": one_of(*ARCHITECTURES), "max_epochs": number(1, 10**5, integer=True),
        "patience": number(1, 10**5, integer=True),
        "batch_size": number(1, 2**16, integer=True), "learning_rate": number(0.0, 10.0, open_low=True),
        "validation_fraction": number(0.0, 1.0, open_high=True), "validation": one_of("recordings", "stratified"),
        "class_weight": one_of(None, "balanced"), "threads": number(1, 1024, integer=True), "isolate": BOOLEAN,
        "precision": one_of("float32", "bfloat16", "auto"), "split": one_of(*SPLITS),
        "link_training": one_of(*LINK_TRAININGS),
    }

    def __init__(
        self, *, network: str = "stft2dcnn", hop: int = 1, vote: int = 3, contact_threshold: float | None = None,
        binary: bool | None = None,
        label_mode: str = "paper", tau_ext_source: str | ResidualEstimator = "robot", static_level: str = "none",
        standardize: bool = False, max_epochs: int = 150, patience: int = 10, batch_size: int = 64,
        learning_rate: float = 1e-3, validation_fraction: float = 0.2, validation: str = "recordings",
        class_weight: str | None = None, threads: int = 1, precision: str = "float32", isolate: bool = False,
        split: str = "recording", link_training: str = "body", seed: int = 0,
    ):
        self.network = network
        self.hop = hop
        self.vote = vote
        self.contact_threshold = contact_threshold
        self.binary = binary
        self.label_mode = label_mode
        self.tau_ext_source = tau_ext_source
        self.static_level = static_level
        self.standardize = standardize
        self.max_epochs = max_epochs
        self.patience = patience
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.validation_fraction = validation_fraction
        self.validation = validation
        self.class_weight = class_weight
        self.threads = threads
        self.precision = precision
        self.isolate = isolate
        self.split = split
        self.link_training = link_training
        self.seed = seed

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"max_epochs": 4, "hop": 2}

    def expected_cost(self) -> float:
        """The architecture's ten-epoch job seconds (`models.TEN_EPOCH_SECONDS`) scaled to ``max_epochs``."""
        from contactbench.learned.models import TEN_EPOCH_SECONDS

        return TEN_EPOCH_SECONDS.get(self.network, 10.0) * self.max_epochs / 10

    @property
    def representation(self) -> str:  # type: ignore[override]
        if self.network not in ARCHITECTURES:
            raise DetectorError(f"unknown network {self.network!r} (known: {', '.join(ARCHITECTURES)})")
        return ARCHITECTURES[self.network].representation

    def _fresh_network(self, n_classes: int, seed: int):
        """An untrained network of this architecture (torch threads and seed set) and its training settings."""
        import torch

        from contactbench.learned.models import build_network
        from contactbench.learned.training import TrainingConfig, resolve_precision

        torch.set_num_threads(self.threads)
        torch.manual_seed(seed)
        config = TrainingConfig(learning_rate=self.learning_rate, batch_size=self.batch_size,
                                max_epochs=self.max_epochs, patience=self.patience,
                                validation_fraction=self.validation_fraction, seed=self.seed,
                                precision=resolve_precision(self.precision), split=self.split)
        self.training_summary_["precision"] = config.precision
        self.training_summary_["split"] = config.split
        return build_network(self.network, n_classes, self.n_joints_), config

    def _train(self, X, y, groups) -> None:
        from contactbench.learned.training import balanced_weights, train_network

        self.network_, config = self._fresh_network(len(self.classes_), self.seed)
        weights = balanced_weights(y, len(self.classes_)) if self.class_weight == "balanced" else None
        strata = self._strata if self.validation == "stratified" else None
        self.training_report_ = train_network(self.network_, X, y, groups, config, class_weights=weights,
                                              strata=strata)
        self.__dict__.pop("leaky_test_windows_", None)
        test = self.training_report_.held_out_test
        if test is not None:
            predicted = np.concatenate([self._labels(self._predict_proba(X[test[begin:begin + BATCH]]))
                                        for begin in range(0, test.size, BATCH)])
            self.leaky_test_windows_ = {"labels": self.classes_[y[test]], "predicted": predicted,
                                        "recordings": groups[test]}

    @property
    def validation_recordings(self) -> tuple[str, ...]:
        """The training recordings held out for early stopping (none when too few to hold any out)."""
        report = getattr(self, "training_report_", None)
        return tuple(report.validation_recordings) if report is not None else ()

    def _train_links(self, X, y, groups) -> None:
        from contactbench.learned.training import balanced_weights, train_network

        self.link_network_, config = self._fresh_network(len(self.link_classes_), self.seed + 1)
        if self.link_training == "twin":
            weights = balanced_weights(y, len(self.link_classes_)) if self.class_weight == "balanced" else None
            self.link_training_report_ = train_network(self.link_network_, X, y, groups, config,
                                                       class_weights=weights)
            return
        strata = body_strata(y, groups)
        self.link_training_report_ = train_network(
            self.link_network_, X, y, groups, config, class_weights=balanced_weights(y, len(self.link_classes_)),
            strata=strata, validate=strata is not None)

    @staticmethod
    def _softmax(network, X: np.ndarray, threads: int) -> np.ndarray:
        import torch

        torch.set_num_threads(threads)
        with torch.inference_mode():
            return torch.softmax(network(torch.from_numpy(np.ascontiguousarray(X))), dim=1).numpy()

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self._softmax(self.network_, X, self.threads)

    def _predict_link_proba(self, X: np.ndarray) -> np.ndarray:
        return self._softmax(self.link_network_, X, self.threads)

    # ----------------------------------------------------------- fast paths
    def _window_probas(self, matrix: np.ndarray, ends: np.ndarray,
                       link_matrix: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """At hop 1 a network whose windows share their slices runs once over the recording's whole time
        axis (`learned.streaming.sliding_probas`) instead of once per window."""
        if self._isolating or not slides(self.network_, self.representation, self.hop):
            return super()._window_probas(matrix, ends, link_matrix)
        return (sliding_probas(self.network_, self._represent, self.representation, matrix, ends, self.threads),
                np.full(ends.size, -1))

    def _reset(self, meta: RecordingMeta | None) -> None:
        super()._reset(meta)
        self._stream = window_stream(self.network_, self.representation, self.hop, self.threads)

    def _window_proba(self) -> np.ndarray:
        """The stream's fast path (`learned.streaming.window_stream`) where the network declares one."""
        if self._stream is None:
            return super()._window_proba()
        return self._stream.proba(self._buffer, self._represent)
