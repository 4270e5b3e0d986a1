"""Metrics on hand-made sequences whose figures are worked out by hand.

Rate 100 Hz and A = 30 ms, so the allowance is 3 samples. Ground truth in most
cases: 10 no-contact samples, 10 contact samples [10, 20), 10 no-contact samples.
"""

import math

import numpy as np
import pytest

from contactbench.compare.metrics import (
    ContactCounts,
    contact_metrics,
    gesture_metrics,
    macro_average,
    pool,
)

T = np.arange(30) / 100.0
A = 0.030
TRUTH = np.r_[np.zeros(10), np.ones(10), np.zeros(10)].astype(int)


def predicted(*runs, n=30):
    p = np.zeros(n, int)
    for start, stop in runs:
        p[start:stop] = 1
    return p


def score(p, y=TRUTH):
    return contact_metrics(y, p, T[: y.size], allowable_delay=A)


def test_late_onset_inside_allowance_is_forgiven():
    c = score(predicted((12, 20)))
    # samples 10, 11 unscored; 8 TP; 10 + 10 TN
    assert (c.tp, c.tn, c.fp, c.fn) == (8, 20, 0, 0)
    assert c.acc == 100.0 and c.dfr == 0.0 and c.far == 0.0
    assert c.dd == pytest.approx(20.0) and c.rd == pytest.approx(0.0)
    assert c.missed_onsets == 0 and c.n_onsets == 1 and c.n_releases == 1


def test_late_onset_beyond_allowance_counts_the_rest_as_error():
    c = score(predicted((15, 20)))
    # no match in [10, 13): missed; scoring from 13: 13, 14 FN, 15..19 TP
    assert (c.tp, c.fn, c.tn, c.fp) == (5, 2, 20, 0)
    assert c.dfr == pytest.approx(100 * 2 / 7)
    assert c.acc == pytest.approx(100 * 25 / 27)
    assert c.missed_onsets == 1 and math.isnan(c.dd)
    # the event is still found, 50 ms late
    assert c.event_recall == 100.0
    assert c.summary()["delay_median_ms"] == pytest.approx(50.0)


def test_missed_contact():
    c = score(predicted())
    # onset missed: scored from 13; the tail lets 17..19 go unscored (prediction already 0)
    assert (c.tp, c.fn, c.tn, c.fp) == (0, 4, 20, 0)
    assert c.dfr == 100.0 and c.acc == pytest.approx(100 * 20 / 24)
    assert c.event_recall == 0.0 and c.events_detected == 0


def test_early_release_within_allowance_is_forgiven():
    c = score(predicted((10, 17)))
    assert (c.tp, c.fn) == (7, 0) and c.dd == 0.0 and c.rd == 0.0


def test_early_release_beyond_allowance():
    c = score(predicted((10, 16)))
    # 17..19 unscored, 16 is a false negative
    assert (c.tp, c.fn) == (6, 1) and c.dfr == pytest.approx(100 / 7)


def test_late_release():
    inside = score(predicted((10, 22)))
    assert inside.rd == pytest.approx(20.0) and (inside.tn, inside.fp) == (18, 0)
    beyond = score(predicted((10, 25)))
    # release missed within 3 samples: scored from 23, so 23, 24 are FP
    assert beyond.missed_releases == 1 and math.isnan(beyond.rd)
    assert (beyond.fp, beyond.tn) == (2, 15)
    assert beyond.far == pytest.approx(100 * 2 / 17)


def test_false_alarm_without_any_contact():
    y = np.zeros(30, int)
    c = score(predicted((5, 8)), y=y)
    # a single segment with no label change: every sample scored
    assert (c.fp, c.tn) == (3, 27) and c.far == 10.0
    assert math.isnan(c.dfr) and c.false_alarms == 1
    assert c.false_alarms_per_min == pytest.approx(1 / (0.30 / 60))


def test_early_onset_is_forgiven_up_to_the_allowance():
    # prediction rises 5 samples early: 7, 8, 9 unscored (changed before the label), 5, 6 FP
    c = score(predicted((5, 20)))
    assert (c.fp, c.tn, c.tp) == (2, 15, 10)
    # as an event it touches the contact, so it is no false alarm
    assert c.false_alarms == 0


def test_gesture_confusion_and_per_gesture_figures():
    gesture = TRUTH * 2  # a push
    p = predicted((10, 20))
    g_pred = np.where(p == 1, 2, 0)
    g_pred[15:20] = 3  # second half called a grab
    g = gesture_metrics(TRUTH, gesture, p, g_pred, T, allowable_delay=A)
    assert g.confusion[2, 2] == 5 and g.confusion[2, 3] == 5 and g.confusion.sum() == 10
    assert g.acc == 50.0
    assert g.per_gesture_error() == {"P": 50.0}
    assert g.per_gesture_contact_dfr() == {"P": 0.0}


def test_gesture_scored_only_where_both_say_contact():
    gesture = TRUTH * 1  # single tap
    p = predicted((5, 15))  # early false alarm, half the contact
    g_pred = np.where(p == 1, 1, 0)
    g = gesture_metrics(TRUTH, gesture, p, g_pred, T, allowable_delay=A)
    assert g.confusion.sum() == 5 and g.acc == 100.0
    # contact scored [10, 17): 5 TP, 2 FN for ST
    assert g.per_gesture_contact_dfr() == {"ST": pytest.approx(100 * 2 / 7)}


def test_macro_average_and_pooled_differ_as_defined():
    found = score(predicted((10, 20)))  # 10 TP
    missed = score(predicted())  # 4 FN
    assert macro_average([found, missed])["dfr_pct"] == pytest.approx(50.0)
    pooled = pool([found, missed])
    assert isinstance(pooled, ContactCounts)
    assert pooled.dfr == pytest.approx(100 * 4 / 14)
    assert pooled.n_onsets == 2 and pooled.missed_onsets == 1


def test_default_allowance_is_150_ms_at_200_hz():
    t = np.arange(100) / 200.0
    y = np.r_[np.zeros(40), np.ones(60)].astype(int)
    late29 = contact_metrics(y, np.r_[np.zeros(69), np.ones(31)].astype(int), t)
    late30 = contact_metrics(y, np.r_[np.zeros(70), np.ones(30)].astype(int), t)
    assert late29.missed_onsets == 0 and late29.dd == pytest.approx(145.0)
    assert late30.missed_onsets == 1


def test_first_segment_gets_the_onset_allowance():
    # a detector's warm-up: on for the first 2 samples, then right. Forgiven (A = 3 samples), no release counted
    c = score(predicted((0, 2), (10, 20)))
    assert (c.fp, c.tn) == (0, 18) and c.far == 0.0
    assert c.n_releases == 1 and c.missed_releases == 0
    # on for 4 samples: beyond A, so the first segment is scored from sample 3 and sample 3 is a false positive
    late = score(predicted((0, 4), (10, 20)))
    assert (late.fp, late.tn) == (1, 16)
    assert late.n_releases == 1 and late.missed_releases == 0


def test_last_segment_gets_the_release_allowance():
    # the decision turns on 2 samples before the end of the recording: not scored
    c = score(predicted((10, 20), (28, 30)))
    assert (c.fp, c.tn) == (0, 18)
    beyond = score(predicted((10, 20), (26, 30)))
    assert (beyond.fp, beyond.tn) == (1, 16)


def test_recording_that_starts_in_contact_counts_the_onset():
    y = np.r_[np.ones(10), np.zeros(20)].astype(int)
    c = score(predicted((2, 10)), y=y)
    assert c.n_onsets == 1 and c.missed_onsets == 0 and c.dd == pytest.approx(20.0)
    assert (c.tp, c.fn) == (8, 0)


def test_a_missed_short_tap_shows_in_event_recall_not_in_dfr():
    # a 4-sample tap (shorter than 2A) at 100 Hz: a detector that never fires scores nothing on it
    y = np.zeros(30, int)
    y[12:16] = 1
    c = score(predicted(), y=y)
    assert c.acc == 100.0 and math.isnan(c.dfr)
    assert c.event_recall == 0.0 and c.missed_onsets == 1
    assert c.summary()["event_recall_pct"] == 0.0


def test_event_level_gesture_accuracy_takes_the_majority_per_touch():
    y = np.r_[np.zeros(10), np.ones(10), np.zeros(10), np.ones(10), np.zeros(10)].astype(int)
    t = np.arange(50) / 100.0
    gesture = y * 2  # two pushes
    p = predicted((10, 20), n=50)  # the second push is never detected
    g_pred = np.where(p == 1, 2, 0)
    g_pred[17:20] = 3  # 7 of 10 samples push, 3 grab: the touch is a push
    g = gesture_metrics(y, gesture, p, g_pred, t, allowable_delay=A)
    assert g.acc == 70.0 and g.event_acc == 100.0
    assert g.event_confusion[2, 2] == 1 and g.event_confusion.sum() == 1
    assert g.events_missed[2] == 1 and g.summary()["gesture_events_missed"] == 1
    # since onset at 100 Hz, ONSET_BIN = 70 ms: samples 10..16 in bin 1 (all right), 17..19 in bin 2 (all grab)
    assert g.acc_since_onset()[0] == 100.0 and g.acc_since_onset()[1] == 0.0
    assert math.isnan(g.acc_since_onset()[2])


def test_gesture_counts_round_trip_and_damage_is_refused():
    from contactbench.compare.results import RecordingScore
    from contactbench.data.errors import FormatError

    y = TRUTH
    g = gesture_metrics(y, y * 3, predicted((10, 20)), y * 3, T, allowable_delay=A)
    score_ = RecordingScore("r", "1", score(predicted((10, 20))), g)
    import json

    back = RecordingScore.from_dict(json.loads(json.dumps(score_.to_dict())), where="job.json")
    assert back.gesture.event_acc == 100.0 and (back.gesture.onset_total == g.onset_total).all()
    damaged = json.loads(json.dumps(score_.to_dict()))
    damaged["gesture"]["event_confusion"] = [[1, 2]]
    with pytest.raises(FormatError, match="event_confusion"):
        RecordingScore.from_dict(damaged, where="job.json")


def test_bootstrap_intervals_equal_pooling_every_resample():
    """The report's array bootstrap gives the figures `pool` + summary give for each resample."""
    from contactbench.compare.statistics import BOOTSTRAP, INTERVALS, bootstrap_intervals
    from contactbench.compare.summary import pooled_figures

    rng = np.random.default_rng(5)
    t = np.arange(400) / 200.0
    contact, gesture = [], []
    for k in range(7):
        truth = np.zeros(400, int)
        for start in rng.choice(np.arange(20, 360, 40), size=3, replace=False):
            truth[start:start + int(rng.integers(10, 35))] = 1
        guess = np.roll(truth, int(rng.integers(0, 8))) * (rng.random(400) > 0.05)
        contact.append(contact_metrics(truth, guess, t))
        if k != 3:  # one recording without gesture labels
            classes = truth * rng.integers(1, 4, 400)
            gesture.append(gesture_metrics(truth, classes, guess, np.where(guess > 0, rng.integers(1, 4, 400), 0), t))
        else:
            gesture.append(None)
    intervals = bootstrap_intervals(contact, gesture, seed=11)
    draws = np.random.default_rng(11)
    samples = {key: [] for key in INTERVALS}
    for _ in range(BOOTSTRAP):
        pick = draws.integers(0, len(contact), len(contact))
        row = pooled_figures([contact[i] for i in pick], [gesture[i] for i in pick if gesture[i] is not None])
        for key in INTERVALS:
            samples[key].append(row.get(key, math.nan))
    assert set(intervals) == set(INTERVALS)
    for key, values in samples.items():
        values = np.asarray(values)
        values = values[~np.isnan(values)]
        assert intervals[key] == [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))], key
