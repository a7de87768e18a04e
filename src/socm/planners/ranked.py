"""The ``ranked`` planner, the live fleet's default: each queued task, by priority then
age, to its best free robot by the map's ranking over the fleet.

The task's policy says which robot is best: under ``allocate`` (the paper's
rule) the best-ranked free robot that covers any of it; under ``refuse`` the
best-ranked free robot that covers all of it, and a task no robot of the fleet
could fully do fails at once, naming what is missing; under ``coalition`` the
best-ranked free robot that covers all of it, else the smallest team of free
robots that does (up to :data:`~socm.core.teams.MAX_TEAM`), and when only a
team with busy members could, the task waits for them; when not even the
whole fleet could, the best partial team of free robots now. A task whose
robots are all busy waits and goes out the moment one is free. Places and
durations play no part: the map's ranking decides.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from ..core.allocation import split_coverage
from ..core.teams import MAX_TEAM, smallest_team
from .base import Action, Assign, FleetView, Plan, PlanContext, Refuse, TaskView

__all__ = ["RankedPlanner"]


class RankedPlanner:
    """The map's ranking, the task's policy (:mod:`socm.planners.ranked`)."""

    name: ClassVar[str] = "ranked"
    live: ClassVar[bool] = True

    def __init__(self, context: PlanContext | None = None):
        pass  # nothing to keep between decisions

    def plan(self, view: FleetView) -> Plan:
        actions: list[Action] = []
        free = {view.names[int(i)] for i in np.flatnonzero(view.free)}
        if not free:
            return Plan(actions)
        for task in view.queue:
            action = _decide(view, task, free)
            if action is None:
                continue
            actions.append(action)
            if isinstance(action, Assign):
                free.difference_update(action.robots)
                if not free:
                    break
        return Plan(actions)


def _decide(view: FleetView, task: TaskView, free: set[str]) -> Assign | Refuse | None:
    a = view.allocation(task.query)
    need = a.needs
    order = [r["robot"] for r in a.ranking]
    free_order = [name for name in order if name in free]

    def able(name: str) -> bool:
        return not split_coverage(need, view.capabilities(name))[1]

    if task.policy == "refuse":
        if not any(able(name) for name in order):
            missing = split_coverage(need, view.capabilities(order[0]))[1]
            return Refuse(task.id, tuple(missing),
                          f"no robot of the fleet can do it (the best lacks "
                          f"{', '.join(missing)})")
        team = [name for name in free_order if able(name)][:1]
    elif task.policy == "coalition" and not any(able(name) for name in free_order):
        team = _team(view, need, order, free_order)
    else:
        cover = {r["robot"]: r["coverage"] for r in a.ranking}
        team = [name for name in free_order if cover[name] > 0][:1]
    return Assign(task.id, tuple(team)) if team else None


def _team(view: FleetView, need: Mapping[str, float], order: list[str],
          free_order: list[str]) -> list[str]:
    """The smallest team of free robots that covers ``need``, in rank order; when even
    the whole fleet could not, the best partial team of free robots now."""
    weights = np.array([need.get(f, 0.0) for f in view.feature_names])
    caps = np.array([[view.capabilities(n).get(f, 0.0) for f in view.feature_names]
                     for n in order])
    capable = caps >= weights[None, :]
    whole = smallest_team(weights, capable, list(range(len(order))), MAX_TEAM)
    free = set(free_order)
    ranked_free = [i for i, n in enumerate(order) if n in free]
    if not ranked_free:
        return []
    now_team = smallest_team(weights, capable, ranked_free, MAX_TEAM)
    if now_team.complete or not whole.complete:
        return [order[i] for i in now_team.members]
    return []  # a whole team exists but some of it is busy: wait for it
