"""Every nearest-unit question, through one compiled kernel (eq. 3).

BMUs of queries and inputs, the contextual labels (each unit's nearest task),
the robot domains (each unit's nearest robot), ``transform`` and the
topographic error's two best units all go through
``_kernels.nearest``'s ``nearest_units``/``nearest_rows``/``row_scores``: scores
``||w||^2 - 2 x.w`` accumulated over a row's nonzero entries, a block of rows
at a time. Nothing holds a (units x rows x dim) array; sparse rows (the map's
inputs) cost their nonzeros, not their width.

The codebook is passed dimension-major, ``WT`` of shape (dim, units), as the
map holds it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._arrays import F64, I64
from ._lazy import lazy_module
from .sparse import Matrix, SparseRows, kernel_rows

if TYPE_CHECKING:
    from ._kernels import nearest as _nearest_kernels
else:
    _nearest_kernels = lazy_module("socm.core._kernels.nearest")

__all__ = ["best_units", "distances", "nearest_row_per_unit"]

#: Scores held at once by :func:`distances` (rows x units), 32 MB of float64.
_BLOCK_SCORES = 1 << 22


def best_units(X: Matrix, WT: F64, wsq: F64, normalize: bool = False, k: int = 1) -> I64:
    """Flat index of each row's best-matching unit, shape (n,) (``k=2``: (n, 2), the
    two best). See ``_kernels.nearest.nearest_units``."""
    out = _nearest_kernels.nearest_units(*kernel_rows(X), WT, wsq, normalize, k)
    return out[:, 0] if k == 1 else out


def distances(X: Matrix, WT: F64, wsq: F64 | None = None) -> F64:
    """Euclidean distance of every row of ``X`` to every unit, shape (n, units).

    With ``wsq`` (the units' squared norms) from the scores
    ``||x||^2 - 2 x.w + ||w||^2``, which cost a row's nonzeros; without it,
    from exact differences over every dimension, exact to rounding even near
    zero distance.
    """
    Q, indptr, indices = kernel_rows(X)
    n, units = (len(X) if isinstance(X, SparseRows) else X.shape[0]), WT.shape[1]
    out = np.empty((n, units))
    step = max(1, _BLOCK_SCORES // max(units, 1))
    for start in range(0, n, step):
        stop = min(n, start + step)
        if wsq is None:
            _nearest_kernels.row_sq_distances(Q, indptr, indices, WT, start, stop, out[start:stop])
        else:
            _nearest_kernels.row_scores(Q, indptr, indices, WT, wsq, start, stop, out[start:stop])
    if wsq is not None:
        out += (X.squared_norms() if isinstance(X, SparseRows)
                else np.einsum("nd,nd->n", X, X))[:, None]
        np.maximum(out, 0.0, out=out)  # rounding can take a zero distance a hair below 0
    return np.sqrt(out, out=out)


def nearest_row_per_unit(X: Matrix, WT: F64) -> I64:
    """For every unit, the index of the nearest row of ``X`` (ties: the first row)."""
    xsq = X.squared_norms() if isinstance(X, SparseRows) else np.einsum("nd,nd->n", X, X)
    return _nearest_kernels.nearest_rows(*kernel_rows(X), WT, xsq)
