"""Threshold tuning: sweep the threshold scale of a detector on training recordings.

For each scale the detector (fitted once on the training recordings: noise
statistics) decides on the same training recordings and is scored with the
paper's metric; the operating point is the scale that meets a false-alarm target
with the fewest detection failures (``target_far``), or the one with the best
accuracy (``maximize="acc"``). Tuning never sees test recordings: pass only the
training side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactbench.compare.metrics import DEFAULT_ALLOWABLE_DELAY, contact_metrics, pool
from contactbench.data.detector import Detector
from contactbench.data.errors import DetectorError
from contactbench.data.recording import Recording

DEFAULT_SCALES = tuple(float(s) for s in np.round(np.geomspace(0.3, 6.0, 25), 4))


@dataclass(frozen=True)
class SweepPoint:
    """Pooled training-set figures at one threshold scale."""

    scale: float
    acc: float
    dfr: float
    far: float
    dd: float
    missed_onsets: int
    false_alarms_per_min: float


@dataclass(frozen=True)
class TuningResult:
    """The sweep, the chosen point and the parameters to write."""

    detector: str
    points: list[SweepPoint]
    chosen: SweepPoint
    criterion: str
    params: dict[str, Any]
    trained_on: tuple[str, ...] = field(default_factory=tuple)


def threshold_path(detector: Detector) -> str | None:
    """The detector's threshold-scale parameter: ``threshold_scale``, a nested ``part__threshold_scale``, or None."""
    paths = [k for k in detector.get_params(deep=True) if k == "threshold_scale" or k.endswith("__threshold_scale")]
    return min(paths, key=len) if paths else None


def sweep(
    detector: Detector, recordings: Sequence[Recording], *, scales: Sequence[float] = DEFAULT_SCALES,
    allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
) -> list[SweepPoint]:
    """Pooled contact figures of ``detector`` at each threshold scale, on ``recordings``.

    A detector whose contact decision comes from a nested one (the gesture rules'
    ``contact``) has that one swept: the part that owns the threshold scale.
    """
    detector = contact_part(detector)
    labelled = [r for r in recordings if r.contact is not None]
    if not labelled:
        raise DetectorError("tuning needs labelled recordings")
    model = detector.clone().fit(labelled)
    decisions = scale_decider(model, labelled, fit_on=labelled)
    points = []
    for scale in scales:
        counts = [
            contact_metrics(r.contact, contact, r.t, allowable_delay=allowable_delay)
            for r, contact in zip(labelled, decisions(scale))
        ]
        total = pool(counts)
        points.append(SweepPoint(
            scale=float(scale), acc=total.acc, dfr=total.dfr, far=total.far, dd=total.dd,
            missed_onsets=total.missed_onsets, false_alarms_per_min=total.false_alarms_per_min,
        ))
    return points


def contact_part(detector: Detector) -> Detector:
    """The part of ``detector`` that owns its threshold scale (itself, or the nested ``contact`` of gesture rules)."""
    path = threshold_path(detector)
    if path is None:
        raise DetectorError(f"{type(detector).__name__} has no threshold_scale to tune")
    return detector if path == "threshold_scale" else detector.get_params(deep=True)[path.rsplit("__", 1)[0]]


def scale_decider(model: Detector, recordings: Sequence[Recording], *, fit_on: Sequence[Recording]):
    """A function of a threshold scale giving the fitted ``model``'s contact decisions on ``recordings``.

    A detector tagged ``reusable_estimate`` (the observers: ``estimate``/``decide``) estimates each
    recording once and decides at every scale; any other is refitted per scale on ``fit_on`` (its
    training side).
    """
    if model.get_tag("reusable_estimate"):
        # one estimate per recording, reused for every scale (the costly part is the dynamics)
        estimates = [model.estimate(r) for r in recordings]

        def decisions(scale):
            return [model.decide(r, e, threshold_scale=scale).contact for r, e in zip(recordings, estimates)]
    else:
        def decisions(scale):
            scaled = model.clone().set_params(threshold_scale=scale).fit(list(fit_on))
            return [scaled.process(r).contact for r in recordings]
    return decisions


def choose(points: Sequence[SweepPoint], *, target_far: float | None = 1.0,
           maximize: str | None = None) -> tuple[SweepPoint, str]:
    """The operating point: lowest DFR with FAR <= target (ties: shorter delay), or the best ACC."""
    if maximize is not None:
        if maximize != "acc":
            raise DetectorError(f"--maximize supports 'acc', got {maximize!r}")
        best = max(points, key=lambda p: (_num(p.acc), -p.scale))
        return best, "maximize acc"
    feasible = [p for p in points if not math.isnan(p.far) and p.far <= target_far]
    if not feasible:  # nothing meets the target: take the quietest point and say so
        best = min(points, key=lambda p: (_num(p.far, math.inf), p.scale))
        return best, f"no scale reaches FAR <= {target_far} %; lowest FAR"
    best = min(feasible, key=lambda p: (round(_num(p.dfr, math.inf), 2), _num(p.dd, math.inf), p.far))
    return best, f"lowest DFR with FAR <= {target_far} %"


def _num(value: float, default: float = -math.inf) -> float:
    return default if math.isnan(value) else value


def tune(
    name: str, detector: Detector, recordings: Sequence[Recording], *, target_far: float | None = 1.0,
    maximize: str | None = None, scales: Sequence[float] = DEFAULT_SCALES,
    allowable_delay: float = DEFAULT_ALLOWABLE_DELAY,
) -> TuningResult:
    """Sweep and choose; the result's ``params`` are the detector's plain parameters with the chosen scale."""
    points = sweep(detector, recordings, scales=scales, allowable_delay=allowable_delay)
    chosen, criterion = choose(points, target_far=target_far, maximize=maximize)
    params = {**detector.leaf_params(), threshold_path(detector): chosen.scale}
    return TuningResult(name, points, chosen, criterion, params, tuple(r.name for r in recordings))


def write_config(result: TuningResult, path, *, force: bool = False,
                 allowable_delay: float = DEFAULT_ALLOWABLE_DELAY) -> None:
    """Write the chosen parameters as TOML (``detector``, ``[params]``, ``[tuning]``), atomically."""
    import tomli_w

    from contactbench.data.atomic import atomic_output, plain

    chosen = result.chosen
    content = {
        "detector": result.detector,
        "params": plain(result.params, drop_none=True),
        "tuning": {
            "criterion": result.criterion, "allowable_delay_s": allowable_delay,
            "threshold_scale": chosen.scale, "train_acc_pct": chosen.acc, "train_dfr_pct": chosen.dfr,
            "train_far_pct": chosen.far, "train_dd_ms": _num(chosen.dd, -1.0),
            "trained_on": list(result.trained_on),
        },
    }
    with atomic_output(path, force=force) as tmp:
        tmp.write_text(tomli_w.dumps(content))


def plot_sweep(result: TuningResult, path, *, force: bool = False) -> None:
    """ROC-style figure: DFR vs FAR and detection delay vs FAR over the sweep, chosen point marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contactbench.data.atomic import atomic_output

    far = [p.far for p in result.points]
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    left.plot(far, [p.dfr for p in result.points], "o-", ms=3)
    right.plot(far, [p.dd for p in result.points], "o-", ms=3)
    for axis, value, label in ((left, result.chosen.dfr, "DFR (%)"),
                               (right, result.chosen.dd, "mean detection delay (ms)")):
        axis.plot([result.chosen.far], [value], "r*", ms=12, label=f"chosen: scale {result.chosen.scale:g}")
        axis.set_xlabel("FAR (%)")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    fig.suptitle(f"{result.detector}: threshold sweep on {len(result.trained_on)} training recordings")
    with atomic_output(path, force=force) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
