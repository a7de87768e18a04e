"""Requests: a task's request_id, so a late retry finds a task no longer in memory.

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"


def upgrade() -> None:
    requests = op.create_table(
        "requests",
        sa.Column("request_id", sa.String(200), primary_key=True),
        sa.Column("task", sa.String(40), nullable=False),
    )
    # the request ids of tasks already in the log (in their submitted event's data)
    events = sa.table("events", sa.column("type", sa.String), sa.column("task", sa.String),
                      sa.column("data", sa.JSON))
    rows = op.get_bind().execute(sa.select(events.c.task, events.c.data)
                                 .where(events.c.type == "task_submitted"))
    asked = [{"request_id": data["request_id"], "task": task} for task, data in rows
             if data.get("request_id") is not None]
    if asked:
        op.bulk_insert(requests, asked)


def downgrade() -> None:
    op.drop_table("requests")
