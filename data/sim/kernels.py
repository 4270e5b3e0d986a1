"""Compiled per-step arithmetic of the simulator's 1 kHz plant loop (numba).

`contactbench.data.sim.plant.simulate` keeps its Pinocchio calls (nominal gravity and
inverse dynamics, the drive's forward dynamics, the touched body's Jacobian) in Python
and hands everything between them to these kernels, which read and write one state
array (rows `STATE_ROWS`), the recording's per-step inputs (`SERIES`) and its per-step
outputs (`OUTPUTS`). They repeat the operations of the plain numpy loop in its order,
one element at a time and without fused multiply-adds; the two small matrix products
whose BLAS summation order a plain loop does not repeat (a touch's contact points
rotated into the world frame, a grab's point velocity) stay numpy's, in the caller. So
the recordings are bit for bit those of the numpy loop where numpy's float64 exp is the
C library's and its (n, 3) matrix times vector sums in index order, as on an AVX2 x86-64
(checked on an AMD EPYC); where numpy runs its own AVX-512 exp they may differ in the
last bit (tests/test_simulate.py checks the loop against its numpy formulation).
`first_order_lowpass` colours the plant's model error before the loop.
"""

from __future__ import annotations

from numba import njit

from contactbench.data.kernels import link_friction

#: Rows of the state array: the true q and dq, the measured q_m and dq_m of the current step, the user
#: torque (tau_J_d), the motor torque, the external torque of the touches, the Franka-like filtered
#: tau_ext, then the constant rows: impedance stiffness and damping, rotor inertia, the plant's
#: friction law (`contactbench.data.robot.FRICTION_ROWS`) and two scratch rows.
STATE_ROWS = ("q", "dq", "q_m", "dq_m", "tau_user", "tau_motor", "ext", "tau_ext", "stiffness", "damping",
              "rotor", "p1", "p2", "p3", "offset", "viscous", "tau_in", "friction")
(Q, DQ, QM, DQM, TAU_USER, TAU_MOTOR, EXT, TAU_EXT, KP, KD, ROTOR, P1, P2, P3, OFFSET, VISCOUS,
 TAU_IN, FRICTION) = range(len(STATE_ROWS))
#: Per-step inputs, (len(SERIES), N, n): sensor noise, the desired trajectory, the unmeasured model
#: error, the torque sensor's noise and offset walk.
SERIES = ("q_noise", "dq_noise", "q_d", "dq_d", "ddq_d", "model_error", "tau_noise", "tau_offset")
Q_NOISE, DQ_NOISE, Q_D, DQ_D, DDQ_D, MODEL_ERROR, TAU_NOISE, TAU_OFFSET = range(len(SERIES))
#: Per-step outputs, (len(OUTPUTS), N, n): the measured q, dq and tau_J, the user torque, the filtered
#: tau_ext and the true external torque (De Luca sign).
OUTPUTS = ("q", "dq", "tau_J", "tau_J_d", "tau_ext", "true_ext")
OUT_Q, OUT_DQ, OUT_TAU_J, OUT_TAU_J_D, OUT_TAU_EXT, OUT_TRUE_EXT = range(len(OUTPUTS))


@njit(cache=True)
def sense(k, state, series):
    """The measured q_m = q + noise and dq_m = dq + noise of step ``k`` (rad, rad/s)."""
    for i in range(state.shape[1]):
        state[QM, i] = state[Q, i] + series[Q_NOISE, k, i]
        state[DQM, i] = state[DQ, i] + series[DQ_NOISE, k, i]


@njit(cache=True)
def command(k, state, series, g, feed_forward, moving, viscous):
    """Step ``k``'s torques before the forward dynamics, Nm.

    The user law Kp (q_d - q_m) + Kd (dq_d - dq_m) (+ the nominal inverse dynamics
    ``feed_forward`` less gravity ``g`` when ``moving``) into the tau_user row, plus ``g``
    into tau_motor (Franka adds its nominal gravity), and the drive's input tau_motor +
    model error - friction(dq) + the touches' torque into tau_in; the friction law is the
    observers' `contactbench.data.kernels.link_friction` of the plant's rows p1 .. viscous.
    """
    link_friction(state[DQ], state[P1:VISCOUS + 1], viscous, state[FRICTION])
    for i in range(state.shape[1]):
        tau_user = state[KP, i] * (series[Q_D, k, i] - state[QM, i]) + state[KD, i] * (
            series[DQ_D, k, i] - state[DQM, i])
        if moving:
            tau_user = tau_user + (feed_forward[i] - g[i])
        tau_motor = tau_user + g[i]
        state[TAU_USER, i] = tau_user
        state[TAU_MOTOR, i] = tau_motor
        state[TAU_IN, i] = tau_motor + series[MODEL_ERROR, k, i] - state[FRICTION, i] + state[EXT, i]


@njit(cache=True)
def advance(k, state, series, outputs, ddq, model_torque, dt, alpha):
    """Record step ``k`` and integrate it; then sense step k + 1 when there is one.

    tau_J = tau_motor - rotor ddq reaches the link and its sensor (plus noise and offset
    walk); the Franka-like tau_ext low-passes tau_J minus the nominal ``model_torque`` by
    ``alpha`` per step; semi-implicit Euler over ``dt`` s; the touches' torque row is cleared.
    """
    n = state.shape[1]
    for i in range(n):
        tau_J = state[TAU_MOTOR, i] - state[ROTOR, i] * ddq[i]
        measured = tau_J + series[TAU_NOISE, k, i] + series[TAU_OFFSET, k, i]
        state[TAU_EXT, i] = state[TAU_EXT, i] + alpha * (measured - model_torque[i] - state[TAU_EXT, i])
        outputs[OUT_Q, k, i] = state[QM, i]
        outputs[OUT_DQ, k, i] = state[DQM, i]
        outputs[OUT_TAU_J, k, i] = measured
        outputs[OUT_TAU_J_D, k, i] = state[TAU_USER, i]
        outputs[OUT_TAU_EXT, k, i] = state[TAU_EXT, i]
        outputs[OUT_TRUE_EXT, k, i] = state[EXT, i]
        state[DQ, i] = state[DQ, i] + ddq[i] * dt
        state[Q, i] = state[Q, i] + state[DQ, i] * dt
        state[EXT, i] = 0.0
    if k + 1 < series.shape[1]:
        sense(k + 1, state, series)


@njit(cache=True)
def point_jacobians(rotated, translation, J, positions, jacobians):
    """World positions (k, 3) and linear Jacobians (k, 3, n) of points on one body.

    ``rotated`` holds the body-frame points rotated into the world frame (points R^T),
    ``translation`` the body's origin and ``J`` its (6, n) Jacobian in world-aligned axes at
    that origin (Pinocchio's LOCAL_WORLD_ALIGNED): v_point = v + omega x r = v - [r]x omega.
    """
    for a in range(rotated.shape[0]):
        for b in range(3):
            positions[a, b] = rotated[a, b] + translation[b]
        r0 = positions[a, 0] - translation[0]
        r1 = positions[a, 1] - translation[1]
        r2 = positions[a, 2] - translation[2]
        for j in range(J.shape[1]):
            jacobians[a, 0, j] = J[0, j] - (r1 * J[5, j] - r2 * J[4, j])
            jacobians[a, 1, j] = J[1, j] - (r2 * J[3, j] - r0 * J[5, j])
            jacobians[a, 2, j] = J[2, j] - (r0 * J[4, j] - r1 * J[3, j])


@njit(cache=True)
def _add_transposed_product(jacobian, force, out):
    """out = jacobian^T force for one point's (3, n) Jacobian, summed over the three axes in order."""
    for j in range(jacobian.shape[1]):
        total = 0.0
        for b in range(3):
            total += jacobian[b, j] * force[b]
        out[j] = total


@njit(cache=True)
def push_load(magnitude, direction, jacobians, state, force, scratch):
    """A tap's or push's force ``magnitude`` ``direction`` (N) at its point: J^T f into the touches' torque row.

    ``force`` (3,) accumulates the net force (N); ``scratch`` is a (2, n) work array.
    """
    f = scratch[0, :3]
    for b in range(3):
        f[b] = magnitude * direction[b]
    torque = scratch[1]
    _add_transposed_product(jacobians[0], f, torque)
    for j in range(state.shape[1]):
        state[EXT, j] = state[EXT, j] + torque[j]
    for b in range(3):
        force[b] += f[b]


@njit(cache=True)
def grab_load(magnitude, axes, params, positions, jacobians, velocity, state, force, scratch):
    """A grab's forces at its three points: the squeeze, the twist couple and the holding hand's net pull.

    ``axes`` rows: the pull's direction, the squeeze axis (to the human), the twist's tangent,
    the hand's anchor (m); ``params``: level (N), twist (N m), site radius (m), net pull (N),
    hand load (N), stiffness (N/m), damping (N s/m). The squeeze (``magnitude`` along the
    squeeze axis) presses the near point in and the far point back, the couple
    grip twist / (2 radius) acts on both tangentially, and the net force grip (pull
    direction - hand load z - stiffness (x - anchor) - damping ``velocity``) at the anchor,
    with grip = magnitude / level. J^T f goes into the touches' torque row, the net force into ``force``.
    ``scratch`` is a (7, n) work array.
    """
    level, twist, radius, pull, hand_load, stiffness, damping = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6])
    grip = magnitude / level
    couple_level = grip * twist / (2.0 * radius)
    near, far, net = scratch[0, :3], scratch[1, :3], scratch[2, :3]
    up = (0.0, 0.0, 1.0)
    for b in range(3):
        squeeze = magnitude * axes[1, b]
        couple = couple_level * axes[2, b]
        near[b] = couple - squeeze
        far[b] = squeeze - couple
        net[b] = grip * (pull * axes[0, b] - hand_load * up[b] - stiffness * (positions[2, b] - axes[3, b])
                         - damping * velocity[b])
    t0, t1, t2 = scratch[3], scratch[4], scratch[5]
    _add_transposed_product(jacobians[0], near, t0)
    _add_transposed_product(jacobians[1], far, t1)
    _add_transposed_product(jacobians[2], net, t2)
    for j in range(state.shape[1]):
        state[EXT, j] = state[EXT, j] + (t0[j] + t1[j] + t2[j])
    for b in range(3):
        force[b] += net[b]


@njit(cache=True)
def first_order_lowpass(x, gain, pole, out):
    """y[k] = gain x[k] + pole y[k - 1] from rest along axis 0 of ``x`` (N, n), into ``out``.

    The operations of scipy.signal.lfilter([gain], [1, -pole], x, axis=0) (transposed direct
    form II: y = z + b0 x, then z = b1 x - a1 y with b1 = 0, a1 = -pole), so the result is its
    bit for bit, without importing scipy.signal in every simulating process.
    """
    b1, a1 = 0.0, -pole
    for i in range(x.shape[1]):
        z = 0.0
        for k in range(x.shape[0]):
            y = z + gain * x[k, i]
            z = x[k, i] * b1 - y * a1
            out[k, i] = y
