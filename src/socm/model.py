"""The Self-Organizing Contextual Map: scenario -> vectors -> map -> domains -> allocation."""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cached_property
from pathlib import Path

import numpy as np

from . import _kernels
from .allocation import (
    DECIMALS,
    METHODS,
    POLICIES,
    RECALL_FLOOR,
    Allocation,
    BatchAllocation,
    coverage,
    demand_of,
    rank_associative,
    recalled_requirements,
    split_coverage,
)
from .contextual import DomainMode, contextual_labels, neighbourhood_recall, robot_domains
from .encoding import (
    attribute_code,
    capability_matrix,
    normalize_rows,
    requirement_matrix,
    requirement_weights,
    robot_inputs,
    symbol_code,
    task_index,
    task_inputs,
)
from .errors import InputError, check_choice
from .modelfile import ModelFile
from .scenario import Scenario, load_scenario
from .som import SelfOrganizingMap, _not_fitted, lattice_shape
from .teams import smallest_team

__all__ = ["SOCM"]


class SOCM(ModelFile):
    """Task allocation with a Self-Organizing Contextual Map.

    Parameters
    ----------
    rows, cols : int or None
        Lattice size; ``None`` applies the sizing rule of eq. 1 (8 x 8 for the paper).
    iterations, sigma0, eta0 : int, float, float
        ``N``, the initial radius and the initial learning rate (eqs. 6-9).
    random_state : int, numpy.random.Generator or None
        Seed of the map's generator.
    domains : {"unit", "task"}
        How units are handed to robots. ``"unit"`` (default, the paper's
        nested domains): each unit to the robot vector nearest to its own
        weights. ``"task"``: each task's cluster to the robot nearest to the
        weights of the task's BMU.
    qe_interval : int or None
        Iterations between recorded quantization errors (Fig. 3). ``None``:
        every 50 iterations, or every ``4 x tasks`` when that is more, so that
        recording (one pass over all inputs) never costs more than a quarter
        of the training.
    algorithm : {"online", "batch"}
        The map's training rule: the paper's online updates (default), or
        Kohonen's batch map with ``iterations`` epochs (see
        :class:`~socm.som.SelfOrganizingMap`).

    Attributes
    ----------
    scenario_ : Scenario
    map_ : SelfOrganizingMap
    task_bmus_ : ndarray (tasks,)
        Flat BMU of every task input: the feature map (Fig. 2).
    labels_ : ndarray (units,)
        Task index of every unit: the contextual map (Fig. 4).
    domains_ : ndarray (units,)
        Robot index of every unit: the nested domains (Fig. 5).
    """

    def __init__(self, rows=None, cols=None, iterations=2000, sigma0=5.0, eta0=0.1,
                 random_state=None, domains: DomainMode = "unit", qe_interval=None,
                 algorithm="online"):
        self.rows = rows
        self.cols = cols
        self.iterations = iterations
        self.sigma0 = sigma0
        self.eta0 = eta0
        self.random_state = random_state
        self.domains = domains
        self.qe_interval = qe_interval
        self.algorithm = algorithm

    def get_params(self) -> dict:
        return {k: getattr(self, k) for k in ("rows", "cols", "iterations", "sigma0", "eta0",
                                              "random_state", "domains", "qe_interval",
                                              "algorithm")}

    def make_map(self, scenario: Scenario) -> SelfOrganizingMap:
        """The untrained map for ``scenario``; an unset lattice is sized by eq. 1
        with ``Obs`` = tasks x features (130 -> 8 x 8 for the paper)."""
        params = self.get_params()
        del params["domains"]
        if self.rows is None and self.cols is None:
            params["rows"], params["cols"] = lattice_shape(
                len(scenario.tasks) * len(scenario.features))
        if self.qe_interval is None:
            params["qe_interval"] = max(50, 4 * len(scenario.tasks))
        return SelfOrganizingMap(**params)

    def fit(self, scenario: Scenario | str | Path,
            progress: Callable[[int, int], None] | None = None,
            sample: np.ndarray | None = None) -> SOCM:
        """Learn the tasks of ``scenario`` and build the contextual map and domains.

        ``sample`` (task indices, repeats allowed) trains on those tasks only, as
        for a bootstrap resample; the contextual map still labels every task.
        """
        scenario = load_scenario(scenario)
        self.scenario_ = scenario
        self.map_ = self.train_map(scenario, progress, sample)
        return self._build()

    def train_map(self, scenario: Scenario, progress: Callable[[int, int], None] | None = None,
                  sample: np.ndarray | None = None) -> SelfOrganizingMap:
        """The feature map alone, trained as :meth:`fit` trains it (this model is not
        changed): what ensemble members train in parallel."""
        X = task_inputs(scenario)
        train = X if sample is None else X[np.asarray(sample, dtype=np.int64)]
        return self.make_map(scenario).fit(train, progress=progress)

    @classmethod
    def from_weights(cls, scenario: Scenario, weights: np.ndarray,
                     qe_history: np.ndarray | None = None, **params) -> SOCM:
        """A fitted model from trained weights (rows, cols, dim), e.g. read from a file."""
        model = cls(**params)
        som = model.make_map(scenario)
        som.weights_ = np.asarray(weights, dtype=np.float64)
        som.qe_history_ = np.asarray([] if qe_history is None else qe_history, dtype=np.float64)
        som.n_features_in_ = som.weights_.shape[2]
        model.scenario_ = scenario
        model.map_ = som
        return model._build()

    def _build(self, X: np.ndarray | None = None) -> SOCM:
        """Contextual map and domains from the trained weights (section II.D)."""
        X = self._task_inputs = task_inputs(self.scenario_) if X is None else X
        W = self.map_.codebook_
        self._wT = np.ascontiguousarray(W.T)
        self._wsq = np.einsum("ud,ud->u", W, W)
        self.task_bmus_ = self._best_units(X)
        self.labels_ = contextual_labels(W, X)
        self.domains_, self._robot_distances = robot_domains(
            W, robot_inputs(self.scenario_), self.labels_, self.task_bmus_, self.domains)
        self._requirements = requirement_matrix(self.scenario_)
        self._capabilities = capability_matrix(self.scenario_)
        self._demand = demand_of(self._requirements)
        self.__dict__.pop("_recall", None)  # recomputed on first use, from these weights
        return self

    @cached_property
    def _recall(self) -> np.ndarray:
        """Each unit's neighbourhood share of every feature (associative recall)."""
        return neighbourhood_recall(self.map_.weights_, len(self.scenario_.tasks))

    def with_domains(self, mode: DomainMode) -> SOCM:
        """A copy of this fitted model with its domains rebuilt in another mode."""
        self._check_fitted()
        other = copy.copy(self)
        other.domains = mode
        return other._build(self._task_inputs)

    @property
    def lattice_shape(self) -> tuple[int, int]:
        self._check_fitted()
        return self.map_.weights_.shape[:2]

    def _check_fitted(self) -> None:
        if not hasattr(self, "map_"):
            raise _not_fitted("this SOCM is not fitted yet; call fit first")

    def _best_units(self, Q: np.ndarray, attributes_only: bool = False) -> np.ndarray:
        wT = self._wT[len(self.scenario_.tasks):] if attributes_only else self._wT
        return _kernels.best_units(Q, wT, self._wsq, True)

    # -- queries ----------------------------------------------------------------------
    def query_vector(self, task: str | None = None, symbol: str | None = None,
                     requires: Iterable[str] | Mapping[str, float] | None = None
                     ) -> tuple[dict, np.ndarray, dict[str, float]]:
        """The query, its input vector (eq. 2, not yet normalised) and the
        requirements it states (none for a symbol).

        Exactly one of ``task`` (a learned task: symbol and attributes),
        ``symbol`` (symbol code only) or ``requires`` (attribute code only).
        """
        self._check_fitted()
        scn = self.scenario_
        given = [k for k, v in (("task", task), ("symbol", symbol), ("requires", requires))
                 if v is not None]
        if len(given) != 1:
            raise InputError("give exactly one of task, symbol or requires"
                             + (f" (got {', '.join(given)})" if given else ""))
        if task is not None:
            i = task_index(scn, task)
            return {"task": task}, self._task_inputs[i], dict(scn.tasks[i].requires)
        if symbol is not None:
            return {"symbol": symbol}, symbol_code(scn, symbol), {}
        weights = requirement_weights(scn, requires)
        x = np.concatenate([np.zeros(len(scn.tasks)), attribute_code(scn, weights)])
        return {"requires": weights}, x, weights

    def _recall_source(self, bmu: np.ndarray, tasks: np.ndarray | None):
        """Where each query recalls from: rows of a share table, and the floor.

        A learned task or its bare symbol recalls the task's learned requirements
        (a whole task states them all, so it recalls nothing); a requirement-only
        query recalls from its BMU's neighbourhood.
        """
        if tasks is not None:
            return tasks, self._requirements, 0.0
        return bmu, self._recall, RECALL_FLOOR

    def _recalled(self, bmu: np.ndarray, stated: np.ndarray,
                  tasks: np.ndarray | None) -> np.ndarray:
        """Recalled requirement rows (see :meth:`_recall_source`)."""
        at, table, floor = self._recall_source(bmu, tasks)
        return recalled_requirements(stated, table[at], floor)

    def _kernel_args(self, bmu: np.ndarray, stated: np.ndarray, tasks: np.ndarray | None):
        """The arguments of ``_kernels.associative_keys`` and ``associative_top``."""
        at, table, floor = self._recall_source(bmu, tasks)
        return (np.ascontiguousarray(stated), at, table, bmu, self._robot_distances,
                self._capabilities, self._demand, floor, DECIMALS)

    def _rank(self, method: str, bmu: np.ndarray, stated: np.ndarray,
              tasks: np.ndarray | None) -> np.ndarray:
        """Robot order (queries x robots) for one method."""
        if method == "domain":
            return np.argsort(self._robot_distances[bmu], axis=1, kind="stable")
        return rank_associative(_kernels.associative_keys(*self._kernel_args(bmu, stated,
                                                                                tasks)))

    def allocate(self, task: str | None = None, symbol: str | None = None,
                 requires: Iterable[str] | Mapping[str, float] | None = None,
                 method: str = "associative", policy: str = "allocate",
                 max_team: int = 3) -> Allocation:
        """Allocate one query (section III, extended).

        Parameters
        ----------
        task, symbol, requires
            The query: exactly one of a learned task id, a task id as a bare
            symbol, or requirements (feature names, or feature -> weight).
        method : {"associative", "domain"}
            ``"domain"``: the paper's rule, the owner of the BMU's domain.
            ``"associative"``: stated requirements first, then those recalled
            from the map (see :mod:`socm.allocation`).
        policy : {"allocate", "refuse", "coalition"}
            What to do when the best robot lacks requirements: send it anyway
            (flagged), send nobody, or send the smallest team (up to
            ``max_team`` robots) that covers them.
        """
        check_choice("method", method, METHODS)
        check_choice("policy", policy, POLICIES)
        if not isinstance(max_team, int) or max_team < 1:
            raise InputError(f"max_team must be an integer >= 1, got {max_team!r}")
        query, x, given = self.query_vector(task, symbol, requires)
        scn = self.scenario_
        bmu = int(self._best_units(x[None, :])[0])  # normalises x as allocate_many does
        stated = attribute_code(scn, given)[None, :]
        kind = next(iter(query))
        tasks = None if kind == "requires" else np.array([task_index(scn, task or symbol)])
        recalled_row = (self._recalled(np.array([bmu]), stated, tasks)
                        if method == "associative" or kind == "symbol" else np.zeros_like(stated))
        order = self._rank(method, np.array([bmu]), stated, tasks)[0]
        names = scn.feature_names
        recalled = {names[f]: float(recalled_row[0, f]) for f in np.flatnonzero(recalled_row[0])}
        requirements = given or recalled
        req = attribute_code(scn, requirements)[None, :]
        cov = coverage(req, self._capabilities)[0]
        best = scn.robots[int(order[0])]
        covered, missing = split_coverage(requirements, best.capabilities)
        team, uncovered, nobody = self._apply_policy(policy, order, requirements, req[0],
                                                     missing, max_team)
        distances = self._robot_distances[bmu]
        return Allocation(
            query=query,
            robot=team[0] if team else None,
            bmu=divmod(bmu, self.lattice_shape[1]),
            nearest_task=scn.tasks[int(self.labels_[bmu])].id,
            distance=float(np.linalg.norm(normalize_rows(x) - self.map_.codebook_[bmu])),
            ranking=[{"robot": scn.robots[int(r)].name, "distance": float(distances[r]),
                      "coverage": float(cov[r])} for r in order],
            method=method,
            policy=policy,
            given=given,
            recalled=recalled,
            requirements=requirements,
            covered=covered,
            missing=missing,
            coverage=float(cov[order[0]]),
            feasible=not missing,
            team=team,
            uncovered=uncovered,
            nobody_has=nobody,
        )

    def _apply_policy(self, policy: str, order: np.ndarray, requirements: dict[str, float],
                      weights: np.ndarray, missing: list[str], max_team: int
                      ) -> tuple[list[str], list[str], list[str]]:
        """The team sent, the requirements it lacks, and those no robot has (lists of
        features in the order of ``requirements``, as ``missing`` is); ``weights`` is
        ``requirements`` as an attribute code."""
        scn = self.scenario_
        names = scn.feature_names
        required = weights > 0
        capable = self._capabilities > 0

        def in_order(features) -> list[str]:
            chosen = {names[f] for f in features}
            return [f for f in requirements if f in chosen]

        nobody = in_order(np.flatnonzero(required & ~capable.any(axis=0)))
        best = scn.robots[int(order[0])].name
        if not missing or policy == "allocate":
            return [best], missing, nobody
        if policy == "refuse":
            return [], list(requirements), nobody
        team = smallest_team(weights, capable, order, max_team)
        return [scn.robots[r].name for r in team.members], in_order(team.uncovered), nobody

    def allocate_many(self, requires=None, task: Sequence[str] | None = None,
                      symbol: Sequence[str] | None = None,
                      method: str = "associative") -> BatchAllocation:
        """Allocate many queries of one kind at once (the ``allocate`` policy).

        Parameters
        ----------
        requires : array of shape (n, n_features) or list of feature-name lists
            Requirement-only queries, one row per query (weights in [0, 1]).
        task, symbol : list of task ids
            Learned-task or symbol-only queries.
        method : {"associative", "domain"}
            As for :meth:`allocate`; both give the same robots as looping it.
        """
        idx, stated, bmu = self._batch(requires, task, symbol, method)
        if method == "domain":
            return BatchAllocation(robot=self.domains_[bmu], bmu=bmu)
        robot = _kernels.associative_top(*self._kernel_args(bmu, stated, idx))
        return BatchAllocation(robot=robot, bmu=bmu)

    def rank_many(self, requires=None, task: Sequence[str] | None = None,
                  symbol: Sequence[str] | None = None, method: str = "associative"
                  ) -> np.ndarray:
        """Every robot, best first, for each query: shape (n, robots); the
        ``ranking`` of :meth:`allocate` as indices."""
        idx, stated, bmu = self._batch(requires, task, symbol, method)
        return self._rank(method, bmu, stated, idx)

    def _batch(self, requires, task, symbol, method):
        """Validated batch queries: task indices (None for requirements), stated
        rows, BMUs."""
        self._check_fitted()
        check_choice("method", method, METHODS)
        scn = self.scenario_
        given = [k for k, v in (("requires", requires), ("task", task), ("symbol", symbol))
                 if v is not None]
        if len(given) != 1:
            raise InputError("give exactly one of requires, task or symbol")
        if requires is not None:
            stated = self._requirement_rows(requires)
            bmu = self._best_units(stated, attributes_only=True)
            if bmu.size and bmu.min() < 0:
                row = int(np.flatnonzero(bmu < 0)[0])
                raise InputError(f"requires row {row} is all zeros: a query needs at least "
                                 "one feature")
            return None, stated, bmu
        idx = np.array([task_index(scn, t) for t in (task if task is not None else symbol)],
                       dtype=np.int64)
        if task is not None:
            return idx, self._requirements[idx], self._best_units(self._task_inputs[idx])
        symbols = np.eye(len(scn.tasks), self._wT.shape[0])[idx]
        return idx, np.zeros((len(idx), len(scn.features))), self._best_units(symbols)

    def _requirement_rows(self, requires) -> np.ndarray:
        scn = self.scenario_
        n_features = len(scn.features)
        if isinstance(requires, np.ndarray):
            R = np.ascontiguousarray(requires, dtype=np.float64)
        else:
            R = np.array([attribute_code(scn, requirement_weights(scn, r)) for r in requires],
                         dtype=np.float64).reshape(-1, n_features)
        if R.ndim != 2 or R.shape[1] != n_features:
            raise InputError(f"requires must have shape (n, {n_features}) (one column per "
                             f"feature), got {R.shape}")
        # min and max carry a NaN through, and an infinity is out of range: two passes.
        if R.size and not (R.min() >= 0 and R.max() <= 1):
            raise InputError("requires weights must be finite and in [0, 1]")
        return R

