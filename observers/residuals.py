"""Residual estimators: external joint torque from q, dq, tau_J and the robot model.

**Sign convention (the only one in contactbench).** Every estimate here has the
sign of the robot's own ``tau_ext`` (Franka): it moves *with* tau_J, about tau_J
minus the model torque. That is minus De Luca's residual r (the torque applied
*to* the robot, which `Recording.truth.tau_ext` holds), so a push that the
simulator records as truth ``+x`` is estimated as about ``-x``.

Each estimator is a small numerical filter in the filterpy mould. Its ``__init__``
holds hyper-parameters only (scikit-learn style, `contactbench.data.params.Params`);
the robot arrives with `reset` (the Pinocchio split: an immutable `RobotModel`, a
per-run workspace), which starts it on a recording's first sample (an arm already
moving is fine: integrals start at p(0)). `update` advances it with the recording's
actual time steps, and its state stays inspectable (``residual`` after every step,
plus filter-specific diagnostics). `run` is the batch path: like filterpy's
``batch_filter``, which takes the per-step matrices, it takes the recording's
rigid-body terms (`contactbench.data.robot.DynamicsTerms`, computed once and shared
when not given) and calls the same step code, so streaming and batch agree exactly.
The steps receive each sample's terms as an argument: streaming computes them with
Pinocchio, `run` reads them from the shared array; there is no hidden mode.

Equations: docs/observers.md §2 (De Luca and Mattone 2005;
Haddadin, De Luca and Albu-Schaeffer, T-RO 2017; Garofalo et al., ICRA 2019;
Hu and Xiong, TIE 2018).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from functools import lru_cache
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from contactbench.data.params import BOOLEAN, Params, one_of, per_joint, positive

if TYPE_CHECKING:
    from contactbench.data.robot import DynamicsTerms


class ResidualEstimator(Params, ABC):
    """Base class: hyper-parameters in ``__init__``; per-run state over an immutable robot model.

    Parameters
    ----------
    friction : bool
        Subtract the model's link-side friction tau_f(dq) from tau_J.

    Attributes
    ----------
    model : contactbench.data.robot.RobotModel
        The (nominal) model of the current run, set by `reset`.
    residual : ndarray
        The latest estimate (Franka sign, Nm).
    """

    #: Number of output channels: None = one per joint, 1 for scalar observers.
    channels: ClassVar[int | None] = None
    _constraints = {"friction": BOOLEAN}

    def __init__(self, *, friction: bool = True):
        self.friction = friction

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_data", None)  # a Pinocchio workspace is rebuilt, not pickled
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "model" in state:
            self._data = self.model.create_data()

    def n_channels(self, model) -> int:
        """Output channels on a model (its joints, or 1 for a scalar observer)."""
        return self.channels or model.n_joints

    # shared model terms (this is the hot path)
    def _sample_terms(self, q: np.ndarray, dq: np.ndarray) -> SampleTerms:
        """M(q), C(q, dq)^T dq, g(q) and tau_f(dq) at one sample, computed with Pinocchio.

        The same calls as `contactbench.data.robot.dynamics_terms`, whose rows `run` passes
        instead, so batch equals streaming bit for bit.
        """
        from contactbench.data.robot import sample_terms

        return sample_terms(self.model, q, dq, self._data)

    def _terms(self, dq: np.ndarray, tau_J: np.ndarray, terms: SampleTerms) -> tuple[np.ndarray, np.ndarray]:
        """Momentum p = M dq and observer input u = tau_J - tau_f + C^T dq - g, from a sample's ``terms``."""
        from contactbench.data.kernels import matrix_product

        M, ctdq, g, tau_f = terms
        u = tau_J + ctdq - g
        if self.friction:
            u = u - tau_f
        p = np.empty(len(ctdq))
        matrix_product(M, np.ascontiguousarray(dq, dtype=np.float64), p)
        return p, u

    def reset(self, model, t: float, q: np.ndarray, dq: np.ndarray, tau_J: np.ndarray,
              terms: SampleTerms | None = None) -> np.ndarray:
        """Start a run on ``model`` at a recording's first sample; the residual starts at zero.

        ``terms`` are the sample's (M, C^T dq, g, tau_f), computed here when not given.
        """
        self.check_params()  # the declared constraints; gain/bandwidth shapes are checked where they are used
        self.model = model
        self._data = model.create_data()
        self.t = t
        self.residual = np.zeros(self.n_channels(model))
        self._reset(q, dq, tau_J, self._sample_terms(q, dq) if terms is None else terms)
        return self.residual

    def update(self, t: float, q: np.ndarray, dq: np.ndarray, tau_J: np.ndarray,
               terms: SampleTerms | None = None) -> np.ndarray:
        """Advance to time ``t`` (s); returns the estimate (Franka sign, Nm).

        ``terms`` are the sample's (M, C^T dq, g, tau_f), computed here when not given.
        """
        dt = self._advance(t)
        self.residual = self._update(dt, q, dq, tau_J, self._sample_terms(q, dq) if terms is None else terms)
        return self.residual

    def _advance(self, t: float) -> float:
        """Move the clock to ``t`` (s); the step dt (s), checked to be positive."""
        dt = t - self.t
        if not dt > 0:
            raise ValueError(f"time must increase: {self.t} s then {t} s")
        self.t = t
        return dt

    def run(self, model, recording, terms: DynamicsTerms | None = None) -> np.ndarray:
        """Estimates over a whole recording on ``model``, shape (N, channels); equals streaming.

        Parameters
        ----------
        model : contactbench.data.robot.RobotModel
            The robot model of the run.
        recording : contactbench.data.recording.Recording
            The samples (t in s, q in rad, dq in rad/s, tau_J in Nm).
        terms : contactbench.data.robot.DynamicsTerms, optional
            The recording's rigid-body terms on ``model``; by default
            `contactbench.data.robot.dynamics_terms`: one Pinocchio pass per (recording, model),
            shared by every estimator and detector in the process.
        """
        terms = _recording_terms(model, recording, terms)
        out = np.empty((recording.n_samples, self.n_channels(model)))
        out[0] = self.reset(model, recording.t[0], recording.q[0], recording.dq[0], recording.tau_J[0], terms.row(0))
        for k in range(1, recording.n_samples):
            out[k] = self.update(recording.t[k], recording.q[k], recording.dq[k], recording.tau_J[k], terms.row(k))
        return out

    def _start_compiled_run(self, model, recording, terms: DynamicsTerms | None) -> tuple[Any, np.ndarray, np.ndarray]:
        """For a compiled `run`: the recording's rigid-body terms (shared ones when ``terms`` is None),
        its time (s, checked to increase) and the output array, row 0 filled by `reset` on those terms."""
        t = np.ascontiguousarray(recording.t, dtype=np.float64)
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"recording {recording.name!r}: time must increase")
        terms = _recording_terms(model, recording, terms)
        out = np.empty((recording.n_samples, self.n_channels(model)))
        out[0] = self.reset(model, t[0], recording.q[0], recording.dq[0], recording.tau_J[0], terms.row(0))
        return terms, t, out

    def _finish_compiled_run(self, t: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Leave the streaming state at the recording's last sample, as `update` would."""
        self.t = float(t[-1])
        self.residual = out[-1].copy()
        return out

    @abstractmethod
    def _reset(self, q, dq, tau_J, terms: SampleTerms) -> None:
        """Initialise the filter state; ``terms`` = the sample's (M, C^T dq, g, tau_f)."""

    @abstractmethod
    def _update(self, dt, q, dq, tau_J, terms: SampleTerms) -> np.ndarray:
        """One step of ``dt`` s on the sample's ``terms``; return the estimate in the Franka sign."""


#: One sample's rigid-body terms: M(q) (n, n), C(q, dq)^T dq, g(q) and tau_f(dq) (n,), Nm and kg m^2.
SampleTerms = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _recording_terms(model, recording, terms):
    """``terms`` checked to cover the recording, or the shared ones (`data.robot.dynamics_terms`)."""
    from contactbench.data.robot import dynamics_terms

    if terms is None:
        return dynamics_terms(model, recording.q, recording.dq)
    if len(terms.M) != recording.n_samples:
        raise ValueError(f"recording {recording.name!r}: {recording.n_samples} samples but terms for {len(terms.M)}")
    return terms


class MomentumObserver(ResidualEstimator):
    """First-order generalized momentum observer, r = K/(s + K) tau_ext per joint.

    Parameters
    ----------
    gain : float or sequence
        K in 1/s, per joint or one for all (typical 10-100; docs/observers.md §2.1).
    discretization : {"euler", "exact"}
        ``"euler"``: r_k = K (p_k - I_k), I_k = I_{k-1} + dt (u_k + r_{k-1}), I_0 = p_0.
        ``"exact"``: the zero-order-hold filter r_k = g r_{k-1} + (1 - g)((p_k - p_{k-1})/dt - u_k),
        g = exp(-K dt), exact for any step (Euler needs K dt < 1 to stay monotone).
    """

    _constraints = {"gain": positive(high=1e4, sequence=True), "discretization": one_of("euler", "exact")}

    def __init__(self, *, gain: Any = 25.0, discretization: str = "euler", friction: bool = True):
        self.gain = gain
        self.discretization = discretization
        self.friction = friction

    def _reset(self, q, dq, tau_J, terms) -> None:
        from contactbench.data.errors import DetectorError

        if self.discretization not in ("euler", "exact"):
            raise DetectorError(f"discretization must be 'euler' or 'exact', got {self.discretization!r}")
        self._gain = per_joint(self.gain, self.model.n_joints, "gain")
        p, _ = self._terms(dq, tau_J, terms)
        # one state array for the compiled step (observers.kernels); its rows stay readable here
        self._state = np.zeros((5, self.model.n_joints))
        self._state[0] = p  # Euler: I_0 = p_0, so r_0 = 0 at any initial velocity
        self._state[1] = p
        self._use_friction = bool(self.friction)
        self._exact = self.discretization == "exact"
        code = np.zeros(self.model.n_joints)
        code[0] = int(self._use_friction) + 2 * int(self._exact) + 4 * int(self.model.friction_viscous is not None)
        self._settings = np.vstack([self._gain, code])  # observers.kernels.momentum_stream_step's layout

    @property
    def integral(self) -> np.ndarray:
        """I_k of the Euler form (N m s)."""
        return self._state[0]

    @property
    def p_previous(self) -> np.ndarray:
        """Momentum p = M dq of the latest sample (N m s)."""
        return self._state[1]

    @property
    def r(self) -> np.ndarray:
        """Latest residual in De Luca's sign (the torque applied to the robot), Nm."""
        return self._state[2]

    def update(self, t: float, q: np.ndarray, dq: np.ndarray, tau_J: np.ndarray,
               terms: SampleTerms | None = None) -> np.ndarray:
        """Advance to time ``t`` (s); returns the estimate (Franka sign, Nm).

        Without ``terms``, the hot path of streaming: three Pinocchio calls and one compiled
        step that forms C^T dq and the friction torque itself from the law's arrays
        (`contactbench.data.robot.RobotModel.friction_arrays`; the same operations as
        `contactbench.data.robot.sample_terms`).
        """
        if terms is not None:
            return super().update(t, q, dq, tau_J, terms)
        dt = self._advance(t)
        crba, coriolis, gravity, stream_step = _momentum_kernels()
        out = np.empty(len(self._gain))
        model, data = self.model.model, self._data
        stream_step(crba(model, data, q), coriolis(model, data, q, dq), gravity(model, data, q), dq, tau_J,
                    self.model.friction_arrays, self._settings, dt, self._state, out)
        self.residual = out
        return out

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        from contactbench.observers.kernels import momentum_step

        M, ctdq, g, tau_f = terms
        out = np.empty(len(self._gain))
        momentum_step(M, ctdq, g, tau_f, np.ascontiguousarray(dq, dtype=np.float64), tau_J, self._use_friction, dt,
                      self._gain, self._exact, self._state, out)
        return out

    def run(self, model, recording, terms: DynamicsTerms | None = None) -> np.ndarray:
        """Estimates over a whole recording, one compiled pass over its rigid-body ``terms`` (the shared
        ones by default, as in `ResidualEstimator.run`); equals streaming."""
        from contactbench.observers.kernels import momentum_run

        terms, t, out = self._start_compiled_run(model, recording, terms)
        momentum_run(terms.M, terms.ctdq, terms.g, terms.friction, np.ascontiguousarray(recording.dq, dtype=np.float64),
                     np.ascontiguousarray(recording.tau_J, dtype=np.float64), t, self._use_friction, self._gain,
                     self._exact, self._state, out)
        return self._finish_compiled_run(t, out)


@lru_cache(maxsize=1)
def _momentum_kernels():
    """Pinocchio's crba, Coriolis matrix and gravity, and the compiled momentum steps (imported once)."""
    import pinocchio as pin

    from contactbench.observers.kernels import momentum_stream_step

    return pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity, momentum_stream_step


class SecondOrderMomentumObserver(ResidualEstimator):
    """Second-order (PI) momentum observer: r = (2 zeta w s + w^2) / (s^2 + 2 zeta w s + w^2) tau_ext.

    With s = p - p_0 - integral(u + r) the momentum error, r = K1 s + K2 integral(s),
    K1 = 2 zeta w, K2 = w^2: steeper noise roll-off than the first-order observer.

    Parameters
    ----------
    bandwidth : float
        w in rad/s.
    damping : float
        zeta.
    """

    _constraints = {"bandwidth": positive(high=1e4, sequence=True), "damping": positive(high=100.0)}

    def __init__(self, *, bandwidth: Any = 25.0, damping: float = 1.0, friction: bool = True):
        self.bandwidth = bandwidth
        self.damping = damping
        self.friction = friction

    #: `observers.kernels.observer_run`'s code for this observer.
    _kind = 0

    def _reset(self, q, dq, tau_J, terms) -> None:
        w = per_joint(self.bandwidth, self.model.n_joints, "bandwidth")
        zeta = float(self.damping)
        self.k1, self.k2 = 2.0 * zeta * w, w**2
        self._gains = np.vstack([self.k1, self.k2])
        p, _ = self._terms(dq, tau_J, terms)
        self._state = np.zeros((3, len(p)))  # rows: integral, error integral, r (observers.kernels layout)
        self._state[0] = p

    @property
    def integral(self) -> np.ndarray:
        """p_0 + integral of (u + r) (N m s)."""
        return self._state[0]

    @property
    def error_integral(self) -> np.ndarray:
        """Integral of the momentum error s (N m s^2)."""
        return self._state[1]

    @property
    def r(self) -> np.ndarray:
        """Latest residual in De Luca's sign, Nm."""
        return self._state[2]

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        from contactbench.observers.kernels import second_order_step

        p, u = self._terms(dq, tau_J, terms)
        out = np.empty(len(p))
        second_order_step(p, u, dt, self.k1, self.k2, self._state, out)
        return out

    def run(self, model, recording, terms: DynamicsTerms | None = None) -> np.ndarray:
        """Estimates over a whole recording, one compiled pass over its rigid-body ``terms`` (the shared
        ones by default, as in `ResidualEstimator.run`); equals streaming."""
        return _compiled_run(self, model, recording, terms)


class KalmanObserver(ResidualEstimator):
    """Kalman filter on x = [p; tau_d] with a random-walk disturbance (Hu and Xiong 2018).

    dp/dt = u + tau_d, d tau_d/dt = w; the measurement is p = M(q) dq. With a fixed
    gain this is the first-order momentum observer; Q/R set its bandwidth. The filter is
    filterpy's ``KalmanFilter`` predict and update (Joseph form) with F = [[I, dt I], [0, I]],
    B = [dt I; 0], H = [I 0] and diagonal Q, R, P_0: n independent 2-state filters, one
    compiled step (`observers.kernels.kalman_step`) that streaming and `run` share.

    Parameters
    ----------
    q_momentum : float
        Process noise density of p, (N m s)^2 / s.
    q_disturbance : float
        Random-walk density of tau_d, Nm^2 / s (larger: faster, noisier).
    r_momentum : float
        Measurement variance of p, (N m s)^2.

    Attributes
    ----------
    x : ndarray, shape (2n,)
        The state [p_hat (N m s); tau_d (Nm, De Luca's sign)] after the latest step (filterpy's ``x``).
    P : ndarray, shape (2n, 2n)
        Its covariance (filterpy's ``P``).
    """

    _constraints = {"q_momentum": positive(high=1e8), "q_disturbance": positive(high=1e8),
                    "r_momentum": positive(high=1e8)}

    def __init__(self, *, q_momentum: float = 1e-3, q_disturbance: float = 300.0, r_momentum: float = 1e-4,
                 friction: bool = True):
        self.q_momentum = q_momentum
        self.q_disturbance = q_disturbance
        self.r_momentum = r_momentum
        self.friction = friction

    def _reset(self, q, dq, tau_J, terms) -> None:
        n = self.model.n_joints
        p, _ = self._terms(dq, tau_J, terms)
        self._x = np.vstack([p, np.zeros(n)])  # rows p_hat, tau_d (observers.kernels layout)
        self._P = np.zeros((n, 2, 2))  # per joint [[P_pp, P_pd], [P_dp, P_dd]]
        self._P[:, 0, 0] = self.r_momentum
        self._P[:, 1, 1] = 1e-6

    @property
    def x(self) -> np.ndarray:
        """[p_hat; tau_d] of the latest step, shape (2n,): N m s, then Nm in De Luca's sign."""
        return self._x.reshape(-1).copy()

    @property
    def P(self) -> np.ndarray:
        """The state covariance, shape (2n, 2n), in the layout of `x`."""
        n = self._x.shape[1]
        full = np.zeros((2 * n, 2 * n))
        for a in range(2):
            for b in range(2):
                full[a * n:(a + 1) * n, b * n:(b + 1) * n] = np.diag(self._P[:, a, b])
        return full

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        from contactbench.observers.kernels import kalman_step

        p, u = self._terms(dq, tau_J, terms)
        out = np.empty(len(p))
        kalman_step(p, np.ascontiguousarray(u, dtype=np.float64), dt, float(self.q_momentum),
                    float(self.q_disturbance), float(self.r_momentum), self._x, self._P, out)
        return out

    def run(self, model, recording, terms: DynamicsTerms | None = None) -> np.ndarray:
        """Estimates over a whole recording, one compiled pass (`observers.kernels.kalman_run`) over its
        rigid-body ``terms`` (the shared ones by default, as in `ResidualEstimator.run`); equals streaming."""
        from contactbench.observers.kernels import kalman_run

        terms, t, out = self._start_compiled_run(model, recording, terms)
        u = recording.tau_J + terms.ctdq - terms.g
        if self.friction:
            u = u - terms.friction
        kalman_run(terms.M, np.ascontiguousarray(recording.dq, dtype=np.float64),
                   np.ascontiguousarray(u, dtype=np.float64), t, float(self.q_momentum),
                   float(self.q_disturbance), float(self.r_momentum), self._x, self._P, out)
        return self._finish_compiled_run(t, out)


class SlidingModeObserver(ResidualEstimator):
    """Super-twisting sliding-mode momentum observer (Garofalo et al., ICRA 2019).

    With e = p_hat - p and sign(e) smoothed as tanh(50 e) (mikhel1984/ext_observer):

        dp_hat/dt = u + sigma - T2 e - T1 |e|^(1/2) sign(e)
        dsigma/dt = -S1 sign(e) - S2 e,       sigma -> tau_ext

    Parameters
    ----------
    s1, s2 : float
        Gains of the disturbance estimate; T1 = 2 sqrt(S1), T2 = 2 sqrt(S2). S1 bounds
        how fast sigma can move (Nm/s): a touch rises by ~10 Nm within ~0.1 s, so S1
        must exceed ~100 (ext_observer's test values, S1 = 15-20, are for slow toys).
    smoothing : float
        Slope of the tanh that replaces sign(), 1/(N m s).
    """

    _constraints = {"s1": positive(high=1e6), "s2": positive(high=1e6), "smoothing": positive(high=1e6)}

    def __init__(self, *, s1: float = 200.0, s2: float = 50.0, smoothing: float = 10.0, friction: bool = True):
        self.s1 = s1
        self.s2 = s2
        self.smoothing = smoothing
        self.friction = friction

    _kind = 1

    def _reset(self, q, dq, tau_J, terms) -> None:
        self.t1, self.t2 = 2.0 * math.sqrt(self.s1), 2.0 * math.sqrt(self.s2)
        self._gains = np.array([[self.t1, self.t2, float(self.s1), float(self.s2), float(self.smoothing)]])
        p, _ = self._terms(dq, tau_J, terms)
        self._state = np.zeros((2, len(p)))  # rows: p_hat, sigma (observers.kernels layout)
        self._state[0] = p

    @property
    def p_hat(self) -> np.ndarray:
        """Estimated momentum (N m s)."""
        return self._state[0]

    @property
    def sigma(self) -> np.ndarray:
        """Disturbance estimate in De Luca's sign, Nm."""
        return self._state[1]

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        from contactbench.observers.kernels import sliding_mode_step

        p, u = self._terms(dq, tau_J, terms)
        out = np.empty(len(p))
        sliding_mode_step(p, u, dt, self._gains[0], self._state, out)
        return out

    def run(self, model, recording, terms: DynamicsTerms | None = None) -> np.ndarray:
        """Estimates over a whole recording, one compiled pass over its rigid-body ``terms`` (the shared
        ones by default, as in `ResidualEstimator.run`); equals streaming."""
        return _compiled_run(self, model, recording, terms)


class EnergyObserver(ResidualEstimator):
    """Scalar energy observer: sigma -> dq^T tau_ext, with d sigma/dt = k (dq^T tau_ext - sigma).

    sigma = k (T - T_0 - integral(dq^T (tau_J - tau_f - g) + sigma)), T = dq^T M dq / 2.
    Cheap, but **blind at rest and whenever dq is orthogonal to tau_ext**: a push on
    a robot that holds still is invisible until the arm yields (docs/observers.md §2.3).

    Parameters
    ----------
    gain : float
        k in 1/s.
    """

    channels = 1

    _constraints = {"gain": positive(high=1e4)}

    def __init__(self, *, gain: float = 25.0, friction: bool = True):
        self.gain = gain
        self.friction = friction

    _kind = 2

    def _energy_terms(self, dq, tau_J, terms) -> tuple[float, float]:
        from contactbench.observers.kernels import energy_terms

        M, _, g, tau_f = terms
        return energy_terms(M, g, tau_f, np.asarray(dq, dtype=np.float64), np.asarray(tau_J, dtype=np.float64),
                            bool(self.friction))

    def _reset(self, q, dq, tau_J, terms) -> None:
        kinetic, _ = self._energy_terms(dq, tau_J, terms)
        self._gains = np.array([[float(self.gain)]])
        self._state = np.array([[kinetic, 0.0]])  # integral, sigma (observers.kernels layout)

    @property
    def integral(self) -> float:
        """T_0 + integral of (power + sigma), J."""
        return float(self._state[0, 0])

    @property
    def sigma(self) -> float:
        """Estimate of dq^T tau_ext (De Luca's sign), W."""
        return float(self._state[0, 1])

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        from contactbench.observers.kernels import energy_step

        kinetic, power = self._energy_terms(dq, tau_J, terms)
        out = np.empty(1)
        energy_step(kinetic, power, dt, self._gains[0, 0], self._state[0], out)
        return out

    def run(self, model, recording, terms: DynamicsTerms | None = None) -> np.ndarray:
        """Estimates over a whole recording, one compiled pass over its rigid-body ``terms`` (the shared
        ones by default, as in `ResidualEstimator.run`); equals streaming."""
        return _compiled_run(self, model, recording, terms)


def _compiled_run(estimator, model, recording, terms) -> np.ndarray:
    """`observers.kernels.observer_run` for the second-order momentum, sliding-mode and energy observers."""
    from contactbench.observers.kernels import observer_run

    terms, t, out = estimator._start_compiled_run(model, recording, terms)
    observer_run(estimator._kind, terms.M, terms.ctdq, terms.g, terms.friction,
                 np.ascontiguousarray(recording.dq, dtype=np.float64),
                 np.ascontiguousarray(recording.tau_J, dtype=np.float64), t, bool(estimator.friction),
                 estimator._gains, estimator._state, out)
    return estimator._finish_compiled_run(t, out)


class DirectResidual(ResidualEstimator):
    """Quasi-static residual tau_J - g(q) - tau_f(dq): no observer lag, no dynamics.

    The simplest model baseline (libfranka examples/force_control.cpp does this);
    it already has the Franka sign, and ignores M ddq + C dq, so it errs in motion.
    """

    def _reset(self, q, dq, tau_J, terms) -> None:
        self.residual = self._update(1.0, q, dq, tau_J, terms)  # instantaneous: valid from the first sample

    def _update(self, dt, q, dq, tau_J, terms) -> np.ndarray:
        _, _, g, tau_f = terms
        estimate = tau_J - g
        if self.friction:
            estimate = estimate - tau_f
        return estimate
