"""Rows held sparse: the map's inputs are a one-hot symbol and a few attributes.

:class:`SparseRows` is the compressed-sparse-row layout (``indptr``,
``indices``, ``data``), just what the compiled kernels read; nothing else of a
sparse-matrix library is needed, so none is imported on the core's path.
:func:`kernel_rows` gives the kernels' view of either kind of matrix.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import F64, I64

__all__ = ["Matrix", "SparseRows", "dense", "dense_row", "kernel_rows", "take_rows"]

#: Rows densified at a time when a sparse matrix is built from dense pieces.
CHUNK = 1024


@dataclass(frozen=True)
class SparseRows:
    """An (n, dim) matrix in CSR form: row ``i`` is ``data[indptr[i]:indptr[i + 1]]``
    at columns ``indices[...]`` (ascending)."""

    indptr: I64
    indices: I64
    data: F64
    dim: int

    @classmethod
    def from_dense(cls, X: ArrayLike) -> SparseRows:
        X = np.asarray(X, dtype=np.float64)
        return cls.from_chunks([X], X.shape[1])

    @classmethod
    def from_chunks(cls, chunks: Iterable[F64], dim: int) -> SparseRows:
        """From dense row blocks, each dropped once its nonzeros are taken."""
        counts: list[I64] = [np.zeros(1, np.int64)]
        indices: list[I64] = []
        data: list[F64] = []
        for X in chunks:
            rows, cols = np.nonzero(X)
            counts.append(np.bincount(rows, minlength=len(X)).astype(np.int64))
            indices.append(cols.astype(np.int64))
            data.append(X[rows, cols])
        return cls(np.cumsum(np.concatenate(counts)),
                   np.concatenate(indices or [np.zeros(0, np.int64)]).astype(np.int64),
                   np.concatenate(data or [np.zeros(0)]).astype(np.float64), int(dim))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.indptr) - 1, self.dim

    def __len__(self) -> int:
        return len(self.indptr) - 1

    def row(self, i: int) -> F64:
        """Row ``i`` as a dense vector."""
        out = np.zeros(self.dim)
        lo, hi = self.indptr[i], self.indptr[i + 1]
        out[self.indices[lo:hi]] = self.data[lo:hi]
        return out

    def take(self, rows: ArrayLike) -> SparseRows:
        """The rows ``rows`` (repeats allowed), in that order."""
        rows = np.asarray(rows, dtype=np.int64)
        lo, hi = self.indptr[rows], self.indptr[rows + 1]
        picked = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi, strict=True)]
                                or [np.zeros(0, np.int64)]).astype(np.int64)
        return SparseRows(np.concatenate([[0], np.cumsum(hi - lo)]).astype(np.int64),
                          self.indices[picked], self.data[picked], self.dim)

    def toarray(self) -> F64:
        out = np.zeros(self.shape)
        rows = np.repeat(np.arange(len(self)), np.diff(self.indptr))
        out[rows, self.indices] = self.data
        return out

    def squared_norms(self) -> F64:
        """``||row||^2`` of every row, summed in column order."""
        rows = np.repeat(np.arange(len(self)), np.diff(self.indptr))
        # (numpy's stubs type bincount as counts, whatever the weights: these are floats)
        return cast(F64, np.bincount(rows, weights=self.data * self.data, minlength=len(self)))


#: A matrix of rows held dense or sparse (the kernels read either: :func:`kernel_rows`).
Matrix = F64 | SparseRows


def dense(X: Matrix) -> F64:
    """``X`` as a dense matrix (a copy only when it is sparse)."""
    return X.toarray() if isinstance(X, SparseRows) else X


def take_rows(X: Matrix, rows: ArrayLike) -> Matrix:
    """Rows ``rows`` of a dense or sparse matrix, in the same form."""
    return X.take(rows) if isinstance(X, SparseRows) else X[np.asarray(rows, dtype=np.int64)]


def dense_row(X: Matrix, i: int) -> F64:
    """Row ``i`` of a dense or sparse matrix as a dense vector (a copy)."""
    return X.row(i) if isinstance(X, SparseRows) else np.array(X[i])


_DENSE = np.zeros(0, dtype=np.int64)


def kernel_rows(X: Matrix) -> tuple[F64, I64, I64]:
    """``(Q, indptr, indices)`` as the kernels read rows: the CSR values as one row and
    their ``indptr``/``indices``, or a dense matrix with an empty ``indptr`` and
    ``indices`` its column numbers."""
    if isinstance(X, SparseRows):
        return X.data[None, :], X.indptr, X.indices
    return X, _DENSE, np.arange(X.shape[1], dtype=np.int64)
