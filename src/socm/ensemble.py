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

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .allocation import Allocation
from .errors import InputError
from .model import SOCM
from .modelfile import ModelFile
from .scenario import Scenario, load_scenario
from .som import _not_fitted

__all__ = ["Ensemble", "EnsembleAllocation"]

#: How long to wait for a Dask scheduler to answer before saying it cannot be reached.
SCHEDULER_TIMEOUT = "5s"


@dataclass(frozen=True)
class EnsembleAllocation:
    """A consensus allocation.

    Attributes
    ----------
    allocation : Allocation
        The allocation of the first map that gave the consensus robot.
    confidence : float
        Share of maps that gave that robot.
    alternatives : list of dict
        Every other answer as ``{"robot", "share"}``, most common first.
    maps : int
    """

    allocation: Allocation
    confidence: float
    alternatives: list[dict]
    maps: int

    @property
    def robot(self) -> str | None:
        return self.allocation.robot

    def to_dict(self) -> dict:
        return {**self.allocation.to_dict(), "confidence": self.confidence,
                "alternatives": self.alternatives, "maps": self.maps}


def _member_weights(scenario: Scenario, params: dict, seed: int, sample):
    """One member's trained weights and QE history: what a thread or a Dask worker
    returns (the contextual map and domains are built afterwards, in one thread:
    that part holds the GIL and gains nothing from threads)."""
    som = SOCM(**{**params, "random_state": seed}).train_map(scenario, sample=sample)
    return som.weights_, som.qe_history_


class Ensemble(ModelFile):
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
    **params
        Parameters of each :class:`~socm.SOCM` (lattice, iterations, ...).
    """

    def __init__(self, n_maps: int = 32, bootstrap: bool = False, keep: int | None = None,
                 random_state=None, n_jobs: int = 2, scheduler: str | None = None, **params):
        self.n_maps = n_maps
        self.bootstrap = bootstrap
        self.keep = keep
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.scheduler = scheduler
        self.params = params

    def get_params(self) -> dict:
        return {"n_maps": self.n_maps, "bootstrap": self.bootstrap, "keep": self.keep,
                "random_state": self.random_state, "params": dict(self.params)}

    def _check(self) -> None:
        if not isinstance(self.n_maps, int) or self.n_maps < 1:
            raise InputError(f"n_maps must be an integer >= 1, got {self.n_maps!r}")
        if self.keep is not None and not (isinstance(self.keep, int)
                                          and 1 <= self.keep <= self.n_maps):
            raise InputError(f"keep must be an integer in [1, n_maps={self.n_maps}], "
                             f"got {self.keep!r}")
        try:
            SOCM(**self.params)
        except TypeError as exc:
            raise InputError(f"Ensemble: {exc}") from None

    def fit(self, scenario, progress: Callable[[int, int], None] | None = None) -> Ensemble:
        """Train the members (threads, or the Dask cluster) and keep the best."""
        self._check()
        scenario = load_scenario(scenario)
        streams = np.random.SeedSequence(self.random_state).spawn(self.n_maps)  # one a map
        seeds = [int(s.generate_state(1)[0]) for s in streams]  # each map's random_state
        samples = [None] * self.n_maps
        if self.bootstrap:  # from a child of the member's stream: not its map's draws
            n = len(scenario.tasks)
            samples = [np.random.default_rng(s.spawn(1)[0]).integers(0, n, size=n)
                       for s in streams]
        if self.scheduler:
            results = _train_on_cluster(self.scheduler, scenario, self.params, seeds, samples)
        else:
            from joblib import Parallel, delayed

            results = Parallel(n_jobs=self.n_jobs, prefer="threads")(
                delayed(_member_weights)(scenario, self.params, s, x)
                for s, x in zip(seeds, samples, strict=True))
        self.seeds_ = seeds
        self.samples_ = samples
        self.members_ = [SOCM.from_weights(scenario, w, q, **self.params, random_state=s)
                         for s, (w, q) in zip(seeds, results, strict=True)]
        if self.keep is not None:
            self._keep_best()
        if progress is not None:
            progress(self.n_maps, self.n_maps)
        return self

    def _keep_best(self) -> None:
        X = self.members_[0]._task_inputs
        qe = np.array([m.map_.quantization_error(X) for m in self.members_])
        te = np.array([m.map_.topographic_error(X) for m in self.members_])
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

    def _check_fitted(self) -> None:
        if not hasattr(self, "members_"):
            raise _not_fitted("this Ensemble is not fitted yet; call fit first")

    def allocate(self, **query) -> EnsembleAllocation:
        """Every map allocates the query (same arguments as :meth:`SOCM.allocate`);
        the most common robot wins (ties: the robot listed first in the scenario,
        as in :meth:`allocate_many`; "nobody", under ``refuse``, comes last)."""
        self._check_fitted()
        answers = [m.allocate(**query) for m in self.members_]
        position = {name: i for i, name in enumerate(self.scenario_.robot_names)}
        counts = Counter(a.robot for a in answers)
        ordered = sorted(counts, key=lambda r: (-counts[r], position.get(r, len(position))))
        winner, k = ordered[0], len(answers)
        first = next(a for a in answers if a.robot == winner)
        alternatives = [{"robot": r, "share": counts[r] / k} for r in ordered[1:]]
        return EnsembleAllocation(first, counts[winner] / k, alternatives, k)

    def allocate_many(self, **queries) -> tuple[np.ndarray, np.ndarray]:
        """Majority robot per query and its share of the maps, as arrays
        (same arguments as :meth:`SOCM.allocate_many`; ties: lowest robot index)."""
        self._check_fitted()
        votes = np.stack([m.allocate_many(**queries).robot for m in self.members_])
        n_robots = len(self.scenario_.robots)
        counts = np.zeros((votes.shape[1], n_robots), dtype=np.int64)
        for row in votes:
            counts[np.arange(votes.shape[1]), row] += 1
        robot = np.argmax(counts, axis=1)
        return robot, counts[np.arange(len(robot)), robot] / len(votes)

    def rank_many(self, method: str = "associative", **queries) -> np.ndarray:
        """Every robot, consensus first, for each query: shape (n, robots).

        Robots by their share of the maps that put them first (ties: the robot
        listed first, so column 0 is :meth:`allocate_many`'s robot); the robots
        no map puts first, by their mean place in the maps' rankings (same
        arguments as :meth:`SOCM.rank_many`).
        """
        self._check_fitted()
        ranks = np.stack([m.rank_many(**queries, method=method) for m in self.members_])
        k, n, n_robots = ranks.shape
        votes = np.zeros((n, n_robots), dtype=np.int64)
        np.add.at(votes, (np.broadcast_to(np.arange(n), (k, n)), ranks[:, :, 0]), 1)
        place = np.argsort(ranks, axis=2).mean(axis=0)
        then = np.where(votes > 0, np.arange(n_robots), place)
        return np.lexsort((then, -votes), axis=-1)

    def query_vector(self, **query):
        """:meth:`SOCM.query_vector` (the members share the scenario)."""
        self._check_fitted()
        return self.members_[0].query_vector(**query)


def _train_on_cluster(address: str, scenario: Scenario, params: dict, seeds, samples):
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'socm[cluster]'"
                         ) from None
    try:
        client = Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({exc})") from None
    with client:
        n = len(seeds)
        futures = client.map(_member_weights, [scenario] * n, [params] * n, seeds, samples,
                             pure=False)
        return client.gather(futures)
