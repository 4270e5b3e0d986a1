import numpy as np
import pytest
import scipy.signal

from contactbench.representations.spectral import REPRESENTATIONS, flat, lstm, rt, shapes, stft, stt
from contactbench.representations.windows import channel_matrix, window_ends, window_labels, windows


@pytest.fixture(scope="module")
def real_windows(real_trials):
    matrix = channel_matrix(real_trials["a4"])
    ends = window_ends(matrix.shape[0], 14)
    return matrix, ends, windows(matrix, ends)


def test_channels_are_joint_major(real_trials):
    rec = real_trials["a4"]
    matrix = channel_matrix(rec)
    assert matrix.shape == (rec.n_samples, 28)
    for joint in range(7):
        np.testing.assert_array_equal(matrix[:, 4 * joint + 0], rec.e[:, joint])
        np.testing.assert_array_equal(matrix[:, 4 * joint + 1], rec.de[:, joint])
        np.testing.assert_array_equal(matrix[:, 4 * joint + 2], rec.tau_J[:, joint])
        np.testing.assert_array_equal(matrix[:, 4 * joint + 3], rec.tau_ext[:, joint])


def test_windows_end_at_their_newest_sample(real_windows):
    matrix, ends, w = real_windows
    assert w.shape == (ends.size, 28, 28) and ends[0] == 27 and np.all(np.diff(ends) == 14)
    np.testing.assert_array_equal(w[3], matrix[ends[3] - 27:ends[3] + 1].T)


def test_stft_equals_28_scipy_calls(real_windows):
    _, _, w = real_windows
    ours = stft(w[:5])
    assert ours.shape == (5, 28, 9, 13)
    for i in range(5):
        for c in range(28):
            _, _, z = scipy.signal.stft(w[i, c], fs=200, nperseg=16, noverlap=15, window="hamming", boundary=None)
            np.testing.assert_allclose(ours[i, c], np.abs(z), rtol=0, atol=1e-9)


def test_shapes_and_layouts(real_windows):
    _, _, w = real_windows
    for name, function in REPRESENTATIONS.items():
        assert function(w).shape == (w.shape[0], *shapes(7)[name]), name
    x = w[0]
    np.testing.assert_array_equal(stt(w)[0, 5, :, 3], x[5, 3:19])  # column i = x[i:i+16]
    np.testing.assert_array_equal(rt(w)[0, 10, 2, 1], x[4 * 2 + 1, 10])  # (time, joint, feature)
    np.testing.assert_array_equal(
        lstm(w)[0, 3, :8], [x[12, 0], x[13, 0], x[14, 0], x[15, 0], x[12, 1], x[13, 1], x[14, 1], x[15, 1]]
    )
    np.testing.assert_array_equal(flat(w)[0], lstm(w)[0].ravel())


def test_window_labels():
    gesture = np.zeros(60, int)
    gesture[20:25] = 2
    gesture[40:60] = 3
    ends = window_ends(60, 1)
    paper = window_labels(gesture, ends, mode="paper")
    causal = window_labels(gesture, ends, mode="causal")
    # window ending at 27 covers 0..27: contains the push -> P; its newest sample is NC
    assert paper[ends == 27][0] == 2 and causal[ends == 27][0] == 0
    # window ending at 52 covers 25..52: only the grab -> G (first non-NC)
    assert paper[ends == 52][0] == 3 and causal[ends == 52][0] == 3
    # window ending at 45 covers 18..45: push first, then grab -> the first, P
    assert paper[ends == 45][0] == 2
