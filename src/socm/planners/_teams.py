"""Teams for the planners: the minimal teams of robot types that cover a kind of task,
which robots can fill which requirement, and the team that could start soonest."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..core.teams import smallest_team

__all__ = ["MAX_TEAM_STEPS", "capable", "minimal_teams", "soonest_team"]

#: Search steps spent listing one kind of task's minimal teams of robot types.
MAX_TEAM_STEPS = 100_000


def minimal_teams(need: Mapping[str, float], types: Sequence[Mapping[str, float]]
                  ) -> list[tuple[int, ...]]:
    """Every set of robot types that together covers ``need`` with no member to
    spare (each has a requirement no other member has), smallest first.

    A smallest team of robots never holds two of one type (one would be spare),
    so the online allocators choose among these, each type standing for its
    best-placed free robot. The search branches on the first requirement not yet
    covered; past :data:`MAX_TEAM_STEPS` steps it stops with the teams it has.
    """
    gives = [frozenset(f for f, w in need.items() if caps.get(f, 0.0) >= w)
             for caps in types]
    wanted = frozenset(need)
    found: set[tuple[int, ...]] = set()
    steps = 0

    def grow(team: tuple[int, ...], covered: frozenset[str]) -> None:
        nonlocal steps
        steps += 1
        if steps > MAX_TEAM_STEPS:
            return
        missing = [f for f in need if f not in covered]
        if not missing:
            spare = any(wanted <= frozenset().union(*(gives[o] for o in team if o != m))
                        for m in team)
            if not spare:
                found.add(tuple(sorted(team)))
            return
        for t, gift in enumerate(gives):
            if missing[0] in gift and t not in team:
                grow(team + (t,), covered | gift)

    grow((), frozenset())
    return sorted(found, key=lambda team: (len(team), team))


def capable(need: Mapping[str, float], capabilities: Sequence[Mapping[str, float]]
            ) -> tuple[np.ndarray, np.ndarray]:
    """``need`` as weights, and which of the robots (their ``capabilities``) fill each
    of its requirements (robots x requirements)."""
    features = list(need)
    weights = np.array([need[f] for f in features])
    caps = np.array([[c.get(f, 0.0) for f in features] for c in capabilities]
                    ).reshape(len(capabilities), len(features))
    return weights, caps >= weights[None, :]


def soonest_team(need: np.ndarray, capable: np.ndarray, order: list[str]) -> list[str] | None:
    """The team that could start soonest: robots in ``order`` of when they
    could be there; the shortest prefix of it holding a covering team holds the one
    whose last member comes first (the smallest such team, best-placed first)."""
    covered = np.zeros(len(need), bool)
    for m in range(len(order)):
        covered |= capable[m]
        if covered.all():
            team = smallest_team(need, capable[:m + 1], list(range(m + 1)), max_size=m + 1)
            if team.complete:
                return [order[i] for i in team.members]
    return None
