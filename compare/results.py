"""Typed results of a run: one `JobResult` per (detector, fold), with a `RecordingScore` per test recording.

They travel as JSON (the job cache under ``<run>/jobs/``): `to_dict` writes plain
values, `from_dict` reads them back and checks every field, so a damaged cache
file is reported (or recomputed), never read as a silently wrong number.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from contactbench.compare.localisation import LocalisationErrors
from contactbench.compare.metrics import (
    GESTURE_CLASSES,
    LINK_CLASSES,
    ONSET_BINS,
    ContactCounts,
    GestureCounts,
    IsolationCounts,
)
from contactbench.compare.operating import OperatingCurve
from contactbench.data.errors import FormatError


def _need(content: Any, key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(content, dict) or key not in content:
        raise FormatError(f"{where}: field {key!r} is missing")
    value = content[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise FormatError(f"{where}: field {key!r} has the wrong type ({type(value).__name__})")
    return value


def _number(content: Any, key: str, where: str, *, optional: bool = False) -> float | None:
    if optional and isinstance(content, dict) and content.get(key) is None:
        return None
    value = _need(content, key, (int, float), where)
    if not math.isfinite(value) and not math.isnan(value):
        raise FormatError(f"{where}: field {key!r} is not finite")
    return float(value)


def contact_counts_from_dict(content: Any, where: str) -> ContactCounts:
    """`ContactCounts` from its JSON form, every field checked."""
    values: dict[str, Any] = {}
    for f in fields(ContactCounts):
        if f.name in ("onset_delays", "release_delays", "event_delays"):
            items = _need(content, f.name, list, where)
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
                raise FormatError(f"{where}: field {f.name!r} must hold numbers")
            values[f.name] = tuple(float(v) for v in items)
        elif f.name in ("no_contact_seconds", "allowable_delay"):
            values[f.name] = _number(content, f.name, where)
        else:
            count = _need(content, f.name, int, where)
            if count < 0:
                raise FormatError(f"{where}: field {f.name!r} is negative")
            values[f.name] = count
    return ContactCounts(**values)


def _int_array(content: Any, key: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        array = np.asarray(_need(content, key, list, where), dtype=np.int64)
    except (TypeError, ValueError, OverflowError):
        raise FormatError(f"{where}: counts {key!r} are not integer arrays") from None
    if array.shape != shape or (array < 0).any():
        raise FormatError(f"{where}: counts {key!r} must be {shape} non-negative integers")
    return array


def gesture_counts_from_dict(content: Any, where: str) -> GestureCounts | None:
    """`GestureCounts` from its JSON form (None stays None), every array checked."""
    if content is None:
        return None
    k = len(GESTURE_CLASSES)
    shapes = {"confusion": (k, k), "contact_tp": (k,), "contact_fn": (k,), "event_confusion": (k, k),
              "events_missed": (k,), "onset_correct": (ONSET_BINS,), "onset_total": (ONSET_BINS,)}
    values = {}
    for key, shape in shapes.items():
        values[key] = _int_array(content, key, shape, where)
    return GestureCounts(**values)


def isolation_counts_from_dict(content: Any, where: str) -> IsolationCounts | None:
    """`IsolationCounts` from its JSON form (None stays None)."""
    if content is None:
        return None
    counts = {"confusion": _int_array(content, "confusion", (LINK_CLASSES, LINK_CLASSES), where),
              "events_missed": _int_array(content, "events_missed", (LINK_CLASSES,), where)}
    if "unseen_confusion" in content or "unseen_missed" in content:  # results of detectors that name some bodies
        counts["unseen_confusion"] = _int_array(content, "unseen_confusion", (LINK_CLASSES, LINK_CLASSES), where)
        counts["unseen_missed"] = _int_array(content, "unseen_missed", (LINK_CLASSES,), where)
    return IsolationCounts(**counts)


@dataclass(frozen=True)
class RecordingScore:
    """Scores of one detector on one test recording (counts, so that they pool)."""

    name: str
    pose: str | None
    contact: ContactCounts
    gesture: GestureCounts | None
    trained_on: tuple[str, ...] = ()
    isolation: IsolationCounts | None = None
    localisation: LocalisationErrors | None = None  # point and force-direction errors (simulated touches)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form (``trained_on`` is kept once per job, not per recording)."""
        gesture = None
        if self.gesture is not None:
            gesture = {f.name: getattr(self.gesture, f.name).tolist() for f in fields(self.gesture)}
        isolation = None
        if self.isolation is not None:
            isolation = {"confusion": self.isolation.confusion.tolist(),
                         "events_missed": self.isolation.events_missed.tolist()}
            if self.isolation.unseen_touches:
                isolation.update(unseen_confusion=self.isolation.unseen_confusion.tolist(),
                                 unseen_missed=self.isolation.unseen_missed.tolist())
        out = {"name": self.name, "pose": self.pose, "contact": asdict(self.contact), "gesture": gesture,
               "isolation": isolation}
        if self.localisation is not None:
            out["localisation"] = {"point_cm": self.localisation.point_cm,
                                   "direction_deg": self.localisation.direction_deg}
        return out

    @classmethod
    def from_dict(cls, content: Any, *, where: str, trained_on: tuple[str, ...] = ()) -> RecordingScore:
        name = _need(content, "name", str, where)
        pose = content.get("pose")
        if pose is not None and not isinstance(pose, str):
            raise FormatError(f"{where}: field 'pose' must be a string")
        inner = f"{where}, recording {name!r}"
        return cls(name=name, pose=pose, contact=contact_counts_from_dict(content.get("contact"), inner),
                   gesture=gesture_counts_from_dict(content.get("gesture"), inner), trained_on=trained_on,
                   isolation=isolation_counts_from_dict(content.get("isolation"), inner),
                   localisation=_localisation_from_dict(content.get("localisation"), inner))


def _localisation_from_dict(content: Any, where: str) -> LocalisationErrors | None:
    """`LocalisationErrors` from its JSON form (None stays None)."""
    if content is None:
        return None
    try:
        return LocalisationErrors([float(v) for v in content["point_cm"]], [float(v) for v in content["direction_deg"]])
    except (KeyError, TypeError, ValueError):
        raise FormatError(f"{where}: field 'localisation' needs lists 'point_cm' and 'direction_deg'") from None


@dataclass(frozen=True)
class Timeline:
    """One test recording's decisions, for the report's timeline figure."""

    recording: str
    contact: tuple[int, ...]
    gesture: tuple[int, ...]


@dataclass(frozen=True)
class JobResult:
    """What one (detector, fold) job produced: its scores, the fitted setting and its cost."""

    key: str
    detector: str
    family: str
    classifies_gestures: bool
    window: int
    params: dict[str, Any]
    fold: str
    trained_on: tuple[str, ...]
    tuned_threshold_scale: float | None
    fit_seconds: float
    process_seconds: float
    samples: int
    recording_seconds: float
    real_time_factor: float | None
    stream_latency_median_us: float
    stream_latency_p99_us: float
    recordings: tuple[RecordingScore, ...]
    timeline: Timeline | None = None
    #: the operating point chosen on the training side (threshold, its training FAR/DFR/DD, where), if any
    operating: dict[str, Any] | None = None
    #: the test-side operating curve (`compare.operating.OperatingCurve`), if the detector has a threshold
    curve: OperatingCurve | None = None
    #: CPU time of the same updates (None in results cached before it was measured).
    stream_cpu_median_us: float | None = None
    stream_cpu_p99_us: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form (the job cache file)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("recordings", "timeline", "curve")}
        out["curve"] = None if self.curve is None else self.curve.to_dict()
        out["trained_on"] = list(self.trained_on)
        out["recordings"] = [r.to_dict() for r in self.recordings]
        out["timeline"] = None if self.timeline is None else {
            "recording": self.timeline.recording, "contact": list(self.timeline.contact),
            "gesture": list(self.timeline.gesture),
        }
        return out

    @classmethod
    def from_dict(cls, content: Any, *, where: str) -> JobResult:
        """Read a job cache document; a `FormatError` names ``where`` and the bad field."""
        if not isinstance(content, dict):
            raise FormatError(f"{where}: not a job result (a JSON object)")
        trained_on = tuple(_need(content, "trained_on", list, where))
        if not all(isinstance(n, str) for n in trained_on):
            raise FormatError(f"{where}: field 'trained_on' must list recording names")
        recordings = tuple(
            RecordingScore.from_dict(r, where=where, trained_on=trained_on)
            for r in _need(content, "recordings", list, where)
        )
        timeline = content.get("timeline")
        if timeline is not None:
            try:
                timeline = Timeline(recording=_need(timeline, "recording", str, where),
                                    contact=tuple(int(v) for v in _need(timeline, "contact", list, where)),
                                    gesture=tuple(int(v) for v in _need(timeline, "gesture", list, where)))
            except (TypeError, ValueError):
                raise FormatError(f"{where}: field 'timeline' holds non-integers") from None
        params = _need(content, "params", dict, where)
        operating = content.get("operating")
        if operating is not None and not isinstance(operating, dict):
            raise FormatError(f"{where}: field 'operating' must be an object")
        curve = content.get("curve")
        curve = None if curve is None else OperatingCurve.from_dict(curve, where=where)
        return cls(
            key=_need(content, "key", str, where), detector=_need(content, "detector", str, where),
            family=_need(content, "family", str, where),
            classifies_gestures=_need(content, "classifies_gestures", bool, where),
            window=_need(content, "window", int, where), params=params, fold=_need(content, "fold", str, where),
            trained_on=trained_on,
            tuned_threshold_scale=_number(content, "tuned_threshold_scale", where, optional=True),
            fit_seconds=_number(content, "fit_seconds", where),
            process_seconds=_number(content, "process_seconds", where),
            samples=_need(content, "samples", int, where),
            recording_seconds=_number(content, "recording_seconds", where),
            real_time_factor=_number(content, "real_time_factor", where, optional=True),
            stream_latency_median_us=_number(content, "stream_latency_median_us", where),
            stream_latency_p99_us=_number(content, "stream_latency_p99_us", where),
            recordings=recordings, timeline=timeline, operating=operating, curve=curve,
            stream_cpu_median_us=_number(content, "stream_cpu_median_us", where, optional=True),
            stream_cpu_p99_us=_number(content, "stream_cpu_p99_us", where, optional=True),
        )
