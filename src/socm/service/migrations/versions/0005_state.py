"""The fleet's state beside its history: heartbeats hold a robot's battery and location
(current state, not events), snapshots of the fleet let start-up replay only the
events after the latest, and (PostgreSQL) each commit to the log is notified.

Revision ID: 0005
Revises: 0004
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"

_Seq = sa.BigInteger().with_variant(sa.Integer(), "sqlite")


# PostgreSQL: every insert into the log notifies its highest seq, so that the other
# processes know when to read it (LISTEN socm_events) instead of asking each request
_NOTIFY = """
CREATE FUNCTION socm_notify_events() RETURNS trigger AS $$
BEGIN
    PERFORM pg_notify('socm_events', (SELECT max(seq) FROM new_rows)::text);
    RETURN NULL;
END $$ LANGUAGE plpgsql
"""
_TRIGGER = ("CREATE TRIGGER socm_events_notify AFTER INSERT ON events REFERENCING NEW TABLE "
            "AS new_rows FOR EACH STATEMENT EXECUTE FUNCTION socm_notify_events()")


def upgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute(_NOTIFY)
        op.execute(_TRIGGER)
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
    if op.get_bind().dialect.name == "postgresql":
        op.execute("DROP TRIGGER socm_events_notify ON events")
        op.execute("DROP FUNCTION socm_notify_events()")
    op.drop_table("snapshots")
    with op.batch_alter_table("heartbeats") as batch:
        batch.drop_column("location")
        batch.drop_column("battery")
