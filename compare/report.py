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

from contactbench.compare.metrics import ContactCounts, GestureCounts, IsolationCounts, mean_ms, pool
from contactbench.compare.provenance import code_version, recording_index
from contactbench.compare.results import JobResult, RecordingScore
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
BOOTSTRAP = 1000
#: Figures with a bootstrap interval (key: title).
INTERVALS = {"acc_pct": "ACC %", "dfr_pct": "DFR %", "event_recall_pct": "event recall %", "far_pct": "FAR %",
             "dd_ms": "DD ms", "gesture_acc_pct": "gesture ACC %", "gesture_event_acc_pct": "per-touch ACC %"}
#: The headline figures of the report's answer (key, title, better).
ANSWER = {
    "contact": (("acc_pct", "ACC %", max), ("dfr_pct", "DFR %", min), ("event_recall_pct", "event recall %", max),
                ("far_pct", "FAR %", min), ("dd_ms", "DD ms", min)),
    "gestures": (("gesture_acc_pct", "gesture ACC %", max), ("gesture_event_acc_pct", "per-touch gesture ACC %", max)),
}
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


def _bootstrap(contact: list[ContactCounts], gesture: list[GestureCounts | None], seed: int) -> dict[str, list[float]]:
    """95 % percentile intervals of `INTERVALS` over `BOOTSTRAP` resamples of the recordings.

    Each resample's figures are those `pool` + ``summary`` give for the resampled recordings, formed
    from per-recording count arrays (integer sums, the same float operations; the mean delay over
    the resample's delays in pick order), so the intervals equal pooling every resample.
    """
    rng = np.random.default_rng(seed)
    n = len(contact)
    scalars = np.array([[c.tp, c.tn, c.fp, c.fn, c.events_detected, c.n_events] for c in contact], dtype=np.int64)
    onset_delays = [np.asarray(c.onset_delays, dtype=float) for c in contact]
    has_gesture = np.array([g is not None for g in gesture])
    traces = np.array([[np.trace(g.confusion), g.confusion.sum(), np.trace(g.event_confusion), g.event_confusion.sum()]
                       if g is not None else [0, 0, 0, 0] for g in gesture], dtype=np.int64)
    picks = np.stack([rng.integers(0, n, n) for _ in range(BOOTSTRAP)])  # one draw per resample, as before
    tp, tn, fp, fn, detected, events = scalars[picks].sum(axis=1).T
    gesture_correct, gesture_total, touch_correct, touch_total = traces[picks].sum(axis=1).T
    with np.errstate(invalid="ignore", divide="ignore"):
        def percent(numerator, denominator):
            return np.where(denominator > 0, 100.0 * numerator / denominator, math.nan)

        samples = {
            "acc_pct": percent(tp + tn, tp + tn + fp + fn), "dfr_pct": percent(fn, tp + fn),
            "event_recall_pct": percent(detected, events), "far_pct": percent(fp, tn + fp),
            "dd_ms": np.array([mean_ms(np.concatenate([onset_delays[i] for i in pick])) for pick in picks]),
        }
        any_gesture = has_gesture[picks].any(axis=1)
        samples["gesture_acc_pct"] = np.where(any_gesture, percent(gesture_correct, gesture_total), math.nan)
        samples["gesture_event_acc_pct"] = np.where(any_gesture, percent(touch_correct, touch_total), math.nan)
    out = {}
    for key in INTERVALS:
        values = samples[key][~np.isnan(samples[key])]
        if values.size:
            out[key] = [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))]
    return out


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


def summarise(results: Sequence[JobResult], seed: int = 0) -> list[dict[str, Any]]:
    """One row per detector: pooled figures, 95 % intervals, per-fold figures and cost."""
    rows = []
    for name in dict.fromkeys(r.detector for r in results):
        jobs = [r for r in results if r.detector == name]
        recordings = [rec for job in jobs for rec in job.recordings]
        contact = [rec.contact for rec in recordings]
        gesture = [rec.gesture for rec in recordings]
        present = [g for g in gesture if g is not None]
        folds = {}
        for job in jobs:
            folds[job.fold] = _figures([r.contact for r in job.recordings],
                                       [r.gesture for r in job.recordings if r.gesture is not None])
        groups = group_figures(recordings, motion_group)
        total_seconds = sum(j.recording_seconds for j in jobs)
        isolated = [r.isolation for r in recordings if r.isolation is not None]
        gestures = pool(present) if present else None
        rows.append({
            "detector": name, "family": jobs[0].family, "figures": _figures(contact, present, isolated),
            "link_confusion": pool(isolated).confusion.tolist() if isolated else None,
            "degenerate": degenerate(pool(contact)),
            "since_onset": gestures.acc_since_onset() if gestures else None,
            "interval95": _bootstrap(contact, gesture, seed), "folds": folds,
            "motion_groups": groups if len(groups) > 1 else None,
            "confusion": gestures.confusion.tolist() if gestures else None,
            "onset_delays_ms": [1000 * d for c in contact for d in c.event_delays],
            "cost": {
                "fit_seconds": sum(j.fit_seconds for j in jobs),
                "real_time_factor": sum(j.process_seconds for j in jobs) / total_seconds if total_seconds else None,
                "stream_latency_median_us": float(np.median([j.stream_latency_median_us for j in jobs])),
                "stream_latency_p99_us": float(np.max([j.stream_latency_p99_us for j in jobs])),
                "window": jobs[0].window,
            },
            "allowable_delay_s": contact[0].allowable_delay,
        })
    return rows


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


def figure_tradeoff(rows) -> bytes:
    """DFR against FAR, one point per detector, coloured by family."""
    plt = _pyplot()
    colours = {"model-based": "tab:blue", "learned": "tab:orange", "baseline": "tab:green"}
    # points carry numbers, the key beside the axes names them: labels never overlap, however close the points
    fig, ax = plt.subplots(figsize=(9, 5), constrained_layout=True)
    key = []
    for number, row in enumerate(rows, start=1):
        f = row["figures"]
        colour = colours.get(row["family"], "grey")
        ax.scatter(f["far_pct"], f["dfr_pct"], color=colour, s=90, alpha=0.35, edgecolors=colour)
        ax.annotate(str(number), (f["far_pct"], f["dfr_pct"]), fontsize=7, ha="center", va="center")
        key.append(f"{number:>2} {row['detector']}" + (" (degenerate)" if row.get("degenerate") else ""))
    for family, colour in colours.items():
        ax.scatter([], [], color=colour, label=family)
    ax.set_xlabel("FAR (%)")
    ax.set_ylabel("DFR (%)")
    ax.set_title("Detection failures against false alarms (pooled over test recordings)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.text(1.02, 1.0, "\n".join(key), transform=ax.transAxes, fontsize=7, va="top", family="monospace")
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
    ax.legend(fontsize=7, ncol=2, loc="lower right")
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
    ax.legend(fontsize=8)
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
    ax.legend(fontsize=7, loc="lower right")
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
    fig, axes = plt.subplots(lines, columns, figsize=(3.2 * columns, 3.0 * lines), constrained_layout=True, squeeze=False)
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
    lines = [r for r in lines if r.timeline.recording == name]
    dataset, _ = recording_index(data_roots)[name]
    recording = dataset.load(name)
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 3 + 0.22 * len(lines)), sharex=True,
                                      gridspec_kw={"height_ratios": [2, 1 + 0.12 * len(lines)]}, constrained_layout=True)
    signal = recording.tau_ext if recording.tau_ext is not None else recording.tau_J - recording.tau_J[0]
    for joint in range(min(4, recording.n_joints)):
        top.plot(recording.t, signal[:, joint], lw=0.8, label=f"tau_ext j{joint + 1}")
    top.fill_between(recording.t, *top.get_ylim(), where=recording.contact == 1, color="grey", alpha=0.2, label="true contact")
    top.set_ylabel("Nm")
    top.legend(fontsize=7, ncol=5, loc="upper right")
    top.set_title(f"{name}: true contact (shaded) and each detector's decisions (gesture colour)")
    cmap = plt.get_cmap("tab10")
    rows = [("truth", recording.contact, recording.gesture if recording.gesture is not None else recording.contact)]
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
                          label="contact (no gesture)" if g < 0 else GESTURES.get(g, str(g))) for g in shown]
    if handles:
        bottom.legend(handles=handles, fontsize=7, ncol=len(handles), loc="upper right", title="decision",
                      title_fontsize=7)
    return _png(fig)


# ------------------------------------------------------------------ documents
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


def answer(rows) -> dict[str, list[dict[str, Any]]]:
    """The comparison's answer: per headline metric, the best non-degenerate detector of each school.

    Returns, per group (``contact``, ``gestures``), one entry per metric with the best
    row of each school present (name, value, 95 % interval) and whether the model-based
    and learned intervals overlap (None when either is missing).
    """
    out: dict[str, list[dict[str, Any]]] = {}
    for group, metrics in ANSWER.items():
        entries = []
        for key, title, choose in metrics:
            best = {}
            for school in SCHOOLS:
                candidates = [r for r in rows if r["family"] == school and not r.get("degenerate")
                              and not math.isnan(r["figures"].get(key, math.nan))]
                if candidates:
                    value = choose(r["figures"][key] for r in candidates)
                    row = next(r for r in candidates if r["figures"][key] == value)
                    best[school] = {"detector": row["detector"], "value": value, "interval95": _interval(row, key)}
            if not best:
                continue
            a, b = best.get("model-based"), best.get("learned")
            overlap = None
            if a and b and a["interval95"] and b["interval95"]:
                overlap = a["interval95"][0] <= b["interval95"][1] and b["interval95"][0] <= a["interval95"][1]
            entries.append({"metric": key, "title": title, "better": "higher" if choose is max else "lower",
                            "best": best, "overlap": overlap})
        if entries:
            out[group] = entries
    return out


def _answer_markdown(result: dict[str, list[dict[str, Any]]]) -> tuple[str, str]:
    """The answer as a table, and one computed sentence per group."""
    schools = [s for s in SCHOOLS if any(s in e["best"] for entries in result.values() for e in entries)]
    lines = ["| metric | " + " | ".join(f"best {s}" for s in schools) + " | model-based vs learned |",
             "|" + "---|" * (len(schools) + 2)]
    sentences = []
    for group, entries in result.items():
        for entry in entries:
            cells = []
            for school in schools:
                best = entry["best"].get(school)
                if best is None:
                    cells.append("-")
                    continue
                interval = best["interval95"]
                span = f" [{interval[0]:.2f}-{interval[1]:.2f}]" if interval else ""
                cells.append(f"{_md(best['detector'])} {_fmt(best['value'])}{span}")
            verdict = {None: "-", True: "intervals overlap", False: "intervals apart"}[entry["overlap"]]
            lines.append(f"| {entry['title']} ({entry['better']} is better) | " + " | ".join(cells) + f" | {verdict} |")
        head = entries[0]
        a, b = head["best"].get("model-based"), head["best"].get("learned")
        if a and b:
            if head["overlap"]:
                outcome = "their 95 % intervals overlap, so this run does not separate the schools"
            else:
                winner = a if (a["value"] > b["value"]) == (head["better"] == "higher") else b
                outcome = f"their 95 % intervals do not overlap: {_md(winner['detector'])} is better"
            sentences.append(f"{group.capitalize()} ({head['title']}): best model-based {_md(a['detector'])} "
                             f"{_fmt(a['value'])}, best learned {_md(b['detector'])} {_fmt(b['value'])}; {outcome}.")
        else:
            only = a or b or next(iter(head["best"].values()))
            sentences.append(f"{group.capitalize()} ({head['title']}): only one school classifies here; "
                             f"best {_md(only['detector'])} {_fmt(only['value'])}.")
    return "\n".join(lines), " ".join(sentences)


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
             f"| seed | {config.seed} |", f"| target FAR for tuning | "
             f"{'-' if config.target_far is None else _fmt(float(config.target_far)) + ' %'} |",
             f"| code version | {_md(code)} |"]
    epochs = sorted({int(r.params["max_epochs"]) for r in results if "max_epochs" in r.params})
    if epochs:
        lines.append(f"| learned training budget (max epochs, early stopping) | {', '.join(map(str, epochs))} |")
    overrides = {k: v for k, v in (config.params or {}).items() if v}
    if overrides:
        lines.append(f"| parameter overrides | {_md(overrides)} |")
    tuned = [r for r in results if r.tuned_threshold_scale is not None]
    if tuned:
        lines.append("| tuned threshold scales | " + "; ".join(
            f"{_md(r.detector)} ({_md(r.fold)}) {r.tuned_threshold_scale:.3g}" for r in tuned) + " |")
    return "\n".join(lines)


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
    rows = summarise(results, seed=config.seed)
    write_metrics(out, rows, results)
    roots = [*config.train, *config.test] or [config.data]
    figures = {
        "tradeoff": ("Detection failures against false alarms", figure_tradeoff(rows)),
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
        f"| {_md(r['detector'])} | {r['cost']['fit_seconds']:.1f} | {_fmt(r['cost']['real_time_factor'] or math.nan)} | "
        f"{r['cost']['stream_latency_median_us']:.0f} | {r['cost']['stream_latency_p99_us']:.0f} |" for r in rows)
    intervals = "\n".join(
        f"| {_md(r['detector'])} | " + " | ".join(
            f"{v[0]:.2f}-{v[1]:.2f}" if (v := r["interval95"].get(k)) else "-"
            for k in INTERVALS) + " |" for r in rows)
    table, verdict = _answer_markdown(answer(rows)) if rows else ("", "")
    sections = [
        ("Answer", table, verdict + " Best of each school per metric, degenerate detectors left out; "
         "intervals: 95 % bootstrap over test recordings."),
        ("Results", table_markdown(rows), _degenerate_note(rows)),
        ("Static against moving test recordings", motion_markdown(rows),
         "Test recordings whose name holds '-move-' are touched while the arm moves (the motion protocol)."),
        ("95 % bootstrap intervals over test recordings",
         "| detector | " + " | ".join(INTERVALS.values()) + " |\n|" + "---|" * (len(INTERVALS) + 1)
         + "\n" + intervals, ""),
        ("Compute cost",
         "| detector | fit s | real-time factor | update median us | update p99 us |\n|---|---|---|---|---|\n" + cost, ""),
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
