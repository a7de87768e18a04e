"""JSON request bodies, read strictly: a key given twice in one object is refused.

``json.loads`` keeps the last of two equal keys, so ``{"task": "Door", "task": "PU"}``
would be read as ``PU`` while a proxy, a log or a reviewer that kept the first saw
``Door``. Files and query strings already refuse duplicates (:mod:`socm.io.data`,
the app's query check); :class:`JsonRoute`, the route class of every router that
takes a body, refuses them in bodies too: 422 ``duplicate_key`` at the key
(``["body", "location", "x"]``).

The check costs one C-level ``dict(pairs)`` per object, as ``json.loads`` builds
them anyway; the place of a duplicate is looked for only once one was seen.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.routing import APIRoute
from starlette.exceptions import HTTPException

from ..core.errors import InputError, Loc

__all__ = ["JsonRoute", "parse_body"]


class _Repeated(dict):
    """An object of the body in which ``key`` was given more than once."""

    key: str


def parse_body(data: bytes | str) -> Any:
    """``data`` as JSON, or ``duplicate_key`` at the first key given twice in one object
    (``json.JSONDecodeError`` as ``json.loads`` raises it for text that is not JSON)."""
    repeated = False

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        nonlocal repeated
        out = dict(items)
        if len(out) == len(items):  # the common case: no key twice
            return out
        repeated = True
        marked = _Repeated(out)
        seen: set[str] = set()
        for key, _ in items:
            if key in seen:
                marked.key = key
                break
            seen.add(key)
        return marked

    value = json.loads(data, object_pairs_hook=pairs)
    if repeated:
        loc = _where(value)
        raise InputError(f"the key '{loc[-1]}' is given more than once in one object; "
                         "which value was meant is a guess", ("body", *loc),
                         code="duplicate_key")
    return value


def _where(value: Any) -> Loc:
    """Where the first object with a key given twice is, and that key (depth first, in
    document order; iteratively, whatever the depth)."""
    stack: list[tuple[Any, Loc]] = [(value, ())]
    while stack:
        item, loc = stack.pop()
        if isinstance(item, _Repeated):
            return (*loc, item.key)
        if isinstance(item, dict):
            stack.extend((v, (*loc, k)) for k, v in reversed(item.items()))
        elif isinstance(item, list):
            stack.extend((v, (*loc, i)) for i, v in reversed(list(enumerate(item))))
    raise AssertionError("a repeated key was seen but not found")  # pragma: no cover


class _StrictRequest(Request):
    """A request whose JSON body refuses a key given twice."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            try:
                self._json = parse_body(await self.body())
            except InputError as exc:
                # FastAPI answers any other error while it reads a body with a bare 400;
                # an HTTPException passes through, to be unwrapped by the route below
                raise _BodyRefused(exc) from None
        return self._json


class _BodyRefused(HTTPException):
    def __init__(self, error: InputError) -> None:
        super().__init__(422)
        self.error = error


class JsonRoute(APIRoute):
    """The API's route class: request bodies are read by :func:`parse_body`."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict(request: Request) -> Response:
            try:
                return await handler(_StrictRequest(request.scope, request.receive))
            except _BodyRefused as exc:
                raise exc.error from None  # the app's handler of InputError answers it

        return strict
