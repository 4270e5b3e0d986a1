"""Contact isolation: which body was touched, from the observer residual and the contact Jacobians.

A force F at a point c of body b shows in the joints as tau = J_c(q)^T F, and only in
joints 1..b (a body moves with the joints before it). `ContactIsolator` fits that
model to a residual at candidate points on every body's surface (rings around the
joint axis at the robot table's site heights) by weighted least squares, each joint
weighted by the residual's noise, and names the body whose best point leaves the
smallest weighted error, preferring the nearer body to the base unless a farther one
fits better by more than ``margin`` (a farther body can also produce every torque
pattern of a nearer one by pushing through the joints between; on the real trials this
raises the share of touches named on the right link from 35 % to 65 %) (Haddadin, De Luca,
Albu-Schäffer, "Robot Collisions: A Survey on Detection, Isolation, and Identification", IEEE T-RO 33(6), 2017, §V;
Manuelli and Tedrake, "Localizing external contact using proprioceptive sensors",
IROS 2016, fit J_c^T F to the residual over candidate surface points the same way).

`IsolatingDetector` wraps an `ObserverDetector`. By default (``method="surface"``) it
localises every event on the robot's collision surface with friction-cone fits
(`observers.localisation.SurfaceLocaliser`); with ``method="rings"`` it uses
`ContactIsolator` as before: inside each detected event it isolates the residual at the
event's running peak (the sample of largest
normalised magnitude so far, the best signal-to-noise ratio seen yet), so the named
body only uses samples up to now.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from contactbench.data.detector import Decision, Decisions, Detector
from contactbench.data.params import Params, instance, number, one_of
from contactbench.data.recording import Recording, RecordingMeta, Sample
from contactbench.observers.detector import ObserverDetector, _nominal_dt
from contactbench.observers.localisation import RunningNoise, SurfaceLocaliser, _EventSurface


class ContactIsolator(Params):
    """Names the touched body of a residual by least squares over candidate contact points.

    Parameters
    ----------
    angles : int
        Candidate points per ring around a body's axis (evenly spaced).
    ridge : float
        Tikhonov term of the 3-parameter force fit (N^-2 relative), keeps points near an axis stable.
    margin : float
        A body farther from the base is named only if its weighted squared misfit is lower
        than every nearer body's by more than this (in noise variances; 9 = a 3-sigma gain).

    Attributes
    ----------
    errors_ : ndarray (bodies,)
        Weighted squared error of each body's best point at the last `isolate` call.
    force_ : ndarray (3,)
        The fitted force (N, base frame) of the named body's best point.
    """

    _constraints = {"angles": number(3, 3600, integer=True), "ridge": number(0.0, 1e6), "margin": number(0.0, 1e6)}

    def __init__(self, *, angles: int = 8, ridge: float = 1e-6, margin: float = 9.0):
        self.angles = angles
        self.ridge = ridge
        self.margin = margin

    def reset(self, model, robot=None) -> ContactIsolator:
        """Candidate points of every body of ``model`` (sites of ``robot``, a `RobotSpec`, where it lists them)."""
        from contactbench.data.sim.touches import OTHER_LINK_SITES

        self.check_params()
        self._model = model
        self._data = model.create_data()
        n = model.n_joints
        sites = getattr(robot, "sites", {}) or {}
        has_hand = robot is not None and getattr(robot, "hand_link", None) == n + 1 and (n + 1) in sites
        angle = 2 * np.pi * np.arange(self.angles) / self.angles
        self._bodies = []
        for body in range(1, n + (2 if has_hand else 1)):
            spec = sites.get(body, OTHER_LINK_SITES)
            ring = np.stack([spec.radius * np.cos(angle), spec.radius * np.sin(angle)], axis=1)
            points = np.concatenate([np.column_stack([ring, np.full(self.angles, z)]) for z in spec.heights])
            self._bodies.append((body, min(body, n), points))
        self.bodies_ = np.array([b for b, _, _ in self._bodies])
        return self

    def isolate(self, q: np.ndarray, residual: np.ndarray, sigma: np.ndarray) -> int:
        """The body (1..n, n + 1 the hand) whose contact model best explains ``residual`` (Nm, De Luca sign)."""
        b = residual / sigma
        errors, forces = [], []
        for _, joint, points in self._bodies:
            _, jacobians = self._model.point_jacobians(q, joint, points, self._data)  # (k, 3, n)
            A = np.transpose(jacobians, (0, 2, 1)) / sigma[None, :, None]  # (k, n, 3): J^T, weighted
            normal = np.transpose(A, (0, 2, 1)) @ A + self.ridge * np.eye(3)
            F = np.linalg.solve(normal, np.einsum("kni,n->ki", A, b)[..., None])[..., 0]  # (k, 3)
            misfit = np.sum((b[None] - np.einsum("kni,ki->kn", A, F)) ** 2, axis=1)
            best = int(np.argmin(misfit))
            errors.append(misfit[best])
            forces.append(F[best])
        self.errors_ = np.asarray(errors)
        # the nearest joint whose bodies fit within the margin; between bodies on one joint (link n and the
        # hand ride on the same joint: the same torque patterns) the better fit
        joints = np.array([joint for _, joint, _ in self._bodies])
        nearest = joints[int(np.argmax(self.errors_ <= self.errors_.min() + self.margin))]
        chosen = int(np.argmin(np.where(joints == nearest, self.errors_, np.inf)))
        self.force_ = forces[chosen]
        return int(self.bodies_[chosen])


def _table_robot(name: str):
    """The robot table's entry of a name, or None."""
    from contactbench.data.robots import ROBOTS

    return ROBOTS.get(name)


class _EventBody:
    """The running event's named body, one per run: re-isolated whenever the normalised residual
    reaches a new peak inside the event, -1 outside contact."""

    def __init__(self, isolator: ContactIsolator, sigma: np.ndarray):
        self.isolator, self.sigma = isolator, sigma
        self.peak, self.link = 0.0, -1

    def rest(self, residuals: np.ndarray | None) -> None:
        """Contact-free samples: the event ends."""
        self.peak, self.link = 0.0, -1

    def step(self, contact: bool, q: np.ndarray, residual: np.ndarray | None) -> int:
        if not contact or residual is None:
            self.rest(None)
            return -1
        magnitude = float(np.max(np.abs(residual) / self.sigma))
        if self.link < 0 or magnitude > self.peak:
            self.peak, self.link = magnitude, self.isolator.isolate(q, residual, self.sigma)
        return self.link


class IsolatingDetector(Detector):
    """An observer detector that also names the touched body, and where on it it was touched.

    Parameters
    ----------
    contact : ObserverDetector, optional
        The contact detector (default momentum observer + k-sigma thresholds), ``contact__...``.
    method : {"surface", "rings"}
        ``"surface"``: `SurfaceLocaliser` (friction-cone fits over the collision surface, every
        sample of the event); ``"rings"``: the earlier `ContactIsolator` (unconstrained fits on
        rings at the site heights, at the event's running peak), kept for comparison.
    isolator : ContactIsolator, optional
        The rings fit, ``isolator__...``.
    localiser : SurfaceLocaliser, optional
        The surface fit, ``localiser__...``.
    """

    _tags = {"requires_fit": True, "needs_model": True, "family": "model-based", "isolates": True, "cost": 30.0}
    _constraints = {"contact": instance(ObserverDetector), "isolator": instance(ContactIsolator),
                    "localiser": instance(SurfaceLocaliser), "method": one_of("surface", "rings")}

    def __init__(self, *, contact: ObserverDetector | None = None, method: str = "surface",
                 isolator: ContactIsolator | None = None, localiser: SurfaceLocaliser | None = None):
        self.contact = contact
        self.method = method
        self.isolator = isolator
        self.localiser = localiser

    @classmethod
    def _test_params(cls) -> dict[str, Any]:
        return {"contact__bias_window": 0.2, "isolator__angles": 4, "localiser__spacing": 0.05}

    def _fit(self, recordings: list[Recording]) -> None:
        self.contact_ = (ObserverDetector() if self.contact is None else self.contact).clone().fit(recordings)
        self.margin_ = None
        if self.method == "surface" and (self.localiser is None or self.localiser.margin is None):
            self.margin_ = self._fit_margin(recordings)

    def _fit_margin(self, recordings: list[Recording]) -> float:
        """The surface localiser's nearer-body margin that names the most training touches right (0 with none).

        Recordings may differ in their bodies (with and without the hand): every track's errors are laid on
        the union of their bodies, a body a recording lacks never the least (infinite error).
        """
        from contactbench.data.recording import label_runs, touched_bodies
        from contactbench.observers.localisation import MARGINS, fit_margin

        walked, joint_of, choice, rule = [], {}, None, None
        for recording in recordings:
            labels = touched_bodies(recording)
            if labels is None or _table_robot(recording.meta.robot) is None:
                continue
            truth, hand = labels
            contact = self.contact_.process(recording)
            tracker = self._tracker(recording.meta, margin=0.0)
            localiser = tracker.localiser
            choice, rule = localiser.choice, localiser.rule
            joint_of.update(zip(localiser.bodies_.tolist(), localiser._joints.tolist()))
            errors = np.full((recording.n_samples, len(localiser.bodies_)), np.nan)
            count = np.zeros(recording.n_samples)
            for k, link in self._walk(tracker, recording, contact):
                if link >= 0:
                    errors[k], count[k] = localiser.errors_, localiser.margin_scale()
            for s, e in label_runs(np.asarray(recording.contact).astype(np.int8), value=1):
                named = np.flatnonzero(~np.isnan(errors[s:e, 0])) + s
                if named.size:
                    body = int(np.argmax(np.bincount(truth[s:e])))
                    walked.append((localiser.bodies_, errors[named], count[named], body, -1 if hand is None else hand))
        if not walked:
            return 0.0
        bodies = np.array(sorted(joint_of))
        tracks = []
        for own, errors, count, body, hand in walked:
            aligned = np.full((len(errors), len(bodies)), np.inf)
            aligned[:, np.searchsorted(bodies, own)] = errors
            tracks.append((aligned, count, body, hand))
        joints = np.array([joint_of[b] for b in bodies.tolist()])
        return fit_margin(tracks, joints, bodies, MARGINS[choice], rule)

    def _tracker(self, meta: RecordingMeta, margin: float | None = None):
        model, robot, sigma = self.contact_.model_for(meta), _table_robot(meta.robot), self.contact_.rule_.noise_std_
        if self.method == "surface" and robot is not None:
            localiser = SurfaceLocaliser() if self.localiser is None else self.localiser.clone()
            margin = getattr(self, "margin_", None) if margin is None else margin
            if margin is not None:
                localiser.set_params(margin=margin)
            rate = 1.0 / _nominal_dt(meta)
            noise = RunningNoise(sigma, rate) if localiser.noise == "running" else None
            return _EventSurface(localiser.reset(model, robot, sigma), sigma, noise, rate)
        isolator = ContactIsolator() if self.isolator is None else self.isolator.clone()
        isolator.reset(model, robot)
        return _EventBody(isolator, sigma)

    # --------------------------------------------------------------- streaming
    def _reset(self, meta: RecordingMeta | None) -> None:
        self._inner = copy.deepcopy(self.contact_)
        self._inner.reset(meta)
        self._stream_body = self._tracker(meta)

    def _update(self, sample: Sample) -> Decision:
        decision = self._inner.update(sample)
        link = self._stream_body.step(decision.contact, sample.q, getattr(self._inner, "residual_", None))
        return Decision(t=sample.t, contact=decision.contact, gesture=decision.gesture, score=decision.score, link=link)

    # ------------------------------------------------------------------- batch
    def _walk(self, tracker, recording: Recording, contact: Decisions):
        """Feed a recording to a tracker as a stream would: its rests in blocks (none before the contact
        detector's bias is known, as in a stream), each contact sample on its own; yields (sample, named body)."""
        flags = np.asarray(contact.contact, bool)
        residual = contact.diagnostics["residual"]
        ready = self.contact_.bias_slices(recording.t)[1]
        bounds = np.r_[0, np.flatnonzero(np.diff(flags.astype(np.int8))) + 1, flags.size]
        for a, b in zip(bounds[:-1], bounds[1:]):
            if flags[a]:
                for k in range(a, b):
                    yield k, tracker.step(True, recording.q[k], residual[k])
            else:
                tracker.rest(residual[max(a, ready):b] if max(a, ready) < b else None)

    def _process(self, recording: Recording) -> Decisions:
        contact = self.contact_.process(recording)
        body = self._tracker(recording.meta)
        link = np.full(recording.n_samples, -1, np.int8)
        surface = isinstance(body, _EventSurface)
        if surface:  # where on the body and how hard: NaN outside contact
            point, force = np.full((recording.n_samples, 3), np.nan), np.full((recording.n_samples, 3), np.nan)
            confidence = np.full(recording.n_samples, np.nan)
        for k, named in self._walk(body, recording, contact):
            link[k] = named
            if surface and named >= 0:
                point[k], force[k], confidence[k] = body.localiser.point_, body.localiser.force_, \
                    body.localiser.confidence_
        diagnostics = dict(contact.diagnostics)
        if surface:
            diagnostics.update(contact_point=point, contact_force=force, isolation_confidence=confidence)
        return Decisions(contact=contact.contact, gesture=contact.gesture, score=contact.score,
                         diagnostics=diagnostics, link=link)
