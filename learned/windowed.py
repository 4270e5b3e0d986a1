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
`learned.network_detector.NetworkDetector` (the paper's CNNs and LSTM, torch; its fast
paths in `learned.streaming`), and the classical baselines of `learned.classical`
(`KNNDetector`, `MiniRocketDetector`).

Input conditioning (off by default: the paper's exact inputs): ``tau_ext_source``
replaces the robot's tau_ext channel by a residual estimator's estimate (a nested
part, e.g. ``MomentumObserver(gain=25.0)``: the hybrid, whose ``tau_ext_source__gain``
`set_params` reaches), ``static_level`` removes each recording's static torque level
causally (`StaticLevel`: the mean of its contact-free start, or a slow tracker frozen
during touches), ``standardize`` scales every channel by its mean and standard
deviation on the training side (``channel_mean_``, ``channel_scale_``).

Isolation (``isolate`` on the network detector): a twin network names the touched body of
each window. With ``link_training="body"`` it reads its own windows, each recording's static
level removed (``static_level``, or ``"start"`` where that is ``"none"``; never standardised),
because a static level (the pose's gravity torque in tau_J, the sensor's offsets in tau_ext)
differs between recordings by more than a touch's torque on the outer joints, and a network
given it names the recording instead of the body (`_link_level`).

Binary mode trains a 2-class contact detector; it is chosen automatically when
no training recording carries gesture labels (e.g. the real Franka trials).
"""

from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Iterator
from typing import Any

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector
from contactbench.data.errors import DetectorError
from contactbench.data.params import BOOLEAN, OPTIONAL_BOOLEAN, SEED, number, one_of
from contactbench.data.recording import Recording, RecordingMeta, Sample, touched_bodies
from contactbench.observers.residuals import ResidualEstimator
from contactbench.representations.spectral import REPRESENTATIONS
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


def residual_source(value: Any) -> str | None:
    """The constraint of ``tau_ext_source``: ``"robot"``, or a residual estimator with one output per joint."""
    if isinstance(value, str) and value == "robot":
        return None
    if isinstance(value, ResidualEstimator):
        if value.channels is not None:
            return f"must give one residual per joint, {type(value).__name__} gives {value.channels}"
        return None
    return "must be 'robot' or a residual estimator such as MomentumObserver(gain=25.0) (preset: stft2dcnn-momentum)"


residual_source.allowed = "'robot' or a ResidualEstimator, e.g. MomentumObserver(gain=25.0)"  # type: ignore[attr-defined]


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
    tau_ext_source : "robot" or ResidualEstimator
        The tau_ext channel: the robot's own, or a residual estimator's estimate on the recording's
        nominal model (the hybrid: ``MomentumObserver(gain=25.0)``; its parameters as ``tau_ext_source__gain``).
    static_level : {"none", "start", "tracker"}
        Causal removal of each recording's static torque level (`StaticLevel`); "none" as the paper.
    standardize : bool
        Scale every channel by its mean and standard deviation on the training side.
    seed : int
        Seeds weights, shuffling and validation split.
    """

    # Song et al. 2025 record at 200 Hz: a 28-sample window is 140 ms, the STFT assumes fs = 200
    _tags = {"requires_fit": True, "classifies_gestures": True, "window": WINDOW, "hop": 1, "family": "learned",
             "score_atol": 1e-5, "sample_rate": 200.0, "sweeps_contact_threshold": True, "cost": 10.0}
    representation: str = "flat"
    #: windows per `_predict_proba` call in `process` (`BATCH`; more where a library's fixed cost per call dominates)
    _batch = BATCH
    # the parameters above, which every subclass's __init__ takes and stores
    hop: int
    vote: int
    contact_threshold: float | None
    binary: bool | None
    label_mode: str
    tau_ext_source: str | ResidualEstimator
    static_level: str
    standardize: bool
    seed: int
    #: Also name the touched body (a parameter of the network detector; the classical baselines cannot).
    isolate: bool = False
    #: How the link twin is trained (`LINK_TRAININGS`; a parameter of the network detector).
    link_training: str = "twin"
    #: Inside `windows_kept`: each recording's windows, classified (recording id, hop, batch) -> (recording, result)
    _window_memo: dict[tuple[int, int, int], tuple[Recording, tuple[np.ndarray, np.ndarray, np.ndarray]]] | None = None
    _constraints = {
        "hop": number(1, 1000, integer=True), "vote": number(1, 1000, integer=True), "binary": OPTIONAL_BOOLEAN,
        "contact_threshold": number(0.0, 1.0, open_low=True, none=True),
        "label_mode": one_of("paper", "causal"), "tau_ext_source": residual_source,
        "static_level": one_of(*LEVEL_MODES), "standardize": BOOLEAN, "seed": SEED,
    }

    # ------------------------------------------------------------ channels
    def _residual_estimator(self) -> ResidualEstimator | None:
        """A fresh, unstarted copy of the ``tau_ext_source`` estimator; None for the robot's own tau_ext."""
        return self.tau_ext_source.clone() if isinstance(self.tau_ext_source, ResidualEstimator) else None

    def _level(self, n_channels: int, mode: str | None = None) -> StaticLevel:
        """The static level of ``mode`` (default ``static_level``) over ``n_channels`` channels."""
        return StaticLevel(self.static_level if mode is None else mode, n_channels, 1.0 / self.get_tag("sample_rate"))

    def _raw_channels(self, recording: Recording, unlevelled: np.ndarray | None = None) -> np.ndarray:
        """The joint-major channel matrix with the static level removed (not yet standardised); ``unlevelled``:
        the recording's `_unlevelled` matrix where already at hand."""
        matrix = self._unlevelled(recording) if unlevelled is None else unlevelled
        return self._level(matrix.shape[1]).run(matrix)

    def _unlevelled(self, recording: Recording) -> np.ndarray:
        """The joint-major channel matrix (tau_ext from ``tau_ext_source``), static level kept."""
        fitted = getattr(self, "n_joints_", None)
        if fitted is not None and recording.n_joints != fitted:
            raise DetectorError(f"recording {recording.name!r}: {recording.n_joints} joints, "
                                f"{type(self).__name__} was trained on {fitted}")
        estimator = self._residual_estimator()
        if estimator is None:
            matrix = channel_matrix(recording)
        else:
            from contactbench.data.robot import RobotModel

            model = RobotModel.for_recording(recording.meta)
            matrix = channel_matrix(recording, tau_ext=estimator.run(model, recording))
        return matrix

    @property
    def _link_level(self) -> str | None:
        """The static level the link twin's own windows remove, or None where it reads the classifier's windows.

        ``link_training="body"``: ``static_level``, or ``"start"`` (the mean of the recording's
        contact-free first 0.3 s, as the observers' bias) where that is ``"none"``; the twin's
        windows are never standardised. None (the classifier's windows) with ``"twin"``, or
        where those windows are already levelled so and not standardised.
        """
        if self.link_training != "body":
            return None
        mode = "start" if self.static_level == "none" else self.static_level
        return None if mode == self.static_level and not self.standardize else mode

    def _link_channels(self, recording: Recording, unlevelled: np.ndarray | None = None) -> np.ndarray | None:
        """The (N, 4 n) channels of the link twin's own windows (`_link_level`), or None where it has none."""
        mode = self._link_level
        if mode is None:
            return None
        matrix = self._unlevelled(recording) if unlevelled is None else unlevelled
        return self._level(matrix.shape[1], mode).run(matrix)

    def _standardized(self, matrix: np.ndarray) -> np.ndarray:
        if not self.standardize:
            return matrix
        return (matrix - self.channel_mean_) / self.channel_scale_

    def _channels(self, recording: Recording, unlevelled: np.ndarray | None = None) -> np.ndarray:
        """The conditioned (N, 4 n) channel matrix the representation is computed from (``unlevelled`` as
        `_raw_channels`')."""
        return self._standardized(self._raw_channels(recording, unlevelled))

    def _represent(self, batch: np.ndarray) -> np.ndarray:
        return REPRESENTATIONS[self.representation](batch).astype(np.float32)

    # ------------------------------------------------------------- fitting
    def _fit(self, recordings: list[Recording]) -> None:
        from contactbench.learned.training import windows_and_labels

        joints = sorted({r.n_joints for r in recordings})
        if len(joints) > 1:
            raise DetectorError(f"{type(self).__name__}: training recordings mix robots of {joints} joints")
        self.n_joints_ = joints[0]
        binary = self.binary if self.binary is not None else not any(r.has_gestures for r in recordings)
        self.binary_ = bool(binary)
        unlevelled = {r.name: self._unlevelled(r) for r in recordings}
        raw = {r.name: self._raw_channels(r, unlevelled[r.name]) for r in recordings}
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
        if self.isolate:
            mode = self._link_level
            if mode is not None:  # the twin's own windows, at the same ends as X's
                levelled = {name: self._level(m.shape[1], mode).run(m) for name, m in unlevelled.items()}
                X = np.concatenate([self._represent(windows(levelled[r.name], ends))
                                    for r in recordings if (ends := window_ends(r.n_samples, TRAIN_HOP)).size])
            self._fit_links(recordings, X, groups)

    def _fit_links(self, recordings: list[Recording], X: np.ndarray, groups: np.ndarray) -> None:
        """The link classifier: the training windows (``X``, the twin's own where `_link_level` says so),
        labelled by the touched body at their newest sample; only those on a body train it."""
        links = []
        for recording in recordings:
            ends = window_ends(recording.n_samples, TRAIN_HOP)
            if ends.size == 0:
                continue
            bodies = touched_bodies(recording)
            links.append(np.zeros(ends.size, np.int64) if bodies is None else bodies[0][ends].astype(np.int64))
        links = np.concatenate(links)
        if links.size != len(X):
            raise DetectorError(f"{type(self).__name__}: {len(X)} training windows, {links.size} link labels")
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
        ends, proba, _ = self._recording_windows(recording)
        return ends, proba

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
        return 1.0 - proba[:, no_contact[0]] if no_contact.size else np.ones(len(proba))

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
        self._stream_level: StaticLevel | None = None
        #: the link twin's own windows (`_link_level`): their buffer and level, None where it reads ``_buffer``
        self._link_buffer: deque[np.ndarray] | None = None
        self._stream_link_level: StaticLevel | None = None
        self._stream_estimator = self._residual_estimator()
        if self._stream_estimator is not None:
            if meta is None:
                raise DetectorError(f"tau_ext_source {type(self.tau_ext_source).__name__} needs the recording's "
                                    "metadata (robot model)")
            from contactbench.data.robot import RobotModel

            self._stream_model = RobotModel.for_recording(meta)

    def _update(self, sample: Sample) -> Decision | None:
        if sample.q_d is None or sample.dq_d is None:
            raise DetectorError("learned detectors need the desired signals (q_d, dq_d) for e/de")
        if self._seen == 0 and sample.q.size != self.n_joints_:
            raise DetectorError(f"sample has {sample.q.size} joints, {type(self).__name__} was trained on "
                                f"{self.n_joints_}")
        external = sample.tau_ext
        estimator = self._stream_estimator
        if estimator is not None:
            if self._seen == 0:
                external = estimator.reset(self._stream_model, sample.t, sample.q, sample.dq, sample.tau_J)
            else:
                external = estimator.update(sample.t, sample.q, sample.dq, sample.tau_J)
        if external is None:
            raise DetectorError("sample has no tau_ext")
        row = np.stack([sample.q_d - sample.q, sample.dq_d - sample.dq, sample.tau_J, external], axis=1).ravel()
        if self._stream_level is None:
            self._stream_level = self._level(row.size)
            mode = self._link_level if self._isolating else None
            if mode is not None:
                self._link_buffer = deque(maxlen=WINDOW)
                self._stream_link_level = self._level(row.size, mode)
        self._buffer.append(self._standardized(self._stream_level.update(row)))
        if self._link_buffer is not None and self._stream_link_level is not None:
            self._link_buffer.append(self._stream_link_level.update(row))
        self._seen += 1
        k = self._seen - 1
        if k < WINDOW - 1 or (k - (WINDOW - 1)) % self.hop:
            return None
        proba = self._window_proba()
        label = int(self._labels(proba)[0])
        self._history.append(label)
        voted = vote(list(self._history))
        link = int(self._links(self._window(self._link_buffer))[0]) if self._isolating and voted != 0 else -1
        return self._decision(sample.t, voted, float(self._contact_score(proba)[0]), link)

    def _window_probas(self, matrix: np.ndarray, ends: np.ndarray,
                       link_matrix: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Class probabilities (windows, classes) and named bodies (-1: none) of the windows ending at ``ends``;
        the link twin reads the windows of ``link_matrix`` where given (`_link_channels`), else ``matrix``'s."""
        probas, links = [], []
        for begin in range(0, ends.size, self._batch):
            batch = ends[begin:begin + self._batch]
            represented = self._represent(windows(matrix, batch))
            probas.append(self._predict_proba(represented))
            if not self._isolating:
                links.append(np.full(len(represented), -1))
            else:
                links.append(self._links(represented if link_matrix is None
                                         else self._represent(windows(link_matrix, batch))))
        return np.concatenate(probas), np.concatenate(links)

    def _recording_windows(self, recording: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A recording's window ends at ``hop``, their class probabilities and named bodies (-1: none).

        Inside `windows_kept` each recording object's windows are classified once and handed
        to every later call (`process`, then the operating curve's `window_probabilities`).
        """
        memo = self._window_memo
        key = (id(recording), self.hop, self._batch)
        if memo is not None and key in memo and memo[key][0] is recording:
            return memo[key][1]
        ends = window_ends(recording.n_samples, self.hop)
        if ends.size == 0:
            result = ends, np.zeros((0, len(self.classes_))), np.zeros(0, np.int64)
        else:
            unlevelled = self._unlevelled(recording)
            matrix = self._channels(recording, unlevelled)
            link_matrix = self._link_channels(recording, unlevelled) if self._isolating else None
            result = ends, *self._window_probas(matrix, ends, link_matrix)
        if memo is not None:
            for array in result:
                array.flags.writeable = False
            memo[key] = (recording, result)  # the recording held: its id cannot name another one meanwhile
        return result

    def _window(self, buffer: deque[np.ndarray] | None = None) -> np.ndarray:
        """The latest window of the stream (of ``buffer``, default the classifier's), represented: (1, ...)."""
        return self._represent(np.array(self._buffer if buffer is None else buffer).T[None])

    def _window_proba(self) -> np.ndarray:
        """Class probabilities (1, classes) of the latest window of the stream."""
        return self._predict_proba(self._window())

    # --------------------------------------------------------------- batch
    def _process(self, recording: Recording) -> Decisions:
        out = Decisions.empty(recording.n_samples)
        ends, proba, link_of = self._recording_windows(recording)
        if ends.size == 0:
            return out
        voted = vote_labels(self._labels(proba), self.vote)
        touch = voted != 0
        holder, held = _holding(ends, recording.n_samples)
        out.contact[held] = touch[holder]
        out.gesture[held] = -1 if self.binary_ else voted[holder]
        out.score[held] = self._contact_score(proba)[holder]
        out.link[held] = np.where(touch, link_of, -1)[holder]
        return out


@contextlib.contextmanager
def windows_kept(detector: Detector) -> Iterator[Detector]:
    """While inside, a fitted `WindowedDetector` classifies each recording's windows once.

    `compare run` scores every test recording with ``process`` and then sweeps the same
    windows for its operating curve; the class probabilities are the same numbers both
    times, so the second pass reuses the first (the memo ends with the block). Any other
    detector passes through unchanged. The recordings must not be modified inside the block.
    """
    if not isinstance(detector, WindowedDetector):
        yield detector
        return
    detector._window_memo = {}
    try:
        yield detector
    finally:
        detector._window_memo = None


def _holding(ends: np.ndarray, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Which window's decision holds at each sample (decisions hold between hops) and which samples have one."""
    holder = np.searchsorted(ends, np.arange(n_samples), side="right") - 1
    held = holder >= 0
    return holder[held], held
