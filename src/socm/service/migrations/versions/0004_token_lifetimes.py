"""Tokens' lifetimes: a prefix to name one by, an expiry, a revocation, the last use.

Revision ID: 0004
Revises: 0003
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"

_COLUMNS = (("prefix", sa.String(16)), ("expires", sa.Float), ("revoked", sa.Float),
            ("last_used", sa.Float))


def upgrade() -> None:
    # nullable columns: ALTER TABLE ADD COLUMN on SQLite and PostgreSQL alike; the tokens
    # made before have no prefix (only their hash was kept), no expiry and no use known
    for name, kind in _COLUMNS:
        op.add_column("tokens", sa.Column(name, kind, nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("tokens") as batch:  # SQLite drops columns by a copy
        for name, _ in reversed(_COLUMNS):
            batch.drop_column(name)
