"""What the planners that plan ahead share (``ssi``, ``cbba``, ``milp``): each robot's
plan (task ids in order), carried out stop by stop.

On every call a robot that is down leaves the plans and its tasks leave every
plan, to be won again; a robot going again (new, or back) gets an empty plan;
the waiting tasks no plan holds are added (:meth:`PlansAhead.extend`, the
planner's own); then the plans are followed: a free robot goes ahead to its
next stop, and a task is sent when it is the next stop of every robot planned
for it and all of them are free (the early ones waiting there).
"""

from __future__ import annotations

from typing import ClassVar

from .base import Action, Assign, FleetView, GoAhead, Plan, PlanContext, TaskView

__all__ = ["PlansAhead"]


class PlansAhead:
    """The plans, and with which task and when each ends (``until``, waits counted, for
    the robots whose plan changed since they last were free). Places are read from
    the view on each call (a live fleet numbers them afresh each time)."""

    live: ClassVar[bool] = True

    def __init__(self, context: PlanContext | None = None):
        self.context = context or PlanContext()
        self.plans: dict[str, list[str]] = {}
        self.until: dict[str, tuple[str, float]] = {}
        self.durations: dict[str, float] = {}  # of the tasks planned

    def plan(self, view: FleetView) -> Plan:
        for i in range(len(view.names)):  # going, and without a plan: one from now on
            if view.alive[i] and view.names[i] not in self.plans:
                self.plans[view.names[i]] = []
        self._drop_down(view)
        planned = {task_id for stops in self.plans.values() for task_id in stops}
        waiting = [t for t in view.queue if t.id not in planned]
        if waiting:
            for task in waiting:
                self.durations[task.id] = task.duration
            self.extend(view, waiting)
        return Plan(self._follow(view), {n: list(s) for n, s in self.plans.items() if s})

    def extend(self, view: FleetView, waiting: list[TaskView]) -> None:
        """Add the ``waiting`` tasks to the robots' plans (the planner's own rule)."""
        raise NotImplementedError

    # -- helpers for extend -----------------------------------------------------------
    def tail(self, view: FleetView, name: str, free: set[str]) -> tuple[int, float]:
        """Where and when a robot could take a new task: after its plan (``until``, waits
        counted), or where it is once there when it has none and is free."""
        i = view.index[name]
        here = (int(view.place[i]), max(view.now, float(view.ready[i])))
        if self.plans[name] or name not in free:
            if name in self.until:
                task_id, at = self.until[name]
            elif self.plans[name]:
                task_id, at = self._end(view, name, self.plans[name])
            else:
                return here
            return view.place_of(task_id), at
        return here

    def add(self, task: TaskView, team: list[str], start: float) -> None:
        """``task`` at the end of ``team``'s plans, starting at ``start``: each member ends
        where and when it does."""
        for name in team:
            self.plans[name].append(task.id)
            self.until[name] = (task.id, start + task.duration)

    # -- inside -----------------------------------------------------------------------
    def _end(self, view: FleetView, name: str, stops: list[str]) -> tuple[str, float]:
        """With which task and when a robot would end ``stops`` (not empty) on its own
        (waits not counted)."""
        i = view.index[name]
        place, at = int(view.place[i]), max(view.now, float(view.ready[i]))
        for task_id in stops:
            stop = view.place_of(task_id)
            at += view.travel_time(place, stop) + self.durations[task_id]
            place = stop
        return stops[-1], at

    def _drop_down(self, view: FleetView) -> None:
        """A robot down (or gone): its tasks leave every plan, to be won again."""
        for name in [n for n in self.plans
                     if n not in view.index or not view.alive[view.index[n]]]:
            for task_id in self.plans.pop(name):
                for other, stops in self.plans.items():
                    if task_id in stops:
                        stops.remove(task_id)
                        if stops:
                            self.until[other] = self._end(view, other, stops)
                        else:
                            self.until.pop(other, None)
            self.until.pop(name, None)

    def _follow(self, view: FleetView) -> list[Action]:
        actions: list[Action] = []
        free = {view.names[i] for i in range(len(view.names)) if view.free[i]}
        for name in sorted(free):
            stops = self.plans.get(name)
            if stops and view.place[view.index[name]] != view.place_of(stops[0]):
                actions.append(GoAhead(name, stops[0]))
        for task in view.queue:
            team = [n for n, stops in self.plans.items() if task.id in stops]
            if team and all(n in free and self.plans[n][0] == task.id for n in team):
                actions.append(Assign(task.id, tuple(team)))
                for n in team:
                    self.plans[n].pop(0)
                free -= set(team)
        return actions
