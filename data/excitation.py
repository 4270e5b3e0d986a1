"""Exciting trajectories for dynamics identification (Swevers et al., IEEE T-RA 13(5) 1997).

Identification is only as good as the motion it is fitted on: ordinary free motion (a few rest-to-rest
moves) leaves most of a robot's base parameters hidden in the noise. Robot identification records an
*exciting* trajectory instead (Gaz et al. 2019 identified the Panda from one): per joint a finite Fourier
series

    q_j(t) = q0_j + sum_l a_jl / (l w) sin(l w t) - b_jl / (l w) (cos(l w t) - 1),   w = 2 pi f,

periodic in ``1 / f`` s, whose coefficients minimise the condition number of the stacked base regressor
(the one `identification.identify` reports: columns scaled to unit norm) within the joint position
limits, a velocity and an acceleration bound, and with every joint origin from the third on above a
floor plane. Two linear conditions per joint, ``sum_l a_jl = 0`` and ``sum_l l b_jl = 0``, make it start
and end every period at rest at ``q0`` (velocity and acceleration zero), so a robot can be brought to
``q0``, run whole periods and stop there. The limits are linear in the coefficients and checked on a grid
of `LIMIT_SAMPLES` points per period, the floor on half of them (then the trajectory is shrunk, if need be,
to hold both on a 1 kHz grid); the condition number is taken on `OBJECTIVE_SAMPLES` points per period and
minimised by SLSQP (`scipy.optimize.minimize`) from a seeded random series scaled to its bounds, which
`random_trajectory` returns as the baseline of the same seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contactbench.data.errors import ContactbenchError

#: Points per period on which the position, velocity and acceleration bounds are imposed while optimising (SLSQP's
#: subproblem grows with them; what overshoots between them is shrunk away on a 1 kHz grid afterwards).
LIMIT_SAMPLES = 60
#: Points per period on which the regressor's condition number is evaluated (what the optimiser pays for).
OBJECTIVE_SAMPLES = 60
#: Defaults: base frequency (Hz), harmonics, share of each joint's velocity limit, acceleration bound (rad/s^2),
#: share of each joint's range kept clear of its limits, floor under the joint origins (m), periods recorded.
BASE_FREQUENCY, HARMONICS, VELOCITY_SHARE, ACCELERATION, MARGIN, FLOOR, PERIODS = 0.1, 5, 0.5, 3.0, 0.1, 0.15, 2


class ExcitationError(ContactbenchError, ValueError):
    """Exciting-trajectory settings that cannot be met (one line naming the setting)."""


#: The most samples `compare excite` writes (t, q, dq, ddq of 7 joints: 22 numbers each, ~180 B as text).
MAX_SAMPLES = 5_000_000


def setting_constraints() -> dict:
    """The allowed range of every setting of an exciting trajectory (`contactbench.data.params` constraints):
    the one table that the functions here and `compare excite`'s options are checked against."""
    from contactbench.data.params import SEED, number

    return {"seed": SEED, "harmonics": number(2, 10, integer=True), "base_frequency": number(0.02, 1.0),
            "periods": number(1, 100, integer=True), "velocity_share": number(0.0, 1.0, open_low=True),
            "acceleration": number(0.0, 50.0, open_low=True), "margin": number(0.0, 0.45, open_low=True),
            "floor": number(0.0, 1.0, none=True)}


def check_settings(values: dict) -> None:
    """Refuse the first setting outside `setting_constraints`, in one line naming it."""
    from contactbench.data.params import check_values

    constraints = setting_constraints()
    check_values({f"exciting trajectory: {name}": value for name, value in values.items()},
                 {f"exciting trajectory: {name}": constraints[name] for name in values}, error=ExcitationError)


@dataclass(frozen=True)
class ExcitationBounds:
    """Where an exciting trajectory may go, per joint: position limits (rad), |dq| (rad/s) and |ddq| (rad/s^2)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    floor: float | None = FLOOR


@dataclass(frozen=True)
class FourierTrajectory:
    """A finite Fourier series per joint (module docstring), at rest at ``start`` every ``1 / base_frequency`` s.

    Parameters
    ----------
    start : ndarray (n,)
        Rest configuration at the start and end of every period, rad.
    a, b : ndarray (n, L)
        Velocity coefficients of the sines' cosine and sine terms, rad/s (``dq = sum a cos + b sin``).
    base_frequency : float
        Hz.
    periods : int
        Whole periods the trajectory lasts.
    """

    start: np.ndarray
    a: np.ndarray
    b: np.ndarray
    base_frequency: float = BASE_FREQUENCY
    periods: int = PERIODS

    @property
    def duration(self) -> float:
        """Seconds of motion (whole periods)."""
        return self.periods / self.base_frequency

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q (rad), dq (rad/s), ddq (rad/s^2) at times ``t`` (s from the motion's start), (N, n) each; held at
        rest at ``start`` before 0 and after `duration`."""
        t = np.asarray(t, dtype=np.float64)
        Q, V, A = _bases(t, self.base_frequency, self.harmonics)
        x = np.hstack([self.a, self.b])  # (n, 2L)
        inside = ((t >= 0.0) & (t <= self.duration))[:, None]
        q = self.start + np.where(inside, Q @ x.T, 0.0)
        return q, np.where(inside, V @ x.T, 0.0), np.where(inside, A @ x.T, 0.0)

    def as_dict(self) -> dict:
        """Plain values (JSON) of the series."""
        return {"start_rad": self.start.tolist(), "a_rad_s": self.a.tolist(), "b_rad_s": self.b.tolist(),
                "base_frequency_hz": self.base_frequency, "periods": self.periods}


def _bases(t: np.ndarray, frequency: float, harmonics: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of each coefficient [a_1..a_L, b_1..b_L] at times ``t``, (N, 2L) each."""
    w = 2.0 * math.pi * frequency * np.arange(1, harmonics + 1)
    phase = np.outer(t, w)
    s, c = np.sin(phase), np.cos(phase)
    return (np.hstack([s / w, (1.0 - c) / w]), np.hstack([c, s]), np.hstack([-w * s, w * c]))


def _rest_null_space(harmonics: int) -> np.ndarray:
    """An orthonormal basis (2L, 2L - 2) of the coefficients with ``sum a = 0`` and ``sum l b = 0`` (rest at 0)."""
    E = np.zeros((2, 2 * harmonics))
    E[0, :harmonics] = 1.0
    E[1, harmonics:] = np.arange(1, harmonics + 1)
    _, _, Vt = np.linalg.svd(E)
    return Vt[2:].T


def excitation_bounds(robot: str = "panda", *, velocity_share: float = VELOCITY_SHARE,
                      acceleration: float = ACCELERATION, margin: float = MARGIN,
                      floor: float | None = FLOOR) -> ExcitationBounds:
    """Bounds from the robot table: its joint limits less ``margin`` of each range, ``velocity_share`` of its
    velocity limits, one acceleration bound (rad/s^2) for every joint, and the floor (m, None: none)."""
    from contactbench.data.robots import robot_spec

    table = robot_spec(robot)
    check_settings({"velocity_share": velocity_share, "acceleration": acceleration, "margin": margin, "floor": floor})
    lower, upper = np.asarray(table.lower, dtype=np.float64), np.asarray(table.upper, dtype=np.float64)
    span = upper - lower
    return ExcitationBounds(lower=lower + margin * span, upper=upper - margin * span,
                            velocity=velocity_share * np.asarray(table.velocity_limit, dtype=np.float64),
                            acceleration=np.full(table.n_joints, float(acceleration)), floor=floor)


class _Problem:
    """The optimisation of one robot's exciting trajectory: variables z (n, 2L - 2) in the rest null space."""

    def __init__(self, model, start: np.ndarray, bounds: ExcitationBounds, frequency: float, harmonics: int):
        from contactbench.data.regressor import base_parameters

        self.model, self.start, self.bounds = model, start, bounds
        self.frequency, self.harmonics, self.n = frequency, harmonics, model.n_joints
        self.N = _rest_null_space(harmonics)
        period = 1.0 / frequency
        limit_t = np.linspace(0.0, period, LIMIT_SAMPLES, endpoint=False)
        self.Q, self.V, self.A = (B @ self.N for B in _bases(limit_t, frequency, harmonics))
        objective_t = np.linspace(0.0, period, OBJECTIVE_SAMPLES, endpoint=False)
        self.objective_bases = [B @ self.N for B in _bases(objective_t, frequency, harmonics)]
        self.floor_basis = _bases(limit_t[::2], frequency, harmonics)[0] @ self.N
        self.structure = base_parameters(model)
        self.data = model.create_data()

    def coefficients(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = z.reshape(self.n, -1) @ self.N.T
        return x[:, :self.harmonics], x[:, self.harmonics:]

    def trajectory(self, z: np.ndarray, periods: int) -> FourierTrajectory:
        a, b = self.coefficients(z)
        return FourierTrajectory(self.start.copy(), a, b, self.frequency, periods)

    def condition(self, z: np.ndarray) -> float:
        """The condition number of the column-normalised base regressor on the objective grid."""
        from contactbench.data.regressor import regressor

        Z = z.reshape(self.n, -1)
        Q, V, A = (B @ Z.T for B in self.objective_bases)
        W = regressor(self.model, self.start + Q, V, A)[:, self.structure.base]
        W = W / np.maximum(np.linalg.norm(W, axis=0), 1e-12)
        # the Gram matrix's eigenvalues are the squared singular values (a 43 x 43 problem, not 420 x 43)
        eigenvalues = np.linalg.eigvalsh(W.T @ W)
        return float(math.sqrt(eigenvalues[-1] / max(eigenvalues[0], 1e-300)))

    def _joint_bounds(self, j: int) -> tuple[tuple[np.ndarray, float, float], ...]:
        """Joint ``j``'s (basis on the limit grid, upper bound, lower bound as a positive number) for its position
        offset from the start, velocity and acceleration."""
        b = self.bounds
        return ((self.Q, b.upper[j] - self.start[j], self.start[j] - b.lower[j]),
                (self.V, b.velocity[j], b.velocity[j]),
                (self.A, b.acceleration[j], b.acceleration[j]))

    def linear_constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """G z <= h for the position, velocity and acceleration bounds on the limit grid."""
        rows, limits = [], []
        k = self.N.shape[1]
        for j in range(self.n):
            for basis, high, low in self._joint_bounds(j):
                block = np.zeros((len(basis), self.n * k))
                block[:, j * k:(j + 1) * k] = basis
                rows += [block, -block]
                limits += [np.full(len(basis), high), np.full(len(basis), low)]
        return np.vstack(rows), np.concatenate(limits)

    def heights(self, z: np.ndarray) -> np.ndarray:
        """Height above the base plane of every joint origin from the third on at the floor grid's points, m."""
        return _origin_heights(self.model, self.data, self.start + self.floor_basis @ z.reshape(self.n, -1).T).ravel()

    def scale_into_bounds(self, z: np.ndarray, fill: bool) -> np.ndarray:
        """``z`` scaled per joint to its tightest bound on the limit grid (``fill``: up as well as down), then
        shrunk as a whole until the floor holds."""
        Z = z.reshape(self.n, -1).copy()
        b = self.bounds
        for j in range(self.n):
            factors = []
            for basis, high, low in self._joint_bounds(j):
                y = basis @ Z[j]
                top, bottom = float(np.max(y)), float(-np.min(y))
                factors += [high / top if top > 0 else np.inf, low / bottom if bottom > 0 else np.inf]
            factor = min(factors)
            Z[j] *= factor if (fill or factor < 1.0) and np.isfinite(factor) else 1.0
        z = Z.reshape(-1)
        if b.floor is not None:
            for _ in range(60):
                if np.min(self.heights(z)) >= b.floor:
                    break
                z = 0.9 * z
            else:
                raise ExcitationError("exciting trajectory: no motion about this start stays above the floor")
        return z


def _origin_heights(model, data, q: np.ndarray) -> np.ndarray:
    """Height above the base plane (m) of every joint origin from the third on, (N, joints) at configurations q
    (N, n)."""
    import pinocchio as pin

    out = np.empty((len(q), model.model.njoints - 3))
    for i, qk in enumerate(q):
        pin.forwardKinematics(model.model, data, qk)
        out[i] = [data.oMi[j].translation[2] for j in range(3, model.model.njoints)]
    return out


def _hold_floor(trajectory: FourierTrajectory, model, floor: float | None) -> FourierTrajectory:
    """``trajectory`` shrunk about its start until the floor holds on a 1 kHz grid (the optimiser imposes it on
    ``LIMIT_SAMPLES / 2`` points per period only, and the motion between them can dip under it)."""
    if floor is None:
        return trajectory
    t = np.arange(0.0, 1.0 / trajectory.base_frequency, 1e-3)
    offset = trajectory.evaluate(t)[0] - trajectory.start  # linear in the coefficients: scaled with them
    data, scale = model.create_data(), 1.0
    for _ in range(60):
        if _origin_heights(model, data, trajectory.start + scale * offset).min() >= floor:
            return FourierTrajectory(trajectory.start, scale * trajectory.a, scale * trajectory.b,
                                     trajectory.base_frequency, trajectory.periods)
        scale *= 0.95
    raise ExcitationError("exciting trajectory: no motion about this start stays above the floor")


def _check_start(model, start, bounds: ExcitationBounds) -> np.ndarray:
    start = np.asarray(start, dtype=np.float64)
    if start.shape != (model.n_joints,) or not np.all(np.isfinite(start)):
        raise ExcitationError(f"exciting trajectory: the start needs {model.n_joints} finite joint angles (rad)")
    if np.any(start < bounds.lower) or np.any(start > bounds.upper):
        joint = int(np.flatnonzero((start < bounds.lower) | (start > bounds.upper))[0])
        raise ExcitationError(f"exciting trajectory: start joint {joint + 1} at {start[joint]:.3f} rad lies outside "
                              f"[{bounds.lower[joint]:.3f}, {bounds.upper[joint]:.3f}] (the limits less the margin)")
    return start


def _problem(model, start, bounds, base_frequency, harmonics, seed):
    check_settings({"seed": seed, "harmonics": harmonics, "base_frequency": base_frequency})
    problem = _Problem(model, _check_start(model, start, bounds), bounds, float(base_frequency), harmonics)
    rng = np.random.default_rng([seed, 21])
    # a random series whose harmonics fall off as 1 / l (smooth motion), scaled to fill its bounds
    decay = np.tile(np.concatenate([1.0 / np.arange(1, harmonics + 1)] * 2), (model.n_joints, 1))
    x = rng.normal(size=(model.n_joints, 2 * harmonics)) * decay
    z0 = problem.scale_into_bounds((x @ problem.N).reshape(-1), fill=True)
    return problem, z0


def random_trajectory(model, start, bounds: ExcitationBounds, *, base_frequency: float = BASE_FREQUENCY,
                      harmonics: int = HARMONICS, periods: int = PERIODS, seed: int = 0) -> FourierTrajectory:
    """The optimiser's seeded random start (`optimise_trajectory`): a Fourier series scaled to its bounds."""
    problem, z0 = _problem(model, start, bounds, base_frequency, harmonics, seed)
    return _hold_floor(_shrink_to_bounds(problem.trajectory(z0, periods), bounds), model, bounds.floor)


@dataclass(frozen=True)
class Excitation:
    """An optimised trajectory and its figures: the condition numbers before (the random start) and after."""

    trajectory: FourierTrajectory
    condition: float
    start_condition: float
    iterations: int
    seconds: float


def optimise_trajectory(model, start, bounds: ExcitationBounds, *, base_frequency: float = BASE_FREQUENCY,
                        harmonics: int = HARMONICS, periods: int = PERIODS, seed: int = 0,
                        max_iterations: int = 60) -> Excitation:
    """An exciting trajectory of ``model`` about ``start``: minimum regressor condition number within ``bounds``.

    Parameters
    ----------
    model : contactbench.data.robot.RobotModel
        The nominal model whose base regressor is conditioned.
    start : array (n,)
        Rest configuration, rad, inside the bounds.
    bounds : ExcitationBounds
        `excitation_bounds`.
    base_frequency : float
        Hz (the period is its inverse).
    harmonics : int
        Harmonics L per joint (the highest at ``L base_frequency`` Hz).
    periods : int
        Whole periods of the returned trajectory.
    seed : int
        Seeds the random start.
    max_iterations : int
        SLSQP iterations (each costs about one regressor evaluation per variable).
    """
    import time

    from scipy.optimize import LinearConstraint, NonlinearConstraint, minimize

    check_settings({"periods": periods})
    started = time.perf_counter()
    problem, z0 = _problem(model, start, bounds, base_frequency, harmonics, seed)
    G, h = problem.linear_constraints()
    constraints = [LinearConstraint(G, -np.inf, h)]
    if bounds.floor is not None:
        constraints.append(NonlinearConstraint(problem.heights, bounds.floor, np.inf))
    first = problem.condition(z0)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # small matrices: threads only contend (ten times slower on a busy machine)
        result = minimize(lambda z: math.log(problem.condition(z)), z0, method="SLSQP", constraints=constraints,
                          options={"maxiter": max_iterations, "ftol": 1e-4})
    z = result.x if np.all(np.isfinite(result.x)) and problem.condition(result.x) < first else z0
    z = problem.scale_into_bounds(z, fill=False)
    trajectory = problem.trajectory(z, periods)
    # the bounds and the floor were imposed on a grid: shrink whatever overshoots between its points on a 1 kHz grid
    trajectory = _hold_floor(_shrink_to_bounds(trajectory, bounds), model, bounds.floor)
    condition = problem.condition(np.hstack([trajectory.a, trajectory.b]) @ problem.N)
    return Excitation(trajectory, condition, first, int(result.nit), time.perf_counter() - started)


def _shrink_to_bounds(trajectory: FourierTrajectory, bounds: ExcitationBounds) -> FourierTrajectory:
    t = np.arange(0.0, 1.0 / trajectory.base_frequency, 1e-3)
    q, dq, ddq = trajectory.evaluate(t)
    offset = q - trajectory.start
    factors = np.ones(len(trajectory.start))
    for values, high, low in ((offset, bounds.upper - trajectory.start, trajectory.start - bounds.lower),
                              (dq, bounds.velocity, bounds.velocity), (ddq, bounds.acceleration, bounds.acceleration)):
        with np.errstate(divide="ignore"):
            factors = np.minimum(factors, np.minimum(high / np.maximum(values.max(axis=0), 1e-300),
                                                     low / np.maximum(-values.min(axis=0), 1e-300)))
    factors = np.minimum(factors, 1.0)[:, None]
    return FourierTrajectory(trajectory.start, trajectory.a * factors, trajectory.b * factors,
                             trajectory.base_frequency, trajectory.periods)


def trajectory_condition(model, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> float:
    """Condition number of the column-normalised base regressor at the given states (as `identify` reports it)."""
    from contactbench.data.regressor import base_parameters, regressor

    W = regressor(model, q, dq, ddq)[:, base_parameters(model).base]
    return float(np.linalg.cond(W / np.maximum(np.linalg.norm(W, axis=0), 1e-12)))


def limit_violations(trajectory: FourierTrajectory, bounds: ExcitationBounds, model=None, *,
                     step: float = 1e-3) -> list[str]:
    """What a trajectory breaks on a ``step`` s grid: each bound exceeded, one line each (empty: none)."""
    t = np.arange(0.0, trajectory.duration + step / 2, step)
    q, dq, ddq = trajectory.evaluate(t)
    problems = []
    tolerance = 1e-9
    for j in range(q.shape[1]):
        if q[:, j].min() < bounds.lower[j] - tolerance or q[:, j].max() > bounds.upper[j] + tolerance:
            problems.append(f"joint {j + 1} position {q[:, j].min():.3f}..{q[:, j].max():.3f} rad outside "
                            f"[{bounds.lower[j]:.3f}, {bounds.upper[j]:.3f}]")
        if np.abs(dq[:, j]).max() > bounds.velocity[j] + tolerance:
            problems.append(f"joint {j + 1} speed {np.abs(dq[:, j]).max():.3f} > {bounds.velocity[j]:.3f} rad/s")
        if np.abs(ddq[:, j]).max() > bounds.acceleration[j] + tolerance:
            problems.append(f"joint {j + 1} acceleration {np.abs(ddq[:, j]).max():.3f} > "
                            f"{bounds.acceleration[j]:.3f} rad/s^2")
    if model is not None and bounds.floor is not None:
        lowest = float(_origin_heights(model, model.create_data(), q).min())
        if lowest < bounds.floor - 1e-3:
            problems.append(f"a joint origin comes down to {lowest:.3f} m, below the floor {bounds.floor:.3f} m")
    return problems
