"""The :class:`Fleet`: robots and tasks, their commands, and the one state transition.

Commands take the time ``now`` and return the events they caused, applied.
After a command whose events can change a decision (a task arrived or came
back to the queue, a robot was freed, failed, charged or changed, the model
or the planner changed), the fleet asks its planner (:mod:`socm.planners`;
``ranked`` by default) and carries out its answer as more events
(:mod:`socm.fleet.dispatch`). A robot that goes offline, errs, goes stale,
or loses a capability its task needs sends the task back to the queue, to be
decided anew across the whole fleet. Every change is an
:class:`~socm.fleet.events.Event` with a reason.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

from ..core.allocation import POLICIES, Allocation, Allocator
from ..core.errors import InputError, Loc
from ..core.names import clean_name, feature_weights, unknown
from ..core.params import check_choice
from ..core.query import Query
from ..planners import DEFAULT, Planner, make_planner
from . import dispatch
from .events import DECISIVE, ENDINGS, Event, EventType
from .retention import Retention
from .state import (
    LOST,
    OPEN,
    ROBOT_STATUSES,
    RobotState,
    TaskState,
    check_action,
    check_actions,
    check_battery,
    check_duration,
    check_location,
    check_vda,
)

__all__ = ["BATTERY_STEP", "MAX_ALLOCATIONS", "RANKING_KEPT", "Fleet", "FleetError"]

#: Robots of a task's ranking kept with it (the best first): enough to see why it
#: went where it did, without copying a large fleet into every event.
RANKING_KEPT = 10
#: Allocations kept for reuse (one per distinct query).
MAX_ALLOCATIONS = 4096
#: A report whose battery crosses a multiple of this (a tenth of a full charge) is an
#: event; between, the battery is current state, as a robot's location always is.
BATTERY_STEP = 0.1


def _battery_level(battery: float | None) -> int | None:
    """Which step of :data:`BATTERY_STEP` ``battery`` is in (``None``: not known)."""
    return None if battery is None else int(battery / BATTERY_STEP + 1e-9)


class FleetError(InputError):
    """A request the fleet cannot take: an unknown robot or task (``not_found``), a
    name taken or a task in a state that forbids it (``conflict``)."""

    default_code = "conflict"


class Fleet:
    """A live fleet on a fitted model (a :class:`~socm.SOCM` or an ensemble).

    Commands (``register_robot``, ``report``, ``submit``, ``start``,
    ``complete``, ``fail``, ``cancel``, ``remove_robot``, ``sweep``,
    ``switch_model``, ``use_planner``) take the time ``now`` (seconds), apply the
    events they cause and return them; :meth:`apply` is the one state transition.

    ``planner`` decides (a :class:`~socm.planners.Planner`; ``None``: the fleet
    decides nothing, and a caller sends tasks with :meth:`assign`, as the
    simulator does). Inside ``with fleet.deferred():`` commands decide nothing;
    :meth:`decide` then decides once for all of them. ``speed`` (m/s) turns
    distances between locations into travel times. ``keep_finished``,
    ``load_task`` and ``find_request``: how much history is held in memory
    (:mod:`socm.fleet.retention`).
    """

    def __init__(self, model: Allocator, heartbeat_timeout: float = 30.0, *,
                 planner: Planner | None | str = DEFAULT, speed: float = 1.0,
                 keep_finished: int | None = None,
                 load_task: Callable[[str], TaskState] | None = None,
                 find_request: Callable[[str], str | None] | None = None):
        if not (isinstance(heartbeat_timeout, int | float) and heartbeat_timeout > 0):
            raise InputError(f"heartbeat_timeout must be a number > 0, got "
                             f"{heartbeat_timeout!r}", ("heartbeat_timeout",),
                             code="out_of_range")
        if isinstance(speed, bool) or not (isinstance(speed, int | float)
                                           and 0 < speed < math.inf):
            raise InputError(f"speed must be a number > 0, got {speed!r}", ("speed",),
                             code="out_of_range")
        self.model = model
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.speed = float(speed)
        self.planner: Planner | None = (make_planner(planner, live=True)
                                        if isinstance(planner, str) else planner)
        #: the planner has not decided yet: it is told of every queued task
        self.fresh_planner = True
        self.robots: dict[str, RobotState] = {}
        self.tasks: dict[str, TaskState] = {}
        self.by_request: dict[str, str] = {}
        self.seq = 0
        self.last_number = 0  # of the newest task; task ids are task-<number>
        self.applied = 0  # events applied: a store sees whether a failed command changed us
        self.retention = Retention(keep_finished, load_task, find_request)
        #: each robot's next tasks, as the planner last planned them (for operators)
        self.schedule: dict[str, list[str]] = {}
        # kept by apply, so deciding costs what is queued and idle, not the history
        self._queued: dict[str, TaskState] = {}
        self._idle: set[str] = set()  # idle robots holding no task (stale or not)
        self._later: list[tuple[float, int, str]] = []  # tasks not to start yet: a heap
        self._live: Allocator | None = None  # the model over the registered robots
        # query -> its allocation on the live model: tasks asking the same share it
        self._allocations: dict[Query, Allocation] = {}
        # needs, action and who refused -> the kind of task the planner sees
        self._kinds: dict[tuple[tuple[tuple[str, float], ...], str, tuple[str, ...]],
                          int] = {}
        self.generation = 0  # robots, their capabilities or the model changed
        self._vehicles: dict[tuple[str, str], str] | None = None  # by_vda's index
        # what the planner is told of since it last decided
        self._changed = False
        # (not kept while the planner is fresh: it is told of everything queued)
        self.freed_log: list[str] = []
        self.entered_log: list[str] = []
        self.left_log: list[str] = []
        self._deferred = 0

    # -- reading --------------------------------------------------------------------------
    def robot(self, name: str) -> RobotState:
        if name not in self.robots:
            raise FleetError(f"no robot '{name}'", ("robots", name), code="not_found")
        return self.robots[name]

    def task(self, task_id: str) -> TaskState:
        task = self.tasks.get(task_id)
        if task is None:
            task = self.retention.load(task_id, self.tasks, self.last_number)
        if task is None:
            raise FleetError(f"no task '{task_id}'", ("tasks", task_id), code="not_found")
        return task

    def queue(self) -> list[TaskState]:
        """Queued tasks in the order they are served: priority, then age."""
        return sorted(self._queued.values(), key=lambda t: (-t.priority, t.number))

    def queued_tasks(self) -> Iterable[TaskState]:
        return self._queued.values()

    def queued_task(self, task_id: str) -> TaskState | None:
        """The queued task ``task_id`` (``None``: not queued)."""
        return self._queued.get(task_id)

    @property
    def feature_names(self) -> Sequence[str]:
        return self.model.scenario_.feature_names

    @property
    def planner_name(self) -> str | None:
        return None if self.planner is None else self.planner.name

    # -- commands -------------------------------------------------------------------------
    def register_robot(self, name: str, capabilities: object, now: float, *,
                       status: str = "idle", battery: float | None = None,
                       location: Mapping[str, float] | None = None,
                       vda: Mapping[str, str] | None = None) -> list[Event]:
        """A new robot; ``vda``: which vehicle of a VDA 5050 network it is
        (``{manufacturer, serialNumber}``, each once in the fleet)."""
        name = clean_name(name, "a robot name", ("name",))
        if name in self.robots:
            raise FleetError(f"robot '{name}' exists already", ("name",))
        caps = self._capabilities(capabilities)
        check_choice("status", status, ROBOT_STATUSES)
        data: dict[str, Any] = {"capabilities": caps, "status": status,
                                "battery": check_battery(battery),
                                "location": check_location(location)}
        if vda is not None:
            binding = check_vda(vda)
            holder = self.by_vda(binding)
            if holder is not None:
                raise FleetError(f"robot '{holder}' is that vehicle already "
                                 f"({binding['manufacturer']}/{binding['serialNumber']})",
                                 ("vda",))
            data["vda"] = binding
        return self._run([Event(EventType.ROBOT_REGISTERED, now, robot=name,
                                reason="registered", data=data)], now)

    def remove_robot(self, name: str, now: float) -> list[Event]:
        robot = self.robot(name)
        events = []
        if robot.task is not None:
            events.append(self._requeue(self.tasks[robot.task], now, name,
                                        f"robot '{name}' was removed"))
        events.append(Event(EventType.ROBOT_REMOVED, now, robot=name, reason="removed"))
        return self._run(events, now)

    def report(self, name: str, now: float, *, status: str | None = None,
               battery: float | None = None, location: Mapping[str, float] | None = None,
               capabilities: object = None, actions: Iterable[str] | None = None
               ) -> list[Event]:
        """A robot's report: a heartbeat, and whatever changed (an event only then).
        ``actions``: the action types it can do (from a VDA 5050 factsheet)."""
        change = self.report_changes(name, status=status, battery=battery, location=location,
                                     capabilities=capabilities, actions=actions)
        robot = self.robots[name]
        if robot.stale(now, self.heartbeat_timeout) and robot.status != "offline":
            self._changed = True  # heard from again before it was taken offline
        robot.last_report = max(robot.last_report, now)  # a heartbeat: no event of its own
        if not change:
            self.telemetry(name, battery=battery, location=location)
            return self._run([], now)
        # an event anyway: it says where the robot is and what its battery holds
        if battery is not None and robot.battery != check_battery(battery):
            change["battery"] = check_battery(battery)
        if location is not None and robot.location != check_location(location):
            change["location"] = check_location(location)
        events = [Event(EventType.ROBOT_REPORTED, now, robot=name, reason="reported",
                        data=change)]
        if robot.task is not None:
            task = self.tasks[robot.task]
            lost = change.get("status") in LOST
            losing = "capabilities" in change and self._team_loses(task, name,
                                                                   change["capabilities"])
            cannot = "actions" in change and change["actions"] is not None \
                and task.action_type not in change["actions"]
            if lost or losing or cannot:
                why = (f"robot '{name}' is {change['status']}" if lost else
                       f"robot '{name}' lost a capability the task needs" if losing else
                       f"robot '{name}' no longer lists action {task.action_type}")
                events.append(self._requeue(task, now, name, why))
        return self._run(events, now)

    def report_changes(self, name: str, *, status: str | None = None,
                       battery: float | None = None,
                       location: Mapping[str, float] | None = None,
                       capabilities: object = None, actions: Iterable[str] | None = None
                       ) -> dict[str, Any]:
        """What a report would change that is an event (checked, nothing applied): its
        status, capabilities or actions, or a battery that crosses a multiple of
        :data:`BATTERY_STEP`; ``{}`` for a heartbeat, whose battery and location are
        the robot's current state only (:meth:`telemetry`)."""
        robot = self.robot(name)
        change: dict[str, Any] = {}
        if status is not None:
            check_choice("status", status, ROBOT_STATUSES)
            if status != robot.status or robot.silenced:  # (it speaks for itself again)
                change["status"] = status
        if battery is not None and _battery_level(check_battery(battery)) != \
                _battery_level(robot.battery):
            change["battery"] = check_battery(battery)
        if location is not None:
            check_location(location)
        if capabilities is not None:
            caps = self._capabilities(capabilities)
            if caps != robot.capabilities:
                change["capabilities"] = caps
        if actions is not None:
            listed = check_actions(actions)
            if tuple(listed) != robot.actions:
                change["actions"] = listed
        return change

    def telemetry(self, name: str, *, battery: float | None = None,
                  location: Mapping[str, float] | None = None) -> None:
        """A robot's battery and location as it reports them, between events: current
        state, kept by the robot (and a store's heartbeats), not history."""
        robot = self.robots[name]
        if battery is not None:
            robot.battery = check_battery(battery)
        if location is not None:
            robot.location = check_location(location)
            robot.bound_for = None  # where it says it is, wherever it was sent

    def submit(self, query: object, now: float, *, priority: int = 0, policy: str = "allocate",
               labels: Iterable[object] = (), requester: str | None = None,
               request_id: str | None = None, earliest_start: float | None = None,
               location: Mapping[str, float] | None = None, duration: float | None = None,
               action: Mapping[str, Any] | None = None, task_id: str | None = None,
               loc: Loc = ("query",)) -> tuple[TaskState, list[Event]]:
        """A new task; the same ``request_id`` again with the same submission returns
        the first task and does nothing (a client may retry safely), with another is a
        ``conflict`` (:meth:`_same_request`). Errors about the query are at ``loc``.
        Its id is ``task-<number>``, unless the caller names it (``task_id``: the
        simulator names a mission's tasks as the mission does). ``action``: what is
        done there (VDA 5050's shape), else the learned task's own, if it says one."""
        if request_id is not None:
            known = self.retention.request(request_id, self.by_request)
            if known is not None:
                first = self.task(known)  # held, or read back from its events
                self._same_request(first, request_id, Query.parse(query, loc), priority=priority,
                                   policy=policy, labels=labels, earliest_start=earliest_start,
                                   location=location, duration=duration, action=action)
                return first, []
        q = Query.parse(query, loc)
        scn = self.model.scenario_
        q.check(scn.task_ids, scn.feature_names, loc)
        check_choice("policy", policy, POLICIES)
        if isinstance(priority, bool) or not isinstance(priority, int):
            raise InputError(f"priority must be an integer, got {priority!r}", ("priority",),
                             code="wrong_type")
        number = self.last_number + 1
        if task_id is None:
            task_id = f"task-{number}"
        elif task_id in self.tasks:
            raise FleetError(f"task '{task_id}' exists already", ("task_id",))
        data = {"number": number, "query": q.to_dict(), "priority": priority, "policy": policy,
                "labels": [str(label) for label in labels], "requester": requester,
                "request_id": request_id, "earliest_start": earliest_start}
        if location is not None or duration is not None:  # (absent from older logs)
            data.update(location=check_location(location), duration=check_duration(duration))
        said = self._action(q, action)
        if said is not None:
            data["action"] = said
        events = self._run([Event(EventType.TASK_SUBMITTED, now, task=task_id,
                                  reason="submitted", data=data)], now)
        return self.tasks[task_id], events

    def _same_request(self, first: TaskState, request_id: str, query: Query, *,
                      priority: int, policy: str, labels: Iterable[object],
                      earliest_start: float | None, location: Mapping[str, float] | None,
                      duration: float | None, action: Mapping[str, Any] | None) -> None:
        """Refuse (``conflict``) a submission under the ``request_id`` of ``first`` that
        asks for something else: another query (features in any order are one query),
        policy, priority, labels, earliest start, place, duration or action (none: the
        learned task's, as at submission). The requester is not compared: a request id
        names one request fleet-wide. The task holds all of them, as its
        ``task_submitted`` event does when it was read back from the log."""
        stated = {"query": query.to_dict(), "policy": policy, "priority": priority,
                  "labels": [str(label) for label in labels], "earliest start": earliest_start,
                  "location": check_location(location), "duration": check_duration(duration)}
        held = {"query": first.query.to_dict(), "policy": first.policy,
                "priority": first.priority, "labels": list(first.labels),
                "earliest start": first.earliest_start, "location": first.location,
                "duration": first.duration}
        differ = [k for k in stated if stated[k] != held[k]]
        if action is not None:
            differ += [] if check_action(action) == first.action else ["action"]
        elif first.action is not None and first.action != self._learned_action(query):
            differ.append("action")
        if differ:
            raise FleetError(f"request_id '{request_id}' was used for task '{first.id}' with "
                             f"another {', '.join(differ)}; a retry sends the same request, "
                             "a new request needs a new request_id", ("request_id",),
                             code="conflict")

    def _learned_action(self, query: Query) -> dict[str, Any] | None:
        """The action of the learned task ``query`` names, if the model still has it."""
        task = next((t for t in self.model.scenario_.tasks if t.id == query.task_id), None)
        return task.action.model_dump() if task is not None and task.action is not None \
            else None

    def assign(self, task_id: str, robots: list[str], now: float, reason: str = "assigned",
               eta: dict[str, float] | None = None) -> list[Event]:
        """Send ``robots`` (free ones, the first leading) to the queued task ``task_id``:
        what a caller deciding on its own decided, through the same state machine
        (``eta``: when each is expected there)."""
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
        return self._run([self.dispatched(task, list(robots), now, reason, eta)], now)

    def refuse(self, task_id: str, now: float, missing: list[str], reason: str
               ) -> list[Event]:
        """Fail the queued task ``task_id``: no robot of the fleet can do it (a caller
        deciding on its own)."""
        task = self._open(task_id, ("queued",), "be refused")
        return self._run([self.refused(task, now, missing, reason)], now)

    def start(self, task_id: str, now: float, by: str | None = None) -> list[Event]:
        task = self._open(task_id, ("dispatched",), "start")
        return self._run([Event(EventType.TASK_STARTED, now, task=task.id,
                                reason=_by("started", by))], now)

    def complete(self, task_id: str, now: float, by: str | None = None) -> list[Event]:
        task = self._open(task_id, ("dispatched", "underway"), "complete")
        return self._run([Event(EventType.TASK_COMPLETED, now, task=task.id,
                                reason=_by("completed", by))], now)

    def fail(self, task_id: str, now: float, reason: str = "", by: str | None = None
             ) -> list[Event]:
        task = self._open(task_id, ("dispatched", "underway"), "fail")
        return self._run([Event(EventType.TASK_FAILED, now, task=task.id,
                                reason=_by(reason or "failed", by))], now)

    def cancel(self, task_id: str, now: float, by: str | None = None) -> list[Event]:
        """End an open task; a vehicle on it stays working until it says it stopped
        (its transport reports it idle then)."""
        task = self._open(task_id, OPEN, "cancel")
        events = [Event(EventType.TASK_CANCELED, now, task=task.id,
                        reason=_by("canceled", by))]
        return self._run(events + self._until_stopped(task, now), now)

    def reject(self, task_id: str, robot: str, now: float, reason: str) -> list[Event]:
        """``robot`` will not take the task it was given (a vehicle that refused its
        order): the task goes back to the queue, not to be given to it again."""
        task = self._open(task_id, ("dispatched", "underway"), "be rejected")
        if robot not in task.assigned_to:
            raise FleetError(f"robot '{robot}' is not on task '{task_id}'", ("robots", robot))
        event = Event(EventType.TASK_REQUEUED, now, robot=robot, task=task.id, reason=reason,
                      data={"refused_by": robot})
        return self._run([event], now)

    def _until_stopped(self, task: TaskState, now: float) -> list[Event]:
        """Vehicles on ``task`` that must confirm they stopped: working till then."""
        return [Event(EventType.ROBOT_REPORTED, now, robot=name,
                      reason=f"stopping {task.id} (until its vehicle says it stopped)",
                      data={"status": "working"})
                for name in task.assigned_to
                if (robot := self.robots.get(name)) is not None and robot.vda is not None
                and robot.status not in LOST and robot.status != "working"]

    def sweep(self, now: float) -> list[Event]:
        """What time alone changes: robots gone silent go offline (their tasks back to the
        queue), and tasks whose earliest start has come are decided."""
        events = []
        for robot in self.robots.values():
            if robot.status != "offline" and robot.stale(now, self.heartbeat_timeout):
                why = f"no report for {self.heartbeat_timeout:g} s"
                if robot.task is not None:
                    events.append(self._requeue(self.tasks[robot.task], now, robot.name,
                                                f"robot '{robot.name}' is stale ({why})"))
                events.append(Event(EventType.ROBOT_REPORTED, now, robot=robot.name,
                                    reason=f"stale: {why}", data={"status": "offline"}))
        return self._run(events, now)

    def switch_model(self, model: Allocator, now: float, label: str = "",
                     model_id: int | None = None, on_conflict: str = "refuse") -> list[Event]:
        """Allocate with ``model`` from now on; tasks in flight keep their assignments.
        ``model_id`` is recorded in the event, for whoever stores the models.

        An open task whose query the new model cannot answer (a learned task it does not
        hold) would make every later decision fail: ``on_conflict="refuse"`` (the
        default) refuses the model, naming those tasks; ``"fail"`` fails them first,
        with the reason."""
        check_choice("on_conflict", on_conflict, ("refuse", "fail"))
        scn = model.scenario_
        if scn.feature_names != self.feature_names:
            raise FleetError("the new model's features differ from the old one's; tasks in "
                             "flight could not be read", ("model",))
        conflicts = []
        for task in self.tasks.values():
            if task.status in OPEN:
                try:
                    task.query.check(scn.task_ids, scn.feature_names, ("query",))
                except InputError as exc:
                    conflicts.append((task, exc.message))
        if conflicts and on_conflict == "refuse":
            named = ", ".join(f"{t.id} ({why})" for t, why in conflicts[:10])
            more = f" and {len(conflicts) - 10} more" if len(conflicts) > 10 else ""
            raise FleetError(f"the new model cannot serve open tasks: {named}{more}; cancel "
                             "them, or upload with on_conflict=fail to fail them",
                             ("model",), code="conflict")
        events = [Event(EventType.TASK_FAILED, now, task=t.id,
                        reason=f"the new model cannot serve it ({why})")
                  for t, why in conflicts]
        events.append(Event(EventType.MODEL_CHANGED, now, reason=label or "model changed",
                            data={"model_id": model_id, "tasks": len(scn.tasks),
                                  "features": len(scn.features)}))
        self.use_model(model)  # (the events' decisions are the new model's)
        return self._run(events, now)

    def use_model(self, model: Allocator) -> None:
        """Swap the model without an event (replaying a ``model_changed`` event)."""
        self.model = model
        self._fleet_changed()

    def use_planner(self, name: str, now: float, by: str | None = None) -> list[Event]:
        """Decide with the planner ``name`` (one that runs a live fleet) from now on:
        tasks in flight keep their robots, and the queue is decided anew."""
        make_planner(name, live=True)  # checked before anything is recorded
        return self._run([Event(EventType.PLANNER_CHANGED, now,
                                reason=_by(f"planner {name}", by), data={"planner": name})],
                         now)

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Commands in the block decide nothing; call :meth:`decide` after it."""
        self._deferred += 1
        try:
            yield
        finally:
            self._deferred -= 1

    def decide(self, now: float) -> list[Event]:
        """Ask the planner, if something that can change a decision happened since it
        last decided, and carry out its plan; the events."""
        while self._later and self._later[0][0] <= now:  # tasks that may start now
            _, _, task_id = heapq.heappop(self._later)
            if task_id in self._queued:
                self._note(self.entered_log, task_id)
                self._changed = True
        if self.planner is None or not self._changed:
            return []
        events: list[Event] = []
        if self._queued:
            view = dispatch.LiveView(self, now)
            plan = self.planner.plan(view)
            self.schedule = plan.schedule or {}
            self.fresh_planner = False
            events = dispatch.carry_out(self, plan, view, now)
        self._changed = False
        self.freed_log.clear()
        self.entered_log.clear()
        self.left_log.clear()
        return events

    # -- the state transition -------------------------------------------------------------
    def apply(self, event: Event) -> None:
        """Apply one event: the only way the fleet's state changes."""
        self.applied += 1
        if event.seq is not None:
            self.seq = max(self.seq, event.seq)
        kind, data, t = event.type, event.data, event.time
        if kind in DECISIVE:
            self._changed = True
        if kind == EventType.ROBOT_REGISTERED:
            assert event.robot is not None
            self.robots[event.robot] = RobotState(
                event.robot, dict(data["capabilities"]), data["status"], data["battery"],
                data["location"], last_report=t, vda=data.get("vda"))
            self._fleet_changed()
            self._note_idle(event.robot)
        elif kind == EventType.ROBOT_REMOVED:
            assert event.robot is not None
            del self.robots[event.robot]
            self._idle.discard(event.robot)
            self._fleet_changed()
        elif kind == EventType.ROBOT_REPORTED:
            assert event.robot is not None
            robot = self.robots[event.robot]
            for key in ("status", "battery", "location"):
                if key in data:
                    setattr(robot, key, data[key])
            if "status" in data:  # (the sweep's reason: taken offline for its silence)
                robot.silenced = event.reason.startswith("stale")
            if "location" in data:  # where it says it is, wherever it was sent
                robot.bound_for = None
            if "capabilities" in data:
                robot.capabilities = dict(data["capabilities"])
                self._fleet_changed()
            if "actions" in data:
                robot.actions = None if data["actions"] is None else tuple(data["actions"])
                self._fleet_changed()
            if "status" in data or "capabilities" in data or "actions" in data:
                self._changed = True
                if data.get("status") in LOST:
                    self._note(self.freed_log, robot.name)  # down: its plans are undone
            if not event.reason.startswith("stale"):
                robot.last_report = max(robot.last_report, t)
            self._note_idle(event.robot)
        elif kind == EventType.ROBOT_SENT:
            assert event.robot is not None
            robot = self.robots[event.robot]
            if data["location"] is not None:
                robot.bound_for, robot.arrives = data["location"], data["eta"]
                robot.sent_at = t
        elif kind == EventType.TASK_SUBMITTED:
            task = TaskState.submitted(event)
            self.tasks[task.id] = task
            self._queued[task.id] = task
            self.last_number = max(self.last_number, task.number)
            if task.request_id is not None:
                self.by_request[task.request_id] = task.id
            if task.earliest_start is not None and task.earliest_start > t:
                heapq.heappush(self._later, (task.earliest_start, task.number, task.id))
            else:
                self._note(self.entered_log, task.id)
        elif kind in (EventType.MODEL_CHANGED, EventType.PLANNER_CHANGED):
            if kind == EventType.PLANNER_CHANGED:
                self.planner = make_planner(data["planner"], live=True)
                self.fresh_planner = True
            # the model itself is swapped by switch_model, or use_model on replay
        elif kind.startswith("task_"):
            self._apply_task(event)
        else:
            raise ValueError(f"unknown event type {kind!r}")

    def _apply_task(self, event: Event) -> None:
        kind, t = event.type, event.time
        assert event.task is not None
        task = self.tasks[event.task]
        if kind == EventType.TASK_REQUEUED:
            self._release(task)  # before the task forgets its robots
        task.apply(event)
        if kind == EventType.TASK_DISPATCHED:
            del self._queued[task.id]
            self._note(self.left_log, task.id)
            for name in task.assigned_to:
                robot = self.robots[name]
                robot.task = task.id
                self._idle.discard(name)
                if task.location is not None:  # on its way there
                    robot.bound_for, robot.arrives = task.location, task.eta.get(name, t)
                    robot.sent_at = t
        elif kind == EventType.TASK_STARTED:
            for name in task.assigned_to:  # they are all there
                robot = self.robots[name]
                if task.location is not None:
                    robot.bound_for, robot.arrives = task.location, min(robot.arrives, t)
                    robot.sent_at = t
        elif kind == EventType.TASK_REQUEUED:
            self._queued[task.id] = task
            self._note(self.entered_log, task.id)
        elif kind in ENDINGS:
            if self._queued.pop(task.id, None) is not None:
                self._note(self.left_log, task.id)
            self._release(task)
            self.retention.retire(task.id, self.tasks, self.by_request)

    # -- inside ---------------------------------------------------------------------------
    def _run(self, events: list[Event], now: float) -> list[Event]:
        """Apply ``events``, then decide what can change now; all the events."""
        for event in events:
            self.apply(event)
        return events if self._deferred else events + self.decide(now)

    def dispatched(self, task: TaskState, team: list[str], now: float, reason: str,
                   eta: dict[str, float] | None = None) -> Event:
        """The event that sends ``team`` to ``task`` (``eta``: when each is expected
        there)."""
        a = self.allocation(task.query)
        need, robots = a.needs, self.robots
        covered = _team_coverage(a.requirements, [robots[n].capabilities for n in team])
        missing = [f for f in need if not any(robots[n].capabilities.get(f, 0.0) >= need[f]
                                              for n in team)]
        data: dict[str, Any] = {"robots": list(team), "coverage": covered, "missing": missing,
                                "ranking": self._ranking(a, task)}
        if eta is not None and task.location is not None:
            data["eta"] = {n: float(eta[n]) for n in team}
        return Event(EventType.TASK_DISPATCHED, now, robot=team[0], task=task.id,
                     reason=reason, data=data)

    def _ranking(self, a: Allocation, task: TaskState) -> list[dict[str, Any]]:
        """The best of ``a``'s ranking, each robot that may not do the task's action said
        so (a protocol-level check on top of the map's coverage)."""
        out = []
        for entry in a.ranking[:RANKING_KEPT]:
            entry = dict(entry)
            robot = self.robots.get(entry["robot"])
            if robot is not None and not robot.can(task.action_type):
                entry["reason"] = f"does not list action {task.action_type}"
            out.append(entry)
        return out

    def refused(self, task: TaskState, now: float, missing: list[str], reason: str) -> Event:
        """The event that fails a queued task no robot of the fleet can do."""
        return Event(EventType.TASK_FAILED, now, task=task.id, data={"missing": list(missing)},
                     reason=reason)

    def _team_loses(self, task: TaskState, name: str, capabilities: dict[str, float]
                    ) -> bool:
        """Would the task's team, with ``name`` so changed, cover less of its needs?"""
        need = self.allocation(task.query).requirements if self.robots \
            else task.query.weights
        before = [self.robots[n].capabilities for n in task.assigned_to]
        after = [capabilities if n == name else self.robots[n].capabilities
                 for n in task.assigned_to]
        return _team_coverage(need, after) < _team_coverage(need, before) - 1e-12

    def allocation(self, query: Query) -> Allocation:
        """``query``'s allocation on the live model, computed once per fleet (at most
        ``MAX_ALLOCATIONS`` kept: a service's distinct queries are not bounded)."""
        a = self._allocations.get(query)
        if a is None:
            if len(self._allocations) >= MAX_ALLOCATIONS:
                self._allocations.clear()
            a = self._allocations[query] = self.live_model().allocate(query)
        return a

    def kind(self, needs: Mapping[str, float], action: str = "noop",
             refused_by: Iterable[str] = ()) -> int:
        """The kind of task of ``needs`` and ``action`` (tasks of one kind need the same,
        do the same, and no robot refused one and not another), numbered as first seen
        (afresh once robots or the model change)."""
        key = (tuple(sorted(needs.items())), action, tuple(sorted(refused_by)))
        return self._kinds.setdefault(key, len(self._kinds))

    def by_vda(self, binding: Mapping[str, str]) -> str | None:
        """The robot that is the VDA 5050 vehicle ``binding``, if any."""
        if self._vehicles is None:  # (every state message of a vehicle asks)
            self._vehicles = {(r.vda["manufacturer"], r.vda["serialNumber"]): r.name
                              for r in self.robots.values() if r.vda is not None}
        return self._vehicles.get((binding["manufacturer"], binding["serialNumber"]))

    def _action(self, query: Query, action: Mapping[str, Any] | None
                ) -> dict[str, Any] | None:
        """What is done at a task: ``action`` as given, else the learned task's."""
        if action is not None:
            return check_action(action)
        learned = query.task_id
        if learned is None:
            return None
        task = next(t for t in self.model.scenario_.tasks if t.id == learned)
        return task.action.model_dump() if task.action is not None else None

    def _requeue(self, task: TaskState, now: float, robot: str, why: str) -> Event:
        return Event(EventType.TASK_REQUEUED, now, robot=robot, task=task.id, reason=why)

    def _note(self, log: list[str], item: str) -> None:
        """What the planner is told of when it next decides (a fresh one is told all)."""
        if not self.fresh_planner:
            log.append(item)

    def _release(self, task: TaskState) -> None:
        for name in task.assigned_to:
            robot = self.robots.get(name)
            if robot is not None and robot.task == task.id:
                robot.task = None
                self._note_idle(name)

    def _note_idle(self, name: str) -> None:
        robot = self.robots[name]
        if robot.status == "idle" and robot.task is None:
            if name not in self._idle:
                self._note(self.freed_log, name)
                self._idle.add(name)
        else:
            self._idle.discard(name)

    def _open(self, task_id: str, allowed: tuple[str, ...], verb: str) -> TaskState:
        task = self.task(task_id)
        if task.status not in allowed:
            raise FleetError(f"task '{task_id}' is {task.status}: it cannot {verb}",
                             ("tasks", task_id))
        return task

    def _capabilities(self, capabilities: object) -> dict[str, float]:
        caps = feature_weights(capabilities, allow_empty=True, loc=("capabilities",))
        known = set(self.feature_names)
        for j, f in enumerate(caps):
            if f not in known:
                raise unknown("feature", f, list(self.feature_names), ("capabilities", j))
        return caps

    def _fleet_changed(self) -> None:
        self._live = None
        self._vehicles = None
        self._allocations.clear()
        self._kinds.clear()
        self.generation += 1

    def live_model(self) -> Allocator:
        """The model over the registered robots (the model itself while there are none)."""
        if self._live is None and self.robots:
            self._live = self.model.with_robots(
                [{"name": r.name, "capabilities": r.capabilities} for r in self.robots.values()])
        return self._live or self.model


def _team_coverage(need: Mapping[str, float], capabilities: list[dict[str, float]]) -> float:
    """Weighted coverage of ``need`` by a team: each need from its best member."""
    total = math.fsum(need.values())
    if total <= 0:
        return 0.0
    got = math.fsum(min(w, max((c.get(f, 0.0) for c in capabilities), default=0.0))
                    for f, w in need.items())
    return got / total


def _by(what: str, who: str | None) -> str:
    return what if who is None else f"{what} by {who}"

