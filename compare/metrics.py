"""Contact and gesture metrics, as docs/metrics.md defines them.

Contact detection is scored per sample inside ground-truth segments (runs of
constant ``contact``), with an allowable delay A (default 150 ms, as Song et al.
2025 state; their evaluation code used 20 samples = 100 ms at 200 Hz):

- onset: in a segment [s, e) of label L that starts at a label change, the first
  A samples are not scored until the prediction first equals L; the onset delay is
  that first matching sample minus s. If it never matches within A, the onset is
  *missed* and scoring starts at s + A (the rest of the segment counts as error).
- release: before a label change at e, up to A trailing samples are not scored
  while the prediction has already changed (early release).
- ACC = (TP + TN) / all scored, DFR = FN / (TP + FN), FAR = FP / (TN + FP), in %.
- DD: mean onset delay over detected contact onsets; RD: the same over releases
  (no-contact segments after a contact). Missed onsets/releases are counted apart.

The allowances apply to every segment, a recording's first and last included
(docs/metrics.md; the paper's notebook does the same): a detector's warm-up at the start
is forgiven for up to A, as is a decision that changes up to A before the end.
A recording that starts in contact counts that segment as an onset (its delay
enters DD); a first no-contact segment is no release (it follows no contact).

Gesture classification is scored over samples with contact label 1 *and* predicted
contact 1: accuracy, confusion matrix, per-gesture error (row sum - diagonal) /
row sum (the paper's "per-gesture DFR"), and the true per-gesture contact DFR.
Event-level gesture accuracy gives each touch one class, the majority of the
predicted gestures over its detected samples (ties: the lowest class id), against
the touch's own gesture; touches with no detected sample are counted apart
(``gesture_events_missed``). Gesture accuracy is also kept against time since
onset, in bins of `ONSET_BIN` s (a training hop of the paper's windows), over the
first `ONSET_BINS` bins of every touch.

Beyond the paper: event recall (a contact segment with any predicted contact in
it), false alarms per minute of no-contact time (predicted contact runs that do not
touch a true contact segment widened by A on both sides), median and p95 onset
delay of detected events without the A limit. A tap shorter than 2A leaves no
sample scored, so DFR cannot see it missed: event recall and missed onsets can.

Per recording figures come from `ContactCounts` / `GestureCounts`; over several
recordings, `macro_average` gives the paper's mean over trials and `pool` adds the
counts first (every sample weighs the same).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from contactbench.data.recording import GESTURES, label_runs

DEFAULT_ALLOWABLE_DELAY = 0.150  # s, Song et al. 2025, Sec. IV-A
GESTURE_CLASSES = tuple(GESTURES)  # 0 NC, 1 ST, 2 P, 3 G, 4 DT
ONSET_BIN = 0.070  # s: 14 samples at 200 Hz, the paper's training hop
ONSET_BINS = 6


def _percent(numerator: float, denominator: float) -> float:
    return 100.0 * numerator / denominator if denominator else math.nan


def mean_ms(values: Sequence[float]) -> float:
    """Mean of delays in seconds, in ms (NaN for none)."""
    return 1000.0 * float(np.mean(values)) if len(values) else math.nan


def _quantile_ms(values: Sequence[float], q: float) -> float:
    return 1000.0 * float(np.quantile(values, q)) if len(values) else math.nan


def majority(values: np.ndarray, classes: int) -> int:
    """The most frequent of non-negative class ids below ``classes`` (ties: the lowest id)."""
    return int(np.argmax(np.bincount(values, minlength=classes)))


def allowance_samples(t: np.ndarray, allowable_delay: float) -> int:
    """Allowable delay in samples at the recording's nominal rate (1 / median dt)."""
    return int(round(allowable_delay / float(np.median(np.diff(t)))))


@dataclass(frozen=True)
class ContactCounts:
    """Counts behind the contact metrics of one recording, or of several pooled.

    Delays are in seconds; the properties report % and ms.
    """

    tp: int = 0
    tn: int = 0
    fp: int = 0
    fn: int = 0
    onset_delays: tuple[float, ...] = ()
    release_delays: tuple[float, ...] = ()
    n_onsets: int = 0
    missed_onsets: int = 0
    n_releases: int = 0
    missed_releases: int = 0
    n_events: int = 0
    events_detected: int = 0
    event_delays: tuple[float, ...] = ()
    false_alarms: int = 0
    no_contact_seconds: float = 0.0
    allowable_delay: float = DEFAULT_ALLOWABLE_DELAY

    def __add__(self, other: ContactCounts) -> ContactCounts:
        if not math.isclose(self.allowable_delay, other.allowable_delay):
            raise ValueError("cannot pool counts scored with different allowable delays")
        values: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "allowable_delay":
                values[f.name] = self.allowable_delay
            else:
                values[f.name] = getattr(self, f.name) + getattr(other, f.name)
        return ContactCounts(**values)

    @property
    def acc(self) -> float:
        """Accuracy over scored samples, %."""
        return _percent(self.tp + self.tn, self.tp + self.tn + self.fp + self.fn)

    @property
    def dfr(self) -> float:
        """Detection failure rate FN / (TP + FN), %."""
        return _percent(self.fn, self.tp + self.fn)

    @property
    def far(self) -> float:
        """False alarm rate FP / (TN + FP), %."""
        return _percent(self.fp, self.tn + self.fp)

    @property
    def dd(self) -> float:
        """Mean detection delay over detected onsets, ms."""
        return mean_ms(self.onset_delays)

    @property
    def rd(self) -> float:
        """Mean recovery delay over detected releases, ms."""
        return mean_ms(self.release_delays)

    @property
    def event_recall(self) -> float:
        """Share of contact events with any predicted contact inside, %."""
        return _percent(self.events_detected, self.n_events)

    @property
    def false_alarms_per_min(self) -> float:
        """False-alarm events per minute of no-contact time."""
        return self.false_alarms / (self.no_contact_seconds / 60.0) if self.no_contact_seconds else math.nan

    def summary(self) -> dict[str, float]:
        """The reported figures, flat (names carry their unit)."""
        return {
            "acc_pct": self.acc,
            "dfr_pct": self.dfr,
            "far_pct": self.far,
            "dd_ms": self.dd,
            "rd_ms": self.rd,
            "onsets": self.n_onsets,
            "missed_onsets": self.missed_onsets,
            "releases": self.n_releases,
            "missed_releases": self.missed_releases,
            "event_recall_pct": self.event_recall,
            "false_alarms_per_min": self.false_alarms_per_min,
            "delay_median_ms": _quantile_ms(self.event_delays, 0.5),
            "delay_p95_ms": _quantile_ms(self.event_delays, 0.95),
        }


def _zeros(*shape: int) -> np.ndarray:
    return np.zeros(shape, np.int64)


@dataclass(frozen=True)
class GestureCounts:
    """Counts behind the gesture metrics (rows: true class, columns: predicted).

    ``confusion`` counts samples, ``event_confusion`` touches (one majority class each);
    ``onset_correct`` / ``onset_total`` count samples per `ONSET_BIN` after a touch's onset.
    """

    confusion: np.ndarray = field(default_factory=lambda: _zeros(len(GESTURE_CLASSES), len(GESTURE_CLASSES)))
    contact_tp: np.ndarray = field(default_factory=lambda: _zeros(len(GESTURE_CLASSES)))
    contact_fn: np.ndarray = field(default_factory=lambda: _zeros(len(GESTURE_CLASSES)))
    event_confusion: np.ndarray = field(default_factory=lambda: _zeros(len(GESTURE_CLASSES), len(GESTURE_CLASSES)))
    events_missed: np.ndarray = field(default_factory=lambda: _zeros(len(GESTURE_CLASSES)))
    onset_correct: np.ndarray = field(default_factory=lambda: _zeros(ONSET_BINS))
    onset_total: np.ndarray = field(default_factory=lambda: _zeros(ONSET_BINS))

    def __add__(self, other: GestureCounts) -> GestureCounts:
        return GestureCounts(**{f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)})

    @property
    def acc(self) -> float:
        """Gesture accuracy over samples in true and predicted contact, %."""
        return _percent(np.trace(self.confusion), self.confusion.sum())

    @property
    def event_acc(self) -> float:
        """Gesture accuracy over detected touches (one majority class per touch), %."""
        return _percent(np.trace(self.event_confusion), self.event_confusion.sum())

    def acc_since_onset(self) -> list[float]:
        """Gesture accuracy (%) in each `ONSET_BIN` after the touches' onsets (NaN where nothing was detected)."""
        return [_percent(c, n) for c, n in zip(self.onset_correct, self.onset_total)]

    def per_gesture_error(self) -> dict[str, float]:
        """(row sum - diagonal) / row sum per true gesture with support, % (the paper's "per-gesture DFR")."""
        rows = self.confusion.sum(axis=1)
        return {
            GESTURES[g]: _percent(rows[g] - self.confusion[g, g], rows[g]) for g in GESTURE_CLASSES if g and rows[g]
        }

    def per_gesture_contact_dfr(self) -> dict[str, float]:
        """Contact DFR over the scored samples of each true gesture, %."""
        support = self.contact_tp + self.contact_fn
        return {GESTURES[g]: _percent(self.contact_fn[g], support[g]) for g in GESTURE_CLASSES if g and support[g]}

    def summary(self) -> dict[str, float]:
        """Flat figures: sample and event accuracy, per-gesture error and contact DFR, accuracy since onset."""
        out: dict[str, float] = {"gesture_acc_pct": self.acc, "gesture_event_acc_pct": self.event_acc,
                                 "gesture_events_missed": int(self.events_missed.sum())}
        out.update({f"gesture_error_{k}_pct": v for k, v in self.per_gesture_error().items()})
        out.update({f"contact_dfr_{k}_pct": v for k, v in self.per_gesture_contact_dfr().items()})
        out.update({f"gesture_acc_bin{i + 1}_pct": v for i, v in enumerate(self.acc_since_onset())})
        return out


@dataclass(frozen=True)
class _Scoring:
    scored: np.ndarray
    counts: ContactCounts


def _score_contact(y: np.ndarray, p: np.ndarray, t: np.ndarray, allowable_delay: float) -> _Scoring:
    y = np.asarray(y).astype(np.int8)
    p = np.asarray(p).astype(np.int8)
    t = np.asarray(t, dtype=np.float64)
    if not (y.shape == p.shape == t.shape) or y.ndim != 1:
        raise ValueError(f"labels, predictions and time must be 1-D of one length, got {y.shape}, {p.shape}, {t.shape}")
    n = y.size
    a = allowance_samples(t, allowable_delay)
    scored = np.zeros(n, bool)
    onset_delays: list[float] = []
    release_delays: list[float] = []
    missed = {0: 0, 1: 0}
    changes = {0: 0, 1: 0}
    for s, e in label_runs(y):
        label = int(y[s])
        counted = s > 0 or label == 1  # a first no-contact segment follows no contact: no release
        if counted:
            changes[label] += 1
        match = np.flatnonzero(p[s:min(s + a, e)] == label)
        if match.size:
            start = s + int(match[0])
            if counted:
                (onset_delays if label == 1 else release_delays).append(float(t[start] - t[s]))
        else:
            missed[label] += counted
            start = min(s + a, e)
        end = e
        lowest = max(start, e - a)
        while end > lowest and p[end - 1] != label:
            end -= 1
        scored[start:end] = True

    yy, pp = y[scored], p[scored]
    events = label_runs(y, value=1)
    event_delays = []
    detected = 0
    for s, e in events:
        hits = np.flatnonzero(p[s:e] == 1)
        if hits.size:
            detected += 1
            event_delays.append(float(t[s + hits[0]] - t[s]))
    near_contact = np.zeros(n, bool)
    for s, e in events:
        near_contact[max(0, s - a):min(n, e + a)] = True
    false_alarms = sum(1 for s, e in label_runs(p, value=1) if not near_contact[s:e].any())
    dt = float(np.median(np.diff(t)))
    counts = ContactCounts(
        tp=int(np.sum((yy == 1) & (pp == 1))), tn=int(np.sum((yy == 0) & (pp == 0))),
        fp=int(np.sum((yy == 0) & (pp == 1))), fn=int(np.sum((yy == 1) & (pp == 0))),
        onset_delays=tuple(onset_delays), release_delays=tuple(release_delays),
        n_onsets=changes[1], missed_onsets=missed[1], n_releases=changes[0], missed_releases=missed[0],
        n_events=len(events), events_detected=detected, event_delays=tuple(event_delays),
        false_alarms=false_alarms, no_contact_seconds=float(np.sum(y == 0)) * dt,
        allowable_delay=allowable_delay,
    )
    return _Scoring(scored=scored, counts=counts)


def contact_metrics(
    contact_true: np.ndarray, contact_pred: np.ndarray, t: np.ndarray, *,
    allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
) -> ContactCounts:
    """Contact counts of one recording.

    Parameters
    ----------
    contact_true, contact_pred : ndarray of {0, 1} or bool, shape (N,)
    t : ndarray, shape (N,)
        Sample times in s (delays are measured on it; A in samples is
        ``round(allowable_delay / median dt)``).
    allowable_delay : float
        A in seconds.
    """
    return _score_contact(contact_true, contact_pred, t, allowable_delay).counts


def gesture_metrics(
    contact_true: np.ndarray, gesture_true: np.ndarray, contact_pred: np.ndarray, gesture_pred: np.ndarray,
    t: np.ndarray, *, allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
) -> GestureCounts:
    """Gesture counts of one recording (see module docstring)."""
    scoring = _score_contact(contact_true, contact_pred, t, allowable_delay)
    y, p = np.asarray(contact_true) == 1, np.asarray(contact_pred) == 1
    g_true = np.asarray(gesture_true).astype(np.int64)
    g_pred = np.asarray(gesture_pred).astype(np.int64)
    both = y & p
    k = len(GESTURE_CLASSES)
    if np.any(g_pred[both] < 0) or np.any(g_pred >= k) or np.any(g_true < 0) or np.any(g_true >= k):
        raise ValueError("gesture ids must lie in 0..4 where contact is predicted")
    confusion = _zeros(k, k)
    np.add.at(confusion, (g_true[both], g_pred[both]), 1)
    scored_contact = scoring.scored & y
    contact_tp = np.bincount(g_true[scored_contact & p], minlength=k)
    contact_fn = np.bincount(g_true[scored_contact & ~p], minlength=k)
    event_confusion, events_missed = _zeros(k, k), _zeros(k)
    onset_correct, onset_total = _zeros(ONSET_BINS), _zeros(ONSET_BINS)
    t = np.asarray(t, dtype=np.float64)
    for s, e in label_runs(y.astype(np.int8), value=1):
        truth = majority(g_true[s:e], k)
        detected = both[s:e]
        if not detected.any():
            events_missed[truth] += 1
            continue
        event_confusion[truth, majority(g_pred[s:e][detected], k)] += 1
        bins = np.floor((t[s:e] - t[s]) / ONSET_BIN + 1e-9).astype(np.int64)
        inside = detected & (bins < ONSET_BINS)
        np.add.at(onset_total, bins[inside], 1)
        np.add.at(onset_correct, bins[inside & (g_pred[s:e] == g_true[s:e])], 1)
    return GestureCounts(confusion=confusion, contact_tp=contact_tp, contact_fn=contact_fn,
                         event_confusion=event_confusion, events_missed=events_missed,
                         onset_correct=onset_correct, onset_total=onset_total)


def pool(counts: Sequence[ContactCounts] | Sequence[GestureCounts] | Sequence[IsolationCounts]):
    """Sum counts over recordings (pooled figures: every sample weighs the same)."""
    if not counts:
        raise ValueError("nothing to pool")
    total: Any = counts[0]  # either kind, as the caller passed it
    for item in counts[1:]:
        total = total + item
    return total


def macro_average(counts: Sequence[ContactCounts] | Sequence[GestureCounts]) -> dict[str, float]:
    """Mean over recordings of each per-recording figure (the paper's average over trials).

    A figure undefined on a recording (NaN, e.g. DFR without contact) is left out
    of that figure's mean.
    """
    if not counts:
        raise ValueError("nothing to average")
    rows = [c.summary() for c in counts]
    keys = list(dict.fromkeys(k for row in rows for k in row))
    out = {}
    for key in keys:
        values = [row[key] for row in rows if key in row and not math.isnan(row[key])]
        out[key] = float(np.mean(values)) if values else math.nan
    return out


#: Body ids the isolation counts cover: 0 (none), links 1..n and n + 1 for the hand, for robots of up to 8 joints.
LINK_CLASSES = 10


@dataclass(frozen=True)
class IsolationCounts:
    """Counts behind contact isolation: which body a detector names for each touch.

    ``confusion[true, named]`` counts touches (contact events), one named body each:
    the majority of the detector's named bodies over the touch's detected samples
    (ties: the lowest id). Touches detected without any body named, or not detected,
    count in ``events_missed`` by their true body.

    A detector that can name only some bodies (a learned link head names the bodies its
    training side touched, ``link_classes_``) cannot name a touch on another: such touches
    count in ``confusion`` / ``events_missed`` as any other, and again in ``unseen_confusion``
    / ``unseen_missed``, so that the accuracy on the bodies it could name and the number of
    touches it could not stay apart (`seen_acc`, ``isolation_unseen_touches``).
    """

    confusion: np.ndarray = field(default_factory=lambda: _zeros(LINK_CLASSES, LINK_CLASSES))
    events_missed: np.ndarray = field(default_factory=lambda: _zeros(LINK_CLASSES))
    unseen_confusion: np.ndarray = field(default_factory=lambda: _zeros(LINK_CLASSES, LINK_CLASSES))
    unseen_missed: np.ndarray = field(default_factory=lambda: _zeros(LINK_CLASSES))

    def __add__(self, other: IsolationCounts) -> IsolationCounts:
        return IsolationCounts(confusion=self.confusion + other.confusion,
                               events_missed=self.events_missed + other.events_missed,
                               unseen_confusion=self.unseen_confusion + other.unseen_confusion,
                               unseen_missed=self.unseen_missed + other.unseen_missed)

    @property
    def acc(self) -> float:
        """Share of isolated touches named on the right body, %."""
        return _percent(np.trace(self.confusion), self.confusion.sum())

    @property
    def seen_acc(self) -> float:
        """Share of isolated touches named right among those on bodies the detector could name, %."""
        seen = self.confusion - self.unseen_confusion
        return _percent(np.trace(seen), seen.sum())

    @property
    def unseen_touches(self) -> int:
        """Touches (isolated or not) on bodies the detector could not name."""
        return int(self.unseen_confusion.sum() + self.unseen_missed.sum())

    def per_link_acc(self) -> dict[int, float]:
        """Isolation accuracy per true body with support, %."""
        rows = self.confusion.sum(axis=1)
        return {int(b): _percent(self.confusion[b, b], rows[b]) for b in range(LINK_CLASSES) if rows[b]}

    def summary(self) -> dict[str, float]:
        out: dict[str, float] = {
            "isolation_acc_pct": self.acc,
            "isolation_events_missed": int(self.events_missed.sum()),
            "isolation_seen_acc_pct": self.seen_acc,
            "isolation_unseen_touches": self.unseen_touches,
        }
        out.update({f"isolation_link{b}_pct": v for b, v in self.per_link_acc().items()})
        return out


def isolation_metrics(contact_true: np.ndarray, link_true: np.ndarray, contact_pred: np.ndarray,
                      link_pred: np.ndarray, *, hand: int | None = None,
                      nameable: Sequence[int] | None = None) -> IsolationCounts:
    """Isolation counts of one recording (see `IsolationCounts`).

    Parameters
    ----------
    contact_true, contact_pred : ndarray of {0, 1}, shape (N,)
    link_true : ndarray of int, shape (N,)
        The touched body per sample (its majority over a touch is the touch's body).
    link_pred : ndarray of int, shape (N,)
        The body the detector names, -1 where it names none.
    hand : int, optional
        The hand's body id (n + 1) when the labels do not tell the hand from the last link
        (the real trials: "link 7" is the whole wrist body): naming the hand then counts as
        naming link n, the same rigid body.
    nameable : sequence of int, optional
        The bodies the detector can name at all (None: every body); touches on others also
        count as unseen (see `IsolationCounts`). With ``hand``, a nameable hand names link n.
    """
    y = np.asarray(contact_true).astype(np.int8)
    p = np.asarray(contact_pred) == 1
    truth, named = np.asarray(link_true).astype(np.int64), np.asarray(link_pred).astype(np.int64)
    if truth.shape != y.shape or named.shape != y.shape:
        raise ValueError("labels, links and predictions must be 1-D of one length")
    if np.any(truth < 0) or np.any(truth >= LINK_CLASSES) or np.any(named >= LINK_CLASSES):
        raise ValueError(f"body ids must lie in 0..{LINK_CLASSES - 1}")
    if hand is not None:
        named = np.where(named == hand, hand - 1, named)
    known = None
    if nameable is not None:
        known = {int(b) for b in nameable}
        if hand is not None and hand in known:
            known.add(hand - 1)
    confusion, missed = _zeros(LINK_CLASSES, LINK_CLASSES), _zeros(LINK_CLASSES)
    unseen_confusion, unseen_missed = _zeros(LINK_CLASSES, LINK_CLASSES), _zeros(LINK_CLASSES)
    for s, e in label_runs(y, value=1):
        body = majority(truth[s:e], LINK_CLASSES)
        votes = named[s:e][p[s:e] & (named[s:e] >= 0)]
        unseen = known is not None and body not in known
        if votes.size == 0:
            missed[body] += 1
            unseen_missed[body] += unseen
        else:
            choice = majority(votes, LINK_CLASSES)
            confusion[body, choice] += 1
            unseen_confusion[body, choice] += unseen
    return IsolationCounts(confusion=confusion, events_missed=missed, unseen_confusion=unseen_confusion,
                           unseen_missed=unseen_missed)
