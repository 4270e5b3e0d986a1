import numpy as np
import pytest
from conftest import make_recording

from contactbench.data.errors import ContactbenchError, RecordingError, UnknownRobotError
from contactbench.data.recording import Recording, RecordingMeta, Truth, label_runs, quantize_time


def test_valid_recording_is_immutable_and_derives_errors():
    n = 40
    q_d = np.ones((n, 7))
    rec = make_recording(n=n, q_d=q_d, dq_d=np.zeros((n, 7)))
    assert rec.n_samples == n and rec.n_joints == 7
    assert rec.fs == 100.0
    np.testing.assert_array_equal(rec.e, q_d - rec.q)
    np.testing.assert_array_equal(rec.de, -rec.dq)
    with pytest.raises(ValueError):
        rec.q[0, 0] = 1.0
    with pytest.raises(AttributeError):
        rec.q = rec.dq


def test_desired_signals_stay_absent():
    rec = make_recording()
    assert rec.q_d is None and rec.e is None and rec.de is None


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"q": np.zeros((49, 7))}, "'q'"),
        ({"tau_J": np.zeros((50, 6))}, "'tau_J'"),
        ({"t": np.r_[np.arange(25), np.arange(24, 49)] / 100.0}, "'t'"),
        ({"dq": np.full((50, 7), np.nan)}, "'dq'"),
        ({"tau_ext": np.full((50, 7), np.inf)}, "'tau_ext'"),
        ({"contact": np.full(50, 2)}, "'contact'"),
        ({"contact": np.zeros(50), "gesture": np.ones(50)}, "'gesture'"),
        ({"q_d": np.zeros((50, 7))}, "'q_d'"),
    ],
)
def test_violations_name_recording_and_field(overrides, field):
    with pytest.raises(RecordingError) as info:
        make_recording(**overrides)
    assert "'synthetic'" in str(info.value) and field in str(info.value)
    assert isinstance(info.value, ContactbenchError)


def test_joint_count_must_match_robot():
    with pytest.raises(RecordingError, match="robot 'panda' has 7"):
        make_recording(joints=6, meta=RecordingMeta(name="six", robot="panda"))
    with pytest.raises(UnknownRobotError, match="unknown robot 'ur5'"):
        make_recording(joints=6, meta=RecordingMeta(name="six", robot="ur5"))
    rec = make_recording(joints=6, meta=RecordingMeta(name="six", robot="ur5", urdf="/robots/ur5.urdf"))
    assert rec.n_joints == 6


def test_truth_shapes_are_checked():
    n = 50
    good = Truth(tau_ext=np.zeros((n, 7)), link=np.zeros(n, int), force=np.zeros((n, 3)))
    assert make_recording(truth=good).truth.link.dtype == np.int16
    with pytest.raises(RecordingError, match="truth.force"):
        make_recording(truth=Truth(tau_ext=np.zeros((n, 7)), link=np.zeros(n, int), force=np.zeros((n, 2))))


def test_time_is_held_at_nanoseconds():
    t = np.array([0.0, 0.0049994600703939795, 0.01])
    assert np.array_equal(quantize_time(t), [0.0, 0.004999460, 0.01])
    assert np.array_equal(quantize_time(quantize_time(t)), quantize_time(t))


def test_label_runs_and_events():
    labels = np.array([0, 0, 1, 1, 1, 0, 1])
    assert label_runs(labels) == [(0, 2), (2, 5), (5, 6), (6, 7)]
    assert label_runs(labels, value=1) == [(2, 5), (6, 7)]
    contact = np.zeros(50, np.uint8)
    contact[10:20] = 1
    gesture = contact * 2
    rec = make_recording(contact=contact, gesture=gesture)
    assert rec.contact_events() == [(10, 20)]
    assert rec.label_summary()["gesture_events"] == {"P": 1}


def test_slice_keeps_everything_aligned():
    contact = np.zeros(50, np.uint8)
    contact[5:9] = 1
    rec = make_recording(contact=contact, tau_ext=np.ones((50, 7)))
    part = rec.slice(4, 12)
    assert part.n_samples == 8
    np.testing.assert_array_equal(part.t, rec.t[4:12])
    np.testing.assert_array_equal(part.contact, contact[4:12])
    assert isinstance(part, Recording) and part.meta == rec.meta
