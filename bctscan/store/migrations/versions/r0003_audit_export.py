"""Audit chain, imported history and export secrets.

Audit rows gain their hash-chain link (``seq``, ``prev_hash``, ``content_hash``,
``row_hash``), the marks of imported history (``origin_study``, ``imported_at``) and of a
purge (``redacted_by``); ``audit_head`` holds the newest link; ``deid_secret`` the secrets
of de-identified exports; ``purge_tombstone`` what remains of a purged patient. Rows that
exist already are linked oldest first.

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)


def upgrade() -> None:
    """Apply this revision."""
    from bctscan.store._audit import backfill

    with op.batch_alter_table("audit_event") as batch:
        batch.add_column(sa.Column("seq", sa.BigInteger, nullable=True))
        batch.add_column(sa.Column("prev_hash", sa.String(64), nullable=True))
        batch.add_column(sa.Column("content_hash", sa.String(64), nullable=True))
        batch.add_column(sa.Column("row_hash", sa.String(64), nullable=True))
        batch.add_column(sa.Column("origin_study", sa.String(64), nullable=True))
        batch.add_column(sa.Column("imported_at", TS, nullable=True))
        batch.add_column(sa.Column("redacted_by", sa.String(32), nullable=True))
    op.create_index("ix_audit_event_seq", "audit_event", ["seq"], unique=True)
    op.create_table(
        "audit_head",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
        sa.Column("seq", sa.BigInteger, nullable=False),
        sa.Column("row_hash", sa.String(64), nullable=False),
    )
    op.create_table(
        "deid_secret",
        sa.Column("scope", sa.String(64), primary_key=True),
        sa.Column("day_offset", sa.Integer, nullable=False),
        sa.Column("hmac_key", sa.String(64), nullable=True),
        sa.Column("created_at", TS, nullable=False),
    )
    op.create_table(
        "purge_tombstone",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("purged_at", TS, nullable=False),
        sa.Column("operator", sa.String(64), nullable=True),
        sa.Column("pending", sa.JSON, nullable=True),
    )
    backfill(op.get_bind())


def downgrade() -> None:
    """Revert this revision."""
    op.drop_table("purge_tombstone")
    op.drop_table("deid_secret")
    op.drop_table("audit_head")
    op.drop_index("ix_audit_event_seq", table_name="audit_event")
    with op.batch_alter_table("audit_event") as batch:
        for col in (
            "redacted_by",
            "imported_at",
            "origin_study",
            "row_hash",
            "content_hash",
            "prev_hash",
            "seq",
        ):
            batch.drop_column(col)
