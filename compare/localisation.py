"""Where on the robot, scored: contact-point and force-direction errors per touch (simulator truth).

For each true touch (a run of contact label 1) the detector's last decision inside it that
names a body (its estimate from every sample of the touch) is compared with the simulator's
truth: the contact point the plant applied the force at (``meta.extra["touches"][i]["point"]``,
in the touched body's joint frame) and the true net force's direction at that sample (base
frame). A point error is scored only where the named body rides on the true body's joint (the
same frame); touches without a named body or without a stated point are left out.

A detector that can name only the bodies its training side touched (a learned link head's
``link_classes_``) is scored on those apart: `nameable_bodies` states them, and
the report gives its accuracy on the bodies it could name beside the number of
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
