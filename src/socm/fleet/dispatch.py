"""The planners' caller in a live fleet: the fleet as a planner sees it
(:class:`LiveView`), and a plan carried out as events (:func:`carry_out`).

Where robots are and when they are free comes from what they report and what
the fleet sent them to do: a robot is where it last said it was, or, once the
fleet sent it somewhere (a task, or ahead to wait for one), at that place when
it should be there (``eta`` in the event: now, plus the travel from where it
was at ``speed``), until it reports again. A task's expected end is its
start (or, not started, its last member's arrival) plus its duration
estimate. A robot or task without a location travels 0 s: the planners then
decide by the map and the queue alone.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from functools import cached_property
from typing import Protocol

import numpy as np

from ..core.allocation import Allocation
from ..core.query import Query
from ..planners.base import Assign, GoAhead, Plan, Refuse, TaskView
from .events import Event, EventType, Location
from .state import RobotState, TaskState

__all__ = ["FleetState", "LiveView", "carry_out", "classes", "travel_time", "travel_times"]


class FleetState(Protocol):
    """What the live view reads of a fleet (:class:`~socm.fleet.Fleet` is one)."""

    robots: dict[str, RobotState]
    tasks: dict[str, TaskState]
    heartbeat_timeout: float
    speed: float
    generation: int
    fresh_planner: bool
    freed_log: list[str]
    entered_log: list[str]
    left_log: list[str]

    @property
    def feature_names(self) -> Sequence[str]: ...

    def queued_tasks(self) -> Iterable[TaskState]: ...

    def queued_task(self, task_id: str) -> TaskState | None: ...

    def allocation(self, query: Query) -> Allocation: ...

    def kind(self, needs: Mapping[str, float], action: str = "noop",
             refused_by: Iterable[str] = ()) -> int: ...

    def dispatched(self, task: TaskState, team: list[str], now: float, reason: str,
                   eta: dict[str, float] | None = None) -> Event: ...

    def refused(self, task: TaskState, now: float, missing: list[str], reason: str
                ) -> Event: ...

    def apply(self, event: Event) -> None: ...


def classes(weights: Iterable[Mapping[str, float]]
            ) -> tuple[list[int], list[dict[str, float]]]:
    """Each mapping's class (the same items, the same class, numbered as first seen)
    and one mapping per class."""
    seen: dict[tuple[tuple[str, float], ...], int] = {}
    of = [seen.setdefault(tuple(sorted(w.items())), len(seen)) for w in weights]
    return of, [dict(c) for c in seen]


def travel_times(coords: np.ndarray, speed: float, a: np.ndarray, b: np.ndarray
                 ) -> np.ndarray:
    """Seconds from each place of ``a`` (rows of ``coords``) to each of ``b``: their
    distance over ``speed``; a place without a position (NaN) is 0 s away."""
    gap = coords[a][:, None, :] - coords[b][None, :, :]
    out: np.ndarray = np.nan_to_num(np.hypot(gap[..., 0], gap[..., 1]) / speed, nan=0.0)
    return out


def travel_time(coords: np.ndarray, speed: float, a: int, b: int) -> float:
    """:func:`travel_times` of one pair."""
    t = float(np.hypot(*(coords[a] - coords[b]))) / speed
    return 0.0 if t != t else t  # NaN: a place without a position


class LiveView:
    """A live fleet at ``now``, as a :class:`~socm.planners.base.FleetView` (what a
    planner does not read is not computed)."""

    def __init__(self, fleet: FleetState, now: float):
        self._fleet, self.now = fleet, now
        self._robots = list(fleet.robots.values())
        self.names = [r.name for r in self._robots]
        self.index = {n: i for i, n in enumerate(self.names)}
        self.generation = fleet.generation
        self.feature_names = fleet.feature_names
        # places, numbered from 1 as first asked for (0: no position known), and the
        # tasks' views, each made when a planner first asks
        self._numbered: dict[tuple[float, float], int] = {}
        self._positions: list[tuple[float, float]] = [(np.nan, np.nan)]
        self._coords_array = np.array(self._positions, float)
        self._views: dict[str, TaskView] = {}

    # -- robots -----------------------------------------------------------------------
    @cached_property
    def _types(self) -> tuple[np.ndarray, list[dict[str, float]]]:
        """Robots alike in their capabilities and in the actions they list."""
        seen: dict[tuple[tuple[tuple[str, float], ...], tuple[str, ...] | None], int] = {}
        of = [seen.setdefault((tuple(sorted(r.capabilities.items())), r.actions), len(seen))
              for r in self._robots]
        return np.array(of, dtype=np.intp), [dict(caps) for caps, _ in seen]

    def able(self, task: TaskView) -> np.ndarray:
        able = self._able.get(task.action)
        if able is None:
            able = self._able[task.action] = np.array([r.can(task.action)
                                                        for r in self._robots], bool)
        refused = self._fleet.tasks[task.id].refused_by
        if refused:  # robots that would not take it are not asked again
            able = able.copy()
            able[[self.index[n] for n in refused if n in self.index]] = False
        return able

    @cached_property
    def _able(self) -> dict[str, np.ndarray]:
        return {}

    @property
    def type_of(self) -> np.ndarray:
        of: np.ndarray = self._types[0]
        return of

    @property
    def types(self) -> list[dict[str, float]]:
        return self._types[1]

    @cached_property
    def free(self) -> np.ndarray:
        timeout = self._fleet.heartbeat_timeout
        return np.array([r.free(self.now, timeout) for r in self._robots], bool)

    @cached_property
    def alive(self) -> np.ndarray:
        timeout = self._fleet.heartbeat_timeout
        return np.array([r.going(self.now, timeout) for r in self._robots], bool)

    def capabilities(self, name: str) -> Mapping[str, float]:
        return self._fleet.robots[name].capabilities

    @property
    def freed(self) -> list[int]:
        return [self.index[n] for n in self._fleet.freed_log if n in self.index]

    # -- places and times ---------------------------------------------------------------
    # A task's place is numbered only when a planner asks, so a decision costs what it
    # reads, not the length of the queue.
    def _place(self, location: Location | None) -> int:
        if location is None:
            return 0
        xy = (location["x"], location["y"])
        number = self._numbered.get(xy)
        if number is None:
            number = self._numbered[xy] = len(self._positions)
            self._positions.append(xy)
        return number

    @property
    def _coords(self) -> np.ndarray:
        if len(self._coords_array) != len(self._positions):  # (places added since)
            self._coords_array = np.array(self._positions, float)
        return self._coords_array

    @cached_property
    def place(self) -> np.ndarray:
        return np.array([self._place(r.bound_for or r.location) for r in self._robots],
                        dtype=np.intp)

    @cached_property
    def ready(self) -> np.ndarray:
        return np.array([r.arrives if r.bound_for is not None else self.now
                         for r in self._robots])

    @cached_property
    def _next(self) -> tuple[np.ndarray, np.ndarray]:
        """Where and when each robot is next free: its task's place and expected end."""
        tasks = self._fleet.tasks
        next_place, next_free = self.place.copy(), self.ready.copy()
        for i, robot in enumerate(self._robots):
            if robot.task is None:
                continue
            task = tasks[robot.task]
            if task.started is not None:
                end = task.started
            else:  # its last member's arrival
                members = [self.index[n] for n in task.assigned_to if n in self.index]
                end = max(max(self.now, self.ready[m])
                          + self.travel_time(self.place[m], self._place(task.location))
                          for m in members)
            next_free[i] = end + (task.duration or 0.0)
            if task.location is not None:
                next_place[i] = self._place(task.location)
        return next_place, next_free

    @property
    def next_place(self) -> np.ndarray:
        return self._next[0]

    @property
    def next_free(self) -> np.ndarray:
        return self._next[1]

    def travel_times(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return travel_times(self._coords, self._fleet.speed, np.asarray(a),
                            np.asarray(b))

    def travel_time(self, a: int, b: int) -> float:
        return travel_time(self._coords, self._fleet.speed, a, b)

    def arrival(self, robot: int, task: TaskView) -> float:
        return (max(self.now, float(self.ready[robot]))
                + self.travel_time(self.place[robot], task.place))

    # -- tasks ------------------------------------------------------------------------
    # Built per task as asked (a planner that reads only what entered the queue reads
    # no more), the whole queue only when asked for.
    def _view(self, t: TaskState) -> TaskView:
        view = self._views.get(t.id)
        if view is None:
            fleet = self._fleet
            needs = fleet.allocation(t.query).needs
            action = t.action_type
            view = self._views[t.id] = TaskView(
                t.id, t.number, t.priority, t.policy, t.query, needs,
                fleet.kind(needs, action, t.refused_by), self._place(t.location),
                t.duration or 0.0, t.created, action)
        return view

    def _waiting(self, task_id: str) -> TaskState | None:
        """The queued task ``task_id`` if it may start now."""
        t = self._fleet.queued_task(task_id)
        if t is None or (t.earliest_start is not None and t.earliest_start > self.now):
            return None
        return t

    @cached_property
    def queue(self) -> list[TaskView]:
        now = self.now
        waiting = sorted((t for t in self._fleet.queued_tasks()
                          if t.earliest_start is None or t.earliest_start <= now),
                         key=lambda t: (-t.priority, t.number))
        return [self._view(t) for t in waiting]

    def task(self, task_id: str) -> TaskView:
        t = self._waiting(task_id)
        if t is None:
            raise KeyError(task_id)
        return self._view(t)

    def queued(self, task_id: str) -> bool:
        return self._waiting(task_id) is not None

    def place_of(self, task_id: str) -> int:
        return self._place(self._fleet.tasks[task_id].location)

    @property
    def entered(self) -> list[str]:
        if self._fleet.fresh_planner:  # it knows nothing yet: all that waits is new to it
            return [t.id for t in self.queue]
        return [t for t in self._fleet.entered_log if self.queued(t)]

    @property
    def left(self) -> list[str]:
        return self._fleet.left_log

    def allocation(self, query: Query) -> Allocation:
        return self._fleet.allocation(query)


def carry_out(fleet: FleetState, plan: Plan, view: LiveView, now: float) -> list[Event]:
    """Apply ``plan``'s actions in order, as events: an assignment dispatches the team
    (each member expected at the task at its arrival), a robot sent ahead is on its
    way, a refused task fails. An action the fleet cannot carry out is a planner's
    bug (a ``ValueError``)."""
    events = []
    for action in plan.actions:
        if isinstance(action, Assign):
            task = fleet.tasks.get(action.task)
            if task is None or task.status != "queued" or not view.queued(task.id):
                raise ValueError(f"a planner assigned {action.task!r}, which is not queued")
            if not action.robots or len(set(action.robots)) != len(action.robots):
                raise ValueError(f"a planner assigned {action.task!r} to {action.robots!r}")
            for name in action.robots:
                robot = fleet.robots.get(name)
                if robot is None or robot.task is not None or not robot.free(
                        now, fleet.heartbeat_timeout):
                    raise ValueError(f"a planner assigned {action.task!r} to {name!r}, "
                                     "which is not free")
            target = view.task(task.id)
            eta = {n: view.arrival(view.index[n], target) for n in action.robots}
            event = fleet.dispatched(task, list(action.robots), now, "dispatched", eta)
        elif isinstance(action, GoAhead):
            target = view.task(action.task)
            robot = fleet.robots.get(action.robot)
            if robot is None or not robot.free(now, fleet.heartbeat_timeout):
                raise ValueError(f"a planner sent {action.robot!r} ahead, which is not free")
            event = Event(EventType.ROBOT_SENT, now, robot=action.robot, task=action.task,
                          reason=f"sent ahead to {action.task}, to wait for its team",
                          data={"task": action.task,
                                "location": fleet.tasks[action.task].location,
                                "eta": view.arrival(view.index[action.robot], target)})
        elif isinstance(action, Refuse):
            if not view.queued(action.task):
                raise ValueError(f"a planner refused {action.task!r}, which is not queued")
            event = fleet.refused(fleet.tasks[action.task], now, list(action.missing),
                                  action.reason)
        else:
            raise ValueError(f"not a planner's action: {action!r}")
        fleet.apply(event)
        events.append(event)
    return events
