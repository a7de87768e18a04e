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

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..core.allocation import Allocation, split_coverage
from ..core.query import Query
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
        # tasks asking the same and doing the same share what the fleet says of them
        asked: dict[tuple[Query, str, bytes], _Asked] = {}
        for task in view.queue:
            may = view.able(task)
            key = (task.query, task.action, may.tobytes())
            if key not in asked:
                asked[key] = _Asked.of(view, view.allocation(task.query), may)
            action = asked[key].decide(task, free)
            if action is None:
                continue
            actions.append(action)
            if isinstance(action, Assign):
                free.difference_update(action.robots)
                if not free:
                    break
        return Plan(actions)


@dataclass
class _Asked:
    """What one query's allocation says of the whole fleet: its robots in rank order
    (those that may do the task's action only), which can fully do it, and which
    requirements each fills (for teams)."""

    allocation: Allocation
    order: list[str]
    cover: list[float]
    able: list[bool]
    best_lacks: list[str]  # what the best-ranked robot lacks
    weights: np.ndarray
    capable: np.ndarray
    whole: bool  # could the whole fleet form a team that covers it?

    @classmethod
    def of(cls, view: FleetView, a: Allocation, may: np.ndarray) -> _Asked:
        need = a.needs
        ranking = [r for r in a.ranking if may[view.index[r["robot"]]]]
        order = [r["robot"] for r in ranking]
        able = [not split_coverage(need, view.capabilities(n))[1] for n in order]
        weights = np.array([need.get(f, 0.0) for f in view.feature_names])
        caps = np.array([[view.capabilities(n).get(f, 0.0) for f in view.feature_names]
                         for n in order]).reshape(len(order), len(weights))
        capable = caps >= weights[None, :]
        whole = smallest_team(weights, capable, list(range(len(order))), MAX_TEAM).complete
        best_lacks = split_coverage(need, view.capabilities(order[0]))[1] if order else []
        return cls(a, order, [r["coverage"] for r in ranking], able, best_lacks, weights,
                   capable, whole)

    def decide(self, task: TaskView, free: set[str]) -> Assign | Refuse | None:
        free_order = [i for i, name in enumerate(self.order) if name in free]
        if task.policy == "refuse":
            if not self.order:
                return Refuse(task.id, (), f"no robot of the fleet lists action {task.action}")
            if not any(self.able):
                return Refuse(task.id, tuple(self.best_lacks),
                              f"no robot of the fleet can do it (the best lacks "
                              f"{', '.join(self.best_lacks)})")
            team = [i for i in free_order if self.able[i]][:1]
        elif task.policy == "coalition" and not any(self.able[i] for i in free_order):
            team = self._team(free_order)
        else:
            team = [i for i in free_order if self.cover[i] > 0][:1]
        return Assign(task.id, tuple(self.order[i] for i in team)) if team else None

    def _team(self, free_order: list[int]) -> list[int]:
        """The smallest team of free robots that covers the needs, in rank order; when
        even the whole fleet could not, the best partial team of free robots now."""
        if not free_order:
            return []
        now_team = smallest_team(self.weights, self.capable, free_order, MAX_TEAM)
        if now_team.complete or not self.whole:
            return list(now_team.members)
        return []  # a whole team exists but some of it is busy: wait for it
