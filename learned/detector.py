"""Learned detectors: a window classifier behind the streaming `Detector` contract.

`WindowedDetector` keeps a ring buffer of the newest 28 samples (4 n channels for
n joints, joint-major ``[e, de, tau_J, tau_ext]``), classifies a window every ``hop``
samples (1 as on the paper's robot, 14 for cheap offline scoring), and takes the
majority over the last ``vote`` window predictions (ties go to the newest; the
paper's deployed STFT code made this vote a no-op). Contact is "class is not NC";
the gesture is the class. With ``contact_threshold`` set, a window says contact when
its contact probability (1 - p(NC)) reaches the threshold (its class then the most
probable touch class) instead of by argmax; the vote follows either way
(`window_labels`, `vote_labels`, `WindowedDetector.contact_at_thresholds`). Decisions
hold between hops; before the first full window there is none.

Subclasses set the representation and implement ``_train`` / ``_predict_proba``:
`NetworkDetector` (the paper's CNNs and LSTM, torch), `KNNDetector` and
`MiniRocketDetector`.

Input conditioning (off by default: the paper's exact inputs): ``static_level``
removes each recording's static torque level causally (`StaticLevel`: the mean of
its contact-free start, or a slow tracker frozen during touches), ``standardize``
scales every channel by its mean and standard deviation on the training side
(``channel_mean_``, ``channel_scale_``).

Binary mode trains a 2-class contact detector; it is chosen automatically when
no training recording carries gesture labels (e.g. the real Franka trials).
Network scores are computed in float32: streaming (batch 1) and batch scoring
agree to about 1e-6 in probability.
"""

from __future__ import annotations

import itertools
from collections import deque
from typing import Any

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector
from contactbench.data.errors import DetectorError
from contactbench.data.params import BOOLEAN, OPTIONAL_BOOLEAN, SEED_MAX, number, one_of
from contactbench.data.recording import Recording, RecordingMeta, Sample, touched_bodies
from contactbench.learned.models import ARCHITECTURES
from contactbench.learned.training import SPLITS
from contactbench.representations.spectral import NPERSEG, REPRESENTATIONS
from contactbench.representations.windows import (
    LEVEL_MODES,
    TRAIN_HOP,
    WINDOW,
    StaticLevel,
    channel_matrix,
    window_ends,
    windows,
)

#: Windows per batch in `process`: small enough to stay in cache (big batches pay for page faults).
BATCH = 256
#: Windows per chunk of the hop-1 sliding pass of a convolutional network over a recording.
SLIDING_CHUNK = 2048
#: Axis of time in a ConvClassifier's activations per representation, for hop-1 streaming.
STREAMING_TIME_AXIS = {"stft": 4, "stt": 3, "rt": 2}


def _dominant_gesture(recording: Recording) -> int:
    labels = recording.gesture if recording.gesture is not None else recording.contact
    if labels is None:
        return 0
    touched = np.asarray(labels, dtype=np.int64)
    touched = touched[touched > 0]
    return int(np.bincount(touched).argmax()) if touched.size else 0


def window_labels(proba: np.ndarray, classes: np.ndarray, threshold: float | None) -> np.ndarray:
    """Each window's class before the vote: argmax (``threshold`` None, the paper), or by contact probability.

    With a threshold, a window is a touch when 1 - p(NC) >= ``threshold`` and takes the most
    probable touch class, else NC (0). ``proba`` is (windows, classes) over ``classes``.
    """
    if threshold is None:
        return classes[np.argmax(proba, axis=1)]
    touch = np.flatnonzero(classes != 0)
    no_contact = np.flatnonzero(classes == 0)
    score = 1.0 - (proba[:, no_contact[0]] if no_contact.size else 0.0)
    if touch.size == 0:
        return np.zeros(len(proba), classes.dtype)
    best = classes[touch][np.argmax(proba[:, touch], axis=1)]
    return np.where(score >= threshold, best, 0)


def vote_labels(labels: np.ndarray, size: int) -> np.ndarray:
    """`vote` at every position of a label sequence at once: the majority of the last ``size`` labels
    (fewer at the start), ties to the newest; equal to a ``deque(maxlen=size)`` fed label by label."""
    labels = np.asarray(labels, dtype=np.int64)
    n = labels.size
    if size <= 1 or n == 0:
        return labels.copy()
    lagged = np.full((size, n), -1, np.int64)  # row j: the label j windows back (-1: none yet)
    for j in range(min(size, n)):
        lagged[j, j:] = labels[:n - j]
    counts = (lagged[:, None, :] == lagged[None, :, :]).sum(axis=1)
    counts[lagged < 0] = -1
    newest_best = np.argmax(counts == counts.max(axis=0), axis=0)  # the first (newest) lag with the top count
    return lagged[newest_best, np.arange(n)]


def vote(history: list[int]) -> int:
    """Majority class of the last predictions; ties go to the newest."""
    counts: dict[int, int] = {}
    for label in history:
        counts[label] = counts.get(label, 0) + 1
    best = max(counts.values())
    for label in reversed(history):
        if counts[label] == best:
            return label
    raise ValueError("empty history")


class WindowedDetector(Detector):
    """Base of the window classifiers (see module docstring).

    Parameters
    ----------
    hop : int
        Samples between decisions (1 as on the paper's robot).
    vote : int
        Window predictions in the majority vote (1 = none).
    contact_threshold : float, optional
        Contact probability (1 - p(NC), in (0, 1]) at or above which a window says contact;
        None: argmax over the classes (the paper). It only changes decisions, so
        `with_contact_threshold` sets it on a fitted detector (a run chooses it on the
        training side to ``--target-far``).
    binary : bool, optional
        Train a 2-class contact detector; None: when no training recording has gesture labels.
    label_mode : {"paper", "causal"}
        Window labels: the paper's first touched sample of the window, or its newest sample.
    tau_ext_source : {"robot", "momentum"}
        The tau_ext channel: the robot's own, or a momentum-observer residual (the hybrid).
    static_level : {"none", "start", "tracker"}
        Causal removal of each recording's static torque level (`StaticLevel`); "none" as the paper.
    standardize : bool
        Scale every channel by its mean and standard deviation on the training side.
    seed : int
        Seeds weights, shuffling and validation split.
    """

    # Song et al. 2025 record at 200 Hz: a 28-sample window is 140 ms, the STFT assumes fs = 200
    _tags = {"requires_fit": True, "classifies_gestures": True, "window": WINDOW, "hop": 1, "family": "learned",
             "score_atol": 1e-5, "sample_rate": 200.0}
    representation: str = "flat"
    _constraints = {
        "hop": number(1, 1000, integer=True), "vote": number(1, 1000, integer=True), "binary": OPTIONAL_BOOLEAN,
        "contact_threshold": number(0.0, 1.0, open_low=True, none=True),
        "label_mode": one_of("paper", "causal"), "tau_ext_source": one_of("robot", "momentum"),
        "static_level": one_of(*LEVEL_MODES), "standardize": BOOLEAN, "seed": number(0, SEED_MAX, integer=True),
    }

    # ------------------------------------------------------------ channels
    @staticmethod
    def _observer():
        from contactbench.observers.residuals import MomentumObserver

        return MomentumObserver(gain=25.0)

    def _level(self, n_channels: int) -> StaticLevel:
        return StaticLevel(self.static_level, n_channels, 1.0 / self.get_tag("sample_rate"))

    def _raw_channels(self, recording: Recording) -> np.ndarray:
        """The joint-major channel matrix with the static level removed (not yet standardised)."""
        fitted = getattr(self, "n_joints_", None)
        if fitted is not None and recording.n_joints != fitted:
            raise DetectorError(
                f"recording {recording.name!r}: {recording.n_joints} joints, "
                f"{type(self).__name__} was trained on {fitted}"
            )
        if self.tau_ext_source == "robot":
            matrix = channel_matrix(recording)
        elif self.tau_ext_source == "momentum":
            from contactbench.data.robot import RobotModel

            model = RobotModel.for_recording(recording.meta)
            matrix = channel_matrix(recording, tau_ext=self._observer().run(model, recording))
        else:
            raise DetectorError(f"tau_ext_source must be 'robot' or 'momentum', got {self.tau_ext_source!r}")
        return self._level(matrix.shape[1]).run(matrix)

    def _standardized(self, matrix: np.ndarray) -> np.ndarray:
        if not self.standardize:
            return matrix
        return (matrix - self.channel_mean_) / self.channel_scale_

    def _channels(self, recording: Recording) -> np.ndarray:
        """The conditioned (N, 4 n) channel matrix the representation is computed from."""
        return self._standardized(self._raw_channels(recording))

    def _represent(self, batch: np.ndarray) -> np.ndarray:
        return REPRESENTATIONS[self.representation](batch).astype(np.float32)

    # ------------------------------------------------------------- fitting
    def _fit(self, recordings: list[Recording]) -> None:
        from contactbench.learned.training import windows_and_labels

        if self.hop < 1 or self.vote < 1:
            raise DetectorError("hop and vote must be >= 1")
        joints = sorted({r.n_joints for r in recordings})
        if len(joints) > 1:
            raise DetectorError(f"{type(self).__name__}: training recordings mix robots of {joints} joints")
        self.n_joints_ = joints[0]
        binary = self.binary if self.binary is not None else not any(r.has_gestures for r in recordings)
        self.binary_ = bool(binary)
        raw = {r.name: self._raw_channels(r) for r in recordings}
        if self.standardize:
            stacked = np.concatenate(list(raw.values()))
            self.channel_mean_ = stacked.mean(axis=0)
            spread = stacked.std(axis=0)
            self.channel_scale_ = np.where(spread > 1e-9, spread, 1.0)
        X, y, groups = windows_and_labels(
            recordings, self._represent, hop=TRAIN_HOP, label_mode=self.label_mode, binary=self.binary_,
            channels=lambda r: self._standardized(raw[r.name]),
            # shared by every detector of this transform
            name=f"{type(self)._represent.__qualname__}/{self.representation}",
        )
        #: each recording's gesture (its most frequent touch class; 0 without touches), for stratified validation
        self._strata = {r.name: _dominant_gesture(r) for r in recordings}
        self.classes_ = np.unique(y)
        if self.classes_.size < 2:
            raise DetectorError(f"{type(self).__name__}: training windows hold a single class ({self.classes_})")
        index = np.searchsorted(self.classes_, y)
        self.training_summary_ = {
            "recordings": [r.name for r in recordings], "windows": int(len(y)),
            "class_counts": {int(c): int((y == c).sum()) for c in self.classes_}, "binary": self.binary_,
        }
        self._train(X, index, groups)
        self.__dict__.pop("link_classes_", None)
        if getattr(self, "isolate", False):
            self._fit_links(recordings, X, groups)

    def _fit_links(self, recordings: list[Recording], X: np.ndarray, groups: np.ndarray) -> None:
        """The link classifier: the same windows, labelled by the touched body at their newest sample."""
        links = []
        for recording in recordings:
            ends = window_ends(recording.n_samples, TRAIN_HOP)
            if ends.size == 0:
                continue
            bodies = touched_bodies(recording)
            links.append(np.zeros(ends.size, np.int64) if bodies is None else bodies[0][ends].astype(np.int64))
        links = np.concatenate(links)
        touched = links > 0
        classes = np.unique(links[touched])
        if classes.size < 2:
            raise DetectorError(f"{type(self).__name__}: isolate=True needs touches on two bodies or more in the "
                                f"training recordings (simulator truth, or real trials that name their link), "
                                f"found {classes.tolist()}")
        self.link_classes_ = classes
        self._train_links(X[touched], np.searchsorted(classes, links[touched]), groups[touched])

    def _train_links(self, X: np.ndarray, y: np.ndarray, groups: np.ndarray) -> None:
        raise DetectorError(f"{type(self).__name__} cannot isolate contacts")

    def _train(self, X: np.ndarray, y: np.ndarray, groups: np.ndarray) -> None:
        raise NotImplementedError

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _labels(self, proba: np.ndarray) -> np.ndarray:
        return window_labels(proba, self.classes_, self.contact_threshold)

    def with_contact_threshold(self, threshold: float | None) -> WindowedDetector:
        """Set ``contact_threshold`` keeping the fitted state (it only changes decisions); returns self."""
        problem = WindowedDetector._constraints["contact_threshold"](threshold)
        if problem:
            raise DetectorError(f"contact_threshold {problem}")
        self.contact_threshold = None if threshold is None else float(threshold)
        return self

    @property
    def validation_recordings(self) -> tuple[str, ...]:
        """Training recordings held out of the weights (early stopping only); none for this kind."""
        return ()

    def window_probabilities(self, recording: Recording) -> tuple[np.ndarray, np.ndarray]:
        """The window ends (sample indices) of a recording at ``hop`` and their class probabilities."""
        self.reset(recording.meta)
        ends = window_ends(recording.n_samples, self.hop)
        if ends.size == 0:
            return ends, np.zeros((0, len(self.classes_)))
        return ends, self._window_probas(self._channels(recording), ends)[0]

    def contact_at_thresholds(self, recording: Recording, thresholds,
                              windows: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-sample contact at every contact-probability threshold, and the contact score.

        The windows are classified once (or come as ``windows``, `window_probabilities`'s
        result); each threshold gives `window_labels`, then the ``vote``, exactly as
        `process` decides with ``contact_threshold`` set to it.

        Returns
        -------
        contact : ndarray of bool, shape (len(thresholds), N)
        score : ndarray, shape (N,)
            The decisions' contact score (1 - p(NC), held between hops; 0 before the first window).
        """
        ends, proba = self.window_probabilities(recording) if windows is None else windows
        thresholds = np.asarray(thresholds, dtype=float).ravel()
        contact = np.zeros((thresholds.size, recording.n_samples), bool)
        score = np.zeros(recording.n_samples)
        if ends.size == 0:
            return contact, score
        holder, held = _holding(ends, recording.n_samples)
        score[held] = self._contact_score(proba)[holder]
        for row, threshold in enumerate(thresholds):
            voted = vote_labels(window_labels(proba, self.classes_, float(threshold)), self.vote)
            contact[row, held] = voted[holder] != 0
        return contact, score

    def _contact_score(self, proba: np.ndarray) -> np.ndarray:
        no_contact = np.flatnonzero(self.classes_ == 0)
        return 1.0 - (proba[:, no_contact[0]] if no_contact.size else 0.0)

    def _decision(self, t: float, label: int, score: float, link: int = -1) -> Decision:
        gesture = -1 if self.binary_ else int(label)
        return Decision(t=t, contact=bool(label != 0), gesture=gesture, score=float(score),
                        link=int(link) if label != 0 else -1)

    # ----------------------------------------------------------- isolation
    @property
    def _isolating(self) -> bool:
        return hasattr(self, "link_classes_")

    def _links(self, represented: np.ndarray) -> np.ndarray:
        """The body the link classifier names for each represented window."""
        return self.link_classes_[np.argmax(self._predict_link_proba(represented), axis=1)]

    def _predict_link_proba(self, X: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # ----------------------------------------------------------- streaming
    def _reset(self, meta: RecordingMeta | None) -> None:
        self._buffer: deque[np.ndarray] = deque(maxlen=WINDOW)
        self._history: deque[int] = deque(maxlen=self.vote)
        self._seen = 0
        self._streamer = None
        self._stream_level = None
        self._stream_observer = None
        if self.tau_ext_source == "momentum":
            if meta is None:
                raise DetectorError("the hybrid representation needs the recording's metadata")
            from contactbench.data.robot import RobotModel

            self._stream_model = RobotModel.for_recording(meta)
            self._stream_observer = self._observer()

    def _update(self, sample: Sample) -> Decision | None:
        if sample.q_d is None or sample.dq_d is None:
            raise DetectorError("learned detectors need the desired signals (q_d, dq_d) for e/de")
        external = sample.tau_ext
        if self._stream_observer is not None:
            if self._seen == 0:
                external = self._stream_observer.reset(self._stream_model, sample.t, sample.q, sample.dq, sample.tau_J)
            else:
                external = self._stream_observer.update(sample.t, sample.q, sample.dq, sample.tau_J)
        if external is None:
            raise DetectorError("sample has no tau_ext")
        row = np.stack([sample.q_d - sample.q, sample.dq_d - sample.dq, sample.tau_J, external], axis=1).ravel()
        if self._stream_level is None:
            self._stream_level = self._level(row.size)
        self._buffer.append(self._standardized(self._stream_level.update(row)))
        self._seen += 1
        k = self._seen - 1
        if k < WINDOW - 1 or (k - (WINDOW - 1)) % self.hop:
            return None
        if self._seen == 1 and sample.q.size != self.n_joints_:
            raise DetectorError(
                f"sample has {sample.q.size} joints, {type(self).__name__} was trained on {self.n_joints_}")
        proba = self._window_proba()
        label = int(self._labels(proba)[0])
        self._history.append(label)
        voted = vote(list(self._history))
        link = int(self._links(self._window())[0]) if self._isolating and voted != 0 else -1
        return self._decision(sample.t, voted, float(self._contact_score(proba)[0]), link)

    def _window_probas(self, matrix: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Class probabilities (windows, classes) and named bodies (-1: none) of the windows ending at ``ends``."""
        probas, links = [], []
        for begin in range(0, ends.size, BATCH):
            represented = self._represent(windows(matrix, ends[begin:begin + BATCH]))
            probas.append(self._predict_proba(represented))
            links.append(self._links(represented) if self._isolating else np.full(len(represented), -1))
        return np.concatenate(probas), np.concatenate(links)

    def _window(self) -> np.ndarray:
        """The latest window of the stream, represented: (1, ...)."""
        return self._represent(np.array(self._buffer).T[None])

    def _window_proba(self) -> np.ndarray:
        """Class probabilities (1, classes) of the latest window of the stream."""
        return self._predict_proba(self._window())

    # --------------------------------------------------------------- batch
    def _process(self, recording: Recording) -> Decisions:
        out = Decisions.empty(recording.n_samples)
        ends = window_ends(recording.n_samples, self.hop)
        if ends.size == 0:
            return out
        matrix = self._channels(recording)
        proba, link_of = self._window_probas(matrix, ends)
        voted = vote_labels(self._labels(proba), self.vote)
        touch = voted != 0
        holder, held = _holding(ends, recording.n_samples)
        out.contact[held] = touch[holder]
        out.gesture[held] = -1 if self.binary_ else voted[holder]
        out.score[held] = self._contact_score(proba)[holder]
        out.link[held] = np.where(touch, link_of, -1)[holder]
        return out


def _holding(ends: np.ndarray, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Which window's decision holds at each sample (decisions hold between hops) and which samples have one."""
    holder = np.searchsorted(ends, np.arange(n_samples), side="right") - 1
    held = holder >= 0
    return holder[held], held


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
        None as the paper (plain cross-entropy).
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

    _constraints = {
        "network": one_of(*ARCHITECTURES), "max_epochs": number(1, 10**5, integer=True),
        "patience": number(1, 10**5, integer=True),
        "batch_size": number(1, 2**16, integer=True), "learning_rate": number(0.0, 10.0, open_low=True),
        "validation_fraction": number(0.0, 1.0, open_high=True), "validation": one_of("recordings", "stratified"),
        "class_weight": one_of(None, "balanced"), "threads": number(1, 1024, integer=True), "isolate": BOOLEAN,
        "precision": one_of("float32", "bfloat16", "auto"), "split": one_of(*SPLITS),
    }

    def __init__(
        self, *, network: str = "stft2dcnn", hop: int = 1, vote: int = 3, contact_threshold: float | None = None,
        binary: bool | None = None,
        label_mode: str = "paper", tau_ext_source: str = "robot", static_level: str = "none",
        standardize: bool = False, max_epochs: int = 150, patience: int = 10, batch_size: int = 64,
        learning_rate: float = 1e-3, validation_fraction: float = 0.2, validation: str = "recordings",
        class_weight: str | None = None, threads: int = 1, precision: str = "float32", isolate: bool = False,
        split: str = "recording", seed: int = 0,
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
        self.seed = seed

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"max_epochs": 4, "hop": 2}

    @property
    def representation(self) -> str:  # type: ignore[override]
        from contactbench.learned.models import ARCHITECTURES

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
        from contactbench.learned.training import train_network

        self.link_network_, config = self._fresh_network(len(self.link_classes_), self.seed + 1)
        self.link_training_report_ = train_network(self.link_network_, X, y, groups, config)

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

    def _window_probas(self, matrix: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """At hop 1 a convolutional network runs once over the recording's whole time axis, chunk by chunk
        (`learned.networks.ConvClassifier.sliding_logits`), instead of once per window."""
        if self.hop != 1 or self.representation not in STREAMING_TIME_AXIS or self._isolating:
            return super()._window_probas(matrix, ends)
        import torch

        torch.set_num_threads(self.threads)
        axis = STREAMING_TIME_AXIS[self.representation]
        probas = []
        for begin in range(0, ends.size, SLIDING_CHUNK):
            count = min(SLIDING_CHUNK, ends.size - begin)
            first = int(ends[begin]) - (WINDOW - 1)
            span = matrix[first:first + count + WINDOW - 1].T[None]  # (1, channels, samples of `count` windows)
            if self.network_.hankel:
                sequence, frames = span, WINDOW  # the Hankel path reads raw samples
            else:
                sequence = self._represent(span)
                frames = sequence.shape[axis - 1] - count + 1  # time slices per window
            logits = self.network_.sliding_logits(torch.from_numpy(np.ascontiguousarray(sequence, dtype=np.float32)),
                                                  axis, frames)
            probas.append(torch.softmax(logits, dim=1).numpy())
        return np.concatenate(probas), np.full(ends.size, -1)

    def _window_proba(self) -> np.ndarray:
        """At hop 1 a convolutional network streams (`learned.networks.StreamingConv`): each window
        after the first costs one new slice per layer instead of the whole window. The LSTM runs one
        window through a compiled cell (`learned.kernels.lstm_logits`) instead of a torch call."""
        if self.representation == "lstm":
            return self._lstm_window_proba()
        if self.hop != 1 or self.representation not in STREAMING_TIME_AXIS:
            return super()._window_proba()
        import torch

        from contactbench.learned.networks import StreamingConv
        from contactbench.representations.spectral import newest_slice

        if self._streamer is None:
            torch.set_num_threads(self.threads)
            self._streamer = StreamingConv(self.network_, STREAMING_TIME_AXIS[self.representation])
            logits = self._streamer.start(torch.from_numpy(self._window()))
        else:
            recent = np.array(list(itertools.islice(self._buffer, WINDOW - NPERSEG, WINDOW))).T  # (channels, 16)
            column = newest_slice(self.representation, recent).astype(np.float32)[None]
            logits = self._streamer.push(torch.from_numpy(column))
        return torch.softmax(logits, dim=1).numpy()

    def _lstm_window_proba(self) -> np.ndarray:
        from contactbench.learned.kernels import lstm_logits

        if self._streamer is None:  # the weights in float64, once per stream
            lstm, fc = self.network_.lstm, self.network_.fc
            state = {k: v.detach().double().numpy() for k, v in lstm.state_dict().items()}
            self._streamer = (state["weight_ih_l0"], state["weight_hh_l0"], state["bias_ih_l0"] + state["bias_hh_l0"],
                              fc.weight.detach().double().numpy(), fc.bias.detach().double().numpy())
        logits = np.empty(len(self.classes_))
        lstm_logits(self._window()[0].astype(np.float64), *self._streamer, logits)
        shifted = np.exp(logits - logits.max())
        return (shifted / shifted.sum())[None]


class KNNDetector(WindowedDetector):
    """k-nearest neighbours on flattened, standardised windows (the paper's KNN).

    k in 1..20 and the weighting are chosen by 5-fold grid search on the training
    windows, folds grouped by recording (the paper's random folds leak overlapping
    windows).
    """

    representation = "flat"
    _constraints = {"max_k": number(1, 1000, integer=True)}

    def __init__(self, *, hop: int = 1, vote: int = 3, contact_threshold: float | None = None,
                 binary: bool | None = None, label_mode: str = "paper",
                 tau_ext_source: str = "robot", static_level: str = "none", standardize: bool = False,
                 max_k: int = 20, seed: int = 0):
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
        from sklearn.pipeline import make_pipeline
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
        self.model_ = make_pipeline(StandardScaler(), KNeighborsClassifier(**best)).fit(X, y)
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
        Convolution kernels (aeon default 10,000; 2,000 fits about 3x faster).
        Most of the fit is the ridge classifier on the features.
    """

    representation = "raw"
    _constraints = {"n_kernels": number(84, 10**5, integer=True)}  # MiniRocket's 84 kernels at least once

    def __init__(self, *, hop: int = 1, vote: int = 3, contact_threshold: float | None = None,
                 binary: bool | None = None, label_mode: str = "paper",
                 tau_ext_source: str = "robot", static_level: str = "none", standardize: bool = False,
                 n_kernels: int = 2000, seed: int = 0):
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
