"""The study database schema (SQLAlchemy 2 ORM). Alembic migrations in ``migrations/``
create exactly this; ``tests/store/test_migrations.py`` checks that they agree.

Identifying fields live only in ``patient_identity`` so that exports, researchers' views and
file names can leave them out by construction.
"""

from __future__ import annotations

import datetime as _dt

from sqlalchemy import (
    JSON, BigInteger, Boolean, CheckConstraint, Date, DateTime, Float, ForeignKey, Integer,
    String, Text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

ROLES = ("nurse", "researcher", "admin")
VISIT_KINDS = ("pre-op", "post-op", "follow-up")

ID = String(32)
SHA = String(64)


def utcnow() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


class Base(DeclarativeBase):
    pass


class StudyMeta(Base):
    __tablename__ = "study_meta"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class OperatorRow(Base):
    __tablename__ = "operator"
    __table_args__ = (CheckConstraint("role IN ('nurse', 'researcher', 'admin')", name="ck_operator_role"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    full_name: Mapped[str | None] = mapped_column(String(200))
    role: Mapped[str] = mapped_column(String(16))
    password_hash: Mapped[str | None] = mapped_column(String(255))
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class _Trashable:
    created_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    trashed_at: Mapped[_dt.datetime | None] = mapped_column(DateTime(timezone=True))


class PatientRow(_Trashable, Base):
    __tablename__ = "patient"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    study_id: Mapped[str] = mapped_column(String(64), unique=True)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class IdentityRow(Base):
    __tablename__ = "patient_identity"
    patient_id: Mapped[str] = mapped_column(ForeignKey("patient.id"), primary_key=True)
    name: Mapped[str | None] = mapped_column(String(200))
    birth_date: Mapped[_dt.date | None] = mapped_column(Date)
    hospital_number: Mapped[str | None] = mapped_column(String(64))
    updated_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class VisitRow(_Trashable, Base):
    __tablename__ = "visit"
    __table_args__ = (CheckConstraint("kind IN ('pre-op', 'post-op', 'follow-up')", name="ck_visit_kind"),)
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    patient_id: Mapped[str] = mapped_column(ForeignKey("patient.id"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    date: Mapped[_dt.date] = mapped_column(Date)
    notes: Mapped[str | None] = mapped_column(Text)  # revision 0002
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class CalibrationRow(_Trashable, Base):
    __tablename__ = "calibration"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    sha256: Mapped[str] = mapped_column(SHA, unique=True)
    calib_id: Mapped[str | None] = mapped_column(String(32))
    rms_px: Mapped[float | None] = mapped_column(Float)
    label: Mapped[str | None] = mapped_column(String(200))
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class CaptureRow(_Trashable, Base):
    __tablename__ = "capture"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    visit_id: Mapped[str] = mapped_column(ForeignKey("visit.id"), index=True)
    sha256: Mapped[str] = mapped_column(SHA, unique=True)
    calibration_id: Mapped[str | None] = mapped_column(ForeignKey("calibration.id"))
    operator_id: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    captured_at: Mapped[_dt.datetime | None] = mapped_column(DateTime(timezone=True))
    skew_s: Mapped[float | None] = mapped_column(Float)
    rig_name: Mapped[str | None] = mapped_column(String(200))
    qa: Mapped[dict] = mapped_column(JSON, default=dict)
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class CaptureFileRow(Base):
    __tablename__ = "capture_file"
    capture_id: Mapped[str] = mapped_column(ForeignKey("capture.id"), primary_key=True)
    relpath: Mapped[str] = mapped_column(String(255), primary_key=True)
    role: Mapped[str | None] = mapped_column(String(16))
    sha256: Mapped[str] = mapped_column(SHA)
    size: Mapped[int] = mapped_column(BigInteger)


class ReconstructionRow(_Trashable, Base):
    __tablename__ = "reconstruction"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    capture_id: Mapped[str] = mapped_column(ForeignKey("capture.id"), index=True)
    calibration_id: Mapped[str | None] = mapped_column(ForeignKey("calibration.id"))
    key: Mapped[str] = mapped_column(SHA, unique=True)
    params: Mapped[dict] = mapped_column(JSON)
    code_version: Mapped[str] = mapped_column(String(64))
    mesh_sha256: Mapped[str] = mapped_column(SHA)
    mesh_size: Mapped[int] = mapped_column(BigInteger)
    result_sha256: Mapped[str] = mapped_column(SHA)
    metrics: Mapped[dict] = mapped_column(JSON, default=dict)
    qa: Mapped[dict] = mapped_column(JSON, default=dict)
    timings: Mapped[dict | None] = mapped_column(JSON)  # revision 0002
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class AuditRow(Base):
    __tablename__ = "audit_event"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    operator_id: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    username: Mapped[str | None] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(16))
    entity_type: Mapped[str] = mapped_column(String(32))
    entity_id: Mapped[str | None] = mapped_column(String(64), index=True)
    detail: Mapped[dict] = mapped_column(JSON, default=dict)
