"""The motion-aware envelope rule: learned on contact-free motion only, KSigma at rest, stream equals batch."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contactbench.compare import registry
from contactbench.data.errors import DetectorError
from contactbench.observers.thresholds import EnvelopeRule, KSigma


def _moving(rng, n=4000, speed=1.0):
    """Velocities of a moving arm (one joint sweeping) and a residual whose size does not follow any joint's speed."""
    t = np.arange(n) * 0.001
    dq = np.zeros((n, 3))
    dq[:, 0] = speed * np.cos(2 * np.pi * 0.5 * t)  # reverses at 0.5 s, 1.5 s, ...: the held speed bridges it
    return rng.normal(0, 0.3, (n, 3)), dq


def _rest_and_motion(rng):
    """Residuals (Nm) and velocities (rad/s) of 3 s at rest (1 kHz, 10 mNm noise), then of `_moving`."""
    rest_r, rest_v = rng.normal(0, 0.01, (3000, 3)), np.zeros((3000, 3))
    motion_r, motion_v = _moving(rng)
    return rest_r, rest_v, motion_r, motion_v


def _fitted(rng, **params):
    """An `EnvelopeRule` fitted on `_rest_and_motion`, only the motion flagged contact-free."""
    rest_r, rest_v, motion_r, motion_v = _rest_and_motion(rng)
    return EnvelopeRule(**params).fit([rest_r, motion_r], [rest_v, motion_v], contact_free=[False, True],
                                      periods=[0.001, 0.001])


def test_envelope_is_learned_from_contact_free_recordings_only():
    rng = np.random.default_rng(0)
    rest_r, rest_v, motion_r, motion_v = _rest_and_motion(rng)
    # the same motion inside a recording with touches: its free part must not shape the envelope
    touched_r, touched_v = 10 * motion_r, motion_v
    alone = EnvelopeRule().fit([rest_r, motion_r], [rest_v, motion_v], contact_free=[False, True],
                               periods=[0.001, 0.001])
    with_touched = EnvelopeRule().fit([rest_r, motion_r, touched_r], [rest_v, motion_v, touched_v],
                                      contact_free=[False, True, False], periods=[0.001] * 3)
    np.testing.assert_array_equal(alone.levels_, with_touched.levels_)
    np.testing.assert_array_equal(alone.thresholds_, with_touched.thresholds_)
    # at rest the rule is KSigma fitted on the slow samples
    ksigma = KSigma().fit([rest_r], [rest_v])
    np.testing.assert_allclose(alone.thresholds_, ksigma.thresholds_)
    # the envelope reaches the motion residual's upper tail, not the rest level
    assert np.all(alone.levels_[-1] > 3 * 0.3) and np.all(alone.levels_[0] == 0)
    assert np.all(np.diff(alone.levels_, axis=0) >= 0) and np.all(np.diff(alone.knots_) > 0)
    # without any contact-free motion the rule is KSigma
    none = EnvelopeRule().fit([rest_r, touched_r], [rest_v, touched_v], contact_free=[False, False],
                              periods=[0.001] * 2)
    assert none.motion_samples_ == 0 and np.all(none.levels_ == 0)


def test_envelope_raises_thresholds_in_motion_and_holds_them_through_a_reversal():
    rule = _fitted(np.random.default_rng(1), hold=0.2)
    push = np.array([0.0, 0.5, 0.0])  # 50 sigma of rest, under the motion envelope
    rule.reset(0.001)
    assert rule.step(push, np.zeros(3)) > 1.0  # at rest: fires
    rule.reset(0.001)
    rule.run(np.zeros((500, 3)), np.tile([1.0, 0.0, 0.0], (500, 1)))
    assert rule.step(push, np.zeros(3)) < 1.0  # the joint just reversed: the held speed keeps the envelope
    rule.run(np.zeros((3000, 3)), np.zeros((3000, 3)))  # 3 s at rest: the hold has decayed
    assert rule.step(push, np.zeros(3)) > 1.0
    # the threshold scale acts on the rest thresholds, on the envelope only when asked
    rule.reset(0.001, scale=0.5)
    moving = rule.run(np.tile(push, (200, 1)), np.tile([1.0, 0.0, 0.0], (200, 1)))[-1]
    rule.reset(0.001, scale=1.0)
    assert rule.run(np.tile(push, (200, 1)), np.tile([1.0, 0.0, 0.0], (200, 1)))[-1] == moving
    rule.scale_envelope = True
    rule.reset(0.001, scale=0.5)
    assert rule.run(np.tile(push, (200, 1)), np.tile([1.0, 0.0, 0.0], (200, 1)))[-1] == pytest.approx(2 * moving)


def test_stream_equals_batch_and_real_motion_is_quiet(real_trials, free_motion):
    """Fitted on static trials and the Gaz log's first part, on its later part: stream == batch, and far fewer
    false alarms than KSigma at the same rest thresholds; the static trial's decisions are KSigma's."""
    train = [real_trials["a4"], free_motion.slice(0, 6000)]
    later = free_motion.slice(14000, 16000)
    envelope = registry.make("momentum-envelope").fit(train)
    assert envelope.rule_.motion_samples_ > 5000
    batch = envelope.process(later)
    stream = envelope.clone().fit(train)
    stream.reset(later.meta)
    streamed = np.array([stream.update(s).contact for s in later.samples()])
    np.testing.assert_array_equal(streamed, batch.contact)
    static = registry.make("momentum").fit([real_trials["a4"]])
    np.testing.assert_allclose(envelope.rule_.thresholds_, static.rule_.thresholds_)
    test = real_trials["c2"]
    np.testing.assert_array_equal(envelope.process(test).contact, static.process(test).contact)
    assert batch.contact.mean() < 0.2 * static.process(later).contact.mean()


@pytest.mark.parametrize(("params", "message"), [
    ({"quantile": 0.2}, "quantile"), ({"quantile": 1.5}, "quantile"), ({"margin": 0}, "margin"),
    ({"rest_speed": -1}, "rest_speed"), ({"hold": -0.1}, "hold"), ({"bins": 0}, "bins"), ({"bins": 2.5}, "bins"),
    ({"scale_envelope": "yes"}, "scale_envelope"),
])
def test_parameters_are_validated(params, message):
    with pytest.raises(DetectorError, match=message):
        registry.make("momentum-envelope", **{f"rule__{k}": v for k, v in params.items()})


def test_fit_needs_the_sample_periods_and_one_flag_per_recording():
    r, v = np.zeros((100, 3)), np.zeros((100, 3))
    with pytest.raises(DetectorError, match="sample period"):
        EnvelopeRule().fit([r], [v])
    with pytest.raises(DetectorError, match="contact_free"):
        EnvelopeRule().fit([r], [v], contact_free=[True, False], periods=[0.001])


def test_a_kept_envelope_rule_round_trips_and_bad_corners_are_refused(real_trials, free_motion, tmp_path):
    import hashlib

    from contactbench.compare.models import load_model, save_model
    from contactbench.data.errors import FormatError

    detector = registry.make("momentum-envelope").fit([real_trials["a4"], free_motion.slice(0, 4000)])
    path = save_model("momentum-envelope", detector, tmp_path / "envelope.json")
    name, loaded = load_model(path)
    test = free_motion.slice(5000, 6000)
    assert name == "momentum-envelope"
    np.testing.assert_array_equal(loaded.process(test).contact, detector.process(test).contact)
    np.testing.assert_array_equal(loaded.rule_.levels_, detector.rule_.levels_)
    for field, value, message in (("knots_", [0.05, 0.04, 1.0], "increasing"), ("levels_", [[-1.0] * 7] * 5, "lie in"),
                                  ("levels_", [[0.0] * 7] * 2, "one row per knot")):
        content = json.loads(path.read_text())
        rule = content["state"]["rule_"]["state"]
        rule[field] = {"array": value, "dtype": "<f8"}
        content["state_sha256"] = hashlib.sha256(json.dumps(content["state"], sort_keys=True).encode()).hexdigest()
        edited = tmp_path / f"edited-{field}.json"
        edited.write_text(json.dumps(content))
        with pytest.raises(FormatError, match=f"{field}.*{message}"):
            load_model(edited)


def test_the_detector_learns_no_envelope_from_a_recording_with_a_touch(free_motion, real_trials):
    """The same motion, once labelled free and once with one labelled touch: only the first shapes the envelope."""
    motion = free_motion.slice(0, 4000)
    contact = np.zeros(motion.n_samples, np.int8)
    contact[3000:3100] = 1
    touched = motion.replace(contact=contact, gesture=contact.copy())
    static = real_trials["a4"]
    learned = registry.make("momentum-envelope").fit([static, motion])
    refused = registry.make("momentum-envelope").fit([static, touched])
    assert learned.rule_.motion_samples_ > 3000 and np.all(learned.rule_.levels_[-1] > learned.rule_.thresholds_ / 5)
    assert refused.rule_.motion_samples_ == 0 and np.all(refused.rule_.levels_ == 0)
    np.testing.assert_array_equal(learned.rule_.thresholds_, refused.rule_.thresholds_)


def test_compiled_scores_equal_the_envelope_written_out():
    """The compiled score loop against np.interp of the envelope at the held speed, in one and in many calls."""
    rng = np.random.default_rng(4)
    rule = _fitted(rng, margin=1.3)
    dq = np.repeat(rng.uniform(-1.5, 1.5, (40, 3)), 50, axis=0) * (rng.uniform(size=(2000, 1)) > 0.3)
    dq[800:1800] = 0.0  # a second at rest: the held speed decays below rest_speed
    residual = rng.normal(0, 0.4, (2000, 3))
    speed = rule.held(dq, 0.001)
    theta = np.maximum(0.7 * rule.thresholds_, 1.3 * rule.envelope(speed))
    expected = np.max(np.abs(residual) / theta, axis=1)
    rule.reset(0.001, scale=0.7)
    np.testing.assert_allclose(rule.run(residual, dq), expected, rtol=1e-12)
    rule.reset(0.001, scale=0.7)
    np.testing.assert_allclose([rule.step(r, v) for r, v in zip(residual, dq)], expected, rtol=1e-12)
    assert speed.min() < rule.knots_[0] and speed.max() > rule.knots_[-1]  # both clamped ends are exercised
