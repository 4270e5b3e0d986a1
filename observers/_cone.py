"""Compiled kernels of the friction-cone fit (numba): one small non-negative least squares per candidate point.

For a candidate with weighted wrench matrix A (n, G) (the columns are J_c^T d_i / sigma for the
cone's generators d_i), the force in the cone that best explains a weighted residual b minimises
||b - A g||^2 over g >= 0. Some optimum uses linearly independent columns only, at most
rank A <= 3 of them, and is the unconstrained least squares on those (Lawson and Hanson,
"Solving Least Squares Problems", 1974, ch. 23): the minimum over every subset of 1-3
generators whose least-squares coefficients are all non-negative (and the empty set, g = 0) is
the NNLS optimum. The subsets' inverse Gram matrices depend only on the pose, so they are
computed once per pose and a sample costs a few dot products per candidate.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from numba import njit


def subsets(generators: int) -> tuple[np.ndarray, np.ndarray]:
    """Every subset of 1-3 of ``generators`` column indices: indices (S, 3) padded with 0, sizes (S,)."""
    rows = [c for m in (1, 2, 3) for c in combinations(range(generators), m)]
    index = np.zeros((len(rows), 3), np.int64)
    for s, c in enumerate(rows):
        index[s, :len(c)] = c
    return index, np.array([len(c) for c in rows], np.int64)


@njit(cache=True)
def prepare(A, index, sizes, ridge, inverse):
    """inverse[k, s, :m, :m] = (A_S^T A_S + ridge_k I)^-1 for every candidate k and subset s of size m.

    ``ridge_k`` is ``ridge`` times the mean diagonal of candidate k's Gram matrix (a relative
    Tikhonov term: a subset of parallel generators stays finite).
    """
    K, n, G = A.shape
    gram = np.empty((G, G))
    for k in range(K):
        for i in range(G):
            for j in range(G):
                total = 0.0
                for r in range(n):
                    total += A[k, r, i] * A[k, r, j]
                gram[i, j] = total
        scale = 0.0
        for i in range(G):
            scale += gram[i, i]
        lam = ridge * scale / G + 1e-300
        for s in range(index.shape[0]):
            m = sizes[s]
            a = index[s, 0]
            if m == 1:
                inverse[k, s, 0, 0] = 1.0 / (gram[a, a] + lam)
                continue
            b = index[s, 1]
            if m == 2:
                p, q, r2 = gram[a, a] + lam, gram[a, b], gram[b, b] + lam
                det = p * r2 - q * q
                inverse[k, s, 0, 0], inverse[k, s, 0, 1] = r2 / det, -q / det
                inverse[k, s, 1, 0], inverse[k, s, 1, 1] = -q / det, p / det
                continue
            c = index[s, 2]
            m00, m01, m02 = gram[a, a] + lam, gram[a, b], gram[a, c]
            m11, m12, m22 = gram[b, b] + lam, gram[b, c], gram[c, c] + lam
            c00 = m11 * m22 - m12 * m12
            c01 = m02 * m12 - m01 * m22
            c02 = m01 * m12 - m02 * m11
            det = m00 * c00 + m01 * c01 + m02 * c02
            inverse[k, s, 0, 0], inverse[k, s, 0, 1], inverse[k, s, 0, 2] = c00 / det, c01 / det, c02 / det
            inverse[k, s, 1, 0] = c01 / det
            inverse[k, s, 1, 1] = (m00 * m22 - m02 * m02) / det
            inverse[k, s, 1, 2] = (m01 * m02 - m00 * m12) / det
            inverse[k, s, 2, 0], inverse[k, s, 2, 1] = c02 / det, inverse[k, s, 1, 2]
            inverse[k, s, 2, 2] = (m00 * m11 - m01 * m01) / det


@njit(cache=True)
def misfit(A, inverse, index, sizes, b, error, coefficients):
    """error[k] = min over g >= 0 of ||b - A_k g||^2 and coefficients[k] its g, for every candidate k."""
    K, n, G = A.shape
    bb = 0.0
    for r in range(n):
        bb += b[r] * b[r]
    c = np.empty(G)
    g = np.empty(3)
    for k in range(K):
        for i in range(G):
            total = 0.0
            for r in range(n):
                total += A[k, r, i] * b[r]
            c[i] = total
        best = bb
        for i in range(G):
            coefficients[k, i] = 0.0
        for s in range(index.shape[0]):
            m = sizes[s]
            feasible = True
            explained = 0.0
            for i in range(m):
                total = 0.0
                for j in range(m):
                    total += inverse[k, s, i, j] * c[index[s, j]]
                g[i] = total
                if total < 0.0:
                    feasible = False
                    break
                explained += total * c[index[s, i]]
            if not feasible or bb - explained >= best:
                continue
            # the error of this feasible force, evaluated directly (robust where the Gram is near singular)
            error_s = 0.0
            for r in range(n):
                total = b[r]
                for i in range(m):
                    total -= A[k, r, index[s, i]] * g[i]
                error_s += total * total
            if error_s < best:
                best = error_s
                for i in range(G):
                    coefficients[k, i] = 0.0
                for i in range(m):
                    coefficients[k, index[s, i]] = g[i]
        error[k] = best
