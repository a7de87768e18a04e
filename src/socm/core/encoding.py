"""Input vectors of the SOCM (paper section II.B, equation 2).

A vector is a symbol code (one-hot over the tasks) joined to an attribute
code (one entry per feature: the requirement or capability weight, 1 or 0 for
binary scenarios), normalised to unit length::

    x = [x_s; x_a] = [x_s; 0] + [0; x_a]          (eq. 2)

Robots and requirement-only queries have a zero symbol code; symbol-only
queries have a zero attribute code. The vectors are mostly zeros, so the
model holds them as :class:`~socm.core.sparse.SparseRows`; the dense forms
are the same numbers.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import F64
from .names import unknown
from .scenario import Robot, Scenario
from .sparse import CHUNK, Matrix, SparseRows, dense

#: Input matrices up to this many entries are held dense (fastest when small); larger
#: ones as sparse rows, which cost their nonzeros only. Same numbers either way.
DENSE_ENTRIES = 1 << 24

__all__ = [
    "attribute_code",
    "capability_matrix",
    "normalize_rows",
    "requirement_matrix",
    "robot_input_rows",
    "robot_inputs",
    "symbol_code",
    "task_index",
    "task_input_rows",
    "task_inputs",
]


def normalize_rows(X: ArrayLike) -> F64:
    """Scale each row to unit Euclidean length; zero rows stay zero."""
    X = np.asarray(X, dtype=np.float64)
    with np.errstate(over="ignore"):  # what np.linalg.norm computes, minus its overhead
        norms = np.sqrt(np.add.reduce(X * X, axis=-1, keepdims=True))
    out: F64 = np.divide(X, norms, out=np.zeros_like(X), where=norms > 0)
    if ((norms >= 1e-150) & (norms <= 1e150)).all():
        return out  # no zero row, and none under- or overflowed: the usual case
    # A nonzero finite row whose sum of squares under- or overflowed (norm below
    # ~1e-154 or above ~1e154): scale it by its largest entry first.
    bad = ((X != 0).any(axis=-1, keepdims=True) & np.isfinite(X).all(axis=-1, keepdims=True)
           & ~((norms >= 1e-150) & (norms <= 1e150)))
    if bad.any():
        peak = np.max(np.abs(X), axis=-1, keepdims=True)
        scaled = np.divide(X, peak, out=np.zeros_like(X), where=bad)
        out = np.where(bad, normalize_rows(scaled), out)
    return out


def _weights_matrix(names: Sequence[str], sets: Sequence[Mapping[str, float]]) -> F64:
    column = {name: j for j, name in enumerate(names)}
    out = np.zeros((len(sets), len(column)))
    for i, weights in enumerate(sets):
        for name, w in weights.items():
            out[i, column[name]] = w
    return out


def requirement_matrix(scenario: Scenario) -> F64:
    """Task x feature requirement weights (Table I for the paper)."""
    return _weights_matrix(scenario.feature_names, [t.requires for t in scenario.tasks])


def capability_matrix(scenario: Scenario | Sequence[Robot], features: Sequence[str] = ()
                      ) -> F64:
    """Robot x feature capability weights (Table II for the paper); from a scenario, or
    from robots and the feature names."""
    if isinstance(scenario, Scenario):
        return capability_matrix(scenario.robots, scenario.feature_names)
    return _weights_matrix(features, [r.capabilities for r in scenario])


def _input_rows(symbols: int, attributes: F64, diagonal: bool) -> Matrix:
    """``normalize_rows([S | attributes])``, ``S`` the identity (``diagonal``) or 0:
    dense up to :data:`DENSE_ENTRIES` entries, else sparse rows built a block at a
    time, each row normalised exactly as the dense matrix's would be (same sums,
    same bits) without the whole of it ever being held."""
    n = len(attributes)
    if n * (symbols + attributes.shape[1]) <= DENSE_ENTRIES:
        symbol_code = np.eye(n) if diagonal else np.zeros((n, symbols))
        return normalize_rows(np.hstack([symbol_code, attributes]))

    def blocks() -> Iterator[F64]:
        for start in range(0, n, CHUNK):
            stop = min(n, start + CHUNK)
            block = np.zeros((stop - start, symbols + attributes.shape[1]))
            if diagonal:
                block[np.arange(stop - start), np.arange(start, stop)] = 1.0
            block[:, symbols:] = attributes[start:stop]
            yield normalize_rows(block)

    return SparseRows.from_chunks(blocks(), symbols + attributes.shape[1])


def task_input_rows(scenario: Scenario) -> Matrix:
    """The training inputs: one unit vector ``[x_s; x_a]`` per task (eq. 2), dense or
    sparse by size (see :func:`_input_rows`); the kernels read either."""
    return _input_rows(len(scenario.tasks), requirement_matrix(scenario), True)


def robot_input_rows(scenario: Scenario, capabilities: F64 | None = None) -> Matrix:
    """One unit vector ``[0; x_a]`` per robot: a zero symbol code (section II.D).
    ``capabilities``: the scenario's :func:`capability_matrix`, when it is at hand."""
    C = capability_matrix(scenario) if capabilities is None else capabilities
    return _input_rows(len(scenario.tasks), C, False)


def task_inputs(scenario: Scenario) -> F64:
    """The training inputs as a dense (tasks, tasks + features) matrix."""
    return dense(task_input_rows(scenario))


def robot_inputs(scenario: Scenario) -> F64:
    """The robot vectors as a dense (robots, tasks + features) matrix."""
    return dense(robot_input_rows(scenario))


def task_index(scenario: Scenario, task_id: str) -> int:
    """Position of ``task_id``, or an ``unknown_task`` error with a suggestion."""
    ids = scenario.task_ids
    try:
        return ids.index(task_id)
    except ValueError:
        raise unknown("task", task_id, ids) from None


def symbol_code(scenario: Scenario, task_id: str) -> F64:
    """The symbol-only query for ``task_id``: ``[x_s; 0]`` (already unit length)."""
    x = np.zeros(len(scenario.tasks) + len(scenario.features))
    x[task_index(scenario, task_id)] = 1.0
    return x


def attribute_code(scenario: Scenario, requires: Mapping[str, float]) -> F64:
    """The attribute code ``x_a`` of a set of requirement weights (not normalised)."""
    code: F64 = _weights_matrix(scenario.feature_names, [requires])[0]
    return code
