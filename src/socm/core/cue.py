"""Pattern completion: what a cue (some of a task's requirements) most likely asks for.

A cue says "these are some of the requirements". The model completes it from
what it learned, the task catalogue, with one explicit model of how a cue
comes about:

- each requirement of the meant task ``t`` is stated or left out
  independently, with an unknown probability ``p`` (uniform on [0, 1]), so
  stating ``a`` of its requirements and leaving out ``b`` has likelihood
  ``integral p^a (1 - p)^b dp = a! b! / (a + b + 1)!``;
- a stated feature ``t`` does not require is a slip, with probability
  ``1 / features`` (any one of the catalogue's features), once per such
  feature;
- a cue says "some of": one that leaves nothing of ``t`` out is as unlikely
  as a slip (a complete list is asked as ``requires``).

With a uniform prior over the learned tasks this gives each task a posterior
probability (the ``candidates``). The completion of the cue is what it states,
plus every other feature weighted by the posterior-expected requirement
weight (the ``recalled`` shares). A robot is then chosen for being most
probably one of the best-coverage robots of the task meant, then for its
expected coverage of it. What it lacks (``missing``, ``feasible``, and what
the ``refuse`` and ``coalition`` policies act on) is judged on the stated
features and those the task meant more likely than not requires
(:meth:`CueModel.likely`), not on every recalled share.

Why not a missing-value BMU search on the map with recall around it, as a
SOM would complete a pattern? Measured (``benchmarks/bench_cue_rules.py``),
the map's units blend the tasks they sit between, and on the lattice of eq. 1
some tasks label no unit at all (12% of them over the bench's scenarios, a
third at 100 tasks), so recall from units reaches 0.84 agreement on
half-hidden cues of the generated scenarios where this rule reaches 0.99,
and 0.84 where it reaches 0.99 on noisy ones. The map still places a cue: its
BMU is that of the task it most likely means (``socm show --cue`` draws it,
and frames the units of the likely tasks).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import F64, I64, Bools
from ._lazy import lazy_module
from .allocation import DECIMALS, RECALL_FLOOR

if TYPE_CHECKING:
    from ._kernels import cues as _cue_kernels
else:
    _cue_kernels = lazy_module("socm.core._kernels.cues")

__all__ = ["CueModel", "FleetArgs"]

#: The likelihood's tables: presence, sizes, log-factorials and the log slip probability.
Tables = tuple[Bools, I64, F64, float]
#: The arguments of ``_kernels.cues.cue_keys``/``cue_top`` after the cues
#: (:meth:`CueModel.fleet_args`).
FleetArgs = tuple[Bools, I64, F64, float, F64, F64, F64, I64, F64, F64, F64, float, int]


class CueModel:
    """The task catalogue as pattern completion reads it: requirement weights ``R``
    (tasks x features), their presence, sizes and the likelihood's tables."""

    def __init__(self, R: ArrayLike) -> None:
        self.R = np.ascontiguousarray(R, dtype=np.float64)
        self.present = self.R > 0
        self.sizes = self.present.sum(axis=1).astype(np.int64)
        n_features = self.R.shape[1]
        self.log_slip = math.log(1.0 / n_features)
        # log k! for k up to features + 1: a! b! / (a + b + 1)! by lookup
        self.log_factorial = np.array([math.lgamma(k + 1) for k in range(n_features + 2)])

    def _tables(self) -> Tables:
        return self.present, self.sizes, self.log_factorial, self.log_slip

    def posterior(self, S: ArrayLike) -> F64:
        """P(task | cue) for each cue row of ``S`` (weights; > 0 is stated), shape
        (cues, tasks)."""
        return _cue_kernels.cue_posteriors(np.ascontiguousarray(S, dtype=np.float64),
                                           *self._tables())

    def completion(self, S: ArrayLike, posterior: F64) -> F64:
        """The cues completed: stated weights where stated, elsewhere the expected
        requirement weight of the task meant, kept where it reaches the recall floor."""
        expected = posterior @ self.R
        S = np.asarray(S, dtype=np.float64)
        recalled = np.where((S <= 0) & (expected >= RECALL_FLOOR), expected, 0.0)
        return np.where(S > 0, S, recalled)

    def likely(self, S: ArrayLike, posterior: F64) -> F64:
        """What a cue's robot is judged on (``missing``, ``feasible``, the policies):
        the stated weights, and each other feature the task meant more likely than not
        requires, at the weight it requires when it does (its expected weight given
        that it is required). A recalled share of a few percent is no requirement."""
        required = posterior @ self.present
        given = posterior @ self.R / np.maximum(required, 1e-300)
        S = np.asarray(S, dtype=np.float64)
        return np.where(S > 0, S, np.where(required > 0.5, given, 0.0))

    def fleet_args(self, best: F64, cover: F64, task_bmus: I64, dist: F64, C: F64, demand: F64
                   ) -> FleetArgs:
        """The arguments of ``_kernels.cues.cue_keys``/``cue_top`` after the cues: what each
        robot achieves on each task (``best``: one of its best-coverage robots,
        ``cover``: coverage), the tasks' BMUs, the robot distances, capabilities and
        demand."""
        return (*self._tables(), best, cover, self.R, task_bmus, dist, C, demand,
                RECALL_FLOOR, DECIMALS)
