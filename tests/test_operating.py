"""Operating curves: figures over a threshold sweep, read at fixed false-alarm rates."""

import math

import numpy as np
import pytest
from conftest import make_recording

from contactbench.compare.operating import (
    COUNTS,
    OperatingCurve,
    choose_on_training_side,
    curve_from_decisions,
    curve_points,
    curve_summary,
    figures_at_far,
    partial_auc,
)
from contactbench.data.recording import RecordingMeta

FS = 100.0  # Hz: the allowance A = 150 ms is 15 samples
A = 15


def scored_recording(n=3000, length=200, spikes_high=12, spikes_low=6):
    """Two touches of ``length`` samples, scored 0.9 and 0.7, and isolated no-contact spikes of 0.8 and 0.68."""
    contact = np.zeros(n, np.int8)
    score = np.zeros(n)
    first, second = 600, 1800
    contact[first:first + length] = 1
    contact[second:second + length] = 1
    score[first:first + length] = 0.9
    score[second:second + length] = 0.7
    quiet = np.r_[100:500, 1100:1700, 2300:2900]  # far (> A) from either touch
    spikes = quiet[:: len(quiet) // (spikes_high + spikes_low)][: spikes_high + spikes_low]
    score[spikes[:spikes_high]] = 0.8
    score[spikes[spikes_high:]] = 0.68
    recording = make_recording(n=n, fs=FS, contact=contact, meta=RecordingMeta(name="scored", fs=FS))
    return recording, score


def test_curve_and_far_figures_match_the_construction():
    recording, score = scored_recording()
    thresholds = [0.95, 0.85, 0.75, 0.65]
    curve = curve_from_decisions("contact_threshold", [recording], thresholds,
                                 lambda k: [score >= thresholds[k]])
    points = curve_points(curve)
    assert points[0]["threshold"] is None and points[0]["dfr_pct"] == 100.0 and points[0]["far_pct"] == 0.0
    no_contact = recording.n_samples - 400
    # 0.85: the 0.7 touch is missed, scored from onset + A to release - A; no spike reaches 0.85
    missed = 200 - 2 * A
    dfr_half = 100.0 * missed / (200 + missed)
    assert points[2]["dfr_pct"] == pytest.approx(dfr_half) and points[2]["far_pct"] == 0.0
    assert points[3]["far_pct"] == pytest.approx(100.0 * 12 / no_contact)  # 0.75: dominated (same DFR, more FAR)
    full = 100.0 * 18 / no_contact
    assert points[4]["dfr_pct"] == 0.0 and points[4]["far_pct"] == pytest.approx(full)
    assert points[4]["false_alarms_per_min"] == pytest.approx(18 / (no_contact / FS / 60))
    assert points[4]["event_recall_pct"] == 100.0 and points[1]["event_recall_pct"] == 0.0
    # on the Pareto front (0, dfr_half) -> (full, 0), linear in between, flat after
    for far in (0.1, 0.5):
        expected = dfr_half * (1 - far / full) if far < full else 0.0
        assert figures_at_far(points, far)["dfr_pct"] == pytest.approx(expected)
    assert figures_at_far(points, 2.0)["dfr_pct"] == 0.0
    summary = curve_summary(points, target_far=full / 2)
    assert summary["oracle_dfr_pct"] == pytest.approx(dfr_half / 2)
    for name in ("0.1", "0.5", "1", "2"):  # every detected onset is immediate, at every FAR
        assert summary[f"dd_at_far{name}_ms"] == pytest.approx(0.0)
    # area of 100 - DFR over [0, 2] %: a triangle missing below `full`, then full height
    expected_auc = (2.0 * 100 - full * dfr_half / 2) / 200.0
    assert summary["pauc_far2"] == pytest.approx(expected_auc)


def test_far_figures_interpolate_over_the_pareto_front_only():
    points = [{"threshold": t, "far_pct": f, "dfr_pct": d, "dd_ms": dd}
              for t, f, d, dd in ((None, 0.0, 100.0, math.nan), (0.9, 0.5, 40.0, 80.0), (0.8, 2.0, 30.0, 70.0),
                                  (0.7, 1.5, 10.0, 60.0), (0.6, 3.0, 0.0, 50.0))]
    assert figures_at_far(points, 0.1)["dfr_pct"] == pytest.approx(100 - 60 * 0.1 / 0.5)
    at_one = figures_at_far(points, 1.0)
    assert at_one["dfr_pct"] == pytest.approx(25.0) and at_one["dd_ms"] == pytest.approx(70.0)
    assert figures_at_far(points, 5.0)["dfr_pct"] == 0.0
    summary = curve_summary(points)  # DD read where DFR is: the never-on end has none, the far end its own
    assert summary["dd_at_far0.1_ms"] == pytest.approx(80.0) and summary["dd_at_far1_ms"] == pytest.approx(70.0)
    assert summary["dd_at_far0.5_ms"] == pytest.approx(80.0)
    at_two = 10 + (0 - 10) * 0.5 / 1.5  # the dominated (2 %, 30 %) point is never read
    assert figures_at_far(points, 2.0)["dfr_pct"] == pytest.approx(at_two)
    area = 0.5 * 30 + 1.0 * 75 + 0.5 * (90 + 100 - at_two) / 2
    assert partial_auc(points) == pytest.approx(area / 200)


def test_curve_round_trips_and_rejects_damage():
    recording, score = scored_recording()
    curve = curve_from_decisions("contact_threshold", [recording], [0.5], lambda k: [score >= 0.5])
    back = OperatingCurve.from_dict(curve.to_dict(), where="x")
    assert back.thresholds == curve.thresholds and np.array_equal(back.counts["scored"], curve.counts["scored"])
    damaged = curve.to_dict()
    damaged["counts"]["scored"][0] = [-1] * len(COUNTS)
    with pytest.raises(Exception, match="non-negative"):
        OperatingCurve.from_dict(damaged, where="x")


def test_learned_threshold_is_chosen_on_the_training_side_only(real_trials):
    """The chosen threshold depends on the training recordings alone: any test side gives the same one."""
    from contactbench.compare.registry import make

    train = [real_trials[name].slice(0, 900) for name in ("a4", "b6", "c2")]
    detector = make("knn", max_k=3, hop=4).fit(train)
    point = choose_on_training_side(detector, train, 1.0, seed=0)
    assert point is not None and point["chosen_on"].startswith("cross-fit")
    held = point["chosen_on"].split(": ", 1)[1].split(", ")
    assert set(held) < {r.name for r in train}
    again = choose_on_training_side(make("knn", max_k=3, hop=4).fit(train), train, 1.0, seed=0)
    assert again == point
    assert 0 < point["threshold"] <= 1 and (point["far_pct"] <= 1.0 or "lowest FAR" in point["criterion"])
