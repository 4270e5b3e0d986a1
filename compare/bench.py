"""`compare bench`: how fast each detector runs on this machine, against real-time budgets.

Each detector is fitted on a few recordings of the dataset, then timed on another:
``update()`` per sample after warm-up (median and p99 over up to 1,000 updates) and
``process()`` over the whole recording (samples per second). A detector meets a
rate's budget when its p99 update time is below the sample period (5 ms at 200 Hz,
1 ms at 1 kHz).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from contactbench.compare import registry
from contactbench.data.dataset import Dataset
from contactbench.data.errors import ContactbenchError

UPDATES = 1000


def _recordings(root: str, classifies: bool):
    dataset = Dataset.open(root)
    gestures = [e for e in dataset.entries if e.labels.get("gesture_events")]
    pool = gestures if classifies and gestures else [e for e in dataset.entries if e.labels.get("contact_events", 0)]
    pool = pool or dataset.entries
    train = [dataset.load(e) for e in pool[:-1][:6]] or [dataset.load(pool[0])]
    return train, dataset.load(pool[-1])


def _timing_row(name: str, times: list[float], batch: float, **extra: Any) -> dict[str, Any]:
    """A bench row from per-update times (s) and a batch throughput (samples/s)."""
    times = np.array(times)
    p99 = float(np.percentile(times, 99))
    return {"detector": name, "median_us": float(np.median(times)) * 1e6, "p99_us": p99 * 1e6,
            "batch_samples_per_s": batch, **extra, "meets_200hz": p99 < 5e-3, "meets_1khz": p99 < 1e-3}


def bench_one(name: str, root: str) -> dict[str, Any]:
    """Timings of one registered detector (learned ones trained for 3 epochs: speed does not depend on it)."""
    from contactbench.compare.harness import cap_epochs

    detector = registry.make(name, **cap_epochs([name], {}, 3).get(name, {}))
    train, test = _recordings(root, bool(detector.get_tag("classifies_gestures")))
    detector.fit(train)
    start = time.perf_counter()
    detector.process(test)
    cold = test.n_samples / (time.perf_counter() - start)
    start = time.perf_counter()
    detector.process(test)  # again: the recording's rigid-body terms (and caches) are shared now
    batch = test.n_samples / (time.perf_counter() - start)
    detector.reset(test.meta)
    warm = min(test.n_samples // 3, 300)
    times = []
    for k, sample in enumerate(test.samples()):
        begin = time.perf_counter()
        detector.update(sample)
        if k >= warm:
            times.append(time.perf_counter() - begin)
        if len(times) >= UPDATES:
            break
    return _timing_row(name, times, batch, batch_first_samples_per_s=cold)


REFERENCE = "pinocchio"


def pinocchio_reference(root: str) -> dict[str, Any]:
    """The bare Pinocchio calls one momentum-observer step needs (crba, Coriolis matrix, gravity), per sample.

    The yardstick for the observers' streaming overhead: ``compare bench`` prints each
    model-based detector's update time as a ratio of this.
    """
    import pinocchio as pin

    from contactbench.data.robot import RobotModel

    _, test = _recordings(root, False)
    model = RobotModel.for_recording(test.meta)
    data = model.create_data()
    times = []
    for k in range(min(test.n_samples, UPDATES + 100)):
        q, dq = test.q[k], test.dq[k]
        begin = time.perf_counter()
        pin.crba(model.model, data, q)
        pin.computeCoriolisMatrix(model.model, data, q, dq)
        pin.computeGeneralizedGravity(model.model, data, q)
        if k >= 100:
            times.append(time.perf_counter() - begin)
    return _timing_row(REFERENCE, times, 1.0 / float(np.mean(times)))


OBSERVER = "momentum observer"


def observer_row(root: str) -> dict[str, Any]:
    """The streaming first-order momentum observer alone (`MomentumObserver.update`), per sample.

    Timed on the same samples as `pinocchio_reference`, so their ratio is the observer's
    own overhead over the Pinocchio calls it needs.
    """
    from contactbench.data.robot import RobotModel
    from contactbench.observers.residuals import MomentumObserver

    _, test = _recordings(root, False)
    model = RobotModel.for_recording(test.meta)
    observer = MomentumObserver()
    observer.reset(model, test.t[0], test.q[0], test.dq[0], test.tau_J[0])
    times = []
    for k in range(1, min(test.n_samples, UPDATES + 100)):
        t, q, dq, tau_J = test.t[k], test.q[k], test.dq[k], test.tau_J[k]
        begin = time.perf_counter()
        observer.update(t, q, dq, tau_J)
        if k >= 100:
            times.append(time.perf_counter() - begin)
    MomentumObserver().run(model, test)  # the first run computes the recording's rigid-body terms ...
    start = time.perf_counter()
    MomentumObserver().run(model, test)  # ... which every later run shares
    batch = test.n_samples / (time.perf_counter() - start)
    return _timing_row(OBSERVER, times, batch)


def bench(
    names: Sequence[str], root, *, progress: Callable[[Iterable, int], Iterable] | None = None
) -> list[dict[str, Any]]:
    """`bench_one` for every name, in order; a detector that cannot run on the data gets a row saying why
    (e.g. a learned detector on unlabelled recordings, which it cannot be trained on)."""
    def one(name: str) -> dict[str, Any]:
        try:
            return bench_one(name, str(root))
        except ContactbenchError as exc:
            return {"detector": name, "skipped": str(exc)}

    items = (one(name) for name in names)
    rows = [pinocchio_reference(str(root)), observer_row(str(root))] + list(
        progress(items, len(names)) if progress else items
    )
    reference = rows[0]["median_us"]
    for row in rows[1:]:
        if "median_us" in row:
            row["ratio_to_pinocchio"] = row["median_us"] / reference
    return rows
