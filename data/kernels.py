"""Compiled per-sample helpers of the rigid-body terms (numba).

The streaming step and the batch pass of every residual estimator call these same
functions, so the two agree bit for bit (a BLAS product would sum in another order).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def matrix_product(M, v, out):
    """out = M v for a square M (n, n) and v (n,), summed in index order (C^T dq: pass ``C.T``)."""
    n = v.shape[0]
    for i in range(n):
        total = 0.0
        for j in range(n):
            total += M[i, j] * v[j]
        out[i] = total


@njit(cache=True)
def gaz_friction(dq, p1, p2, p3, offset, out):
    """Gaz et al. 2019 link-side friction p1 / (1 + exp(-p2 (dq + p3))) - offset per joint, Nm (zeros for p1 = 0)."""
    for i in range(dq.shape[0]):
        out[i] = p1[i] / (1.0 + math.exp(-p2[i] * (dq[i] + p3[i]))) - offset[i]


@njit(cache=True)
def link_friction(dq, friction, viscous, out):
    """A friction law's torque from its `contactbench.data.robot.RobotModel.friction_arrays` (rows p1, p2, p3,
    offset, viscous), Nm: `gaz_friction`, then ``+ viscous dq`` when ``viscous`` (as `data.robot.sample_terms`)."""
    gaz_friction(dq, friction[0], friction[1], friction[2], friction[3], out)
    if viscous:
        for i in range(dq.shape[0]):
            out[i] = out[i] + friction[4, i] * dq[i]
