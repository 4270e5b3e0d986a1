"""What a run's report shows, computed from its job results: one row of figures per detector.

`summarise` pools each detector's test recordings over its folds (and training seeds) into the
figures, 95 % intervals, operating curves and cost that `compare.report` lays out and
`compare.studies` answers from; `group_figures` pools them per group of recordings (static
against moving, per link, per pose). `oracle_bound` and `timeline_inputs` reload recordings of
the run's datasets (the oracle trains a forest on them). Nothing here draws or writes a page:
`compare.rendering` and `compare.plots` do.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from contactbench.compare.metrics import ContactCounts, GestureCounts, IsolationCounts, pool
from contactbench.compare.operating import average_curves, curve_points, curve_summary
from contactbench.compare.oracle import oracle_since_onset
from contactbench.compare.provenance import recording_index
from contactbench.compare.results import JobResult, RecordingScore, Timeline
from contactbench.compare.statistics import bootstrap_intervals, seed_spread, two_level_intervals
from contactbench.data.errors import ContactbenchError
from contactbench.data.recording import Recording

#: A detector on for more than this share of the scored no-contact time (FAR, %) is degenerate.
DEGENERATE_FAR = 50.0


def pooled_figures(contact: list[ContactCounts], gesture: list[GestureCounts],
                   isolation: Sequence[IsolationCounts] = ()) -> dict[str, float]:
    """The figures of counts pooled over recordings: contact, and gesture and isolation when given."""
    row = pool(contact).summary()
    if gesture:
        row.update(pool(gesture).summary())
    if isolation:
        row.update(pool(list(isolation)).summary())
    return row


MOVING = "-move-"  # the name part of the built-in dataset's recordings in which the arm moves while touched


def motion_group(name: str) -> str:
    """``"moving"`` for a recording in which the arm moves while touched, else ``"static"``."""
    return "moving" if MOVING in name else "static"


def group_figures(recordings: Sequence[RecordingScore], group_of: Callable[[Any], str | None], *,
                  by_name: bool = True) -> dict[str, dict[str, float]]:
    """Pooled figures per group of test recordings, groups in first-seen order (None: left out).

    ``group_of`` gets each recording's name (``by_name``) or its whole `RecordingScore`.
    """
    members: dict[str, list[RecordingScore]] = {}
    for rec in recordings:
        group = group_of(rec.name if by_name else rec)
        if group is not None:
            members.setdefault(group, []).append(rec)
    return {group: pooled_figures([r.contact for r in chosen], [r.gesture for r in chosen if r.gesture is not None],
                                  [r.isolation for r in chosen if r.isolation is not None])
            for group, chosen in members.items()}


def degenerate(contact: ContactCounts) -> str | None:
    """Why pooled decisions are degenerate (never on, or on for most of the no-contact time), else None."""
    if contact.tp + contact.fp == 0 and contact.events_detected == 0 and contact.false_alarms == 0:
        return "never on"
    if contact.far > DEGENERATE_FAR:
        return f"on for {contact.far:.0f} % of the no-contact time"
    return None


def summarise(results: Sequence[JobResult], seed: int = 0, target_far: float | None = None) -> list[dict[str, Any]]:
    """One row per detector: pooled figures, 95 % intervals, per-fold figures, operating curves and cost.

    Each fold's test-side curve (``curve``, its points) adds the figures of `operating.curve_summary`
    to that fold's figures (with ``target_far``, the oracle point there); the detector's own are those
    of its one fold's curve, or of the folds' curves averaged vertically.
    """
    rows = []
    for name in dict.fromkeys(r.detector for r in results):
        jobs = [r for r in results if r.detector == name]
        seeds = sorted({int(j.params["seed"]) for j in jobs if "seed" in j.params})
        if len(seeds) < 2:
            rows.append(_summarise_detector(name, jobs, seed, target_far))
            continue
        per_seed = {s: _summarise_detector(name, [j for j in jobs if j.params.get("seed") == s], seed, target_far)
                    for s in seeds}
        rows.append(_over_seeds(per_seed, jobs, seed))
    return rows


def _over_seeds(per_seed: dict[int, dict[str, Any]], jobs: Sequence[JobResult], seed: int) -> dict[str, Any]:
    """One detector's row over training seeds: every figure the mean over seeds, with ``<figure>_mean``,
    ``_sd``, ``_min`` and ``_max``; the 95 % intervals by the two-level bootstrap (seeds, then recordings)."""
    seeds = list(per_seed)
    rows = list(per_seed.values())

    def spread(tables: list[dict[str, float]]) -> dict[str, float]:
        out: dict[str, float] = {}
        for key in dict.fromkeys(k for table in tables for k in table):
            stats = seed_spread([float(table.get(key, math.nan)) for table in tables])
            out[key] = stats["mean"]
            out.update({f"{key}_{name}": value for name, value in stats.items()})
        return out

    row = dict(rows[0])
    row["figures"] = spread([r["figures"] for r in rows])
    row["folds"] = {fold: spread([r["folds"][fold] for r in rows if fold in r["folds"]]) for fold in rows[0]["folds"]}
    row["seeds"] = {str(s): r["figures"] for s, r in per_seed.items()}
    row["curve"] = {f"{fold}/seed{s}": points for s, r in per_seed.items() for fold, points in r["curve"].items()}
    row["operating"] = {f"{fold}/seed{s}": p for s, r in per_seed.items() for fold, p in r["operating"].items()}
    curves = [r["det_curve"] for r in rows if r.get("det_curve")]
    row["det_curve"] = average_curves(curves) if curves else None
    per_recordings = []
    for s in seeds:
        scored = [rec for job in jobs if job.params.get("seed") == s for rec in job.recordings]
        per_recordings.append(([r.contact for r in scored], [r.gesture for r in scored]))
    row["interval95"] = two_level_intervals(per_recordings, seed)
    marks = [r["degenerate"] for r in rows if r.get("degenerate")]
    row["degenerate"] = f"{marks[0]} (with {len(marks)} of {len(rows)} seeds)" if marks else None
    row["onset_delays_ms"] = [d for r in rows for d in r["onset_delays_ms"]]
    row["cost"] = {**rows[0]["cost"], "fit_seconds": float(np.mean([r["cost"]["fit_seconds"] for r in rows]))}
    for key in ("confusion", "link_confusion"):
        if row.get(key) is not None:
            row[key] = np.sum([r[key] for r in rows if r.get(key) is not None], axis=0).tolist()
    if row.get("since_onset"):
        row["since_onset"] = [seed_spread(values)["mean"] for values in zip(*(r["since_onset"] for r in rows))]
    row["training_seeds"] = seeds
    return row


def _summarise_detector(name: str, jobs: Sequence[JobResult], seed: int, target_far: float | None) -> dict[str, Any]:
    """One detector's row from its jobs of one training seed (one per fold)."""
    recordings = [rec for job in jobs for rec in job.recordings]
    contact = [rec.contact for rec in recordings]
    gesture = [rec.gesture for rec in recordings]
    present = [g for g in gesture if g is not None]
    folds = {}
    for job in jobs:
        folds[job.fold] = pooled_figures([r.contact for r in job.recordings],
                                         [r.gesture for r in job.recordings if r.gesture is not None])
    curves = {job.fold: curve_points(job.curve) for job in jobs if job.curve is not None}
    for fold, points in curves.items():
        folds[fold].update(curve_summary(points, target_far))
    both = list(curves.values())
    det = (both[0] if len(both) == 1 else average_curves(both)) if both else None
    groups = group_figures(recordings, motion_group)
    total_seconds = sum(j.recording_seconds for j in jobs)
    isolated = [r.isolation for r in recordings if r.isolation is not None]
    gestures = pool(present) if present else None
    figures = pooled_figures(contact, present, isolated)
    if det:
        figures.update(curve_summary(det, target_far))
    return {
        "detector": name, "family": jobs[0].family, "figures": figures,
        "curve": curves, "det_curve": det, "operating": {job.fold: job.operating for job in jobs},
        "link_confusion": pool(isolated).confusion.tolist() if isolated else None,
        "degenerate": degenerate(pool(contact)),
        "since_onset": gestures.acc_since_onset() if gestures else None,
        "interval95": bootstrap_intervals(contact, gesture, seed), "folds": folds,
        "motion_groups": groups if len(groups) > 1 else None,
        "confusion": gestures.confusion.tolist() if gestures else None,
        "onset_delays_ms": [1000 * d for c in contact for d in c.event_delays],
        "cost": {
            "fit_seconds": sum(j.fit_seconds for j in jobs),
            "real_time_factor": sum(j.process_seconds for j in jobs) / total_seconds if total_seconds else None,
            "stream_latency_median_us": float(np.median([j.stream_latency_median_us for j in jobs])),
            "stream_latency_p99_us": float(np.max([j.stream_latency_p99_us for j in jobs])),
            **_cpu_latency(jobs),
            "window": jobs[0].window,
        },
        "allowable_delay_s": contact[0].allowable_delay,
    }


def _cpu_latency(jobs) -> dict[str, float]:
    """The update CPU-time figures of a detector's jobs (left out when a cached job predates them)."""
    if any(j.stream_cpu_p99_us is None for j in jobs):
        return {}
    return {"stream_cpu_median_us": float(np.median([j.stream_cpu_median_us for j in jobs])),
            "stream_cpu_p99_us": float(np.max([j.stream_cpu_p99_us for j in jobs]))}


def oracle_bound(results, data_roots: Sequence[str], seed: int = 0) -> list[float] | None:
    """Mean over folds of the truth oracle's accuracy since onset (`compare.oracle`), None without sim truth.

    Reloads each fold's training and test recordings from ``data_roots`` and fits the oracle's forest on them.
    """
    folds = {}
    for job in results:
        if job.classifies_gestures and job.trained_on and job.fold not in folds:
            folds[job.fold] = (job.trained_on, tuple(r.name for r in job.recordings))
    if not folds:
        return None
    try:
        index = recording_index(data_roots)
        load = lambda name: index[name][0].load(name)  # noqa: E731
        curves = []
        for train, test in folds.values():
            train_recs, test_recs = [load(n) for n in train], [load(n) for n in test]
            if any(r.truth is None or r.gesture is None for r in [*train_recs, *test_recs]):
                return None
            curves.append(oracle_since_onset(train_recs, test_recs, source="truth", seed=seed))
    except (ContactbenchError, KeyError):
        return None
    return [float(v) for v in np.mean(curves, axis=0)]


def timeline_inputs(results: Sequence[JobResult],
                    data_roots: Sequence[str]) -> tuple[Recording, dict[str, Timeline]] | None:
    """The test recording of the run's first stored timeline, reloaded from ``data_roots``, and every
    detector's stored decisions on it (the first training seed's), in run order; None when no job stored one."""
    stored = [(r.detector, r.timeline) for r in results if r.timeline is not None]
    if not stored:
        return None
    name = stored[0][1].recording
    shown = list({d: t for d, t in reversed(stored) if t.recording == name}.items())[::-1]  # 1 seed
    dataset, _ = recording_index(data_roots)[name]
    return dataset.load(name), dict(shown)


def _per_detector(results: Sequence[JobResult], part: str) -> dict[str, list[Any]]:
    """Each detector's test-recording scores of one ``part`` (``isolation`` or ``localisation``), for the
    detectors that have any, in first-seen order."""
    out: dict[str, list[Any]] = {job.detector: [] for job in results}
    for job in results:
        out[job.detector] += [getattr(rec, part) for rec in job.recordings if getattr(rec, part) is not None]
    return {name: scores for name, scores in out.items() if scores}


def localisation_figures(results: Sequence[JobResult]) -> dict[str, dict[str, Any]]:
    """Contact-point and force-direction error figures per detector that localises, pooled over its test
    recordings (simulated test touches only); detectors in first-seen order."""
    return {name: sum(errors[1:], errors[0]).summary() for name, errors in _per_detector(results,
                                                                                        "localisation").items()}


def isolation_figures(results: Sequence[JobResult]) -> dict[str, IsolationCounts]:
    """Pooled isolation counts (body per touch) per detector that isolates, over every test recording that names
    touched bodies (real trials and the simulator); detectors in first-seen order."""
    return {name: pool(counts) for name, counts in _per_detector(results, "isolation").items()}


def training_mean(points: Sequence[dict[str, Any]], key: str) -> float:
    """The mean of a figure over a detector's training-side operating points (one per fold and seed)."""
    return float(np.mean([p[key] for p in points]))


def figure_of(figures: dict[str, float] | None, key: str) -> float:
    """A figure of a group's figures (`group_figures`), NaN when the group or the figure is missing."""
    return math.nan if figures is None else float(figures.get(key, math.nan))
