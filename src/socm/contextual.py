"""The contextual map and the robots' nested domains (paper section II.D).

After training, the roles of inputs and weights swap: every unit's weight
vector is matched (eq. 3) against the task inputs, which labels the unit with
its nearest task (the contextual map, Fig. 4), and against the robot vectors,
which hands the unit to its nearest robot (the nested domains, Fig. 5).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = ["DomainMode", "contextual_labels", "neighbourhood_recall", "pairwise_distances",
           "robot_domains"]

DomainMode = Literal["unit", "task"]
DOMAIN_MODES: tuple[str, ...] = ("unit", "task")


def pairwise_distances(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Euclidean distances between the rows of ``A`` and of ``B`` (exact differences)."""
    diff = A[:, None, :] - B[None, :, :]
    return np.sqrt(np.einsum("abd,abd->ab", diff, diff))


def contextual_labels(codebook: np.ndarray, task_inputs: np.ndarray) -> np.ndarray:
    """Index of the task input nearest to each unit's weights (ties: first task)."""
    return np.argmin(pairwise_distances(codebook, task_inputs), axis=1)


def robot_domains(codebook: np.ndarray, robot_inputs: np.ndarray, labels: np.ndarray,
                  task_bmus: np.ndarray, mode: DomainMode = "unit"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Owner of every unit and the robot distances that decided it.

    ``mode="unit"``: each unit goes to the robot vector nearest to its own
    weights. ``mode="task"``: each unit goes with its task's whole cluster, to
    the robot nearest to the weights of that task's BMU.

    Returns
    -------
    owner : ndarray of shape (units,)
    distances : ndarray of shape (units, robots)
        Distance from the weights that decide each unit to every robot vector.
    """
    if mode not in DOMAIN_MODES:
        raise ValueError(f"domain mode must be one of {', '.join(DOMAIN_MODES)}, got {mode!r}")
    reference = np.arange(len(codebook)) if mode == "unit" else task_bmus[labels]
    distances = pairwise_distances(codebook[reference], robot_inputs)
    return np.argmin(distances, axis=1), distances


def neighbourhood_recall(weights: np.ndarray, n_tasks: int, radius: float = 1.0) -> np.ndarray:
    """What each unit's neighbourhood remembers of the tasks' requirements.

    The weights are averaged over a Gaussian neighbourhood of ``radius``
    (lattice units, as in eq. 4); the attribute part, divided by the symbol
    part's total, is the neighbourhood's share of each feature: a trained input
    is ``[e_t; a_t] / n_t``, so weights that mix tasks ``t`` hold ``m_t e_t`` in
    the symbol part and ``sum_t m_t a_t`` in the attribute part, and this is
    ``sum_t m_t a_t / sum_t m_t``, the mixture of their requirement weights
    (``m_t``: each task's mass in the symbol part). Returns shape (units,
    features), values clipped to [0, 1].
    """
    rows, cols, _ = weights.shape
    gauss = [np.exp(-np.subtract.outer(np.arange(n), np.arange(n)) ** 2 / (2 * radius**2))
             for n in (rows, cols)]
    # The Gaussian is separable: smooth along rows, then along columns.
    along_rows = (gauss[0] @ weights.reshape(rows, -1)).reshape(weights.shape)
    smooth = np.matmul(gauss[1], along_rows).reshape(rows * cols, -1)
    symbol = smooth[:, :n_tasks].sum(axis=1, keepdims=True)
    share = np.divide(smooth[:, n_tasks:], symbol, out=np.zeros_like(smooth[:, n_tasks:]),
                      where=symbol > 0)
    return np.clip(share, 0.0, 1.0)
