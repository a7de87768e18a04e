"""The contextual map and the robots' nested domains (paper section II.D).

After training, the roles of inputs and weights swap: every unit's weight
vector is matched (eq. 3) against the task inputs, which labels the unit with
its nearest task (the contextual map, Fig. 4), and against the robot vectors,
which hands the unit to its nearest robot (the nested domains, Fig. 5). The
labels depend on the tasks only; the domains are rebuilt whenever the fleet
changes (:meth:`socm.SOCM.with_robots`), without retraining.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ._arrays import F64, I64
from .nearest import distances, nearest_row_per_unit
from .sparse import Matrix

__all__ = ["DOMAIN_MODES", "DomainMode", "contextual_labels", "neighbourhood_recall",
           "robot_domains"]

DomainMode = Literal["unit", "task"]
DOMAIN_MODES: tuple[str, ...] = ("unit", "task")


def contextual_labels(WT: F64, task_inputs: Matrix) -> I64:
    """Index of the task input nearest to each unit's weights (ties: first task).

    ``WT`` is the dimension-major codebook (dim, units); ``task_inputs`` dense
    or :class:`~socm.core.sparse.SparseRows`.
    """
    return nearest_row_per_unit(task_inputs, WT)


def robot_distances(WT: F64, wsq: F64, robot_inputs: Matrix) -> F64:
    """Distance from every unit's weights to every robot vector, shape (units, robots)."""
    return np.ascontiguousarray(distances(robot_inputs, WT, wsq).T)


def robot_domains(unit_distances: F64, labels: I64, task_bmus: I64, mode: DomainMode = "unit"
                  ) -> tuple[I64, F64]:
    """Owner of every unit and the robot distances that decided it.

    ``unit_distances`` is :func:`robot_distances`. ``mode="unit"``: each unit
    goes to the robot vector nearest to its own weights. ``mode="task"``: each
    unit goes with its task's whole cluster, to the robot nearest to the
    weights of that task's BMU.

    Returns
    -------
    owner : ndarray of shape (units,)
    distances : ndarray of shape (units, robots)
        Distance from the weights that decide each unit to every robot vector.
    """
    if mode not in DOMAIN_MODES:
        raise ValueError(f"domain mode must be one of {', '.join(DOMAIN_MODES)}, got {mode!r}")
    decided = unit_distances if mode == "unit" else unit_distances[task_bmus[labels]]
    return np.argmin(decided, axis=1), decided


def neighbourhood_recall(weights: F64, n_tasks: int, radius: float = 1.0) -> F64:
    """What each unit's neighbourhood remembers of the tasks' requirements.

    The weights are averaged over a Gaussian neighbourhood of ``radius``
    (lattice units, as in eq. 4); the attribute part, divided by the symbol
    part's total, is the neighbourhood's share of each feature: a trained input
    is ``[e_t; a_t] / n_t``, so weights that mix tasks ``t`` hold ``m_t e_t`` in
    the symbol part and ``sum_t m_t a_t`` in the attribute part, and this is
    ``sum_t m_t a_t / sum_t m_t``, the mixture of their requirement weights
    (``m_t``: each task's mass in the symbol part). Returns shape (units,
    features), values clipped to [0, 1].

    Smoothing is linear, so the symbol part is summed over tasks before it is
    smoothed: only (units x features) numbers are ever held.
    """
    rows, cols, _ = weights.shape
    gauss: list[F64] = [
        np.exp(-np.subtract.outer(np.arange(n), np.arange(n)) ** 2 / (2 * radius**2))
        for n in (rows, cols)]

    def smooth(part: F64) -> F64:  # separable: along rows, then columns
        along_rows = (gauss[0] @ part.reshape(rows, -1)).reshape(part.shape)
        smoothed: F64 = np.matmul(gauss[1], along_rows).reshape(rows * cols, -1)
        return smoothed

    symbol = smooth(weights[:, :, :n_tasks].sum(axis=2, keepdims=True))
    attributes = smooth(np.ascontiguousarray(weights[:, :, n_tasks:]))
    share = np.divide(attributes, symbol, out=np.zeros_like(attributes), where=symbol > 0)
    return np.clip(share, 0.0, 1.0)
