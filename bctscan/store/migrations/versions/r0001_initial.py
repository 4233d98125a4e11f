"""Initial study schema.

Operators, patients (+ separate identity), visits, calibrations, captures (+ their files),
reconstructions, audit events.

Revision ID: 0001
Revises:
"""

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)


def _trash_cols():
    return [
        sa.Column("created_at", TS, nullable=False),
        sa.Column("trashed_at", TS, nullable=True),
        sa.Column("created_by", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
        sa.Column("trashed_by", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
    ]


def upgrade() -> None:
    """Apply this revision."""
    op.create_table(
        "study_meta",
        sa.Column("key", sa.String(64), primary_key=True),
        sa.Column("value", sa.Text, nullable=False),
    )
    op.create_table(
        "operator",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("username", sa.String(64), nullable=False, unique=True),
        sa.Column("full_name", sa.String(200), nullable=True),
        sa.Column("role", sa.String(16), nullable=False),
        sa.Column("password_hash", sa.String(255), nullable=True),
        sa.Column("active", sa.Boolean, nullable=False),
        sa.Column("created_at", TS, nullable=False),
        sa.CheckConstraint("role IN ('nurse', 'researcher', 'admin')", name="ck_operator_role"),
    )
    op.create_table(
        "patient",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("study_id", sa.String(64), nullable=False, unique=True),
        *_trash_cols(),
    )
    op.create_table(
        "patient_identity",
        sa.Column("patient_id", sa.String(32), sa.ForeignKey("patient.id"), primary_key=True),
        sa.Column("name", sa.String(200), nullable=True),
        sa.Column("birth_date", sa.Date, nullable=True),
        sa.Column("hospital_number", sa.String(64), nullable=True),
        sa.Column("updated_at", TS, nullable=False),
    )
    op.create_table(
        "visit",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("patient_id", sa.String(32), sa.ForeignKey("patient.id"), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("date", sa.Date, nullable=False),
        *_trash_cols(),
        sa.CheckConstraint("kind IN ('pre-op', 'post-op', 'follow-up')", name="ck_visit_kind"),
    )
    op.create_index("ix_visit_patient_id", "visit", ["patient_id"])
    op.create_table(
        "calibration",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("sha256", sa.String(64), nullable=False, unique=True),
        sa.Column("calib_id", sa.String(32), nullable=True),
        sa.Column("rms_px", sa.Float, nullable=True),
        sa.Column("label", sa.String(200), nullable=True),
        *_trash_cols(),
    )
    op.create_table(
        "capture",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("visit_id", sa.String(32), sa.ForeignKey("visit.id"), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False, unique=True),
        sa.Column("calibration_id", sa.String(32), sa.ForeignKey("calibration.id"), nullable=True),
        sa.Column("operator_id", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
        sa.Column("captured_at", TS, nullable=True),
        sa.Column("skew_s", sa.Float, nullable=True),
        sa.Column("rig_name", sa.String(200), nullable=True),
        sa.Column("qa", sa.JSON, nullable=False),
        sa.Column("created_at", TS, nullable=False),
        sa.Column("trashed_at", TS, nullable=True),
        sa.Column("trashed_by", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
    )
    op.create_index("ix_capture_visit_id", "capture", ["visit_id"])
    op.create_table(
        "capture_file",
        sa.Column("capture_id", sa.String(32), sa.ForeignKey("capture.id"), primary_key=True),
        sa.Column("relpath", sa.String(255), primary_key=True),
        sa.Column("role", sa.String(16), nullable=True),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("size", sa.BigInteger, nullable=False),
    )
    op.create_table(
        "reconstruction",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("capture_id", sa.String(32), sa.ForeignKey("capture.id"), nullable=False),
        sa.Column("calibration_id", sa.String(32), sa.ForeignKey("calibration.id"), nullable=True),
        sa.Column("key", sa.String(64), nullable=False, unique=True),
        sa.Column("params", sa.JSON, nullable=False),
        sa.Column("code_version", sa.String(64), nullable=False),
        sa.Column("mesh_sha256", sa.String(64), nullable=False),
        sa.Column("mesh_size", sa.BigInteger, nullable=False),
        sa.Column("result_sha256", sa.String(64), nullable=False),
        sa.Column("metrics", sa.JSON, nullable=False),
        sa.Column("qa", sa.JSON, nullable=False),
        *_trash_cols(),
    )
    op.create_index("ix_reconstruction_capture_id", "reconstruction", ["capture_id"])
    op.create_table(
        "audit_event",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("at", TS, nullable=False),
        sa.Column("operator_id", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
        sa.Column("username", sa.String(64), nullable=True),
        sa.Column("action", sa.String(16), nullable=False),
        sa.Column("entity_type", sa.String(32), nullable=False),
        sa.Column("entity_id", sa.String(64), nullable=True),
        sa.Column("detail", sa.JSON, nullable=False),
    )
    op.create_index("ix_audit_event_at", "audit_event", ["at"])
    op.create_index("ix_audit_event_entity_id", "audit_event", ["entity_id"])


def downgrade() -> None:
    """Revert this revision."""
    for t in (
        "audit_event",
        "reconstruction",
        "capture_file",
        "capture",
        "calibration",
        "visit",
        "patient_identity",
        "patient",
        "operator",
        "study_meta",
    ):
        op.drop_table(t)
