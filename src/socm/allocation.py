"""Allocation results: which robot, where on the map, and what it covers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Allocation", "BatchAllocation", "split_coverage"]


def split_coverage(requirements: dict[str, float], capabilities: dict[str, float]
                   ) -> tuple[list[str], list[str]]:
    """The required features a robot has (covered) and lacks (missing), in order."""
    covered = [f for f in requirements if capabilities.get(f, 0.0) > 0]
    missing = [f for f in requirements if capabilities.get(f, 0.0) <= 0]
    return covered, missing


@dataclass(frozen=True)
class Allocation:
    """One query's allocation.

    Attributes
    ----------
    query : dict
        ``{"task": id}``, ``{"symbol": id}`` or ``{"requires": {feature: weight}}``.
    robot : str
        Owner of the domain that holds the BMU.
    bmu : (int, int)
        Row and column of the query's best-matching unit.
    nearest_task : str
        Contextual-map label at the BMU.
    distance : float
        Distance from the (normalised) query to the BMU's weights.
    ranking : list of dict
        Every robot as ``{"robot", "distance"}``, nearest first: the distances
        that decide the BMU's domain.
    requirements : dict
        What the allocation is judged against: the task's requirements (also for
        a symbol-only query: the requirements learned for that task), or those asked.
    covered, missing : list of str
        Requirements the chosen robot has and lacks.
    feasible : bool
        True when nothing is missing. The paper allocates a robot regardless;
        this makes the shortfall visible.
    """

    query: dict
    robot: str
    bmu: tuple[int, int]
    nearest_task: str
    distance: float
    ranking: list[dict] = field(repr=False)
    requirements: dict[str, float] = field(repr=False)
    covered: list[str]
    missing: list[str]
    feasible: bool

    def to_dict(self) -> dict:
        """The JSON form printed by ``socm allocate --json``."""
        return {
            "robot": self.robot,
            "bmu": list(self.bmu),
            "nearest_task": self.nearest_task,
            "distance": self.distance,
            "covered": self.covered,
            "missing": self.missing,
            "feasible": self.feasible,
            "ranking": self.ranking,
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
        gives (row, col).
    """

    robot: np.ndarray
    bmu: np.ndarray
