"""The associative method's robot keys and each query's first robot (section III,
extended; ``socm.core.allocation`` ranks by them), and the lookup that treats a
requirement list that is exactly a learned task's as that task.

The paper allocates by the nested domains alone (section II.D); these keys rank
robots by their coverage of the stated requirements, then of those the map
recalls around the query's BMU (eq. 3), then by spare capability and the map
distance. No numbered equation: the keys and their order are socm's
(``socm.core.allocation``). Keys 2-4 and their tie-breaks are ``_common``'s,
shared with the cue keys.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .._arrays import F64, I64
from ._common import (
    _BLOCK,
    N_KEYS,
    _break_ties,
    _first_alive,
    _keep_best,
    _round,
    _spare_key,
    njit,
)

#: What a requirement list is compared with to find the learned task it is
#: (:func:`_source`): :func:`row_table`'s four parts, the tasks' BMUs and the recall
#: table's row of zeros.
Learned = tuple[F64, F64, F64, I64, I64, int]


# -- a learned task, stated as a list ----------------------------------------------------
@njit(nogil=True, inline="always")
def _fingerprint(S: F64, i: int, weights: F64) -> float:
    """``sum_f S[i, f] weights[f]``, in feature order: the same bits for a row whatever
    else is in its batch."""
    total = 0.0
    for f in range(S.shape[1]):
        total += S[i, f] * weights[f]
    return total


@njit(nogil=True)
def row_table(R: F64, weights: F64) -> tuple[F64, F64, F64, I64]:
    """What :func:`_same_row` searches: ``(R, weights, sorted fingerprints, their rows)``."""
    prints = np.empty(R.shape[0])
    for t in range(R.shape[0]):
        prints[t] = _fingerprint(R, t, weights)
    order = np.argsort(prints, kind="mergesort")  # stable: the first of equal rows first
    return R, weights, prints[order], order


@njit(nogil=True, inline="always")
def _same_row(S: F64, i: int, R: F64, weights: F64, ordered: F64, order: I64) -> int:
    """The first row of ``R`` equal to ``S[i]``, or -1, from :func:`row_table`'s parts;
    rows are compared only where their fingerprints agree (a binary search)."""
    p = _fingerprint(S, i, weights)
    k = np.searchsorted(ordered, p)
    while k < ordered.shape[0] and ordered[k] == p:
        t: int = order[k]
        same = True
        for f in range(S.shape[1]):
            if S[i, f] != R[t, f]:
                same = False
                break
        if same:
            return t
        k += 1
    return -1


@njit(nogil=True, parallel=True)
def same_rows(S: F64, R: F64, weights: F64, ordered: F64, order: I64) -> I64:
    """:func:`_same_row` for every row of ``S``."""
    out = np.empty(S.shape[0], dtype=np.int64)
    for i in prange(S.shape[0]):
        out[i] = _same_row(S, i, R, weights, ordered, order)
    return out


# -- the keys ------------------------------------------------------------------------------
@njit(nogil=True, inline="always")
def _recalled(S: F64, i: int, recall: F64, a: int, threshold: float, rec: F64) -> float:
    """Fill ``rec`` with query ``i``'s recalled requirements: the features ``S[i]``
    leaves out, weighted by their share ``recall[a]`` where it reaches
    ``threshold``. Returns their total."""
    total = 0.0
    for f in range(rec.shape[0]):
        v = recall[a, f]
        rec[f] = v if S[i, f] <= 0 and v >= threshold else 0.0
        total += rec[f]
    return total


@njit(nogil=True, inline="always")
def _stated_key(S: F64, i: int, s_total: float, C: F64, r: int, scale: float) -> float:
    """Key 0: minus robot ``r``'s weighted coverage of query ``i``'s stated requirements:
    of each need it provides ``min(need, capability)`` (``allocation.coverage``)."""
    c = 0.0
    for f in range(C.shape[1]):
        c += min(S[i, f], C[r, f])
    return _round(-(c / s_total) if s_total > 0 else 0.0, scale)


@njit(nogil=True, inline="always")
def _recalled_key(rec: F64, r_total: float, C: F64, r: int, scale: float) -> float:
    """Key 1: minus robot ``r``'s weighted coverage of the recalled requirements."""
    c = 0.0
    for f in range(C.shape[1]):
        c += min(rec[f], C[r, f])
    return _round(-(c / r_total) if r_total > 0 else 0.0, scale)


@njit(nogil=True, inline="always")
def _row_total(S: F64, i: int) -> float:
    total = 0.0
    for f in range(S.shape[1]):
        total += S[i, f]
    return total


@njit(nogil=True, inline="always")
def _source(S: F64, i: int, at: I64, bmu: I64, learned: Learned) -> tuple[int, int]:
    """Query ``i``'s recall row and the unit of its robot distances. A requirement list
    that is exactly a learned task's is that task: it recalls nothing and ranks
    from the task's BMU. ``learned``: the tasks' :func:`row_table` parts, their
    BMUs and the recall table's row of zeros (no rows, for task and symbol queries).
    (A tuple: numba's parallel loops take no tuple arguments, so each kernel
    that has one gets it whole and unpacks it here.)"""
    R, weights, ordered, order, task_bmus, zero_row = learned
    t = _same_row(S, i, R, weights, ordered, order)
    if t >= 0:
        return zero_row, task_bmus[t]
    return at[i], bmu[i]


@njit(nogil=True)
def associative_keys(S: F64, at: I64, recall: F64, bmu: I64, dist: F64, C: F64, demand: F64,
                     threshold: float, decimals: int, learned: Learned) -> F64:
    """The associative method's keys, shape (queries, robots, N_KEYS); smaller is
    better, each deciding only where the ones before tie.

    Per robot: minus the weighted coverage of the stated requirements ``S``;
    minus the coverage of the recalled ones (see :func:`_recalled`, from row
    ``at`` of ``recall``); the capability of robots ``C`` beyond both; that
    capability weighted by the tasks' ``demand`` for each feature; the map
    distance ``dist[bmu]`` (both as :func:`_source` says). The first four are
    rounded to ``decimals``: float noise is not a preference.
    """
    n = S.shape[0]
    n_robots, n_features = C.shape
    scale = 10.0 ** decimals
    out = np.empty((n, n_robots, N_KEYS))
    rec = np.empty(n_features)
    for i in range(n):
        a, b = _source(S, i, at, bmu, learned)
        r_total = _recalled(S, i, recall, a, threshold, rec)
        s_total = _row_total(S, i)
        for r in range(n_robots):
            out[i, r, 0] = _stated_key(S, i, s_total, C, r, scale)
            out[i, r, 1] = _recalled_key(rec, r_total, C, r, scale)
            out[i, r, 2] = _spare_key(S, i, rec, C, demand, False, r, scale)
            out[i, r, 3] = _spare_key(S, i, rec, C, demand, True, r, scale)
            out[i, r, 4] = dist[b, r]
    return out


@njit(nogil=True)
def _top_rows(S: F64, at: I64, recall: F64, bmu: I64, dist: F64, C: F64, demand: F64,
              threshold: float, scale: float, learned: Learned, out: I64, start: int,
              stop: int) -> None:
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
        if _keep_best(key, alive) > 1:  # recall only for a tie
            a, b = _source(S, i, at, bmu, learned)
            r_total = _recalled(S, i, recall, a, threshold, rec)
            for r in range(n_robots):
                if alive[r]:
                    key[r] = _recalled_key(rec, r_total, C, r, scale)
            if _keep_best(key, alive) > 1:
                _break_ties(S, i, rec, C, demand, dist, b, scale, key, alive)
        out[i] = _first_alive(alive)


@njit(nogil=True, parallel=True)
def _associative_top(S: F64, at: I64, recall: F64, bmu: I64, dist: F64, C: F64, demand: F64,
                     threshold: float, decimals: int, R: F64, weights: F64, ordered: F64,
                     order: I64, task_bmus: I64, zero_row: int) -> I64:
    n = S.shape[0]
    out = np.empty(n, dtype=np.int64)
    learned = (R, weights, ordered, order, task_bmus, zero_row)
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        _top_rows(S, at, recall, bmu, dist, C, demand, threshold, 10.0 ** decimals, learned,
                  out, blk * _BLOCK, min(n, (blk + 1) * _BLOCK))
    return out


def associative_top(S: F64, at: I64, recall: F64, bmu: I64, dist: F64, C: F64, demand: F64,
                    threshold: float, decimals: int, learned: Learned) -> I64:
    """The first robot by :func:`associative_keys` for each query, computing each key
    only for the robots still tied; full ties go to the lowest robot index. The
    keys are computed by the same code, so the answer is always the first of
    ``lexsort`` over :func:`associative_keys`."""
    return _associative_top(S, at, recall, bmu, dist, C, demand, threshold, decimals,
                            *learned)
