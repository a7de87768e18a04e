"""Every nearest-unit question (eq. 3) and its reverse, each unit's nearest query
row (section II.D: the contextual labels and the robot domains), in one kernel
family over the query rows of ``_common``; and, for the batch map on dense
inputs, the BMUs by blocked BLAS products.

The codebook is held dimension-major, ``WT[dim, units]``. A score is
``base[u] - 2 s q.w_u`` (``s`` scales a row to unit length when asked): with
``base = ||w_u||^2`` it orders units as the Euclidean distance does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._arrays import F64, I64
from ._common import _BLOCK, _argmin, _n_rows, _row, njit


# -- each row's nearest units (eq. 3) --------------------------------------------------
@njit(nogil=True, inline="always")
def _row_scale(vals: F64, normalize: bool) -> float:
    """1 / ||row|| with ``normalize`` (0 for a zero row; under- and overflow are scaled
    by the row's peak first), else 1."""
    if not normalize:
        return 1.0
    norm = 0.0
    for p in range(vals.shape[0]):
        norm += vals[p] * vals[p]
    if 1e-290 < norm < 1e290:
        return 1.0 / math.sqrt(norm)
    peak = 0.0
    for p in range(vals.shape[0]):
        peak = max(peak, abs(vals[p]))
    if peak == 0.0:
        return 0.0
    norm = 0.0
    for p in range(vals.shape[0]):
        t = vals[p] / peak
        norm += t * t
    return 1.0 / (peak * math.sqrt(norm))


@njit(nogil=True, inline="always")
def _add_scores(cols: I64, vals: F64, scale: float, WT: F64, acc: F64) -> None:
    """``acc[u] += -2 scale q.w_u`` over the row's nonzero entries, in column order."""
    for p in range(cols.shape[0]):
        q = -2.0 * scale * vals[p]
        if q != 0.0:
            k = cols[p]
            for u in range(acc.shape[0]):
                acc[u] += q * WT[k, u]


@njit(nogil=True, inline="always")
def _best_two(acc: F64, out: I64, i: int) -> None:
    """The two lowest entries of ``acc`` (ties to the lower index) into ``out[i]``, a row
    of two."""
    first, second = 0, -1
    for u in range(1, acc.shape[0]):
        if acc[u] < acc[first]:
            first, second = u, first
        elif second < 0 or acc[u] < acc[second]:
            second = u
    out[i, 0] = first
    out[i, 1] = second


@njit(nogil=True)
def _nearest_block(Q: F64, indptr: I64, indices: I64, WT: F64, base: F64, normalize: bool,
                   out: I64, start: int, stop: int) -> None:
    acc = np.empty(WT.shape[1])
    for i in range(start, stop):
        cols, vals = _row(Q, indptr, indices, i)
        scale = _row_scale(vals, normalize)
        if scale == 0.0:
            out[i, :] = -1
            continue
        acc[:] = base
        _add_scores(cols, vals, scale, WT, acc)
        if out.shape[1] == 1:
            out[i, 0] = _argmin(acc)
        else:
            _best_two(acc, out, i)


@njit(nogil=True, parallel=True)
def _nearest_parallel(Q: F64, indptr: I64, indices: I64, WT: F64, base: F64, normalize: bool,
                      out: I64) -> None:
    n = out.shape[0]
    for b in prange((n + _BLOCK - 1) // _BLOCK):
        _nearest_block(Q, indptr, indices, WT, base, normalize, out, b * _BLOCK,
                       min(n, (b + 1) * _BLOCK))


def nearest_units(Q: F64, indptr: I64, indices: I64, WT: F64, wsq: F64, normalize: bool = False,
                  k: int = 1) -> I64:
    """Flat index of the nearest unit (``k=2``: the two nearest) of every query row.

    Shape (n, k); ties go to the lowest index; with ``normalize`` each row is
    first scaled to unit length and an all-zero row gets -1. ``WT`` may hold
    only some dimensions (the attribute part, for queries whose symbol code
    is zero) while ``wsq`` holds the full squared norms, so units are still
    ordered by the full distance. Large batches run on all cores.
    """
    n = Q.shape[0] if indptr.shape[0] == 0 else indptr.shape[0] - 1
    out = np.empty((n, k), dtype=np.int64)
    if n >= 8 * _BLOCK:
        _nearest_parallel(Q, indptr, indices, WT, wsq, normalize, out)
    else:
        _nearest_block(Q, indptr, indices, WT, wsq, normalize, out, 0, n)
    return out


# -- scores and distances of every row to every unit (``transform``) -------------------
@njit(nogil=True)
def row_scores(Q: F64, indptr: I64, indices: I64, WT: F64, base: F64, start: int, stop: int,
               out: F64) -> None:
    """``out[i - start, u] = base[u] - 2 q_i.w_u`` for rows ``start..stop-1``."""
    for i in range(start, stop):
        cols, vals = _row(Q, indptr, indices, i)
        acc = out[i - start]
        acc[:] = base
        _add_scores(cols, vals, 1.0, WT, acc)


@njit(nogil=True)
def row_sq_distances(Q: F64, indptr: I64, indices: I64, WT: F64, start: int, stop: int,
                     out: F64) -> None:
    """``out[i - start, u] = ||q_i - w_u||^2`` from exact differences, every dimension
    in order, for rows ``start..stop-1`` (no cancellation near zero distance)."""
    x = np.empty(WT.shape[0])
    for i in range(start, stop):
        cols, vals = _row(Q, indptr, indices, i)
        x[:] = 0.0  # the row whole, over the codebook's dimensions
        for p in range(cols.shape[0]):
            if cols[p] < x.shape[0]:
                x[cols[p]] = vals[p]
        acc = out[i - start]
        acc[:] = 0.0
        for k in range(x.shape[0]):
            for u in range(acc.shape[0]):
                t = x[k] - WT[k, u]
                acc[u] += t * t


# -- each unit's nearest row (section II.D) --------------------------------------------
@njit(nogil=True)
def _nearest_rows_block(Q: F64, indptr: I64, indices: I64, WT: F64, qsq: F64, start: int,
                        stop: int, best: I64, score: F64) -> None:
    acc = np.empty(WT.shape[1])
    for i in range(start, stop):
        cols, vals = _row(Q, indptr, indices, i)
        acc[:] = qsq[i]
        _add_scores(cols, vals, 1.0, WT, acc)
        for u in range(acc.shape[0]):
            if acc[u] < score[u]:  # strict: the lowest row index wins a tie
                score[u] = acc[u]
                best[u] = i


@njit(nogil=True, parallel=True)
def _nearest_rows_parallel(Q: F64, indptr: I64, indices: I64, WT: F64, qsq: F64) -> I64:
    n = _n_rows(Q, indptr)
    units = WT.shape[1]
    parts = max(1, min(n // _BLOCK, 16))
    best = np.zeros((parts, units), dtype=np.int64)
    score = np.full((parts, units), np.inf)
    for p in prange(parts):
        _nearest_rows_block(Q, indptr, indices, WT, qsq, p * n // parts, (p + 1) * n // parts,
                            best[p], score[p])
    out: I64 = best[0].copy()
    top = score[0].copy()
    for p in range(1, parts):  # later parts hold higher indices: they win only if lower
        for u in range(units):
            if score[p, u] < top[u]:
                top[u] = score[p, u]
                out[u] = best[p, u]
    return out


def nearest_rows(Q: F64, indptr: I64, indices: I64, WT: F64, qsq: F64) -> I64:
    """For every unit, the index of the nearest query row (ties to the lowest index):
    ``argmin_i ||q_i||^2 - 2 q_i.w_u``, the roles of eq. 3 swapped (section II.D).
    Many rows run on all cores, in parts merged in order."""
    n = Q.shape[0] if indptr.shape[0] == 0 else indptr.shape[0] - 1
    if n >= 8 * _BLOCK:
        return _nearest_rows_parallel(Q, indptr, indices, WT, qsq)
    best = np.zeros(WT.shape[1], dtype=np.int64)
    _nearest_rows_block(Q, indptr, indices, WT, qsq, 0, n, best, np.full(WT.shape[1], np.inf))
    return best


# -- the batch map's BMUs on dense inputs ----------------------------------------------
_ROWS = 1024  # rows per BLAS block of scores: measured fastest of 64..2048 at 400-2500 units


def blas_nearest_units(X: F64, WT: F64, wsq: F64) -> I64:
    """:func:`nearest_units` for a dense ``X`` by blocked BLAS products, for the batch
    map on dense data: ``[x, 1] @ [-2 WT; ||w||^2]``, norms added inside the
    product; ``argmin`` per block gives ties to the lowest index."""
    n, dim = X.shape
    units = WT.shape[1]
    WaT = np.empty((dim + 1, units))
    np.multiply(WT, -2.0, out=WaT[:dim])
    WaT[dim] = wsq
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
