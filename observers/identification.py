"""Dynamics identification from contact-free recordings with motion.

What a lab does before it trusts a residual (Gaz et al., RA-L 4(4) 2019, on exactly the
exciting trajectory of their public log; Gautier and Khalil's base parameters): from
``tau_J = Y(q, dq, ddq) pi + tau_f(dq)``,

1. **signals**: velocity and torque through a zero-phase Butterworth filter (`scipy.signal.filtfilt`,
   offline as identification is; `DEFAULT_CUTOFF`), acceleration as the time derivative of the filtered
   velocity, on a modest subsample of each recording; validation figures compare against signals
   filtered at the fixed `VALIDATION_CUTOFF`;
2. **regressor**: Pinocchio's ``computeJointTorqueRegressor`` stacked over samples, (N n, 10 n);
3. **base parameters**: the columns a QR decomposition with column pivoting of a regressor at
   random states keeps (rank from a relative tolerance), beta = pi_b + K pi_d, fitted by least
   squares together with each joint's friction in a linear basis (`FRICTION_BASES`: Coulomb +
   viscous + offset, or that with the nominal friction's sigmoid shape as one more column; by
   default chosen per joint by the error on the last fifth of the fitting part), with a weak ridge
   towards the nominal model; the excitation's condition number is that of the data's base regressor;
4. **feasible link parameters**: per body ``m = exp(a)``, CoM inside a box around the nominal one
   (``tanh``), rotational inertia about the CoM ``tr(S) I - S`` with ``S = L L^T`` positive definite
   (the second-moment parametrisation: positive definite and satisfying the triangle inequality by
   construction), fitted by `scipy.optimize.least_squares` to the base estimate in the base
   regressor's metric plus a small penalty towards the nominal URDF; the last body's extra mass
   over the nominal one is reported as the payload;
5. **friction** per joint on the feasible model's residual torque: the Gaz sigmoid (with a free
   offset) and Coulomb + viscous + offset, chosen by the error on the last fifth of the fitting part.

`identify` returns an `Identification` with the `IdentifiedDynamics` to keep
(`contactbench.data.identified`), the friction-only fit and the validation table.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactbench.data.errors import ContactbenchError
from contactbench.data.identified import COULOMB_SLOPE, MIN_INERTIA, FrictionLaw, IdentifiedDynamics
from contactbench.data.recording import Recording
from contactbench.data.regressor import BaseParameters, base_parameters, link_parameters, regressor
from contactbench.data.robot import RobotModel

#: Zero-phase cut-off of the fitted signals, Hz. On the simulator's 200 Hz recordings (stale samples, coloured
#: torque error) 20 Hz leaves enough noise in the differentiated acceleration to bias the inertial parameters
#: towards zero (errors in the regressor): recovery of the identifiable base parameters goes from half the
#: perturbation at 20 Hz to an eighth at 10 Hz; on the real 1 kHz Gaz log the held-back error moves by 1 %.
DEFAULT_CUTOFF = 10.0
#: Cut-off of the signals every validation figure compares against, Hz (fixed, so figures of fits at different
#: cut-offs compare).
VALIDATION_CUTOFF = 20.0


class IdentificationError(ContactbenchError, ValueError):
    """Recordings that cannot be identified from (too short, no motion, wrong robot)."""


@dataclass(frozen=True)
class Signals:
    """Filtered signals of one recording part: t (N,), q, dq, ddq, tau (N, n)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray

    @property
    def n_samples(self) -> int:
        return len(self.t)

    def subsample(self, step: int) -> Signals:
        return Signals(*(a[::step] for a in (self.t, self.q, self.dq, self.ddq, self.tau)))

    @staticmethod
    def concatenate(parts: list[Signals]) -> Signals:
        return Signals(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("t", "q", "dq", "ddq", "tau")))


def filtered_signals(t: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, *,
                     cutoff: float = VALIDATION_CUTOFF, order: int = 4) -> Signals:
    """Zero-phase filtered q, dq, tau and ddq = d(filtered dq)/dt.

    Parameters
    ----------
    t : ndarray (N,)
        Time, s (irregular steps are fine for the derivative; the filter takes the median rate).
    cutoff : float
        Butterworth cut-off, Hz (capped below the Nyquist rate).
    order : int
        Filter order (applied forwards and backwards: no lag, twice the roll-off).
    """
    from scipy.signal import butter, filtfilt

    fs = 1.0 / float(np.median(np.diff(t)))
    b, a = butter(order, min(cutoff, 0.45 * fs) / (fs / 2.0))
    padlen = 3 * max(len(a), len(b))
    if len(t) <= padlen + 1:
        raise IdentificationError(f"a part of {len(t)} samples is too short to filter (needs more than {padlen + 1})")
    q_f, dq_f, tau_f = (filtfilt(b, a, x, axis=0) for x in (q, dq, tau))
    ddq = np.gradient(dq_f, t, axis=0)
    return Signals(t=np.asarray(t, dtype=np.float64), q=q_f, dq=dq_f, ddq=ddq, tau=tau_f)


def recording_parts(recording: Recording, validate: float, *, cutoff: float = VALIDATION_CUTOFF,
                    validation_cutoff: float | None = None) -> tuple[Signals, Signals | None]:
    """The fitting part (first 1 - ``validate``) and validation part (the rest) of a recording, filtered at
    ``cutoff`` and ``validation_cutoff`` (default: the same) Hz."""
    n = recording.n_samples
    cut = int(round(n * (1.0 - validate)))
    parts: list[Signals | None] = []
    for start, stop, hz in ((0, cut, cutoff), (cut, n, cutoff if validation_cutoff is None else validation_cutoff)):
        if stop - start == 0:
            parts.append(None)
            continue
        parts.append(filtered_signals(recording.t[start:stop], recording.q[start:stop], recording.dq[start:stop],
                                      recording.tau_J[start:stop], cutoff=hz))
    if parts[0] is None:
        raise IdentificationError(f"recording {recording.name!r}: nothing left to fit on with --validate {validate}")
    return parts[0], parts[1]


def base_spread(model: RobotModel, structure: BaseParameters, *, mass: float = 0.05, com: float = 0.005,
                inertia: float = 0.10, draws: int = 50, seed: int = 1000) -> np.ndarray:
    """RMS change of each base parameter over ``draws`` plants perturbed from ``model`` (`RobotModel.perturbed`
    with these spreads): how far a plant's base parameters lie from the nominal ones, without knowing the plant."""
    B = structure.matrix(10 * model.n_joints)
    nominal = B @ link_parameters(model).reshape(-1)
    values = np.array([B @ link_parameters(model.perturbed(np.random.default_rng([seed, i]), mass=mass, com=com,
                                                            inertia=inertia)).reshape(-1) for i in range(draws)])
    return np.sqrt(np.mean((values - nominal) ** 2, axis=0))


def identifiable(standard_errors: np.ndarray, spread: np.ndarray, *, share: float = 1.0 / 6.0) -> np.ndarray:
    """Which base parameters a fit pins down: standard error under ``share`` of the plant's spread (a sixth: two
    standard errors fit within a third of it), decided without the truth."""
    return (spread > 1e-3 * np.max(spread)) & (np.asarray(standard_errors) < share * spread)


# ------------------------------------------------------------------ friction
def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(np.clip(-x, -700.0, 700.0)))


def _coulomb_basis(dq: np.ndarray) -> np.ndarray:
    """Columns [tanh(dq / 0.02), dq, 1] of one joint, (N, 3)."""
    return np.column_stack([np.tanh(dq * COULOMB_SLOPE / 2.0), dq, np.ones_like(dq)])


#: Per-joint friction bases of the joint base-parameter fit: ``"coulomb-viscous"`` (`_coulomb_basis`) and
#: ``"sigmoid"``, the same with the nominal friction's sigmoid ``1 / (1 + exp(-p2 (dq + p3)))`` as a fourth column.
#: A plant with Gaz's sigmoid friction (the simulator's, the real Panda's) is not a Coulomb + viscous law: fitted
#: with one, the misfit leaks into the inertial parameters that correlate with velocity (a bias more excitation
#: does not remove); the sigmoid's amplitude is linear, its shape (p2, p3) is the robot table's.
FRICTION_BASES = ("coulomb-viscous", "sigmoid")
#: `identify`'s ``friction_basis`` choices: one basis for every joint, or ``"auto"``: per joint the one with the
#: lower error on the last fifth of the fitting part (fitted on the rest), as the friction law is chosen.
FRICTION_BASIS_CHOICES = ("auto",) + FRICTION_BASES


def friction_columns(dq: np.ndarray, basis: str, shape: tuple[float, float] | None = None) -> np.ndarray:
    """One joint's friction regressor columns, (N, 3) Coulomb + viscous + offset or (N, 4) with the sigmoid.

    Parameters
    ----------
    dq : ndarray (N,)
        Joint velocity, rad/s.
    basis : str
        One of `FRICTION_BASES`.
    shape : (p2, p3), optional
        The sigmoid's slope (s/rad) and shift (rad/s); needed for ``"sigmoid"``.
    """
    columns = _coulomb_basis(dq)
    if basis == "coulomb-viscous":
        return columns
    if basis != "sigmoid" or shape is None:
        raise IdentificationError(f"friction basis {basis!r} needs one of {FRICTION_BASES} (a sigmoid needs a shape)")
    return np.column_stack([columns, _sigmoid(shape[0] * (dq + shape[1]))])


def sigmoid_shapes(model: RobotModel) -> list[tuple[float, float] | None]:
    """Each joint's nominal sigmoid shape (p2 s/rad, p3 rad/s) from a model's friction law, or None where it has
    none (no friction table, or a Coulomb law whose sigmoid is the Coulomb column itself)."""
    friction = model.friction
    if friction is None:
        return [None] * model.n_joints
    p2, p3 = np.asarray(friction.p2, dtype=np.float64), np.asarray(friction.p3, dtype=np.float64)
    p1 = np.asarray(friction.p1, dtype=np.float64)
    return [None if p1[j] <= 0.0 or (p2[j] == COULOMB_SLOPE and p3[j] == 0.0) else (float(p2[j]), float(p3[j]))
            for j in range(model.n_joints)]


def fit_coulomb_viscous(dq: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """Least-squares (f_c, f_v, f_o) of ``f_c tanh(dq / 0.02) + f_v dq + f_o`` for one joint, with
    ``f_c, f_v >= 0`` (friction opposes motion; an unconstrained fit can take a negative slope from noise)."""
    from scipy.optimize import lsq_linear

    return lsq_linear(_coulomb_basis(dq), residual, bounds=([0.0, 0.0, -np.inf], [np.inf, np.inf, np.inf])).x


def fit_gaz(dq: np.ndarray, residual: np.ndarray, start: tuple[float, float, float] | None = None) -> np.ndarray:
    """Least-squares (p1, p2, p3, offset) of ``p1 sigmoid(p2 (dq + p3)) - offset`` for one joint (Gaz et al. 2019)."""
    from scipy.optimize import least_squares

    p1, p2, p3 = start or (max(float(np.ptp(residual)) / 2.0, 0.1), 10.0, 0.0)
    p1, p2, p3 = min(max(p1, 1e-3), 49.0), min(max(p2, 0.6), 190.0), min(max(p3, -0.49), 0.49)
    offset = p1 * float(np.mean(_sigmoid(p2 * (dq + p3)))) - float(np.mean(residual))

    def error(x):
        return x[0] * _sigmoid(x[1] * (dq + x[2])) - x[3] - residual

    result = least_squares(error, [p1, p2, p3, offset], bounds=([0.0, 0.5, -0.5, -np.inf], [50.0, 200.0, 0.5, np.inf]),
                           x_scale=[0.5, 10.0, 0.05, 0.5])
    return result.x


def fit_friction(dq: np.ndarray, residual: np.ndarray, *, gaz_start: FrictionLaw | None = None,
                 select: float = 0.2) -> tuple[FrictionLaw, dict[str, list[float]]]:
    """Per joint, both friction laws on ``residual`` (N, n) = tau - rigid-body torque; the better on the last
    ``select`` fraction (fitted on the rest) is refitted on all samples. Returns the law and each law's
    selection RMS per joint (Nm)."""
    n_samples, n = dq.shape
    cut = int(n_samples * (1.0 - select))
    columns: dict[str, list[float]] = {k: [] for k in ("p1", "p2", "p3", "offset", "viscous")}
    kinds: list[str] = []
    errors: dict[str, list[float]] = {"gaz": [], "coulomb-viscous": []}
    for j in range(n):
        x, r = dq[:, j], residual[:, j]
        start = None if gaz_start is None else (gaz_start.p1[j], gaz_start.p2[j], gaz_start.p3[j])
        gaz = fit_gaz(x[:cut], r[:cut], start)
        cv = fit_coulomb_viscous(x[:cut], r[:cut])
        e_gaz = _rms(gaz[0] * _sigmoid(gaz[1] * (x[cut:] + gaz[2])) - gaz[3] - r[cut:])
        e_cv = _rms(_coulomb_basis(x[cut:]) @ cv - r[cut:])
        errors["gaz"].append(float(e_gaz))
        errors["coulomb-viscous"].append(float(e_cv))
        if e_gaz <= e_cv:
            p1, p2, p3, offset = fit_gaz(x, r, tuple(gaz[:3]))
            values, kind = (p1, p2, p3, offset, 0.0), "gaz"
        else:
            fc, fv, fo = fit_coulomb_viscous(x, r)
            values, kind = (2.0 * fc, COULOMB_SLOPE, 0.0, fc - fo, fv), "coulomb-viscous"
        for key, value in zip(columns, values):
            columns[key].append(float(value))
        kinds.append(kind)
    return FrictionLaw(**columns, kinds=tuple(kinds)), errors


def _rms(x: np.ndarray, axis=None) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


# --------------------------------------------------------------- feasibility
def _body_parameters(x: np.ndarray, nominal_com: np.ndarray, com_bound: float) -> np.ndarray:
    """10 dynamic parameters per body, (n, 10), from the unconstrained (log m, u (3), L (6)) of each, x (n, 10)."""
    m = np.exp(np.clip(x[:, 0], -40.0, 8.0))
    c = nominal_com + com_bound * np.tanh(x[:, 1:4])
    L = np.zeros((len(x), 3, 3))
    diagonal = np.exp(np.clip(x[:, [4, 6, 9]], -40.0, 8.0))
    L[:, 0, 0], L[:, 1, 1], L[:, 2, 2] = diagonal.T
    L[:, 1, 0], L[:, 2, 0], L[:, 2, 1] = x[:, 5], x[:, 7], x[:, 8]
    S = L @ np.swapaxes(L, 1, 2) + MIN_INERTIA * np.eye(3)
    cc = np.einsum("bi,bj->bij", c, c)
    eye = np.eye(3)[None]
    inertia = (np.trace(S, axis1=1, axis2=2)[:, None, None] * eye - S
               + m[:, None, None] * (np.trace(cc, axis1=1, axis2=2)[:, None, None] * eye - cc))
    return np.column_stack([m, m[:, None] * c, inertia[:, 0, 0], inertia[:, 0, 1], inertia[:, 1, 1], inertia[:, 0, 2],
                            inertia[:, 1, 2], inertia[:, 2, 2]])


def _body_start(parameters: np.ndarray) -> np.ndarray:
    """The unconstrained coordinates of a feasible body's parameters (the nominal CoM: u = 0)."""
    from contactbench.data.identified import rotational_inertia_at_com

    inertia = rotational_inertia_at_com(parameters)
    S = 0.5 * np.trace(inertia) * np.eye(3) - inertia - MIN_INERTIA * np.eye(3)
    w, V = np.linalg.eigh(S)
    S = (V * np.maximum(w, 1e-6)) @ V.T
    L = np.linalg.cholesky(S)
    return np.array([math.log(parameters[0]), 0.0, 0.0, 0.0, math.log(L[0, 0]), L[1, 0], math.log(L[1, 1]),
                     L[2, 0], L[2, 1], math.log(L[2, 2])])


def feasible_parameters(nominal: np.ndarray, B: np.ndarray, beta: np.ndarray, metric: np.ndarray, *,
                        com_bound: float = 0.05, prior: float = 1e-4, max_evaluations: int = 100) -> np.ndarray:
    """Physically feasible link parameters (n, 10) whose base parameters ``B pi`` come closest to ``beta``.

    Minimises ``|metric (B pi - beta)|^2 + prior |(pi - pi_nominal) / scale|^2`` over the feasible
    parametrisation (module docstring), from the nominal parameters; ``metric`` is the base regressor's R
    factor over the square root of its row count, so the first term is the mean squared torque change.
    """
    from scipy.optimize import least_squares

    n = nominal.shape[0]
    coms = nominal[:, 1:4] / nominal[:, :1]
    scale = np.maximum(np.abs(nominal), np.array([0.1, 0.01, 0.01, 0.01, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3]))
    flat_nominal = nominal.reshape(-1)

    def parameters(x):
        return _body_parameters(x.reshape(n, 10), coms, com_bound).reshape(-1)

    top = metric @ B
    bottom = math.sqrt(prior) / scale.reshape(-1)

    def residual(x):
        pi = parameters(x)
        return np.concatenate([top @ pi - metric @ beta, bottom * (pi - flat_nominal)])

    def jacobian(x):
        # bodies are independent: perturbing coordinate k of every body at once gives d pi / d x block by block
        x = x.reshape(n, 10)
        base = _body_parameters(x, coms, com_bound)
        blocks = np.zeros((n, 10, 10))
        for k in range(10):
            h = 1e-7 * max(1.0, float(np.max(np.abs(x[:, k]))))
            moved = x.copy()
            moved[:, k] += h
            blocks[:, :, k] = (_body_parameters(moved, coms, com_bound) - base) / h
        from scipy.linalg import block_diag

        dpi = block_diag(*blocks)
        return np.vstack([top @ dpi, bottom[:, None] * dpi])

    x0 = np.concatenate([_body_start(body) for body in nominal])
    result = least_squares(residual, x0, jac=jacobian, method="trf", max_nfev=max_evaluations)
    return parameters(result.x).reshape(n, 10)


# ---------------------------------------------------------------- the fit
def autocorrelation_time(x: np.ndarray, *, max_lag: int = 200) -> float:
    """Integrated autocorrelation time of a series, samples: ``1 + 2 sum rho_k`` up to the first ``rho_k <= 0``."""
    x = np.asarray(x, dtype=np.float64) - np.mean(x)
    variance = float(np.dot(x, x))
    if variance == 0.0:
        return 1.0
    total = 1.0
    for lag in range(1, min(max_lag, len(x) - 1)):
        rho = float(np.dot(x[:-lag], x[lag:])) / variance
        if rho <= 0.0:
            break
        total += 2.0 * rho
    return total


def base_standard_errors(A: np.ndarray, rows: int, residual: np.ndarray, n: int) -> np.ndarray:
    """Standard errors of a least-squares solution of ``A x = y`` (first ``rows`` rows the data, the rest a
    ridge), with each joint's residual variance (rows are sample-major, ``n`` joints) inflated by its
    autocorrelation time: the sandwich ``(A^T A)^-1 A_d^T S A_d (A^T A)^-1`` (Gautier's relative standard
    deviations, for heteroscedastic, coloured residuals)."""
    per_joint = residual.reshape(-1, n)
    weights = np.array([np.mean(per_joint[:, j] ** 2) * autocorrelation_time(per_joint[:, j]) for j in range(n)])
    data = A[:rows]
    inverse = np.linalg.pinv(A.T @ A)
    middle = data.T @ (data * np.tile(weights, rows // n)[:, None])
    return np.sqrt(np.maximum(np.diag(inverse @ middle @ inverse), 0.0))


@dataclass(frozen=True)
class JointFit:
    """The joint least-squares fit of base parameters and friction: the solution (the base parameters' change from
    the nominal ones, then the friction coefficients), the friction block ``F`` of the regressor, the scaled system
    ``A`` (data rows, then the ridge), the column scale and the data rows' residual (scaled system)."""

    solution: np.ndarray
    F: np.ndarray
    A: np.ndarray
    column_scale: np.ndarray
    residual: np.ndarray


def joint_fit(W_b: np.ndarray, dq: np.ndarray, y: np.ndarray, beta_nominal: np.ndarray, bases, shapes, *,
              ridge: float) -> JointFit:
    """Least squares of ``y = W_b beta + F c`` (rows sample-major) with joint j's friction columns
    (`friction_columns` of ``bases[j]``, ``shapes[j]``) and a pull of ``beta`` towards ``beta_nominal`` of weight
    ``ridge`` (relative to the mean squared torque; columns scaled to unit RMS)."""
    rows, rank = W_b.shape
    F = joint_fit_columns(dq, bases, shapes)
    column_scale = np.maximum(np.linalg.norm(np.hstack([W_b, F]), axis=0) / math.sqrt(rows), 1e-9)
    A = np.vstack([np.hstack([W_b, F]) / column_scale,
                   math.sqrt(ridge * rows) * np.eye(rank + F.shape[1])[:rank]])
    target = np.concatenate([y - W_b @ beta_nominal, np.zeros(rank)])
    scaled = np.linalg.lstsq(A, target, rcond=None)[0]
    return JointFit(solution=scaled / column_scale, F=F, A=A, column_scale=column_scale,
                    residual=target[:rows] - A[:rows] @ scaled)


def choose_friction_bases(option: str, W_b: np.ndarray, dq: np.ndarray, y: np.ndarray, beta_nominal: np.ndarray,
                          shapes, *, ridge: float, select: float = 0.2) -> tuple[tuple[str, ...], dict]:
    """Each joint's friction basis for `joint_fit`, and the selection RMS per joint of each basis (Nm; empty unless
    chosen).

    ``"auto"``: every joint with a sigmoid shape fitted once with each basis on all but the last ``select`` of the
    samples; per joint the basis whose torque prediction errs less on that last part (never the validation part).
    """
    n = dq.shape[1]
    if option == "coulomb-viscous":
        return ("coulomb-viscous",) * n, {}
    missing = [j + 1 for j in range(n) if shapes[j] is None]
    if option == "sigmoid":
        if missing:
            raise IdentificationError(f"friction basis sigmoid: the nominal model has no friction sigmoid for joints "
                                      f"{missing} (use auto or coulomb-viscous)")
        return ("sigmoid",) * n, {}
    if len(missing) == n:
        return ("coulomb-viscous",) * n, {}
    cut = int(dq.shape[0] * (1.0 - select))
    rank = W_b.shape[1]
    errors = {}
    for basis in FRICTION_BASES:
        trial = tuple(basis if shapes[j] is not None else "coulomb-viscous" for j in range(n))
        fitted = joint_fit(W_b[:cut * n], dq[:cut], y[:cut * n], beta_nominal, trial, shapes, ridge=ridge)
        F = joint_fit_columns(dq[cut:], trial, shapes)
        predicted = W_b[cut * n:] @ (beta_nominal + fitted.solution[:rank]) + F @ fitted.solution[rank:]
        errors[basis] = _rms((predicted - y[cut * n:]).reshape(-1, n), axis=0).tolist()
    chosen = tuple("sigmoid" if shapes[j] is not None and errors["sigmoid"][j] < errors["coulomb-viscous"][j]
                   else "coulomb-viscous" for j in range(n))
    return chosen, errors


def joint_fit_columns(dq: np.ndarray, bases, shapes) -> np.ndarray:
    """The friction block of `joint_fit`'s regressor for samples ``dq`` (N, n): rows sample-major."""
    n = dq.shape[1]
    blocks = [friction_columns(dq[:, j], bases[j], shapes[j]) for j in range(n)]
    F = np.zeros((dq.shape[0] * n, sum(b.shape[1] for b in blocks)))
    start = 0
    for j, block in enumerate(blocks):
        F[j::n, start:start + block.shape[1]] = block
        start += block.shape[1]
    return F


@dataclass
class Identification:
    """The outcome of `identify`: the model to keep, the friction-only fit and the figures."""

    dynamics: IdentifiedDynamics
    friction_only: FrictionLaw
    table: dict[str, list[float]]
    figures: dict[str, Any] = field(default_factory=dict)


def predict(model: RobotModel, signals: Signals) -> np.ndarray:
    """Model torque ``rnea(q, dq, ddq) + tau_f(dq)`` per sample, (N, n) Nm."""
    data = model.create_data()
    out = np.array([model.inverse_dynamics(q, dq, ddq, data) for q, dq, ddq in zip(signals.q, signals.dq, signals.ddq)])
    return out + model.friction_torque(signals.dq)


def identify(recordings: list[Recording], *, validate: float = 0.3, max_samples: int = 6000,
             cutoff: float = DEFAULT_CUTOFF,
             ridge: float = 1e-6, prior: float = 1e-4, com_bound: float = 0.05, nominal: RobotModel | None = None,
             friction_basis: str = "auto", seed: int = 0) -> Identification:
    """Identify a robot's dynamics from contact-free recordings with motion.

    Parameters
    ----------
    recordings : list of Recording
        One robot, one hand state; each is split in time: the first ``1 - validate`` fits, the rest validates.
    validate : float
        Held-back fraction of every recording, in [0, 0.9] (0: no validation figures).
    max_samples : int
        Samples (over all recordings) the fit uses: each fitting part is subsampled evenly.
    cutoff : float
        Zero-phase filter cut-off, Hz (`filtered_signals`).
    ridge : float
        Weight of the pull of the base parameters towards the nominal ones (Nm^2 per unit change,
        relative to the mean squared torque).
    prior, com_bound
        `feasible_parameters`.
    nominal : RobotModel, optional
        The nominal model (default: the first recording's, with the table's friction).
    friction_basis : str
        The joint fit's friction basis, one of `FRICTION_BASIS_CHOICES` (``"sigmoid"`` needs a nominal friction
        sigmoid; ``"auto"`` falls back to Coulomb + viscous on joints without one).
    """
    started = time.process_time()
    if not recordings:
        raise IdentificationError("no recordings to identify from")
    if not 0.0 <= validate <= 0.9:
        raise IdentificationError(f"validate must be in [0, 0.9], got {validate}")
    if friction_basis not in FRICTION_BASIS_CHOICES:
        raise IdentificationError(
            f"friction basis {friction_basis!r} is not one of {', '.join(FRICTION_BASIS_CHOICES)}")
    metas = {(r.meta.robot, r.meta.urdf, r.meta.hand, float(r.meta.payload_kg)) for r in recordings}
    if len(metas) > 1:
        raise IdentificationError(f"recordings of different robots or hands: {sorted(map(str, metas))}")
    for recording in recordings:
        if recording.contact is not None and np.any(recording.contact):
            raise IdentificationError(f"recording {recording.name!r} has contact: identify needs contact-free motion")
    nominal = nominal or RobotModel.for_recording(recordings[0].meta)
    n = nominal.n_joints
    parts = [recording_parts(r, validate, cutoff=cutoff, validation_cutoff=VALIDATION_CUTOFF) for r in recordings]
    fit_all = Signals.concatenate([p[0] for p in parts])
    step = max(1, int(math.ceil(fit_all.n_samples / max_samples)))
    fit = Signals.concatenate([p[0].subsample(step) for p in parts])
    if np.max(np.abs(fit.dq)) < 0.05:
        raise IdentificationError("the recordings hardly move (|dq| < 0.05 rad/s): nothing to identify from")
    nominal_parameters = link_parameters(nominal)
    structure = base_parameters(nominal, seed=seed)
    B = structure.matrix(10 * n)
    W = regressor(nominal, fit.q, fit.dq, fit.ddq)
    W_b = W[:, structure.base]  # W[:, dependent] = W_b K for every state
    rows = W_b.shape[0]
    y = fit.tau.reshape(-1)

    # base parameters with each joint's friction basis, a weak ridge towards the nominal model
    beta_nominal = B @ nominal_parameters.reshape(-1)
    shapes = sigmoid_shapes(nominal)
    bases, basis_selection = choose_friction_bases(friction_basis, W_b, fit.dq, y, beta_nominal, shapes, ridge=ridge)
    joint = joint_fit(W_b, fit.dq, y, beta_nominal, bases, shapes, ridge=ridge)
    beta = beta_nominal + joint.solution[:structure.rank]
    errors = base_standard_errors(joint.A, rows, joint.residual, n)[:structure.rank]
    errors = errors / joint.column_scale[:structure.rank]
    condition = float(np.linalg.cond(W_b / np.maximum(np.linalg.norm(W_b, axis=0), 1e-12)))

    # feasible link parameters in the base regressor's metric
    from scipy.linalg import qr

    joint_friction = (joint.F @ joint.solution[structure.rank:]).reshape(-1, n)
    R = qr(W_b, mode="r")[0][:structure.rank]
    feasible = feasible_parameters(nominal_parameters, B, beta, R / math.sqrt(rows), com_bound=com_bound, prior=prior)
    rigid_torque = (W @ feasible.reshape(-1)).reshape(-1, n)
    gaz_start = nominal.friction
    friction, selection = fit_friction(fit.dq, fit.tau - rigid_torque, gaz_start=gaz_start)
    nominal_rigid = (W @ nominal_parameters.reshape(-1)).reshape(-1, n)
    friction_only, selection_only = fit_friction(fit.dq, fit.tau - nominal_rigid, gaz_start=gaz_start)

    last = nominal_parameters[-1]
    extra = feasible[-1] - last
    payload = {"kg": float(extra[0]), "com_m": (extra[1:4] / extra[0]).tolist() if abs(extra[0]) > 1e-3 else None}
    robot, hand = recordings[0].meta.robot, not nominal.name.split("+")[0].endswith("-nohand")
    models = {
        "nominal": nominal,
        "friction-only": nominal.with_dynamics(IdentifiedDynamics(robot, hand, nominal_parameters, friction_only)),
        "identified": nominal.with_dynamics(IdentifiedDynamics(robot, hand, feasible, friction)),
    }
    table: dict[str, list[float]] = {}
    validation_parts = [p[1] for p in parts if p[1] is not None]
    if validation_parts:
        held_back = Signals.concatenate(validation_parts)
        for name, model in models.items():
            table[name] = _rms(predict(model, held_back) - held_back.tau, axis=0).tolist()
    fit_rms = {name: _rms(predict(model, fit) - fit.tau, axis=0).tolist() for name, model in models.items()}
    base_fit = (W_b @ beta).reshape(-1, n) + joint_friction
    figures = {
        "condition_number": condition, "rank": structure.rank, "n_parameters": 10 * n,
        "fit_samples": fit.n_samples, "subsample_step": step, "cutoff_hz": cutoff,
        "validation_cutoff_hz": VALIDATION_CUTOFF, "validate": validate,
        "validation_rms_nm": table, "fit_rms_nm": fit_rms, "base_fit_rms_nm": _rms(base_fit - fit.tau, axis=0).tolist(),
        "friction_basis": list(bases), "friction_basis_option": friction_basis,
        "friction_basis_selection_rms_nm": basis_selection,
        "friction_selection_rms_nm": selection, "friction_only_selection_rms_nm": selection_only,
        "validation_samples": int(sum(p.n_samples for p in validation_parts)),
        "base_parameters": beta.tolist(), "base_standard_errors": errors.tolist(),
        "base_relative_standard_errors_pct": (100.0 * errors / np.maximum(np.abs(beta), 1e-12)).tolist(),
        "cpu_s": time.process_time() - started,
    }
    identified = IdentifiedDynamics(
        robot=robot, hand=hand, inertias=feasible, friction=friction, payload=payload,
        sources=tuple(r.name for r in recordings), validation=figures,
    )
    return Identification(dynamics=identified, friction_only=friction_only, table=table, figures=figures)

