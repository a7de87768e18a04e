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

import heapq
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numpy as np

from ..core.allocation import Allocation, split_coverage
from ..core.query import Query
from ..core.teams import MAX_TEAM, smallest_team
from .base import Action, Assign, FleetView, Plan, PlanContext, Refuse, TaskView

__all__ = ["RankedPlanner"]

#: What the fleet says of one query, action and the robots that may do it.
_AskedKey = tuple[Query, str, bytes]
#: Tasks decided alike: the same :class:`_Asked` and the same policy.
_Key = tuple[_AskedKey, str]
#: ``_Asked`` kept for reuse; past this many the oldest half is let go (a service's
#: distinct queries are not bounded; the queue's own kinds keep theirs).
MAX_ASKED = 4096


class RankedPlanner:
    """The map's ranking, the task's policy (:mod:`socm.planners.ranked`).

    Incremental: the queue is held by kind (what decides a task: its query, action,
    the robots that may do it, its policy), each kind's tasks by priority then age.
    A kind whose first task cannot go out now cannot send any of its later ones
    either, and more robots are needed to change that: so a decision looks only at
    the kinds a task entered, and those a robot freed since the last decision could
    serve. That decides as a scan of the whole queue would, and costs what changed,
    not what waits."""

    name: ClassVar[str] = "ranked"
    live: ClassVar[bool] = True

    def __init__(self, context: PlanContext | None = None):
        self._generation: int | None = None  # of the fleet the tables below are for
        self._caps = np.zeros((0, 0))  # each robot's capabilities (rows x features)
        self._asked: dict[_AskedKey, _Asked] = {}
        self._kinds: dict[_Key, _Kind] = {}
        self._kind_of: dict[str, _Key] = {}  # each waiting task's kind
        self._free: set[str] = set()  # free after the last decision

    def plan(self, view: FleetView) -> Plan:
        if view.generation != self._generation:  # robots or the model changed: afresh
            self._generation = view.generation
            self._caps = _capabilities(view)
            self._asked.clear()
            self._kinds.clear()
            self._kind_of.clear()
            self._free = set()
            entering = view.queue
        else:
            for task_id in view.left:
                self._forget(task_id)
            entering = [view.task(t) for t in view.entered]
        touched = {self._enter(view, task) for task in entering}
        free = {view.names[int(i)] for i in np.flatnonzero(view.free)}
        newly = free - self._free
        candidates = [key for key, kind in self._kinds.items()
                      if key in touched or kind.asked.unconditional(key[1])
                      or not newly.isdisjoint(kind.asked.useful_for(key[1]))]
        actions = self._decide(view, candidates, free) if free else []
        self._free = free
        return Plan(actions)

    # -- the queue by kind ------------------------------------------------------------
    def _enter(self, view: FleetView, task: TaskView) -> _Key:
        may = view.able(task)
        asked_key = (task.query, task.action, may.tobytes())
        asked = self._asked.get(asked_key)
        if asked is None:
            if len(self._asked) >= MAX_ASKED:
                for old in list(self._asked)[:MAX_ASKED // 2]:
                    del self._asked[old]
            asked = self._asked[asked_key] = _Asked.of(
                view, view.allocation(task.query), may, self._caps)
        key = (asked_key, task.policy)
        kind = self._kinds.get(key)
        if kind is None:
            kind = self._kinds[key] = _Kind(asked)
        if self._kind_of.get(task.id) != key:
            self._kind_of[task.id] = key
            kind.add((-task.priority, task.number, task.id))
        return key

    def _forget(self, task_id: str) -> None:
        key = self._kind_of.pop(task_id, None)
        if key is not None:
            kind = self._kinds[key]
            kind.live -= 1
            if len(kind.heap) > 2 * kind.live + 64:  # mostly tasks gone: let them go
                kind.heap = list({e for e in kind.heap if self._kind_of.get(e[2]) == key})
                heapq.heapify(kind.heap)

    def _head(self, view: FleetView, key: _Key) -> tuple[int, int, str] | None:
        """The kind's first task still waiting (those gone are let go); ``None``, and the
        kind forgotten, when none is."""
        kind = self._kinds[key]
        while kind.heap:
            entry = kind.heap[0]
            if self._kind_of.get(entry[2]) == key and view.queued(entry[2]):
                return entry
            heapq.heappop(kind.heap)
            if self._kind_of.get(entry[2]) == key:  # (left the queue unannounced)
                self._forget(entry[2])
        del self._kinds[key]
        return None

    def _decide(self, view: FleetView, candidates: list[_Key], free: set[str]
                ) -> list[Action]:
        """The candidate kinds' tasks in queue order, each kind until its first that
        waits."""
        heads = [(entry, key) for key in candidates
                 if (entry := self._head(view, key)) is not None]
        heapq.heapify(heads)
        actions: list[Action] = []
        while heads and free:
            (_, _, task_id), key = heapq.heappop(heads)
            kind = self._kinds[key]
            action = kind.asked.decide(view.task(task_id), free)
            if action is None:
                continue  # its later tasks would wait too
            heapq.heappop(kind.heap)
            self._forget(task_id)
            actions.append(action)
            if isinstance(action, Assign):
                free.difference_update(action.robots)
            if (entry := self._head(view, key)) is not None:
                heapq.heappush(heads, (entry, key))
        return actions


@dataclass
class _Kind:
    """The waiting tasks of one kind: a heap of (-priority, number, id); entries of
    tasks gone are let go when they come to the top, or all at once past twice the
    live ones."""

    asked: _Asked
    heap: list[tuple[int, int, str]] = field(default_factory=list)
    live: int = 0

    def add(self, entry: tuple[int, int, str]) -> None:
        heapq.heappush(self.heap, entry)
        self.live += 1


def _capabilities(view: FleetView) -> np.ndarray:
    """Each robot's capabilities as a row over the view's features."""
    features = view.feature_names
    by_type = np.array([[caps.get(f, 0.0) for f in features] for caps in view.types],
                       dtype=float).reshape(len(view.types), len(features))
    rows: np.ndarray = by_type[np.asarray(view.type_of, dtype=np.intp)]
    return rows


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
    useful: frozenset[str]  # robots that could take part (cover or fill any of it)
    covering: frozenset[str]  # robots that cover any of it
    whole_alone: frozenset[str]  # robots that can do it alone

    @classmethod
    def of(cls, view: FleetView, a: Allocation, may: np.ndarray, caps: np.ndarray
           ) -> _Asked:
        """``caps``: each robot's capabilities (view rows x features)."""
        need = a.needs
        ranking = [r for r in a.ranking if may[view.index[r["robot"]]]]
        order = [r["robot"] for r in ranking]
        cover = [r["coverage"] for r in ranking]
        weights = np.array([need.get(f, 0.0) for f in view.feature_names])
        rows = np.array([view.index[n] for n in order], dtype=np.intp)
        capable: np.ndarray = caps[rows] >= weights[None, :] if len(order) else \
            np.zeros((0, len(weights)), bool)
        able: list[bool] = np.asarray(capable.all(axis=1), bool).tolist()
        fills: list[bool] = np.asarray(capable[:, weights > 0].any(axis=1), bool).tolist()
        best_lacks = split_coverage(need, view.capabilities(order[0]))[1] if order else []
        useful = frozenset(n for n, c, f in zip(order, cover, fills, strict=True)
                           if c > 0 or f)
        return cls(a, order, cover, able, best_lacks, weights, capable, useful,
                   frozenset(n for n, c in zip(order, cover, strict=True) if c > 0),
                   frozenset(n for n, ok in zip(order, able, strict=True) if ok))

    def useful_for(self, policy: str) -> frozenset[str]:
        """The robots whose being free may let a task of ``policy`` go (what
        :meth:`decide` would send): one that can do it alone for ``refuse``, one that
        covers any of it for ``allocate``, any that could take part in a team."""
        if policy == "refuse":
            return self.whole_alone
        return self.useful if policy == "coalition" else self.covering

    @cached_property
    def whole(self) -> bool:
        """Could the whole fleet form a team that covers it?"""
        return smallest_team(self.weights, self.capable, list(range(len(self.order))),
                             MAX_TEAM).complete

    def unconditional(self, policy: str) -> bool:
        """Is a task of ``policy`` decided whichever robots are free (refused)?"""
        return policy == "refuse" and not any(self.able)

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
