"""Input vectors of the SOCM (paper section II.B, equation 2).

A vector is a symbol code (one-hot over the tasks) joined to an attribute
code (one entry per feature: the requirement or capability weight, 1 or 0 for
binary scenarios), normalised to unit length::

    x = [x_s; x_a] = [x_s; 0] + [0; x_a]          (eq. 2)

Robots and requirement-only queries have a zero symbol code; symbol-only
queries have a zero attribute code.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from .errors import InputError, suggest
from .scenario import Scenario

__all__ = [
    "attribute_code",
    "normalize_rows",
    "requirement_matrix",
    "requirement_weights",
    "robot_inputs",
    "symbol_code",
    "task_index",
    "task_inputs",
]


def normalize_rows(X: np.ndarray) -> np.ndarray:
    """Scale each row to unit Euclidean length; zero rows stay zero."""
    X = np.asarray(X, dtype=np.float64)
    with np.errstate(over="ignore"):
        norms = np.linalg.norm(X, axis=-1, keepdims=True)
    out = np.divide(X, norms, out=np.zeros_like(X), where=norms > 0)
    # A nonzero finite row whose sum of squares under- or overflowed (norm below
    # ~1e-154 or above ~1e154): scale it by its largest entry first.
    bad = ((X != 0).any(axis=-1, keepdims=True) & np.isfinite(X).all(axis=-1, keepdims=True)
           & ~((norms >= 1e-150) & (norms <= 1e150)))
    if bad.any():
        peak = np.max(np.abs(X), axis=-1, keepdims=True)
        scaled = np.divide(X, peak, out=np.zeros_like(X), where=bad)
        out = np.where(bad, normalize_rows(scaled), out)
    return out


def _weights_matrix(scenario: Scenario, sets: Sequence[Mapping[str, float]]) -> np.ndarray:
    column = {name: j for j, name in enumerate(scenario.feature_names)}
    out = np.zeros((len(sets), len(column)))
    for i, weights in enumerate(sets):
        for name, w in weights.items():
            out[i, column[name]] = w
    return out


def requirement_matrix(scenario: Scenario) -> np.ndarray:
    """Task x feature requirement weights (Table I for the paper)."""
    return _weights_matrix(scenario, [t.requires for t in scenario.tasks])


def capability_matrix(scenario: Scenario) -> np.ndarray:
    """Robot x feature capability weights (Table II for the paper)."""
    return _weights_matrix(scenario, [r.capabilities for r in scenario.robots])


def task_inputs(scenario: Scenario) -> np.ndarray:
    """The training inputs: one unit vector ``[x_s; x_a]`` per task (eq. 2)."""
    symbols = np.eye(len(scenario.tasks))
    return normalize_rows(np.hstack([symbols, requirement_matrix(scenario)]))


def robot_inputs(scenario: Scenario) -> np.ndarray:
    """One unit vector ``[0; x_a]`` per robot: a zero symbol code (section II.D)."""
    caps = capability_matrix(scenario)
    return normalize_rows(np.hstack([np.zeros((len(caps), len(scenario.tasks))), caps]))


def _some(names: list[str], shown: int = 20) -> str:
    """Names for an error message: all of a short list, the first ``shown`` of a long one."""
    more = len(names) - shown
    return ", ".join(names[:shown]) + (f" ... ({more} more)" if more > 0 else "")


def task_index(scenario: Scenario, task_id: str) -> int:
    """Position of ``task_id``, or an :class:`InputError` with a suggestion."""
    ids = scenario.task_ids
    try:
        return ids.index(task_id)
    except ValueError:
        raise InputError(f"unknown task '{task_id}'{suggest(task_id, ids)}; "
                         f"known tasks: {_some(ids)}") from None


def symbol_code(scenario: Scenario, task_id: str) -> np.ndarray:
    """The symbol-only query for ``task_id``: ``[x_s; 0]`` (already unit length)."""
    x = np.zeros(len(scenario.tasks) + len(scenario.features))
    x[task_index(scenario, task_id)] = 1.0
    return x


def requirement_weights(scenario: Scenario,
                        requires: Iterable[str] | Mapping[str, float]) -> dict[str, float]:
    """Check a query's requirements against the scenario's features.

    ``requires`` is a list of feature names (weight 1 each) or a mapping
    feature -> weight in (0, 1].
    """
    known = scenario.feature_names
    items = requires.items() if isinstance(requires, Mapping) else ((f, 1.0) for f in requires)
    weights: dict[str, float] = {}
    for name, w in items:
        name = str(name).strip()
        if name not in known:
            raise InputError(f"unknown feature '{name}'{suggest(name, known)}; "
                             f"known features: {_some(known)}")
        if not (isinstance(w, int | float) and 0 < w <= 1):
            raise InputError(f"weight of '{name}' must be in (0, 1], got {w!r}")
        weights[name] = float(w)
    if not weights:
        raise InputError("a requirements query must name at least one feature")
    return weights


def attribute_code(scenario: Scenario, requires: Mapping[str, float]) -> np.ndarray:
    """The attribute code ``x_a`` of a set of requirement weights (not normalised)."""
    return _weights_matrix(scenario, [requires])[0]
