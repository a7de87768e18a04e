"""The event loop's state: one :class:`~socm.fleet.Fleet` (which decides nothing on its
own here: a planner does, through :mod:`socm.sim.view`), the robots' places,
arrival times and charges, the clock and the queue of events.
:func:`socm.sim.simulate.simulate` drives it.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import Any

import numpy as np

from ..core.allocation import Allocator
from ..fleet import Fleet
from ..fleet.dispatch import classes
from ..planners import TaskView
from .mission import Mission, SimTask

__all__ = ["Engine"]

# at one instant: work that ends counts before a failure at that same instant
_RANK = {"finish": 0, "charged": 1, "arrive": 2, "arrive_task": 3, "fail": 4}


class Engine:
    """The robots, the tasks and the clock of one run.

    Robots are rows (``index[name]``) of ``place``, ``ready`` (when a robot is at
    its place), ``charge`` and ``free`` (idle and holding no task, as the fleet
    says); ``next_place`` and ``next_free`` say where and when a robot holding a
    task is expected to be free. Robots of one ``type_of`` have the same
    capabilities; tasks of one ``kind_of`` the same requirements. The fleet's
    tasks are named as the mission's. ``freed`` lists the robots freed or failed,
    ``entered`` the tasks released or back in the queue, since the planner was
    last asked.
    """

    def __init__(self, mission: Mission, model: Allocator):
        self.mission = mission
        self.fleet = Fleet(model, heartbeat_timeout=math.inf, planner=None)
        self.names = [r.name for r in mission.robots]
        self.index = {n: i for i, n in enumerate(self.names)}
        self.place = np.array([r.place for r in mission.robots], dtype=np.intp)
        self.ready = np.zeros(len(self.names))
        self.charge = np.ones(len(self.names))
        type_of, self.types = classes(r.capabilities for r in mission.robots)
        self.type_of = np.array(type_of, dtype=np.intp)
        for robot in mission.robots:
            self.fleet.register_robot(robot.name, robot.capabilities, 0.0)
        self.free = np.ones(len(self.names), bool)
        self.alive = np.ones(len(self.names), bool)
        # where and when each robot is next free: its place and ready, or its task's
        # place and (expected) end while it holds one
        self.next_place = self.place.copy()
        self.next_free = np.zeros(len(self.names))
        kind_of, self.kinds = classes(t.requires for t in mission.tasks)
        self.kind_of = {t.id: k for t, k in zip(mission.tasks, kind_of, strict=True)}
        self.spec = {t.id: t for t in mission.tasks}
        self.views: dict[str, TaskView] = {}         # released tasks, as planners see them
        self.followers: dict[str, list[SimTask]] = {t.id: [] for t in mission.tasks}
        for task in mission.tasks:
            for before in task.after:
                self.followers[before].append(task)
        self.done: dict[str, float] = {}            # task id -> end time
        self.started: dict[str, float] = {}
        self.released: dict[str, float] = {}
        self.arrived: dict[str, set[str]] = {}
        self.team: dict[str, list[str]] = {}
        self.attempt: dict[str, int] = {}           # a task's assignment, to drop old events
        self.down: dict[str, float] = {}            # robots that failed, and when
        self.interrupted: dict[str, float] = {}     # task -> when a failure took its robot
        self.reassign: list[float] = []
        self.hit: set[str] = set()                  # tasks a failure interrupted
        self.distance = 0.0
        self.busy = 0.0
        self.charges = 0
        self.changed = True                         # since the planner last decided
        self.freed: list[int] = []                  # robots freed or failed since then
        self.entered: list[str] = []                # tasks queued since then
        self.queue: list[tuple[float, int, int, str, Any]] = []
        self.order = itertools.count()
        self.now = 0.0

    # -- reading --------------------------------------------------------------------------
    def arrival(self, i: int, task: SimTask | TaskView) -> float:
        """When robot ``i`` would be at ``task``'s place if sent now (:meth:`set_out`'s
        way, a detour to charge included)."""
        place, ready = self.place[i], self.ready[i]
        battery = self.mission.battery
        if battery is not None and self._charge_first(i, self.spec[task.id]):
            leg = self.mission.travel_time(place, battery.charger)
            ready = max(self.now, ready) + leg
            charge = self.charge[i] - leg * self.mission.speed / battery.range
            ready += max(0.0, 1.0 - charge) * battery.charge
            place = battery.charger
        return float(max(self.now, ready) + self.mission.travel_time(place, task.place))

    # -- changes --------------------------------------------------------------------------
    def push(self, at: float, kind: str, data: Any) -> None:
        heapq.heappush(self.queue, (at, _RANK[kind], next(self.order), kind, data))

    def _sync(self, names: list[str]) -> None:
        for name in names:
            i = self.index[name]
            free = self.fleet.robots[name].free(self.now, math.inf)
            if free and not self.free[i]:
                self.freed.append(i)
            self.free[i] = free

    def release(self, task: SimTask) -> None:
        """A task whose predecessors are done goes to the fleet."""
        submitted, _ = self.fleet.submit({"requires": task.requires}, self.now,
                                         policy="coalition", labels=[task.id],
                                         duration=task.duration, task_id=task.id)
        kind = self.kind_of[task.id]
        self.views[task.id] = TaskView(task.id, submitted.number, 0, "coalition",
                                       submitted.query, task.requires, kind, task.place,
                                       task.duration, self.now)
        self.released[task.id] = self.now
        self.entered.append(task.id)
        self.changed = True

    def move(self, name: str, place: int) -> None:
        """Send a robot to ``place``, where it is at ``ready`` (an idle robot sent ahead
        stays free for the fleet)."""
        i = self.index[name]
        leg = self.mission.travel_time(self.place[i], place)
        self.distance += leg * self.mission.speed
        self.ready[i] = max(self.now, self.ready[i]) + leg
        self.place[i] = place
        self.next_free[i], self.next_place[i] = self.ready[i], place
        if self.mission.battery is not None:
            self.charge[i] -= leg * self.mission.speed / self.mission.battery.range

    def assign(self, task_id: str, robots: list[str]) -> None:
        task = self.spec[task_id]
        self.fleet.assign(task_id, robots, self.now, reason="allocated")
        self._sync(robots)
        self.team[task_id] = list(robots)
        self.arrived[task_id] = set()
        attempt = self.attempt[task_id] = self.attempt.get(task_id, 0) + 1
        if task_id in self.interrupted:
            self.reassign.append(self.now - self.interrupted.pop(task_id))
        for name in robots:
            self.set_out(name, task)
            self.push(self.ready[self.index[name]], "arrive", (task_id, name, attempt))
        members = [self.index[n] for n in robots]
        self.next_free[members] = self.ready[members].max() + task.duration

    def refuse(self, task_id: str, missing: list[str], reason: str) -> None:
        """A planner's refusal: the task fails, undone."""
        self.fleet.refuse(task_id, self.now, missing, reason)

    def set_out(self, name: str, task: SimTask) -> None:
        """Send a robot to ``task``'s place, by the charger first if the battery rule
        says so (when even a full charge is short, it goes as it is); an idle robot
        sent ahead this way stays free for the fleet."""
        if self.mission.battery is not None and self._charge_first(self.index[name], task):
            self._go_charge(name)
        self.move(name, task.place)

    def _charge_first(self, i: int, task: SimTask) -> bool:
        """Does the battery rule send robot ``i`` to charge before ``task``: it lacks the
        charge to reach it, do it and reach the charger, and is not full?"""
        battery = self.mission.battery
        assert battery is not None
        way = (self.mission.travel_time(self.place[i], task.place)
               + self.mission.travel_time(task.place, battery.charger)) * self.mission.speed
        return bool(self.charge[i] < way / battery.range + task.duration / battery.work
                    and self.charge[i] < 1.0)

    def _go_charge(self, name: str) -> None:
        """To the charger, and there until full."""
        battery, i = self.mission.battery, self.index[name]
        assert battery is not None
        self.move(name, battery.charger)
        self.ready[i] += max(0.0, 1.0 - self.charge[i]) * battery.charge
        self.next_free[i] = self.ready[i]
        self.charge[i] = 1.0
        self.charges += 1

    def on_arrive(self, task_id: str, name: str, attempt: int) -> None:
        if attempt != self.attempt[task_id]:
            return  # the assignment this arrival was for was undone by a failure
        self.arrived[task_id].add(name)
        if self.arrived[task_id] == set(self.team[task_id]):
            self.started[task_id] = self.now
            self.fleet.start(task_id, self.now)
            members = [self.index[n] for n in self.team[task_id]]
            self.next_free[members] = self.now + self.spec[task_id].duration
            self.push(self.now + self.spec[task_id].duration, "finish", (task_id, attempt))

    def on_fail(self, name: str) -> None:
        """The robot stops for good; the fleet sends its task back to the queue, and
        its teammates are free where they are (or will be, those still travelling)."""
        holding = self.fleet.robots[name].task
        self.fleet.report(name, self.now, status="offline")
        self.down[name] = self.now
        self.alive[self.index[name]] = False
        self.freed.append(self.index[name])
        self.changed = True
        if holding is None:
            self._sync([name])
            return
        self.entered.append(holding)
        self._sync(self.team[holding])
        self.attempt[holding] += 1  # its pending arrivals and end no longer count
        for mate in self.team[holding]:
            i = self.index[mate]
            if holding in self.started:
                self.ready[i] = min(self.ready[i], self.now)
            self.next_free[i] = self.ready[i]
        self.started.pop(holding, None)
        self.interrupted[holding] = self.now
        self.hit.add(holding)

    def on_finish(self, task_id: str, attempt: int) -> list[SimTask]:
        if attempt != self.attempt[task_id]:
            return []
        self.done[task_id] = self.now
        duration, team = self.spec[task_id].duration, self.team[task_id]
        self.busy += duration * len(team)
        self.fleet.complete(task_id, self.now)
        battery = self.mission.battery
        for name in team:
            i = self.index[name]
            self.ready[i] = self.next_free[i] = self.now
            if battery is not None:
                self.charge[i] -= duration / battery.work
                if self.charge[i] < battery.reserve:  # the return-to-charge rule
                    self.fleet.report(name, self.now, status="charging")
                    self._go_charge(name)
                    self.push(self.ready[i], "charged", name)
        self._sync(team)
        self.changed = True
        return self.followers[task_id]

    def on_charged(self, name: str) -> None:
        if name not in self.down:
            self.fleet.report(name, self.now, status="idle")
            self._sync([name])
            self.changed = True
