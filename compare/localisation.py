"""Where on the robot, scored: contact-point and force-direction errors per touch (simulator truth).

For each true touch (a run of contact label 1) the detector's last decision inside it that
names a body (its estimate from every sample of the touch) is compared with the simulator's
truth: the contact point the plant applied the force at (``meta.extra["touches"][i]["point"]``,
in the touched body's joint frame) and the true net force's direction at that sample (base
frame). A point error is scored only where the named body rides on the true body's joint (the
same frame); touches without a named body or without a stated point are left out.

A detector that can name only the bodies its training side touched (a learned link head's
``link_classes_``) is scored on those apart: `nameable_bodies` states them, and
`localisation_markdown` reports its accuracy on the bodies it could name beside the number of
touches on bodies it never saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contactbench.data.recording import label_runs


@dataclass
class LocalisationErrors:
    """Per-touch errors of one or more recordings: point (cm) and force direction (degrees)."""

    point_cm: list[float] = field(default_factory=list)
    direction_deg: list[float] = field(default_factory=list)

    def __add__(self, other: LocalisationErrors) -> LocalisationErrors:
        return LocalisationErrors(self.point_cm + other.point_cm, self.direction_deg + other.direction_deg)

    def summary(self) -> dict[str, float]:
        """Median and 90th percentile of each error, and how many touches each counts."""
        def q(values: list[float], p: float) -> float:
            return float(np.quantile(values, p)) if values else math.nan

        return {"point_error_median_cm": q(self.point_cm, 0.5), "point_error_p90_cm": q(self.point_cm, 0.9),
                "point_error_touches": len(self.point_cm), "direction_error_median_deg": q(self.direction_deg, 0.5),
                "direction_error_p90_deg": q(self.direction_deg, 0.9),
                "direction_error_touches": len(self.direction_deg)}


def localisation_errors(recording, decisions, *, n_joints: int | None = None) -> LocalisationErrors:
    """Point and direction errors of a detector's decisions (``contact_point``/``contact_force`` diagnostics)."""
    out = LocalisationErrors()
    point, force = decisions.diagnostics.get("contact_point"), decisions.diagnostics.get("contact_force")
    if recording.truth is None or recording.contact is None or point is None or force is None:
        return out
    n = recording.n_joints if n_joints is None else n_joints
    touches = (recording.meta.extra or {}).get("touches", [])
    t = recording.t - recording.t[0]
    for s, e in label_runs(np.asarray(recording.contact).astype(np.int8), value=1):
        named = np.flatnonzero(decisions.link[s:e] >= 0)
        if named.size == 0:
            continue
        k = s + int(named[-1])
        true_force = recording.truth.force[k]
        if np.linalg.norm(true_force) > 0 and np.all(np.isfinite(force[k])) and np.linalg.norm(force[k]) > 0:
            cosine = true_force @ force[k] / (np.linalg.norm(true_force) * np.linalg.norm(force[k]))
            out.direction_deg.append(float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))))
        body = int(recording.truth.link[k])
        began = [x for x in touches if x["link"] == body and x["start"] <= t[s] + 0.05 and "point" in x]
        touch = max(began, key=lambda x: x["start"]) if began else None  # the latest touch begun by then
        if touch is not None and min(int(decisions.link[k]), n) == min(body, n):
            out.point_cm.append(100.0 * float(np.linalg.norm(point[k] - np.asarray(touch["point"]))))
    return out


def nameable_bodies(detector) -> tuple[int, ...] | None:
    """The bodies a fitted detector can name at all: a learned link head's training bodies, or None (any)."""
    classes = getattr(detector, "link_classes_", None)
    return None if classes is None else tuple(int(c) for c in classes)


def localisation_markdown(results) -> str:
    """The report's localisation section: body per touch, and point and direction errors, per detector.

    ``results`` are `JobResult`s. Body accuracy is per touch over every test recording that names
    touched bodies (the real trials and the simulator); "on bodies it could name" leaves out the
    touches on bodies the detector never saw in training (counted in the next column; 0 for the
    model-based localisers, which can name every body). Points and directions: simulated touches only.
    """
    from contactbench.compare.metrics import pool
    from contactbench.compare.report import _fmt, _md

    body_lines, error_lines = [], []
    for name in dict.fromkeys(r.detector for r in results):
        records = [rec for job in results if job.detector == name for rec in job.recordings]
        isolated = [rec.isolation for rec in records if rec.isolation is not None]
        if isolated:
            counts = pool(isolated)
            body_lines.append(f"| {_md(name)} | {int(counts.confusion.sum())} | {_fmt(counts.acc)} | "
                              f"{_fmt(counts.seen_acc)} | {counts.unseen_touches} | "
                              f"{int(counts.events_missed.sum())} |")
        errors = [rec.localisation for rec in records if rec.localisation is not None]
        if errors:
            row = sum(errors[1:], errors[0]).summary()
            error_lines.append(f"| {_md(name)} | {_fmt(row['point_error_median_cm'])} | "
                               f"{_fmt(row['point_error_p90_cm'])} | {row['point_error_touches']} | "
                               f"{_fmt(row['direction_error_median_deg'])} | {_fmt(row['direction_error_p90_deg'])} | "
                               f"{row['direction_error_touches']} |")
    parts = []
    if body_lines:
        parts.append("| detector | touches named | body % | on bodies it could name % | touches on bodies never "
                     "trained on | touches not named |\n|---|---|---|---|---|---|\n" + "\n".join(body_lines))
    if error_lines:
        parts.append("| detector | point median cm | point p90 cm | touches | direction median deg | direction p90 deg "
                     "| touches |\n|---|---|---|---|---|---|---|\n" + "\n".join(error_lines))
    return "\n\n".join(parts)
