"""Cues, pattern completion (``socm.core.cue`` gives the model): each cue's posterior
over the learned tasks, its robot keys and its first robot, and its BMU, that of
the task it most likely means.

No numbered equation of the paper: the cue rule is socm's, an extension of the
symbol-only and attribute-only tests of section III. Keys 2-4 and their
tie-breaks are ``_common``'s, shared with the associative keys.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._arrays import F64, I64, Bools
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


@njit(nogil=True, inline="always")
def _cue_posterior(S: F64, i: int, present: Bools, sizes: I64, log_factorial: F64,
                   log_slip: float, p: F64) -> int:
    """P(task | cue ``S[i]``) into ``p``: stating ``a`` of a task's requirements, leaving
    out ``b`` and adding ``m`` it lacks has likelihood ``a! b! / (a + b + 1)! slip^m``,
    times ``slip`` once more if ``b = 0`` (see ``socm.core.cue``); uniform prior.
    Returns the most probable task (ties: first)."""
    n_tasks, n_features = present.shape
    stated = 0
    for f in range(n_features):
        if S[i, f] > 0:
            stated += 1
    top = 0
    for t in range(n_tasks):
        a = 0
        for f in range(n_features):
            if S[i, f] > 0 and present[t, f]:
                a += 1
        b = sizes[t] - a
        p[t] = (log_factorial[a] + log_factorial[b] - log_factorial[a + b + 1]
                + (stated - a + (b == 0)) * log_slip)
        if p[t] > p[top]:
            top = t
    peak = p[top]
    total = 0.0
    for t in range(n_tasks):
        p[t] = math.exp(p[t] - peak)
        total += p[t]
    for t in range(n_tasks):
        p[t] /= total
    return top


@njit(nogil=True, parallel=True)
def cue_posteriors(S: F64, present: Bools, sizes: I64, log_factorial: F64, log_slip: float
                   ) -> F64:
    """:func:`_cue_posterior` for every cue: shape (cues, tasks)."""
    out = np.empty((S.shape[0], present.shape[0]))
    for i in prange(S.shape[0]):
        _cue_posterior(S, i, present, sizes, log_factorial, log_slip, out[i])
    return out


@njit(nogil=True, inline="always")
def _cue_score(p: F64, table: F64, r: int, scale: float) -> float:
    """``sum_t p[t] table[t, r]``, rounded: float noise is not a preference."""
    c = 0.0
    for t in range(p.shape[0]):
        c += p[t] * table[t, r]
    return _round(c, scale)


@njit(nogil=True, inline="always")
def _cue_completion(S: F64, i: int, p: F64, R: F64, floor: float, out: F64) -> None:
    """Cue ``i`` completed: its stated weights, elsewhere the expected requirement
    weight of the task meant where it reaches ``floor``."""
    for f in range(R.shape[1]):
        if S[i, f] > 0:
            out[0, f] = S[i, f]
            continue
        e = 0.0
        for t in range(p.shape[0]):
            e += p[t] * R[t, f]
        out[0, f] = e if e >= floor else 0.0


@njit(nogil=True)
def cue_keys(S: F64, present: Bools, sizes: I64, log_factorial: F64, log_slip: float,
             best: F64, cover: F64, R: F64, task_bmus: I64, dist: F64, C: F64, demand: F64,
             floor: float, decimals: int) -> tuple[F64, I64]:
    """Each cue's robot keys, shape (cues, robots, N_KEYS), smaller first, each deciding
    only where the ones before tie: minus the probability that the robot is one of
    the best-coverage robots of the task meant; minus its expected coverage of it;
    its spare capability beyond the completed cue, plain and at the tasks' demand
    (``_common._spare_key``, as the associative keys); the map distance at the most
    probable task's BMU. Also the BMU of each cue (that task's)."""
    n, n_robots = S.shape[0], C.shape[0]
    scale = 10.0 ** decimals
    out = np.empty((n, n_robots, N_KEYS))
    bmu = np.empty(n, dtype=np.int64)
    p = np.empty(present.shape[0])
    comp = np.empty((1, R.shape[1]))
    none = np.zeros(R.shape[1])  # a completed cue recalls nothing beyond itself
    for i in range(n):
        b = task_bmus[_cue_posterior(S, i, present, sizes, log_factorial, log_slip, p)]
        bmu[i] = b
        _cue_completion(S, i, p, R, floor, comp)
        for r in range(n_robots):
            out[i, r, 0] = -_cue_score(p, best, r, scale)
            out[i, r, 1] = -_cue_score(p, cover, r, scale)
            out[i, r, 2] = _spare_key(comp, 0, none, C, demand, False, r, scale)
            out[i, r, 3] = _spare_key(comp, 0, none, C, demand, True, r, scale)
            out[i, r, 4] = dist[b, r]
    return out, bmu


@njit(nogil=True)
def _cue_top_rows(S: F64, present: Bools, sizes: I64, log_factorial: F64, log_slip: float,
                  best: F64, cover: F64, R: F64, task_bmus: I64, dist: F64, C: F64,
                  demand: F64, floor: float, scale: float, robot: I64, bmu: I64, start: int,
                  stop: int) -> None:
    """Rows ``start..stop-1`` of :func:`cue_top`."""
    n_robots = C.shape[0]
    key = np.empty(n_robots)
    alive = np.empty(n_robots, dtype=np.bool_)
    p = np.empty(present.shape[0])
    comp = np.empty((1, R.shape[1]))
    none = np.zeros(R.shape[1])
    for i in range(start, stop):
        b = task_bmus[_cue_posterior(S, i, present, sizes, log_factorial, log_slip, p)]
        bmu[i] = b
        alive[:] = True
        for r in range(n_robots):
            key[r] = -_cue_score(p, best, r, scale)
        if _keep_best(key, alive) > 1:
            for r in range(n_robots):
                if alive[r]:
                    key[r] = -_cue_score(p, cover, r, scale)
            if _keep_best(key, alive) > 1:
                _cue_completion(S, i, p, R, floor, comp)  # only for a tie
                _break_ties(comp, 0, none, C, demand, dist, b, scale, key, alive)
        robot[i] = _first_alive(alive)


@njit(nogil=True, parallel=True)
def cue_top(S: F64, present: Bools, sizes: I64, log_factorial: F64, log_slip: float,
            best: F64, cover: F64, R: F64, task_bmus: I64, dist: F64, C: F64, demand: F64,
            floor: float, decimals: int) -> tuple[I64, I64]:
    """The first robot by :func:`cue_keys` for each cue, and its BMU, computing each key
    only for the robots still tied (full ties: the lowest robot index)."""
    n = S.shape[0]
    robot = np.empty(n, dtype=np.int64)
    bmu = np.empty(n, dtype=np.int64)
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        _cue_top_rows(S, present, sizes, log_factorial, log_slip, best, cover, R, task_bmus,
                      dist, C, demand, floor, 10.0 ** decimals, robot, bmu, blk * _BLOCK,
                      min(n, (blk + 1) * _BLOCK))
    return robot, bmu
