"""The statistics behind a report's figures and answer (no plotting: `compare.report` assembles them,
`compare.rendering` and `compare.plots` render).

- `bootstrap_intervals`: 95 % percentile intervals of the pooled figures over resampled test
  recordings (a seeded bootstrap of `BOOTSTRAP` draws).
- `paired_comparison`: two detectors scored on the same test recordings are paired: per
  headline metric, the per-recording difference's mean with a 95 % paired-bootstrap interval,
  the Wilcoxon signed-rank test (`scipy.stats.wilcoxon`, two-sided) and Holm's correction over
  the family of headline metrics (`holm`). A difference is *separated* only when the corrected
  test rejects at 5 % and the interval excludes 0.
- `representatives`: each school's one detector, chosen before the test side is seen, by one
  declared criterion on the training side (default: lowest DFR at the target FAR, as each
  detector's training-side operating point has it).
- `answer_text`: the answer's sentences from those numbers.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from contactbench.compare.metrics import ContactCounts, GestureCounts, mean_ms
from contactbench.data.detector import FAMILIES

BOOTSTRAP = 1000
#: Figures with a bootstrap interval (key: title).
INTERVALS = {"acc_pct": "ACC %", "dfr_pct": "DFR %", "event_recall_pct": "event recall %", "far_pct": "FAR %",
             "dd_ms": "DD ms", "gesture_acc_pct": "gesture ACC %", "gesture_event_acc_pct": "per-touch ACC %"}
#: The headline metrics of the answer: (key, title, "higher"/"lower" is better, unit of a difference).
HEADLINE = {
    "contact": (("dfr_pct", "DFR", "lower", "points"), ("far_pct", "FAR", "lower", "points"),
                ("event_recall_pct", "event recall", "higher", "points"), ("acc_pct", "ACC", "higher", "points"),
                ("dd_ms", "DD", "lower", "ms")),
    "gestures": (("gesture_acc_pct", "gesture ACC", "higher", "points"),
                 ("gesture_event_acc_pct", "per-touch gesture ACC", "higher", "points")),
}
#: The declared criteria a school's representative can be chosen by (training-side operating point).
CRITERIA = {"dfr": "lowest DFR at the target FAR",
            "dd": "shortest DD at the target FAR"}
ALPHA = 0.05


def bootstrap_intervals(contact: list[ContactCounts], gesture: list[GestureCounts | None],
                        seed: int) -> dict[str, list[float]]:
    """95 % percentile intervals of `INTERVALS` over `BOOTSTRAP` resamples of the recordings.

    Each resample's figures are those `pool` + ``summary`` give for the resampled recordings, formed
    from per-recording count arrays (integer sums, the same float operations; the mean delay over
    the resample's delays in pick order), so the intervals equal pooling every resample.
    """
    rng = np.random.default_rng(seed)
    n = len(contact)
    picks = np.stack([rng.integers(0, n, n) for _ in range(BOOTSTRAP)])  # one draw per resample, as before
    return _percentile_intervals(_resampled_figures(contact, gesture, picks))


def two_level_intervals(per_seed: Sequence[tuple[list[ContactCounts], list[GestureCounts | None]]],
                        seed: int) -> dict[str, list[float]]:
    """95 % intervals of the mean over training seeds: each draw resamples the seeds, then the test recordings.

    ``per_seed`` holds one (contact, gesture) list per seed, over the same test recordings in the
    same order; a draw's recordings are the same for every seed it picks (the seeds were scored on
    the same recordings), and its figure is the mean over its picked seeds of their pooled figures.
    """
    rng = np.random.default_rng(seed)
    n, seeds = len(per_seed[0][0]), len(per_seed)
    picks = np.stack([rng.integers(0, n, n) for _ in range(BOOTSTRAP)])
    chosen = rng.integers(0, seeds, (BOOTSTRAP, seeds))
    figures = [_resampled_figures(contact, gesture, picks) for contact, gesture in per_seed]
    draws = np.arange(BOOTSTRAP)[:, None]
    samples = {}
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a draw whose seeds all lack a figure: NaN, left out
        for key in INTERVALS:
            stacked = np.stack([f[key] for f in figures])  # (seeds, draws)
            samples[key] = np.nanmean(stacked[chosen, draws], axis=1)
    return _percentile_intervals(samples)


def _resampled_figures(contact: list[ContactCounts], gesture: list[GestureCounts | None],
                       picks: np.ndarray) -> dict[str, np.ndarray]:
    """The `INTERVALS` figures of every resample (rows of ``picks``: recording indices), pooled."""
    scalars = np.array([[c.tp, c.tn, c.fp, c.fn, c.events_detected, c.n_events] for c in contact], dtype=np.int64)
    onset_delays = [np.asarray(c.onset_delays, dtype=float) for c in contact]
    has_gesture = np.array([g is not None for g in gesture])
    traces = np.array([[np.trace(g.confusion), g.confusion.sum(), np.trace(g.event_confusion), g.event_confusion.sum()]
                       if g is not None else [0, 0, 0, 0] for g in gesture], dtype=np.int64)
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
    return samples


def _percentile_intervals(samples: dict[str, np.ndarray]) -> dict[str, list[float]]:
    out = {}
    for key in INTERVALS:
        values = samples[key][~np.isnan(samples[key])]
        if values.size:
            out[key] = [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))]
    return out


def seed_spread(values: Sequence[float]) -> dict[str, float]:
    """Mean, sample standard deviation, min and max over seeds (NaN values left out; sd NaN for one seed)."""
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
    if v.size == 0:
        return {"mean": math.nan, "sd": math.nan, "min": math.nan, "max": math.nan}
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else math.nan,
            "min": float(v.min()), "max": float(v.max())}


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (NaN stays NaN and is left out of the family)."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.size, math.nan)
    valid = np.flatnonzero(~np.isnan(p))
    order = valid[np.argsort(p[valid], kind="stable")]
    m, running = order.size, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out.tolist()


def wilcoxon_p(differences: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences (1 when all are 0; NaN without any)."""
    from scipy.stats import wilcoxon

    d = np.asarray(differences, dtype=float)
    d = d[~np.isnan(d)]
    if d.size == 0:
        return math.nan
    if not np.any(d != 0):
        return 1.0
    return float(wilcoxon(d).pvalue)


def paired_bootstrap(differences: Sequence[float], seed: int, draws: int = BOOTSTRAP) -> tuple[float, list[float]]:
    """Mean of paired per-recording differences and its 95 % percentile interval over resampled recordings."""
    d = np.asarray(differences, dtype=float)
    d = d[~np.isnan(d)]
    if d.size == 0:
        return math.nan, [math.nan, math.nan]
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, d.size, (draws, d.size))].mean(axis=1)
    return float(d.mean()), [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def paired_comparison(a: Sequence[dict[str, tuple]], b: Sequence[dict[str, tuple]],
                      metrics: Sequence[tuple[str, str, str, str]], seed: int = 0) -> list[dict[str, Any]]:
    """Detector ``a`` against ``b`` on their common test recordings, per metric.

    ``a`` and ``b`` hold one mapping per training seed: recording key -> (ContactCounts,
    GestureCounts or None). Each entry: ``difference`` = a's figure - b's, both pooled over the
    common recordings (mean over seeds), so it is the difference of the figures the tables show;
    ``interval95`` from the paired bootstrap (every draw resamples the recordings once, for both
    detectors and every seed); ``p`` the Wilcoxon signed-rank test of the per-recording
    differences (per-recording figures, mean over seeds), ``p_holm`` Holm over the metrics compared;
    ``n`` the recordings with both figures; ``separated`` (corrected p < 5 % and the interval
    excludes 0); ``winner`` (``"a"``, ``"b"`` or None by the sign).
    """
    names = [n for n in a[0] if all(n in side for side in (*a, *b))]
    rng = np.random.default_rng(seed)
    picks = np.stack([rng.integers(0, len(names), len(names)) for _ in range(BOOTSTRAP)]) if names else None

    def pooled_and_draws(sides):
        whole = [_resampled_figures([s[n][0] for n in names], [s[n][1] for n in names], np.arange(len(names))[None])
                 for s in sides]
        draws = [_resampled_figures([s[n][0] for n in names], [s[n][1] for n in names], picks) for s in sides]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return ({k: float(np.nanmean([w[k][0] for w in whole])) for k in INTERVALS},
                    {k: np.nanmean(np.stack([d[k] for d in draws]), axis=0) for k in INTERVALS})

    entries = []
    if names:
        (pa, da), (pb, db) = pooled_and_draws(a), pooled_and_draws(b)
    for key, title, better, unit in metrics:
        per_a = {n: seed_spread([_figure(s[n], key) for s in a])["mean"] for n in names}
        per_b = {n: seed_spread([_figure(s[n], key) for s in b])["mean"] for n in names}
        paired = [n for n in names if not math.isnan(per_a[n]) and not math.isnan(per_b[n])]
        difference, interval = math.nan, [math.nan, math.nan]
        if names and key in INTERVALS:
            difference = pa[key] - pb[key]
            d = da[key] - db[key]
            d = d[~np.isnan(d)]
            if d.size:
                interval = [float(np.percentile(d, 2.5)), float(np.percentile(d, 97.5))]
        entries.append({"metric": key, "title": title, "better": better, "unit": unit, "n": len(paired),
                        "difference": difference, "interval95": interval,
                        "p": wilcoxon_p([per_a[n] - per_b[n] for n in paired])})
    for entry, corrected in zip(entries, holm([e["p"] for e in entries])):
        low, high = entry["interval95"]
        entry["p_holm"] = corrected
        entry["separated"] = bool(corrected < ALPHA and (low > 0 or high < 0))
        sign = entry["difference"]
        entry["winner"] = None if math.isnan(sign) or sign == 0 else (
            "a" if (sign > 0) == (entry["better"] == "higher") else "b")
        entry["smallest_p"] = 2.0 / 2 ** entry["n"] if entry["n"] else math.nan  # Wilcoxon's floor at this n
    return entries


def _figure(scores: tuple, key: str) -> float:
    contact, gesture = scores
    figures = contact.summary()
    if gesture is not None:
        figures.update(gesture.summary())
    return float(figures.get(key, math.nan))


def training_point(row: dict[str, Any]) -> dict[str, float] | None:
    """A detector's training-side operating point over its folds (mean FAR, DFR, DD), None without one."""
    points = [p for p in (row.get("operating") or {}).values() if p]
    if not points:
        return None
    return {key: float(np.nanmean([p[key] if p[key] is not None else math.nan for p in points]))
            for key in ("far_pct", "dfr_pct", "dd_ms")}


def representatives(rows: Sequence[dict[str, Any]], target_far: float | None, criterion: str = "dfr",
                    schools: Sequence[str] = FAMILIES) -> dict[str, dict[str, Any]]:
    """Each school's representative, chosen on the training side only (``CRITERIA[criterion]``).

    Candidates: non-degenerate detectors with a training-side operating point; those whose point
    meets the target FAR come first, then the lowest DFR (or DD), then the lower training FAR.
    Without any training-side point (a run without tuning) nothing is chosen for that school.
    Returns {school: {"detector", "training": point, "criterion"}}.
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    key = "dfr_pct" if criterion == "dfr" else "dd_ms"
    chosen = {}
    for school in schools:
        candidates = [(row, training_point(row)) for row in rows if row["family"] == school
                      and not row.get("degenerate") and training_point(row) is not None]
        if not candidates:
            continue

        def rank(item):
            _, point = item
            meets = target_far is None or point["far_pct"] <= target_far + 1e-9
            value = point[key]
            return (not meets, math.inf if math.isnan(value) else value, point["far_pct"])

        row, point = min(candidates, key=rank)
        chosen[school] = {"detector": row["detector"], "training": point, "criterion": CRITERIA[criterion]}
    return chosen


def _amount(entry: dict[str, Any]) -> str:
    low, high = entry["interval95"]
    size, unit = abs(entry["difference"]), entry["unit"]
    # the interval of |a - b| in the direction stated: the signed interval, flipped when a - b < 0
    lo, hi = (low, high) if entry["difference"] >= 0 else (-high, -low)
    return f"{size:.2f} [{lo + 0.0:.2f}, {hi + 0.0:.2f}] {unit}"  # + 0.0: no "-0.00"


def comparison_sentence(a: str, b: str, entry: dict[str, Any], at: str) -> str:
    """One paired result in words: "a's DFR is 1.20 [0.40, 2.10] points lower than b's at FAR 1 % (...)"."""
    if entry["n"] == 0 or math.isnan(entry["difference"]):
        return f"{entry['title']}: {a} and {b} share no test recording with a value; no comparison."
    if entry["difference"] == 0:
        return f"{a}'s {entry['title']} equals {b}'s {at} on {entry['n']} paired test recordings."
    direction = "higher" if entry["difference"] > 0 else "lower"
    verdict = ("separated" if entry["separated"] else "not separated")
    if entry.get("smallest_p", 0.0) >= ALPHA:
        verdict += f"; with {entry['n']} recordings no two-sided Wilcoxon p can fall below {entry['smallest_p']:.3g}"
    return (f"{a}'s {entry['title']} is {_amount(entry)} {direction} than {b}'s {at} (pooled over {entry['n']} "
            f"paired test recordings, 95 % paired bootstrap; Wilcoxon p = {entry['p']:.3g}, Holm-corrected "
            f"{entry['p_holm']:.3g}: {verdict}).")


def _recording_scores(results, detector: str) -> list[dict[str, tuple]]:
    """One mapping per training seed: "fold/recording" -> (ContactCounts, GestureCounts or None)."""
    by_seed: dict[Any, dict[str, tuple]] = {}
    for job in results:
        if job.detector == detector:
            side = by_seed.setdefault(job.params.get("seed"), {})
            side.update({f"{job.fold}/{r.name}": (r.contact, r.gesture) for r in job.recordings})
    return list(by_seed.values())


def paired_answer(rows: Sequence[dict[str, Any]], results, *, target_far: float | None, seed: int = 0,
                  criterion: str = "dfr") -> dict[str, Any]:
    """The report's answer: each school's representative (training side), paired tests per headline metric.

    Per group (``contact``; ``gestures`` among the detectors that classify), the model-based and
    learned representatives are compared by `paired_comparison` (Holm over the group's metrics),
    and the vendor baseline's pooled figures stand beside them. ``far_levels`` reads both contact
    representatives' test-side curves at FAR 0.1, 0.5, 1 and 2 % (pooled; an oracle reading, not a
    test) and ``far_levels_change`` says whether the lower-DFR school changes between them. Without
    any training-side operating point (a run without tuning) the representatives are each school's
    best on the first headline metric on the test side, and ``selection`` says so.
    """
    from contactbench.compare.operating import FAR_LEVELS

    out: dict[str, Any] = {"groups": {}, "criterion": CRITERIA[criterion], "target_far": target_far}
    by_name = {row["detector"]: row for row in rows}
    for group, metrics in HEADLINE.items():
        members = [r for r in rows if group == "contact" or r.get("confusion") is not None]
        if not members:
            continue
        chosen = representatives(members, target_far, criterion)
        selection = "training side"
        if "model-based" not in chosen and "learned" not in chosen:
            selection = "test side (no training-side operating point in this run)"
            key, _, better, _ = metrics[0]
            for school in FAMILIES:
                candidates = [r for r in members if r["family"] == school and not r.get("degenerate")
                              and not math.isnan(r["figures"].get(key, math.nan))]
                if candidates:
                    pick = (max if better == "higher" else min)(candidates, key=lambda r: r["figures"][key])
                    chosen[school] = {"detector": pick["detector"], "training": None, "criterion": f"best {key}"}
        present = [m for m in metrics if any(not math.isnan(by_name[c["detector"]]["figures"].get(m[0], math.nan))
                                             for c in chosen.values())]
        values = {school: {m[0]: by_name[c["detector"]]["figures"].get(m[0], math.nan) for m in present}
                  for school, c in chosen.items()}
        entry: dict[str, Any] = {"representatives": chosen, "selection": selection, "values": values,
                                 "metrics": present, "comparisons": None}
        a, b = chosen.get("model-based"), chosen.get("learned")
        if a and b:
            entry["comparisons"] = paired_comparison(_recording_scores(results, a["detector"]),
                                                     _recording_scores(results, b["detector"]), present, seed)
            if group == "contact":
                levels = []
                for far, name in FAR_LEVELS.items():
                    left = by_name[a["detector"]]["figures"].get(f"dfr_at_far{name}_pct", math.nan)
                    right = by_name[b["detector"]]["figures"].get(f"dfr_at_far{name}_pct", math.nan)
                    lower = None if math.isnan(left) or math.isnan(right) or left == right else (
                        "model-based" if left < right else "learned")
                    levels.append({"far_pct": far, "model-based": left, "learned": right, "lower": lower})
                out["far_levels"] = levels
                lowers = {lv["lower"] for lv in levels if lv["lower"] is not None}
                out["far_levels_change"] = len(lowers) > 1
        out["groups"][group] = entry
    return out
