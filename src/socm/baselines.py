"""Reference allocators to set the SOCM against.

All of them work on requirement rows ``R`` (queries x features) and capability
rows ``C`` (robots x features), weights in [0, 1], directly or through the
coverage matrix ``cov = coverage(R, C)`` (queries x robots):

- :func:`oracle_sets`: the robots with the largest weighted coverage (the
  paper's "external check"); ties give a set.
- :func:`direct`: the robot vector nearest to the requirement vector by
  cosine (:func:`cosine`), with no map. It needs the requirements, so it
  cannot answer a symbol-only query.
- :func:`greedy`: a batch under the single-task-robot constraint (a robot
  takes at most one task): tasks in order, each to its best free robot, a
  one-round auction.
- :func:`hungarian`: the same batch assigned optimally, maximising total
  coverage (``scipy.optimize.linear_sum_assignment``). This can leave a task
  unassigned that greedy serves, when that frees a robot for a better pair.
- :func:`sequential`: the batch rule for any preference order, used for the
  SOCM's own ranking.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from .allocation import coverage  # the score every method is judged by

__all__ = ["can_do", "cosine", "coverage", "direct", "greedy", "hungarian", "oracle_sets",
           "sequential"]

_TIE = 1e-12


def oracle_sets(cov: np.ndarray) -> np.ndarray:
    """Boolean (queries x robots): the robots whose coverage is the row's best.

    Coverages within 1e-12 of the best tie. A row no robot covers at all ties
    at 0, so every robot is in its set.
    """
    return cov >= cov.max(axis=1, keepdims=True) - _TIE


def cosine(R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Cosine similarity (queries x robots) of each requirement row to each robot row.

    A zero row (no requirements, or no capabilities) has similarity 0.
    """
    R = np.asarray(R, dtype=np.float64)
    C = np.asarray(C, dtype=np.float64)
    norms = np.linalg.norm(R, axis=1, keepdims=True) * np.linalg.norm(C, axis=1)
    return np.divide(R @ C.T, norms, out=np.zeros((len(R), len(C))), where=norms > 0)


def can_do(R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Boolean (queries x robots): the robot has every required feature (any weight).

    The same test as :attr:`socm.Allocation.feasible`.
    """
    lacks = (np.asarray(R) > 0).astype(np.float64) @ (np.asarray(C) <= 0).T.astype(np.float64)
    return lacks == 0


def direct(R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Index of the robot with the largest cosine similarity to each row (ties: first)."""
    return np.argmax(cosine(R, C), axis=1)


def sequential(preferences: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
    """Tasks in order, each to the first free robot in its preference order.

    Parameters
    ----------
    preferences : int array (tasks x robots)
        Each row lists robot indices, most preferred first.
    allowed : bool array (tasks x robots), optional
        Pairs that may be assigned; a task with no allowed free robot gets -1.

    Returns
    -------
    ndarray of int, one robot index (or -1) per task.
    """
    preferences = np.asarray(preferences, dtype=np.int64)
    allowed = None if allowed is None else np.asarray(allowed, dtype=bool)
    n, m = preferences.shape
    free = np.ones(m, dtype=bool)
    out = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        for j in preferences[i]:
            if free[j] and (allowed is None or allowed[i, j]):
                out[i] = j
                free[j] = False
                break
        if not free.any():
            break
    return out


def greedy(cov: np.ndarray) -> np.ndarray:
    """One-round auction: tasks in order, each to its best free robot with coverage > 0.

    Ties go to the robot with the lower index; a task with no such robot gets -1.
    """
    cov = np.asarray(cov, dtype=np.float64)
    return sequential(np.argsort(-cov, axis=1, kind="stable"), cov > 0)


def hungarian(cov: np.ndarray) -> np.ndarray:
    """Optimal single-task-robot assignment maximising total coverage.

    Pairs with zero coverage are forbidden; tasks left without a robot (more
    tasks than robots, or only forbidden pairs) get -1. The total is the
    largest possible, even if that serves fewer tasks than another assignment
    would (one task at 1.0 beats two at 0.01 each).
    """
    cov = np.asarray(cov, dtype=np.float64)
    n, m = cov.shape
    out = np.full(n, -1, dtype=np.int64)
    if n == 0 or m == 0:
        return out
    # A forbidden pair adds 0, the same as leaving the task unassigned, so the
    # best full assignment is the best one over allowed pairs plus some forbidden
    # pairs, which are then dropped. (A large penalty on forbidden pairs would
    # instead maximise the number of tasks served first, and coverage second.)
    rows, cols = linear_sum_assignment(cov, maximize=True)
    keep = cov[rows, cols] > 0
    out[rows[keep]] = cols[keep]
    return out
