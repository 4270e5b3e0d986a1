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


@njit(cache=True)
def pyramid_fit(MT, gram_inverse, edges, faces, single, pair, b, error, force, total, starts, best, best_index):
    """The cone fit of every candidate for a pyramid of G edges in cyclic order, and the running sums.

    The least-squares force f = (M^T M)^-1 M^T b of a candidate (M = J_c^T / sigma, (n, 3)) is the
    cone optimum when it lies inside the pyramid (every inward face normal has f . h >= 0); otherwise
    the optimum lies on the pyramid's boundary, on one face (edges i, i + 1) or one edge, whose
    small least squares are tried (the same optimum as `misfit` over every subset, at a fraction
    of the work). The error is ||b||^2 - u . f with u = M^T b (exact for least squares).

    Parameters
    ----------
    MT : (K, 3, n) M^T per candidate; gram_inverse : (K, 3, 3) (M^T M + ridge)^-1
    edges : (K, 3, G) unit edges; faces : (K, G, 3) inward normals of the faces (edge i, i + 1)
    single : (K, G) 1 / (d_i^T M^T M d_i + ridge); pair : (K, G, 3) the inverse of face i's 2 x 2 Gram
        (entries 00, 01, 11)
    b : (n,) weighted residual; error : (K,) out; force : (K, 3) out, N (the frame of ``edges``)
    total : (K,) running sums, updated; starts : (B,) first candidate of each body
    best, best_index : (B,) out: each body's least running sum and its candidate
    """
    K, _, n = MT.shape
    G = edges.shape[2]
    bb = 0.0
    for r in range(n):
        bb += b[r] * b[r]
    u = np.empty(3)
    f = np.empty(3)
    c = np.empty(G)
    for k in range(K):
        for i in range(3):
            total_i = 0.0
            for r in range(n):
                total_i += MT[k, i, r] * b[r]
            u[i] = total_i
        for i in range(3):
            f[i] = gram_inverse[k, i, 0] * u[0] + gram_inverse[k, i, 1] * u[1] + gram_inverse[k, i, 2] * u[2]
        inside = True
        for i in range(G):
            if faces[k, i, 0] * f[0] + faces[k, i, 1] * f[1] + faces[k, i, 2] * f[2] < 0.0:
                inside = False
                break
        if inside:
            e = bb - (u[0] * f[0] + u[1] * f[1] + u[2] * f[2])
            force[k, 0], force[k, 1], force[k, 2] = f[0], f[1], f[2]
        else:
            e = bb
            force[k, 0], force[k, 1], force[k, 2] = 0.0, 0.0, 0.0
            for i in range(G):
                c[i] = edges[k, 0, i] * u[0] + edges[k, 1, i] * u[1] + edges[k, 2, i] * u[2]
            for i in range(G):
                if c[i] > 0.0:
                    g = c[i] * single[k, i]
                    if bb - c[i] * g < e:
                        e = bb - c[i] * g
                        for a in range(3):
                            force[k, a] = g * edges[k, a, i]
            for i in range(G):
                j = (i + 1) % G
                g0 = pair[k, i, 0] * c[i] + pair[k, i, 1] * c[j]
                g1 = pair[k, i, 1] * c[i] + pair[k, i, 2] * c[j]
                if g0 >= 0.0 and g1 >= 0.0 and bb - (c[i] * g0 + c[j] * g1) < e:
                    e = bb - (c[i] * g0 + c[j] * g1)
                    for a in range(3):
                        force[k, a] = g0 * edges[k, a, i] + g1 * edges[k, a, j]
        if e < 0.0:
            e = 0.0
        error[k] = e
        total[k] += e
    B = starts.shape[0]
    for body in range(B):
        lo = starts[body]
        hi = starts[body + 1] if body + 1 < B else K
        best[body] = total[lo]
        best_index[body] = lo
        for k in range(lo + 1, hi):
            if total[k] < best[body]:
                best[body] = total[k]
                best_index[body] = k


@njit(cache=True)
def plane_search(linear, angular, weight, scatter, total, offsets, inward, explained, directions):
    """The scatter one force direction explains at each point of a grid, and that direction (`_line_point`).

    For point p (``offsets[p]``: from the joint's origin, base frame, m) M = J_p^T / sigma (n, 3)
    with J_p = linear - [r_p]x angular; the explained part is the top eigenvalue of the pencil
    (M^T S M, M^T M) (S = ``scatter``), found by power iteration on (M^T M)^-1 M^T S M from the
    least-squares force of the summed residual ``total``; its eigenvector, signed to push along the
    residual and normalised, goes to ``directions[p]``. A direction that would pull
    (d . ``inward`` <= 0) explains -inf.
    """
    P = offsets.shape[0]
    n = linear.shape[1]
    M = np.empty((n, 3))
    SM = np.empty((n, 3))
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    C = np.empty((3, 3))
    x = np.empty(3)
    y = np.empty(3)
    for p in range(P):
        r0, r1, r2 = offsets[p, 0], offsets[p, 1], offsets[p, 2]
        for j in range(n):
            a0, a1, a2 = angular[0, j], angular[1, j], angular[2, j]
            M[j, 0] = (linear[0, j] - (r1 * a2 - r2 * a1)) * weight[j]
            M[j, 1] = (linear[1, j] - (r2 * a0 - r0 * a2)) * weight[j]
            M[j, 2] = (linear[2, j] - (r0 * a1 - r1 * a0)) * weight[j]
        for i in range(n):
            for c in range(3):
                t = 0.0
                for j in range(n):
                    t += scatter[i, j] * M[j, c]
                SM[i, c] = t
        trace = 0.0
        for a in range(3):
            for b in range(3):
                ta, tb = 0.0, 0.0
                for j in range(n):
                    ta += M[j, a] * SM[j, b]
                    tb += M[j, a] * M[j, b]
                A[a, b], B[a, b] = ta, tb
            trace += B[a, a]
        for a in range(3):
            B[a, a] += 1e-12 * trace + 1e-300
        c00 = B[1, 1] * B[2, 2] - B[1, 2] * B[2, 1]
        c01 = B[0, 2] * B[2, 1] - B[0, 1] * B[2, 2]
        c02 = B[0, 1] * B[1, 2] - B[0, 2] * B[1, 1]
        det = B[0, 0] * c00 + B[1, 0] * c01 + B[2, 0] * c02
        inverse = np.empty((3, 3))
        inverse[0, 0], inverse[0, 1], inverse[0, 2] = c00 / det, c01 / det, c02 / det
        inverse[1, 0] = (B[1, 2] * B[2, 0] - B[1, 0] * B[2, 2]) / det
        inverse[1, 1] = (B[0, 0] * B[2, 2] - B[0, 2] * B[2, 0]) / det
        inverse[1, 2] = (B[0, 2] * B[1, 0] - B[0, 0] * B[1, 2]) / det
        inverse[2, 0] = (B[1, 0] * B[2, 1] - B[1, 1] * B[2, 0]) / det
        inverse[2, 1] = (B[0, 1] * B[2, 0] - B[0, 0] * B[2, 1]) / det
        inverse[2, 2] = (B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0]) / det
        for a in range(3):
            for b in range(3):
                C[a, b] = inverse[a, 0] * A[0, b] + inverse[a, 1] * A[1, b] + inverse[a, 2] * A[2, b]
        for a in range(3):  # the start: the least-squares force of the summed residual
            t = 0.0
            for j in range(n):
                t += M[j, a] * total[j]
            y[a] = t
        for a in range(3):
            x[a] = inverse[a, 0] * y[0] + inverse[a, 1] * y[1] + inverse[a, 2] * y[2]
        for _ in range(40):
            norm = np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
            if norm == 0.0:
                break
            for a in range(3):
                y[a] = (C[a, 0] * x[0] + C[a, 1] * x[1] + C[a, 2] * x[2]) / norm
            x[0], x[1], x[2] = y[0], y[1], y[2]
        norm = np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        if norm == 0.0 or not np.isfinite(norm):
            explained[p] = -np.inf
            directions[p, 0], directions[p, 1], directions[p, 2] = np.nan, np.nan, np.nan
            continue
        for a in range(3):
            x[a] /= norm
        along = 0.0
        for j in range(n):
            along += (M[j, 0] * x[0] + M[j, 1] * x[1] + M[j, 2] * x[2]) * total[j]
        if along < 0.0:
            for a in range(3):
                x[a] = -x[a]
        numerator, denominator = 0.0, 0.0
        for a in range(3):
            for b in range(3):
                numerator += x[a] * A[a, b] * x[b]
                denominator += x[a] * B[a, b] * x[b]
        pushes = x[0] * inward[0] + x[1] * inward[1] + x[2] * inward[2] > 0.0
        explained[p] = numerator / denominator if pushes else -np.inf
        directions[p, 0], directions[p, 1], directions[p, 2] = x[0], x[1], x[2]


@njit(cache=True)
def first_entry(points, normals, through, along, reach):
    """Index of the first of ``points`` (P, 3) along a push ``along`` (unit) on the line through ``through``: the
    least ``(p - through) . along`` among the points within ``reach`` of the line whose ``normals`` (inward)
    face the push (positive dot product); -1 where none does (`SurfaceLocaliser._entry`)."""
    best, index = np.inf, -1
    reach2 = reach * reach
    for p in range(points.shape[0]):
        if normals[p, 0] * along[0] + normals[p, 1] * along[1] + normals[p, 2] * along[2] <= 0.0:
            continue
        r0, r1, r2 = points[p, 0] - through[0], points[p, 1] - through[1], points[p, 2] - through[2]
        at = r0 * along[0] + r1 * along[1] + r2 * along[2]
        a0, a1, a2 = r0 - at * along[0], r1 - at * along[1], r2 - at * along[2]
        if a0 * a0 + a1 * a1 + a2 * a2 <= reach2 and at < best:
            best, index = at, p
    return index


@njit(cache=True)
def _top_eigen(a00, a01, a02, a11, a12, a22):
    """The largest eigenvalue of a symmetric 3 x 3 matrix and a unit eigenvector (Smith's closed form, 1961)."""
    off = a01 * a01 + a02 * a02 + a12 * a12
    mean = (a00 + a11 + a22) / 3.0
    spread = (a00 - mean) ** 2 + (a11 - mean) ** 2 + (a22 - mean) ** 2 + 2.0 * off
    if spread <= 1e-300:
        return mean, 1.0, 0.0, 0.0
    p = np.sqrt(spread / 6.0)
    b00, b11, b22, b01, b02, b12 = (a00 - mean) / p, (a11 - mean) / p, (a22 - mean) / p, a01 / p, a02 / p, a12 / p
    r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    lam = mean + 2.0 * p * np.cos(np.arccos(min(1.0, max(-1.0, r))) / 3.0)
    r00, r11, r22 = a00 - lam, a11 - lam, a22 - lam
    # the eigenvector: the largest cross product of two rows of A - lam I (scalars: no allocation per candidate)
    x0, x1, x2 = a01 * a12 - a02 * r11, a02 * a01 - r00 * a12, r00 * r11 - a01 * a01  # rows 0 x 1
    y0, y1, y2 = a01 * r22 - a02 * a12, a02 * a02 - r00 * r22, r00 * a12 - a01 * a02  # rows 0 x 2
    z0, z1, z2 = r11 * r22 - a12 * a12, a12 * a02 - a01 * r22, a01 * a12 - r11 * a02  # rows 1 x 2
    nx, ny, nz = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2, z0 * z0 + z1 * z1 + z2 * z2
    if ny > nx and ny >= nz:
        x0, x1, x2, nx = y0, y1, y2, ny
    elif nz > nx:
        x0, x1, x2, nx = z0, z1, z2, nz
    if nx == 0.0:
        return lam, 1.0, 0.0, 0.0
    norm = np.sqrt(nx)
    return lam, x0 / norm, x1 / norm, x2 / norm


@njit(cache=True)
def line_fit(MT, whiten, unwhiten, normal, cos_cone, b, scatter, total, energy, starts, best, best_index):
    """One line of action per event: every candidate's least error over the samples so far, and the running sums.

    The event's residuals b_t = a_t M d + noise (M = J_c^T / sigma, one push direction d, a magnitude
    a_t >= 0 per sample) leave the error E - lambda with E = sum_t |b_t|^2 and lambda the top
    eigenvalue of sum_t w_t w_t^T, w_t = R^-T M^T b_t (M^T M = R^T R): the generalised eigenproblem
    of the explained scatter, 3 x 3 per candidate. Its direction d = R^-1 e (signed to push along
    the summed residual) must lie inside the friction cone (d . n >= |d| ``cos_cone``), else the
    candidate explains nothing.

    Parameters
    ----------
    MT : (K, 3, n) M^T per candidate; whiten, unwhiten : (K, 3, 3) R^-T and R^-1
    normal : (K, 3) inward normals (the frame of ``MT``); cos_cone : cosine of the cone's half-angle
    b : (n,) weighted residual; scatter : (K, 6) running sum of w w^T (upper triangle), updated
    total : (K, 3) running sum of w, updated; energy : E including b
    starts : (B,) first candidate of each body
    best, best_index : (B, m) out: each body's m least errors, ascending, and their candidates (-1 where a
        body has fewer than m)
    """
    K, _, n = MT.shape
    u = np.empty(3)
    B, m = best.shape
    for body in range(B):
        for i in range(m):
            best[body, i], best_index[body, i] = np.inf, -1
    body = 0
    for k in range(K):
        while body + 1 < B and k >= starts[body + 1]:
            body += 1
        for i in range(3):
            t = 0.0
            for r in range(n):
                t += MT[k, i, r] * b[r]
            u[i] = t
        w0 = whiten[k, 0, 0] * u[0] + whiten[k, 0, 1] * u[1] + whiten[k, 0, 2] * u[2]
        w1 = whiten[k, 1, 0] * u[0] + whiten[k, 1, 1] * u[1] + whiten[k, 1, 2] * u[2]
        w2 = whiten[k, 2, 0] * u[0] + whiten[k, 2, 1] * u[1] + whiten[k, 2, 2] * u[2]
        s = scatter[k]
        s[0] += w0 * w0
        s[1] += w0 * w1
        s[2] += w0 * w2
        s[3] += w1 * w1
        s[4] += w1 * w2
        s[5] += w2 * w2
        total[k, 0] += w0
        total[k, 1] += w1
        total[k, 2] += w2
        if energy - (s[0] + s[3] + s[5]) >= best[body, m - 1]:
            continue  # lambda <= the trace: this candidate cannot beat its body's m-th best
        error = _line_error(s[0], s[1], s[2], s[3], s[4], s[5], total[k, 0], total[k, 1], total[k, 2], unwhiten[k],
                            normal[k], cos_cone, energy)
        if error < best[body, m - 1]:
            _insert(best[body], best_index[body], error, k)


@njit(cache=True)
def _line_error(s00, s01, s02, s11, s12, s22, t0, t1, t2, unwhiten, normal, cos_cone, energy):
    """E - lambda for one candidate from its whitened scatter (upper triangle) and summed w (``t``); E where the
    top direction, signed to push along the summed residual, leaves the friction cone."""
    lam, e0, e1, e2 = _top_eigen(s00, s01, s02, s11, s12, s22)
    if e0 * t0 + e1 * t1 + e2 * t2 < 0.0:
        e0, e1, e2 = -e0, -e1, -e2
    d0 = unwhiten[0, 0] * e0 + unwhiten[0, 1] * e1 + unwhiten[0, 2] * e2
    d1 = unwhiten[1, 0] * e0 + unwhiten[1, 1] * e1 + unwhiten[1, 2] * e2
    d2 = unwhiten[2, 0] * e0 + unwhiten[2, 1] * e1 + unwhiten[2, 2] * e2
    along = d0 * normal[0] + d1 * normal[1] + d2 * normal[2]
    length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return energy if length == 0.0 or along <= cos_cone * length else max(energy - lam, 0.0)


@njit(cache=True)
def _insert(best, index, error, k):
    """Put ``error`` (candidate ``k``) into the ascending ``best`` (m,), dropping the last."""
    i = best.shape[0] - 1
    while i > 0 and best[i - 1] > error:
        best[i], index[i] = best[i - 1], index[i - 1]
        i -= 1
    best[i], index[i] = error, k


@njit(cache=True)
def line_refine(whitened, unwhiten, normal, cos_cone, scatter, total, energy, seeds, start, neighbours, stamp, tick,
                best, best_index):
    """`line_fit`'s error at the fine points near each body's best coarse candidates, from the event's scatter.

    The whitened scatter of a point is P S P^T with P = R^-T M^T and S = sum_t b_t b_t^T over the event
    (the same as `line_fit`'s running sum of w_t w_t^T, which a point that joins the search late has
    not kept), so a point costs O(n^2) whenever it is evaluated, not one pass per sample.

    Parameters
    ----------
    whitened : (F, 3, n) P per fine point; unwhiten : (F, 3, 3) R^-1; normal : (F, 3) inward normals
    cos_cone : cosine of the cone's half-angle
    scatter : (n, n) S; total : (n,) sum_t b_t; energy : E = tr S
    seeds : (B, m) each body's coarse candidates to refine around (-1: none)
    start : (K + 1,), neighbours : the fine points near coarse candidate k are neighbours[start[k]:start[k + 1]]
    stamp : (F,) scratch of the last ``tick`` a point was evaluated at (a point near several seeds is done once)
    best : (B,) in: each body's coarse error; out: lowered where a fine point does better
    best_index : (B,) out: the fine point that did, or -1
    """
    B, m = seeds.shape
    n = scatter.shape[0]
    SP = np.empty((3, n))
    for body in range(B):
        best_index[body] = -1
        for i in range(m):
            seed = seeds[body, i]
            if seed < 0:
                continue
            for p in range(start[seed], start[seed + 1]):
                j = neighbours[p]
                if stamp[j] == tick:
                    continue
                stamp[j] = tick
                for a in range(3):
                    for r in range(n):
                        t = 0.0
                        for c in range(n):
                            t += scatter[r, c] * whitened[j, a, c]
                        SP[a, r] = t
                w00, w01, w02, w11, w12, w22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
                u0, u1, u2 = 0.0, 0.0, 0.0
                for r in range(n):
                    p0, p1, p2 = whitened[j, 0, r], whitened[j, 1, r], whitened[j, 2, r]
                    w00 += p0 * SP[0, r]
                    w01 += p0 * SP[1, r]
                    w02 += p0 * SP[2, r]
                    w11 += p1 * SP[1, r]
                    w12 += p1 * SP[2, r]
                    w22 += p2 * SP[2, r]
                    u0 += p0 * total[r]
                    u1 += p1 * total[r]
                    u2 += p2 * total[r]
                if energy - (w00 + w11 + w22) >= best[body]:
                    continue  # lambda <= the trace
                error = _line_error(w00, w01, w02, w11, w12, w22, u0, u1, u2, unwhiten[j], normal[j], cos_cone, energy)
                if error < best[body]:
                    best[body], best_index[body] = error, j
