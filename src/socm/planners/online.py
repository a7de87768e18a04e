"""The online planners ``socm`` and ``greedy``: one task at a time, by kind of task and
type of robot.

While some waiting task has a team: for each task the smallest team (``socm``:
of those, the one whose members the map ranks highest by coverage), the one
whose last member is there soonest; then ``socm`` sends the task that can start
soonest, ``greedy`` the one with the smallest team (then the soonest), ties the
higher priority, then the oldest, first. A smallest team never holds two robots
of one type, so each type stands for its best-placed robot and a decision costs
the robots times the waiting tasks in a few array operations, not a team search
per task.

``socm`` also counts robots holding a task, from where and when it is expected
to end: a task whose soonest team has busy members is held for them (each
robot is held for one task at most), its free members go ahead and wait
there, and it is sent when they are all free. ``greedy`` looks at free robots
only.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..core.query import Query
from ._teams import minimal_teams
from .base import Action, Assign, FleetView, GoAhead, Plan, PlanContext, TaskView

__all__ = ["GreedyPlanner", "SocmPlanner"]


class _Kind:
    """One kind of task's minimal teams, as a (teams, types) mask, their sizes, and
    for ``socm`` each team's standing by its members' coverage (0 the best)."""

    def __init__(self, teams: list[tuple[int, ...]], n_types: int, coverage: np.ndarray,
                 may: np.ndarray):
        self.teams = teams
        self.may = may  # the robots (rows) that may do the kind's tasks
        self.mask = np.zeros((len(teams), n_types), bool)
        for j, team in enumerate(teams):
            self.mask[j, list(team)] = True
        self.size = self.mask.sum(axis=1)
        profiles = [tuple(sorted(-coverage[t] for t in team)) for team in teams]
        ranks = {p: r for r, p in enumerate(sorted(set(profiles)))}
        self.standing = np.array([ranks[p] for p in profiles], dtype=np.intp)
        self.usable: dict[bytes, np.ndarray] = {}  # types at hand -> the teams to choose from


class _Online:
    """The loop both online planners share (see the module's docstring)."""

    live: ClassVar[bool] = True
    by_coverage: ClassVar[bool]
    ahead: ClassVar[bool]

    def __init__(self, context: PlanContext | None = None):
        self._generation: int | None = None
        self._kinds: dict[int, _Kind] = {}
        self._needs: dict[int, dict[str, float]] = {}
        self._sample: dict[int, TaskView] = {}  # a task of each kind (what it does)
        self._waiting: dict[int, dict[str, None]] = {}  # kind -> undecided tasks
        self._kind_of: dict[str, int] = {}  # of the undecided tasks
        self._held: dict[str, list[str]] = {}  # task -> its team, while some are busy
        self._holder: dict[str, str] = {}      # robot -> the task held for it

    def plan(self, view: FleetView) -> Plan:
        decision = _Decision(self, view)
        if view.generation != self._generation:  # other robots or another model: the
            # kinds are numbered afresh, and a hold with a robot that left is decided anew
            self._generation, self._kinds = view.generation, {}
            self._needs, self._sample = {}, {}
            undecided = [t for tasks in self._waiting.values() for t in tasks]
            self._waiting, self._kind_of = {}, {}
            for task_id, team in list(self._held.items()):
                if any(n not in view.index for n in team):
                    decision._unhold(task_id)
                    undecided.append(task_id)
            for task_id in undecided:
                if view.queued(task_id):
                    decision._wait(task_id)
        return decision.run()

    def _kind(self, view: FleetView, kind: int) -> _Kind:
        table = self._kinds.get(kind)
        if table is None:
            need = self._needs[kind]
            _, first = np.unique(view.type_of, return_index=True)  # one robot a type
            coverage = np.zeros(len(view.types))
            if self.by_coverage:  # the map's coverage of the kind, per type of robot
                ranking = view.allocation(Query.parse({"requires": need})).ranking
                by_robot = {r["robot"]: r["coverage"] for r in ranking}
                coverage = np.array([by_robot[view.names[i]] for i in first])
            may = view.able(self._sample[kind])  # robots that may do what it does
            some = np.zeros(len(view.types), bool)  # types with one that may
            some[view.type_of[may]] = True
            teams = [t for t in minimal_teams(need, view.types) if some[list(t)].all()]
            table = self._kinds[kind] = _Kind(teams, len(view.types), coverage, may)
        return table


class _Decision:
    """One call of an online planner: its own decisions so far (robots sent are no
    longer free and are next free after their new task) and the actions."""

    def __init__(self, planner: _Online, view: FleetView):
        self.p, self.view = planner, view
        self.actions: list[Action] = []
        # the view's own until this call sends a task (then copies it changes)
        self.free, self.next_free, self.next_place = view.free, view.next_free, view.next_place
        self._copied = False

    def run(self) -> Plan:
        p, view = self.p, self.view
        for task_id in view.left:  # canceled, or sent by another: no longer ours to decide
            if task_id in p._held:
                self._unhold(task_id)
            kind = p._kind_of.pop(task_id, None)
            if kind is not None:
                del p._waiting[kind][task_id]
        for task_id in view.entered:
            if task_id not in p._held:
                self._wait(task_id)
        for i in view.freed:  # free or gone down since the last decision
            held = p._holder.get(view.names[i])
            if held is None:
                continue
            task_id = held
            members = self._rows(p._held[task_id])
            if not view.alive[members].all():  # a member is down: decided anew
                self._unhold(task_id)
                self._wait(task_id)
            elif self.free[members].all():
                self._send(task_id, self._rows(self._unhold(task_id)))
            else:
                self._go_ahead(task_id, [i])
        taken = np.zeros(len(view.names), bool)
        taken[self._rows(list(p._holder))] = True
        while True:
            pool = np.flatnonzero((view.alive if p.ahead else self.free) & ~taken)
            if not len(pool):
                break
            has = np.zeros(len(view.types), bool)
            has[view.type_of[pool]] = True
            best = None
            for kind in sorted(p._waiting):
                if p._waiting[kind]:
                    found = self._best_of_kind(kind, pool, has)
                    if found is not None and (best is None or found[0] < best[0]):
                        best = found
            if best is None:
                break
            _, task_id, members = best
            if self.free[members].all():
                self._send(task_id, members)
            else:
                self._hold(task_id, members)
                taken[members] = True
        return Plan(self.actions)

    def _best_of_kind(self, kind: int, pool: np.ndarray, has: np.ndarray
                      ) -> tuple[tuple[float, ...], str, list[int]] | None:
        p, view = self.p, self.view
        table = p._kind(view, kind)
        if not table.may.all():  # (robots of the pool that may not do these tasks)
            pool = pool[table.may[pool]]
            has = np.zeros(len(view.types), bool)
            has[view.type_of[pool]] = True
        usable = table.usable.get(has.tobytes())
        if usable is None:
            ok = ~(table.mask & ~has[None, :]).any(axis=1)
            usable = np.flatnonzero(ok)
            if len(usable):
                usable = usable[table.size[usable] == table.size[usable].min()]
                if p.by_coverage:
                    usable = usable[table.standing[usable] == table.standing[usable].min()]
            table.usable[has.tobytes()] = usable
        if not len(usable):
            return None
        ids = list(p._waiting[kind])
        task_of = view.task
        tasks = [task_of(t) for t in ids]
        places = np.array([t.place for t in tasks], dtype=np.intp)
        when_free, where = ((self.next_free, self.next_place) if p.ahead
                            else (view.ready, view.place))
        involved = np.flatnonzero(table.mask[usable].any(axis=0))
        soonest = np.full((len(view.types), len(ids)), np.inf)
        nearest = np.zeros((len(view.types), len(ids)), dtype=np.intp)
        for t in involved:
            robots = pool[view.type_of[pool] == t]
            times = (np.maximum(view.now, when_free[robots])[:, None]
                     + view.travel_times(where[robots], places))
            pick = times.argmin(axis=0)
            nearest[t] = robots[pick]
            soonest[t] = times[pick, np.arange(len(ids))]
        start = np.where(table.mask[usable][:, :, None], soonest[None], -np.inf).max(axis=1)
        team = start.argmin(axis=0)  # per task, among its usable teams
        when = start[team, np.arange(len(ids))]
        numbers = np.array([t.number for t in tasks])
        rank = -np.array([t.priority for t in tasks])
        j = np.lexsort((numbers, when, rank))[0]
        size = int(table.size[usable[0]])
        key = (float(when[j]), size) if p.by_coverage else (size, float(when[j]))
        members = [int(nearest[t, j]) for t in table.teams[usable[team[j]]]]
        return (int(rank[j]), *key, int(numbers[j])), ids[j], members

    def _send(self, task_id: str, members: list[int]) -> None:
        view = self.view
        task = view.task(task_id)

        def eta(i: int) -> float:
            return max(view.now, float(view.ready[i])) + view.travel_time(view.place[i],
                                                                          task.place)

        order = sorted(members, key=lambda i: (eta(i), i))
        self.actions.append(Assign(task_id, tuple(view.names[i] for i in order)))
        arrive = max(view.arrival(i, task) for i in order)
        if not self._copied:
            self.free, self.next_free = self.free.copy(), self.next_free.copy()
            self.next_place, self._copied = self.next_place.copy(), True
        self.free[members] = False
        self.next_free[members] = arrive + task.duration
        self.next_place[members] = task.place
        self.p._waiting[task.kind].pop(task_id, None)
        self.p._kind_of.pop(task_id, None)

    def _go_ahead(self, task_id: str, members: list[int]) -> None:
        place = self.view.task(task_id).place
        for i in members:
            if self.free[i] and self.view.place[i] != place:
                self.actions.append(GoAhead(self.view.names[i], task_id))

    def _hold(self, task_id: str, members: list[int]) -> None:
        p = self.p
        del p._waiting[p._kind_of.pop(task_id)][task_id]
        team = [self.view.names[i] for i in members]
        p._held[task_id] = team
        p._holder.update(dict.fromkeys(team, task_id))
        self._go_ahead(task_id, members)

    def _unhold(self, task_id: str) -> list[str]:
        team = self.p._held.pop(task_id)
        for name in team:
            del self.p._holder[name]
        return team

    def _wait(self, task_id: str) -> None:
        task = self.view.task(task_id)
        self.p._needs.setdefault(task.kind, dict(task.needs))
        self.p._sample.setdefault(task.kind, task)
        self.p._waiting.setdefault(task.kind, {})[task_id] = None
        self.p._kind_of[task_id] = task.kind

    def _rows(self, names: list[str]) -> list[int]:
        return [self.view.index[n] for n in names]


class SocmPlanner(_Online):
    """The map's coverage first, then the soonest start, holding tasks for busy robots
    that will be there sooner (:mod:`socm.planners.online`)."""

    name: ClassVar[str] = "socm"
    by_coverage, ahead = True, True


class GreedyPlanner(_Online):
    """The smallest team of free robots first, then the soonest start
    (:mod:`socm.planners.online`)."""

    name: ClassVar[str] = "greedy"
    by_coverage, ahead = False, False
