"""Speed of every detector: streaming latency per sample and batch throughput.

Run with ``make bench`` (``make test`` collects tests/ only). Figures are medians over
rounds (pytest-benchmark), reported per sample in ``extra_info``.
"""

import pytest

from contactbench.compare import registry

NAMES = registry.names()


@pytest.fixture(scope="module")
def fitted_detectors(real_trials, gesture_contract_data):
    detectors = {}
    for name in NAMES:
        detector = registry.make(name)
        if detector.get_tag("classifies_gestures"):
            train, test = gesture_contract_data
        else:
            train, test = [real_trials["a4"]], real_trials["b8"]
        detectors[name] = (detector.fit(train), test)
    return detectors


@pytest.mark.benchmark(group="stream")
@pytest.mark.parametrize("name", NAMES)
def test_streaming_update(benchmark, fitted_detectors, name):
    """One update() per call, on a real (or simulated) recording past its bias window."""
    detector, recording = fitted_detectors[name]
    samples = list(recording.samples())
    detector.reset(recording.meta)
    for sample in samples[:200]:
        detector.update(sample)
    feed = iter(samples[200:])  # time must keep increasing: one pass, no wrap-around
    rounds = min(2000, len(samples) - 260)
    benchmark.pedantic(lambda: detector.update(next(feed)), rounds=rounds, warmup_rounds=50)
    benchmark.extra_info["median_us"] = benchmark.stats.stats.median * 1e6


@pytest.mark.benchmark(group="batch")
@pytest.mark.parametrize("name", NAMES)
def test_batch_process(benchmark, fitted_detectors, name):
    detector, recording = fitted_detectors[name]
    benchmark.pedantic(detector.process, args=(recording,), rounds=3, warmup_rounds=1)
    benchmark.extra_info["samples_per_second"] = recording.n_samples / benchmark.stats.stats.median


@pytest.fixture(scope="module")
def one_window(real_trials):
    from contactbench.representations.windows import channel_matrix, window_ends, windows

    matrix = channel_matrix(real_trials["a4"])
    return windows(matrix, window_ends(matrix.shape[0], 1)[400:401])


@pytest.mark.benchmark(group="representation")
def test_stft_one_window_vectorised(benchmark, one_window):
    """All 28 channels of one window at once (compare with test_stft_one_window_28_scipy_calls)."""
    from contactbench.representations.spectral import stft

    benchmark(stft, one_window)


@pytest.mark.benchmark(group="representation")
def test_stft_one_window_28_scipy_calls(benchmark, one_window):
    import scipy.signal

    def reference():
        return [scipy.signal.stft(one_window[0, c], fs=200, nperseg=16, noverlap=15, window="hamming", boundary=None)
                for c in range(28)]

    benchmark(reference)


@pytest.mark.benchmark(group="window latency")
@pytest.mark.parametrize("name", ["stft2dcnn", "stft3dcnn", "stft3dcnn-4+7", "stt2dcnn", "stt3dcnn", "stt3dcnn-7+1",
                                  "rt2dcnn", "rt3dcnn", "lstm"])
def test_network_window_latency(benchmark, one_window, name):
    """Representation + forward pass of one window, batch 1, one thread (untrained weights: same cost)."""
    import numpy as np
    import torch

    from contactbench.learned.models import ARCHITECTURES, build_network
    from contactbench.representations.spectral import REPRESENTATIONS

    torch.set_num_threads(1)
    network = build_network(name, 4, 7).eval()
    represent = REPRESENTATIONS[ARCHITECTURES[name].representation]

    def one():
        with torch.inference_mode():
            return network(torch.from_numpy(represent(one_window).astype(np.float32)))

    benchmark.pedantic(one, rounds=300, warmup_rounds=20)


@pytest.mark.benchmark(group="mcap")
def test_decode_speed(benchmark, real_trials, tmp_path):
    from contactbench.data.mcap_io import read_mcap, write_mcap

    """Samples per second decoded by `read_mcap` (rosbags), on a real 200 Hz trial."""
    rec = real_trials["a4"]
    path = write_mcap(rec, tmp_path / "a4.mcap")
    back = benchmark(read_mcap, path, cache=False)
    assert back.n_samples == rec.n_samples
    benchmark.extra_info["samples_per_second"] = rec.n_samples / benchmark.stats.stats.median
