"""Compiled steps of the observers (numba): the first-order and second-order momentum, Kalman, sliding-mode
and energy observers, streaming and batch, and the decision rules' scores.

`momentum_step` is one step from a sample's rigid-body terms; `momentum_stream_step`
first forms C^T dq and the friction torque from Pinocchio's Coriolis matrix with the
helpers `contactbench.data.robot.dynamics_terms` uses, and `momentum_run` steps over a
whole recording's precomputed terms. Every path performs the same floating-point
operations in the same order, so a stream and a batch run agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from contactbench.data.kernels import link_friction, matrix_product

#: Rows of the observer's state array: the integral I, the previous momentum p, the residual r
#: (De Luca sign), then two scratch rows (C^T dq and tau_f of the current sample).
INTEGRAL, PREVIOUS, RESIDUAL, CTDQ, FRICTION = range(5)


@njit(cache=True)
def momentum_step(M, ctdq, g, tau_f, dq, tau_J, use_friction, dt, gain, exact, state, out):
    """One step: p = M dq, u = tau_J + C^T dq - g (- tau_f), then Euler or zero-order-hold update; out = -r."""
    n = dq.shape[0]
    for i in range(n):
        p = 0.0
        for j in range(n):
            p += M[i, j] * dq[j]
        u = tau_J[i] + ctdq[i] - g[i]
        if use_friction:
            u = u - tau_f[i]
        if exact:
            decay = math.exp(-gain[i] * dt)
            r = decay * state[RESIDUAL, i] + (1.0 - decay) * ((p - state[PREVIOUS, i]) / dt - u)
        else:
            state[INTEGRAL, i] = state[INTEGRAL, i] + dt * (u + state[RESIDUAL, i])
            r = gain[i] * (p - state[INTEGRAL, i])
        state[PREVIOUS, i] = p
        state[RESIDUAL, i] = r
        out[i] = -r


@njit(cache=True)
def momentum_stream_step(M, C, g, dq, tau_J, friction, settings, dt, state, out):
    """`momentum_step` from Pinocchio's M, C (Coriolis matrix) and g and the friction law's arrays.

    ``friction``: `contactbench.data.robot.RobotModel.friction_arrays` (any law: rows p1, p2, p3,
    offset, viscous). ``settings`` rows (one array, so a streaming call passes few arguments):
    the gain K, then in row 1 a code: 1 (subtract friction) + 2 (exact) + 4 (a viscous term).
    """
    matrix_product(C.T, dq, state[CTDQ])
    code = int(settings[1, 0])
    link_friction(dq, friction, (code & 4) != 0, state[FRICTION])
    momentum_step(M, state[CTDQ], g, state[FRICTION], dq, tau_J, (code & 1) != 0, dt, settings[0], (code & 2) != 0,
                  state, out)


@njit(cache=True)
def momentum_run(M, ctdq, g, tau_f, dq, tau_J, t, use_friction, gain, exact, state, out):
    """`momentum_step` over samples 1..N-1 of a recording's terms (state started on sample 0)."""
    for k in range(1, dq.shape[0]):
        momentum_step(M[k], ctdq[k], g[k], tau_f[k], dq[k], tau_J[k], use_friction, t[k] - t[k - 1], gain, exact,
                      state, out[k])


@njit(cache=True)
def observer_input(M, ctdq, g, tau_f, dq, tau_J, use_friction, p, u):
    """p = M dq and u = tau_J + C^T dq - g (- tau_f), in the order of `ResidualEstimator._terms`."""
    matrix_product(M, dq, p)
    for i in range(dq.shape[0]):
        u[i] = tau_J[i] + ctdq[i] - g[i]
        if use_friction:
            u[i] = u[i] - tau_f[i]


@njit(cache=True)
def second_order_step(p, u, dt, k1, k2, state, out):
    """`SecondOrderMomentumObserver`: state rows I (integral of u + r), integral of the error, r; out = -r."""
    for i in range(p.shape[0]):
        state[0, i] = state[0, i] + dt * (u[i] + state[2, i])
        error = p[i] - state[0, i]
        state[1, i] = state[1, i] + dt * error
        state[2, i] = k1[i] * error + k2[i] * state[1, i]
        out[i] = -state[2, i]


@njit(cache=True)
def sliding_mode_step(p, u, dt, gains, state, out):
    """`SlidingModeObserver`: ``gains`` = (T1, T2, S1, S2, smoothing), state rows p_hat, sigma; out = -sigma."""
    t1, t2, s1, s2, smoothing = gains[0], gains[1], gains[2], gains[3], gains[4]
    for i in range(p.shape[0]):
        error = state[0, i] - p[i]
        sign = math.tanh(smoothing * error)
        state[0, i] = state[0, i] + dt * (u[i] + state[1, i] - t2 * error - t1 * math.sqrt(abs(error)) * sign)
        state[1, i] = state[1, i] + dt * (-s1 * sign - s2 * error)
        out[i] = -state[1, i]


@njit(cache=True)
def energy_terms(M, g, tau_f, dq, tau_J, use_friction):
    """(kinetic energy dq^T M dq / 2, power dq^T (tau_J - g (- tau_f))) of one sample, summed in index order."""
    n = dq.shape[0]
    kinetic, power = 0.0, 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += M[i, j] * dq[j]
        kinetic += dq[i] * row
        torque = tau_J[i] - g[i]
        if use_friction:
            torque = torque - tau_f[i]
        power += dq[i] * torque
    return 0.5 * kinetic, power


@njit(cache=True)
def energy_step(kinetic, power, dt, gain, state, out):
    """`EnergyObserver`: state = (integral, sigma); out[0] = -sigma."""
    state[0] = state[0] + dt * (power + state[1])
    state[1] = gain * (kinetic - state[0])
    out[0] = -state[1]


@njit(cache=True)
def observer_run(kind, M, ctdq, g, tau_f, dq, tau_J, t, use_friction, gains, state, out):
    """A second-order momentum (kind 0), sliding-mode (1) or energy (2) observer over samples 1..N-1 of a
    recording's terms, the state started on sample 0: the streaming steps above, sample after sample."""
    n = dq.shape[1]
    p, u = np.empty(n), np.empty(n)
    for k in range(1, dq.shape[0]):
        dt = t[k] - t[k - 1]
        if kind == 2:
            kinetic, power = energy_terms(M[k], g[k], tau_f[k], dq[k], tau_J[k], use_friction)
            energy_step(kinetic, power, dt, gains[0, 0], state[0], out[k])
            continue
        observer_input(M[k], ctdq[k], g[k], tau_f[k], dq[k], tau_J[k], use_friction, p, u)
        if kind == 0:
            second_order_step(p, u, dt, gains[0], gains[1], state, out[k])
        else:
            sliding_mode_step(p, u, dt, gains[0], state, out[k])


@njit(cache=True)
def kalman_step(p, u, dt, q_momentum, q_disturbance, r_momentum, x, P, out):
    """`KalmanObserver`, one step of ``dt`` s: filterpy's predict and update (Joseph form), per joint.

    F = [[I, dt I], [0, I]], B = [dt I; 0], H = [I 0] and Q, R, P_0 diagonal couple each joint's
    momentum only with its own disturbance, so the 2n-state filter is n independent 2-state
    filters: the products of filterpy's 2n x 2n matrices reduce to these scalar ones (the other
    terms are exact zeros). ``p`` is the measured momentum M dq (N m s), ``u`` the input
    tau_J + C^T dq - g (- tau_f) (Nm); ``x`` (2, n) holds [p_hat; tau_d] and ``P`` (n, 2, 2) the
    covariance blocks, both updated in place; out = -tau_d (Franka sign).
    """
    for i in range(p.shape[0]):
        # predict: x = F x + B u, P = F P F^T + Q
        x[0, i] = (x[0, i] + dt * x[1, i]) + dt * u[i]
        p11, p12, p21, p22 = P[i, 0, 0], P[i, 0, 1], P[i, 1, 0], P[i, 1, 1]
        a11, a12 = p11 + dt * p21, p12 + dt * p22  # F P
        p11 = (a11 + a12 * dt) + q_momentum * dt
        p12 = a12
        p21 = p21 + p22 * dt
        p22 = p22 + q_disturbance * dt
        # update with z = p: K = P H^T / (H P H^T + R), Joseph form for P
        y = p[i] - x[0, i]
        s = p11 + r_momentum
        k1, k2 = p11 * (1.0 / s), p21 * (1.0 / s)
        x[0, i] = x[0, i] + k1 * y
        x[1, i] = x[1, i] + k2 * y
        b11, b12 = (1.0 - k1) * p11, (1.0 - k1) * p12  # (I - K H) P
        b21, b22 = -k2 * p11 + p21, -k2 * p12 + p22
        P[i, 0, 0] = b11 * (1.0 - k1) + r_momentum * k1 * k1
        P[i, 0, 1] = b11 * -k2 + b12 + r_momentum * k1 * k2
        P[i, 1, 0] = b21 * (1.0 - k1) + r_momentum * k2 * k1
        P[i, 1, 1] = b21 * -k2 + b22 + r_momentum * k2 * k2
        out[i] = -x[1, i]


@njit(cache=True)
def kalman_run(M, dq, u, t, q_momentum, q_disturbance, r_momentum, x, P, out):
    """`kalman_step` over samples 1..N-1 of a recording (the state started on sample 0; row 0 of ``out``
    is left as given), the measurement p = M dq formed as streaming forms it
    (`contactbench.data.kernels.matrix_product`)."""
    p = np.empty(dq.shape[1])
    for k in range(1, dq.shape[0]):
        matrix_product(M[k], dq[k], p)
        kalman_step(p, u[k], t[k] - t[k - 1], q_momentum, q_disturbance, r_momentum, x, P, out[k])


@njit(cache=True)
def band_scores(residual, thresholds, alpha, track, out):
    """`thresholds.BandRule.step` over consecutive samples: the score on r minus a tracker that
    follows r (gain ``alpha``) only while the score stays <= 1; ``track`` carries on in place."""
    for k in range(residual.shape[0]):
        score = 0.0
        for i in range(residual.shape[1]):
            score = max(score, abs(residual[k, i] - track[i]) / thresholds[i])
        out[k] = score
        if score <= 1.0:
            for i in range(residual.shape[1]):
                track[i] = track[i] + alpha * (residual[k, i] - track[i])


@njit(cache=True)
def cusum_scores(x, drift, level, up, down, out):
    """`thresholds.CusumRule.step` over consecutive samples of x = r / sigma; ``up``/``down`` carry on in place."""
    for k in range(x.shape[0]):
        largest = 0.0
        for i in range(x.shape[1]):
            up[i] = min(max(0.0, up[i] + x[k, i] - drift), 2 * level)
            down[i] = min(max(0.0, down[i] - x[k, i] - drift), 2 * level)
            largest = max(largest, up[i], down[i])
        out[k] = largest / level


@njit(cache=True)
def envelope_scores(residual, dq, decay, knots, levels, thresholds, rest_scale, envelope_scale, held, out):
    """`thresholds.EnvelopeRule.step` over consecutive samples: the held speed (as `held_speed`), the envelope
    e_j at it (piecewise linear through ``knots``/``levels``, constant outside), and the score
    max_j |r_j| / max(rest_scale theta_j, envelope_scale e_j); ``held[0]`` carries on in place."""
    h = held[0]
    last = knots.shape[0] - 1
    for k in range(residual.shape[0]):
        speed = 0.0
        for i in range(dq.shape[1]):
            speed = max(speed, abs(dq[k, i]))
        h = max(speed, decay * h)
        segment = 0
        while segment < last - 1 and h >= knots[segment + 1]:
            segment += 1
        if h <= knots[0]:
            weight = 0.0
        elif h >= knots[last]:
            segment, weight = last - 1, 1.0
        else:
            weight = (h - knots[segment]) / (knots[segment + 1] - knots[segment])
        score = 0.0
        for j in range(residual.shape[1]):
            envelope = levels[segment, j] + weight * (levels[segment + 1, j] - levels[segment, j])
            score = max(score, abs(residual[k, j]) / max(rest_scale * thresholds[j], envelope_scale * envelope))
        out[k] = score
    held[0] = h


@njit(cache=True)
def held_speed(dq, decay, held, out):
    """`thresholds.EnvelopeRule`'s motion measure over consecutive samples: the fastest joint's speed
    max_j |dq_j| (rad/s), held at its peak and decaying by ``decay`` a sample; ``held[0]`` carries on in place."""
    h = held[0]
    for k in range(dq.shape[0]):
        speed = 0.0
        for i in range(dq.shape[1]):
            speed = max(speed, abs(dq[k, i]))
        h = max(speed, decay * h)
        out[k] = h
    held[0] = h


@njit(cache=True)
def hysteresis_step(active, run, score, release, dwell):
    """`thresholds.Hysteresis`'s state machine, one score: contact starts after ``dwell`` scores above 1
    in a row and ends at a score below ``release``; returns the new (active, run)."""
    if active:
        return score >= release, 0
    run = run + 1 if score > 1.0 else 0
    return run >= dwell, run


@njit(cache=True)
def hysteresis_steps(scores, release, dwell, active, run, out):
    """`hysteresis_step` over consecutive scores, out[k] = contact; returns the state (active, run)."""
    for k in range(scores.shape[0]):
        active, run = hysteresis_step(active, run, scores[k], release, dwell)
        out[k] = active
    return active, run


@njit(cache=True)
def running_noise(residuals, decay, state):
    """Exponentially weighted count, mean and scatter of residual samples, one sample after another.

    ``state`` rows (3, n): the weight sum N, the mean m and the scatter S per channel; each sample
    x updates N = decay N + 1, m += (x - m) / N and S = decay S + (x - m_old)(x - m_new) (West,
    "Updating mean and variance estimates", CACM 1979, with decaying weights), so S / N is the
    weighted variance. A stream (one row per call) and a batch (a block per call) agree bit for bit.
    """
    for k in range(residuals.shape[0]):
        for i in range(residuals.shape[1]):
            x = residuals[k, i]
            count = decay * state[0, i] + 1.0
            old = state[1, i]
            new = old + (x - old) / count
            state[2, i] = decay * state[2, i] + (x - old) * (x - new)
            state[0, i], state[1, i] = count, new
