"""Speed of every detector: streaming latency per sample and batch throughput.

Skipped by ``make test``; run with ``make bench``. Figures are medians over rounds
(pytest-benchmark), reported per sample in ``extra_info``.
"""

import pytest

from compare import registry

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
