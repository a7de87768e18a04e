"""The batch map's compiled parts (Kohonen 2013; ``SelfOrganizingMap._fit_batch`` holds
the rest): each unit's sum of the inputs mapped to it, and the mean distance of
the inputs to BMUs already found (eq. 10), which also records the online rule's
quantization error on sparse inputs. The BMUs come from ``nearest``.
"""

from __future__ import annotations

import math

import numpy as np

from .._arrays import F64, I64
from ._common import _row, njit


@njit(nogil=True)
def unit_sums(Q: F64, indptr: I64, indices: I64, bmu: I64, units: int, k0: int, k1: int
              ) -> F64:
    """Per-unit sum of the inputs mapped to it, dimensions ``k0..k1-1``, in input order."""
    sums = np.zeros((units, k1 - k0))
    n = bmu.shape[0]
    for i in range(n):
        cols, vals = _row(Q, indptr, indices, i)
        u = bmu[i]
        for p in range(cols.shape[0]):
            k = cols[p]
            if k0 <= k < k1:
                sums[u, k - k0] += vals[p]
    return sums


@njit(nogil=True)
def mean_distance_to(Q: F64, indptr: I64, indices: I64, WT: F64, bmu: I64) -> float:
    """Mean of ``||x_i - w_bmu_i||`` (eq. 10 with the BMUs given), summed in order."""
    dim = WT.shape[0]
    total = 0.0
    for i in range(bmu.shape[0]):
        cols, vals = _row(Q, indptr, indices, i)
        b = bmu[i]
        s = 0.0
        p = 0
        for k in range(dim):
            x = 0.0
            if p < cols.shape[0] and cols[p] == k:
                x = vals[p]
                p += 1
            t = x - WT[k, b]
            s += t * t
        total += math.sqrt(s)
    mean: float = total / bmu.shape[0]
    return mean
