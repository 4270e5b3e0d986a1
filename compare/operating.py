"""Operating curves: a fitted detector's contact figures over a sweep of its decision threshold.

Every detector emits a continuous contact score; its decision threshold trades
detection failures against false alarms. `operating_curve` sweeps it on a set of
recordings (a job's test side, or a learned detector's validation recordings) with
the detector's own decision path:

- model-based and baseline detectors: the threshold scale (``threshold_scale``, or the
  nested one of gesture rules), as `compare tune` sweeps it (`tuning.scale_decider`:
  one estimate per recording, a decision per scale);
- learned detectors: the contact probability 1 - p(NC), with the window vote applied
  after thresholding (`WindowedDetector.contact_at_thresholds`: the windows are
  classified once), at thresholds taken from the score's quantiles on those recordings.

Each point is scored per recording with `compare.metrics.contact_metrics` and kept as
counts (`COUNTS`), so points pool over any set of recordings. `curve_points` gives the
pooled figures per threshold (DFR, event recall, FAR, false alarms per minute, DD);
`figures_at_far` interpolates DFR and DD at a false-alarm rate over the curve's Pareto
front (the lowest DFR reachable at or below each FAR, linear between its points, as
ROC points are: a random mix of two thresholds reaches every point between them) and
`partial_auc` integrates 1 - DFR over FAR <= 2 %. A threshold above every score (never
on: FAR 0, DFR 100) anchors each curve, so every FAR has a value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from contactbench.compare.metrics import DEFAULT_ALLOWABLE_DELAY, contact_metrics
from contactbench.data.detector import Detector
from contactbench.data.errors import FormatError
from contactbench.data.recording import Recording

#: Counts kept per recording and threshold (delays in s).
COUNTS = ("tp", "tn", "fp", "fn", "n_events", "events_detected", "false_alarms", "no_contact_seconds",
          "onset_delay_sum", "onsets_detected")
#: The false-alarm rates (%) the report reads every curve at, with the names of their figures.
FAR_LEVELS = {0.1: "0.1", 0.5: "0.5", 1.0: "1", 2.0: "2"}
#: Upper FAR (%) of the partial area under the curve.
PAUC_FAR = 2.0
#: Threshold scales a model-based curve sweeps (wider than tuning's: the test side's low-FAR end too).
CURVE_SCALES = tuple(float(s) for s in np.round(np.geomspace(0.2, 20.0, 48), 4))
#: Score quantiles a learned curve's thresholds come from: dense towards the top, where FAR is low.
QUANTILES = np.unique(np.r_[np.linspace(0.02, 0.98, 25), 1.0 - np.geomspace(1e-5, 0.3, 35)])


@dataclass(frozen=True)
class OperatingCurve:
    """Counts at every threshold of one sweep, per recording.

    ``parameter`` names what was swept (``threshold_scale`` or ``contact_threshold``);
    ``counts[name]`` is (len(thresholds), len(COUNTS)), rows in ``thresholds`` order,
    the first row the never-on anchor (threshold +inf).
    """

    parameter: str
    thresholds: tuple[float, ...]
    counts: dict[str, np.ndarray]

    def to_dict(self) -> dict[str, Any]:
        return {"parameter": self.parameter,
                "thresholds": [None if math.isinf(t) else t for t in self.thresholds],
                "counts": {name: array.tolist() for name, array in self.counts.items()}}

    @classmethod
    def from_dict(cls, content: Any, *, where: str) -> OperatingCurve:
        if not isinstance(content, dict) or not isinstance(content.get("parameter"), str):
            raise FormatError(f"{where}: field 'curve' is not an operating curve")
        raw = content.get("thresholds")
        if not isinstance(raw, list) or not all(t is None or isinstance(t, (int, float)) for t in raw):
            raise FormatError(f"{where}: the curve's thresholds must be numbers")
        thresholds = tuple(math.inf if t is None else float(t) for t in raw)
        counts = {}
        if not isinstance(content.get("counts"), dict):
            raise FormatError(f"{where}: the curve's counts are missing")
        for name, rows in content["counts"].items():
            try:
                array = np.asarray(rows, dtype=float)
            except (TypeError, ValueError):
                raise FormatError(f"{where}: the curve's counts of {name!r} are not numbers") from None
            if array.shape != (len(thresholds), len(COUNTS)) or not np.isfinite(array).all() or (array < 0).any():
                raise FormatError(f"{where}: the curve's counts of {name!r} must be "
                                  f"{len(thresholds)} x {len(COUNTS)} non-negative numbers")
            counts[str(name)] = array
        return cls(content["parameter"], thresholds, counts)

    def pooled(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Counts summed over ``names`` (all recordings by default): (thresholds, COUNTS)."""
        chosen = list(self.counts) if names is None else list(names)
        return np.sum([self.counts[n] for n in chosen], axis=0)


def _row(counts) -> list[float]:
    delays = counts.onset_delays
    return [counts.tp, counts.tn, counts.fp, counts.fn, counts.n_events, counts.events_detected,
            counts.false_alarms, counts.no_contact_seconds, float(np.sum(delays)), len(delays)]


def sweepable(detector: Detector) -> str | None:
    """What a curve of ``detector`` sweeps (``contact_threshold`` or ``threshold_scale``), or None."""
    from contactbench.compare.tuning import threshold_path

    if detector.get_tag("sweeps_contact_threshold"):
        return "contact_threshold"
    return "threshold_scale" if threshold_path(detector) is not None else None


def operating_curve(detector: Detector, recordings: Sequence[Recording], *, train: Sequence[Recording] = (),
                    allowable_delay: float = DEFAULT_ALLOWABLE_DELAY) -> OperatingCurve | None:
    """The fitted ``detector``'s curve on labelled ``recordings`` (None when nothing can be swept).

    ``train`` is the detector's training side: a model-based detector without a batch
    ``decide`` is refitted there at every scale (never on ``recordings``).
    """
    from contactbench.compare.tuning import contact_part, scale_decider

    labelled = [r for r in recordings if r.contact is not None]
    parameter = sweepable(detector)
    if parameter is None or not labelled:
        return None
    if parameter == "contact_threshold":
        windows = [detector.window_probabilities(r) for r in labelled]  # every window classified once
        scores = np.concatenate([detector.contact_at_thresholds(r, [], w)[1] for r, w in zip(labelled, windows)])
        thresholds = np.unique(np.quantile(scores, QUANTILES))
        thresholds = thresholds[(thresholds > 0) & (thresholds <= 1)]
        contacts = [detector.contact_at_thresholds(r, thresholds, w)[0] for r, w in zip(labelled, windows)]

        def decisions(k):
            return [c[k] for c in contacts]
    else:
        part = contact_part(detector)
        if not part.is_fitted:
            part = part.clone().fit(list(train))
        thresholds = np.asarray(CURVE_SCALES)
        decide = scale_decider(part, labelled, fit_on=train)

        def decisions(k):
            return decide(float(thresholds[k]))
    return curve_from_decisions(parameter, labelled, thresholds, decisions, allowable_delay=allowable_delay)


def curve_from_decisions(parameter: str, recordings: Sequence[Recording], thresholds: Sequence[float], decisions,
                         *, allowable_delay: float = DEFAULT_ALLOWABLE_DELAY) -> OperatingCurve:
    """Score the decisions at each threshold: ``decisions(k)`` gives one contact array per recording
    at ``thresholds[k]``; the never-on anchor comes first."""
    never = [_row(contact_metrics(r.contact, np.zeros(r.n_samples, bool), r.t, allowable_delay=allowable_delay))
             for r in recordings]
    rows: dict[str, list[list[float]]] = {r.name: [row] for r, row in zip(recordings, never)}
    for k in range(len(thresholds)):
        for r, contact in zip(recordings, decisions(k)):
            rows[r.name].append(_row(contact_metrics(r.contact, contact, r.t, allowable_delay=allowable_delay)))
    return OperatingCurve(parameter, (math.inf, *(float(t) for t in thresholds)),
                          {name: np.asarray(value, dtype=float) for name, value in rows.items()})


def _percent(numerator, denominator):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denominator > 0, 100.0 * numerator / np.where(denominator > 0, denominator, 1), math.nan)


def counts_figures(counts: np.ndarray) -> dict[str, np.ndarray]:
    """Pooled figures of count rows (..., COUNTS), as `ContactCounts.summary` defines them."""
    c = {name: counts[..., i] for i, name in enumerate(COUNTS)}
    return {
        "dfr_pct": _percent(c["fn"], c["tp"] + c["fn"]),
        "event_recall_pct": _percent(c["events_detected"], c["n_events"]),
        "far_pct": _percent(c["fp"], c["tn"] + c["fp"]),
        "false_alarms_per_min": np.where(c["no_contact_seconds"] > 0,
                                         c["false_alarms"] / np.maximum(c["no_contact_seconds"], 1e-300) * 60.0,
                                         math.nan),
        "dd_ms": _percent(c["onset_delay_sum"] * 10.0, c["onsets_detected"]),  # 1000 * sum / count
    }


def curve_points(curve: OperatingCurve, names: Sequence[str] | None = None) -> list[dict[str, float]]:
    """The pooled figures at every threshold of ``curve`` (over ``names``, default all): JSON-ready points."""
    figures = counts_figures(curve.pooled(names))
    points = []
    for k, threshold in enumerate(curve.thresholds):
        point = {"threshold": None if math.isinf(threshold) else threshold}
        point.update({key: float(values[k]) for key, values in figures.items()})
        points.append(point)
    return points


def pareto(far: np.ndarray, dfr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The curve's lower front: indices of the points no other point beats on both FAR and DFR, by FAR.

    Returns (indices, FAR, DFR) with FAR increasing and DFR strictly decreasing.
    """
    far, dfr = np.asarray(far, float), np.asarray(dfr, float)
    valid = np.flatnonzero(~np.isnan(far) & ~np.isnan(dfr))
    order = valid[np.lexsort((dfr[valid], far[valid]))]
    kept, best = [], math.inf
    for i in order:
        if dfr[i] < best:
            kept.append(i)
            best = dfr[i]
    kept = np.asarray(kept, dtype=np.int64)
    return kept, far[kept], dfr[kept]


def figures_at_far(points: Sequence[dict[str, float]], far: float) -> dict[str, float]:
    """DFR (%) and DD (ms) at false-alarm rate ``far`` (%), linear between the Pareto points around it.

    Below the lowest FAR of the front the value is NaN; above its highest, that point's.
    """
    front, x, y = pareto([p["far_pct"] for p in points], [p["dfr_pct"] for p in points])
    if front.size == 0 or far < x[0]:
        return {"dfr_pct": math.nan, "dd_ms": math.nan}
    dd = np.array([points[i]["dd_ms"] for i in front])
    if far >= x[-1]:
        return {"dfr_pct": float(y[-1]), "dd_ms": float(dd[-1])}
    upper = int(np.searchsorted(x, far, side="right"))
    lower = upper - 1
    w = (far - x[lower]) / (x[upper] - x[lower])
    dd_lower, dd_upper = dd[lower], dd[upper]
    if math.isnan(dd_lower) or math.isnan(dd_upper):  # a never-on end has no delay: take the other end's
        delay = dd_upper if math.isnan(dd_lower) else dd_lower
    else:
        delay = (1 - w) * dd_lower + w * dd_upper
    return {"dfr_pct": float((1 - w) * y[lower] + w * y[upper]), "dd_ms": float(delay)}


def partial_auc(points: Sequence[dict[str, float]], max_far: float = PAUC_FAR) -> float:
    """Area under 1 - DFR against FAR for FAR in [0, ``max_far``] %, over ``max_far`` x 100 %: 1 is perfect."""
    front, x, y = pareto([p["far_pct"] for p in points], [p["dfr_pct"] for p in points])
    if front.size == 0 or x[0] > 0:
        return math.nan
    inside = x < max_far
    xs = np.r_[x[inside], max_far]
    ys = np.r_[y[inside], figures_at_far(points, max_far)["dfr_pct"]]
    area = float(np.sum(np.diff(xs) * (100.0 - (ys[1:] + ys[:-1]) / 2.0)))
    return area / (max_far * 100.0)


def curve_summary(points: Sequence[dict[str, float]], target_far: float | None = None) -> dict[str, float]:
    """The named figures of a curve: ``dfr_at_far<x>_pct`` (%) and ``dd_at_far<x>_ms`` (ms) at every FAR
    of `FAR_LEVELS` (``x`` its name: 0.1, 0.5, 1, 2), ``pauc_far2`` and, with ``target_far``, the oracle
    point ``oracle_dfr_pct`` / ``oracle_dd_ms`` there."""
    out = {}
    for far, name in FAR_LEVELS.items():
        at = figures_at_far(points, far)
        out[f"dfr_at_far{name}_pct"] = at["dfr_pct"]
        out[f"dd_at_far{name}_ms"] = at["dd_ms"]
    out["pauc_far2"] = partial_auc(points)
    if target_far is not None:
        at = figures_at_far(points, target_far)
        out["oracle_dfr_pct"], out["oracle_dd_ms"] = at["dfr_pct"], at["dd_ms"]
    return out


def choose_threshold(points: Sequence[dict[str, float]], target_far: float) -> tuple[dict[str, float], str]:
    """The point of a (training-side) curve that `tuning.choose` picks: lowest DFR with FAR <= target."""
    from contactbench.compare.tuning import SweepPoint, choose

    sweep = [SweepPoint(scale=math.inf if p["threshold"] is None else p["threshold"], acc=math.nan,
                        dfr=p["dfr_pct"], far=p["far_pct"], dd=p["dd_ms"], missed_onsets=0,
                        false_alarms_per_min=p["false_alarms_per_min"]) for p in points]
    chosen, criterion = choose(sweep, target_far=target_far)
    return points[sweep.index(chosen)], criterion


def average_curves(curves: Sequence[Sequence[dict[str, float]]], grid: Sequence[float] | None = None) -> list[dict]:
    """Vertical average of several curves (folds): mean DFR and DD at a grid of FAR (%) values."""
    grid = np.r_[0.0, np.geomspace(0.01, 100.0, 61)] if grid is None else np.asarray(grid, float)
    out = []
    for far in grid:
        values = [figures_at_far(points, float(far)) for points in curves]
        dfr = [v["dfr_pct"] for v in values if not math.isnan(v["dfr_pct"])]
        dd = [v["dd_ms"] for v in values if not math.isnan(v["dd_ms"])]
        if len(dfr) == len(values):
            out.append({"threshold": None, "far_pct": float(far), "dfr_pct": float(np.mean(dfr)),
                        "dd_ms": float(np.mean(dd)) if dd else math.nan})
    return out


def choose_on_training_side(detector: Detector, train: Sequence[Recording], target_far: float, *, seed: int = 0,
                            allowable_delay: float = DEFAULT_ALLOWABLE_DELAY) -> dict[str, Any] | None:
    """A fitted learned detector's contact threshold for ``target_far`` (%), chosen on its training side only.

    On the validation recordings it held out of its weights when it has some (a network's
    early-stopping recordings), else by cross-fitting: a clone fitted on a seeded two thirds of
    ``train`` is swept on the other third. The point is chosen as `tuning.choose` does (lowest
    DFR with FAR <= target). Returns the operating point (``threshold``, its training-side
    ``far_pct``/``dfr_pct``/``dd_ms``, ``chosen_on``, ``criterion``), or None when the training
    side is too small to hold anything out. Never sees a test recording.
    """
    from contactbench.data.errors import DetectorError

    held = set(detector.validation_recordings)
    if held:
        on = [r for r in train if r.name in held]
        model, how = detector, "validation recordings"
    else:
        if len(train) < 2:
            return None
        picked = np.random.default_rng(seed).choice(len(train), max(1, round(len(train) / 3)), replace=False)
        on = [r for i, r in enumerate(train) if i in picked]
        try:
            model = detector.clone().set_params(contact_threshold=None).fit([r for i, r in enumerate(train)
                                                                             if i not in picked])
        except DetectorError:
            return None
        how = "cross-fit"
    curve = operating_curve(model, on, allowable_delay=allowable_delay)
    if curve is None or len(curve.thresholds) < 2:
        return None
    point, criterion = choose_threshold(curve_points(curve)[1:], target_far)  # the never-on anchor is no threshold
    return {"parameter": "contact_threshold", "threshold": point["threshold"], "far_pct": point["far_pct"],
            "dfr_pct": point["dfr_pct"], "dd_ms": point["dd_ms"],
            "chosen_on": f"{how}: {', '.join(sorted(r.name for r in on))}", "criterion": criterion}
