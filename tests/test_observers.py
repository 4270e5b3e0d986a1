"""Model-based residual estimators and decision rules, against known truth."""

import functools
import math

import numpy as np
import pytest

from contactbench.data.robot import ModelError, RobotModel
from contactbench.data.robots import PANDA
from contactbench.data.sim import DatasetSpec, SimulationConfig, Touch, simulate, simulate_job, touch_sites
from contactbench.observers.detector import ObserverDetector
from contactbench.observers.residuals import (
    DirectResidual,
    EnergyObserver,
    KalmanObserver,
    MomentumObserver,
    SecondOrderMomentumObserver,
    SlidingModeObserver,
)
from contactbench.observers.thresholds import CusumRule, Hysteresis, KSigma, VelocityRule

NOMINAL = RobotModel.for_robot("panda")
ESTIMATORS = {
    "momentum": MomentumObserver, "momentum2": SecondOrderMomentumObserver, "kalman": KalmanObserver,
    "sliding-mode": SlidingModeObserver, "energy": EnergyObserver, "direct": DirectResidual,
}


def step_recording(fs=1000.0, level=10.0, start=0.5):
    """A push that rises in 1 ms (a step) on an ideal plant (perfect model, no noise)."""
    site = touch_sites(PANDA, (7,))[3]
    touch = Touch(start, "P", site, "left", {"ramp": 1e-3, "hold": 1.0, "level": level, "tremor_freq": 10.0,
                                              "tremor_amp": 0.0, "phase": 0.0, "drift": 0.0, "tangent": 0.0})
    from contactbench.data.sim import Scenario

    scenario = Scenario("step", "1", np.array(PANDA.poses["1"]), duration=start + 1.2, touches=[touch])
    config = SimulationConfig.ideal(fs_record=fs)
    return simulate(scenario, PANDA, NOMINAL, NOMINAL, config, np.random.default_rng(0))


@pytest.mark.parametrize("discretization", ["euler", "exact"])
@pytest.mark.parametrize("fs", [1000.0, 200.0])
def test_first_order_observer_is_k_over_s_plus_k(discretization, fs):
    """Perfect model, no noise: delay to threshold theta of a step A is ln(A / (A - theta)) / K, within a sample."""
    rec = step_recording(fs=fs)
    gain = 25.0
    estimate = MomentumObserver(gain=gain, discretization=discretization).run(NOMINAL, rec)
    truth = -rec.truth.tau_ext  # estimates carry the Franka sign
    true_onset = 0.5 + 1e-3  # the step is complete 1 ms after the touch starts (1 kHz plant)
    settled = int(np.searchsorted(rec.t, 0.9))
    joint = int(np.argmax(np.abs(truth[settled])))
    amplitude = truth[settled, joint]
    # Euler bends the curve at K dt = 0.125; beyond 0.5 A the pairing of tau_J_k with p_k - p_{k-1}
    # (one sample of the controller's reaction) shifts the crossing by about 1.4 ms
    fractions = (0.3, 0.5) if discretization == "exact" else (0.5,)
    for fraction in fractions:
        crossed = int(np.argmax(np.abs(estimate[:, joint]) >= fraction * abs(amplitude)))
        delay = rec.t[crossed] - true_onset
        expected = math.log(1.0 / (1.0 - fraction)) / gain
        assert abs(delay - expected) <= 1.0 / fs + 1e-9, (fraction, delay, expected)
    np.testing.assert_allclose(estimate[settled], truth[settled], atol=1e-3 * np.abs(truth[settled]).max())


@pytest.mark.parametrize("name", [n for n in ESTIMATORS if n != "energy"])
def test_every_joint_estimator_settles_on_a_step(name):
    rec = step_recording(fs=1000.0)
    estimator = ESTIMATORS[name]()
    estimate = estimator.run(NOMINAL, rec)
    truth = -rec.truth.tau_ext
    settled = int(np.searchsorted(rec.t, 1.3))
    np.testing.assert_allclose(estimate[settled], truth[settled], atol=0.01 * np.abs(truth[settled]).max())
    # inspectable state after the run
    assert estimator.residual.shape == (7,) and np.array_equal(estimator.residual, estimate[-1])


def test_starts_correctly_when_already_moving():
    """Integrals start at p(0): no start-up transient on an arm in mid-motion."""
    spec = DatasetSpec(
        moving_recordings_per_gesture=0, poses=("2",), recordings_per_gesture=0, config=SimulationConfig.ideal()
    )
    rec = simulate_job(spec, spec.jobs()[0])
    moving = int(np.argmax(np.abs(rec.dq).max(axis=1) > 0.5))
    part = rec.slice(moving, moving + 400)
    for cls in (MomentumObserver, SecondOrderMomentumObserver, SlidingModeObserver, KalmanObserver):
        estimate = cls().run(NOMINAL, part)
        assert np.abs(estimate).max() < 0.5, cls.__name__
    naive = np.abs(NOMINAL.momentum(part.q[0], part.dq[0])).max()
    assert naive > 0.3  # a zero-initialised integral would have started this far off


def test_tracks_the_true_external_torque_with_default_errors():
    spec = DatasetSpec(moving_recordings_per_gesture=0, poses=("1",), recordings_per_gesture=1)
    job = next(j for j in spec.jobs() if j["name"] == "pose1-P-01")
    rec = simulate_job(spec, job)
    detector = ObserverDetector(bias_window=0.3).fit([rec])
    residual = detector.process(rec).diagnostics["residual"]
    contact = rec.contact == 1
    truth = -rec.truth.tau_ext
    error = np.sqrt(np.mean((residual[contact] - truth[contact]) ** 2, axis=0))
    size = np.sqrt(np.mean(truth[contact] ** 2, axis=0))
    strong = size > 1.0
    assert strong.any() and np.all(error[strong] < 0.35 * size[strong]), (error, size)


def test_sign_moves_with_the_robot_tau_ext(real_trials):
    rec = real_trials["a4"]
    for name in ("momentum", "direct", "sliding-mode"):
        estimate = ESTIMATORS[name]().run(NOMINAL, rec)
        for joint in range(4):
            x = estimate[:, joint] - estimate[:100, joint].mean()
            y = rec.tau_ext[:, joint] - rec.tau_ext[:100, joint].mean()
            assert np.corrcoef(x, y)[0, 1] > 0.85, (name, joint)


def test_energy_observer_is_blind_at_rest():
    rec = step_recording(fs=1000.0)
    energy = EnergyObserver().run(NOMINAL, rec)[:, 0]
    momentum = MomentumObserver().run(NOMINAL, rec)
    hold = slice(int(0.9 * 1000), int(1.4 * 1000))  # long after the step: the stiff arm holds still
    assert np.abs(momentum[hold]).max() > 2.0
    assert np.abs(energy[hold]).max() < 0.05 * np.abs(momentum[hold]).max()


def test_direct_residual_lags_under_a_stiff_controller():
    """tau_J only carries a push once the pushed link has moved the joint spring: the quasi-static residual lags."""
    rec = step_recording(fs=1000.0)
    direct = DirectResidual().run(NOMINAL, rec)
    momentum = MomentumObserver(gain=100.0).run(NOMINAL, rec)
    truth = -rec.truth.tau_ext
    joint = int(np.argmax(np.abs(truth[900])))
    early = int(np.searchsorted(rec.t, 0.511))  # 10 ms into the step
    assert abs(momentum[early, joint]) > abs(direct[early, joint])
    np.testing.assert_allclose(direct[900], truth[900], atol=0.02 * np.abs(truth[900]).max())


def test_rules():
    quiet = [np.random.default_rng(0).normal(0, 0.1, (2000, 3))]
    speeds = [np.zeros((2000, 3))]
    rule = KSigma(k=5.0, floor=0.0).fit(quiet, speeds)
    np.testing.assert_allclose(rule.thresholds_, 0.5, rtol=0.05)
    rule.reset(0.005)
    assert rule.step(np.array([0.0, 0.6, 0.0]), np.zeros(3)) > 1.0
    rule.scale = 2.0
    assert rule.step(np.array([0.0, 0.6, 0.0]), np.zeros(3)) < 1.0

    rng = np.random.default_rng(1)
    v = np.abs(rng.normal(0, 0.5, (4000, 1)))
    r = rng.normal(0, 0.05, (4000, 1)) * (1 + 10 * v)
    velocity = VelocityRule(k=4.0, floor=0.0).fit([r], [v])
    velocity.reset(0.005)
    assert velocity.slope_[0] > 0.1
    assert velocity.step(np.array([0.5]), np.array([0.0])) > velocity.step(np.array([0.5]), np.array([1.0]))

    cusum = CusumRule(drift=1.0, level=5.0).fit(quiet, speeds)
    cusum.reset(0.005)
    scores = [cusum.step(np.array([0.0, 0.0, 0.3]), np.zeros(3)) for _ in range(5)]  # 3 sigma a step
    assert scores[0] < 1.0 and scores[-1] > 1.0  # accumulates: 2, 4, 6 ... over h = 5


def test_hysteresis_and_dwell():
    h = Hysteresis(release=0.5, dwell=2)
    out = [h.step(s) for s in (1.5, 0.2, 1.5, 1.5, 0.8, 0.6, 0.4, 1.2)]
    assert out == [False, False, False, True, True, True, False, False]


def test_hysteresis_step_and_run_are_one_state_machine():
    """Sample by sample, in pieces, or at once: the same decisions and the same state after them."""
    scores = np.random.default_rng(3).uniform(0.0, 1.6, 2000)
    scores[::97] = np.nan  # a missing score neither starts nor holds contact
    whole = Hysteresis(release=0.7, dwell=3)
    at_once = whole.run(scores)
    single = Hysteresis(release=0.7, dwell=3)
    one_by_one = np.array([single.step(s) for s in scores])
    pieces = Hysteresis(release=0.7, dwell=3)
    pieced = np.concatenate([pieces.run(part) for part in np.array_split(scores, 7)])
    np.testing.assert_array_equal(one_by_one, at_once)
    np.testing.assert_array_equal(pieced, at_once)
    assert (single.active, single.streak) == (pieces.active, pieces.streak) == (whole.active, whole.streak)
    assert 0.05 < at_once.mean() < 0.95  # both states occur


def test_dynamics_terms_are_shared_across_processes_through_the_cache(real_trials):
    """A fresh process reads the stored terms (equal to a new pass); a damaged file is recomputed."""
    from contactbench.data import robot as robot_module
    from contactbench.data.robot import dynamics_terms

    rec = real_trials["a4"].slice(0, 300)
    first = dynamics_terms(NOMINAL, rec.q, rec.dq)
    robot_module._TERMS.clear()  # what another worker process starts with
    again = dynamics_terms(NOMINAL, rec.q, rec.dq)
    assert again is not first
    for name in ("M", "ctdq", "g", "friction"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    [stored] = [p for p in robot_module._terms_path(next(iter(robot_module._TERMS))).parent.glob("*.npz")
                if p.name.startswith(NOMINAL.key[:20]) and next(iter(robot_module._TERMS))[1] in p.name]
    stored.write_bytes(b"damaged")
    robot_module._TERMS.clear()
    np.testing.assert_array_equal(dynamics_terms(NOMINAL, rec.q, rec.dq).M, first.M)


def test_momentum_observer_state_stays_inspectable_after_each_step(real_trials):
    rec = real_trials["a4"].slice(0, 50)
    observer = MomentumObserver(gain=30.0)
    observer.reset(NOMINAL, rec.t[0], rec.q[0], rec.dq[0], rec.tau_J[0])
    for k in range(1, 50):
        residual = observer.update(rec.t[k], rec.q[k], rec.dq[k], rec.tau_J[k])
    np.testing.assert_array_equal(residual, -observer.r)
    np.testing.assert_allclose(observer.r, 30.0 * (observer.p_previous - observer.integral), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(observer.p_previous, NOMINAL.mass_matrix(rec.q[49]) @ rec.dq[49], rtol=1e-12, atol=1e-12)


def test_one_dynamics_pass_per_recording_and_model(real_trials):
    """Every estimator run on a recording and model shares one set of rigid-body terms; batch still equals streaming."""
    from contactbench.data.robot import dynamics_terms

    rec = real_trials["b6"].slice(0, 400)
    first = dynamics_terms(NOMINAL, rec.q, rec.dq)
    assert dynamics_terms(NOMINAL, rec.q, rec.dq) is first
    other = RobotModel.for_robot("panda", hand=False)
    assert other.key != NOMINAL.key and dynamics_terms(other, rec.q, rec.dq) is not first
    exact = functools.partial(MomentumObserver, discretization="exact")
    for cls in (MomentumObserver, exact, KalmanObserver, SecondOrderMomentumObserver, SlidingModeObserver,
                EnergyObserver, DirectResidual):
        estimator = cls()
        streamed = [estimator.reset(NOMINAL, rec.t[0], rec.q[0], rec.dq[0], rec.tau_J[0])]
        streamed += [estimator.update(rec.t[k], rec.q[k], rec.dq[k], rec.tau_J[k]) for k in range(1, rec.n_samples)]
        batch = cls()
        np.testing.assert_array_equal(batch.run(NOMINAL, rec), np.array(streamed))
        if cls is KalmanObserver:  # and the filter ends in the state streaming leaves
            np.testing.assert_array_equal(batch.x, estimator.x)
            np.testing.assert_array_equal(batch.P, estimator.P)


def test_kalman_observer_is_filterpys_filter(real_trials):
    """The compiled Kalman step is filterpy's `KalmanFilter` on x = [p; tau_d] (docs/observers.md §2.5), the
    2n x 2n products reduced to n 2-state filters: equal up to BLAS rounding, state and covariance too."""
    from filterpy.kalman import KalmanFilter

    from contactbench.data.robot import dynamics_terms

    rec = real_trials["d3"].slice(0, 400)
    observer = KalmanObserver()
    got = observer.run(NOMINAL, rec)
    terms = dynamics_terms(NOMINAL, rec.q, rec.dq)
    p = np.einsum("kij,kj->ki", terms.M, rec.dq)
    u = rec.tau_J + terms.ctdq - terms.g - terms.friction
    n, eye = 7, np.eye(7)
    kf = KalmanFilter(dim_x=2 * n, dim_z=n, dim_u=n)
    kf.x = np.concatenate([p[0], np.zeros(n)])
    kf.P = np.diag(np.r_[np.full(n, 1e-4), np.full(n, 1e-6)])
    kf.H = np.hstack([eye, np.zeros((n, n))])
    kf.R = eye * 1e-4
    expected = np.zeros_like(got)
    for k in range(1, rec.n_samples):
        dt = rec.t[k] - rec.t[k - 1]
        F = np.eye(2 * n)
        F[:n, n:] = eye * dt
        Q = np.diag(np.r_[np.full(n, 1e-3 * dt), np.full(n, 300.0 * dt)])
        kf.predict(u=u[k], B=np.vstack([eye * dt, np.zeros((n, n))]), F=F, Q=Q)
        kf.update(p[k])
        expected[k] = -kf.x[n:]
    assert np.abs(expected).max() > 1.0  # a real signal, not zeros on both sides
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(observer.x, kf.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(observer.P, kf.P, rtol=1e-12, atol=1e-15)


def _textbook_run(name, rec):
    """The second-order momentum, sliding-mode and energy observers as numpy equations (§2.2-2.4), per sample."""
    from contactbench.data.robot import dynamics_terms

    terms = dynamics_terms(NOMINAL, rec.q, rec.dq)
    p = np.einsum("kij,kj->ki", terms.M, rec.dq)
    u = rec.tau_J + terms.ctdq - terms.g - terms.friction
    out = np.zeros((rec.n_samples, 1 if name == "energy" else 7))
    if name == "momentum2":
        k1, k2 = 2.0 * 25.0, 25.0**2
        integral, error_integral, r = p[0].copy(), np.zeros(7), np.zeros(7)
    elif name == "sliding-mode":
        t1, t2, s1, s2, smoothing = 2.0 * math.sqrt(200.0), 2.0 * math.sqrt(50.0), 200.0, 50.0, 10.0
        p_hat, sigma = p[0].copy(), np.zeros(7)
    else:
        kinetic = 0.5 * np.einsum("ki,ki->k", rec.dq, p)
        power = np.einsum("ki,ki->k", rec.dq, rec.tau_J - terms.g - terms.friction)
        integral, sigma = kinetic[0], 0.0
    for k in range(1, rec.n_samples):
        dt = rec.t[k] - rec.t[k - 1]
        if name == "momentum2":
            integral = integral + dt * (u[k] + r)
            error = p[k] - integral
            error_integral = error_integral + dt * error
            r = k1 * error + k2 * error_integral
            out[k] = -r
        elif name == "sliding-mode":
            error = p_hat - p[k]
            sign = np.tanh(smoothing * error)
            p_hat = p_hat + dt * (u[k] + sigma - t2 * error - t1 * np.sqrt(np.abs(error)) * sign)
            sigma = sigma + dt * (-s1 * sign - s2 * error)
            out[k] = -sigma
        else:
            integral += dt * (power[k] + sigma)
            sigma = 25.0 * (kinetic[k] - integral)
            out[k] = -sigma
    return out


@pytest.mark.parametrize("name", ["momentum2", "sliding-mode", "energy"])
def test_compiled_observers_equal_their_equations(name, real_trials):
    """The compiled runs (observers.kernels.observer_run) are the observers' equations: equal to a numpy
    loop of them up to summation order (1e-9 of the signal), on a real trial and a simulated push."""
    for rec in (real_trials["b6"].slice(0, 600), step_recording(fs=200.0)):
        expected = _textbook_run(name, rec)
        got = ESTIMATORS[name]().run(NOMINAL, rec)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * max(1.0, np.abs(expected).max()))


def test_batch_takes_the_rigid_body_terms_as_an_argument(real_trials):
    """`run(model, recording, terms)` uses the terms it is given (as filterpy's batch_filter takes its matrices):
    the shared ones give the default run bit for bit, other terms give another answer, and the step code
    (`ResidualEstimator.run`, `update(..., terms)`) equals the compiled pass; no estimator class holds run state."""
    from dataclasses import replace

    from contactbench.data.robot import dynamics_terms
    from contactbench.observers.residuals import ResidualEstimator

    rec = real_trials["c2"].slice(0, 300)
    terms = dynamics_terms(NOMINAL, rec.q, rec.dq)
    heavier = replace(terms, g=terms.g * 1.1)
    for cls in (MomentumObserver, SecondOrderMomentumObserver, KalmanObserver, SlidingModeObserver, EnergyObserver,
                DirectResidual):
        default = cls().run(NOMINAL, rec)
        np.testing.assert_array_equal(cls().run(NOMINAL, rec, terms), default)
        np.testing.assert_array_equal(ResidualEstimator.run(cls(), NOMINAL, rec, terms), default)
        assert not np.array_equal(cls().run(NOMINAL, rec, heavier), default)
        stepped = cls()
        rows = [stepped.reset(NOMINAL, rec.t[0], rec.q[0], rec.dq[0], rec.tau_J[0], heavier.row(0)).copy()]
        rows += [stepped.update(rec.t[k], rec.q[k], rec.dq[k], rec.tau_J[k], heavier.row(k)).copy()
                 for k in range(1, rec.n_samples)]
        np.testing.assert_array_equal(np.array(rows), cls().run(NOMINAL, rec, heavier))
        assert not {"_precomputed", "_cursor"} & (set(vars(cls)) | set(vars(ResidualEstimator)))
    with pytest.raises(ValueError, match="300 samples but terms for 299"):
        MomentumObserver().run(NOMINAL, rec, replace(terms, M=terms.M[1:]))


class _ViscousOnly:
    """A friction law written as one class: tau_f = b dq (Nm), by its kernel arrays."""

    def __init__(self, b):
        self.b = np.asarray(b, dtype=np.float64)

    def __call__(self, dq):
        return self.b * dq

    def scaled(self, factors):
        return _ViscousOnly(self.b * factors)

    def digest(self):
        return b"viscous-only" + self.b.tobytes()

    def kernel_arrays(self):
        zeros = np.zeros_like(self.b)
        return np.vstack([zeros, zeros, zeros, zeros, self.b])


def test_a_friction_law_is_one_class_the_compiled_kernels_take_by_its_arrays(real_trials):
    """A law with `kernel_arrays` reaches the shared terms, the compiled streaming step and the batch run."""
    rec = real_trials["b8"].slice(0, 200)
    law = _ViscousOnly(np.linspace(0.5, 2.0, 7))
    model = RobotModel(NOMINAL.model, friction=law, name="panda-viscous", urdf=NOMINAL.urdf)
    assert model.key != NOMINAL.key
    from contactbench.data.robot import dynamics_terms

    np.testing.assert_allclose(dynamics_terms(model, rec.q, rec.dq).friction, law(rec.dq), rtol=1e-12, atol=1e-15)
    batch = MomentumObserver().run(model, rec)
    stream = MomentumObserver()
    out = [stream.reset(model, rec.t[0], rec.q[0], rec.dq[0], rec.tau_J[0]).copy()]
    out += [stream.update(rec.t[k], rec.q[k], rec.dq[k], rec.tau_J[k]).copy() for k in range(1, rec.n_samples)]
    np.testing.assert_array_equal(np.array(out), batch)
    assert not np.array_equal(batch, MomentumObserver().run(NOMINAL.without_friction(), rec))
    np.testing.assert_array_equal(MomentumObserver(friction=False).run(model, rec),
                                  MomentumObserver().run(NOMINAL.without_friction(), rec))

    class Wrong(_ViscousOnly):
        def kernel_arrays(self):
            return super().kernel_arrays()[:4]

    broken = RobotModel(NOMINAL.model, friction=Wrong(np.ones(7)), name="broken", urdf=NOMINAL.urdf)
    with pytest.raises(ModelError, match=r"Wrong.kernel_arrays\(\): shape \(4, 7\), expected \(5, 7\)"):
        MomentumObserver().run(broken, rec)
