"""Requests: a task's request id, so a late retry finds a task no longer in memory.

Revision ID: 0002
Revises: 0001
"""

import hashlib

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"


def upgrade() -> None:
    requests = op.create_table(
        "requests",
        sa.Column("key", sa.String(64), primary_key=True),  # SHA-256 of the request id, hex
        sa.Column("task", sa.String(40), nullable=False),
    )
    # the request ids of the tasks already logged (in their task_submitted event's data);
    # the fleet never let one make two tasks, but an id seen again keeps its first task
    events = sa.table("events", sa.column("seq", sa.BigInteger), sa.column("type", sa.String),
                      sa.column("task", sa.String), sa.column("data", sa.JSON))
    rows = op.get_bind().execute(sa.select(events.c.task, events.c.data)
                                 .where(events.c.type == "task_submitted")
                                 .order_by(events.c.seq))
    first: dict[str, str] = {}
    for task, data in rows:
        if data.get("request_id") is not None:
            key = hashlib.sha256(data["request_id"].encode("utf-8", "surrogatepass")).hexdigest()
            first.setdefault(key, task)
    if first:
        op.bulk_insert(requests, [{"key": k, "task": t} for k, t in first.items()])


def downgrade() -> None:
    op.drop_table("requests")
