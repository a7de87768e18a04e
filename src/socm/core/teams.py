"""Coalitions for tasks no single robot can do: k-winners-take-all over a ranking.

The paper's future work (section V) suggests a kWTA rule so that several
robots can share a task. :func:`smallest_team` takes the robots in ranking
order and returns the smallest set (up to ``max_size``) whose combined
capabilities cover the task's requirements, preferring the best-ranked robots:
among teams of the same size, the first in rank order wins.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import F64, I64

__all__ = ["MAX_TEAM", "Team", "smallest_team"]

#: The largest coalition tried by default (k of kWTA), in the model and the fleet.
MAX_TEAM = 3
#: Teams of one size tried exhaustively before falling back to greedy set cover.
MAX_COMBINATIONS = 100_000


@dataclass(frozen=True)
class Team:
    """Robots (indices, best-ranked first) and the required features none of them has."""

    members: tuple[int, ...]
    uncovered: tuple[int, ...]
    impossible: tuple[int, ...]

    @property
    def complete(self) -> bool:
        return not self.uncovered


def smallest_team(required: ArrayLike, capable: ArrayLike, ranking: Sequence[int] | I64,
                  max_size: int = MAX_TEAM) -> Team:
    """The smallest team, in rank order, whose members together have every requirement.

    Parameters
    ----------
    required : array (features,)
        The task's requirements: booleans, or weights (a feature is required
        when its weight is > 0). The greedy fallback counts each newly covered
        feature by its weight, so a heavy requirement outweighs light ones.
    capable : bool array (robots, features)
        Which robot provides which required feature (at the required weight or
        more: :meth:`socm.SOCM.allocate` passes ``C >= requirement``).
    ranking : sequence of int
        Robot indices, most preferred first.
    max_size : int
        Largest team considered (k of kWTA).

    Returns
    -------
    Team
        ``impossible``: required features no robot at all has (never coverable);
        ``uncovered``: required features the returned team lacks (at least the
        impossible ones). When no team of ``max_size`` covers everything
        coverable, the team that covers the most requirement weight, found
        greedily, is returned (members in rank order too).
    """
    if max_size < 1:
        raise ValueError(f"max_size must be >= 1, got {max_size}")
    weight = np.asarray(required, dtype=np.float64)
    req = weight > 0
    cap = np.asarray(capable, dtype=bool)
    need = np.flatnonzero(req)
    impossible = tuple(int(f) for f in need[~cap[:, need].any(axis=0)])
    target = _mask(set(need.tolist()) - set(impossible))
    masks = {int(r): _mask(np.flatnonzero(cap[r] & req))
             for r in ranking}
    useful = [r for r in (int(r) for r in ranking) if masks[r]]
    if target == 0:  # no robot has any of the requirements: nobody can help
        return Team((), tuple(int(f) for f in need), impossible)
    for size in range(1, min(max_size, len(useful)) + 1):
        if comb(len(useful), size) > MAX_COMBINATIONS:
            break
        for team in combinations(useful, size):  # lexicographic in rank order
            if _union(masks, team) & target == target:
                return _team(team, masks, need, impossible)
    return _team(_greedy(useful, masks, target, max_size, weight), masks, need, impossible)


def _mask(bits: Iterable[int]) -> int:
    out = 0
    for b in bits:
        out |= 1 << int(b)
    return out


def _union(masks: dict[int, int], team: Iterable[int]) -> int:
    out = 0
    for r in team:
        out |= masks[r]
    return out


def _greedy(useful: list[int], masks: dict[int, int], target: int, max_size: int, weight: F64
            ) -> tuple[int, ...]:
    """Set cover by largest newly covered requirement weight, ties to the better rank;
    the team is returned in rank order."""
    team: list[int] = []
    covered = 0
    for _ in range(max_size):
        gains = [(round(_weight(masks[r] & target & ~covered, weight), 12), -i, r)
                 for i, r in enumerate(useful) if r not in team]
        if not gains or max(gains)[0] == 0:
            break
        best = max(gains)[2]
        team.append(best)
        covered |= masks[best]
        if covered & target == target:
            break
    return tuple(sorted(team, key=useful.index))


def _weight(mask: int, weight: F64) -> float:
    """Total weight of the features in ``mask``."""
    return float(sum(weight[f] for f in range(mask.bit_length()) if (mask >> f) & 1))


def _team(team: tuple[int, ...], masks: dict[int, int], need: I64, impossible: tuple[int, ...]
          ) -> Team:
    have = _union(masks, team)
    uncovered = tuple(int(f) for f in need if not (have >> int(f)) & 1)
    return Team(tuple(team), uncovered, impossible)
