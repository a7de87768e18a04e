"""Bounds on the event streams (``/events``, server-sent events and WebSockets), so
that connections nobody reads or that never authenticate cannot use up the
process's file descriptors (and then ``/health`` and every request with them).

* A WebSocket presents its token (the ``Authorization`` header, or the first
  message ``{"token": ...}``) within :data:`AUTH_TIMEOUT` seconds of opening, or
  is sent ``unauthorized`` and closed with code 4408.
* At most :data:`MAX_UNAUTHENTICATED` WebSockets wait for their token at once;
  past that a new one is sent ``too_many_requests`` and closed with 4429.
* At most :data:`MAX_PER_TOKEN` streams are open with one token and
  :data:`MAX_STREAMS` in all (SSE and WebSocket together); past either, ``GET
  /events`` answers 429 ``too_many_requests`` and a WebSocket is closed with 4429.

The counts are per service process (``--workers N`` holds N times as many); each
bound is a setting (``SOCM_STREAM_AUTH_TIMEOUT``, ``SOCM_MAX_UNAUTHENTICATED_SOCKETS``,
``SOCM_MAX_STREAMS_PER_TOKEN``, ``SOCM_MAX_STREAMS``) whose default is here.
Everything here runs on the event loop: no lock.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from ..core.errors import InputError

__all__ = ["AUTH_TIMEOUT", "MAX_PER_TOKEN", "MAX_STREAMS", "MAX_UNAUTHENTICATED",
           "StreamLimits", "Streams"]

#: Seconds a WebSocket has, from its opening, to present a token.
AUTH_TIMEOUT = 5.0
#: WebSockets waiting for their token at once, per process.
MAX_UNAUTHENTICATED = 64
#: Open event streams (SSE and WebSocket) per token, and in all, per process.
MAX_PER_TOKEN, MAX_STREAMS = 16, 256


@dataclass(frozen=True)
class StreamLimits:
    """The bounds one process holds its streams to (the defaults: this module's)."""

    auth_timeout: float = AUTH_TIMEOUT
    max_unauthenticated: int = MAX_UNAUTHENTICATED
    max_per_token: int = MAX_PER_TOKEN
    max_streams: int = MAX_STREAMS


class Streams:
    """The streams open in this process, counted against :class:`StreamLimits`."""

    def __init__(self, limits: StreamLimits | None = None) -> None:
        self.limits = limits or StreamLimits()
        self.unauthenticated = 0  # WebSockets waiting for their token
        self.open = 0  # streams whose token was accepted
        self._per_token: Counter[bytes] = Counter()  # by the token's hash (no secret kept)

    @contextlib.contextmanager
    def awaiting_token(self) -> Iterator[None]:
        """A WebSocket waiting for its token, while the block runs; ``too_many_requests``
        when :attr:`~StreamLimits.max_unauthenticated` already wait."""
        bound = self.limits.max_unauthenticated
        if self.unauthenticated >= bound:
            raise InputError(f"{bound} WebSockets already wait for their token; present it "
                             "in the Authorization header, or retry later",
                             ("token",), code="too_many_requests")
        self.unauthenticated += 1
        try:
            yield
        finally:
            self.unauthenticated -= 1

    def take(self, token: str) -> Callable[[], None]:
        """Count a stream of ``token`` (already accepted) and return what ends it (to
        be called once); ``too_many_requests`` past a bound."""
        key = hashlib.sha256(token.encode()).digest()
        if self.open >= self.limits.max_streams:
            raise InputError(f"this service process already sends {self.limits.max_streams} "
                             "event streams; retry later", ("events",),
                             code="too_many_requests")
        if self._per_token[key] >= self.limits.max_per_token:
            raise InputError(f"this token already has {self.limits.max_per_token} event "
                             "streams open; close one first", ("authorization",),
                             code="too_many_requests")
        self.open += 1
        self._per_token[key] += 1
        ended = False

        def end() -> None:
            nonlocal ended
            if not ended:
                ended = True
                self.open -= 1
                self._per_token[key] -= 1
                if not self._per_token[key]:
                    del self._per_token[key]

        return end

    @contextlib.contextmanager
    def stream(self, token: str) -> Iterator[None]:
        """:meth:`take`, for the time the block runs."""
        end = self.take(token)
        try:
            yield
        finally:
            end()
