"""Labels from touch intervals: a lab labels a few recordings by hand (start, end, gesture per touch).

The CSV has a header and one row per touch: ``start_s,end_s,gesture``, stamps in
seconds from the recording's start (or absolute epoch seconds), gesture as a name
(``ST``, ``P``, ``G``, ``DT``) or its id (1..4). Without a ``gesture`` column the
labels are contact only. A sample is in contact when ``start_s <= t < end_s``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from contactbench.data.errors import FormatError
from contactbench.data.recording import GESTURE_IDS, GESTURES, Recording


def read_intervals(path: str | Path) -> list[tuple[float, float, int | None]]:
    """(start_s, end_s, gesture id or None) per touch, sorted, checked: finite, end after start, no overlap."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as stream:
            rows = list(csv.DictReader(stream))
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise FormatError(f"{path}: not a readable CSV ({type(exc).__name__})") from None
    if not rows or not {"start_s", "end_s"} <= set(rows[0]):
        raise FormatError(f"{path}: expected a header with columns start_s, end_s[, gesture] and one row per touch")
    intervals = []
    for line, row in enumerate(rows, start=2):
        try:
            if not all(str(row[key]).isascii() for key in ("start_s", "end_s")):
                raise ValueError  # Python reads other scripts' digits ("\u0663" is 3): a CSV number is ASCII
            start, end = float(row["start_s"]), float(row["end_s"])
        except (TypeError, ValueError):
            raise FormatError(f"{path}: line {line}: start_s and end_s must be numbers") from None
        if not (math.isfinite(start) and math.isfinite(end)) or end <= start:
            raise FormatError(f"{path}: line {line}: need finite start_s < end_s, got {start} and {end}")
        gesture = None
        if "gesture" in row and row["gesture"] not in (None, ""):
            text = row["gesture"].strip()
            gesture = GESTURE_IDS.get(text.upper())
            if gesture is None and text.isascii() and text.isdigit() and int(text) in GESTURES:
                gesture = int(text)
            if gesture is None or gesture == 0:
                raise FormatError(f"{path}: line {line}: gesture {text!r} is not one of ST, P, G, DT (or 1..4)")
        intervals.append((start, end, gesture))
    intervals.sort()
    for (s0, e0, _), (s1, _, _) in zip(intervals, intervals[1:]):
        if s1 < e0:
            raise FormatError(f"{path}: touches overlap ({s0}-{e0} s and one from {s1} s)")
    return intervals


def apply_intervals(recording: Recording, intervals: list[tuple[float, float, int | None]], *,
                    absolute: bool = False) -> Recording:
    """The recording with contact (and gesture, where every interval names one) labels from the intervals."""
    t = recording.t
    if absolute:
        t = t + int(recording.meta.extra.get("start_time_ns", 0) or 0) / 1e9
    contact = np.zeros(recording.n_samples, np.uint8)
    gesture = np.zeros(recording.n_samples, np.int8)
    for start, end, gid in intervals:
        inside = (t >= start) & (t < end)
        contact[inside] = 1
        gesture[inside] = gid or 0
    if intervals and not contact.any():
        span = f"{t[0]:.3f}-{t[-1]:.3f} s" + (" (absolute)" if absolute else " from the start")
        raise FormatError(f"recording {recording.name!r}: no interval falls inside its {span}")
    named = all(gid is not None for _, _, gid in intervals) and bool(intervals)
    return recording.replace(contact=contact, gesture=gesture if named else None)
