"""The Self-Organizing Contextual Map: scenario -> vectors -> map -> domains -> allocation.

A fitted :class:`SOCM` holds two parts. What the map learned depends on the
task catalogue only: the weights, each task's BMU, the contextual labels and
the neighbourhood recall. The fleet (robots and their capabilities) only
builds the domains and the ranking tables, so :meth:`SOCM.with_robots` and its
siblings swap or change robots without retraining; retraining is needed only
when the tasks change.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cached_property
from numbers import Integral, Real
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._arrays import F64, I64
from ._io_hooks import Persistent
from ._lazy import lazy_module
from .allocation import (
    DECIMALS,
    METHODS,
    POLICIES,
    RECALL_FLOOR,
    Allocation,
    BatchAllocation,
    FeatureRows,
    coverage,
    demand_of,
    oracle_sets,
    rank_associative,
    recalled_requirements,
    split_coverage,
)
from .contextual import (
    DOMAIN_MODES,
    DomainMode,
    contextual_labels,
    neighbourhood_recall,
    robot_distances,
    robot_domains,
)
from .cue import CueModel, FleetArgs
from .encoding import (
    capability_matrix,
    normalize_rows,
    requirement_matrix,
    robot_input_rows,
    task_input_rows,
)
from .errors import InputError, ModelFileError, QueryError
from .names import FeatureSetLike, unknown
from .nearest import best_units
from .params import (
    MAX_ITERATIONS,
    MAX_SIDE,
    Constraint,
    Interval,
    Options,
    ParamsMixin,
    check_choice,
    check_param,
)
from .query import ANSWERED_KINDS, Query, QueryLike
from .scenario import Robot, Scenario, as_scenario
from .som import (
    ALGORITHMS,
    RANDOM_STATE,
    RandomState,
    SelfOrganizingMap,
    _not_fitted,
    lattice_shape,
)
from .sparse import SparseRows, dense_row, take_rows
from .teams import MAX_TEAM, smallest_team

if TYPE_CHECKING:
    from ._kernels import cues as _cue_kernels
    from ._kernels import keys as _key_kernels
    from ._kernels.keys import Learned
else:
    _key_kernels = lazy_module("socm.core._kernels.keys")
    _cue_kernels = lazy_module("socm.core._kernels.cues")

__all__ = ["SOCM"]

#: How far past [0, 1] a stored weight may lie (rounding in training), at most.
WEIGHT_SLACK = 1e-9
#: Candidate tasks a cue's allocation lists, at most (those of probability >= 0.01).
MAX_CANDIDATES = 10
#: ``max_team``: the largest coalition tried (k of kWTA).
MAX_TEAM_RANGE: list[Constraint] = [Interval(Integral, 1, None)]


class SOCM(ParamsMixin, Persistent):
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
        :class:`~socm.core.som.SelfOrganizingMap`).

    Parameters after ``rows`` and ``cols`` are keyword-only. Their constraints
    are declared once, in ``_parameter_constraints``, and checked by ``fit``.

    Attributes
    ----------
    scenario_ : Scenario
        The tasks learned, and the fleet the model was last given.
    map_ : SelfOrganizingMap
    task_bmus_ : ndarray (tasks,)
        Flat BMU of every task input: the feature map (Fig. 2).
    labels_ : ndarray (units,)
        Task index of every unit: the contextual map (Fig. 4).
    domains_ : ndarray (units,)
        Robot index of every unit: the nested domains (Fig. 5).
    """

    #: The model-file format this class writes (``socm.io.modelfile``).
    file_format = "socm-model"

    scenario_: Scenario
    map_: SelfOrganizingMap
    task_bmus_: I64
    labels_: I64
    domains_: I64

    _parameter_constraints = {
        "rows": [None, Interval(Integral, 1, MAX_SIDE)],
        "cols": [None, Interval(Integral, 1, MAX_SIDE)],
        "iterations": [Interval(Integral, 1, MAX_ITERATIONS)],
        "sigma0": [Interval(Real, 1, None, closed="neither")],
        "eta0": [Interval(Real, 0, 1, closed="right")],
        "random_state": RANDOM_STATE,
        "domains": [Options(DOMAIN_MODES)],
        "qe_interval": [None, Interval(Integral, 0, None)],
        "algorithm": [Options(ALGORITHMS)],
    }

    def __init__(self, rows: int | None = None, cols: int | None = None, *,
                 iterations: int = 2000, sigma0: float = 5.0, eta0: float = 0.1,
                 random_state: RandomState = None, domains: DomainMode = "unit",
                 qe_interval: int | None = None, algorithm: str = "online") -> None:
        self.rows = rows
        self.cols = cols
        self.iterations = iterations
        self.sigma0 = sigma0
        self.eta0 = eta0
        self.random_state = random_state
        self.domains = domains
        self.qe_interval = qe_interval
        self.algorithm = algorithm

    def make_map(self, scenario: Scenario) -> SelfOrganizingMap:
        """The untrained map for ``scenario``; an unset lattice is sized by eq. 1
        with ``Obs`` = tasks x features (130 -> 8 x 8 for the paper)."""
        self._validate_params()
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
            sample: ArrayLike | None = None) -> SOCM:
        """Learn the tasks of ``scenario`` and build the contextual map and domains.

        ``scenario`` is a :class:`Scenario`, a built-in name (``"paper"``) or a
        path. ``sample`` (task indices, repeats allowed) trains on those tasks
        only, as for a bootstrap resample; the contextual map still labels
        every task.
        """
        scenario = as_scenario(scenario)
        trained = self.train_map(scenario, progress, sample)  # parameters checked first
        self.scenario_, self.map_ = scenario, trained
        return self._build()

    def train_map(self, scenario: Scenario, progress: Callable[[int, int], None] | None = None,
                  sample: ArrayLike | None = None) -> SelfOrganizingMap:
        """The feature map alone, trained as :meth:`fit` trains it (this model is not
        changed): what ensemble members train in parallel."""
        X = task_input_rows(scenario)
        train = X if sample is None else take_rows(X, sample)
        return self.make_map(scenario).fit(train, progress=progress)

    @classmethod
    def from_weights(cls, scenario: Scenario, weights: ArrayLike,
                     qe_history: ArrayLike | None = None, params: Mapping[str, Any] | None = None
                     ) -> SOCM:
        """A fitted model from trained weights (rows, cols, dim), e.g. read from a file."""
        model = cls(**(params or {}))
        som = model.make_map(scenario)
        som.weights_ = np.asarray(weights, dtype=np.float64)
        som.qe_history_ = np.asarray([] if qe_history is None else qe_history, dtype=np.float64)
        som.n_features_in_ = som.weights_.shape[2]
        model.scenario_ = scenario
        model.map_ = som
        return model._build()

    # -- what the map learned, and the fleet ----------------------------------------------
    def _build(self) -> SOCM:
        """The contextual map from the trained weights (section II.D), then the fleet."""
        scn = self.scenario_
        self._task_pos = {t: i for i, t in enumerate(scn.task_ids)}
        self._feature_col = {f: j for j, f in enumerate(scn.feature_names)}
        self._task_inputs = task_input_rows(scn)
        self._wT = self.map_._codebook_T()
        self._wsq = self.map_._squared_norms()
        self.task_bmus_ = best_units(self._task_inputs, self._wT, self._wsq, normalize=True)
        self.labels_ = contextual_labels(self._wT, self._task_inputs)
        self._requirements = requirement_matrix(scn)
        self._demand = demand_of(self._requirements)
        self._cues = CueModel(self._requirements)
        for cached in ("_recall", "_learned", "_cue_args"):  # recomputed on first use
            self.__dict__.pop(cached, None)
        return self._build_fleet()

    def _build_fleet(self) -> SOCM:
        """Domains, robot distances and capabilities: everything the fleet decides."""
        scn = self.scenario_
        self._capabilities = capability_matrix(scn)
        # What each robot achieves on each learned task: what a cue is completed into.
        self._task_cover = coverage(self._requirements, self._capabilities)
        self._task_best = oracle_sets(self._task_cover).astype(np.float64)
        self.__dict__.pop("_cue_args", None)
        self._unit_robot_distances = robot_distances(
            self._wT, self._wsq, robot_input_rows(scn, self._capabilities))
        self.domains_, self._robot_distances = robot_domains(
            self._unit_robot_distances, self.labels_, self.task_bmus_, self.domains)
        return self

    @cached_property
    def _recall(self) -> F64:
        """Each unit's neighbourhood share of every feature (associative recall), and
        a last row of zeros: what a query that states a whole learned task recalls."""
        shares = neighbourhood_recall(self.map_.weights_, len(self.scenario_.tasks))
        return np.vstack([shares, np.zeros((1, shares.shape[1]))])

    @cached_property
    def _learned(self) -> tuple[Learned, Learned]:
        """What the kernels need to treat a requirement list that is exactly a learned
        task's as that task (``_kernels.keys._source``); and the same with no tasks, for
        queries that are tasks already."""
        n_features: int = self._requirements.shape[1]
        weights = np.random.default_rng(0).random(n_features) + 1.0
        zero_row = len(self._recall) - 1
        nothing = np.zeros((0, n_features))
        return ((*_key_kernels.row_table(self._requirements, weights), self.task_bmus_, zero_row),
                (*_key_kernels.row_table(nothing, weights), self.task_bmus_, zero_row))

    def _learned_task(self, stated: F64) -> I64:
        """For each requirement row, the first learned task with exactly these
        requirements, or -1: such a query is that task, stated as a list."""
        return _key_kernels.same_rows(np.ascontiguousarray(stated), *self._learned[0][:4])

    def with_robots(self, robots: Iterable[Robot | dict[str, Any]]) -> SOCM:
        """This fitted model with another fleet: a new model sharing the trained map.

        ``robots``: :class:`Robot` objects or mappings ``{name, capabilities}``,
        checked against the features. Domains, coverage and rankings are rebuilt;
        nothing is retrained. This model is unchanged.
        """
        self._check_fitted()
        other = copy.copy(self)
        other.scenario_ = self.scenario_.with_robots(robots)
        return other._build_fleet()

    def add_robot(self, robot: Robot | dict[str, Any]) -> SOCM:
        """:meth:`with_robots` with ``robot`` added at the end."""
        self._check_fitted()
        return self.with_robots([*self.scenario_.robots, robot])

    def remove_robot(self, name: str) -> SOCM:
        """:meth:`with_robots` without the robot ``name``."""
        self._check_fitted()
        self._robot_position(name)
        return self.with_robots([r for r in self.scenario_.robots if r.name != name])

    def update_robot(self, name: str, capabilities: FeatureSetLike) -> SOCM:
        """:meth:`with_robots` with robot ``name``'s capabilities replaced (a camera fails:
        pass the smaller set). ``capabilities`` is a feature set."""
        self._check_fitted()
        i = self._robot_position(name)
        robots: list[Robot | dict[str, Any]] = list(self.scenario_.robots)
        robots[i] = {"name": name, "capabilities": capabilities}
        return self.with_robots(robots)

    def _robot_position(self, name: str) -> int:
        names = self.scenario_.robot_names
        if name not in names:
            raise unknown("robot", name, names)
        return names.index(name)

    def with_domains(self, mode: DomainMode) -> SOCM:
        """A copy of this fitted model with its domains rebuilt in another mode."""
        self._check_fitted()
        check_choice("domains", mode, DOMAIN_MODES)
        other = copy.copy(self)
        other.domains = mode
        other.domains_, other._robot_distances = robot_domains(
            self._unit_robot_distances, self.labels_, self.task_bmus_, mode)
        return other

    @property
    def robot_distances_(self) -> F64:
        """(units, robots): the distances from each unit to every robot vector that
        decided its domain (section II.D)."""
        return self._robot_distances

    @property
    def lattice_shape(self) -> tuple[int, int]:
        self._check_fitted()
        return self.map_.weights_.shape[:2]

    def quantization_error(self) -> float:
        """Eq. 10 on the scenario's task inputs."""
        self._check_fitted()
        return self.map_.quantization_error(self._task_inputs)

    def topographic_error(self) -> float:
        """The map's topographic error on the scenario's task inputs."""
        self._check_fitted()
        return self.map_.topographic_error(self._task_inputs)

    @property
    def members(self) -> list[SOCM]:
        """``[self]``: the single map behind the answers (an ensemble has many)."""
        self._check_fitted()
        return [self]

    def _check_fitted(self) -> None:
        if not hasattr(self, "map_"):
            raise _not_fitted(f"this {type(self).__name__} is not fitted yet; call fit first")

    # -- model files ----------------------------------------------------------------------
    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """The model-file members this class writes (``socm.io`` adds format and version)."""
        self._check_fitted()
        return {"weights": self.map_.weights_, "qe_history": self.map_.qe_history_,
                "params": np.array(json.dumps(self.get_params(), sort_keys=True)),
                "scenario": np.array(self.scenario_.to_json())}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, NDArray[Any]], scenario: Scenario,
                    params: dict[str, Any]) -> SOCM:
        """A model from :meth:`to_arrays`' members, ``params`` checked against the
        constraint table, the weights against the scenario."""
        _check_file_params(cls, params)
        weights = np.asarray(arrays["weights"], dtype=np.float64)
        _check_weights(weights, scenario, params)
        qe_history = _check_qe(arrays["qe_history"], 1)
        return cls.from_weights(scenario, weights, qe_history, params)

    # -- queries --------------------------------------------------------------------------
    def _query(self, query: QueryLike | None, task: str | None, symbol: str | None,
               requires: FeatureSetLike | None, cue: FeatureSetLike | None) -> Query:
        """The query of ``allocate`` and friends, parsed and checked against the scenario."""
        self._check_fitted()
        if query is not None and any(v is not None for v in (task, symbol, requires, cue)):
            raise QueryError("give a Query or keywords, not both", code="invalid_query")
        q = (Query.parse(query) if query is not None
             else Query.of(task=task, symbol=symbol, requires=requires, cue=cue))
        if q.kind not in ANSWERED_KINDS:
            raise QueryError(f"{q.kind} queries are not answered by this release (use "
                             f"{', '.join(ANSWERED_KINDS)})", (q.kind,), code="invalid_query")
        return q.check(self._task_pos, self._feature_col)

    def query_vector(self, query: QueryLike | None = None, *, task: str | None = None,
                     symbol: str | None = None, requires: FeatureSetLike | None = None,
                     cue: FeatureSetLike | None = None) -> tuple[Query, F64, dict[str, float]]:
        """The query, its input vector (eq. 2, not yet normalised) and the
        requirements it states (none for a symbol).

        ``query`` is a :class:`Query` (or what :meth:`Query.parse` reads), or
        give one keyword: ``task`` (a learned task: symbol and attributes),
        ``symbol`` (symbol code only) or ``requires`` (attribute code only).
        """
        q = self._query(query, task, symbol, requires, cue)
        scn = self.scenario_
        n_tasks = len(scn.tasks)
        if q.task_id is not None:  # a task, or its symbol
            i = self._task_pos[q.task_id]
            if q.kind == "task":
                return q, dense_row(self._task_inputs, i), dict(scn.tasks[i].requires)
            x = np.zeros(n_tasks + len(scn.features))
            x[i] = 1.0
            return q, x, {}
        x = np.zeros(n_tasks + len(scn.features))
        x[n_tasks:] = self._code(q.weights)
        return q, x, q.weights

    def _code(self, weights: Mapping[str, float]) -> F64:
        """The attribute code of ``weights`` (eq. 2, not normalised)."""
        out = np.zeros(len(self._feature_col))
        for name, w in weights.items():
            out[self._feature_col[name]] = w
        return out

    def _recall_source(self, bmu: I64, tasks: I64 | None) -> tuple[I64, F64, float, Learned]:
        """Where each query recalls from: rows of a share table, the floor, and the
        learned-task lookup of ``_kernels.keys._source``.

        A learned task or its bare symbol recalls the task's learned requirements
        (a whole task states them all, so it recalls nothing). A requirement list
        recalls from its BMU's neighbourhood, unless it is exactly a learned
        task's: then it is that task, recalls nothing and ranks from the task's
        BMU, so the same requirements always get the same robot.
        """
        if tasks is not None:
            return tasks, self._requirements, 0.0, self._learned[1]
        return bmu, self._recall, RECALL_FLOOR, self._learned[0]

    def _kernel_args(self, bmu: I64, stated: F64, tasks: I64 | None
                     ) -> tuple[F64, I64, F64, I64, F64, F64, F64, float, int, Learned]:
        """The arguments of ``_kernels.keys.associative_keys`` and ``associative_top``."""
        at, table, floor, learned = self._recall_source(bmu, tasks)
        return (np.ascontiguousarray(stated), at, table, bmu, self._robot_distances,
                self._capabilities, self._demand, floor, DECIMALS, learned)

    def _rank(self, method: str, bmu: I64, stated: F64, tasks: I64 | None) -> I64:
        """Robot order (queries x robots) for one method."""
        if method == "domain":
            return np.argsort(self._robot_distances[bmu], axis=1, kind="stable")
        keys = _key_kernels.associative_keys(*self._kernel_args(bmu, stated, tasks))
        return rank_associative(keys)

    def allocate(self, query: QueryLike | None = None, *, task: str | None = None,
                 symbol: str | None = None, requires: FeatureSetLike | None = None,
                 cue: FeatureSetLike | None = None, method: str = "associative",
                 policy: str = "allocate", max_team: int = MAX_TEAM) -> Allocation:
        """Allocate one query (section III, extended).

        Parameters
        ----------
        query : Query, optional
            The query; or give exactly one of the keywords ``task`` (a learned
            task id), ``symbol`` (a task id as a bare symbol) or ``requires``
            (feature names, or feature -> weight).
        method : {"associative", "domain"}
            ``"domain"``: the paper's rule, the owner of the BMU's domain.
            ``"associative"``: stated requirements first, then those recalled
            from the map (see :mod:`socm.core.allocation`).
        policy : {"allocate", "refuse", "coalition"}
            What to do when the best robot lacks requirements: send it anyway
            (flagged), send nobody, or send the smallest team (up to
            ``max_team`` robots) that covers them.
        """
        check_choice("method", method, METHODS)
        check_choice("policy", policy, POLICIES)
        check_param("max_team", max_team, MAX_TEAM_RANGE)
        q, x, given = self.query_vector(query, task=task, symbol=symbol, requires=requires,
                                        cue=cue)
        scn = self.scenario_
        stated = self._code(given)[None, :]
        names = scn.feature_names
        candidates: list[dict[str, Any]] | None = None
        confidence: float | None = None
        if q.kind == "cue":
            order, bmus, keys = self._rank_cues(stated, method)
            order, bmu = order[0], int(bmus[0])
            posterior = self._cues.posterior(stated)
            completed = self._cues.completion(stated, posterior)
            recalled_row = np.where(stated > 0, 0.0, completed)
            likely_row = self._cues.likely(stated, posterior)[0]
            confidence = float(-keys[0, order[0], 0])
            top = np.argsort(-posterior[0], kind="stable")
            candidates = [{"task": scn.tasks[int(t)].id, "probability": float(posterior[0, t])}
                          for t in top[:MAX_CANDIDATES] if posterior[0, t] >= RECALL_FLOOR]
            x = np.concatenate([np.zeros(len(scn.tasks)), completed[0]])
        else:
            bmu = int(best_units(x[None, :], self._wT, self._wsq, normalize=True)[0])
            tasks = None if q.task_id is None else np.array([self._task_pos[q.task_id]])
            recalled_row = (self._recalled(bmu, stated, tasks)
                            if method == "associative" or q.kind == "symbol"
                            else np.zeros_like(stated))
            order = self._rank(method, np.array([bmu]), stated, tasks)[0]
        recalled = {names[f]: float(recalled_row[0, f]) for f in np.flatnonzero(recalled_row[0])}
        requirements = ({**given, **recalled} if q.kind == "cue" else given or recalled)
        req = self._code(requirements)[None, :]
        cov = coverage(req, self._capabilities)[0]
        likely = None if q.kind != "cue" else {**given, **{  # what a cue's robot needs
            names[f]: float(likely_row[f]) for f in np.flatnonzero((likely_row > 0)
                                                                   & (stated[0] <= 0))}}
        needs = requirements if likely is None else likely
        best = scn.robots[int(order[0])]
        covered, missing = split_coverage(needs, best.capabilities)
        team, uncovered, nobody = self._apply_policy(policy, order, needs, self._code(needs),
                                                     missing, max_team)
        distances = self._robot_distances[bmu]
        names = scn.robot_names
        w = self.map_.codebook_[bmu]
        return Allocation(
            query=q,
            robot=team[0] if team else None,
            bmu=divmod(bmu, self.lattice_shape[1]),
            nearest_task=scn.tasks[int(self.labels_[bmu])].id,
            distance=float(np.linalg.norm(_unit(x) - w)),
            ranking=[{"robot": names[r], "distance": d, "coverage": c} for r, d, c in zip(
                order.tolist(), distances[order].tolist(), cov[order].tolist(), strict=True)],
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
            confidence=confidence,
            candidates=candidates,
            likely=likely,
        )

    @cached_property
    def _cue_args(self) -> FleetArgs:
        """The cue kernels' arguments after the cues (``CueModel.fleet_args``)."""
        return self._cues.fleet_args(self._task_best, self._task_cover, self.task_bmus_,
                                     self._robot_distances, self._capabilities, self._demand)

    def _rank_cues(self, S: F64, method: str) -> tuple[I64, I64, F64]:
        """Robot order, BMU and keys of each cue row of ``S`` (:mod:`socm.core.cue`):
        the BMU is that of the task the cue most likely means. ``method="domain"``:
        the paper's rule on the cue as stated (the owner of its own BMU's domain)."""
        keys, bmu = _cue_kernels.cue_keys(np.ascontiguousarray(S), *self._cue_args)
        if method == "domain":
            bmu = best_units(S, self._wT[len(self.scenario_.tasks):], self._wsq,
                             normalize=True)
            return np.argsort(self._robot_distances[bmu], axis=1, kind="stable"), bmu, keys
        return rank_associative(keys), bmu, keys

    def _recalled(self, bmu: int, stated: F64, tasks: I64 | None) -> F64:
        """One query's recalled requirements (see :meth:`_recall_source`)."""
        at, table, floor, _ = self._recall_source(np.array([bmu]), tasks)
        if tasks is None and self._learned_task(stated)[0] >= 0:
            return np.zeros_like(stated)  # a learned task, stated whole: nothing to recall
        return recalled_requirements(stated, table[at], floor)

    def _apply_policy(self, policy: str, order: I64, requirements: dict[str, float],
                      weights: F64, missing: list[str], max_team: int
                      ) -> tuple[list[str], list[str], list[str]]:
        """The team sent, the requirements it lacks, and those no robot has at the required
        weight (lists of features in the order of ``requirements``, as ``missing``
        is); ``weights`` is ``requirements`` as an attribute code. A member provides
        a requirement when it has the feature at that weight or more."""
        scn = self.scenario_
        names = scn.feature_names
        required = weights > 0
        capable = self._capabilities >= weights[None, :]

        def in_order(features: Iterable[int]) -> list[str]:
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

    def allocate_many(self, requires: FeatureRows | None = None, *,
                      task: Sequence[str] | None = None, symbol: Sequence[str] | None = None,
                      cue: FeatureRows | None = None, method: str = "associative"
                      ) -> BatchAllocation:
        """Allocate many queries of one kind at once (the ``allocate`` policy).

        Parameters
        ----------
        requires, cue : array of shape (n, n_features) or list of feature sets
            Requirement-only queries, or cues, one row per query (weights in [0, 1]).
        task, symbol : list of task ids
            Learned-task or symbol-only queries.
        method : {"associative", "domain"}
            As for :meth:`allocate`; both give the same robots as looping it.
        """
        if cue is not None:
            S = self._cue_rows(cue, requires, task, symbol, method)
            if method == "domain":
                bmu = best_units(S, self._wT[len(self.scenario_.tasks):], self._wsq,
                                 normalize=True)
                return BatchAllocation(robot=self.domains_[bmu], bmu=bmu)
            robot, bmu = _cue_kernels.cue_top(S, *self._cue_args)
            return BatchAllocation(robot=robot, bmu=bmu)
        idx, stated, bmu = self._batch(requires, task, symbol, method)
        if method == "domain":
            return BatchAllocation(robot=self.domains_[bmu], bmu=bmu)
        robot = _key_kernels.associative_top(*self._kernel_args(bmu, stated, idx))
        return BatchAllocation(robot=robot, bmu=bmu)

    def rank_many(self, requires: FeatureRows | None = None, *,
                  task: Sequence[str] | None = None, symbol: Sequence[str] | None = None,
                  cue: FeatureRows | None = None, method: str = "associative") -> I64:
        """Every robot, best first, for each query: shape (n, robots); the
        ``ranking`` of :meth:`allocate` as indices."""
        if cue is not None:
            return self._rank_cues(self._cue_rows(cue, requires, task, symbol, method),
                                   method)[0]
        idx, stated, bmu = self._batch(requires, task, symbol, method)
        return self._rank(method, bmu, stated, idx)

    def complete_many(self, cue: FeatureRows) -> tuple[F64, F64]:
        """Each cue completed (n x features: stated weights and recalled shares) and the
        posterior over the learned tasks (n x tasks), as :mod:`socm.core.cue` says."""
        S = self._cue_rows(cue, None, None, None, "associative")
        posterior = self._cues.posterior(S)
        return self._cues.completion(S, posterior), posterior

    def _cue_rows(self, cue: FeatureRows, requires: FeatureRows | None,
                  task: Sequence[str] | None, symbol: Sequence[str] | None, method: str) -> F64:
        self._check_fitted()
        check_choice("method", method, METHODS)
        if any(v is not None for v in (requires, task, symbol)):
            raise QueryError("give exactly one of requires, task, symbol or cue",
                             code="invalid_query")
        S = self._requirement_rows(cue, "cue")
        if S.size and (S.max(axis=1) <= 0).any():
            row = int(np.flatnonzero(S.max(axis=1) <= 0)[0])
            raise QueryError(f"cue row {row} is all zeros: a cue needs at least one feature",
                             ("cue", row), code="empty")
        return S

    def _batch(self, requires: FeatureRows | None, task: Sequence[str] | None,
               symbol: Sequence[str] | None, method: str) -> tuple[I64 | None, F64, I64]:
        """Validated batch queries: task indices (None for requirements), stated
        rows, BMUs."""
        self._check_fitted()
        check_choice("method", method, METHODS)
        scn = self.scenario_
        given = [k for k, v in (("requires", requires), ("task", task), ("symbol", symbol))
                 if v is not None]
        if len(given) != 1:
            raise QueryError("give exactly one of requires, task, symbol or cue",
                             code="invalid_query")
        if requires is not None:
            stated = self._requirement_rows(requires)
            bmu = best_units(stated, self._wT[len(scn.tasks):], self._wsq, normalize=True)
            if bmu.size and bmu.min() < 0:
                row = int(np.flatnonzero(bmu < 0)[0])
                raise QueryError(f"requires row {row} is all zeros: a query needs at least "
                                 "one feature", ("requires", row), code="empty")
            return None, stated, bmu
        kind = given[0]
        ids = task if task is not None else symbol
        assert ids is not None  # exactly one of requires, task and symbol is given
        if isinstance(ids, str):
            raise QueryError(f"{kind} must be a list of task ids, got the string {ids!r}",
                             (kind,), code="wrong_type")
        idx = np.array([self._row_task(kind, t, i) for i, t in enumerate(ids)], dtype=np.int64)
        if task is not None:
            rows = take_rows(self._task_inputs, idx)
            return idx, self._requirements[idx], best_units(rows, self._wT, self._wsq,
                                                            normalize=True)
        symbols = SparseRows(np.arange(len(idx) + 1, dtype=np.int64), idx,
                             np.ones(len(idx)), self._wT.shape[0])
        return idx, np.zeros((len(idx), len(scn.features))), best_units(
            symbols, self._wT, self._wsq, normalize=True)

    def _row_task(self, kind: str, row: Any, i: int) -> int:
        """Item ``i`` of a batch of task ids (``kind``: task or symbol) as the task's
        position; errors at ``(kind, i)``."""
        task_id = self._row_query(kind, row, i).task_id
        assert task_id is not None  # a checked task or symbol query names a learned task
        return self._task_pos[task_id]

    def _row_query(self, kind: str, row: Any, i: int) -> Query:
        """Item ``i`` of a batch as a checked query; errors at ``(kind, i, ...)``."""
        try:
            return Query.of(**{kind: row}).check(self._task_pos, self._feature_col)
        except InputError as err:  # located at (kind, item...): put the row in between
            raise type(err)(err.message, (kind, i, *err.loc[1:]), err.source,
                            code=err.code) from None

    def _requirement_rows(self, rows: FeatureRows, kind: str = "requires") -> F64:
        """Feature-set rows (an array, or a list of feature sets) as a checked matrix."""
        scn = self.scenario_
        n_features = len(scn.features)
        if isinstance(rows, np.ndarray) and rows.dtype.kind in "biuf":
            R = np.ascontiguousarray(rows, dtype=np.float64)
        elif isinstance(rows, str | dict):
            raise QueryError(f"{kind} must be a list of feature sets or an (n, "
                             f"{n_features}) array, one row per query", (kind,),
                             code="wrong_type")
        else:
            R = np.array([self._code(self._row_query(kind, r, i).weights)
                          for i, r in enumerate(rows)],
                         dtype=np.float64).reshape(-1, n_features)
        if R.ndim != 2 or R.shape[1] != n_features:
            raise QueryError(f"{kind} must have shape (n, {n_features}) (one column per "
                             f"feature), got {R.shape}", (kind,), code="wrong_type")
        # min and max carry a NaN through, and an infinity is out of range: two passes.
        if R.size and not (R.min() >= 0 and R.max() <= 1):
            raise QueryError(f"{kind} weights must be finite and in [0, 1]", (kind,),
                             code="out_of_range")
        return R


def _unit(x: F64) -> F64:
    """``x`` scaled to unit length, as :func:`normalize_rows` scales a row (same bits)."""
    norm = np.sqrt(np.add.reduce(x * x))
    unit: F64 = x / norm if 1e-150 <= norm <= 1e150 else normalize_rows(x[None, :])[0]
    return unit


def _check_file_params(cls: type[ParamsMixin], params: object) -> None:
    """A model file's hyperparameters against ``cls``'s constraint table."""
    if not isinstance(params, dict):
        raise ModelFileError("params is not a mapping")
    known = cls._param_names()
    extra = [k for k in params if k not in known]
    if extra:
        raise ModelFileError(f"params: unknown parameter {extra[0]!r}")
    for name, value in params.items():
        try:
            check_param(name, value, cls._parameter_constraints[name])
        except InputError as exc:
            raise ModelFileError(f"params: {exc}") from None


def _check_qe(qe_history: ArrayLike, ndim: int) -> F64:
    """A stored QE history: ``ndim`` dimensions of finite distances, each in [0, 2]
    (inputs and weights lie in the unit cube's positive part)."""
    qe = np.asarray(qe_history, dtype=np.float64)
    if qe.ndim != ndim or not np.isfinite(qe).all() or (qe.size and (qe.min() < 0
                                                                     or qe.max() > 2)):
        raise ModelFileError(f"qe_history is not {'a list' if ndim == 1 else 'lists'} of "
                             "quantization errors")
    return qe


def _check_weights(weights: F64, scenario: Scenario, params: Mapping[str, Any]) -> None:
    dim = len(scenario.tasks) + len(scenario.features)
    if weights.ndim != 3 or weights.shape[2] != dim or 0 in weights.shape:
        raise ModelFileError(f"weights of shape {weights.shape} are not a lattice of the "
                             f"scenario's {dim} dimensions")
    if not np.isfinite(weights).all():
        raise ModelFileError("weights that are not finite numbers")
    # Trained weights mix inputs with entries in [0, 1] and start in [0, 1): anything
    # else was not trained by socm (and would overflow distances).
    if weights.min() < -WEIGHT_SLACK or weights.max() > 1 + WEIGHT_SLACK:
        raise ModelFileError("weights outside [0, 1], which no socm map holds")
    for axis, name in enumerate(("rows", "cols")):
        if params.get(name) is not None and params[name] != weights.shape[axis]:
            raise ModelFileError(f"{name} = {params[name]}, but the weights have "
                                 f"{weights.shape[axis]}")
