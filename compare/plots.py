"""The figures of a run's report and of the studies, drawn with matplotlib (imported on first use) as PNG bytes.

Each function draws what `compare.summary` (or a study) computed: the per-detector rows of
`summary.summarise`, a reloaded recording, per-pose figures; none computes a figure of its own.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence

import numpy as np

from contactbench.compare.metrics import ONSET_BIN
from contactbench.compare.operating import pareto
from contactbench.compare.results import Timeline
from contactbench.compare.summary import figure_of
from contactbench.data.recording import GESTURES, Recording


def png(fig) -> bytes:
    """A matplotlib figure as PNG bytes (100 dpi); the figure is closed."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()


def pyplot():
    """`matplotlib.pyplot` on the non-interactive Agg backend (reports are drawn without a display)."""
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
    plt = pyplot()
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
            _, far, dfr = pareto(np.asarray([p["far_pct"] for p in points], float),
                                 np.asarray([p["dfr_pct"] for p in points], float))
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
    return png(fig)


def figure_since_onset(rows, bound: list[float] | None) -> bytes | None:
    """Gesture accuracy against time since onset, per classifying detector, beside the oracle bound
    (`summary.oracle_bound`, % per `ONSET_BIN`)."""
    curves = [r for r in rows if r.get("since_onset") and not all(math.isnan(v) for v in r["since_onset"])]
    if not curves:
        return None
    plt = pyplot()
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
    return png(fig)


def figure_delays(rows) -> bytes:
    """Onset delay of detected contact events, per detector."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.5), constrained_layout=True)
    data = [row["onset_delays_ms"] or [math.nan] for row in rows]
    ax.boxplot(data, orientation="horizontal", showfliers=False)
    ax.set_yticks(range(1, len(rows) + 1), [row["detector"] for row in rows], fontsize=8)
    ax.axvline(rows[0]["allowable_delay_s"] * 1000, color="red", ls="--", lw=1, label="allowable delay")
    ax.set_xlabel("onset delay of detected events (ms)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return png(fig)


def figure_latency(rows) -> bytes:
    """Streaming latency per update against the 200 Hz and 1 kHz budgets (log scale)."""
    plt = pyplot()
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
    return png(fig)


def figure_confusions(rows, key: str = "confusion", labels: dict[int, str] | None = None) -> bytes | None:
    """Confusion matrices (rows true, columns predicted) of the detectors that have one under ``key``:
    gestures (default) or touched bodies (``"link_confusion"``)."""
    classified = [row for row in rows if row.get(key) is not None and np.sum(row[key]) > 0]
    if not classified:
        return None
    names = labels or GESTURES
    plt = pyplot()
    columns = min(4, len(classified))
    lines = math.ceil(len(classified) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(3.2 * columns, 3.0 * lines), constrained_layout=True,
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, row in zip(axes.ravel(), classified):
        matrix = np.asarray(row[key], dtype=float)
        ticks = [names.get(i, str(i)) for i in range(matrix.shape[0])]
        used = np.flatnonzero(matrix.sum(axis=0) + matrix.sum(axis=1))
        matrix = matrix[np.ix_(used, used)]
        share = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
        ax.axis("on")
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        ax.set_xticks(range(used.size), [ticks[i] for i in used], fontsize=7)
        ax.set_yticks(range(used.size), [ticks[i] for i in used], fontsize=7)
        for i in range(used.size):
            for j in range(used.size):
                ax.text(j, i, f"{share[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if share[i, j] > 0.5 else "black")
        ax.set_title(row["detector"], fontsize=8)
    return png(fig)


def figure_timeline(recording: Recording, lines: dict[str, Timeline]) -> bytes:
    """One test recording: joint torques, true contact and gesture, and each detector's decisions on it
    (``lines``: detector name -> its stored timeline; `summary.timeline_inputs` picks both)."""
    name = next(iter(lines.values())).recording
    plt = pyplot()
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
    rows += [(detector, np.asarray(line.contact), np.asarray(line.gesture)) for detector, line in lines.items()]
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
    return png(fig)


def figure_poses(detectors: Sequence[str], families: dict[str, str], per_pose: dict[str, dict[str, dict[str, float]]],
                 distance: dict[str, float]) -> bytes:
    """DFR and gesture accuracy per touch of each detector per test pose, against the pose's joint-space
    distance (rad) to the nearest training pose; ``per_pose`` holds each detector's figures per pose."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    order = sorted(distance, key=lambda pose: distance[pose])
    for index, name in enumerate(detectors):
        style = "-o" if families[name] == "learned" else "--s"
        x = [distance[p] for p in order]
        for axis, key in zip(axes, ("dfr_pct", "gesture_event_acc_pct")):
            y = [figure_of(per_pose[name].get(p), key) for p in order]
            if not all(math.isnan(v) for v in y):  # one colour per detector on both axes
                axis.plot(x, y, style, ms=4, label=name, color=f"C{index % 10}")
    for axis, title in zip(axes, ("DFR % (lower is better)", "gesture accuracy per touch % (higher is better)")):
        axis.set_xlabel("joint-space distance to the nearest training pose (rad)")
        axis.set_title(title)
        axis.grid(alpha=0.3)
    for axis in axes:
        if axis.lines:
            axis.legend(fontsize=7)
    fig.tight_layout()
    return png(fig)
