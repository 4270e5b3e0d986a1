"""Paired decisions: bootstrap of per-recording differences, Wilcoxon, Holm, representatives, the answer text."""

import math

import numpy as np
import pytest
from scipy.stats import wilcoxon

from contactbench.compare.statistics import (
    comparison_sentence,
    holm,
    paired_bootstrap,
    paired_comparison,
    representatives,
    wilcoxon_p,
)

DFR = ("dfr_pct", "DFR", "lower", "points")
FAR = ("far_pct", "FAR", "lower", "points")


def test_holm_steps_down_and_stays_monotone():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.001]) == pytest.approx([0.5, 0.002])
    adjusted = holm([0.2, float("nan"), 0.01])
    assert adjusted[0] == pytest.approx(0.2) and math.isnan(adjusted[1]) and adjusted[2] == pytest.approx(0.02)


def test_wilcoxon_and_paired_bootstrap_on_constructed_differences():
    d = np.array([1.0, 2.0, 1.5, 0.8, 1.2, 2.5, 1.1, 0.9])
    assert wilcoxon_p(d) == pytest.approx(wilcoxon(d).pvalue) and wilcoxon_p(d) < 0.05
    assert wilcoxon_p(np.zeros(5)) == 1.0 and math.isnan(wilcoxon_p([]))
    mean, (low, high) = paired_bootstrap(d, seed=3)
    assert mean == pytest.approx(d.mean()) and d.min() <= low < mean < high <= d.max()
    assert paired_bootstrap(d, seed=3) == paired_bootstrap(d, seed=3)  # seeded


def _scores(fn, fp):
    """Per-recording counts: 100 contact samples with ``fn`` missed (DFR = fn %), 1000 quiet with ``fp`` alarms."""
    from contactbench.compare.metrics import ContactCounts

    return {f"fold/r{i}": (ContactCounts(tp=100 - f, fn=f, fp=p, tn=1000 - p, n_events=1, events_detected=1), None)
            for i, (f, p) in enumerate(zip(fn, fp))}


def test_paired_comparison_separates_a_consistent_difference_and_not_noise():
    b_fn = [10, 11, 12, 13, 14, 15, 16, 17]
    a_fn = [f - 2 - i % 2 for i, f in enumerate(b_fn)]
    a = _scores(a_fn, [5, 3, 6, 4, 5, 7, 2, 6])
    b = _scores(b_fn, [4, 5, 5, 6, 3, 6, 4, 5])
    dfr, far = paired_comparison([a], [b], [DFR, FAR], seed=0)
    assert dfr["n"] == 8 and dfr["difference"] == pytest.approx(np.mean(a_fn) - np.mean(b_fn))  # pooled figures
    assert dfr["interval95"][1] < 0 and dfr["p"] == pytest.approx(wilcoxon(np.subtract(a_fn, b_fn)).pvalue)
    assert [dfr["p_holm"], far["p_holm"]] == pytest.approx(holm([dfr["p"], far["p"]]))
    assert dfr["separated"] and dfr["winner"] == "a"  # lower DFR is better: a wins
    assert not far["separated"]
    sentence = comparison_sentence("momentum-band", "stft2dcnn", dfr, "at FAR 1 %")
    low, high = -dfr["interval95"][1], -dfr["interval95"][0]
    assert sentence.startswith(f"momentum-band's DFR is {-dfr['difference']:.2f} [{low:.2f}, {high:.2f}] points "
                               "lower than stft2dcnn's at FAR 1 %")
    assert ": separated" in sentence
    # two seeds of a: the mean over seeds is compared
    other = _scores([f + 1 for f in a_fn], [5, 3, 6, 4, 5, 7, 2, 6])
    [twice] = paired_comparison([a, other], [b], [DFR], seed=0)
    assert twice["difference"] == pytest.approx(np.mean(a_fn) + 0.5 - np.mean(b_fn))


def test_overlapping_marginal_intervals_can_still_be_a_paired_difference():
    """Recordings differ far more from each other than the two detectors do: paired, the difference shows."""
    level = [0, 4, 9, 13, 18, 22, 27, 31, 36, 40]  # recording difficulty spans 40 points of DFR
    a = _scores([x + 1 for x in level], [0] * 10)
    b = _scores([x + 2 for x in level], [0] * 10)
    [entry] = paired_comparison([a], [b], [DFR], seed=1)
    assert entry["separated"] and entry["interval95"][1] < 0
    assert entry["smallest_p"] == pytest.approx(2 / 2 ** 10)


def _row(name, family, far, dfr, degenerate=None):
    return {"detector": name, "family": family, "figures": {}, "degenerate": degenerate,
            "operating": {"fold": {"far_pct": far, "dfr_pct": dfr, "dd_ms": 50.0}}}


def test_representatives_are_chosen_on_training_figures_only():
    rows = [_row("a", "model-based", 0.9, 5.0), _row("b", "model-based", 1.5, 1.0),  # b misses the target
            _row("c", "learned", 0.5, 3.0), _row("d", "learned", 0.8, 2.0), _row("e", "learned", 0.1, 0.0, "never on")]
    chosen = representatives(rows, target_far=1.0)
    assert chosen["model-based"]["detector"] == "a" and chosen["learned"]["detector"] == "d"
    for row in rows:  # test-side figures play no part
        row["figures"] = {"dfr_pct": 0.0 if row["detector"] in ("b", "c") else 50.0}
    assert representatives(rows, target_far=1.0) == chosen
    assert representatives([{**r, "operating": {}} for r in rows], target_far=1.0) == {}
    with pytest.raises(ValueError):
        representatives(rows, 1.0, criterion="acc")


def _counts(rng, miss):
    from contactbench.compare.metrics import contact_metrics

    t = np.arange(400) / 200.0
    truth = np.zeros(400, int)
    for start in (40, 160, 280):
        truth[start:start + 40] = 1
    guess = truth * (rng.random(400) > miss)
    return contact_metrics(truth, guess, t)


def test_two_level_bootstrap_reduces_to_the_recording_bootstrap_for_identical_seeds_and_widens_with_seed_spread():
    from contactbench.compare.statistics import bootstrap_intervals, seed_spread, two_level_intervals

    rng = np.random.default_rng(2)
    contact = [_counts(rng, 0.1) for _ in range(6)]
    gesture = [None] * 6
    single = bootstrap_intervals(contact, gesture, seed=4)
    assert two_level_intervals([(contact, gesture), (contact, gesture)], seed=4) == single
    worse = [_counts(rng, 0.6) for _ in range(6)]
    spread = two_level_intervals([(contact, gesture), (worse, gesture)], seed=4)
    assert spread["dfr_pct"][1] - spread["dfr_pct"][0] > single["dfr_pct"][1] - single["dfr_pct"][0]
    assert seed_spread([1.0, 3.0, float("nan")]) == {"mean": 2.0, "sd": pytest.approx(2 ** 0.5), "min": 1.0, "max": 3.0}


def _answer_jobs(operating=True):
    """Three real-valued detectors on three identical recordings (100 Hz; touches at 5-9 s and 20-24 s).

    ``a`` (model-based) finds the first touch at no false alarm but needs 40 false-alarm samples for the
    second; ``b`` (learned) finds both after 8 false-alarm samples (80 % of each at its chosen threshold):
    on their test-side curves ``a`` has the lower DFR at FAR 0.1 %, ``b`` at 0.5 and 1 %. ``base`` (the
    vendor baseline) decides the truth.
    """
    from conftest import make_recording

    from contactbench.compare.metrics import contact_metrics
    from contactbench.compare.operating import curve_from_decisions
    from contactbench.compare.results import JobResult, RecordingScore
    from contactbench.data.recording import RecordingMeta

    n = 4000
    truth = np.zeros(n, np.int8)
    truth[500:900] = truth[2000:2400] = 1
    quiet = np.r_[100:400, 1100:1800, 2600:3900]
    a, b = np.zeros(n), np.zeros(n)
    a[500:900], a[2000:2400], a[quiet[::40][:40]] = 0.9, 0.3, 0.35
    b[500:820], b[820:900], b[2000:2320], b[2320:2400], b[quiet[::100][:8]] = 0.6, 0.5, 0.6, 0.5, 0.7
    recordings = [make_recording(n=n, fs=100.0, contact=truth, meta=RecordingMeta(name=f"r{i}", fs=100.0))
                  for i in range(3)]
    jobs = []
    for name, family, score, thresholds, chosen, point in (
            ("a", "model-based", a, [0.95, 0.8, 0.33, 0.25], 0.33, (0.9, 10.0)),
            ("b", "learned", b, [0.75, 0.55, 0.45], 0.55, (0.8, 12.0)),
            ("base", "baseline", truth.astype(float), [], 0.5, (0.0, 0.0))):
        curve = curve_from_decisions("contact_threshold", recordings, thresholds,
                                     lambda k, s=score, t=thresholds: [s >= t[k]] * 3) if thresholds else None
        scores = tuple(RecordingScore(r.name, None, contact_metrics(truth, score >= chosen, r.t), None)
                       for r in recordings)
        at = {"parameter": "contact_threshold", "threshold": chosen, "far_pct": point[0], "dfr_pct": point[1],
              "dd_ms": 50.0, "chosen_on": "training recordings", "criterion": "lowest DFR"} if operating else None
        jobs.append(JobResult(key=name, detector=name, family=family, classifies_gestures=False, window=1, params={},
                              fold="f", trained_on=("t",), tuned_threshold_scale=None, fit_seconds=0.0,
                              process_seconds=0.0, samples=3 * n, recording_seconds=3 * n / 100.0,
                              real_time_factor=None, stream_latency_median_us=1.0, stream_latency_p99_us=1.0,
                              recordings=scores, operating=at, curve=curve))
    return jobs


def _answer(jobs, target_far=1.0):
    from contactbench.compare.report import answer_markdown
    from contactbench.compare.statistics import paired_answer
    from contactbench.compare.summary import summarise

    rows = summarise(jobs, target_far=target_far)
    result = paired_answer(rows, jobs, target_far=target_far)
    return result, answer_markdown(result)[1]


def test_the_answer_says_where_it_changes_with_the_far_and_never_calls_a_detector_best_the_vendor_beats():
    jobs = _answer_jobs()
    result, text = _answer(jobs)
    lower = {level["far_pct"]: level["lower"] for level in result["far_levels"]}
    assert lower[0.1] == "model-based" and lower[0.5] == lower[1.0] == "learned" and result["far_levels_change"]
    assert "a's at FAR 0.1 %; b's at FAR 0.5, 1 %: the answer changes between FAR 0.1 % and 2 %" in text
    assert "the representatives are model-based a, learned b, baseline base" in text
    assert "The vendor baseline base: DFR 0.00 % (better than a and b)" in text
    assert "On DFR no school's representative beats the vendor's own detector" in text
    assert "a's DFR is 31.17 [31.17, 31.17] points higher than b's at target FAR 1 %" in text  # 48.05 - 16.88 pooled
    assert "best" not in text.lower()
    _, alone = _answer([j for j in jobs if j.detector != "b"])  # one school only: named, never "best"
    assert "Only the model-based school has a detector for contact here (a: DFR" in alone
    assert "(better than a)" in alone and "best" not in alone.lower()
    _, untuned = _answer(_answer_jobs(operating=False), target_far=None)  # no training side: said, never "best"
    assert "chosen on the test side" in untuned and "an optimistic pick" in untuned and "best" not in untuned.lower()
