"""Bearer tokens in the database (the ``tokens`` table: hashes only), and who holds them.

A process keeps the tokens it read in memory, and trusts that copy for
:data:`REFRESH` seconds: a request after that reads the table again, so a token
revoked (or a row deleted) in any process is refused by every process within
that time plus one request. An unknown token also reads the table again at once
(``socm token create`` may have just made it). Expiry is checked against the
clock at every use, in memory.

When a token was last used is kept in memory and written by :meth:`Tokens.flush`
(the sweeper does, with the heartbeats), at most once every :data:`USE_EVERY`
seconds per token: no request writes to the database to be authenticated.

A token is named, for ``socm token list`` and ``revoke``, by its holder's name or
by its prefix: ``socm_`` and its next 8 characters
(:func:`~socm.service.auth.token_prefix`), stored in the clear at creation. Tokens
made before there were prefixes (schema 0003 and older) have none, and are named
by their holder's name or by the whole token.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa

from ...core.errors import InputError, Loc, describe_value
from ...core.names import clean_name
from .. import db
from ..auth import PREFIX, ROLES, Principal, hash_token, match, new_token, token_prefix

__all__ = ["MAX_LIFETIME", "REFRESH", "USE_EVERY", "Tokens", "parse_duration", "stamp"]

#: Seconds a process trusts the tokens it read before it reads them again.
REFRESH = 0.5
#: A token's last use is written at most this often (seconds).
USE_EVERY = 60.0
#: The longest expiry ``--expires`` takes (seconds): ten years (none: never expires).
MAX_LIFETIME = 3650 * 86400.0

_UNITS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}
_DURATION = re.compile(r"([0-9]{1,12})\s*([smhdw])")


def parse_duration(text: str, loc: Loc = ("expires",), what: str = "a token's lifetime"
                   ) -> float:
    """``"30d"``, ``"12h"``, ``"15m"``, ``"90s"`` or ``"2w"`` in seconds; at most
    :data:`MAX_LIFETIME`, more than none (``what``: the duration's name, in errors)."""
    found = _DURATION.fullmatch(text.strip().lower()) if isinstance(text, str) else None
    if found is None:
        raise InputError(f"{describe_value(text)} is not a duration: give a whole number "
                         "and a unit (s, m, h, d or w), e.g. 30d, 12h or 15m", loc,
                         code="invalid_input")
    seconds = float(int(found[1]) * _UNITS[found[2]])
    if not 0 < seconds <= MAX_LIFETIME:
        raise InputError(f"{what} must be more than none and at most 3650d, "
                         f"got {text.strip()}", loc, code="out_of_range")
    return seconds


@dataclass(frozen=True)
class _Held:
    """A token as a process keeps it: who holds it, its row, its expiry."""

    principal: Principal
    id: int
    expires: float | None


class Tokens:
    """The tokens this process has read, by hash; ``clock`` is the wall clock (expiry,
    last use), ``monotonic`` measures how old the copy is."""

    def __init__(self, clock: Callable[[], float] = time.time,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.monotonic = monotonic
        self._known: dict[str, _Held] = {}  # the usable tokens (not revoked), by hash
        self._revoked: dict[str, float] = {}  # hash -> when it was revoked
        self._read_at = -math.inf  # (monotonic) when the table was last read
        self._used: dict[int, float] = {}  # row id -> its last use known (kept or written)
        self.pending: dict[int, float] = {}  # row id -> a last use not yet written

    # -- authenticating --------------------------------------------------------------------
    def known(self, token: str | None) -> Principal | None:
        """Who holds ``token``, from the tokens read less than :data:`REFRESH` seconds ago
        (``None``: look further, with :meth:`principal`). Every request asks: no I/O."""
        if not token or self.monotonic() - self._read_at >= REFRESH:
            return None
        held = match(token, self._known)
        if held is None:
            return None
        now = self.clock()
        if held.expires is not None and now >= held.expires:
            return None
        if now - self._used.get(held.id, -math.inf) >= USE_EVERY:
            self._used[held.id] = self.pending[held.id] = now
        return held.principal

    def principal(self, token: str | None,
                  connect: Callable[[], AbstractContextManager[sa.Connection]]) -> Principal:
        """Who holds ``token``; the table is read again, on a connection from
        ``connect``, when this process's copy is old or does not know the token."""
        if not token:
            raise InputError("a bearer token is needed (Authorization: Bearer TOKEN)",
                             ("authorization",), code="unauthorized")
        fresh = self.monotonic() - self._read_at < REFRESH
        held = match(token, self._known) if fresh else None
        if held is None and not (fresh and match(token, self._revoked) is not None):
            with connect() as conn:
                self.read(conn)
            held = match(token, self._known)
        if held is None:
            revoked = match(token, self._revoked)
            raise InputError("the token is not known to this service" if revoked is None else
                             f"the token was revoked at {stamp(revoked)}",
                             ("authorization",), code="unauthorized")
        now = self.clock()
        if held.expires is not None and now >= held.expires:
            raise InputError(f"the token expired at {stamp(held.expires)}",
                             ("authorization",), code="unauthorized")
        if now - self._used.get(held.id, -math.inf) >= USE_EVERY:
            self._used[held.id] = self.pending[held.id] = now
        return held.principal

    def read(self, conn: sa.Connection) -> None:
        """Read every stored token again (a row deleted by hand is gone here too)."""
        t = db.tokens
        started = self.monotonic()  # the copy is as old as the query's start
        known: dict[str, _Held] = {}
        revoked: dict[str, float] = {}
        for row in conn.execute(sa.select(t.c.id, t.c.hash, t.c.role, t.c.name, t.c.robot,
                                          t.c.expires, t.c.revoked, t.c.last_used)):
            if row.revoked is not None:
                revoked[row.hash] = row.revoked
            else:
                known[row.hash] = _Held(Principal(row.role, row.name, row.robot), row.id,
                                        row.expires)
            if row.last_used is not None and row.last_used > self._used.get(row.id, 0.0):
                self._used[row.id] = row.last_used  # another process wrote a later use
        self._known, self._revoked, self._read_at = known, revoked, started

    def forget(self) -> None:
        """Read the table again before trusting any token (after a revocation here)."""
        self._read_at = -math.inf

    def flush(self, transaction: Callable[[], AbstractContextManager[sa.Connection]]) -> None:
        """Write the last uses kept in memory, in one ``transaction`` (if it fails, they
        stay for the next flush). A later use another process wrote is kept."""
        if not self.pending:
            return
        used, self.pending = self.pending, {}
        t = db.tokens
        try:
            with transaction() as conn:
                conn.execute(sa.update(t).where(t.c.id == sa.bindparam("row"))
                             .where(sa.or_(t.c.last_used.is_(None),
                                           t.c.last_used < sa.bindparam("at")))
                             .values(last_used=sa.bindparam("at")),
                             [{"row": i, "at": at} for i, at in used.items()])
        except BaseException:
            for i, at in used.items():
                self.pending[i] = max(at, self.pending.get(i, at))
            raise

    # -- managing --------------------------------------------------------------------------
    def insert(self, conn: sa.Connection, role: str, robot: str | None, name: str,
               now: float, expires: float | None = None) -> str:
        """A new token of ``role`` (for ``robot``), held by ``name``, usable until
        ``expires`` (unix seconds; ``None``: until revoked); only its hash and prefix are
        stored, so it is returned to be shown once."""
        if role not in ROLES:
            raise InputError(f"unknown role {describe_value(role)}; roles: "
                             f"{', '.join(ROLES)}", ("role",), code="invalid_choice")
        token = new_token()
        conn.execute(db.tokens.insert().values(hash=hash_token(token), role=role, robot=robot,
                                               name=name, created=now, expires=expires,
                                               prefix=token_prefix(token)))
        return token

    def listed(self, conn: sa.Connection, now: float) -> list[dict[str, Any]]:
        """Every stored token, oldest first, as ``socm token list`` shows it: never the
        token nor its hash. Times are unix seconds (or ``None``); ``state`` is
        ``active``, ``expired`` or ``revoked``."""
        t = db.tokens
        rows = conn.execute(sa.select(t.c.id, t.c.name, t.c.role, t.c.robot, t.c.prefix,
                                      t.c.created, t.c.last_used, t.c.expires, t.c.revoked)
                            .order_by(t.c.id)).all()
        return [_listed(row, now, max(row.last_used or 0.0, self.pending.get(row.id, 0.0))
                        or None) for row in rows]

    def revoke(self, conn: sa.Connection, which: str, now: float, every: bool = False
               ) -> list[dict[str, Any]]:
        """Revoke the token ``which`` names: its prefix (``socm_`` and 8 characters, or
        the 8 alone), the whole token, or its holder's name; a name several tokens hold
        needs ``every``. Returns those revoked, as :meth:`listed` shows them."""
        loc: Loc = ("token",)
        t = db.tokens
        rows = conn.execute(sa.select(t.c.id, t.c.name, t.c.role, t.c.robot, t.c.prefix,
                                      t.c.created, t.c.last_used, t.c.expires, t.c.revoked,
                                      t.c.hash).order_by(t.c.id)).all()
        text = which.strip() if isinstance(which, str) else ""
        if not text:
            raise InputError("name the token to revoke: its holder's name or its prefix "
                             "(socm token list shows both)", loc, code="missing_field")
        digest = hash_token(text)
        prefix = text if text.startswith(PREFIX) else PREFIX + text
        try:
            name: str | None = clean_name(text, "a token's name")
        except InputError:
            name = None
        found = [r for r in rows if r.hash == digest or r.prefix == prefix or r.name == name]
        if not found:
            raise InputError(f"no token is named or starts with {describe_value(text)}; "
                             "socm token list shows them", loc, code="not_found")
        live = [r for r in found if r.revoked is None]
        if not live:
            raise InputError(f"{_which(found[0])} was already revoked, at "
                             f"{stamp(found[0].revoked)}", loc, code="conflict")
        if len(live) > 1 and not every:
            raise InputError(f"{len(live)} tokens match {describe_value(text)}: "
                             f"{', '.join(_which(r) for r in live)}; give a prefix, or "
                             "revoke them all with --all", loc, code="conflict")
        conn.execute(sa.update(t).where(t.c.id.in_([r.id for r in live])).values(revoked=now))
        self.forget()
        return [{**_listed(r, now, r.last_used), "revoked": now, "state": "revoked"}
                for r in live]


def stamp(at: float, short: bool = False) -> str:
    """A unix time in UTC, ISO 8601: ``2027-01-15T08:00:00Z``; ``short``, to the minute
    for a table: ``2027-01-15 08:00``."""
    return datetime.fromtimestamp(at, UTC).strftime("%Y-%m-%d %H:%M" if short else
                                                    "%Y-%m-%dT%H:%M:%SZ")


def _which(row: Any) -> str:
    return f"'{row.name}' ({row.prefix or 'no prefix'})"


def _listed(row: Any, now: float, last_used: float | None) -> dict[str, Any]:
    state = ("revoked" if row.revoked is not None else
             "expired" if row.expires is not None and now >= row.expires else "active")
    return {"name": row.name, "role": row.role, "robot": row.robot, "prefix": row.prefix,
            "created": row.created, "last_used": last_used, "expires": row.expires,
            "revoked": row.revoked, "state": state}

