"""Contact and gesture metrics, exactly as DESIGN.md ("Metrics") defines them.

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

Allowances apply at label changes only: a recording's first segment has no onset
to react to and its last no release, so neither gets one (the paper's notebook
applied them there too, which forgives a detector's warm-up).

Gesture classification is scored over samples with contact label 1 *and* predicted
contact 1: accuracy, confusion matrix, per-gesture error (row sum - diagonal) /
row sum (the paper's "per-gesture DFR"), and the true per-gesture contact DFR.

Beyond the paper: event recall (a contact segment with any predicted contact in
it), false alarms per minute of no-contact time (predicted contact runs that do not
touch a true contact segment widened by A on both sides), median and p95 onset
delay of detected events without the A limit.

Per recording figures come from `ContactCounts` / `GestureCounts`; over several
recordings, `macro_average` gives the paper's mean over trials and `pool` adds the
counts first (every sample weighs the same).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from contactbench.data.recording import GESTURES, label_runs

DEFAULT_ALLOWABLE_DELAY = 0.150  # s, Song et al. 2025, Sec. IV-A
GESTURE_CLASSES = tuple(GESTURES)  # 0 NC, 1 ST, 2 P, 3 G, 4 DT


def _percent(numerator: float, denominator: float) -> float:
    return 100.0 * numerator / denominator if denominator else math.nan


def _mean_ms(values: Sequence[float]) -> float:
    return 1000.0 * float(np.mean(values)) if len(values) else math.nan


def _quantile_ms(values: Sequence[float], q: float) -> float:
    return 1000.0 * float(np.quantile(values, q)) if len(values) else math.nan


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
        values = {}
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
        return _mean_ms(self.onset_delays)

    @property
    def rd(self) -> float:
        """Mean recovery delay over detected releases, ms."""
        return _mean_ms(self.release_delays)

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


@dataclass(frozen=True)
class GestureCounts:
    """Counts behind the gesture metrics (rows: true class, columns: predicted)."""

    confusion: np.ndarray = field(default_factory=lambda: np.zeros((len(GESTURE_CLASSES),) * 2, np.int64))
    contact_tp: np.ndarray = field(default_factory=lambda: np.zeros(len(GESTURE_CLASSES), np.int64))
    contact_fn: np.ndarray = field(default_factory=lambda: np.zeros(len(GESTURE_CLASSES), np.int64))

    def __add__(self, other: GestureCounts) -> GestureCounts:
        return GestureCounts(
            confusion=self.confusion + other.confusion,
            contact_tp=self.contact_tp + other.contact_tp,
            contact_fn=self.contact_fn + other.contact_fn,
        )

    @property
    def acc(self) -> float:
        """Gesture accuracy over samples in true and predicted contact, %."""
        return _percent(np.trace(self.confusion), self.confusion.sum())

    def per_gesture_error(self) -> dict[str, float]:
        """(row sum - diagonal) / row sum per true gesture with support, % (the paper's per-gesture DFR)."""
        rows = self.confusion.sum(axis=1)
        return {
            GESTURES[g]: _percent(rows[g] - self.confusion[g, g], rows[g]) for g in GESTURE_CLASSES if g and rows[g]
        }

    def per_gesture_contact_dfr(self) -> dict[str, float]:
        """Contact DFR over the scored samples of each true gesture, %."""
        support = self.contact_tp + self.contact_fn
        return {GESTURES[g]: _percent(self.contact_fn[g], support[g]) for g in GESTURE_CLASSES if g and support[g]}

    def summary(self) -> dict[str, float]:
        """Flat figures: accuracy, per-gesture error and per-gesture contact DFR."""
        out: dict[str, float] = {"gesture_acc_pct": self.acc}
        out.update({f"gesture_error_{k}_pct": v for k, v in self.per_gesture_error().items()})
        out.update({f"contact_dfr_{k}_pct": v for k, v in self.per_gesture_contact_dfr().items()})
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
        start = s
        if s > 0:
            changes[label] += 1
            match = np.flatnonzero(p[s:min(s + a, e)] == label)
            if match.size:
                start = s + int(match[0])
                (onset_delays if label == 1 else release_delays).append(float(t[start] - t[s]))
            else:
                missed[label] += 1
                start = min(s + a, e)
        end = e
        if e < n:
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
            if s > 0:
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
    confusion = np.zeros((k, k), np.int64)
    np.add.at(confusion, (g_true[both], g_pred[both]), 1)
    scored_contact = scoring.scored & y
    contact_tp = np.bincount(g_true[scored_contact & p], minlength=k)
    contact_fn = np.bincount(g_true[scored_contact & ~p], minlength=k)
    return GestureCounts(confusion=confusion, contact_tp=contact_tp, contact_fn=contact_fn)


def pool(counts: Sequence[ContactCounts] | Sequence[GestureCounts]):
    """Sum counts over recordings (pooled figures: every sample weighs the same)."""
    if not counts:
        raise ValueError("nothing to pool")
    total = counts[0]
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
