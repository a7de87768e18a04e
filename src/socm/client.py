"""A typed client of the fleet service (``socm serve``), one method per endpoint.

>>> from socm.client import FleetClient
>>> with FleetClient("http://127.0.0.1:8750", token) as fleet:      # doctest: +SKIP
...     task = fleet.submit_task(task="Door", request_id="door-1")
...     task["assigned_to"]
['Robot #2']

Errors the service answers (4xx, 503) are raised as :class:`ServiceError`,
an :class:`~socm.InputError` with the service's ``code``, ``loc`` and
``message`` and the HTTP ``status``; a service that cannot be reached is
``ServiceError`` with code ``unreachable``, and an answer that is not the service's
(an HTML page, a redirect, JSON of another shape: another server at that URL) is
``ServiceError`` with code ``not_a_service``, naming the URL and what came back.
Every answer is checked against the service's own response models
(:mod:`socm.service.schemas`) before it is returned.

:meth:`FleetClient.submit_task` always sends a ``request_id`` (a new one from
:func:`new_request_id` unless given), so a submission is safe to send twice: the
service makes one task and answers the first again. When an attempt gets no
answer (a timeout, a refused or dropped connection) the client sends the same
body, same id, again: ``retries`` more times (default 2), after 0.5 s then 1 s.
Only submissions are retried; other calls raise ``unreachable`` at once.
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Iterator, Sequence
from functools import cache
from typing import Any

import httpx
from pydantic import TypeAdapter, ValidationError

from .core.errors import CODES, InputError
from .service import schemas

__all__ = ["FleetClient", "ServiceError", "new_request_id"]

#: Seconds before the first retry of a submission; each next waits twice as long.
RETRY_DELAY = 0.5
#: Seconds of silence after which a followed event stream is taken for gone (the
#: service sends a keep-alive every 15 s): a host that died without a word.
FOLLOW_SILENCE = 45.0
# no answer, or none whole: the request may or may not have been acted on
_RETRIED = (httpx.TimeoutException, httpx.NetworkError, httpx.RemoteProtocolError)


def new_request_id() -> str:
    """A fresh ``request_id``: a random UUID (122 random bits), never sent before."""
    return str(uuid.uuid4())


class ServiceError(InputError):
    """An error answer of the service (or no answer: ``unreachable``)."""

    def __init__(self, message: str, loc=(), *, code: str = "invalid_input", status: int = 0):
        super().__init__(message, loc, code=code if code in CODES else "invalid_input")
        self.status = status


class FleetClient:
    """The service at ``url`` (or at any of ``urls``: processes of one fleet) with the
    bearer ``token``; a submission that gets no answer is sent again ``retries`` more
    times, with the same ``request_id``.

    With several ``urls`` the client keeps to one until it cannot reach it, then
    moves to the next: a request that never reached a service (refused, or no
    connection made in time) goes to the next at once, whatever it was; one that
    may have reached it and got no answer goes on to the next only if it is safe to
    repeat (a read, or a submission, whose ``request_id`` makes it one task)."""

    def __init__(self, url: str | None = None, token: str | None = None, *,
                 urls: Sequence[str] | None = None, timeout: float = 10.0,
                 transport: httpx.BaseTransport | None = None, retries: int = 2):
        if (url is None) == (urls is None) or (urls is not None and not urls):
            raise ValueError("give url, or urls (one or more), not both")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.urls = [u.rstrip("/") for u in ([url] if url is not None else urls or [])]
        self.retries = retries
        self._clients = [httpx.Client(base_url=u, headers=headers, timeout=timeout,
                                      transport=transport) for u in self.urls]
        self._at = 0  # the service in use

    @property
    def url(self) -> str:
        """The URL of the service in use."""
        return self.urls[self._at]

    @property
    def _http(self) -> httpx.Client:
        return self._clients[self._at]

    def close(self) -> None:
        for client in self._clients:
            client.close()

    def __enter__(self) -> FleetClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- robots ------------------------------------------------------------------------------
    def health(self) -> dict:
        return self._call("GET", "/health", expect=dict[str, str])

    def list_robots(self) -> list[dict]:
        return self._call("GET", "/robots", expect=list[schemas.RobotOut])

    def get_robot(self, name: str) -> dict:
        return self._call("GET", f"/robots/{_part(name)}", expect=schemas.RobotOut)

    def register_robot(self, name: str, capabilities, *, status: str = "idle",
                       battery: float | None = None, location: dict | None = None) -> dict:
        return self._call("POST", "/robots", expect=schemas.RobotOut, json=_given(
            name=name, capabilities=capabilities, status=status, battery=battery,
            location=location))

    def remove_robot(self, name: str) -> None:
        self._call("DELETE", f"/robots/{_part(name)}")

    def report_state(self, name: str, status: str, *, battery: float | None = None,
                     location: dict | None = None, capabilities=None) -> dict:
        return self._call("PUT", f"/robots/{_part(name)}/state", expect=schemas.RobotOut,
                          json=_given(
            status=status, battery=battery, location=location, capabilities=capabilities))

    # -- tasks -------------------------------------------------------------------------------
    def submit_task(self, *, task: str | None = None, symbol: str | None = None,
                    requires=None, cue=None, priority: int = 0, policy: str = "allocate",
                    labels: list[str] | None = None, request_id: str | None = None,
                    earliest_start_millis: int | None = None) -> dict:
        """A new task (201), or the task an earlier submission with this ``request_id``
        made (200). Without ``request_id`` a new one is sent (the answer's
        ``booking.request_id``); either way an attempt that gets no answer is sent
        again, same body and id, so a timeout never books twice."""
        return self._call("POST", "/tasks", attempts=1 + max(0, self.retries),
                          expect=schemas.TaskOut, json=_given(
            task=task, symbol=symbol, requires=requires, cue=cue, priority=priority,
            policy=policy, labels=labels, request_id=request_id or new_request_id(),
            unix_millis_earliest_start_time=earliest_start_millis))

    def get_task(self, task_id: str) -> dict:
        return self._call("GET", f"/tasks/{_part(task_id)}", expect=schemas.TaskOut)

    def list_tasks(self, status: list[str] | str | None = None, *, limit: int = 100,
                   after: str | None = None) -> list[dict]:
        params: dict[str, Any] = {"limit": limit}
        if status:
            params["status"] = [status] if isinstance(status, str) else list(status)
        if after is not None:
            params["after"] = after
        return self._call("GET", "/tasks", params=params, expect=list[schemas.TaskOut])

    def start_task(self, task_id: str) -> dict:
        return self._call("POST", f"/tasks/{_part(task_id)}/start", expect=schemas.TaskOut)

    def complete_task(self, task_id: str) -> dict:
        return self._call("POST", f"/tasks/{_part(task_id)}/complete",
                          expect=schemas.TaskOut)

    def fail_task(self, task_id: str, reason: str = "") -> dict:
        return self._call("POST", f"/tasks/{_part(task_id)}/fail", json={"reason": reason},
                          expect=schemas.TaskOut)

    def cancel_task(self, task_id: str) -> dict:
        return self._call("POST", f"/tasks/{_part(task_id)}/cancel", expect=schemas.TaskOut)

    # -- events and the model ----------------------------------------------------------------
    def events(self, after: int = 0, *, follow: bool = False) -> Iterator[dict]:
        """Events after ``after``, oldest first; ``follow`` keeps waiting for new ones
        (and reconnects, after the last event seen, when the service ends the stream
        because this reader fell behind: ``too_slow``). With several :attr:`urls`, a
        service that cannot be reached, or goes away mid-stream, is left for the
        next, from the last event seen."""
        moved = 0  # services tried since the last event (with several urls)
        while True:
            try:
                for event in self._events(after, follow):
                    after, moved = event["seq"], 0
                    yield event
                if not follow or len(self.urls) == 1:
                    return
                raise _unreachable(self.url, EOFError("the stream ended"))  # (stopping)
            except ServiceError as exc:
                if exc.code == "unreachable" and moved + 1 < len(self.urls):
                    moved += 1  # the next service, from the last event seen
                    self._at = (self._at + 1) % len(self.urls)
                elif not (follow and exc.code == "too_slow"):
                    raise

    def _events(self, after: int, follow: bool) -> Iterator[dict]:
        params = {"after": after, "follow": "true" if follow else "false"}
        try:
            timeout = httpx.Timeout(self._http.timeout.connect, read=FOLLOW_SILENCE) \
                if follow else self._http.timeout
            with self._http.stream("GET", "/events", params=params, timeout=timeout,
                                   headers={"Accept": "text/event-stream"}) as resp:
                if not resp.headers.get("content-type", "").startswith("text/event-stream"):
                    resp.read()
                    _answered(resp)
                    raise _not_a_service(resp, "not an event stream")
                kind = ""
                for line in resp.iter_lines():
                    if line.startswith("event: "):
                        kind = line[7:]
                    elif line.startswith("data: ") and kind == "error":  # the stream's end
                        _raise_body(resp, _parsed(resp, line[6:]))
                    elif line.startswith("data: "):
                        yield _checked(resp, _parsed(resp, line[6:]), schemas.EventOut)
        except httpx.TransportError as exc:
            raise _unreachable(self.url, exc) from None

    def get_model(self) -> dict:
        return self._call("GET", "/model", expect=schemas.ModelOut)

    def put_model(self, data: bytes) -> dict:
        return self._call("PUT", "/model", content=data, expect=schemas.ModelOut,
                          headers={"Content-Type": "application/octet-stream"})

    # -- inside ------------------------------------------------------------------------------
    def _call(self, method: str, path: str, *, expect: Any = None, attempts: int = 1,
              **kwargs: Any) -> Any:
        """One call, its answer checked to be an ``expect`` (``None``: no body);
        ``attempts`` > 1 (a request safe to repeat): sent again while it gets no answer,
        to each service of :attr:`urls` in turn, then after a pause, round after round."""
        resp = self._sent(method, path, attempts, kwargs)
        _answered(resp)
        if expect is None:
            return None
        if not resp.headers.get("content-type", "").startswith("application/json"):
            raise _not_a_service(resp, f"{resp.headers.get('content-type') or 'a body'} "
                                 "where JSON was due")
        return _checked(resp, _parsed(resp, resp.text), expect)


    def _sent(self, method: str, path: str, attempts: int, kwargs: dict[str, Any]
              ) -> httpx.Response:
        safe = attempts > 1 or method == "GET"
        tried = 0
        for attempt in range(max(1, attempts)):
            for _ in self.urls:
                try:
                    return self._http.request(method, path, **kwargs)
                except (httpx.ConnectError, httpx.ConnectTimeout) as exc:
                    failed: httpx.TransportError = exc  # (never reached it: any call moves)
                except _RETRIED as exc:
                    if not safe:
                        raise _unreachable(self.url, exc) from None
                    failed = exc
                except httpx.TransportError as exc:
                    raise _unreachable(self.url, exc) from None
                tried += 1
                if len(self.urls) > 1:
                    self._at = (self._at + 1) % len(self.urls)
            if attempt + 1 < attempts:
                time.sleep(RETRY_DELAY * 2 ** attempt)
        where = self.url if len(self.urls) == 1 else " nor ".join(self.urls)
        raise _unreachable(where, failed, tried)


def _given(**fields) -> dict:
    return {k: v for k, v in fields.items() if v is not None}


def _part(value: str) -> str:
    """``value`` as one path segment (a robot name may hold '/', '#' or spaces)."""
    from urllib.parse import quote

    return quote(value, safe="")


def _answered(resp: httpx.Response) -> None:
    """Raise what an answer that is not a success says: the service's error, or that
    it is not the service's (a redirect, a status no endpoint answers)."""
    if resp.status_code >= 400:
        _raise(resp)
    if not 200 <= resp.status_code < 300:
        where = resp.headers.get("location")
        raise _not_a_service(resp, f"a redirect to {where}" if where else "no answer of "
                             "the service's")


def _raise(resp: httpx.Response) -> None:
    try:
        data = resp.json()
    except ValueError:
        data = None
    _raise_body(resp, data)


def _raise_body(resp: httpx.Response, data: Any) -> None:
    """Raise the service's error ``data`` (or say it is not the service's)."""
    try:
        body = schemas.ErrorOut.model_validate(data)
    except ValidationError:  # not the service's error body
        raise _not_a_service(resp, "an error that is not the service's") from None
    raise ServiceError(body.message, tuple(body.loc), code=body.code, status=resp.status_code)


def _not_a_service(resp: httpx.Response, what: str) -> ServiceError:
    return ServiceError(f"{resp.request.url} answered {resp.status_code} "
                        f"{resp.reason_phrase} with {what}: is a socm service at this URL?",
                        ("--url",), code="not_a_service", status=resp.status_code)


def _parsed(resp: httpx.Response, text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        raise _not_a_service(resp, "text that is not JSON") from None


@cache
def _adapter(expect: Any) -> TypeAdapter[Any]:
    return TypeAdapter(expect)


def _checked(resp: httpx.Response, value: Any, expect: Any) -> Any:
    """``value`` (as it came), once it is shown to be an ``expect``."""
    try:
        _adapter(expect).validate_python(value)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "the answer"
        raise _not_a_service(resp, f"JSON of another shape ({where}: {first['msg']})"
                             ) from None
    return value



def _unreachable(url: str, exc: Exception, attempts: int = 1) -> ServiceError:
    tries = f", {attempts} attempts" if attempts > 1 else ""
    return ServiceError(f"no answer from {url} ({type(exc).__name__}: {exc}{tries})",
                        ("--url",), code="unreachable")
