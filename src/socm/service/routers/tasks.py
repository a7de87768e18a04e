"""``/tasks``: submitting tasks, following them, and their progress."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, status

from ...fleet import OPEN, TASK_STATUSES
from ..bodies import JsonRoute
from ..deps import Caller, Store, TaskId, respond
from ..schemas import FailIn, TaskIn, TaskOut, TaskStatus, task_out

router = APIRouter(prefix="/tasks", tags=["tasks"], route_class=JsonRoute)
MAX_LIST = 1000


@router.post("", response_model=TaskOut, status_code=status.HTTP_201_CREATED,
             responses={200: {"model": TaskOut, "description": "the task of an earlier "
                                                               "request with this request_id"}})
async def submit_task(body: TaskIn, store: Store, who: Caller):
    """A new task, dispatched at once when a suitable robot is free. Repeating a
    ``request_id`` with the same body returns the first task (200) and creates nothing;
    with another query, policy, priority, labels, start, place, duration or action it is
    a 409 ``conflict`` naming the id (the first task may have long ended: it is compared
    as its submission was logged)."""
    who.require("operator", "submitting a task")
    query = body.query()
    start = body.unix_millis_earliest_start_time

    def command(fleet, now):
        task, events = fleet.submit(
            query, now, priority=body.priority, policy=body.policy, labels=body.labels,
            requester=who.name, request_id=body.request_id,
            earliest_start=None if start is None else start / 1000,
            location=body.location.model_dump() if body.location else None,
            duration=body.duration,
            action=body.action.model_dump() if body.action else None, loc=("body",))
        return (task_out(task), bool(events)), events

    task, created = await store.commit(command)
    return respond(task, status.HTTP_201_CREATED if created else status.HTTP_200_OK)


@router.get("", response_model=list[TaskOut])
async def list_tasks(store: Store, who: Caller,
               status: Annotated[list[TaskStatus | Literal["open", "done"]] | None, Query(
                   max_length=8, description="these statuses; open: queued, dispatched "
                                             "or underway; done: the others")] = None,
               limit: Annotated[int, Query(ge=1, le=MAX_LIST)] = 100,
               after: Annotated[str | None, Query(max_length=40,
                                                  description="a task id")] = None):
    """Tasks oldest first, ``limit`` at a time after the task ``after``."""
    wanted: set[str] = set(status or ())
    if "open" in wanted:
        wanted |= set(OPEN)
    if "done" in wanted:
        wanted |= set(TASK_STATUSES) - set(OPEN)

    def view(fleet, now):
        first = 0
        if after is not None:
            first = fleet.task(after).number
        out = []
        for task in fleet.tasks.values():  # in submission order
            if task.number > first and (not status or task.status in wanted):
                out.append(task_out(task))
                if len(out) == limit:
                    break
        return out, fleet.seq

    listed, seq = await store.run(store.read, view)
    return respond(listed, seq=seq)


@router.get("/{task_id}", response_model=TaskOut)
async def get_task(task_id: TaskId, store: Store, who: Caller):
    return respond(await store.run(store.read, lambda fleet, now: task_out(fleet.task(task_id))))


async def _progress(store: Store, who, task_id: str, verb: str, step):
    """Run ``step`` on a task: allowed to a robot on it, or an operator."""
    def command(fleet, now):
        task = fleet.task(task_id)
        if not (who.role == "robot" and who.robot in task.assigned_to):
            who.require("operator", f"marking task '{task_id}' {verb}")
        events = step(fleet, now)
        return task_out(task), events  # the task after the step (and any requeue)

    return respond(await store.commit(command))


@router.post("/{task_id}/start", response_model=TaskOut)
async def start_task(task_id: TaskId, store: Store, who: Caller):
    return await _progress(store, who, task_id, "started",
                     lambda fleet, now: fleet.start(task_id, now, by=who.name))


@router.post("/{task_id}/complete", response_model=TaskOut)
async def complete_task(task_id: TaskId, store: Store, who: Caller):
    return await _progress(store, who, task_id, "completed",
                     lambda fleet, now: fleet.complete(task_id, now, by=who.name))


@router.post("/{task_id}/fail", response_model=TaskOut)
async def fail_task(task_id: TaskId, store: Store, who: Caller, body: FailIn | None = None):
    reason = body.reason if body else ""
    return await _progress(store, who, task_id, "failed",
                     lambda fleet, now: fleet.fail(task_id, now, reason, by=who.name))


@router.post("/{task_id}/cancel", response_model=TaskOut)
async def cancel_task(task_id: TaskId, store: Store, who: Caller):
    who.require("operator", "cancelling a task")

    def command(fleet, now):
        events = fleet.cancel(task_id, now, by=who.name)
        return task_out(fleet.task(task_id)), events

    return respond(await store.commit(command))
