"""Contact localisation on the robot's surface: the point and the pushing force that explain the residual.

A force F at a point c of body b shows in the joints as tau = J_c(q)^T F (De Luca sign). A
human can only push, so F lies in a friction cone around the surface's inward normal n_c
(half-angle atan(mu)), approximated by ``generators`` unit edges d_i = (n + mu t_i) / |.|; the
best force at a candidate is the non-negative combination of the edges that minimises the
noise-weighted error ||(r - J_c^T D g) / sigma||^2 (`observers._cone`: an exact small NNLS).
`SurfaceLocaliser` evaluates it at every candidate point of the robot's collision surface
(`data.surface`), summing each candidate's error over every sample of the event so far (the
stacked residual, one force per sample), and names the body whose best candidate leaves the
least error (Manuelli and Tedrake, "Localizing external contact using proprioceptive
sensors", IROS 2016, score surface candidates so; Han and Kim 2023 precompute them from the
mesh). The body is chosen on a stricter hypothesis: one point and one push direction for the
whole event, a magnitude per sample (`observers._cone.line_fit`). A farther body can mimic a
nearer one by pushing through the joints between; with a force free per sample it also fits
every sample's noise on its extra joints (about one noise variance per sample and joint, so the
nearer-body margin had to grow with the event's length), with one direction per event only a
pattern that persists, so the margin is a fixed number of variances. By default
(``choice="refined"``) each body's best candidates are refined over its surface before the bodies
are compared, a farther body pays the margin once per extra joint it loads (``rule="joints"``), and
the joints are weighed by the recording's own rest noise (``noise="running"``, `RunningNoise`).
The point is then refined off the candidate grid by a continuous local search: the point on
the best candidate's tangent plane and the one force direction that explain the event's
residuals best (closed form from their scatter matrix, `SurfaceLocaliser._line_point`), and
where that line of action enters the body's surface (the torques fix the line, not the point
on it). The confidence is the runner-up body's error over the named body's.

The robot is static within an event here: the Jacobians are computed once per pose (again when q
moves by more than ``requery`` rad) and the cone fits' matrices once per pose and noise, so a
streaming sample costs one pass over the candidates.
"""

from __future__ import annotations

import math

import numpy as np

from contactbench.data.params import Params, number, one_of

#: Margins a detector chooses from on its training side, per ``choice``: noise variances summed over the
#: event (``"line"``), per-sample noise variances (``"margin"``).
MARGINS = {"line": (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0),
           "margin": (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)}
MARGINS["refined"] = MARGINS["line"]
#: `RunningNoise`: the rests remembered (s) and the training noise's weight (s of rest); `_EventSurface`: how
#: often at rest the noise is looked at (s) and by what ratio a joint's must have moved for the fits to be
#: weighed anew. 10 s holds most rests of a real trial (15 touches in 16 s) and follows a session's drift; the
#: training noise weighs as a twentieth of a second of rest, a weak prior: sessions differ far more than a
#: second of rest leaves uncertain (the shared trials' joint 5 rests at 0.003-0.27 Nm); reweighing costs 4-20
#: ms, so it happens at rest, only for a tenth's change, and at most once a second: under 1 % of the samples at
#: any rate from 100 Hz, so the update's p99 stays that of a plain sample.
NOISE_MEMORY, NOISE_PRIOR, NOISE_CHECK, NOISE_STEP = 10.0, 0.05, 1.0, 1.1
#: How `fit_margin` settles margins the training side cannot tell apart: ``"middle"``, the geometric middle of
#: those within one standard error of the best (the largest where 0 is among them); ``"largest"``, the largest
#: of those naming the most training touches right (the rule before; models kept with it keep their margin_).
MARGIN_TIES = "middle"


class SurfaceLocaliser(Params):
    """Localises one pushing contact on the robot's surface from the joint-torque residual.

    Parameters
    ----------
    mu : float
        Friction coefficient of the cone around the inward normal. A dry fingertip on painted metal or
        plastic has about 0.5-1 (Derler and Gerhardt, Tribology Letters 45, 2012); the cone takes the top
        of that range, so that no push a finger can hold is refused (the four-edge pyramid inscribed in it
        reaches at least 35 degrees from the normal every way; with 0.7, 26 degrees, and simulated fingertips at
        mu 0.8 left a third of their forces outside it: body accuracy 65.9 -> 81.8 % on 44 simulated
        touches, real-loto 94.7 -> 96.1 %, real-locations 95.7 -> 96.7 %, measured when it was changed).
    generators : int
        Edges of the pyramid that approximates the cone (inscribed).
    spacing : float, optional
        Distance between candidate points, m (default the robot table's ``surface_spacing``); with
        ``resolution="noise"`` the coarsest a body gets.
    resolution : {"uniform", "noise"}
        ``"uniform"``: every body at ``spacing``; ``"noise"``: each body as fine as its joints' noise
        resolves under a nominal ``push`` (`data.surface.noise_spacing`: moving the point by half a
        spacing changes no joint the body drives by more than about one sigma), within ``max_points``.
    push : float
        Nominal push the ``"noise"`` resolution is derived for, N.
    max_points : int
        Candidates over the whole surface at most, with ``resolution="noise"`` (3,000: the update's
        CPU-time p99 on a synthetic wrist push, 2-core AMD EPYC, rises from 0.32 ms at the table's
        1,473 candidates to 0.50 ms, half the 1 kHz budget, leaving the rest to the observer).
    choice : {"line", "margin", "refined"}
        How the body is named. ``"line"``: on each candidate's error under one line of action for the
        whole event (one point, one push direction inside the cone, a magnitude per sample), the
        nearest body to the base whose error lies within ``margin`` noise variances of the least
        (under ``rule``); ``"margin"``: the same rule on the errors with a force free per sample, the
        margin per sample (the earlier choice, kept for comparison); ``"refined"`` (the default): the
        ``"line"`` errors with every
        body's ``seeds`` best candidates refined over its surface at ``spacing / 2.5`` within one
        spacing of them (`observers._cone.line_refine`), so that a body whose error changes fast
        along its surface (the wrist: quiet joints, short lever arms) is not judged by a grid point
        a centimetre off its best. The point and force come from the per-sample fits either way.
    seeds : int
        With ``choice="refined"``: how many of each body's best candidates are refined around.
    margin : float, optional
        A body farther from the base is named only if its error beats every nearer body's by more
        than this, in noise variances summed over the event (``choice="line"``) or per sample
        (``"margin"``); 0: the least error wins. None: `IsolatingDetector` chooses it on its
        training recordings where they name the touched body (`MARGINS`, `fit_margin`), else 0.
    rule : {"nearest", "joints"}
        How ``margin`` applies. ``"nearest"``: the nearest body to the base within ``margin`` of the
        least error; ``"joints"``: the least error plus ``margin`` per joint a body loads (its joint's
        index), so a body must beat one k joints nearer the base by k margins (a farther body fits the
        noise on each extra joint it loads; with one line of action per event about alike per joint).
    radius : float
        How far from the best candidate the point refinement may move, m (0.08: the least median
        point error on simulated training touches of links 2-8, seed 101, among 0.05, 0.08 and 0.12;
        the benchmark tests on seed 1).
    noise : {"running", "training"}
        The residual noise every fit weighs the joints by: ``"running"`` the recording's own, from its
        contact-free samples so far (`RunningNoise`, causal, the training noise as its prior);
        ``"training"`` the noise the detector fits on its contact-free training recordings (pooled).
    refine : {"line", "neighbours"}
        ``"line"``: a continuous search on the best candidate's tangent plane for the point and force
        direction that explain every sample of the event so far, then the point where that line of
        action enters the body (`_line_point`); ``"neighbours"``: the likelihood-weighted mean of the
        candidates near the best one (the earlier refinement, kept for comparison).
    ridge : float
        Relative Tikhonov term of the cone fits.
    requery : float
        Joint motion (rad, max over joints) after which the Jacobians are recomputed.

    Attributes
    ----------
    surface_ : data.surface.Surface
    spacing_ : float, dict or None
        The candidates' spacing, m: one for all bodies (None: the table's) or {body: spacing}.
    body_ : int
        The named body of the last update (-1 before any).
    point_ : ndarray (3,)
        Contact point in the named body's joint frame, m.
    force_ : ndarray (3,)
        Fitted force at the named body's best candidate, N, base frame (pointing into the body).
    confidence_ : float
        The least error among the other bodies over the named body's (larger is surer; below 1 where the
        margin named a body nearer the base than the best-fitting one).
    errors_ : ndarray (bodies,)
        Weighted error of each body's best candidate over the event so far (under ``choice``).
    """

    _constraints = {
        "mu": number(0.0, open_low=True), "generators": number(3, 12, integer=True),
        "spacing": number(0.005, none=True), "margin": number(0.0, none=True), "radius": number(0.0),
        "ridge": number(0.0), "requery": number(0.0, open_low=True), "refine": one_of("line", "neighbours"),
        "choice": one_of("line", "margin", "refined"), "resolution": one_of("uniform", "noise"),
        "noise": one_of("running", "training"),
        "push": number(0.0, open_low=True), "max_points": number(100, integer=True),
        "seeds": number(1, 64, integer=True), "rule": one_of("nearest", "joints"),
    }

    def __init__(self, *, mu: float = 1.0, generators: int = 4, spacing: float | None = None,
                 margin: float | None = None, radius: float = 0.08, ridge: float = 1e-6, requery: float = 0.01,
                 refine: str = "line", choice: str = "refined", resolution: str = "uniform", push: float = 10.0,
                 max_points: int = 3000, seeds: int = 3, rule: str = "joints", noise: str = "running"):
        self.refine = refine
        self.rule = rule
        self.seeds = seeds
        self.resolution = resolution
        self.push = push
        self.max_points = max_points
        self.noise = noise
        self.choice = choice
        self.mu = mu
        self.generators = generators
        self.spacing = spacing
        self.margin = margin
        self.radius = radius
        self.ridge = ridge
        self.requery = requery

    # ------------------------------------------------------------------ setup
    def reset(self, model, robot, sigma: np.ndarray | None = None) -> SurfaceLocaliser:
        """Candidates of ``robot`` (a table `RobotSpec`) on ``model`` (a `RobotModel`); forgets any event.

        ``sigma`` (Nm per joint): the residual's noise the ``"noise"`` resolution is derived from
        (default the table's sensor noise); the candidates stay fixed until the next reset.
        """
        from contactbench.data.surface import noise_spacing, robot_surface
        self.check_params()
        self._model, self._data = model, model.create_data()
        hand = not model.name.endswith("-nohand") and "-nohand" not in model.name
        spacing = self.spacing
        if self.resolution == "noise":
            if sigma is None and robot.sim is None:
                raise ValueError(f"resolution='noise' needs the residual's noise: robot {robot.name!r} states none")
            spacing = noise_spacing(robot, robot.sim.tau_noise if sigma is None else sigma, push=self.push,
                                    coarsest=self.spacing, finest=0.005, max_points=self.max_points,
                                    hand=hand and robot.hand)
        self.spacing_ = spacing
        self.surface_ = robot_surface(robot, spacing=spacing, hand=hand and robot.hand)
        self._robot, self._hand = robot, hand and robot.hand
        if self.choice == "refined":  # each body's fine points at a 2.5th of its spacing, one spacing around
            bodies = [int(b) for b in np.unique(self.surface_.body)]
            coarse = {b: _body_spacing(spacing, robot, b) for b in bodies}
            fine = robot_surface(robot, spacing={b: coarse[b] / 2.5 for b in bodies}, hand=self._hand)
            self._near = _FinePoints(self.surface_, fine, coarse)
        self._fine: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._grid_cache: tuple[np.ndarray, float, int, np.ndarray] | None = None
        self._fine_spacing = float(robot.surface_spacing if self.spacing is None else self.spacing) / 2.5
        order = np.argsort(self.surface_.body, kind="stable")
        if np.any(order != np.arange(len(order))):
            raise ValueError("surface candidates must be grouped by body")
        self.bodies_, self._starts = np.unique(self.surface_.body, return_index=True)
        self._joints = np.array([int(self.surface_.joint[s]) for s in self._starts])
        angle = 2 * np.pi * np.arange(self.generators) / self.generators
        self._ring = np.column_stack([np.cos(angle), np.sin(angle)])
        self._pose: np.ndarray | None = None
        self.start()
        return self

    def prepare(self, q: np.ndarray, sigma: np.ndarray) -> None:
        """Jacobians, cone edges and the small inverse Gram matrices of every candidate at configuration ``q``."""
        if self._pose is None or not np.array_equal(q, self._pose):
            self._at_pose(q)
        self._weigh(sigma)

    def _at_pose(self, q: np.ndarray) -> None:
        """What the configuration alone fixes: the candidates' J_c^T, inward normals and cone edges, base frame."""
        s = self.surface_
        jt, normal, frames = self._jacobians(s, q)
        helper = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        t1 = np.cross(normal, helper)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = np.cross(normal, t1)
        edges = normal[:, :, None] + self.mu * (t1[:, :, None] * self._ring[:, 0] + t2[:, :, None] * self._ring[:, 1])
        edges /= np.linalg.norm(edges, axis=1, keepdims=True)  # (K, 3, G), in cyclic order around the normal
        faces = np.cross(edges.transpose(0, 2, 1), np.roll(edges, -1, axis=2).transpose(0, 2, 1))  # (K, G, 3)
        faces *= np.sign(np.sum(faces * normal[:, None, :], axis=2, keepdims=True))
        self._jt, self._normal = jt, normal
        self._edges, self._faces = np.ascontiguousarray(edges), np.ascontiguousarray(faces)
        self._pose, self._frames = np.array(q, dtype=np.float64), frames
        if self.choice == "refined":
            self._fine_jt, self._fine_normal, _ = self._jacobians(self._near.surface, q)

    def _weigh(self, sigma: np.ndarray) -> None:
        """What the noise fixes at the current pose: M = J_c^T / sigma, the cone fits' and the line fit's matrices."""
        K, G, edges = len(self.surface_), self.generators, self._edges
        M = self._jt / sigma[None, :, None]  # (K, n, 3): J_c^T weighted by the noise
        gram, ridge = self._gram(M)
        self._MT = np.ascontiguousarray(np.transpose(M, (0, 2, 1)))
        self._gram_inverse = np.linalg.inv(gram + ridge[:, None, None] * np.eye(3))
        edge_gram = edges.transpose(0, 2, 1) @ gram @ edges  # (K, G, G)
        diagonal = np.diagonal(edge_gram, axis1=1, axis2=2) + ridge[:, None]
        following = np.take_along_axis(edge_gram, (np.arange(G)[None, :, None] + 1) % G, axis=2)[..., 0]
        nxt = np.roll(diagonal, -1, axis=1)
        det = diagonal * nxt - following**2
        self._single = 1.0 / diagonal
        self._pair = np.ascontiguousarray(np.stack([nxt / det, -following / det, diagonal / det], axis=2))
        self._error, self._force = np.empty(K), np.empty((K, 3))
        self._best, self._best_index = np.empty(len(self._starts)), np.empty(len(self._starts), np.int64)
        self._sigma = np.array(sigma, dtype=np.float64)
        self._whiten, self._unwhiten = _whitening(gram, ridge)
        self._cos_cone = 1.0 / np.sqrt(1.0 + self.mu**2)
        seeds = self.seeds if self.choice == "refined" else 1
        self._line_best = np.empty((len(self._starts), seeds))
        self._line_index = np.empty((len(self._starts), seeds), np.int64)
        self._first = np.zeros(1, np.int64)
        self._wrench: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # per joint, on first use
        if self.choice == "refined":
            M = self._fine_jt / sigma[None, :, None]
            gram, ridge = self._gram(M)
            self._near.prepare(np.ascontiguousarray(np.transpose(M, (0, 2, 1))), *_whitening(gram, ridge),
                               self._fine_normal, len(self._starts))

    def _jacobians(self, surface, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[int, tuple[np.ndarray, ...]]]:
        """Per point of ``surface`` at ``q``: J_c^T (K, n, 3), the inward normal (K, 3, base frame), and each
        joint's `_frame`."""
        jt = np.empty((len(surface), self._model.n_joints, 3))
        normal = np.empty((len(surface), 3))
        frames: dict[int, tuple[np.ndarray, ...]] = {}
        for joint in np.unique(surface.joint):
            rows = np.flatnonzero(surface.joint == joint)
            _, jacobians = self._model.point_jacobians(q, int(joint), surface.points[rows], self._data)
            jt[rows] = np.transpose(jacobians, (0, 2, 1))
            frames[int(joint)] = self._frame(int(joint))
            normal[rows] = surface.normals[rows] @ self._data.oMi[int(joint)].rotation.T
        return jt, normal, frames

    def _gram(self, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M^T M per point (K, d, d; M is (K, n, d)) and its relative Tikhonov term (K,)."""
        gram = np.transpose(M, (0, 2, 1)) @ M
        return gram, self.ridge * np.trace(gram, axis1=1, axis2=2) / M.shape[2] + 1e-300

    def _frame(self, joint: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(rotation, origin, linear (3, n), angular (3, n) Jacobian) of a joint, after `point_jacobians` at q."""
        import pinocchio as pin

        jid = self._model.joint_id(joint)
        placement = self._data.oMi[jid]
        J = pin.getJointJacobian(self._model.model, self._data, jid, pin.LOCAL_WORLD_ALIGNED)
        return placement.rotation.copy(), placement.translation.copy(), J[:3].copy(), J[3:].copy()

    def start(self) -> None:
        """Forget the event: the next `update` begins a new one."""
        self._total = np.zeros(len(self.surface_))
        self._count = 0
        self._line_scatter, self._line_sum = np.zeros((len(self.surface_), 6)), np.zeros((len(self.surface_), 3))
        self._energy = 0.0
        n = self._model.n_joints
        self._scatter, self._sum = np.zeros((n, n)), np.zeros(n)  # of the weighted residuals: the line refinement
        self._refined: tuple[int, int, np.ndarray] | None = None
        self.body_, self.confidence_, self.candidate_ = -1, 0.0, -1
        self.force_ = np.full(3, np.nan)

    # --------------------------------------------------------------- updating
    def update(self, q: np.ndarray, residual: np.ndarray, sigma: np.ndarray) -> int:
        """Add one sample of the event (residual in Nm, De Luca sign; noise ``sigma`` Nm); the named body."""
        from contactbench.observers._cone import line_fit, pyramid_fit

        if self._pose is None or np.max(np.abs(q - self._pose)) > self.requery:
            self.prepare(q, sigma)
        elif not np.array_equal(sigma, self._sigma):
            self._weigh(sigma)
        b = np.ascontiguousarray(residual / sigma)
        every = self.choice == "margin" or self.refine == "neighbours"  # the per-sample fits at every candidate
        if every:
            pyramid_fit(self._MT, self._gram_inverse, self._edges, self._faces, self._single, self._pair,
                        b, self._error, self._force, self._total, self._starts, self._best, self._best_index)
        self._scatter += np.outer(b, b)
        self._sum += b
        self._count += 1
        best, index = self._best, self._best_index
        if self.choice != "margin":
            self._energy += float(b @ b)
            line_fit(self._MT, self._whiten, self._unwhiten, self._normal, self._cos_cone, b, self._line_scatter,
                     self._line_sum, self._energy, self._starts, self._line_best, self._line_index)
            best, index = self._line_best[:, 0], self._line_index[:, 0]
            if self.choice == "refined":
                best = best.copy()
                self._near.refine(self._line_index, best, self._scatter, self._sum, self._energy, self._cos_cone)
        self.errors_ = best
        margin = 0.0 if self.margin is None else self.margin
        chosen = _choose_one(best, self.margin_scale(), self._joints, margin, self.rule)
        k = int(index[chosen])
        runner_up = min((best[i] for i in range(len(best)) if i != chosen), default=np.inf)
        self.confidence_ = float(runner_up / max(best[chosen], 1e-12))
        self.body_, self.candidate_, self._chosen = int(self.bodies_[chosen]), k, chosen
        if not every:  # this sample's cone fit at the named candidate only
            one = slice(k, k + 1)
            pyramid_fit(self._MT[one], self._gram_inverse[one], self._edges[one], self._faces[one], self._single[one],
                        self._pair[one], b, self._error[one], self._force[one], np.zeros(1), self._first,
                        self._best[:1], self._best_index[:1])
        self.force_ = self._force[k].copy()
        return self.body_

    def margin_scale(self) -> int:
        """What ``margin`` is multiplied by for the event so far: its samples (``choice="margin"``) or 1."""
        return self._count if self.choice == "margin" else 1

    @property
    def point_(self) -> np.ndarray:
        """Contact point in the named body's joint frame (m), refined around its best candidate (NaN before any)."""
        if self.candidate_ < 0:
            return np.full(3, np.nan)
        if self.refine == "neighbours":
            return self._neighbours_point()
        key = (self._count, self.candidate_)
        if self._refined is None or self._refined[:2] != key:
            self._refined = (*key, self._line_point())
        return self._refined[2].copy()

    def line_error(self, point: np.ndarray, body: int) -> float:
        """The event's error under one line of action through ``point`` on ``body``, in noise variances summed.

        ``point`` is in the body's joint frame (m), anywhere on or near its surface; the force direction is the
        one that explains the event so far best there, signed along the summed residual, with no friction
        cone and no check against the surface's normal (a simulated point can lie a few mm inside a thin
        shell, where the nearest candidate faces the other way). It is the error the body choice compares
        (``errors_``) at a point off the candidates: given the true point of a simulated touch, what the true
        contact leaves of the residual (NaN before any sample).
        """
        rows = np.flatnonzero(self.surface_.body == body)
        if rows.size == 0:
            raise ValueError(f"body {body} has no candidates (bodies: {', '.join(map(str, self.bodies_))})")
        point = np.asarray(point, dtype=np.float64)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ValueError(f"point must be 3 finite coordinates (m), got {point!r}")
        if self._count == 0:
            return math.nan
        nearest = rows[int(np.argmin(np.linalg.norm(self.surface_.points[rows] - point, axis=1)))]
        rotation, _, linear, angular = self._frames[int(self.surface_.joint[nearest])]
        inward = rotation @ self.surface_.normals[nearest]
        explained = max(float(self._explained((rotation @ point)[None], linear, angular, side * inward)[0][0])
                        for side in (1.0, -1.0))  # the direction is signed along the residual: one side takes it
        energy = float(np.trace(self._scatter))
        return max(energy - explained, 0.0) if np.isfinite(explained) else energy

    def _neighbours_point(self) -> np.ndarray:
        """The likelihood-weighted mean of the named body's candidates within ``radius`` of its best one."""
        chosen, k = self._chosen, self.candidate_
        lo = self._starts[chosen]
        hi = self._starts[chosen + 1] if chosen + 1 < len(self._starts) else len(self._total)
        points = self.surface_.points[lo:hi]
        near = np.linalg.norm(points - points[k - lo], axis=1) <= self.radius
        total = self._total[lo:hi][near]
        weight = np.exp(-0.5 * (total - total.min()) / self._count)  # the named candidate need not fit best
        return weight @ points[near] / weight.sum()

    def _line_point(self) -> np.ndarray:
        """Where the event's line of action enters the named body, from the best candidate by a local search.

        With one force direction d over the event (a push or tap: the magnitude a_t changes, the
        direction hardly), the residuals are b_t = a_t J_c^T d / sigma + noise, and the least error
        over the a_t is tr S - v^T S v / v^T v with S = sum_t b_t b_t^T and v = J_c^T d / sigma. At a
        fixed point c the best d is the top generalised eigenvector of (M^T S M, M^T M), M = J_c^T /
        sigma, its eigenvalue the explained part. The search evaluates it at once over a grid on the
        best candidate's tangent plane (``spacing / 2.5`` apart, within ``radius``; directions that
        would pull are left out) and interpolates the best grid point's neighbours (a parabola per
        axis). Moving c along d changes nothing (the torques fix the line of action, not where on
        it the force acts), so the point returned is where that line enters the body's surface
        (candidates at ``spacing / 2.5``: the first along d whose inward normal faces d), or the
        plane's point where the line misses the surface. On a body driven by more than six joints (the
        Panda's link 7 and hand) the torques fix the whole wrench with noise to spare, and with it the
        line, so it is taken from there first (`_wrench_point`), the search only where that line misses
        the body or leaves the cone.
        """
        k, s = self.candidate_, self.surface_
        joint = int(s.joint[k])
        if joint > 6:  # more torques than a wrench has coordinates: they fix it, and with it the line
            point = self._wrench_point(joint, int(s.body[k]))
            if point is not None:
                return point
        rotation, _, linear, angular = self._frames[joint]
        p0, n0 = s.points[k], s.normals[k]
        t1 = np.array([0.0, n0[2], -n0[1]]) if abs(n0[0]) < 0.9 else np.array([-n0[2], 0.0, n0[0]])  # n0 x e_x|e_y
        t1 /= np.linalg.norm(t1)
        t2 = np.array([n0[1] * t1[2] - n0[2] * t1[1], n0[2] * t1[0] - n0[0] * t1[2], n0[0] * t1[1] - n0[1] * t1[0]])
        plane = np.column_stack([t1, t2])  # (3, 2), joint frame
        if self._grid_cache is None:
            self._grid_cache = self._grid()
        grid, step, side, inside = self._grid_cache
        explained, directions = np.full(len(grid), -np.inf), np.full((len(grid), 3), np.nan)
        explained[inside], directions[inside] = self._explained((p0 + grid[inside] @ plane.T) @ rotation.T, linear,
                                                                angular, rotation @ n0)
        g = int(np.argmax(explained))
        if not np.isfinite(explained[g]):
            return p0.copy()
        offset = grid[g].copy()
        row, column = divmod(g, side)
        for axis, (at, stride) in enumerate(((row, side), (column, 1))):  # a parabola per axis through the best
            if not 0 < at < side - 1:
                continue
            low, mid, high = explained[g - stride], explained[g], explained[g + stride]
            curvature = low - 2 * mid + high
            if np.isfinite(low) and np.isfinite(high) and curvature < 0:
                offset[axis] += 0.5 * step * (low - high) / curvature
        c = p0 + plane @ offset
        _, direction = self._explained((rotation @ c)[None], linear, angular, rotation @ n0)
        along_line = rotation.T @ (directions[g] if not np.all(np.isfinite(direction)) else direction[0])
        entry = self._entry(int(s.body[k]), c, along_line)
        return c if entry is None else self._fine_points(int(s.body[k]))[0][entry].copy()

    def _entry(self, body: int, through: np.ndarray, along: np.ndarray) -> int | None:
        """Where a push along ``along`` (unit) on the line through ``through`` (joint frame, m) enters ``body``: the
        index of its first point at ``spacing / 2.5`` (`_fine_points`) within that spacing of the line whose inward
        normal faces the push, or None where the line misses the body."""
        from contactbench.observers._cone import first_entry

        points, normals = self._fine_points(body)
        entry = first_entry(points, normals, np.ascontiguousarray(through, dtype=np.float64),
                            np.ascontiguousarray(along, dtype=np.float64), self._fine_spacing)
        return None if entry < 0 else int(entry)

    def _wrench_point(self, joint: int, body: int) -> np.ndarray | None:
        """Where the event's line of action enters ``body`` (joint frame, m), from the whole wrench at its joint
        ``joint`` (more than six joints: the torques fix the wrench); None where the line misses the body or
        its best push there leaves the friction cone.

        With one push direction over the event the wrench at the joint (force f, moment m about its origin,
        base frame) is a_t w: w is the top generalised eigenvector of (Mw^T S Mw, Mw^T Mw), Mw = J_joint^T /
        sigma (n, 6), S the event's scatter, as the point fits'. A force at c has m = c x f: the line runs
        through f x m / |f|^2 along f (the least-squares line where w is not a pure force). The point is the
        line's nearest to its entry into the body (`_entry`). On synthetic 10 N pushes on link 7 and the
        hand (80 samples, white noise) the median point error falls from 6-8 mm with the tangent-plane
        search (its grid, a centimetre apart, straddles the line) to under 1 mm. With exactly six joints
        (link 6) the wrench takes all the noise: its line's p90 error was worse than the search's at pose 4
        (3.3 against 2.2 cm) and better at pose 1 (0.8 against 2.2 cm), so link 6 keeps the search.
        """
        if joint not in self._wrench:
            _, _, linear, angular = self._frames[joint]
            Mw = np.vstack([linear, angular]).T / self._sigma[:, None]  # (n, 6): the torques of a wrench at the joint
            whiten, unwhiten = _whitening(*self._gram(Mw[None]))
            self._wrench[joint] = (Mw, whiten[0] @ Mw.T, unwhiten[0])  # R^-T Mw^T (6, n), R^-1
        Mw, whitened, back = self._wrench[joint]
        w = back @ np.linalg.eigh(whitened @ self._scatter @ whitened.T)[1][:, -1]
        if (Mw @ w) @ self._sum < 0:
            w = -w
        f, m = w[:3], w[3:]
        size = float(f @ f)
        if not size > 0.0:
            return None
        rotation, _, linear, angular = self._frames[joint]
        along = rotation.T @ (f / math.sqrt(size))
        through = rotation.T @ (np.array([f[1] * m[2] - f[2] * m[1], f[2] * m[0] - f[0] * m[2],
                                          f[0] * m[1] - f[1] * m[0]]) / size)  # f x m / |f|^2
        entry = self._entry(body, through, along)
        if entry is None:
            return None
        points, normals = self._fine_points(body)
        point = through + ((points[entry] - through) @ along) * along
        inward = rotation @ normals[entry]
        _, directions = self._explained((rotation @ point)[None], linear, angular, inward)
        return point if directions[0] @ inward >= self._cos_cone else None

    def _grid(self) -> tuple[np.ndarray, float, int, np.ndarray]:
        """A square grid of tangent-plane offsets (G, 2), ``spacing / 2.5`` apart, row-major, m; the step, the
        side, and which offsets lie within ``radius``."""
        step = self._fine_spacing
        m = int(self.radius / step)
        u, v = np.meshgrid(np.arange(-m, m + 1) * step, np.arange(-m, m + 1) * step, indexing="ij")
        grid = np.column_stack([u.ravel(), v.ravel()])
        return grid, step, 2 * m + 1, np.linalg.norm(grid, axis=1) <= self.radius + 1e-12

    def _explained(self, offsets: np.ndarray, linear: np.ndarray, angular: np.ndarray,
                   inward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per point (offsets (P, 3) from the joint, base frame): the scatter one force direction explains, and d
        (`observers._cone.plane_search`; -inf where the direction would pull)."""
        from contactbench.observers._cone import plane_search

        explained, directions = np.empty(len(offsets)), np.empty((len(offsets), 3))
        plane_search(np.ascontiguousarray(linear), np.ascontiguousarray(angular), 1.0 / self._sigma, self._scatter,
                     self._sum, np.ascontiguousarray(offsets), np.ascontiguousarray(inward), explained, directions)
        return explained, directions

    def _fine_points(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """A body's surface at ``spacing / 2.5`` (joint frame): points and inward normals."""
        if body not in self._fine:
            from contactbench.data.surface import robot_surface

            fine = robot_surface(self._robot, spacing=self._fine_spacing, hand=self._hand)
            rows = fine.body == body
            self._fine[body] = (fine.points[rows], fine.normals[rows])
        return self._fine[body]


def _whitening(gram: np.ndarray, ridge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R^-T and R^-1 per point (K, d, d), M^T M + ridge I = R^T R (Cholesky)."""
    upper = np.linalg.cholesky(gram + ridge[:, None, None] * np.eye(gram.shape[-1])).transpose(0, 2, 1)
    unwhiten = np.ascontiguousarray(np.linalg.inv(upper))
    return np.ascontiguousarray(unwhiten.transpose(0, 2, 1)), unwhiten


class _FinePoints:
    """The on-surface points each coarse candidate's neighbourhood is refined over (``choice="refined"``).

    Parameters
    ----------
    coarse, fine : data.surface.Surface
        The candidates and a finer sampling of the same surface (grouped by body, one joint frame per body).
    radius : dict
        Per body, how far from a coarse candidate its fine points reach, m.
    """

    def __init__(self, coarse, fine, radius: dict[int, float]):
        from scipy.spatial import cKDTree

        self.surface = fine
        lists: list[np.ndarray] = []
        for body in np.unique(coarse.body):  # in candidate order: the candidates are grouped by ascending body
            rows, fine_rows = np.flatnonzero(coarse.body == body), np.flatnonzero(fine.body == body)
            if fine_rows.size == 0:
                lists.extend(np.zeros(0, np.int64) for _ in rows)
                continue
            hits = cKDTree(fine.points[fine_rows]).query_ball_point(coarse.points[rows], radius[int(body)])
            lists.extend(fine_rows[np.asarray(sorted(h), dtype=np.int64)] for h in hits)
        self.start = np.r_[0, np.cumsum([len(h) for h in lists])].astype(np.int64)
        self.neighbours = np.concatenate(lists).astype(np.int64) if lists else np.zeros(0, np.int64)
        self.stamp, self.tick = np.zeros(len(fine), np.int64), 0

    def prepare(self, MT: np.ndarray, whiten: np.ndarray, unwhiten: np.ndarray, normal: np.ndarray,
                bodies: int) -> None:
        """The fine points' line-fit terms at a pose (as `SurfaceLocaliser.prepare` keeps for the candidates)."""
        self.MT, self.whiten, self.unwhiten, self.normal = MT, whiten, unwhiten, np.ascontiguousarray(normal)
        self.whitened = np.ascontiguousarray(whiten @ MT)  # R^-T M^T (F, 3, n)
        self.index = np.full(bodies, -1, np.int64)

    def refine(self, seeds: np.ndarray, best: np.ndarray, scatter: np.ndarray, total: np.ndarray, energy: float,
               cos_cone: float) -> None:
        """Lower each body's error ``best`` (B,) to the least over the fine points near its ``seeds`` (B, m)."""
        from contactbench.observers._cone import line_refine

        self.tick += 1
        line_refine(self.whitened, self.unwhiten, self.normal, cos_cone, scatter, total, energy, seeds, self.start,
                    self.neighbours, self.stamp, self.tick, best, self.index)


def _body_spacing(spacing, robot, body: int) -> float:
    """The candidates' spacing on one body, m (``spacing``: None, one for all, or {body: spacing})."""
    if isinstance(spacing, dict):
        return float(spacing.get(body, robot.surface_spacing))
    return float(robot.surface_spacing if spacing is None else spacing)


def _choose_one(best: np.ndarray, count: float, joints: np.ndarray, margin: float, rule: str = "nearest") -> int:
    """`choose` for one row, without array overhead (a streaming step)."""
    if rule == "joints":
        return int(np.argmin(best + margin * count * joints))
    limit = best.min() + margin * count
    nearest = next(int(joints[i]) for i in range(len(best)) if best[i] <= limit)
    candidates = [i for i in range(len(best)) if joints[i] == nearest]
    return min(candidates, key=lambda i: best[i])


def choose(errors: np.ndarray, count: np.ndarray, joints: np.ndarray, margin: float,
           rule: str = "nearest") -> np.ndarray:
    """Index of the named body per row of body errors (N, B), the margin scaled by ``count`` (N,).

    ``rule="nearest"``: the nearest joint (to the base) whose bodies fit within ``margin`` times
    ``count`` noise variances of the least error (``count``: the samples so far for a per-sample
    margin, else 1); between the bodies on that joint (link n and the hand) the better fit.
    ``rule="joints"``: the least error plus ``margin`` times ``count`` per joint the body loads (its
    joint's index), so a body must beat one k joints nearer the base by k margins.
    """
    if rule == "joints":
        return np.argmin(errors + (margin * count)[:, None] * joints[None, :], axis=1)
    within = errors <= errors.min(axis=1, keepdims=True) + margin * count[:, None]
    nearest = joints[np.argmax(within, axis=1)]
    return np.argmin(np.where(joints[None] == nearest[:, None], errors, np.inf), axis=1)


def fit_margin(tracks: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]], joints: np.ndarray, bodies: np.ndarray,
               grid: tuple[float, ...], rule: str = "nearest", ties: str | None = None) -> float:
    """The margin the training touches support: the middle of the grid's margins about as good as the best.

    Parameters
    ----------
    tracks : list of tuple
        One entry per training touch: body errors per named sample (N, B; noise variances over the event
        so far), what the margin is scaled by (N,: `SurfaceLocaliser.margin_scale`), the true body (the
        hand's id already folded into link n where labels do not tell them apart) and ``hand``, the id
        to fold named hands into (or -1).
    joints, bodies : ndarray (B,)
        Each body's joint index and id (`SurfaceLocaliser._joints`, ``bodies_``).
    grid : tuple of float
        The margins to choose from, ascending, noise variances (`MARGINS`).
    rule : {"nearest", "joints"}
        How the margin applies (`choose`).
    ties : {"middle", "largest"}, optional
        How margins the training side cannot tell apart are settled (default `MARGIN_TIES`); see Notes.

    Returns
    -------
    float
        The margin, noise variances (as ``grid``'s); with ``"middle"`` it may fall between grid points.

    Notes
    -----
    A touch is named right when most of its samples name its body. ``ties="middle"``: a margin ties the
    best-scoring one (the largest of those) when it names fewer touches right by at most one standard
    error of the difference, the square root of the touches the two name differently (McNemar's
    statistic at 1; the one-standard-error rule of Breiman et al., *Classification and Regression
    Trees*, 1984); the tied range is the run of adjacent tied margins that holds the best (a margin
    beyond one that does not tie is left out, tie or not). Where the tied range starts above 0, training
    touches bound it on both sides (under its smallest margin touches on nearer bodies go to farther ones,
    over its largest touches on farther bodies go to nearer ones), and its geometric middle leaves the most
    room both ways: a session's best margin moves by factors, not offsets. Where 0 ties the best, no
    training touch asks for a margin (touches on far bodies only, such as links 6-7 and the hand), the
    range is open below, and its largest is kept: the nearer body is the simpler explanation (fewer joints loaded).
    ``ties="largest"`` (the earlier rule): the largest margin of those naming the most right. One touch
    more at the top of a plateau put it where the next margin up starts to lose touches, so a test trial's
    weaker events went to nearer bodies: trained on one real trial per body (a4 b6 c2 d3 f2) it kept 64
    by 77 touches to 76 at 16 and 32, and f3's link-2 touches went 7/14 right (13/14 at 16, 11/14 at 32,
    which ``"middle"`` keeps). Over the 24 such one-trial-per-body training sides, tested on the other
    trials, ``"middle"`` named 96.2 % of the touches right against 92.6 %.
    """
    ties = MARGIN_TIES if ties is None else ties
    if ties not in ("middle", "largest"):
        raise ValueError(f"fit_margin: ties must be 'middle' or 'largest', not {ties!r}")
    steps = np.diff(np.asarray(grid, dtype=np.float64))
    if len(grid) == 0 or not np.all(np.isfinite(grid)) or min(grid) < 0.0 or np.any(steps <= 0.0):
        raise ValueError(f"fit_margin: grid must be finite margins >= 0 in ascending order, got {tuple(grid)!r}")
    right = np.zeros((len(grid), len(tracks)), bool)  # per margin and touch: named right
    for i, margin in enumerate(grid):
        for k, (errors, count, truth, hand) in enumerate(tracks):
            named = bodies[choose(errors, count, joints, margin, rule)]
            if hand >= 0:
                named = np.where(named == hand, hand - 1, named)
            right[i, k] = int(np.argmax(np.bincount(named, minlength=bodies.max() + 1))) == truth
    scores = right.sum(axis=1)
    best = len(scores) - 1 - int(np.argmax(scores[::-1]))
    if ties == "largest":
        return float(grid[best])
    gained, lost = np.sum(right[best] & ~right, axis=1), np.sum(right & ~right[best], axis=1)
    tied = gained - lost <= np.sqrt(gained + lost)
    # the run of tied margins around the best: a far margin that disagrees on many touches can tie while one
    # between them does not, and the middle of such a set could land on a margin the rule calls worse
    first, last = best, best
    while first > 0 and tied[first - 1]:
        first -= 1
    while last + 1 < len(grid) and tied[last + 1]:
        last += 1
    low, high = float(grid[first]), float(grid[last])
    return high if low == 0.0 else math.sqrt(low * high)


class RunningNoise:
    """The residual's noise on the recording at hand, from its contact-free samples so far (causal).

    A detector fits one noise on all its training recordings, but a joint's noise at rest differs
    between recordings far more than within one (the real trials' joint 5: 0.003 to 0.27 Nm), and a
    pooled sigma weighs a joint that is quiet on this recording as a noisy one, so its evidence is
    lost. The estimate is the exponentially weighted standard deviation of the rests seen (`memory`
    seconds, `observers.kernels.running_noise`) pooled with the training noise (worth ``prior``
    seconds of rest) on the log scale, by their weights: a noise 40 times under the prior takes over
    within seconds of rest, where a mean of variances would need minutes.

    Parameters
    ----------
    prior : array_like (n,)
        The training noise, Nm.
    rate : float
        Samples per second, Hz.
    memory, prior_seconds : float
        Seconds of rest remembered, and the prior's weight in seconds of rest.

    Attributes
    ----------
    sigma_ : ndarray (n,)
        The noise now, Nm.
    rests_ : float
        The rest samples' weight so far (at most ``memory`` x ``rate``).
    """

    def __init__(self, prior, rate: float, *, memory: float = NOISE_MEMORY, prior_seconds: float = NOISE_PRIOR):
        self.prior = np.asarray(prior, dtype=np.float64)
        self.decay, self.weight = math.exp(-1.0 / (memory * rate)), prior_seconds * rate
        self._state = np.zeros((3, self.prior.size))

    def update(self, residuals: np.ndarray) -> RunningNoise:
        """Learn contact-free residual samples, (m, n) or (n,), Nm."""
        from contactbench.observers.kernels import running_noise

        running_noise(np.ascontiguousarray(np.atleast_2d(residuals), dtype=np.float64), self.decay, self._state)
        return self

    @property
    def rests_(self) -> float:
        return float(self._state[0, 0])

    @property
    def sigma_(self) -> np.ndarray:
        count, scatter = self._state[0], self._state[2]
        if not np.any(count):
            return self.prior.copy()
        own = np.sqrt(np.maximum(scatter, 0.0) / np.maximum(count, 1e-300))
        own = np.where((count > 1.0) & (own > 0.0), own, self.prior)
        return np.exp((self.weight * np.log(self.prior) + count * np.log(own)) / (self.weight + count))


class _EventSurface:
    """The running event's localisation, one per run: every contact sample joins the event; -1 outside.

    With a `RunningNoise`, the contact-free samples in between teach it the recording's noise; every
    `NOISE_CHECK` seconds of rest, the localiser is weighed anew if a joint's noise has moved by more
    than `NOISE_STEP` since it last was (counted in rest samples, so a stream and a batch of rests
    reweigh at the same samples), and an event keeps the noise it started with.
    """

    def __init__(self, localiser: SurfaceLocaliser, sigma: np.ndarray, noise: RunningNoise | None = None,
                 rate: float = 200.0):
        """``sigma``: the training noise (Nm); ``noise``: the running estimate, if any; ``rate``: samples per
        second (Hz), which turns `NOISE_CHECK` into rest samples."""
        self.localiser, self.noise, self.sigma = localiser, noise, sigma if noise is None else noise.sigma_
        self.active = False
        self._check, self._since = max(1, int(round(NOISE_CHECK * rate))), 0

    def rest(self, residuals: np.ndarray | None) -> None:
        """Contact-free samples (m, n), or None where there is no residual yet: any event ends, the noise learns."""
        if self.active:
            self.localiser.start()
        self.active = False
        if self.noise is None or residuals is None:
            return
        while len(residuals):
            take = self._check - self._since
            self.noise.update(residuals[:take])
            self._since += min(take, len(residuals))
            residuals = residuals[take:]
            if self._since < self._check:
                break
            self._since = 0
            sigma = self.noise.sigma_
            if np.max(np.abs(np.log(sigma / self.sigma))) > math.log(NOISE_STEP):
                self.sigma = sigma
                if self.localiser._pose is not None:
                    self.localiser._weigh(sigma)  # now, so that the next contact sample costs what any other does

    def step(self, contact: bool, q: np.ndarray, residual: np.ndarray | None) -> int:
        if not contact or residual is None:
            self.rest(None if residual is None else residual[None])
            return -1
        self.active = True
        # the observer's residual has the Franka sign (-tau_ext, the torque the robot exerts: against the
        # simulator's truth it correlates -0.94..-0.99 per joint); the fit takes the torque applied to it
        return self.localiser.update(q, -residual, self.sigma)


def surface_identifiability(model, robot, q: np.ndarray, sigma: np.ndarray, *, force: float = 10.0,
                            threshold: float = 9.0, stride: int = 3,
                            localiser: SurfaceLocaliser | None = None) -> dict[int, dict[str, float]]:
    """What the torques allow at one pose: per body, how well a push on it can be told from the others.

    Every ``stride``-th candidate of each body is probed with a push of ``force`` N along its inward
    normal; its noise-free torque J_c^T F / sigma is fitted at every candidate (`SurfaceLocaliser`'s
    cone fits). A probe is *identifiable* when every body on another joint leaves a weighted error
    above ``threshold`` (9: a 3-sigma distance in one sample); link n and the hand share joint n and
    are not told apart by this count.

    Returns
    -------
    dict
        Per body: ``identifiable_pct`` (share of its probes), ``nearest_pct`` (share where no body
        nearer the base fits: what naming the nearest body that fits can reach; a farther body
        can mimic a nearer one by pushing through the joints between), ``rank`` (median number of singular
        values of J_c^T / sigma above 3 / ``force``: force directions that show above 3 sigma),
        ``condition`` (median ratio of its largest to smallest singular value),
        ``confused_with`` (the other-joint body that most often fits within the threshold, or 0).
    """
    localiser = (SurfaceLocaliser(margin=0.0) if localiser is None else localiser.clone()).reset(model, robot, sigma)
    localiser.prepare(np.asarray(q, dtype=np.float64), np.asarray(sigma, dtype=np.float64))
    from contactbench.observers._cone import pyramid_fit

    s = localiser.surface_
    joints = localiser._joints
    out: dict[int, dict[str, float]] = {}
    scratch = np.zeros(len(s))
    for body, joint in zip(localiser.bodies_, joints):
        probes = np.flatnonzero(s.body == body)[::stride]
        other = joints != joint
        nearer = joints < joint
        right, parsimonious, confused, ranks, conditions = 0, 0, np.zeros(len(joints), int), [], []
        for c in probes:
            jt = localiser._MT[c].T  # J_c^T / sigma (n, 3)
            values = np.linalg.svd(jt, compute_uv=False)
            ranks.append(int(np.sum(values * force > 3.0)))
            conditions.append(float(values[0] / max(values[-1], 1e-12)))
            b_probe = np.ascontiguousarray(jt @ (force * localiser._normal[c]))
            scratch[:] = 0.0
            pyramid_fit(localiser._MT, localiser._gram_inverse, localiser._edges, localiser._faces, localiser._single,
                        localiser._pair, b_probe, localiser._error, localiser._force, scratch, localiser._starts,
                        localiser._best, localiser._best_index)
            best = localiser._best
            shows = float(b_probe @ b_probe) > threshold  # a push that does not show is not identifiable
            close = other & (best <= threshold)
            right += int(shows and not close.any())
            parsimonious += int(shows and not (close & nearer).any())
            confused += close
        out[int(body)] = {"identifiable_pct": 100.0 * right / max(len(probes), 1),
                          "nearest_pct": 100.0 * parsimonious / max(len(probes), 1), "rank": float(np.median(ranks)),
                          "condition": float(np.median(conditions)),
                          "confused_with": int(localiser.bodies_[int(np.argmax(confused))]) if confused.any() else 0}
    return out
