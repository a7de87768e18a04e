"""Ensembles of maps: Monte-Carlo and bootstrap stability, and consensus allocation.

The paper reports one map and suggests Monte-Carlo or bootstrap methods to
assess the stability of its quantization and to pick reliable maps (section
V). :class:`Ensemble` trains ``n_maps`` maps with independent seeds
(optionally each on a bootstrap resample of the tasks), can keep the best of
them by quantization and topographic error, and allocates by majority vote:
the result says how many maps agree (``confidence``) and what the others said
(``alternatives``).

Training runs on threads (the compiled loop releases the GIL), or on a Dask
cluster when given a scheduler address.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from numbers import Integral
from pathlib import Path
from typing import Any, cast
from urllib.parse import urlsplit

import numpy as np
from numpy.typing import NDArray

from ._arrays import F64, I64
from ._io_hooks import Persistent
from .allocation import Allocation, BatchAllocation, FeatureRows
from .contextual import DomainMode
from .errors import InputError, ModelFileError, ParameterError
from .model import SOCM, _check_file_params, _check_qe, _check_weights
from .names import FeatureSetLike
from .params import MAX_MAPS, Interval, ParamsMixin, check_param
from .query import Query, QueryLike
from .scenario import Robot, Scenario, as_scenario
from .som import RANDOM_STATE, _not_fitted
from .teams import MAX_TEAM

__all__ = ["Ensemble"]

#: How long to wait for a Dask scheduler to answer before saying it cannot be reached.
SCHEDULER_TIMEOUT = "5s"
#: The parameters of each member map: SOCM's own.
MEMBER_PARAMS = tuple(p for p in SOCM._param_names() if p != "random_state")


def _member_weights(scenario: Scenario, params: Mapping[str, Any], seed: int,
                    sample: I64 | None) -> tuple[F64, F64]:
    """One member's trained weights and QE history: what a thread or a Dask worker
    returns (the contextual map and domains are built afterwards, in one thread:
    that part holds the GIL and gains nothing from threads)."""
    som = SOCM(**{**params, "random_state": seed}).train_map(scenario, sample=sample)
    return som.weights_, som.qe_history_


def _scheduler_address(value: object) -> bool:
    if not isinstance(value, str):
        return False
    parts = urlsplit(value)
    try:
        return bool(parts.scheme and parts.hostname and parts.port)
    except ValueError:  # a port that is not a number
        return False


class Ensemble(ParamsMixin, Persistent):
    """``n_maps`` SOCMs that allocate by majority vote.

    Parameters
    ----------
    n_maps : int
        Maps to train (K).
    bootstrap : bool
        Train each map on a bootstrap resample of the tasks (drawn with
        replacement); every map still labels all tasks.
    keep : int or None
        Keep only the ``keep`` best maps, ranked by the sum of their ranks in
        quantization error and topographic error on the task inputs.
    random_state : int or None
        Seeds every member (through ``numpy.random.SeedSequence``).
    n_jobs : int
        Threads for training on this machine.
    scheduler : str or None
        Address of a Dask scheduler (``tcp://host:8786``): train there instead.
    rows, cols, iterations, sigma0, eta0, domains, qe_interval, algorithm
        Each member's :class:`~socm.SOCM` parameters.

    Parameters after ``n_maps`` are keyword-only.
    """

    file_format = "socm-ensemble"

    random_state: int | None
    members_: list[SOCM]
    seeds_: list[int]
    #: Each member's bootstrap sample (task indices), or None without ``bootstrap``.
    samples_: list[I64 | None]

    _parameter_constraints = {
        "n_maps": [Interval(Integral, 1, MAX_MAPS)],
        "bootstrap": [bool],
        "keep": [None, Interval(Integral, 1, MAX_MAPS)],
        "random_state": RANDOM_STATE,
        "n_jobs": [Interval(Integral, 1, 1024)],
        "scheduler": [None, str],
        **{k: SOCM._parameter_constraints[k] for k in MEMBER_PARAMS},
    }

    def __init__(self, n_maps: int = 32, *, bootstrap: bool = False, keep: int | None = None,
                 random_state: int | None = None, n_jobs: int = 2,
                 scheduler: str | None = None, rows: int | None = None,
                 cols: int | None = None, iterations: int = 2000, sigma0: float = 5.0,
                 eta0: float = 0.1, domains: DomainMode = "unit", qe_interval: int | None = None,
                 algorithm: str = "online") -> None:
        self.n_maps = n_maps
        self.bootstrap = bootstrap
        self.keep = keep
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.scheduler = scheduler
        self.rows = rows
        self.cols = cols
        self.iterations = iterations
        self.sigma0 = sigma0
        self.eta0 = eta0
        self.domains = domains
        self.qe_interval = qe_interval
        self.algorithm = algorithm

    @property
    def member_params(self) -> dict[str, Any]:
        """Each member's SOCM parameters (but its seed)."""
        return {k: getattr(self, k) for k in MEMBER_PARAMS}

    def _validate_params(self) -> None:
        super()._validate_params()
        if self.keep is not None and self.keep > self.n_maps:
            raise ParameterError(f"must be an integer in [1, n_maps={self.n_maps}], "
                                 f"got {self.keep!r}", ("keep",))
        if self.scheduler is not None and not _scheduler_address(self.scheduler):
            raise ParameterError(f"must be an address such as tcp://host:8786, got "
                                 f"{self.scheduler!r}", ("scheduler",), code="invalid_input")

    def fit(self, scenario: Scenario | str | Path,
            progress: Callable[[int, int], None] | None = None) -> Ensemble:
        """Train the members (threads, or the Dask cluster) and keep the best."""
        self._validate_params()
        scenario = as_scenario(scenario)
        params = self.member_params
        streams = np.random.SeedSequence(self.random_state).spawn(self.n_maps)  # one a map
        seeds = [int(s.generate_state(1)[0]) for s in streams]  # each map's random_state
        samples: list[I64 | None] = [None] * self.n_maps
        if self.bootstrap:  # from a child of the member's stream: not its map's draws
            n = len(scenario.tasks)
            samples = [np.random.default_rng(s.spawn(1)[0]).integers(0, n, size=n)
                       for s in streams]
        results: list[tuple[F64, F64]]
        if self.scheduler:
            results = _train_on_cluster(self.scheduler, scenario, params, seeds, samples)
        else:
            from joblib import Parallel, delayed

            results = Parallel(n_jobs=self.n_jobs, prefer="threads")(
                delayed(_member_weights)(scenario, params, s, x)
                for s, x in zip(seeds, samples, strict=True))
        self.seeds_ = seeds
        self.samples_ = samples
        self.members_ = [SOCM.from_weights(scenario, w, q, {**params, "random_state": s})
                         for s, (w, q) in zip(seeds, results, strict=True)]
        if self.keep is not None:
            self._keep_best()
        if progress is not None:
            progress(self.n_maps, self.n_maps)
        return self

    def _keep_best(self) -> None:
        qe = np.array([m.quantization_error() for m in self.members_])
        te = np.array([m.topographic_error() for m in self.members_])
        score = np.argsort(np.argsort(qe, kind="stable")) + np.argsort(np.argsort(te,
                                                                               kind="stable"))
        chosen = sorted(np.argsort(score, kind="stable")[: self.keep].tolist())
        self.members_ = [self.members_[i] for i in chosen]
        self.seeds_ = [self.seeds_[i] for i in chosen]
        self.samples_ = [self.samples_[i] for i in chosen]

    @property
    def scenario_(self) -> Scenario:
        self._check_fitted()
        return self.members_[0].scenario_

    @property
    def members(self) -> list[SOCM]:
        """The member maps, in training order."""
        self._check_fitted()
        return list(self.members_)

    def _check_fitted(self) -> None:
        if not hasattr(self, "members_"):
            raise _not_fitted("this Ensemble is not fitted yet; call fit first")

    def _with_members(self, members: list[SOCM]) -> Ensemble:
        other = Ensemble(**self.get_params())
        other.members_, other.seeds_, other.samples_ = members, self.seeds_, self.samples_
        return other

    def with_robots(self, robots: Iterable[Robot | dict[str, Any]]) -> Ensemble:
        """:meth:`SOCM.with_robots` for every member: a new ensemble, nothing retrained."""
        self._check_fitted()
        first = self.members_[0].with_robots(robots)
        robots = first.scenario_.robots  # validated once
        return self._with_members([first, *(m.with_robots(robots) for m in self.members_[1:])])

    def add_robot(self, robot: Robot | dict[str, Any]) -> Ensemble:
        """:meth:`SOCM.add_robot` for every member."""
        return self.with_robots([*self.scenario_.robots, robot])

    def remove_robot(self, name: str) -> Ensemble:
        """:meth:`SOCM.remove_robot` for every member."""
        return self.with_robots(self.members_[0].remove_robot(name).scenario_.robots)

    def update_robot(self, name: str, capabilities: FeatureSetLike) -> Ensemble:
        """:meth:`SOCM.update_robot` for every member."""
        return self.with_robots(self.members_[0].update_robot(name, capabilities)
                                .scenario_.robots)

    def allocate(self, query: QueryLike | None = None, *, task: str | None = None,
                 symbol: str | None = None, requires: FeatureSetLike | None = None,
                 cue: FeatureSetLike | None = None, method: str = "associative",
                 policy: str = "allocate", max_team: int = MAX_TEAM) -> Allocation:
        """Every map allocates the query (same arguments as :meth:`SOCM.allocate`);
        the most common robot wins (ties: the robot listed first in the scenario,
        as in :meth:`allocate_many`; "nobody", under ``refuse``, comes last). The
        result is the first such map's allocation with ``consensus`` (the winner's
        share of the maps), ``confidence`` (the consensus; for a cue, times the mean
        confidence of the maps that gave the winner), ``alternatives`` and ``maps``
        set."""
        self._check_fitted()
        answers = [m.allocate(query, task=task, symbol=symbol, requires=requires, cue=cue,
                              method=method, policy=policy, max_team=max_team)
                   for m in self.members_]
        position: dict[str | None, int] = {name: i for i, name in
                                           enumerate(self.scenario_.robot_names)}
        counts = Counter(a.robot for a in answers)
        ordered = sorted(counts, key=lambda r: (-counts[r], position.get(r, len(position))))
        winner, k = ordered[0], len(answers)
        first = next(a for a in answers if a.robot == winner)
        alternatives = [{"robot": r, "share": counts[r] / k} for r in ordered[1:]]
        share = counts[winner] / k
        sure = [a.confidence for a in answers if a.robot == winner and a.confidence is not None]
        return dataclasses.replace(first, consensus=share,
                                   confidence=share * float(np.mean(sure)) if sure else share,
                                   alternatives=alternatives, maps=k)

    def allocate_many(self, requires: FeatureRows | None = None, *,
                      task: Sequence[str] | None = None, symbol: Sequence[str] | None = None,
                      cue: FeatureRows | None = None, method: str = "associative"
                      ) -> BatchAllocation:
        """Majority robot per query and its share of the maps (same arguments as
        :meth:`SOCM.allocate_many`; ties: lowest robot index). ``bmu`` is the
        first map's."""
        self._check_fitted()
        answers = [m.allocate_many(requires, task=task, symbol=symbol, cue=cue, method=method)
                   for m in self.members_]
        votes = np.stack([a.robot for a in answers])
        n_robots = len(self.scenario_.robots)
        counts = np.zeros((votes.shape[1], n_robots), dtype=np.int64)
        for row in votes:
            counts[np.arange(votes.shape[1]), row] += 1
        robot = np.argmax(counts, axis=1)
        share = counts[np.arange(len(robot)), robot] / len(votes)
        return BatchAllocation(robot=robot, bmu=answers[0].bmu, confidence=share)

    def rank_many(self, requires: FeatureRows | None = None, *,
                  task: Sequence[str] | None = None, symbol: Sequence[str] | None = None,
                  cue: FeatureRows | None = None, method: str = "associative") -> I64:
        """Every robot, consensus first, for each query: shape (n, robots).

        Robots by their share of the maps that put them first (ties: the robot
        listed first, so column 0 is :meth:`allocate_many`'s robot); the robots
        no map puts first, by their mean place in the maps' rankings (same
        arguments as :meth:`SOCM.rank_many`).
        """
        self._check_fitted()
        ranks = np.stack([m.rank_many(requires, task=task, symbol=symbol, cue=cue,
                                      method=method) for m in self.members_])
        k, n, n_robots = ranks.shape
        votes = np.zeros((n, n_robots), dtype=np.int64)
        np.add.at(votes, (np.broadcast_to(np.arange(n), (k, n)), ranks[:, :, 0]), 1)
        place = np.argsort(ranks, axis=2).mean(axis=0)
        then = np.where(votes > 0, np.arange(n_robots), place)
        return np.lexsort((then, -votes), axis=-1)

    def query_vector(self, query: QueryLike | None = None, *, task: str | None = None,
                     symbol: str | None = None, requires: FeatureSetLike | None = None,
                     cue: FeatureSetLike | None = None) -> tuple[Query, F64, dict[str, float]]:
        """:meth:`SOCM.query_vector` (the members share the scenario)."""
        self._check_fitted()
        return self.members_[0].query_vector(query, task=task, symbol=symbol,
                                             requires=requires, cue=cue)

    def complete_many(self, cue: FeatureRows) -> tuple[F64, F64]:
        """:meth:`SOCM.complete_many` (the members share the task catalogue it reads)."""
        self._check_fitted()
        return self.members_[0].complete_many(cue)

    # -- model files ----------------------------------------------------------------------
    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """The model-file members this class writes (``socm.io`` adds format and version):
        the members' weights and QE histories stacked, their seeds and samples."""
        self._check_fitted()
        params = {"n_maps": self.n_maps, "bootstrap": self.bootstrap, "keep": self.keep,
                  "random_state": self.random_state, "params": self.member_params}
        # (with bootstrap, every member has its sample)
        samples = (np.stack(cast(list[I64], self.samples_)) if self.bootstrap
                   else np.zeros((0,), np.int64))
        return {"weights": np.stack([m.map_.weights_ for m in self.members_]),
                "qe_history": np.stack([m.map_.qe_history_ for m in self.members_]),
                "params": np.array(json.dumps(params, sort_keys=True)),
                "scenario": np.array(self.members_[0].scenario_.to_json()),
                "seeds": np.array(self.seeds_, dtype=np.int64), "samples": samples}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, NDArray[Any]], scenario: Scenario,
                    params: dict[str, Any]) -> Ensemble:
        """An ensemble from :meth:`to_arrays`' members, every field checked."""
        if not isinstance(params, dict) or set(params) != {"n_maps", "bootstrap", "keep",
                                                           "random_state", "params"}:
            raise ModelFileError("params do not describe an ensemble")
        member = params["params"]
        _check_file_params(SOCM, member)
        if "random_state" in member:
            raise ModelFileError("params: a member's random_state is its seed, not a parameter")
        own = {k: params[k] for k in ("n_maps", "bootstrap", "keep", "random_state")}
        for name, value in own.items():
            try:
                check_param(name, value, cls._parameter_constraints[name])
            except InputError as exc:
                raise ModelFileError(f"params: {exc}") from None
        weights = np.asarray(arrays["weights"], dtype=np.float64)
        qe_history = _check_qe(arrays["qe_history"], 2)
        seeds = np.asarray(arrays["seeds"])
        if seeds.ndim != 1 or not np.issubdtype(seeds.dtype, np.integer):
            raise ModelFileError("seeds are not a list of integers")
        k = len(seeds)
        if (weights.ndim != 4 or len(weights) != k or len(qe_history) != k
                or not 1 <= k <= own["n_maps"]):
            raise ModelFileError("weights, QE histories and seeds do not match")
        samples = np.asarray(arrays["samples"])
        n = len(scenario.tasks)
        if own["bootstrap"] and (samples.shape != (k, n)
                                 or not np.issubdtype(samples.dtype, np.integer)
                                 or samples.min() < 0 or samples.max() >= n):
            raise ModelFileError(f"bootstrap samples are not {k} lists of {n} task indices")
        for w in weights:
            _check_weights(w, scenario, member)
        ensemble = cls(**own, **member)
        ensemble.members_ = [SOCM.from_weights(scenario, w, q, {**member, "random_state": int(s)})
                             for w, q, s in zip(weights, qe_history, seeds, strict=True)]
        ensemble.seeds_ = [int(s) for s in seeds]
        ensemble.samples_ = list(samples) if own["bootstrap"] else [None] * k
        return ensemble


def _train_on_cluster(address: str, scenario: Scenario, params: dict[str, Any], seeds: list[int],
                      samples: list[I64 | None]) -> list[tuple[F64, F64]]:
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'socm[cluster]'"
                         ) from None
    try:
        client = Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({exc})",
                         code="unreachable") from None
    with client:
        n = len(seeds)
        futures = client.map(_member_weights, [scenario] * n, [params] * n, seeds, samples,
                             pure=False)
        results: list[tuple[F64, F64]] = client.gather(futures)
        return results
