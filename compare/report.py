"""Reports of a run: the paper-style table, figures, machine-readable metrics.

`write_report` turns job results into ``report.md``, a self-contained
``report.html`` (figures inlined as PNG data URIs: opens offline),
``metrics.json``, ``metrics.csv`` (one row per detector x fold x metric) and
``figures/*.png``. Figures per detector are pooled over all test recordings of
all folds; 95 % intervals come from a seeded bootstrap over test recordings.
The numbers come from `compare.summary` and `compare.statistics`; this module lays
them out in sections, with `compare.rendering` (text) and `compare.plots` (figures).
"""

from __future__ import annotations

import csv
import html
import math
from pathlib import Path
from typing import Any

from contactbench.compare import plots
from contactbench.compare.operating import FAR_LEVELS
from contactbench.compare.provenance import code_version
from contactbench.compare.rendering import (
    PAGE_STYLE,
    escape_md,
    format_factor,
    format_figure,
    format_value,
    markdown_table_html,
    page_head,
    png_data_uri,
)
from contactbench.compare.statistics import INTERVALS, comparison_sentence, paired_answer
from contactbench.compare.summary import (
    DEGENERATE_FAR,
    isolation_figures,
    localisation_figures,
    oracle_bound,
    summarise,
    timeline_inputs,
    training_mean,
)
from contactbench.data.atomic import atomic_output, write_json
from contactbench.data.detector import BASELINE, FAMILIES, SCHOOLS

#: The results table's columns: (figure key, title, `max` or `min`: which value is the best, in bold).
TABLE_COLUMNS = (
    ("acc_pct", "ACC %", max), ("dfr_pct", "DFR %", min), ("event_recall_pct", "recall %", max),
    ("missed_onsets", "missed", min), ("far_pct", "FAR %", min), ("dd_ms", "DD ms", min),
    ("rd_ms", "RD ms", min), ("false_alarms_per_min", "FA/min", min),
    ("gesture_acc_pct", "gesture ACC %", max), ("gesture_event_acc_pct", "per-touch ACC %", max),
    ("gesture_error_ST_pct", "ST err %", min), ("gesture_error_P_pct", "P err %", min),
    ("gesture_error_G_pct", "G err %", min), ("isolation_acc_pct", "isolation %", max),
)
COST_NOTE = (
    "Real-time factor: process() seconds per second of test recording (wall time; below 1 is faster than real "
    "time). Update latency: one update() call alone, over up to 300 updates of a test recording after "
    "min(N/2, 100) warm-up updates (compilation and first-call caches left out), median and p99; CPU time is "
    "the process's (all threads), wall time also counts whatever else the machine ran meanwhile, so on a shared "
    "machine its p99 is scheduling, not the detector (`compare bench` measures on an idle one). Several folds: "
    "medians of medians, the largest p99.")


def _best(rows, key, choose):
    """Best value of a column over the non-degenerate rows (None when none has it)."""
    values = [row["figures"].get(key, math.nan) for row in rows if not row.get("degenerate")]
    values = [v for v in values if not math.isnan(v)]
    return choose(values) if values else None


def answer_markdown(result: dict[str, Any]) -> tuple[str, str]:
    """The paired answer (`statistics.paired_answer`) as a table and its sentences."""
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
            cells = [f"{escape_md(reps[s]['detector'])} {format_figure(entry['values'][s][key], unit)}"
                     if s in reps else "-" for s in FAMILIES]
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
        named = [f"{school} {escape_md(reps[school]['detector'])}" for school in FAMILIES if school in reps]
        _, first, first_better, _ = entry["metrics"][0]
        how = (f"chosen on the training side by {result['criterion']}" if entry["selection"] == "training side"
               else f"chosen on the {entry['selection']}: each school's detector with the "
                    f"{'highest' if first_better == 'higher' else 'lowest'} {first} there, an optimistic pick")
        sentences.append(f"{group.capitalize()}: the representatives are {', '.join(named)} ({how}).")
        a, b = reps.get("model-based"), reps.get("learned")
        if a and b:
            sentences += [comparison_sentence(escape_md(a["detector"]), escape_md(b["detector"]), c, at)
                          for c in entry["comparisons"]]
        else:
            only = a or b
            if only is not None:
                school = "model-based" if a else "learned"
                key, title, _, unit = entry["metrics"][0]
                sentences.append(f"Only the {school} school has a detector for {group} here "
                                 f"({escape_md(only['detector'])}: {title} "
                                 f"{format_figure(entry['values'][school][key], unit)}); nothing to compare it with.")
        if BASELINE in reps and entry["metrics"]:
            sentences.append(_baseline_sentence(reps, entry))
    levels = result.get("far_levels")
    if levels:
        contact = result["groups"]["contact"]["representatives"]
        words = []
        for school in SCHOOLS:
            fars = [f"{lv['far_pct']:g}" for lv in levels if lv["lower"] == school]
            if fars:
                words.append(f"{escape_md(contact[school]['detector'])}'s at FAR {', '.join(fars)} %")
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
    name = escape_md(reps[BASELINE]["detector"])
    schools = [s for s in SCHOOLS if s in reps]
    parts, first_beaten = [], []
    for i, (key, title, better, unit) in enumerate(entry["metrics"]):
        base = entry["values"][BASELINE][key]
        if math.isnan(base):
            continue
        beaten = _beaten_by(base, {escape_md(reps[s]["detector"]): entry["values"][s][key] for s in schools}, better)
        parts.append(f"{title} {format_figure(base, unit)}"
                     + (f" (better than {' and '.join(beaten)})" if beaten else ""))
        if i == 0:
            first_beaten = beaten
    if not parts:
        return f"The vendor baseline {name} has no headline figure here."
    text = f"The vendor baseline {name}: {'; '.join(parts)}."
    if schools and len(first_beaten) == len(schools):
        text += (f" On {entry['metrics'][0][1]} no school's representative beats the vendor's own detector "
                 "on these recordings.")
    return text


def table_markdown(rows) -> str:
    """The paper-style results table, model-based and learned side by side, best per column in bold."""
    best = {key: _best(rows, key, choose) for key, _, choose in TABLE_COLUMNS}
    header = "| detector | family | " + " | ".join(title for _, title, _ in TABLE_COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(TABLE_COLUMNS) + 2)]
    for row in sorted(rows, key=lambda r: (r["family"], r["detector"])):
        cells = []
        for key, _, _ in TABLE_COLUMNS:
            value = row["figures"].get(key, math.nan)
            text = format_value(value)
            bold = best[key] is not None and value == best[key] and not row.get("degenerate")
            cells.append(f"**{text}**" if bold else text)
        name = escape_md(row["detector"]) + (f" (degenerate: {escape_md(row['degenerate'])})"
                                             if row.get("degenerate") else "")
        lines.append(f"| {name} | {escape_md(row['family'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def settings_markdown(results, config, code: str) -> str:
    """What produced the figures: seeds, budgets, tuned scales, target FAR, the code version ``code``."""
    lines = ["| setting | value |", "|---|---|",
             f"| protocol | {escape_md(config.protocol)} |", f"| data | {escape_md(config.data)} |",
             f"| seed | {config.seed} |",
             f"| training seeds | {', '.join(map(str, getattr(config, 'seeds', None) or [config.seed]))} |",
             f"| target FAR for tuning | "
             f"{'-' if config.target_far is None else format_value(float(config.target_far)) + ' %'} |",
             f"| code version | {escape_md(code)} |"]
    epochs = sorted({int(r.params["max_epochs"]) for r in results if "max_epochs" in r.params})
    if epochs:
        lines.append(f"| learned training budget (max epochs, early stopping) | {', '.join(map(str, epochs))} |")
    overrides = {k: v for k, v in (config.params or {}).items() if v}
    if overrides:
        lines.append(f"| parameter overrides | {escape_md(overrides)} |")
    chosen = [r for r in results if r.operating and r.operating.get("parameter") == "contact_threshold"]
    if chosen:
        lines.append("| learned contact thresholds (chosen on the training side) | " + "; ".join(
            f"{escape_md(r.detector)} ({escape_md(r.fold)}{_seed_label(r)}) {r.operating['threshold']:.4g}"
            for r in chosen) + " |")
    lines.append(f"| school representatives chosen by | {escape_md(getattr(config, 'criterion', 'dfr'))} |")
    tuned = [r for r in results if r.tuned_threshold_scale is not None]
    if tuned:
        lines.append("| tuned threshold scales | " + "; ".join(
            f"{escape_md(r.detector)} ({escape_md(r.fold)}) {r.tuned_threshold_scale:.3g}" for r in tuned) + " |")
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
    timeline = timeline_inputs(results, roots)
    figures = {
        "det": ("Miss rate against false-alarm rate (DET curves, test side)",
                plots.figure_det(rows, config.target_far)),
        "delays": ("Onset delays of detected events", plots.figure_delays(rows)),
        "latency": ("Streaming latency against real-time budgets", plots.figure_latency(rows)),
        "confusion": ("Gesture confusion matrices", plots.figure_confusions(rows)),
        "isolation": ("Touched body named per touch (rows true, columns named)", plots.figure_confusions(
            rows, "link_confusion", {0: "none", **{b: f"L{b}" for b in range(1, 10)}})),
        "since_onset": ("Gesture accuracy against time since onset",
                        plots.figure_since_onset(rows, oracle_bound(results, roots, config.seed))),
        "timeline": ("A test recording, decision by decision",
                     plots.figure_timeline(*timeline) if timeline is not None else None),
    }
    (out / "figures").mkdir(exist_ok=True)
    for key, (_, png) in figures.items():
        if png is not None:
            with atomic_output(out / "figures" / f"{key}.png") as tmp:
                tmp.write_bytes(png)
    allowance = rows[0]["allowable_delay_s"] * 1000
    intro = (f"Protocol {escape_md(config.protocol)} on {escape_md(config.data)}; {len(rows)} detectors, "
             f"{len({r.fold for r in results})} fold(s); A = {allowance:.0f} ms; figures pooled over all test "
             "recordings (gesture figures over samples in true and predicted contact).")
    cost = "\n".join(
        f"| {escape_md(r['detector'])} | {r['cost']['fit_seconds']:.1f} | "
        f"{format_factor(r['cost']['real_time_factor'])} | "
        f"{r['cost'].get('stream_cpu_median_us', math.nan):.0f} | {r['cost'].get('stream_cpu_p99_us', math.nan):.0f} | "
        f"{r['cost']['stream_latency_median_us']:.0f} | {r['cost']['stream_latency_p99_us']:.0f} |" for r in rows)
    intervals = "\n".join(
        f"| {escape_md(r['detector'])} | " + " | ".join(
            f"{v[0]:.2f}-{v[1]:.2f}" if (v := r["interval95"].get(k)) else "-"
            for k in INTERVALS) + " |" for r in rows)
    criterion = getattr(config, "criterion", "dfr")
    table, verdict = (answer_markdown(paired_answer(rows, results, target_far=config.target_far, seed=config.seed,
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
    markdown = [f"# contactbench report: {escape_md(config.protocol)}", "", intro, ""]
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
    levels = [f"| DFR@{name} % | DD@{name} % ms " for name in FAR_LEVELS.values()]
    head = ("| detector | family | chosen threshold | chosen on | train FAR % | train DFR % | test FAR % | test DFR % "
            "| test DD ms " + "".join(levels) + "| pAUC FAR<=2 % | oracle DFR % | oracle DD ms |")
    lines = [head, "|" + "---|" * (12 + 2 * len(FAR_LEVELS))]
    for row in sorted(curved, key=lambda r: (r["family"], r["detector"])):
        f = row["figures"]
        points = [p for p in (row.get("operating") or {}).values() if p]
        threshold = "; ".join(f"{p['parameter'].split('__')[-1]} {p['threshold']:.4g}" for p in points) or "default"
        where = "; ".join(str(p["chosen_on"]).split(":")[0] for p in points) or "-"
        train = [format_value(training_mean(points, k)) if points else "-" for k in ("far_pct", "dfr_pct")]
        keys = ("far_pct", "dfr_pct", "dd_ms",
                *(f"{kind}_at_far{name}_{unit}" for name in FAR_LEVELS.values()
                  for kind, unit in (("dfr", "pct"), ("dd", "ms"))),
                "pauc_far2", "oracle_dfr_pct", "oracle_dd_ms")
        cells = [threshold, where, *train] + [format_value(f.get(k, math.nan)) for k in keys]
        if target_far is None:
            cells[-2:] = ["-", "-"]
        lines.append(f"| {escape_md(row['detector'])} | {escape_md(row['family'])} | "
                     + " | ".join(escape_md(c) for c in cells) + " |")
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
            cells.append("-" if math.isnan(mean) else f"{mean:.2f} +- {format_value(sd)} "
                         f"[{format_value(f[f'{key}_min'])}, {format_value(f[f'{key}_max'])}]")
        lines.append(f"| {escape_md(row['detector'])} | {escape_md(row['family'])} | "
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
        cells = [format_value(groups[g].get(k, math.nan)) for k, _ in keys for g in ("static", "moving")]
        lines.append(f"| {escape_md(row['detector'])} | {escape_md(row['family'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _degenerate_note(rows) -> str:
    marked = [r for r in rows if r.get("degenerate")]
    if not marked:
        return ""
    return ("Degenerate (never bold): "
            + "; ".join(f"{escape_md(r['detector'])}: {escape_md(r['degenerate'])}" for r in marked)
            + f". A detector is degenerate when it is never on or on for more than {DEGENERATE_FAR:.0f} % "
            "of the scored no-contact time.")


def _html(config, intro, sections, figures) -> str:
    """``report.html``: the report's sections as HTML, its figures inlined (the page opens offline)."""
    parts = [
        page_head(f"contactbench report: {config.protocol}", style=PAGE_STYLE + " img{max-width:100%}", separator="\n"),
        f"<h1>contactbench report: {html.escape(config.protocol)}</h1><p>{html.escape(html.unescape(intro))}</p>",
    ]
    for title, body, note in sections:
        parts.append(f"<h2>{html.escape(title)}</h2>{markdown_table_html(body) if body else ''}")
        if note:
            parts.append(f"<p>{html.escape(html.unescape(note))}</p>")
    for key, (title, png) in figures.items():
        if png is not None:
            parts.append(f"<h2>{html.escape(title)}</h2><img id='fig-{key}' alt='{html.escape(title)}' "
                         f"src='{png_data_uri(png)}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


def localisation_markdown(results) -> str:
    """The localisation section: body per touch per detector that isolates, and point and direction errors per
    detector that localises (simulated touches only).

    "On bodies it could name" leaves out the touches on bodies the detector never saw in training (counted in
    the next column; 0 for the model-based localisers, which can name every body).
    """
    body_lines = [f"| {escape_md(name)} | {int(counts.confusion.sum())} | {format_value(counts.acc)} | "
                  f"{format_value(counts.seen_acc)} | {counts.unseen_touches} | {int(counts.events_missed.sum())} |"
                  for name, counts in isolation_figures(results).items()]
    error_lines = [f"| {escape_md(name)} | {format_value(row['point_error_median_cm'])} | "
                   f"{format_value(row['point_error_p90_cm'])} | {row['point_error_touches']} | "
                   f"{format_value(row['direction_error_median_deg'])} | "
                   f"{format_value(row['direction_error_p90_deg'])} | {row['direction_error_touches']} |"
                   for name, row in localisation_figures(results).items()]
    parts = []
    if body_lines:
        parts.append("| detector | touches named | body % | on bodies it could name % | touches on bodies never "
                     "trained on | touches not named |\n|---|---|---|---|---|---|\n" + "\n".join(body_lines))
    if error_lines:
        parts.append("| detector | point median cm | point p90 cm | touches | direction median deg | direction p90 deg "
                     "| touches |\n|---|---|---|---|---|---|---|\n" + "\n".join(error_lines))
    return "\n\n".join(parts)
