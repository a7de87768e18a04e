"""What endpoints depend on: the store, the caller, and the names in their paths.

A robot's name or a task's id in a URL path goes through the same name rule as
the names in bodies and files (:func:`socm.core.names.clean_name`): normal form
C, surrounding whitespace trimmed, controls and invisible characters refused.
So ``/robots/Caf%C3%A9`` and its decomposed spelling, or a trailing ``%20``,
reach the robot registered as ``Café``.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Request
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from ..core.names import clean_name
from .auth import Principal
from .store import FleetStore

__all__ = ["SEQ_HEADER", "Caller", "RobotName", "Store", "TaskId", "respond"]

_bearer = HTTPBearer(auto_error=False, description="a token from `socm token create`")


# Async: a dependency that does not block runs on the event loop, not in a thread.
async def _store(request: Request) -> FleetStore:
    return request.app.state.store


async def _caller(request: Request, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> Principal:
    store: FleetStore = request.app.state.store
    token = credentials.credentials if credentials else None
    known = store.known_principal(token)  # in memory; a miss looks in the database
    return known if known is not None else await store.run(store.principal, token)


Store = Annotated[FleetStore, Depends(_store)]
#: Any valid token (a viewer or more, or a robot); endpoints ask for more themselves.
Caller = Annotated[Principal, Depends(_caller)]


async def _robot_name(name: Annotated[str, Path(description="a robot's name")]) -> str:
    return clean_name(name, "a robot name", ("path", "name"))


async def _task_id(task_id: Annotated[str, Path(description="a task's id")]) -> str:
    return clean_name(task_id, "a task id", ("path", "task_id"))


#: The ``{name}`` of a path, as the name rule reads it.
RobotName = Annotated[str, Depends(_robot_name)]
#: The ``{task_id}`` of a path, as the name rule reads it.
TaskId = Annotated[str, Depends(_task_id)]


#: The header of a list: the ``seq`` of the last event the list reflects, so a client
#: that then follows ``/events?after=SEQ`` has every change exactly once.
SEQ_HEADER = "X-Socm-Seq"


def respond(data, status: int = 200, seq: int | None = None) -> JSONResponse:
    """``data`` as JSON, as it is: the fleet's own dicts already have the documented
    shape (the tests and schemathesis hold them to it), so FastAPI's second
    validation against the response model is skipped. With ``seq``, the list's
    :data:`SEQ_HEADER`."""
    headers = None if seq is None else {SEQ_HEADER: str(seq)}
    return JSONResponse(data, status_code=status, headers=headers)
