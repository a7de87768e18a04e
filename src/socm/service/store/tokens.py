"""Bearer tokens in the database (the ``tokens`` table: hashes only), and who holds
them: those read so far are kept in memory, and an unknown token is looked up once
more (``socm token create`` may have just made it)."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager

import sqlalchemy as sa

from ...core.errors import InputError
from .. import db
from ..auth import Principal, hash_token, match, new_token

__all__ = ["Tokens"]


class Tokens:
    """The tokens this process has read, by hash."""

    def __init__(self) -> None:
        self._known: dict[str, Principal] = {}

    def known(self, token: str | None) -> Principal | None:
        """Who holds ``token``, among the tokens already read (``None``: look further)."""
        return match(token, self._known) if token else None

    def principal(self, token: str | None,
                  connect: Callable[[], AbstractContextManager[sa.Connection]]) -> Principal:
        """Who holds ``token``; an unknown one is looked up once more, on a connection
        from ``connect``, with every stored token read again."""
        if not token:
            raise InputError("a bearer token is needed (Authorization: Bearer TOKEN)",
                             ("authorization",), code="unauthorized")
        found = match(token, self._known)
        if found is None:
            with connect() as conn:
                self._known = {row.hash: Principal(row.role, row.name, row.robot)
                               for row in conn.execute(sa.select(db.tokens))}
            found = match(token, self._known)
        if found is None:
            raise InputError("the token is not known to this service", ("authorization",),
                             code="unauthorized")
        return found

    @staticmethod
    def insert(conn: sa.Connection, role: str, robot: str | None, name: str,
               now: float) -> str:
        """A new token of ``role`` (for ``robot``), held by ``name``; only its hash is
        stored, so it is returned to be shown once."""
        token = new_token()
        conn.execute(db.tokens.insert().values(hash=hash_token(token), role=role, robot=robot,
                                               name=name, created=now))
        return token
