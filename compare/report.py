"""Reports of a run: the paper-style table, figures, machine-readable metrics.

`write_report` turns job results into ``report.md``, a self-contained
``report.html`` (figures inlined as PNG data URIs: opens offline),
``metrics.json``, ``metrics.csv`` (one row per detector x fold x metric) and
``figures/*.png``. Figures per detector are pooled over all test recordings of
all folds; 95 % intervals come from a seeded bootstrap over test recordings.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.compare.localisation import localisation_markdown
from contactbench.compare.metrics import ContactCounts, GestureCounts, IsolationCounts, pool
from contactbench.compare.provenance import code_version, recording_index
from contactbench.compare.results import JobResult, RecordingScore
from contactbench.compare.statistics import INTERVALS, bootstrap_intervals
from contactbench.data.atomic import atomic_output, write_json
from contactbench.data.recording import GESTURES

TABLE_COLUMNS = (
    ("acc_pct", "ACC %", max), ("dfr_pct", "DFR %", min), ("event_recall_pct", "recall %", max),
    ("missed_onsets", "missed", min), ("far_pct", "FAR %", min), ("dd_ms", "DD ms", min),
    ("rd_ms", "RD ms", min), ("false_alarms_per_min", "FA/min", min),
    ("gesture_acc_pct", "gesture ACC %", max), ("gesture_event_acc_pct", "per-touch ACC %", max),
    ("gesture_error_ST_pct", "ST err %", min), ("gesture_error_P_pct", "P err %", min),
    ("gesture_error_G_pct", "G err %", min), ("isolation_acc_pct", "isolation %", max),
)
SCHOOLS = ("model-based", "learned", "baseline")
#: A detector on for more than this share of the scored no-contact time (FAR, %) is degenerate.
DEGENERATE_FAR = 50.0


def _figures(contact: list[ContactCounts], gesture: list[GestureCounts],
             isolation: Sequence[IsolationCounts] = ()) -> dict[str, float]:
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


def group_figures(recordings: Sequence[RecordingScore], group_of: Callable[[RecordingScore | str], str | None], *,
                  by_name: bool = True) -> dict[str, dict[str, float]]:
    """Pooled figures per group of test recordings, groups in first-seen order (None: left out).

    ``group_of`` gets each recording's name (``by_name``) or its whole `RecordingScore`.
    """
    members: dict[str, list[RecordingScore]] = {}
    for rec in recordings:
        group = group_of(rec.name if by_name else rec)
        if group is not None:
            members.setdefault(group, []).append(rec)
    return {group: _figures([r.contact for r in chosen], [r.gesture for r in chosen if r.gesture is not None],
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
    from contactbench.compare.operating import average_curves
    from contactbench.compare.statistics import seed_spread, two_level_intervals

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
    from contactbench.compare.operating import average_curves, curve_points, curve_summary

    recordings = [rec for job in jobs for rec in job.recordings]
    contact = [rec.contact for rec in recordings]
    gesture = [rec.gesture for rec in recordings]
    present = [g for g in gesture if g is not None]
    folds = {}
    for job in jobs:
        folds[job.fold] = _figures([r.contact for r in job.recordings],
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
    figures = _figures(contact, present, isolated)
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


# ------------------------------------------------------------------ figures
def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Colour families of the schools in the DET figure (matplotlib colour maps).
SCHOOL_COLOURS = {"model-based": "Blues", "learned": "Oranges", "baseline": "Greens"}
#: Rates (%) a DET axis spans and marks (normal-deviate axes clip 0 and 100 % to its ends).
DET_TICKS = (0.01, 0.1, 0.5, 1, 2, 5, 10, 20, 40, 60, 80, 95, 99)


def figure_det(rows, target_far: float | None = None) -> bytes | None:
    """DET curves: miss rate (DFR) against false-alarm rate on normal-deviate axes (NIST's DET convention).

    One line per detector (its test-side curve's Pareto front, folds averaged vertically), the schools
    in two colour families (the vendor baseline in a third), each detector's point at its
    training-chosen threshold as a dot; the target FAR as a dashed line. The legend sits beside the axes.
    """
    from scipy.stats import norm

    curved = [row for row in rows if row.get("det_curve")]
    if not curved:
        return None
    from contactbench.compare.operating import pareto

    plt = _pyplot()
    low, high = DET_TICKS[0] / 100, DET_TICKS[-1] / 100

    def deviate(percent):
        return norm.ppf(np.clip(np.asarray(percent, float) / 100.0, low, high))

    fig, ax = plt.subplots(figsize=(10, 6), constrained_layout=True)
    by_school: dict[str, list[dict]] = {}
    for row in curved:
        by_school.setdefault(row["family"], []).append(row)
    for school, members in by_school.items():
        cmap = plt.get_cmap(SCHOOL_COLOURS.get(school, "Greys"))
        for i, row in enumerate(sorted(members, key=lambda r: r["detector"])):
            colour = cmap(0.45 + 0.5 * (i + 1) / (len(members) + 1))
            points = row["det_curve"]
            _, far, dfr = pareto([p["far_pct"] for p in points], [p["dfr_pct"] for p in points])
            label = f"{row['detector']} ({school})" + (" (degenerate)" if row.get("degenerate") else "")
            ax.plot(deviate(far), deviate(dfr), "-", lw=1.6, color=colour, label=label, drawstyle="default")
            chosen = row["figures"]
            ax.plot(deviate(chosen["far_pct"]), deviate(chosen["dfr_pct"]), "o", ms=6, color=colour,
                    markeredgecolor="black", markeredgewidth=0.6)
    if target_far is not None:
        ax.axvline(float(deviate(target_far)), color="grey", ls="--", lw=1, label=f"target FAR {target_far:g} %")
    ax.plot([], [], "o", color="white", markeredgecolor="black", label="at the training-chosen threshold")
    ticks = deviate(DET_TICKS)
    labels = [f"{t:g}" for t in DET_TICKS]
    ax.set_xticks(ticks, labels)
    ax.set_yticks(ticks, labels)
    ax.set_xlim(ticks[0], ticks[-1])
    ax.set_ylim(ticks[0], ticks[-1])
    ax.set_xlabel("false alarm rate FAR (%, normal-deviate scale)")
    ax.set_ylabel("miss rate DFR (%, normal-deviate scale)")
    ax.set_title("DET curves on the test recordings (lower left is better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _png(fig)


def oracle_bound(results, data_roots: Sequence[str], seed: int = 0) -> list[float] | None:
    """Mean over folds of the truth oracle's accuracy since onset (`compare.oracle`), None without sim truth."""
    from contactbench.compare.oracle import oracle_since_onset
    from contactbench.data.errors import ContactbenchError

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


def figure_since_onset(rows, bound: list[float] | None) -> bytes | None:
    """Gesture accuracy against time since onset, per classifying detector, beside the oracle bound."""
    from contactbench.compare.metrics import ONSET_BIN

    curves = [r for r in rows if r.get("since_onset") and not all(math.isnan(v) for v in r["since_onset"])]
    if not curves:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    bins = len(curves[0]["since_onset"])
    x = 1000 * ONSET_BIN * np.arange(1, bins + 1)
    cmap = plt.get_cmap("tab20")
    for i, row in enumerate(curves):
        ax.plot(x, row["since_onset"], marker="o", ms=3, lw=1, color=cmap(i % 20), label=row["detector"])
    if bound is not None:
        ax.plot(x, bound, color="black", lw=2.5, ls="--", label="oracle on true tau_ext (touch known)")
    ax.set_xlabel("time since the touch's onset (ms, end of each bin)")
    ax.set_ylabel("gesture accuracy in the bin (%)")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _png(fig)


def figure_delays(rows) -> bytes:
    """Onset delay of detected contact events, per detector."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.5), constrained_layout=True)
    data = [row["onset_delays_ms"] or [math.nan] for row in rows]
    ax.boxplot(data, orientation="horizontal", showfliers=False)
    ax.set_yticks(range(1, len(rows) + 1), [row["detector"] for row in rows], fontsize=8)
    ax.axvline(rows[0]["allowable_delay_s"] * 1000, color="red", ls="--", lw=1, label="allowable delay")
    ax.set_xlabel("onset delay of detected events (ms)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _png(fig)


def figure_latency(rows) -> bytes:
    """Streaming latency per update against the 200 Hz and 1 kHz budgets (log scale)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.5), constrained_layout=True)
    medians = [row["cost"]["stream_latency_median_us"] for row in rows]
    p99 = [row["cost"]["stream_latency_p99_us"] for row in rows]
    y = np.arange(len(rows))
    ax.barh(y, medians, color="tab:blue", label="median")
    ax.scatter(p99, y, color="black", marker="|", s=80, label="p99")
    ax.axvline(5000, color="orange", ls="--", label="200 Hz budget (5 ms)")
    ax.axvline(1000, color="red", ls="--", label="1 kHz budget (1 ms)")
    ax.set_xscale("log")
    ax.set_yticks(y, [row["detector"] for row in rows], fontsize=8)
    ax.set_xlabel("time per update (us)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _png(fig)


def figure_confusions(rows, key: str = "confusion", labels: dict[int, str] | None = None) -> bytes | None:
    """Confusion matrices (rows true, columns predicted) of the detectors that have one under ``key``:
    gestures (default) or touched bodies (``"link_confusion"``)."""
    classified = [row for row in rows if row.get(key) is not None and np.sum(row[key]) > 0]
    if not classified:
        return None
    names = labels or GESTURES
    plt = _pyplot()
    columns = min(4, len(classified))
    lines = math.ceil(len(classified) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(3.2 * columns, 3.0 * lines), constrained_layout=True,
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, row in zip(axes.ravel(), classified):
        matrix = np.asarray(row[key], dtype=float)
        labels = [names.get(i, str(i)) for i in range(matrix.shape[0])]
        used = np.flatnonzero(matrix.sum(axis=0) + matrix.sum(axis=1))
        matrix = matrix[np.ix_(used, used)]
        share = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
        ax.axis("on")
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        ax.set_xticks(range(used.size), [labels[i] for i in used], fontsize=7)
        ax.set_yticks(range(used.size), [labels[i] for i in used], fontsize=7)
        for i in range(used.size):
            for j in range(used.size):
                ax.text(j, i, f"{share[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if share[i, j] > 0.5 else "black")
        ax.set_title(row["detector"], fontsize=8)
    return _png(fig)


def figure_timeline(results, data_roots: Sequence[str]) -> bytes | None:
    """One test recording: joint torques, true contact and gesture, every detector's decisions."""

    lines = [r for r in results if r.timeline is not None]
    if not lines:
        return None
    name = lines[0].timeline.recording
    lines = list({r.detector: r for r in reversed(lines) if r.timeline.recording == name}.values())[::-1]  # 1 seed
    dataset, _ = recording_index(data_roots)[name]
    recording = dataset.load(name)
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 3 + 0.22 * len(lines)), sharex=True,
                                      gridspec_kw={"height_ratios": [2, 1 + 0.12 * len(lines)]},
                                      constrained_layout=True)
    signal = recording.tau_ext if recording.tau_ext is not None else recording.tau_J - recording.tau_J[0]
    for joint in range(min(4, recording.n_joints)):
        top.plot(recording.t, signal[:, joint], lw=0.8, label=f"tau_ext j{joint + 1}")
    top.fill_between(recording.t, *top.get_ylim(), where=recording.contact == 1, color="grey", alpha=0.2,
                     label="true contact")
    top.set_ylabel("Nm")
    top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    top.set_title(f"{name}: true contact (shaded) and each detector's decisions (gesture colour)")
    cmap = plt.get_cmap("tab10")
    # without gesture labels the truth row is contact alone (drawn and named as "contact", never as a gesture id)
    truth_gesture = (recording.gesture if recording.gesture is not None
                     else np.where(recording.contact == 1, -1, 0))
    rows = [("truth", recording.contact, truth_gesture)]
    rows += [(r.detector, np.asarray(r.timeline.contact), np.asarray(r.timeline.gesture)) for r in lines]
    for i, (label, contact, gesture) in enumerate(rows):
        level = len(rows) - i
        for g in np.unique(gesture[contact == 1]):
            mask = (contact == 1) & (gesture == g)
            bottom.scatter(recording.t[mask], np.full(mask.sum(), level), s=2, marker="s",
                           color="black" if g < 0 else cmap(int(g)))
    bottom.set_yticks(range(len(rows), 0, -1), [r[0] for r in rows], fontsize=7)
    bottom.set_xlabel("time (s)")
    shown = sorted({int(g) for _, contact, gesture in rows for g in np.unique(gesture[contact == 1])})
    handles = [plt.Line2D([], [], ls="", marker="s", color="black" if g < 0 else cmap(g),
                          label="contact" if g < 0 else GESTURES.get(g, str(g))) for g in shown]
    if handles:
        bottom.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0,
                      title="decision", title_fontsize=7)
    return _png(fig)


# ------------------------------------------------------------------ documents
COST_NOTE = (
    "Real-time factor: process() seconds per second of test recording (wall time; below 1 is faster than real "
    "time). Update latency: one update() call alone, over up to 300 updates of a test recording after "
    "min(N/2, 100) warm-up updates (compilation and first-call caches left out), median and p99; CPU time is "
    "the process's (all threads), wall time also counts whatever else the machine ran meanwhile, so on a shared "
    "machine its p99 is scheduling, not the detector (`compare bench` measures on an idle one). Several folds: "
    "medians of medians, the largest p99.")


def _cpu_latency(jobs) -> dict[str, float]:
    """The update CPU-time figures of a detector's jobs (left out when a cached job predates them)."""
    if any(j.stream_cpu_p99_us is None for j in jobs):
        return {}
    return {"stream_cpu_median_us": float(np.median([j.stream_cpu_median_us for j in jobs])),
            "stream_cpu_p99_us": float(np.max([j.stream_cpu_p99_us for j in jobs]))}


def _factor(value: float | None) -> str:
    """A real-time factor with three significant digits (an observer's is about 1e-3: '0.00' would hide it)."""
    return "-" if value is None or math.isnan(value) else f"{value:.3g}"


def _fmt(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return "-" if math.isnan(value) else f"{value:.2f}"
    return str(value)


def _best(rows, key, choose):
    """Best value of a column over the non-degenerate rows (None when none has it)."""
    values = [row["figures"].get(key, math.nan) for row in rows if not row.get("degenerate")]
    values = [v for v in values if not math.isnan(v)]
    return choose(values) if values else None


def _interval(row, key) -> tuple[float, float] | None:
    value = row["interval95"].get(key)
    return (value[0], value[1]) if value else None


def _value(value: float, unit: str) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.2f}{' ms' if unit == 'ms' else ' %'}"


def _answer_markdown(result: dict[str, Any]) -> tuple[str, str]:
    """The paired answer (`statistics.paired_answer`) as a table and its sentences."""
    from contactbench.compare.statistics import comparison_sentence

    target = result["target_far"]
    at = (f"at target FAR {target:g} % (each at its threshold chosen on its training side)" if target is not None
          else "at their default operating points (argmax, default scales)")
    lines = ["| metric | model-based | learned | vendor baseline | model-based - learned [95 %] | Wilcoxon p | "
             "Holm p | paired verdict |", "|" + "---|" * 8]
    sentences = []
    for group, entry in result["groups"].items():
        reps = entry["representatives"]
        comparisons = {c["metric"]: c for c in entry["comparisons"] or []}
        for key, title, better, unit in entry["metrics"]:
            cells = [f"{_md(reps[s]['detector'])} {_value(entry['values'][s][key], unit)}" if s in reps else "-"
                     for s in SCHOOLS]
            c = comparisons.get(key)
            if c is None or math.isnan(c["difference"]):
                cells += ["-", "-", "-", "-"]
            else:
                low, high = c["interval95"]
                cells += [f"{c['difference']:+.2f} [{low:+.2f}, {high:+.2f}]", f"{c['p']:.3g}", f"{c['p_holm']:.3g}",
                          "separated" if c["separated"] else "not separated"]
            lines.append(f"| {group}: {title} ({better} is better) | " + " | ".join(cells) + " |")
        if not reps or not entry["metrics"]:  # e.g. test recordings without a touch: no headline figure at all
            sentences.append(f"{group.capitalize()}: no detector has a headline figure on this test side, "
                             "so there is nothing to compare.")
            continue
        named = [f"{school} {_md(reps[school]['detector'])}" for school in SCHOOLS if school in reps]
        _, first, first_better, _ = entry["metrics"][0]
        how = (f"chosen on the training side by {result['criterion']}" if entry["selection"] == "training side"
               else f"chosen on the {entry['selection']}: each school's detector with the "
                    f"{'highest' if first_better == 'higher' else 'lowest'} {first} there, an optimistic pick")
        sentences.append(f"{group.capitalize()}: the representatives are {', '.join(named)} ({how}).")
        a, b = reps.get("model-based"), reps.get("learned")
        if a and b:
            sentences += [comparison_sentence(_md(a["detector"]), _md(b["detector"]), c, at)
                          for c in entry["comparisons"]]
        else:
            only = a or b
            if only is not None:
                school = "model-based" if a else "learned"
                key, title, _, unit = entry["metrics"][0]
                sentences.append(f"Only the {school} school has a detector for {group} here "
                                 f"({_md(only['detector'])}: {title} {_value(entry['values'][school][key], unit)}); "
                                 "nothing to compare it with.")
        if "baseline" in reps and entry["metrics"]:
            sentences.append(_baseline_sentence(reps, entry))
    levels = result.get("far_levels")
    if levels:
        contact = result["groups"]["contact"]["representatives"]
        words = []
        for school in ("model-based", "learned"):
            fars = [f"{lv['far_pct']:g}" for lv in levels if lv["lower"] == school]
            if fars:
                words.append(f"{_md(contact[school]['detector'])}'s at FAR {', '.join(fars)} %")
        if words:
            change = ("the answer changes between FAR 0.1 % and 2 %" if result.get("far_levels_change")
                      else "the answer is the same from FAR 0.1 % to 2 %")
            sentences.append(f"On the test-side curves (oracle operating points, pooled) the lower DFR is "
                             f"{'; '.join(words)}: {change}.")
    return "\n".join(lines), " ".join(sentences)


def _beaten_by(value: float, others: dict[str, float], better: str) -> list[str]:
    """The names in ``others`` whose figure ``value`` beats (strictly; NaN beats and is beaten by nothing)."""
    return [name for name, other in others.items() if not math.isnan(value) and not math.isnan(other)
            and value != other and (value > other) == (better == "higher")]


def _baseline_sentence(reps: dict[str, Any], entry: dict[str, Any]) -> str:
    """The vendor baseline beside the schools' representatives on every headline metric: which it beats.

    The representatives are never called best: where the baseline beats both on the first headline
    metric, the sentence says that neither school beats the vendor's own detector there.
    """
    name = _md(reps["baseline"]["detector"])
    schools = [s for s in ("model-based", "learned") if s in reps]
    parts, first_beaten = [], []
    for i, (key, title, better, unit) in enumerate(entry["metrics"]):
        base = entry["values"]["baseline"][key]
        if math.isnan(base):
            continue
        beaten = _beaten_by(base, {_md(reps[s]["detector"]): entry["values"][s][key] for s in schools}, better)
        parts.append(f"{title} {_value(base, unit)}" + (f" (better than {' and '.join(beaten)})" if beaten else ""))
        if i == 0:
            first_beaten = beaten
    if not parts:
        return f"The vendor baseline {name} has no headline figure here."
    text = f"The vendor baseline {name}: {'; '.join(parts)}."
    if schools and len(first_beaten) == len(schools):
        text += (f" On {entry['metrics'][0][1]} no school's representative beats the vendor's own detector "
                 "on these recordings.")
    return text


def _md(text: Any) -> str:
    """Text for a Markdown table or line: no HTML, no cell breaks (names may come from files and plugins)."""
    return html.escape(" ".join(str(text).split())).replace("|", "&#124;").replace("`", "&#96;")


def table_markdown(rows) -> str:
    """The paper-style results table, model-based and learned side by side, best per column in bold."""
    best = {key: _best(rows, key, choose) for key, _, choose in TABLE_COLUMNS}
    header = "| detector | family | " + " | ".join(title for _, title, _ in TABLE_COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(TABLE_COLUMNS) + 2)]
    for row in sorted(rows, key=lambda r: (r["family"], r["detector"])):
        cells = []
        for key, _, _ in TABLE_COLUMNS:
            value = row["figures"].get(key, math.nan)
            text = _fmt(value)
            bold = best[key] is not None and value == best[key] and not row.get("degenerate")
            cells.append(f"**{text}**" if bold else text)
        name = _md(row["detector"]) + (f" (degenerate: {_md(row['degenerate'])})" if row.get("degenerate") else "")
        lines.append(f"| {name} | {_md(row['family'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def settings_markdown(results, config, code: str) -> str:
    """What produced the figures: seeds, budgets, tuned scales, target FAR, the code version ``code``."""
    lines = ["| setting | value |", "|---|---|",
             f"| protocol | {_md(config.protocol)} |", f"| data | {_md(config.data)} |",
             f"| seed | {config.seed} |",
             f"| training seeds | {', '.join(map(str, getattr(config, 'seeds', None) or [config.seed]))} |",
             f"| target FAR for tuning | "
             f"{'-' if config.target_far is None else _fmt(float(config.target_far)) + ' %'} |",
             f"| code version | {_md(code)} |"]
    epochs = sorted({int(r.params["max_epochs"]) for r in results if "max_epochs" in r.params})
    if epochs:
        lines.append(f"| learned training budget (max epochs, early stopping) | {', '.join(map(str, epochs))} |")
    overrides = {k: v for k, v in (config.params or {}).items() if v}
    if overrides:
        lines.append(f"| parameter overrides | {_md(overrides)} |")
    chosen = [r for r in results if r.operating and r.operating.get("parameter") == "contact_threshold"]
    if chosen:
        lines.append("| learned contact thresholds (chosen on the training side) | " + "; ".join(
            f"{_md(r.detector)} ({_md(r.fold)}{_seed_label(r)}) {r.operating['threshold']:.4g}" for r in chosen) + " |")
    lines.append(f"| school representatives chosen by | {_md(getattr(config, 'criterion', 'dfr'))} |")
    tuned = [r for r in results if r.tuned_threshold_scale is not None]
    if tuned:
        lines.append("| tuned threshold scales | " + "; ".join(
            f"{_md(r.detector)} ({_md(r.fold)}) {r.tuned_threshold_scale:.3g}" for r in tuned) + " |")
    return "\n".join(lines)


def _seed_label(result) -> str:
    """", seed N" for a job of a detector with a training seed, else ""."""
    return f", seed {result.params['seed']}" if "seed" in result.params else ""


def write_metrics(out: Path, rows, results) -> None:
    """``metrics.json`` (everything) and ``metrics.csv`` (detector, fold, metric, value)."""
    write_json(out / "metrics.json", {"detectors": rows, "jobs": [
        {k: v for k, v in r.to_dict().items() if k != "timeline"} for r in results]})
    with atomic_output(out / "metrics.csv") as tmp, open(tmp, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["detector", "fold", "metric", "value"])
        for row in rows:
            for fold, figures in {**row["folds"], "all": row["figures"]}.items():
                for metric, value in figures.items():
                    writer.writerow([row["detector"], fold, metric, value])
            for metric, value in row["cost"].items():
                writer.writerow([row["detector"], "all", metric, value])


def write_report(out: Path, results, config, code: str | None = None) -> None:
    """All report files of a run into ``out``; ``code`` is the code version that ran it (default: this one)."""
    if code is None:
        code = code_version()
    rows = summarise(results, seed=config.seed, target_far=config.target_far)
    write_metrics(out, rows, results)
    roots = [*config.train, *config.test] or [config.data]
    figures = {
        "det": ("Miss rate against false-alarm rate (DET curves, test side)", figure_det(rows, config.target_far)),
        "delays": ("Onset delays of detected events", figure_delays(rows)),
        "latency": ("Streaming latency against real-time budgets", figure_latency(rows)),
        "confusion": ("Gesture confusion matrices", figure_confusions(rows)),
        "isolation": ("Touched body named per touch (rows true, columns named)",
                      figure_confusions(rows, "link_confusion", {0: "none", **{b: f"L{b}" for b in range(1, 10)}})),
        "since_onset": ("Gesture accuracy against time since onset",
                        figure_since_onset(rows, oracle_bound(results, roots, config.seed))),
        "timeline": ("A test recording, decision by decision", figure_timeline(results, roots)),
    }
    (out / "figures").mkdir(exist_ok=True)
    for key, (_, png) in figures.items():
        if png is not None:
            with atomic_output(out / "figures" / f"{key}.png") as tmp:
                tmp.write_bytes(png)
    allowance = rows[0]["allowable_delay_s"] * 1000
    intro = (f"Protocol {_md(config.protocol)} on {_md(config.data)}; {len(rows)} detectors, "
             f"{len({r.fold for r in results})} fold(s); A = {allowance:.0f} ms; figures pooled over all test "
             "recordings (gesture figures over samples in true and predicted contact).")
    cost = "\n".join(
        f"| {_md(r['detector'])} | {r['cost']['fit_seconds']:.1f} | {_factor(r['cost']['real_time_factor'])} | "
        f"{r['cost'].get('stream_cpu_median_us', math.nan):.0f} | {r['cost'].get('stream_cpu_p99_us', math.nan):.0f} | "
        f"{r['cost']['stream_latency_median_us']:.0f} | {r['cost']['stream_latency_p99_us']:.0f} |" for r in rows)
    intervals = "\n".join(
        f"| {_md(r['detector'])} | " + " | ".join(
            f"{v[0]:.2f}-{v[1]:.2f}" if (v := r["interval95"].get(k)) else "-"
            for k in INTERVALS) + " |" for r in rows)
    from contactbench.compare.statistics import paired_answer

    criterion = getattr(config, "criterion", "dfr")
    table, verdict = (_answer_markdown(paired_answer(rows, results, target_far=config.target_far, seed=config.seed,
                                                     criterion=criterion)) if rows else ("", ""))
    sections = [
        ("Answer", table, verdict + " One representative per school, chosen before the test side is seen "
         "(degenerate detectors left out); a difference is that of the two pooled figures, its 95 % interval a "
         "paired bootstrap (the test recordings resampled together for both), with the Wilcoxon signed-rank "
         "test of the per-recording differences and Holm's correction over the headline metrics; 'separated' "
         "needs both the corrected p < 0.05 and an interval without 0. The best per "
         "metric is in bold in the results table."),
        ("Operating points", operating_markdown(rows, config.target_far), _OPERATING_NOTE),
        ("Results", table_markdown(rows), _degenerate_note(rows)),
        ("Over training seeds", seeds_markdown(rows),
         "Each figure of a detector with a random part: mean +- sample standard deviation [min, max] over its "
         "training seeds (the other tables show the mean; their 95 % intervals resample seeds, then recordings)."),
        ("Static against moving test recordings", motion_markdown(rows),
         "Test recordings whose name holds '-move-' are touched while the arm moves (the motion protocol)."),
        ("95 % bootstrap intervals over test recordings",
         "| detector | " + " | ".join(INTERVALS.values()) + " |\n|" + "---|" * (len(INTERVALS) + 1)
         + "\n" + intervals, ""),
        ("Compute cost",
         "| detector | fit s | real-time factor | update CPU median us | update CPU p99 us | update wall median us "
         "| update wall p99 us |\n|---|---|---|---|---|---|---|\n" + cost, COST_NOTE),
        ("Where on the body: touched body, contact point and force direction", localisation_markdown(results),
         "Body: one named body per touch (the majority of its decisions); a learned link head can name only the "
         "bodies its training side touched, scored apart. Point and direction: per simulated touch, the last "
         "decision inside it against the simulator's truth; points only where the named body rides on the true "
         "body's joint."),
        ("Settings", settings_markdown(results, config, code), ""),
    ]
    markdown = [f"# contactbench report: {_md(config.protocol)}", "", intro, ""]
    sections = [section for section in sections if section[1] or section[0] == "Answer"]
    for title, body, note in sections:
        markdown += [f"## {title}", "", body, ""] + ([note, ""] if note else [])
    for key, (title, png) in figures.items():
        if png is not None:
            markdown += [f"## {title}", "", f"![{title}](figures/{key}.png)", ""]
    with atomic_output(out / "report.md") as tmp:
        tmp.write_text("\n".join(markdown))
    with atomic_output(out / "report.html") as tmp:
        tmp.write_text(_html(config, intro, sections, figures))


_OPERATING_NOTE = ("Chosen: the threshold each detector chose on its own training side (model-based: the "
                   "threshold scale on the training recordings; learned: the contact probability on its validation "
                   "recordings, or cross-fitted) and its figures there and on the test side. DFR/DD at FAR x: read "
                   "off the test-side curve (linear between its Pareto points); oracle: exactly at the target FAR "
                   "on the test side, a point no detector could choose without the test labels. pAUC: area under "
                   "1 - DFR for FAR <= 2 %, over its maximum.")


def operating_markdown(rows, target_far: float | None) -> str:
    """Every detector at its training-chosen threshold and read off its test-side curve at fixed FARs."""
    curved = [r for r in rows if r.get("det_curve")]
    if not curved:
        return ""
    from contactbench.compare.operating import FAR_LEVELS

    levels = [f"| DFR@{name} % | DD@{name} % ms " for name in FAR_LEVELS.values()]
    head = ("| detector | family | chosen threshold | chosen on | train FAR % | train DFR % | test FAR % | test DFR % "
            "| test DD ms " + "".join(levels) + "| pAUC FAR<=2 % | oracle DFR % | oracle DD ms |")
    lines = [head, "|" + "---|" * (12 + 2 * len(FAR_LEVELS))]
    for row in sorted(curved, key=lambda r: (r["family"], r["detector"])):
        f = row["figures"]
        points = [p for p in (row.get("operating") or {}).values() if p]
        threshold = "; ".join(f"{p['parameter'].split('__')[-1]} {p['threshold']:.4g}" for p in points) or "default"
        where = "; ".join(str(p["chosen_on"]).split(":")[0] for p in points) or "-"
        train = [_fmt(float(np.mean([p[k] for p in points]))) if points else "-" for k in ("far_pct", "dfr_pct")]
        keys = ("far_pct", "dfr_pct", "dd_ms",
                *(f"{kind}_at_far{name}_{unit}" for name in FAR_LEVELS.values()
                  for kind, unit in (("dfr", "pct"), ("dd", "ms"))),
                "pauc_far2", "oracle_dfr_pct", "oracle_dd_ms")
        cells = [threshold, where, *train] + [_fmt(f.get(k, math.nan)) for k in keys]
        if target_far is None:
            cells[-2:] = ["-", "-"]
        lines.append(f"| {_md(row['detector'])} | {_md(row['family'])} | " + " | ".join(_md(c) for c in cells) + " |")
    return "\n".join(lines)


#: Figures of the training-seeds table: (key, title).
SEED_FIGURES = (("acc_pct", "ACC %"), ("dfr_pct", "DFR %"), ("far_pct", "FAR %"), ("dd_ms", "DD ms"),
                ("dfr_at_far1_pct", "DFR@1 % FAR"), ("dd_at_far1_ms", "DD@1 % FAR ms"), ("pauc_far2", "pAUC FAR<=2 %"),
                ("gesture_acc_pct", "gesture ACC %"), ("gesture_event_acc_pct", "per-touch ACC %"))


def seeds_markdown(rows) -> str:
    """Per detector trained once per seed: each figure's mean +- sample sd and [min, max] over the seeds."""
    seeded = [r for r in rows if r.get("training_seeds")]
    if not seeded:
        return ""
    shown = [(k, t) for k, t in SEED_FIGURES if any(not math.isnan(r["figures"].get(f"{k}_mean", math.nan))
                                                      for r in seeded)]
    lines = ["| detector | family | seeds | " + " | ".join(t for _, t in shown) + " |",
             "|" + "---|" * (3 + len(shown))]
    for row in sorted(seeded, key=lambda r: (r["family"], r["detector"])):
        f = row["figures"]
        cells = []
        for key, _ in shown:
            mean, sd = f.get(f"{key}_mean", math.nan), f.get(f"{key}_sd", math.nan)
            cells.append("-" if math.isnan(mean) else
                         f"{mean:.2f} +- {_fmt(sd)} [{_fmt(f[f'{key}_min'])}, {_fmt(f[f'{key}_max'])}]")
        lines.append(f"| {_md(row['detector'])} | {_md(row['family'])} | "
                     f"{', '.join(map(str, row['training_seeds']))} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def motion_markdown(rows) -> str:
    """DFR, event recall, FAR and DD on static against moving test recordings (when a run has both)."""
    mixed = [r for r in rows if r.get("motion_groups")]
    if not mixed:
        return ""
    keys = (("dfr_pct", "DFR %"), ("event_recall_pct", "recall %"), ("far_pct", "FAR %"), ("dd_ms", "DD ms"),
            ("false_alarms_per_min", "FA/min"))
    head = "| detector | family | " + " | ".join(f"{t} static | {t} moving" for _, t in keys) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(keys))]
    for row in sorted(mixed, key=lambda r: (r["family"], r["detector"])):
        groups = row["motion_groups"]
        cells = [_fmt(groups[g].get(k, math.nan)) for k, _ in keys for g in ("static", "moving")]
        lines.append(f"| {_md(row['detector'])} | {_md(row['family'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _degenerate_note(rows) -> str:
    marked = [r for r in rows if r.get("degenerate")]
    if not marked:
        return ""
    return ("Degenerate (never bold): " + "; ".join(f"{_md(r['detector'])}: {_md(r['degenerate'])}" for r in marked)
            + f". A detector is degenerate when it is never on or on for more than {DEGENERATE_FAR:.0f} % "
            "of the scored no-contact time.")


def _markdown_table_html(text: str) -> str:
    lines = [line.strip().strip("|").split("|") for line in text.strip().splitlines()]
    head, body = lines[0], lines[2:]

    def cell(value: str, tag: str) -> str:
        value = value.strip()
        if value.startswith("**") and value.endswith("**"):
            return f"<{tag}><b>{html.escape(html.unescape(value[2:-2]))}</b></{tag}>"
        return f"<{tag}>{html.escape(html.unescape(value))}</{tag}>"

    rows = "".join("<tr>" + "".join(cell(c, "td") for c in line) + "</tr>" for line in body)
    return "<table><thead><tr>" + "".join(cell(c, "th") for c in head) + f"</tr></thead><tbody>{rows}</tbody></table>"


def _html(config, intro, sections, figures) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>contactbench report: {html.escape(config.protocol)}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1200px} table{border-collapse:collapse;font-size:13px}"
        " td,th{border:1px solid #ccc;padding:3px 6px;text-align:right} th{background:#f3f3f3}"
        " td:first-child,th:first-child{text-align:left} img{max-width:100%}</style></head><body>",
        f"<h1>contactbench report: {html.escape(config.protocol)}</h1><p>{html.escape(html.unescape(intro))}</p>",
    ]
    for title, body, note in sections:
        parts.append(f"<h2>{html.escape(title)}</h2>{_markdown_table_html(body) if body else ''}")
        if note:
            parts.append(f"<p>{html.escape(html.unescape(note))}</p>")
    for key, (title, png) in figures.items():
        if png is not None:
            data = base64.b64encode(png).decode()
            parts.append(f"<h2>{html.escape(title)}</h2><img id='fig-{key}' alt='{html.escape(title)}' "
                         f"src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


