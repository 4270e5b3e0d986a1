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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.compare.metrics import ContactCounts, GestureCounts, pool
from contactbench.compare.results import JobResult
from contactbench.data.atomic import atomic_output, write_json
from contactbench.data.recording import GESTURES

TABLE_COLUMNS = (
    ("acc_pct", "ACC %", max), ("dfr_pct", "DFR %", min), ("far_pct", "FAR %", min), ("dd_ms", "DD ms", min),
    ("rd_ms", "RD ms", min), ("missed_onsets", "missed", min), ("false_alarms_per_min", "FA/min", min),
    ("gesture_acc_pct", "gesture ACC %", max), ("gesture_error_ST_pct", "ST err %", min),
    ("gesture_error_P_pct", "P err %", min), ("gesture_error_G_pct", "G err %", min),
)
BOOTSTRAP = 1000


def _figures(contact: list[ContactCounts], gesture: list[GestureCounts]) -> dict[str, float]:
    row = pool(contact).summary()
    if gesture:
        row.update(pool(gesture).summary())
    return row


def _bootstrap(contact: list[ContactCounts], gesture: list[GestureCounts | None], seed: int) -> dict[str, list[float]]:
    rng = np.random.default_rng(seed)
    n = len(contact)
    keys = ("acc_pct", "dfr_pct", "far_pct", "dd_ms", "gesture_acc_pct")
    samples: dict[str, list[float]] = {k: [] for k in keys}
    for _ in range(BOOTSTRAP):
        pick = rng.integers(0, n, n)
        row = _figures([contact[i] for i in pick], [gesture[i] for i in pick if gesture[i] is not None])
        for key in keys:
            samples[key].append(row.get(key, math.nan))
    out = {}
    for key, values in samples.items():
        values = np.asarray(values, dtype=float)
        values = values[~np.isnan(values)]
        if values.size:
            out[key] = [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))]
    return out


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
        total_seconds = sum(j.recording_seconds for j in jobs)
        rows.append({
            "detector": name, "family": jobs[0].family, "figures": _figures(contact, present),
            "interval95": _bootstrap(contact, gesture, seed), "folds": folds,
            "confusion": pool(present).confusion.tolist() if present else None,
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
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    colours = {"model-based": "tab:blue", "learned": "tab:orange", "baseline": "tab:green"}
    for row in rows:
        f = row["figures"]
        ax.scatter(f["far_pct"], f["dfr_pct"], color=colours.get(row["family"], "grey"), s=30)
        ax.annotate(row["detector"], (f["far_pct"], f["dfr_pct"]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    for family, colour in colours.items():
        ax.scatter([], [], color=colour, label=family)
    ax.set_xlabel("FAR (%)")
    ax.set_ylabel("DFR (%)")
    ax.set_title("Detection failures against false alarms (pooled over test recordings)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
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


def figure_confusions(rows) -> bytes | None:
    """Gesture confusion matrices (rows true, columns predicted) of the classifying detectors."""
    classified = [row for row in rows if row["confusion"] is not None and np.sum(row["confusion"]) > 0]
    if not classified:
        return None
    plt = _pyplot()
    columns = min(4, len(classified))
    lines = math.ceil(len(classified) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(3.2 * columns, 3.0 * lines), constrained_layout=True, squeeze=False)
    labels = [GESTURES[g] for g in GESTURES]
    for ax in axes.ravel():
        ax.axis("off")
    for ax, row in zip(axes.ravel(), classified):
        matrix = np.asarray(row["confusion"], dtype=float)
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
    from contactbench.compare.harness import recording_index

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
    return _png(fig)


# ------------------------------------------------------------------ documents
def _fmt(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return "-" if math.isnan(value) else f"{value:.2f}"
    return str(value)


def _best(rows, key, choose):
    values = [row["figures"].get(key, math.nan) for row in rows]
    values = [v for v in values if not math.isnan(v)]
    return choose(values) if values else None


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
            cells.append(f"**{text}**" if best[key] is not None and value == best[key] else text)
        lines.append(f"| {_md(row['detector'])} | {_md(row['family'])} | " + " | ".join(cells) + " |")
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


def write_report(out: Path, results, config) -> None:
    """All report files of a run into ``out``."""
    rows = summarise(results, seed=config.seed)
    write_metrics(out, rows, results)
    figures = {
        "tradeoff": ("Detection failures against false alarms", figure_tradeoff(rows)),
        "delays": ("Onset delays of detected events", figure_delays(rows)),
        "latency": ("Streaming latency against real-time budgets", figure_latency(rows)),
        "confusion": ("Gesture confusion matrices", figure_confusions(rows)),
        "timeline": ("A test recording, decision by decision", figure_timeline(results, [*config.train, *config.test] or [config.data])),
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
            for k in ("acc_pct", "dfr_pct", "far_pct", "dd_ms", "gesture_acc_pct")) + " |" for r in rows)
    sections = [
        ("Results", table_markdown(rows)),
        ("95 % bootstrap intervals over test recordings",
         "| detector | ACC % | DFR % | FAR % | DD ms | gesture ACC % |\n|---|---|---|---|---|---|\n" + intervals),
        ("Compute cost",
         "| detector | fit s | real-time factor | update median us | update p99 us |\n|---|---|---|---|---|\n" + cost),
    ]
    markdown = [f"# contactbench report: {_md(config.protocol)}", "", intro, ""]
    for title, body in sections:
        markdown += [f"## {title}", "", body, ""]
    for key, (title, png) in figures.items():
        if png is not None:
            markdown += [f"## {title}", "", f"![{title}](figures/{key}.png)", ""]
    with atomic_output(out / "report.md") as tmp:
        tmp.write_text("\n".join(markdown))
    with atomic_output(out / "report.html") as tmp:
        tmp.write_text(_html(config, intro, sections, figures))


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
    for title, body in sections:
        parts.append(f"<h2>{html.escape(title)}</h2>{_markdown_table_html(body)}")
    for key, (title, png) in figures.items():
        if png is not None:
            data = base64.b64encode(png).decode()
            parts.append(f"<h2>{html.escape(title)}</h2><img id='fig-{key}' alt='{html.escape(title)}' "
                         f"src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)
