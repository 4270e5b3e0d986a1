import numpy as np
import pytest

from contactbench.compare.evaluate import evaluate, leave_one_out, summarise
from contactbench.data.errors import DetectorError
from contactbench.observers.franka_threshold import FrankaThreshold


def test_fitted_thresholds_are_k_times_no_contact_std(real_trials):
    train = [real_trials["a4"], real_trials["c2"]]
    detector = FrankaThreshold(k=4.0, floor=0.0).fit(train)
    np.testing.assert_allclose(detector.thresholds_, 4.0 * detector.noise_std_)
    # the static bias (up to 0.6 Nm on a4) is gone from the no-contact samples of joints 1-4;
    # joint 5 of a4 really drifts by about 0.5 Nm after the first touches
    rec = real_trials["a4"]
    residual = detector.process(rec).diagnostics["residual"]
    raw = np.median(rec.tau_ext[rec.contact == 0], axis=0)
    free = np.median(residual[rec.contact == 0], axis=0)
    assert np.all(np.abs(free[:4]) < 0.15) and np.abs(raw[:4]).max() > 0.5


def test_given_thresholds_need_no_fit(real_trials):
    rec = real_trials["b8"]
    detector = FrankaThreshold(thresholds=[1.5, 1.0, 1.5, 1.0, 1.0, 0.5, 0.5])
    assert detector.is_fitted
    out = detector.process(rec)
    residual = out.diagnostics["residual"]
    expected = np.any(np.abs(residual) > detector._thresholds(7), axis=1)
    np.testing.assert_array_equal(out.contact, expected)
    assert not out.contact[: int(0.1 * 200)].any()  # silent during the bias window


def test_higher_k_trades_detections_for_false_alarms(real_trials):
    train = [real_trials[n] for n in ("a4", "b6", "c2", "d3", "f2")]
    test = [real_trials[n] for n in ("a5", "b8", "c3", "c12", "f3")]
    low = summarise(evaluate(FrankaThreshold(k=2.0), test, train=train))["contact"]["pooled"]
    high = summarise(evaluate(FrankaThreshold(k=15.0), test, train=train))["contact"]["pooled"]
    assert low["far_pct"] > high["far_pct"]
    assert low["dfr_pct"] < high["dfr_pct"]
    assert low["dd_ms"] < high["dd_ms"]


def test_leave_one_trial_out_on_real_data(real_trials):
    """The vendor baseline is strong at a static pose: the bar every detector must meet."""
    results = leave_one_out(FrankaThreshold(), list(real_trials.values()))
    pooled = summarise(results)["contact"]["pooled"]
    assert pooled["acc_pct"] > 98.0 and pooled["far_pct"] < 1.0
    assert all(r.trained_on and r.name not in r.trained_on for r in results)


def test_needs_tau_ext(free_motion):
    with pytest.raises(DetectorError, match="no tau_ext"):
        FrankaThreshold().fit([free_motion])


def test_bias_window_must_fit(real_trials):
    with pytest.raises(DetectorError, match="bias_window"):
        FrankaThreshold(bias_window=100.0).fit([real_trials["a4"]])
