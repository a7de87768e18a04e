"""What the kernel modules share: the caching ``njit``, the block size, the query-row
readers, the BMU's tie rule (eq. 3: ties to the lowest index), and the robot
ranking's rounding, narrowing and its last keys with their tie-breaks (section
III, extended), written once for the associative keys (``keys``) and the cue keys
(``cues``).

The compiled code is cached on disk: only the first process pays for
compilation (``_compiled_cache`` finds a writable place, or turns the cache
off). ``nogil=True`` lets threads train several maps at once. numba checks a
cached kernel against its own file only: after editing this module, delete the
kernels' ``__pycache__/*.nbi``/``*.nbc`` files, or the other modules keep the
old code inlined from here.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from .._arrays import F64, I64, Bools
from .._compiled_cache import cache_compiled_code

#: numba's njit, caching compiled code where it can. (numba ships its types: a kernel
#: keeps its annotated signature, which mypy checks at every call.)
njit = functools.partial(numba.njit, cache=cache_compiled_code())

#: Rows a parallel kernel hands each thread at a time.
_BLOCK = 1024


@njit(nogil=True)
def _argmin(d: F64) -> int:
    """Index of the smallest entry; ties go to the lowest index (eq. 3)."""
    best = 0
    for u in range(1, d.shape[0]):
        if d[u] < d[best]:
            best = u
    return best


# -- query rows ------------------------------------------------------------------------
# Queries come as a dense matrix (``indptr`` empty, ``indices`` = 0..dim-1) or as CSR
# rows (``Q`` the values as one row, ``indptr``/``indices`` their rows and columns),
# as ``socm.core.sparse.kernel_rows`` gives them; zeros are skipped either way, so
# both do the same arithmetic in the same order.


@njit(nogil=True, inline="always")
def _row(Q: F64, indptr: I64, indices: I64, i: int) -> tuple[I64, F64]:
    """Row ``i`` of the queries as (columns, values)."""
    if indptr.shape[0] == 0:
        return indices, Q[i]
    return indices[indptr[i]:indptr[i + 1]], Q[0, indptr[i]:indptr[i + 1]]


@njit(nogil=True, inline="always")
def _n_rows(Q: F64, indptr: I64) -> int:
    n: int = Q.shape[0] if indptr.shape[0] == 0 else indptr.shape[0] - 1
    return n


# -- ranking robots: keys compared in order, each deciding only where the ones before tie
#: The keys per robot, compared in this order (``socm.core.allocation``).
N_KEYS = 5


@njit(nogil=True)
def _round(x: float, scale: float) -> float:
    """``numpy.round(x, decimals)`` with ``scale = 10.0 ** decimals``: the same steps."""
    rounded: float = np.rint(x * scale) / scale
    return rounded


@njit(nogil=True)
def _keep_best(key: F64, alive: Bools) -> int:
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


@njit(nogil=True, inline="always")
def _spare_key(S: F64, i: int, rec: F64, C: F64, demand: F64, weighted: bool, r: int,
               scale: float) -> float:
    """Keys 2 and 3: robot ``r``'s capability beyond what is stated and recalled (all of
    a feature neither states nor recalls, what exceeds a stated need), each feature
    counted once (2) or at the tasks' demand for it (3)."""
    c = 0.0
    for f in range(C.shape[1]):
        if S[i, f] > 0:
            extra = max(C[r, f] - S[i, f], 0.0)
        elif rec[f] > 0:
            extra = 0.0
        else:
            extra = C[r, f]
        c += extra * demand[f] if weighted else extra
    return _round(c, scale)


# Keys 0 and 1 are each method's own coverage (``keys``, ``cues``); keys 2-4 are the
# same for both: the capability a robot has beyond the query ``X[j]`` and what it
# recalls (``rec``), plain and at the tasks' demand (:func:`_spare_key`), then the map
# distance from unit ``b``. Their tie-breaks are written here once. (Arrays, not a
# callback over a tuple of them: numba counts references to each array a tuple
# hands out, which made a batch two to three times slower; and the full keys write
# keys 2-4 in place, which a helper writing them made 5-7% slower.)
@njit(nogil=True, inline="always")
def _break_ties(X: F64, j: int, rec: F64, C: F64, demand: F64, dist: F64, b: int, scale: float,
                key: F64, alive: Bools) -> None:
    """Narrow the robots keys 0 and 1 leave tied (``alive``) by keys 2-4, each key
    computed only for the robots the keys before it leave tied."""
    for r in range(key.shape[0]):
        if alive[r]:
            key[r] = _spare_key(X, j, rec, C, demand, False, r, scale)
    if _keep_best(key, alive) > 1:
        for r in range(key.shape[0]):
            if alive[r]:
                key[r] = _spare_key(X, j, rec, C, demand, True, r, scale)
        if _keep_best(key, alive) > 1:
            for r in range(key.shape[0]):
                key[r] = dist[b, r]
            _keep_best(key, alive)


@njit(nogil=True, inline="always")
def _first_alive(alive: Bools) -> int:
    """The lowest robot index still tied: full ties go to it (the first of ``lexsort``)."""
    for r in range(alive.shape[0]):
        if alive[r]:
            return r
    return -1  # no key compared equal to itself (NaN)
