"""Compiled inner loops (numba). Weights are held unit-minor, as ``wT[dim, units]``,
so every inner loop runs over units and vectorises without reordering a sum over
dimensions. Training agrees with a plain transcription of eqs. 3-9 to rounding
(the Gaussian is built by products, not one ``exp`` per unit); the tests compare
a whole run.

The compiled code is cached on disk (``cache=True``): only the first process pays
for compilation. ``nogil=True`` lets threads train several maps at once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_BLOCK = 1024


@njit(cache=True, nogil=True)
def _sq_distances(wT, x, out):
    """out[u] = ||x - w_u||^2, summed over dimensions in order, four per sweep."""
    dim, units = wT.shape
    out[:] = 0.0
    k = 0
    while k + 4 <= dim:
        x0, x1, x2, x3 = x[k], x[k + 1], x[k + 2], x[k + 3]
        for u in range(units):
            t0, t1 = x0 - wT[k, u], x1 - wT[k + 1, u]
            t2, t3 = x2 - wT[k + 2, u], x3 - wT[k + 3, u]
            out[u] = (((out[u] + t0 * t0) + t1 * t1) + t2 * t2) + t3 * t3
        k += 4
    for j in range(k, dim):  # the remaining dimensions
        xj = x[j]
        for u in range(units):
            t = xj - wT[j, u]
            out[u] += t * t


@njit(cache=True, nogil=True)
def _argmin(d):
    """Index of the smallest entry; ties go to the lowest index (eq. 3)."""
    best = 0
    for u in range(1, d.shape[0]):
        if d[u] < d[best]:
            best = u
    return best


@njit(cache=True, nogil=True)
def mean_quantization_error(wT, X):
    """Mean distance of the inputs to their BMU weights (eq. 10)."""
    d = np.empty(wT.shape[1])
    total = 0.0
    for i in range(X.shape[0]):
        _sq_distances(wT, X[i], d)
        total += math.sqrt(d[_argmin(d)])
    return total / X.shape[0]


@njit(cache=True, nogil=True)
def _update_and_measure(wT, x, g, y, d):
    """Eq. 8 towards ``x`` and, in the same pass, ``d[u] = ||y - w_u||^2`` (eq. 3).

    Four dimensions per sweep over the units, so ``d[u]`` is loaded and stored
    a quarter as often; the sum still runs over dimensions in order.
    """
    dim, units = wT.shape
    d[:] = 0.0
    k = 0
    while k + 4 <= dim:
        x0, x1, x2, x3 = x[k], x[k + 1], x[k + 2], x[k + 3]
        y0, y1, y2, y3 = y[k], y[k + 1], y[k + 2], y[k + 3]
        for u in range(units):
            gu = g[u]
            w0 = wT[k, u] + gu * (x0 - wT[k, u])
            w1 = wT[k + 1, u] + gu * (x1 - wT[k + 1, u])
            w2 = wT[k + 2, u] + gu * (x2 - wT[k + 2, u])
            w3 = wT[k + 3, u] + gu * (x3 - wT[k + 3, u])
            wT[k, u] = w0
            wT[k + 1, u] = w1
            wT[k + 2, u] = w2
            wT[k + 3, u] = w3
            t0, t1, t2, t3 = y0 - w0, y1 - w1, y2 - w2, y3 - w3
            d[u] = (((d[u] + t0 * t0) + t1 * t1) + t2 * t2) + t3 * t3
        k += 4
    for j in range(k, dim):  # the remaining dimensions
        xj, yj = x[j], y[j]
        for u in range(units):
            w = wT[j, u] + g[u] * (xj - wT[j, u])
            wT[j, u] = w
            t = yj - w
            d[u] += t * t


@njit(cache=True, nogil=True)
def train_online(wT, rows, cols, X, order, start, stop, n_total, sigma0, eta0, tau1,
                 qe_interval, qe_out):
    """Iterations ``start..stop-1`` of the online rule (eqs. 3-9), in place on ``wT``.

    The schedules use the global iteration ``n`` and ``n_total``, so training in
    chunks gives the same result as one call. When ``qe_interval > 0`` the
    quantization error after iteration ``n`` is written to
    ``qe_out[(n + 1) // qe_interval - 1]`` whenever ``n + 1`` is a multiple of
    ``qe_interval``, and to the last slot after the final iteration.
    """
    units = rows * cols
    dim = wT.shape[0]
    d = np.empty(units)
    g = np.empty(units)
    gauss = np.empty(max(rows, cols))
    hr = np.empty(rows)
    hc = np.empty(cols)
    _sq_distances(wT, X[order[start]], d)
    for n in range(start, stop):
        x = X[order[n]]
        bmu = _argmin(d)
        br, bc = bmu // cols, bmu % cols
        sigma = sigma0 * math.exp(-n / tau1)  # eq. 6
        eta = eta0 * math.exp(-n / n_total)  # eq. 9, tau2 = N
        two_s2 = 2.0 * sigma * sigma
        # eqs. 4-5: the Gaussian of a squared lattice distance is separable, and
        # each factor only takes the values exp(-k^2 / 2 sigma^2) = q^(k^2),
        # k = 0, 1, ..., built by products: q^(k^2) = q^((k-1)^2) q^(2k-1).
        q = math.exp(-1.0 / two_s2)
        q2 = q * q
        step = q
        gauss[0] = 1.0
        for k in range(1, gauss.shape[0]):
            gauss[k] = gauss[k - 1] * step
            step *= q2
        for r in range(rows):
            hr[r] = gauss[abs(r - br)]
        for c in range(cols):
            hc[c] = gauss[abs(c - bc)]
        for r in range(rows):
            for c in range(cols):
                g[r * cols + c] = (hr[r] * hc[c]) * eta
        # eq. 8, fused with the distances to the next input (eq. 3), one pass.
        record = qe_interval > 0 and ((n + 1) % qe_interval == 0 or n + 1 == n_total)
        if n + 1 < stop and not record:
            _update_and_measure(wT, x, g, X[order[n + 1]], d)
        else:
            for k in range(dim):
                xk = x[k]
                for u in range(units):
                    wT[k, u] += g[u] * (xk - wT[k, u])
            if record:
                slot = (n + 1) // qe_interval - 1 if (n + 1) % qe_interval == 0 else -1
                qe_out[slot] = mean_quantization_error(wT, X)
            if n + 1 < stop:
                _sq_distances(wT, X[order[n + 1]], d)


@njit(cache=True, nogil=True)
def _best_units_rows(Q, wT, wsq, normalize, out, start, stop, acc):
    """BMUs of rows ``start..stop-1`` of ``Q`` into ``out`` (``acc``: scratch of size units)."""
    dim = Q.shape[1]
    for i in range(start, stop):
        scale = 1.0
        if normalize:
            norm = 0.0
            for k in range(dim):
                norm += Q[i, k] * Q[i, k]
            if not 1e-290 < norm < 1e290:  # zero, or under/overflow: scale by the peak first
                peak = 0.0
                for k in range(dim):
                    peak = max(peak, abs(Q[i, k]))
                if peak == 0.0:
                    out[i] = -1
                    continue
                norm = 0.0
                for k in range(dim):
                    t = Q[i, k] / peak
                    norm += t * t
                scale = 1.0 / (peak * math.sqrt(norm))
            else:
                scale = 1.0 / math.sqrt(norm)
        acc[:] = wsq
        for k in range(dim):
            qk = -2.0 * scale * Q[i, k]
            if qk != 0.0:
                for u in range(acc.shape[0]):
                    acc[u] += qk * wT[k, u]
        out[i] = _argmin(acc)


@njit(cache=True, nogil=True, parallel=True)
def _best_units_parallel(Q, wT, wsq, normalize):
    n = Q.shape[0]
    out = np.empty(n, dtype=np.int64)
    for b in prange((n + _BLOCK - 1) // _BLOCK):  # one scratch buffer per block
        _best_units_rows(Q, wT, wsq, normalize, out, b * _BLOCK, min(n, (b + 1) * _BLOCK),
                         np.empty(wT.shape[1]))
    return out


@njit(cache=True, nogil=True)
def _best_units_serial(Q, wT, wsq, normalize):
    out = np.empty(Q.shape[0], dtype=np.int64)
    _best_units_rows(Q, wT, wsq, normalize, out, 0, Q.shape[0], np.empty(wT.shape[1]))
    return out


def best_units(Q, wT, wsq, normalize):
    """Flat BMU index of each row of ``Q`` against the weights ``wT`` (eq. 3).

    ``wT`` may be a slice of the weight dimensions (the attribute part, for
    requirement-only queries whose symbol code is zero), while ``wsq`` holds the
    full squared norms, so ``wsq[u] - 2 q.w_u`` orders units as the full
    Euclidean distance does. With ``normalize`` each row is first scaled to unit
    length; an all-zero row gets -1. Ties go to the lowest index. Large batches
    run on all cores.
    """
    kernel = _best_units_parallel if Q.shape[0] >= 8 * _BLOCK else _best_units_serial
    return kernel(Q, wT, wsq, normalize)


# -- batch map (Kohonen 2013) ----------------------------------------------------------
_ROWS = 1024  # rows per BLAS block of scores: measured fastest of 64..2048 at 400-2500 units


def nearest_units(X, W):
    """Flat BMU of every row of ``X`` against the codebook ``W`` (units, dim), eq. 3.

    Scores ``||w_u||^2 - 2 x.w_u`` order units as the distances do. They come
    from one BLAS product per block of rows, ``[x, 1] @ [-2 W, ||w||^2]^T``, so
    the norms are added inside the product rather than in a second pass over
    the block; ``argmin`` per block then gives ties to the lowest index.
    """
    n, dim = X.shape
    units = W.shape[0]
    WaT = np.empty((dim + 1, units))
    np.multiply(W.T, -2.0, out=WaT[:dim])
    WaT[dim] = np.einsum("ud,ud->u", W, W)
    rows = max(1, min(_ROWS, n, (1 << 22) // units))  # a block holds at most 4M scores
    block = np.ones((rows, dim + 1))
    scores = np.empty((rows, units))
    out = np.empty(n, dtype=np.int64)
    for start in range(0, n, rows):
        m = min(rows, n - start)
        block[:m, :dim] = X[start:start + m]
        np.matmul(block[:m], WaT, out=scores[:m])
        scores[:m].argmin(axis=1, out=out[start:start + m])
    return out


@njit(cache=True, nogil=True)
def unit_sums(X, bmu, units):
    """Per-unit sum of the inputs mapped to it and their count, in input order."""
    sums = np.zeros((units, X.shape[1]))
    counts = np.zeros(units)
    for i in range(X.shape[0]):
        u = bmu[i]
        counts[u] += 1.0
        for k in range(X.shape[1]):
            sums[u, k] += X[i, k]
    return sums, counts


@njit(cache=True, nogil=True)
def mean_distance_to(X, W, bmu):
    """Mean of ``||x_i - w_bmu_i||`` (eq. 10 with the BMUs given), summed in order."""
    total = 0.0
    for i in range(X.shape[0]):
        s = 0.0
        for k in range(X.shape[1]):
            t = X[i, k] - W[bmu[i], k]
            s += t * t
        total += math.sqrt(s)
    return total / X.shape[0]


@njit(cache=True, nogil=True)
def _round(x, scale):
    """``numpy.round(x, decimals)`` with ``scale = 10.0 ** decimals``: the same steps."""
    return np.rint(x * scale) / scale


@njit(cache=True, nogil=True)
def _keep_best(key, alive):
    """Keep the robots whose key is the smallest among those alive; how many remain."""
    best = np.inf
    for r in range(key.shape[0]):
        if alive[r] and key[r] < best:
            best = key[r]
    count = 0
    for r in range(key.shape[0]):
        alive[r] = alive[r] and key[r] == best
        count += alive[r]
    return count


#: The associative method's keys per robot, compared in this order (``socm.allocation``).
N_KEYS = 5


@njit(cache=True, nogil=True, inline="always")
def _recalled(S, i, recall, a, threshold, rec):
    """Fill ``rec`` with query ``i``'s recalled requirements: the features ``S[i]``
    leaves out, weighted by their share ``recall[a]`` where it reaches
    ``threshold``. Returns their total."""
    total = 0.0
    for f in range(rec.shape[0]):
        v = recall[a, f]
        rec[f] = v if S[i, f] <= 0 and v >= threshold else 0.0
        total += rec[f]
    return total


# One helper a key, inlined into both kernels below: the same arithmetic, the same
# bits, whichever kernel computes a key.
@njit(cache=True, nogil=True, inline="always")
def _stated_key(S, i, s_total, C, r, scale):
    """Key 0: minus robot ``r``'s weighted coverage of query ``i``'s stated requirements."""
    c = 0.0
    for f in range(C.shape[1]):
        c += S[i, f] * C[r, f]
    return _round(-(c / s_total) if s_total > 0 else 0.0, scale)


@njit(cache=True, nogil=True, inline="always")
def _recalled_key(rec, r_total, C, r, scale):
    """Key 1: minus robot ``r``'s weighted coverage of the recalled requirements."""
    c = 0.0
    for f in range(C.shape[1]):
        c += rec[f] * C[r, f]
    return _round(-(c / r_total) if r_total > 0 else 0.0, scale)


@njit(cache=True, nogil=True, inline="always")
def _spare_key(S, i, rec, C, demand, weighted, r, scale):
    """Keys 2 and 3: robot ``r``'s capability beyond what is stated and recalled,
    each feature counted once (2) or at the tasks' demand for it (3)."""
    c = 0.0
    for f in range(C.shape[1]):
        if S[i, f] <= 0 and rec[f] <= 0:
            c += C[r, f] * demand[f] if weighted else C[r, f]
    return _round(c, scale)


@njit(cache=True, nogil=True, inline="always")
def _row_total(S, i):
    total = 0.0
    for f in range(S.shape[1]):
        total += S[i, f]
    return total


@njit(cache=True, nogil=True)
def associative_keys(S, at, recall, bmu, dist, C, demand, threshold, decimals):
    """The associative method's keys, shape (queries, robots, N_KEYS); smaller is
    better, each deciding only where the ones before tie.

    Per robot: minus the weighted coverage of the stated requirements ``S``;
    minus the coverage of the recalled ones (see :func:`_recalled`, from row
    ``at`` of ``recall``); the capability of robots ``C`` beyond both; that
    capability weighted by the tasks' ``demand`` for each feature; the map
    distance ``dist[bmu]``. The first four are rounded to ``decimals``: float
    noise is not a preference.
    """
    n = S.shape[0]
    n_robots, n_features = C.shape
    scale = 10.0 ** decimals
    out = np.empty((n, n_robots, N_KEYS))
    rec = np.empty(n_features)
    for i in range(n):
        r_total = _recalled(S, i, recall, at[i], threshold, rec)
        s_total = _row_total(S, i)
        for r in range(n_robots):
            out[i, r, 0] = _stated_key(S, i, s_total, C, r, scale)
            out[i, r, 1] = _recalled_key(rec, r_total, C, r, scale)
            out[i, r, 2] = _spare_key(S, i, rec, C, demand, False, r, scale)
            out[i, r, 3] = _spare_key(S, i, rec, C, demand, True, r, scale)
            out[i, r, 4] = dist[bmu[i], r]
    return out


@njit(cache=True, nogil=True)
def _top_rows(S, at, recall, bmu, dist, C, demand, threshold, scale, out, start, stop):
    """Rows ``start..stop-1`` of :func:`associative_top`: each key only for the
    robots the keys before it leave tied."""
    n_robots, n_features = C.shape
    key = np.empty(n_robots)
    alive = np.empty(n_robots, dtype=np.bool_)
    rec = np.zeros(n_features)
    for i in range(start, stop):
        alive[:] = True
        s_total = _row_total(S, i)
        for r in range(n_robots):
            key[r] = _stated_key(S, i, s_total, C, r, scale)
        if _keep_best(key, alive) > 1:
            r_total = _recalled(S, i, recall, at[i], threshold, rec)  # only for a tie
            for r in range(n_robots):
                if alive[r]:
                    key[r] = _recalled_key(rec, r_total, C, r, scale)
            if _keep_best(key, alive) > 1:
                for r in range(n_robots):
                    if alive[r]:
                        key[r] = _spare_key(S, i, rec, C, demand, False, r, scale)
                if _keep_best(key, alive) > 1:
                    for r in range(n_robots):
                        if alive[r]:
                            key[r] = _spare_key(S, i, rec, C, demand, True, r, scale)
                    if _keep_best(key, alive) > 1:
                        for r in range(n_robots):
                            key[r] = dist[bmu[i], r]
                        _keep_best(key, alive)
        for r in range(n_robots):
            if alive[r]:
                out[i] = r
                break


@njit(cache=True, nogil=True, parallel=True)
def associative_top(S, at, recall, bmu, dist, C, demand, threshold, decimals):
    """The first robot by :func:`associative_keys` for each query, computing each key
    only for the robots still tied; full ties go to the lowest robot index. The
    keys are computed by the same code, so the answer is always the first of
    ``lexsort`` over :func:`associative_keys`."""
    n = S.shape[0]
    out = np.empty(n, dtype=np.int64)
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        _top_rows(S, at, recall, bmu, dist, C, demand, threshold, 10.0 ** decimals, out,
                  blk * _BLOCK, min(n, (blk + 1) * _BLOCK))
    return out
