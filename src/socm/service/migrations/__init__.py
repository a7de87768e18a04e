"""Alembic migrations of the service's database; :func:`upgrade` runs them to the head."""

from __future__ import annotations

from pathlib import Path

import sqlalchemy as sa

__all__ = ["upgrade"]

HERE = Path(__file__).parent


def upgrade(connection: sa.Connection, revision: str = "head") -> None:
    """Bring the database on ``connection`` to ``revision``, the newest schema unless
    told (in its transaction)."""
    from alembic import command
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(HERE))
    config.attributes["connection"] = connection
    command.upgrade(config, revision)
