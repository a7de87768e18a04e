"""Heartbeats hold the robot's battery and location: current state, not events.

Revision ID: 0005
Revises: 0004
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"


def upgrade() -> None:
    # nullable: rows written before hold no battery nor location (the events had them)
    op.add_column("heartbeats", sa.Column("battery", sa.Float, nullable=True))
    op.add_column("heartbeats", sa.Column("location", sa.JSON, nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("heartbeats") as batch:
        batch.drop_column("location")
        batch.drop_column("battery")
