"""Model files kept in the database (the ``models`` table), newest last: every process
reads the model an event names from here, so no event names a model not stored."""

from __future__ import annotations

import hashlib

import sqlalchemy as sa

from ...core.allocation import Allocator
from ...io.modelfile import read_model_bytes
from .. import db

__all__ = ["insert", "load", "sha256"]


def insert(conn: sa.Connection, data: bytes, label: str, now: float) -> int:
    """Store the model file ``data``; returns its id."""
    return conn.execute(db.models.insert().values(
        created=now, sha256=hashlib.sha256(data).hexdigest(), label=label,
        data=data).returning(db.models.c.id)).scalar_one()


def load(conn: sa.Connection, model_id: int) -> Allocator:
    """The stored model ``model_id``, read and validated."""
    data = conn.execute(sa.select(db.models.c.data).where(db.models.c.id == model_id)
                        ).scalar_one()
    return read_model_bytes(data, f"stored model {model_id}")


def sha256(conn: sa.Connection, model_id: int) -> str:
    """The SHA-256 of the stored model file ``model_id``."""
    return conn.execute(sa.select(db.models.c.sha256).where(
        db.models.c.id == model_id)).scalar_one()
