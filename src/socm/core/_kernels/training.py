"""The paper's online rule (eqs. 3-9) and its quantization error (eq. 10).

Weights are held unit-minor, as ``wT[dim, units]``, so every inner loop runs
over units and vectorises without reordering a sum over dimensions. Training
agrees with a plain transcription of eqs. 3-9 to rounding (the Gaussian of
eqs. 4-5 is built by products, not one ``exp`` per unit); the tests compare a
whole run. ``tau1`` (eq. 7) comes in from ``socm.core.som``.
"""

from __future__ import annotations

import math

import numpy as np

from .._arrays import F64, I64
from ._common import _argmin, njit


@njit(nogil=True)
def _sq_distances(wT: F64, x: F64, out: F64) -> None:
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


@njit(nogil=True)
def mean_quantization_error(wT: F64, X: F64) -> float:
    """Mean distance of the inputs to their BMU weights (eq. 10)."""
    d = np.empty(wT.shape[1])
    total = 0.0
    for i in range(X.shape[0]):
        _sq_distances(wT, X[i], d)
        total += math.sqrt(d[_argmin(d)])
    mean: float = total / X.shape[0]
    return mean


@njit(nogil=True)
def _update_and_measure(wT: F64, x: F64, g: F64, y: F64, d: F64) -> None:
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


@njit(nogil=True)
def train_online(wT: F64, rows: int, cols: int, X: F64, order: I64, start: int, stop: int,
                 n_total: int, sigma0: float, eta0: float, tau1: float, qe_interval: int,
                 qe_out: F64) -> None:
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
