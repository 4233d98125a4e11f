"""Visit notes and reconstruction stage timings.

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("visit") as batch:
        batch.add_column(sa.Column("notes", sa.Text, nullable=True))
    with op.batch_alter_table("reconstruction") as batch:
        batch.add_column(sa.Column("timings", sa.JSON, nullable=True))


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("reconstruction") as batch:
        batch.drop_column("timings")
    with op.batch_alter_table("visit") as batch:
        batch.drop_column("notes")
