"""Robots, tasks and their events: the state machine a live fleet runs on.

Robots have a status (``idle``, ``working``, ``charging``, ``error``,
``offline``: Open-RMF's names), a battery in [0, 1], an optional location
``{x, y}``, capabilities (weights, as in a scenario) and the time of their last
report; a robot silent for ``heartbeat_timeout`` seconds (30 by default, as
VDA 5050's longest state interval) is stale and goes offline.

Tasks carry a :class:`~socm.Query`, a priority (higher first), an optional
earliest start, labels, a requester, a policy and a status: ``queued``,
``dispatched`` (assigned, not started), ``underway``, ``completed``,
``failed`` or ``canceled``. Allocation is instant: a task goes at once to its
best free robot by the model's ranking over the live fleet (a team under
``policy="coalition"``); a robot works one task at a time and a team holds all
its members; a task whose suitable robots are all busy waits, queued by
priority then age, and goes out the moment one is free. ``policy="refuse"``
fails a task no robot of the fleet can fully do, naming what is missing. A
robot that goes offline, errs, goes stale, or loses a capability its task
needs sends the task back to the queue, to be reassigned across the whole
fleet. Every change is an :class:`Event` with a reason.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.allocation import Allocator, split_coverage
from ..core.errors import InputError
from ..core.names import clean_name, feature_weights, unknown
from ..core.params import check_choice
from ..core.query import Query
from ..core.teams import smallest_team

__all__ = ["OPEN", "ROBOT_STATUSES", "TASK_STATUSES", "Event", "Fleet", "FleetError",
           "RobotState", "TaskState"]

ROBOT_STATUSES = ("idle", "working", "charging", "error", "offline")
TASK_STATUSES = ("queued", "dispatched", "underway", "completed", "failed", "canceled")
#: Tasks not yet ended.
OPEN = ("queued", "dispatched", "underway")
_ENDINGS = ("task_completed", "task_failed", "task_canceled")
#: Statuses in which a robot cannot keep a task.
_LOST = ("error", "offline")
FLEET_POLICIES = ("allocate", "refuse", "coalition")
#: Largest coalition tried under ``policy="coalition"`` (k of kWTA).
MAX_TEAM = 3
#: Robots of a task's ranking kept with it (the best first): enough to see why it
#: went where it did, without copying a large fleet into every event.
RANKING_KEPT = 10
#: Allocations kept for reuse (one per distinct query).
MAX_ALLOCATIONS = 4096


class FleetError(InputError):
    """A request the fleet cannot take: an unknown robot or task (``not_found``), a
    name taken or a task in a state that forbids it (``conflict``)."""

    default_code = "conflict"


@dataclass
class RobotState:
    name: str
    capabilities: dict[str, float]
    status: str = "idle"
    battery: float | None = None
    location: dict | None = None
    last_report: float = 0.0
    task: str | None = None

    def stale(self, now: float, timeout: float) -> bool:
        return now - self.last_report > timeout

    def free(self, now: float, timeout: float) -> bool:
        """Idle, holding no task, and heard from lately: it can take a task."""
        return self.status == "idle" and self.task is None and not self.stale(now, timeout)

    def to_dict(self, now: float, timeout: float) -> dict:
        return {"name": self.name, "status": self.status, "battery": self.battery,
                "location": self.location, "capabilities": dict(self.capabilities),
                "task_id": self.task, "unix_millis_time": _millis(self.last_report),
                "stale": self.stale(now, timeout)}


@dataclass
class TaskState:
    id: str
    number: int
    query: Query
    created: float
    priority: int = 0
    policy: str = "allocate"
    labels: list[str] = field(default_factory=list)
    requester: str | None = None
    request_id: str | None = None
    earliest_start: float | None = None
    status: str = "queued"
    assigned_to: list[str] = field(default_factory=list)
    coverage: float | None = None
    missing: list[str] = field(default_factory=list)
    ranking: list[dict] = field(default_factory=list)
    started: float | None = None
    finished: float | None = None
    reason: str = ""

    @classmethod
    def submitted(cls, event: Event) -> TaskState:
        """The task a ``task_submitted`` event creates."""
        d = event.data
        return cls(event.task, d["number"], Query.parse(d["query"]), event.time, d["priority"],
                   d["policy"], list(d["labels"]), d["requester"], d["request_id"],
                   d["earliest_start"], reason=event.reason)

    @classmethod
    def replayed(cls, events: list[Event]) -> TaskState:
        """The task as its own events, oldest first, leave it (one no longer held in
        a fleet's memory, read back from a log)."""
        task = cls.submitted(events[0])
        for event in events[1:]:
            task.apply(event)
        return task

    def apply(self, event: Event) -> None:
        """This task's own part of a later event about it (the fleet does the rest)."""
        kind, data = event.type, event.data
        if kind == "task_dispatched":
            self.status, self.assigned_to = "dispatched", list(data["robots"])
            self.coverage, self.missing = data["coverage"], list(data["missing"])
            self.ranking = [dict(r) for r in data["ranking"]]
        elif kind == "task_started":
            self.status, self.started = "underway", event.time
        elif kind in _ENDINGS:
            self.status, self.finished = kind.removeprefix("task_"), event.time
            if "missing" in data:
                self.missing = list(data["missing"])
        elif kind == "task_requeued":
            self.status, self.assigned_to, self.started = "queued", [], None
        else:
            raise ValueError(f"not an event of a task's own: {kind!r}")
        self.reason = event.reason

    def to_dict(self) -> dict:
        """The task as the service answers it (field names as Open-RMF's task state)."""
        return {
            "booking": {"id": self.id, "request_id": self.request_id,
                        "unix_millis_request_time": _millis(self.created),
                        "unix_millis_earliest_start_time": _millis(self.earliest_start),
                        "priority": self.priority, "labels": list(self.labels),
                        "requester": self.requester},
            "query": self.query.to_dict(),
            "policy": self.policy,
            "status": self.status,
            "assigned_to": list(self.assigned_to),
            "coverage": self.coverage,
            "missing": list(self.missing),
            "ranking": [dict(r) for r in self.ranking],
            "unix_millis_start_time": _millis(self.started),
            "unix_millis_finish_time": _millis(self.finished),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Event:
    """One change: its ``type``, when, to which robot and task, why, and what
    (``data``). ``seq`` is set where events are stored (``None`` before)."""

    type: str
    time: float
    robot: str | None = None
    task: str | None = None
    reason: str = ""
    data: dict = field(default_factory=dict)
    seq: int | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        out["unix_millis_time"] = _millis(out.pop("time"))
        return out


def _millis(t: float | None) -> int | None:
    return None if t is None else int(round(t * 1000))


class Fleet:
    """A live fleet on a fitted model (a :class:`~socm.SOCM` or an ensemble).

    Commands (``register_robot``, ``report``, ``submit``, ``start``,
    ``complete``, ``fail``, ``cancel``, ``remove_robot``, ``sweep``,
    ``switch_model``) take the time ``now`` (seconds), apply the events they
    cause and return them; :meth:`apply` is the one state transition.

    A long-running fleet need not hold its whole history: with ``keep_finished``
    it holds at most that many ended tasks (the first ended leave first), and
    :meth:`task` reads a task that left back with ``load_task(task_id)`` (the
    service reads its events from the database). Open tasks are always held.
    Given ``find_request`` (request id -> task id or ``None``), the request id
    of a task that left is forgotten too, and looked up that way when a client
    retries late; without it, request ids are all held.

    With ``auto_dispatch=False`` the fleet sends no task on its own: another
    allocator (an auction, a planner) decides, and :meth:`assign` carries its
    decisions through the same state machine.
    """

    def __init__(self, model: Allocator, heartbeat_timeout: float = 30.0, *,
                 keep_finished: int | None = None,
                 load_task: Callable[[str], TaskState] | None = None,
                 find_request: Callable[[str], str | None] | None = None,
                 auto_dispatch: bool = True):
        if not (isinstance(heartbeat_timeout, int | float) and heartbeat_timeout > 0):
            raise InputError(f"heartbeat_timeout must be a number > 0, got "
                             f"{heartbeat_timeout!r}", ("heartbeat_timeout",),
                             code="out_of_range")
        self.model = model
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.robots: dict[str, RobotState] = {}
        self.tasks: dict[str, TaskState] = {}
        self.by_request: dict[str, str] = {}
        self.seq = 0
        self.last_number = 0  # of the newest task; task ids are task-<number>
        self.applied = 0  # events applied: a store sees whether a failed command changed us
        # kept by apply, so dispatching costs what is queued and idle, not the history
        self._queued: dict[str, TaskState] = {}
        self._idle: set[str] = set()  # idle robots holding no task (stale or not)
        self._live: Allocator | None = None  # the model over the registered robots
        # query -> its allocation on the live model: tasks asking the same share it
        self._allocations: dict[Query, object] = {}
        self.keep_finished, self._load_task = keep_finished, load_task
        self._find_request = find_request
        self._forgot_requests = False  # has a request id left memory (ask find_request)?
        self.auto_dispatch = auto_dispatch
        self._finished: deque[str] = deque()  # ended tasks held, the first ended first

    # -- reading --------------------------------------------------------------------------
    def robot(self, name: str) -> RobotState:
        if name not in self.robots:
            raise FleetError(f"no robot '{name}'", ("robots", name), code="not_found")
        return self.robots[name]

    def task(self, task_id: str) -> TaskState:
        task = self.tasks.get(task_id)
        if task is None and self._load_task is not None and self._left(task_id):
            task = self._load_task(task_id)
        if task is None:
            raise FleetError(f"no task '{task_id}'", ("tasks", task_id), code="not_found")
        return task

    def queue(self) -> list[TaskState]:
        """Queued tasks in the order they are served: priority, then age."""
        return sorted(self._queued.values(), key=lambda t: (-t.priority, t.number))

    # -- commands -------------------------------------------------------------------------
    def register_robot(self, name: str, capabilities, now: float, *, status: str = "idle",
                       battery: float | None = None, location: dict | None = None
                       ) -> list[Event]:
        name = clean_name(name, "a robot name", ("name",))
        if name in self.robots:
            raise FleetError(f"robot '{name}' exists already", ("name",))
        caps = self._capabilities(capabilities)
        check_choice("status", status, ROBOT_STATUSES)
        data = {"capabilities": caps, "status": status, "battery": _battery(battery),
                "location": _location(location)}
        return self._run([Event("robot_registered", now, robot=name, reason="registered",
                                data=data)], now)

    def remove_robot(self, name: str, now: float) -> list[Event]:
        robot = self.robot(name)
        events = []
        if robot.task is not None:
            events.append(self._requeue(self.tasks[robot.task], now, name,
                                        f"robot '{name}' was removed"))
        events.append(Event("robot_removed", now, robot=name, reason="removed"))
        return self._run(events, now)

    def report(self, name: str, now: float, *, status: str | None = None,
               battery: float | None = None, location: dict | None = None,
               capabilities=None) -> list[Event]:
        """A robot's report: a heartbeat, and whatever changed (an event only then)."""
        change = self.report_changes(name, status=status, battery=battery, location=location,
                                     capabilities=capabilities)
        robot = self.robots[name]
        robot.last_report = max(robot.last_report, now)  # a heartbeat: no event of its own
        if not change:
            return []
        events = [Event("robot_reported", now, robot=name, reason="reported", data=change)]
        if robot.task is not None:
            task = self.tasks[robot.task]
            lost = change.get("status") in _LOST
            losing = "capabilities" in change and self._team_loses(task, name,
                                                                   change["capabilities"])
            if lost or losing:
                why = (f"robot '{name}' is {change['status']}" if lost else
                       f"robot '{name}' lost a capability the task needs")
                events.append(self._requeue(task, now, name, why))
        return self._run(events, now)

    def report_changes(self, name: str, *, status: str | None = None,
                       battery: float | None = None, location: dict | None = None,
                       capabilities=None) -> dict:
        """What a report would change (checked, nothing applied): ``{}`` for a bare
        heartbeat."""
        robot = self.robot(name)
        change: dict = {}
        if status is not None:
            check_choice("status", status, ROBOT_STATUSES)
            if status != robot.status:
                change["status"] = status
        if battery is not None and _battery(battery) != robot.battery:
            change["battery"] = _battery(battery)
        if location is not None and _location(location) != robot.location:
            change["location"] = _location(location)
        if capabilities is not None:
            caps = self._capabilities(capabilities)
            if caps != robot.capabilities:
                change["capabilities"] = caps
        return change

    def submit(self, query, now: float, *, priority: int = 0, policy: str = "allocate",
               labels=(), requester: str | None = None, request_id: str | None = None,
               earliest_start: float | None = None, loc: tuple = ("query",)
               ) -> tuple[TaskState, list[Event]]:
        """A new task; the same ``request_id`` again returns the first task and does
        nothing (a client may retry safely). Errors about the query are at ``loc``."""
        if request_id is not None:
            known = self.by_request.get(request_id)
            if known is None and self._forgot_requests:
                known = self._find_request(request_id)
            if known is not None:
                return self.task(known), []
        q = Query.parse(query, loc)
        scn = self.model.scenario_
        q.check(scn.task_ids, scn.feature_names, loc)
        check_choice("policy", policy, FLEET_POLICIES)
        if isinstance(priority, bool) or not isinstance(priority, int):
            raise InputError(f"priority must be an integer, got {priority!r}", ("priority",),
                             code="wrong_type")
        number = self.last_number + 1
        task_id = f"task-{number}"
        data = {"number": number, "query": q.to_dict(), "priority": priority, "policy": policy,
                "labels": [str(label) for label in labels], "requester": requester,
                "request_id": request_id, "earliest_start": earliest_start}
        events = self._run([Event("task_submitted", now, task=task_id, reason="submitted",
                                  data=data)], now)
        return self.tasks[task_id], events

    def assign(self, task_id: str, robots: list[str], now: float,
               reason: str = "assigned") -> list[Event]:
        """Send ``robots`` (free ones, the first leading) to the queued task ``task_id``:
        what another allocator decided, through the same state machine."""
        task = self._open(task_id, ("queued",), "be assigned")
        if task.earliest_start is not None and task.earliest_start > now:
            raise FleetError(f"task '{task_id}' may not start before its earliest start",
                             ("tasks", task_id))
        if not robots or len(set(robots)) != len(robots):
            raise FleetError("a task is assigned one or more different robots",
                             ("robots",), code="invalid_input")
        for name in robots:
            robot = self.robot(name)
            if not robot.free(now, self.heartbeat_timeout):
                raise FleetError(f"robot '{name}' is not free ({robot.status}"
                                 f"{', on ' + robot.task if robot.task else ''})",
                                 ("robots", name))
        a = self._allocation(task.query)
        return self._run([self._dispatched(task, list(robots), a, now, reason)], now)

    def start(self, task_id: str, now: float, by: str | None = None) -> list[Event]:
        task = self._open(task_id, ("dispatched",), "start")
        return self._run([Event("task_started", now, task=task.id, reason=_by("started", by))],
                         now)

    def complete(self, task_id: str, now: float, by: str | None = None) -> list[Event]:
        task = self._open(task_id, ("dispatched", "underway"), "complete")
        return self._run([Event("task_completed", now, task=task.id,
                                reason=_by("completed", by))], now)

    def fail(self, task_id: str, now: float, reason: str = "", by: str | None = None
             ) -> list[Event]:
        task = self._open(task_id, ("dispatched", "underway"), "fail")
        return self._run([Event("task_failed", now, task=task.id,
                                reason=_by(reason or "failed", by))], now)

    def cancel(self, task_id: str, now: float, by: str | None = None) -> list[Event]:
        task = self._open(task_id, OPEN, "cancel")
        return self._run([Event("task_canceled", now, task=task.id,
                                reason=_by("canceled", by))], now)

    def sweep(self, now: float) -> list[Event]:
        """What time alone changes: robots gone silent go offline (their tasks back to the
        queue), and tasks whose earliest start has come are dispatched."""
        events = []
        for robot in self.robots.values():
            if robot.status != "offline" and robot.stale(now, self.heartbeat_timeout):
                why = f"no report for {self.heartbeat_timeout:g} s"
                if robot.task is not None:
                    events.append(self._requeue(self.tasks[robot.task], now, robot.name,
                                                f"robot '{robot.name}' is stale ({why})"))
                events.append(Event("robot_reported", now, robot=robot.name,
                                    reason=f"stale: {why}", data={"status": "offline"}))
        return self._run(events, now)

    def switch_model(self, model: Allocator, now: float, label: str = "",
                     model_id: int | None = None) -> list[Event]:
        """Allocate with ``model`` from now on; tasks in flight keep their assignments.
        ``model_id`` is recorded in the event, for whoever stores the models."""
        if model.scenario_.feature_names != self.model.scenario_.feature_names:
            raise FleetError("the new model's features differ from the old one's; tasks in "
                             "flight could not be read", ("model",))
        self.use_model(model)
        scn = model.scenario_
        return self._run([Event("model_changed", now, reason=label or "model changed",
                                data={"model_id": model_id, "tasks": len(scn.tasks),
                                      "features": len(scn.features)})], now)

    def use_model(self, model: Allocator) -> None:
        """Swap the model without an event (replaying a ``model_changed`` event)."""
        self.model = model
        self._fleet_changed()

    # -- the state transition -------------------------------------------------------------
    def apply(self, event: Event) -> None:
        """Apply one event: the only way the fleet's state changes."""
        self.applied += 1
        if event.seq is not None:
            self.seq = max(self.seq, event.seq)
        kind, data, t = event.type, event.data, event.time
        if kind == "robot_registered":
            self.robots[event.robot] = RobotState(
                event.robot, dict(data["capabilities"]), data["status"], data["battery"],
                data["location"], last_report=t)
            self._fleet_changed()
            self._note_idle(event.robot)
        elif kind == "robot_removed":
            del self.robots[event.robot]
            self._idle.discard(event.robot)
            self._fleet_changed()
        elif kind == "robot_reported":
            robot = self.robots[event.robot]
            for key in ("status", "battery", "location"):
                if key in data:
                    setattr(robot, key, data[key])
            if "capabilities" in data:
                robot.capabilities = dict(data["capabilities"])
                self._fleet_changed()
            if not event.reason.startswith("stale"):
                robot.last_report = max(robot.last_report, t)
            self._note_idle(event.robot)
        elif kind == "task_submitted":
            task = TaskState.submitted(event)
            self.tasks[task.id] = task
            self._queued[task.id] = task
            self.last_number = max(self.last_number, task.number)
            if task.request_id is not None:
                self.by_request[task.request_id] = task.id
        elif kind == "model_changed":
            pass  # the model itself is swapped by switch_model, or use_model on replay
        elif kind.startswith("task_"):
            task = self.tasks[event.task]
            if kind == "task_requeued":
                self._release(task)  # before the task forgets its robots
            task.apply(event)
            if kind == "task_dispatched":
                del self._queued[task.id]
                for name in task.assigned_to:
                    self.robots[name].task = task.id
                    self._idle.discard(name)
            elif kind == "task_requeued":
                self._queued[task.id] = task
            elif kind in _ENDINGS:
                self._queued.pop(task.id, None)
                self._release(task)
                self._retire(task.id)
        else:
            raise ValueError(f"unknown event type {kind!r}")

    # -- inside ---------------------------------------------------------------------------
    def _run(self, events: list[Event], now: float) -> list[Event]:
        """Apply ``events``, then dispatch what can go out now; all the events."""
        for event in events:
            self.apply(event)
        return events + (self._dispatch(now) if self.auto_dispatch else [])

    def _dispatch(self, now: float) -> list[Event]:
        """Queued tasks in order, each to its best free robot (or team), or failed under
        ``refuse`` when no robot of the fleet can do it; the others wait."""
        events: list[Event] = []
        if not self._queued or not self._idle:  # nothing waits, or nobody is free
            return events
        timeout = self.heartbeat_timeout
        free = {n for n in self._idle if not self.robots[n].stale(now, timeout)}
        if not free:
            return events
        for task in self.queue():
            if task.earliest_start is not None and task.earliest_start > now:
                continue
            event = self._decide(task, now, free)
            if event is not None:
                self.apply(event)
                events.append(event)
                if event.type == "task_dispatched":
                    free.difference_update(event.data["robots"])
                    if not free:
                        break
        return events

    def _decide(self, task: TaskState, now: float, free: set[str]) -> Event | None:
        a = self._allocation(task.query)
        need = a.needs
        robots = self.robots
        order = [r["robot"] for r in a.ranking]
        free_order = [name for name in order if name in free]

        def able(name: str) -> bool:
            return not split_coverage(need, robots[name].capabilities)[1]

        if task.policy == "refuse":
            if not any(able(name) for name in order):
                missing = split_coverage(need, robots[order[0]].capabilities)[1]
                return Event("task_failed", now, task=task.id, data={"missing": missing},
                             reason=f"no robot of the fleet can do it (the best lacks "
                                    f"{', '.join(missing)})")
            team = [name for name in free_order if able(name)][:1]
        elif task.policy == "coalition" and not any(able(name) for name in free_order):
            team = self._team(need, order, free_order)
        else:
            cover = {r["robot"]: r["coverage"] for r in a.ranking}
            team = [name for name in free_order if cover[name] > 0][:1]
        if not team:
            return None
        return self._dispatched(task, team, a, now, "dispatched")

    def _dispatched(self, task: TaskState, team: list[str], a, now: float,
                    reason: str) -> Event:
        """The event that sends ``team`` to ``task`` (``a``: its allocation)."""
        need, robots = a.needs, self.robots
        covered = _team_coverage(a.requirements, [robots[n].capabilities for n in team])
        missing = [f for f in need if not any(robots[n].capabilities.get(f, 0.0) >= need[f]
                                              for n in team)]
        return Event("task_dispatched", now, robot=team[0], task=task.id, reason=reason,
                     data={"robots": list(team), "coverage": covered, "missing": missing,
                           "ranking": [dict(r) for r in a.ranking[:RANKING_KEPT]]})

    def _team(self, need: dict, order: list[str], free_order: list[str]) -> list[str]:
        """The smallest team of free robots that covers ``need``, in rank order; when
        even the whole fleet could not, the best partial team of free robots now."""
        names = self.model.scenario_.feature_names
        weights = np.array([need.get(f, 0.0) for f in names])
        caps = np.array([[self.robots[n].capabilities.get(f, 0.0) for f in names] for n in order])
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

    def _team_loses(self, task: TaskState, name: str, capabilities: dict) -> bool:
        """Would the task's team, with ``name`` so changed, cover less of its needs?"""
        need = self._ranked_requirements(task)
        before = [self.robots[n].capabilities for n in task.assigned_to]
        after = [capabilities if n == name else self.robots[n].capabilities
                 for n in task.assigned_to]
        return _team_coverage(need, after) < _team_coverage(need, before) - 1e-12

    def _ranked_requirements(self, task: TaskState) -> dict:
        return self._allocation(task.query).requirements if self.robots \
            else task.query.weights

    def _allocation(self, query: Query):
        """``query``'s allocation on the live model, computed once per fleet (at most
        ``MAX_ALLOCATIONS`` kept: a service's distinct queries are not bounded)."""
        a = self._allocations.get(query)
        if a is None:
            if len(self._allocations) >= MAX_ALLOCATIONS:
                self._allocations.clear()
            a = self._allocations[query] = self._live_model().allocate(query)
        return a

    def _requeue(self, task: TaskState, now: float, robot: str, why: str) -> Event:
        return Event("task_requeued", now, robot=robot, task=task.id, reason=why)

    def _retire(self, task_id: str) -> None:
        """An ended task: no allocation kept for it; past ``keep_finished`` ended tasks,
        the first ended leaves memory."""
        if self.keep_finished is None:
            return
        self._finished.append(task_id)
        while len(self._finished) > self.keep_finished:
            gone = self.tasks.pop(self._finished.popleft())
            if self._find_request is not None and gone.request_id is not None:
                del self.by_request[gone.request_id]  # find_request finds it from now on
                self._forgot_requests = True

    def _left(self, task_id: str) -> bool:
        """Was ``task_id`` a task of this fleet (ids are ``task-<number>``) no longer held?"""
        number = task_id.removeprefix("task-")
        return (number.isdecimal() and number == str(int(number))
                and 0 < int(number) <= self.last_number and task_id not in self.tasks)

    def _release(self, task: TaskState) -> None:
        for name in task.assigned_to:
            robot = self.robots.get(name)
            if robot is not None and robot.task == task.id:
                robot.task = None
                self._note_idle(name)

    def _note_idle(self, name: str) -> None:
        robot = self.robots[name]
        if robot.status == "idle" and robot.task is None:
            self._idle.add(name)
        else:
            self._idle.discard(name)

    def _open(self, task_id: str, allowed: tuple, verb: str) -> TaskState:
        task = self.task(task_id)
        if task.status not in allowed:
            raise FleetError(f"task '{task_id}' is {task.status}: it cannot {verb}",
                             ("tasks", task_id))
        return task

    def _capabilities(self, capabilities) -> dict[str, float]:
        caps = feature_weights(capabilities, allow_empty=True, loc=("capabilities",))
        known = set(self.model.scenario_.feature_names)
        for j, f in enumerate(caps):
            if f not in known:
                raise unknown("feature", f, self.model.scenario_.feature_names,
                              ("capabilities", j))
        return caps

    def _fleet_changed(self) -> None:
        self._live = None
        self._allocations.clear()

    def live_model(self) -> Allocator:
        """The model over the registered robots (the model itself while there are none)."""
        return self._live_model() or self.model

    def _live_model(self) -> Allocator | None:
        """The model over the registered robots (rebuilt when they change)."""
        if self._live is None and self.robots:
            self._live = self.model.with_robots(
                [{"name": r.name, "capabilities": r.capabilities} for r in self.robots.values()])
        return self._live


def _team_coverage(need: dict, capabilities: list[dict]) -> float:
    """Weighted coverage of ``need`` by a team: each need from its best member."""
    total = math.fsum(need.values())
    if total <= 0:
        return 0.0
    got = math.fsum(min(w, max((c.get(f, 0.0) for c in capabilities), default=0.0))
                    for f, w in need.items())
    return got / total


def _by(what: str, who: str | None) -> str:
    return what if who is None else f"{what} by {who}"


def _battery(value) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            0 <= value <= 1):
        raise InputError(f"battery must be a number in [0, 1], got {value!r}", ("battery",),
                         code="out_of_range")
    return float(value)


def _location(value) -> dict | None:
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) - {"x", "y"} or not {"x", "y"} <= set(value):
        raise InputError("location must be {x, y}", ("location",), code="wrong_type")
    out = {}
    for k in ("x", "y"):
        v = value[k]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"location.{k} must be a finite number, got {v!r}",
                             ("location", k), code="wrong_type")
        out[k] = float(v)
    return out
