"""The fleet's state beside its history: heartbeats hold a robot's battery and location
(current state, not events), and snapshots of the fleet let start-up replay only the
events after the latest.

Revision ID: 0005
Revises: 0004
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"

_Seq = sa.BigInteger().with_variant(sa.Integer(), "sqlite")


def upgrade() -> None:
    # nullable: rows written before hold no battery nor location (the events had them)
    op.add_column("heartbeats", sa.Column("battery", sa.Float, nullable=True))
    op.add_column("heartbeats", sa.Column("location", sa.JSON, nullable=True))
    op.create_table(
        "snapshots",
        sa.Column("seq", _Seq, primary_key=True, autoincrement=False),
        sa.Column("time", sa.Float, nullable=False),
        sa.Column("data", sa.Text, nullable=False),
    )


def downgrade() -> None:
    op.drop_table("snapshots")
    with op.batch_alter_table("heartbeats") as batch:
        batch.drop_column("location")
        batch.drop_column("battery")
