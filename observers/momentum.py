"""Generalized momentum observers (De Luca and Mattone 2005; Haddadin et al., T-RO 2017).

With p = M(q) dq and dM/dt = C + C^T, the link-side dynamics give

    dp/dt = tau_J - tau_f + C^T dq - g + tau_ext,

so the residual r = K (p - p(0) - integral(tau_J - tau_f + C^T dq - g + r)) obeys
dr/dt = K (tau_ext - r): each joint's r is a first-order low-pass K/(s+K) of the
external torque, with no need for ddq. r has De Luca's sign (torque applied *to*
the robot), the opposite of a Franka's ``tau_ext``.
"""

from __future__ import annotations

import numpy as np


def momentum_terms(model, q: np.ndarray, dq: np.ndarray, tau_J: np.ndarray, *, friction: bool = True):
    """Momentum p and observer input u = tau_J - tau_f + C^T dq - g per sample, shapes (N, n)."""
    data = model.create_data()
    n = q.shape[0]
    p = np.empty_like(q)
    u = np.empty_like(q)
    for k in range(n):
        M = model.mass_matrix(q[k], data)
        C = model.coriolis(q[k], dq[k], data)
        g = model.gravity(q[k], data)
        p[k] = M @ dq[k]
        u[k] = tau_J[k] + C.T @ dq[k] - g
    if friction:
        u -= model.friction_torque(dq)
    return p, u


def first_order_residual(t: np.ndarray, p: np.ndarray, u: np.ndarray, gain) -> np.ndarray:
    """Forward-Euler first-order momentum observer over a whole recording.

    r_k = K (p_k - I_k),  I_k = I_{k-1} + dt_k (u_k + r_{k-1}),  I_0 = p_0,
    so r starts at 0 whatever the initial velocity; dt_k are the recording's own steps.

    Parameters
    ----------
    t : ndarray (N,)
        Sample times, s.
    p, u : ndarray (N, n)
        From `momentum_terms`.
    gain : float or ndarray (n,)
        K in 1/s.
    """
    gain = np.broadcast_to(np.asarray(gain, dtype=np.float64), (p.shape[1],))
    dt = np.diff(t, prepend=t[0])
    r = np.zeros_like(p)
    integral = p[0].copy()
    for k in range(1, p.shape[0]):
        integral = integral + dt[k] * (u[k] + r[k - 1])
        r[k] = gain * (p[k] - integral)
    return r
