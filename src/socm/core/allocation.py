"""Allocation: ranking robots for a query, policies for shortfalls, and the results.

Two methods rank the robots for a query whose BMU is known:

- ``"domain"``, the paper's: robots by the distance of their vectors to the
  weights that decide the BMU's domain; the first owns the domain.
- ``"associative"`` (default): the map as an associative memory. The query's
  stated requirements count first (weighted coverage); requirements recalled
  from the BMU's neighbourhood (each weighted by the share of the
  neighbourhood that needs it) decide between robots that cover the stated
  ones equally; then the closest fit (least capability to spare beyond what
  is asked and recalled); then, of equal fits, the robot whose spare
  capability the scenario's tasks need least (it leaves in-demand robots
  free); and the map distance decides what is still tied. A learned task or
  its bare symbol recalls the task's learned requirements instead, so both
  give the same robot.

Three policies say what happens when the best robot cannot do everything:
``"allocate"`` (send it anyway, flagged; the paper's behaviour),
``"refuse"`` (send nobody) and ``"coalition"`` (the smallest team, kWTA; see
:mod:`socm.teams`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._arrays import F64, I64, Bools
from .names import FeatureSetLike
from .query import Query, QueryLike
from .scenario import Robot, Scenario
from .teams import MAX_TEAM

__all__ = [
    "METHODS",
    "POLICIES",
    "Allocation",
    "Allocator",
    "BatchAllocation",
    "FeatureRows",
    "coverage",
    "oracle_sets",
    "demand_of",
    "rank_associative",
    "recalled_requirements",
    "split_coverage",
]

METHODS = ("associative", "domain")
POLICIES = ("allocate", "refuse", "coalition")
#: Neighbourhood share below which a requirement the query left out is not recalled:
#: the far tail of the Gaussian, not context. Above it, the share is the weight.
RECALL_FLOOR = 0.01
DECIMALS = 12  # coverage keys are compared after rounding: float noise is not a preference

#: Many requirement-only queries or cues at once (``allocate_many``, ``rank_many``): an
#: (n, features) array of weights, or one feature set per query.
FeatureRows = NDArray[Any] | Sequence[FeatureSetLike]


def split_coverage(requirements: Mapping[str, float], capabilities: Mapping[str, float]
                   ) -> tuple[list[str], list[str]]:
    """The required features a robot provides in full (covered) and those it has less
    of than required, or none (missing), in order."""
    covered = [f for f, w in requirements.items() if capabilities.get(f, 0.0) >= w]
    missing = [f for f, w in requirements.items() if capabilities.get(f, 0.0) < w]
    return covered, missing


#: Coverage of this many (query, robot, feature) terms is taken at once.
_COVERAGE_BLOCK = 1 << 22


def coverage(R: ArrayLike, C: ArrayLike) -> F64:
    """Weighted coverage of each requirement row by each robot, in [0, 1].

    A weight is an amount: a requirement weight is how much of a feature a task
    needs (so also how much it counts), a capability weight how much of it a
    robot provides. A robot provides ``min(C[j, f], R[i, f])`` of a need, so
    ``coverage[i, j] = sum_f min(R[i, f], C[j, f]) / sum_f R[i, f]``: 1 exactly
    when the robot has every required feature at the required weight or more
    (binary scenarios: the share of required features it has). A row without
    requirements has coverage 0.
    """
    R = np.asarray(R, dtype=np.float64)
    C = np.asarray(C, dtype=np.float64)
    total = R.sum(axis=1, keepdims=True)
    if ((C == 0) | (C == 1)).all():  # binary robots: min(r, c) = r c, one product
        provided = R @ C.T
    else:
        provided = np.empty((len(R), len(C)))
        step = max(1, _COVERAGE_BLOCK // max(1, C.size))
        for start in range(0, len(R), step):
            block = R[start:start + step, None, :]
            provided[start:start + step] = np.minimum(block, C[None, :, :]).sum(axis=2)
    out: F64 = np.divide(provided, total, out=np.zeros((len(R), len(C))), where=total > 0)
    return out


def oracle_sets(cov: F64) -> Bools:
    """Boolean (queries x robots): the robots whose coverage is the row's best (the
    paper's "external check"). Coverages within 1e-12 of the best tie; a row no
    robot covers at all ties at 0, so every robot is in its set."""
    best: Bools = cov >= cov.max(axis=1, keepdims=True) - 1e-12
    return best


def recalled_requirements(stated: F64, shares: F64, floor: float = RECALL_FLOOR) -> F64:
    """Requirements recalled for each query: every feature it leaves out, weighted by
    its share (for a requirement-only query, the share of the BMU's neighbourhood
    that requires it) where that reaches ``floor``.

    The weight is continuous in the share on purpose: a cut-off such as "most
    of the neighbourhood" flips features in and out between maps trained with
    different seeds, and with them the robot chosen. The same rule as the
    compiled ``_kernels.keys._recalled``.
    """
    return np.where((stated <= 0) & (shares >= floor), shares, 0.0)


def demand_of(R: F64) -> F64:
    """Each feature's demand: its mean weight over the tasks ``R`` (tasks x features)."""
    demand: F64 = R.mean(axis=0) if len(R) else np.zeros(R.shape[1])
    return demand


def rank_associative(keys: F64) -> I64:
    """Robot order per query from the associative keys (queries x robots x keys, as
    ``_kernels.keys.associative_keys`` computes them): smallest first, the first key
    deciding, each later one only between robots the earlier ones tie; full
    ties keep robot order."""
    order: I64 = np.lexsort(keys.transpose(2, 0, 1)[::-1], axis=-1)
    return order


@dataclass(frozen=True)
class Allocation:
    """One query's allocation.

    Attributes
    ----------
    query : Query
        What was asked.
    robot : str or None
        The robot sent (the team's lead under ``coalition``); ``None`` when the
        ``refuse`` policy sends nobody, or when no robot has any of the
        requirements under ``coalition``.
    bmu : (int, int)
        Row and column of the query's best-matching unit.
    nearest_task : str
        Contextual-map label at the BMU.
    distance : float
        Distance from the (normalised) query to the BMU's weights.
    ranking : list of dict
        Every robot as ``{"robot", "distance", "coverage"}`` in the method's
        order: map distance and coverage of ``requirements``.
    method, policy : str
    given, recalled : dict
        Requirements the query stated, and those recalled from the map (the
        associative method; for a symbol-only query, the task's learned ones).
    requirements : dict
        What ``coverage`` is of: ``given``, or ``recalled`` when nothing was
        given; for a cue, both (the completed list).
    likely : dict or None
        For a cue: the stated requirements and those the task meant more
        likely than not requires, at the weight it requires them when it does
        (:meth:`socm.core.cue.CueModel.likely`).
    covered, missing : list of str
        Requirements (of :attr:`needs`) the best-ranked robot has and lacks.
    coverage : float
        Weighted coverage of ``requirements`` by the best-ranked robot.
    feasible : bool
        True when the best-ranked robot lacks nothing. The paper allocates a
        robot regardless; this makes the shortfall visible.
    team : list of str
        The robots sent: the one robot, a coalition, or none.
    uncovered : list of str
        Requirements no member of the team has.
    nobody_has : list of str
        Requirements no robot at all has.
    confidence : float or None
        How sure the answer is. From an ensemble: its ``consensus`` (for a
        cue, times the mean ``confidence`` of the maps that gave ``robot``);
        for a cue from a single map, the probability that the best-ranked
        robot is one of the best-coverage robots of the task meant; ``None``
        otherwise.
    consensus : float or None
        From an ensemble: the share of maps that gave ``robot``.
    alternatives : list of dict or None
        From an ensemble: every other answer as ``{"robot", "share"}``, most
        common first.
    maps : int or None
        From an ensemble: how many maps voted.
    candidates : list of dict or None
        For a cue: the learned tasks it most likely means, as ``{"task",
        "probability"}``, most likely first.

    ``covered``, ``missing``, ``feasible`` and the policies judge the robot on
    :attr:`needs`: ``requirements``, or for a cue ``likely`` (a recalled share
    of a few percent is no requirement).
    """

    query: Query
    robot: str | None
    bmu: tuple[int, int]
    nearest_task: str
    distance: float
    ranking: list[dict[str, Any]] = field(repr=False)
    method: str
    policy: str
    given: dict[str, float] = field(repr=False)
    recalled: dict[str, float] = field(repr=False)
    requirements: dict[str, float] = field(repr=False)
    covered: list[str]
    missing: list[str]
    coverage: float
    feasible: bool
    team: list[str]
    uncovered: list[str]
    nobody_has: list[str]
    confidence: float | None = None
    consensus: float | None = None
    alternatives: list[dict[str, Any]] | None = field(default=None, repr=False)
    maps: int | None = None
    candidates: list[dict[str, Any]] | None = field(default=None, repr=False)
    likely: dict[str, float] | None = field(default=None, repr=False)

    @property
    def needs(self) -> dict[str, float]:
        """What the robot is judged on: ``likely`` for a cue, else ``requirements``."""
        return self.requirements if self.likely is None else self.likely

    def to_dict(self) -> dict[str, Any]:
        """The JSON form printed by ``socm allocate --json`` (the consensus fields from an
        ensemble, the candidates of a cue)."""
        optional = {k: getattr(self, k) for k in ("confidence", "consensus", "alternatives",
                                                   "maps", "candidates", "likely")
                    if getattr(self, k) is not None}
        return {
            "robot": self.robot,
            "bmu": list(self.bmu),
            "nearest_task": self.nearest_task,
            "distance": self.distance,
            "covered": self.covered,
            "missing": self.missing,
            "feasible": self.feasible,
            "ranking": self.ranking,
            "method": self.method,
            "policy": self.policy,
            "given": self.given,
            "recalled": self.recalled,
            "coverage": self.coverage,
            "team": self.team,
            "uncovered": self.uncovered,
            "nobody_has": self.nobody_has,
            **optional,
        }


@dataclass(frozen=True)
class BatchAllocation:
    """Many queries at once, as arrays.

    Attributes
    ----------
    robot : ndarray of int, shape (n,)
        Index into ``scenario.robots`` of each query's robot.
    bmu : ndarray of int, shape (n,)
        Flat (row-major) index of each query's BMU; ``numpy.unravel_index``
        gives (row, col). From an ensemble: its first map's.
    confidence : ndarray of float, shape (n,), or None
        From an ensemble: the share of maps that gave each robot.
    """

    robot: I64
    bmu: I64
    confidence: F64 | None = None


@runtime_checkable
class Allocator(Protocol):
    """What :class:`~socm.SOCM` and :class:`~socm.Ensemble` both are: a fitted model
    that allocates queries to the robots of its fleet.

    Same arguments, same return types; an ensemble's results add
    ``confidence`` (and ``alternatives``, ``maps``). Every method taking a
    query accepts a :class:`~socm.Query` (or what :meth:`Query.parse` reads) or
    one of the keywords of :meth:`Query.of`. The methods (and ``members``) raise
    :class:`~socm.NotFittedError` on a model not fitted yet.
    """

    @property
    def scenario_(self) -> Scenario:
        """The tasks learned, and the fleet the model was last given."""
        ...

    @property
    def members(self) -> Sequence[Allocator]:
        """The single maps behind the answers: ``[self]``, or an ensemble's maps (each a
        :class:`~socm.SOCM`)."""
        ...

    def allocate(self, query: QueryLike | None = None, *, task: str | None = None,
                 symbol: str | None = None, requires: FeatureSetLike | None = None,
                 cue: FeatureSetLike | None = None, method: str = "associative",
                 policy: str = "allocate", max_team: int = MAX_TEAM) -> Allocation:
        """One query's allocation (:meth:`SOCM.allocate`)."""
        ...

    def allocate_many(self, requires: FeatureRows | None = None, *,
                      task: Sequence[str] | None = None, symbol: Sequence[str] | None = None,
                      cue: FeatureRows | None = None, method: str = "associative"
                      ) -> BatchAllocation:
        """Many queries of one kind at once (:meth:`SOCM.allocate_many`)."""
        ...

    def rank_many(self, requires: FeatureRows | None = None, *,
                  task: Sequence[str] | None = None, symbol: Sequence[str] | None = None,
                  cue: FeatureRows | None = None, method: str = "associative") -> I64:
        """Every robot, best first, for each query: shape (n, robots)."""
        ...

    def query_vector(self, query: QueryLike | None = None, *, task: str | None = None,
                     symbol: str | None = None, requires: FeatureSetLike | None = None,
                     cue: FeatureSetLike | None = None
                     ) -> tuple[Query, F64, dict[str, float]]:
        """The query checked, its input vector and the requirements it states
        (:meth:`SOCM.query_vector`)."""
        ...

    def complete_many(self, cue: FeatureRows) -> tuple[F64, F64]:
        """Each cue completed, and the posterior over the learned tasks
        (:meth:`SOCM.complete_many`)."""
        ...

    def with_robots(self, robots: Iterable[Robot | dict[str, Any]]) -> Allocator:
        """The model with another fleet, nothing retrained (:meth:`SOCM.with_robots`)."""
        ...

    def save(self, path: str | Path) -> None:
        """Write the model to a model file (:meth:`SOCM.save`)."""
        ...
