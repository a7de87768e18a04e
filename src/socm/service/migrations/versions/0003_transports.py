"""Transports: what a transport's leading process sees (the VDA 5050 vehicles, counts).

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"


def upgrade() -> None:
    op.create_table(
        "transports",
        sa.Column("name", sa.String(40), primary_key=True),
        sa.Column("updated", sa.Float, nullable=False),
        sa.Column("data", sa.JSON, nullable=False),
    )


def downgrade() -> None:
    op.drop_table("transports")
