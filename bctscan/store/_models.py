"""The study database schema (SQLAlchemy 2 ORM).

Alembic migrations in ``migrations/`` create exactly this; ``tests/store/test_migrations.py``
checks that they agree.

Identifying fields live only in ``patient_identity`` so that exports, researchers' views and
file names can leave them out by construction.
"""

from __future__ import annotations

import datetime as _dt

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

ROLES = ("nurse", "researcher", "admin")
VISIT_KINDS = ("pre-op", "post-op", "follow-up")

ID = String(32)
SHA = String(64)


def utcnow() -> _dt.datetime:
    """Return the current time, timezone-aware in UTC (the default of every timestamp column).

    Returns
    -------
    datetime.datetime
        Now, with ``tzinfo=UTC``.
    """
    return _dt.datetime.now(_dt.UTC)


class Base(DeclarativeBase):
    """Declarative base of every table of the study database."""


class StudyMeta(Base):
    """Key/value settings of the study (``study_meta``), such as its uuid and archive root."""

    __tablename__ = "study_meta"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class OperatorRow(Base):
    """A user of the study (``operator``): user name, role and password hash.

    ``role`` is one of `ROLES`; an inactive operator can no longer log in.
    """

    __tablename__ = "operator"
    __table_args__ = (
        CheckConstraint("role IN ('nurse', 'researcher', 'admin')", name="ck_operator_role"),
    )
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
    """A patient (``patient``), known here only by the study id; no identifying field."""

    __tablename__ = "patient"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    study_id: Mapped[str] = mapped_column(String(64), unique=True)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class IdentityRow(Base):
    """Name, birth date and hospital number of a patient, sealed together.

    Sealed with AES-GCM (revision 0004) under the identity key kept outside the study
    (:mod:`bctscan.store._identity`); ``key_id`` is the fingerprint of that key.
    """

    __tablename__ = "patient_identity"
    patient_id: Mapped[str] = mapped_column(ForeignKey("patient.id"), primary_key=True)
    sealed: Mapped[str] = mapped_column(Text)  # revision 0004
    key_id: Mapped[str] = mapped_column(String(32))  # revision 0004: fingerprint of the key
    updated_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class LoginThrottleRow(Base):
    """Failed logins per user name, known or not (revision 0004).

    After 3 failures each try waits ``min(2**(n-3), 30)`` s (``locked_until``); after 10 the
    name is locked out until an admin unlocks it (``locked_out_at``).
    """

    __tablename__ = "login_throttle"
    username: Mapped[str] = mapped_column(String(64), primary_key=True)
    failures: Mapped[int] = mapped_column(Integer, default=0)
    last_failure_at: Mapped[_dt.datetime | None] = mapped_column(DateTime(timezone=True))
    locked_until: Mapped[_dt.datetime | None] = mapped_column(DateTime(timezone=True))
    locked_out_at: Mapped[_dt.datetime | None] = mapped_column(DateTime(timezone=True))


class VisitRow(_Trashable, Base):
    """A visit of a patient (``visit``): its kind (one of `VISIT_KINDS`), date and notes."""

    __tablename__ = "visit"
    __table_args__ = (
        CheckConstraint("kind IN ('pre-op', 'post-op', 'follow-up')", name="ck_visit_kind"),
    )
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    patient_id: Mapped[str] = mapped_column(ForeignKey("patient.id"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    date: Mapped[_dt.date] = mapped_column(Date)
    notes: Mapped[str | None] = mapped_column(Text)  # revision 0002
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class CalibrationRow(_Trashable, Base):
    """A stereo calibration kept in the archive (``calibration``), by content hash.

    ``rms_px`` is its reprojection error in pixels.
    """

    __tablename__ = "calibration"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    sha256: Mapped[str] = mapped_column(SHA, unique=True)
    calib_id: Mapped[str | None] = mapped_column(String(32))
    rms_px: Mapped[float | None] = mapped_column(Float)
    label: Mapped[str | None] = mapped_column(String(200))
    created_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    trashed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))


class CaptureRow(_Trashable, Base):
    """A capture of a visit (``capture``), archived by the SHA-256 of its manifest.

    ``skew_s`` is the time between the two cameras' frames in seconds; ``qa`` holds the
    capture's quality checks.
    """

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
    """One file of a capture (``capture_file``): path in the capture, role, hash, bytes."""

    __tablename__ = "capture_file"
    capture_id: Mapped[str] = mapped_column(ForeignKey("capture.id"), primary_key=True)
    relpath: Mapped[str] = mapped_column(String(255), primary_key=True)
    role: Mapped[str | None] = mapped_column(String(16))
    sha256: Mapped[str] = mapped_column(SHA)
    size: Mapped[int] = mapped_column(BigInteger)


class ReconstructionRow(_Trashable, Base):
    """A reconstruction of a capture (``reconstruction``): its mesh, metrics and QA.

    ``key`` identifies the inputs (capture, calibration, parameters, code version), so the
    same reconstruction is stored once.
    """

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


class LandmarkSetRow(Base):
    """The landmark set of a visit (``landmark_set``, revision 0005): at most one per visit.

    Who saved it and when, the surface (``reconstruction_id``) its positions are on, and
    ``extra``: the rest of the set's document (schema, units, the body frame's up and
    anterior directions), kept as given. The positions are rows of ``landmark``.
    """

    __tablename__ = "landmark_set"
    visit_id: Mapped[str] = mapped_column(ForeignKey("visit.id"), primary_key=True)
    reconstruction_id: Mapped[str | None] = mapped_column(ForeignKey("reconstruction.id"))
    placed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    placed_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    extra: Mapped[dict] = mapped_column(JSON, default=dict)


class LandmarkRow(Base):
    """One landmark of a visit (``landmark``, revision 0005): a named point in mm.

    ``x_mm, y_mm, z_mm`` in the reconstruction's frame (the left camera's); a plane (the
    midline) is the point and its unit ``normal_*`` (None for points). ``method`` is
    ``"auto"`` (proposed from the mesh) or ``"manual"`` (placed by hand), ``confidence`` in
    [0, 1]; ``placed_by`` the operator who saved it.
    """

    __tablename__ = "landmark"
    __table_args__ = (CheckConstraint("method IN ('auto', 'manual')", name="ck_landmark_method"),)
    visit_id: Mapped[str] = mapped_column(ForeignKey("landmark_set.visit_id"), primary_key=True)
    name: Mapped[str] = mapped_column(String(32), primary_key=True)
    x_mm: Mapped[float] = mapped_column(Float)
    y_mm: Mapped[float] = mapped_column(Float)
    z_mm: Mapped[float] = mapped_column(Float)
    normal_x: Mapped[float | None] = mapped_column(Float)
    normal_y: Mapped[float | None] = mapped_column(Float)
    normal_z: Mapped[float | None] = mapped_column(Float)
    method: Mapped[str] = mapped_column(String(8))
    confidence: Mapped[float | None] = mapped_column(Float)
    placed_by: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    placed_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class AuditRow(Base):
    """One event of the audit trail (``audit_event``): who did what to which entity, when.

    The hash-chain columns (revision 0003) link each row to the one before it; imported
    history keeps the study it came from in ``origin_study``.
    """

    __tablename__ = "audit_event"
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    operator_id: Mapped[int | None] = mapped_column(ForeignKey("operator.id"))
    username: Mapped[str | None] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(16))
    entity_type: Mapped[str] = mapped_column(String(32))
    entity_id: Mapped[str | None] = mapped_column(String(64), index=True)
    detail: Mapped[dict] = mapped_column(JSON, default=dict)
    # revision 0003: the hash chain (rows that happened here) and imported history
    seq: Mapped[int | None] = mapped_column(BigInteger, index=True, unique=True)
    prev_hash: Mapped[str | None] = mapped_column(SHA)
    content_hash: Mapped[str | None] = mapped_column(SHA)
    row_hash: Mapped[str | None] = mapped_column(SHA)
    origin_study: Mapped[str | None] = mapped_column(String(64))
    imported_at: Mapped[_dt.datetime | None] = mapped_column(DateTime(timezone=True))
    redacted_by: Mapped[str | None] = mapped_column(ID)


class AuditHeadRow(Base):
    """The newest link of the audit chain (one row, ``id = 1``).

    Appends lock it, so two writers never fork the chain, and deleting the newest audit row
    is noticed.
    """

    __tablename__ = "audit_head"  # revision 0003
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    seq: Mapped[int] = mapped_column(BigInteger)
    row_hash: Mapped[str] = mapped_column(SHA)


class DeidSecretRow(Base):
    """Secrets of de-identified exports, never exported.

    ``scope`` is a patient id (its whole-day date shift) or ``"study"`` (the pseudonym key
    and the shift of shared items).
    """

    __tablename__ = "deid_secret"  # revision 0003
    scope: Mapped[str] = mapped_column(String(64), primary_key=True)
    day_offset: Mapped[int] = mapped_column(Integer)
    hmac_key: Mapped[str | None] = mapped_column(SHA)
    created_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class PurgeTombstoneRow(Base):
    """What remains of a patient purged on consent withdrawal: a random id, when, by whom.

    ``pending`` lists archive folders still to delete (None once done).
    """

    __tablename__ = "purge_tombstone"  # revision 0003
    id: Mapped[str] = mapped_column(ID, primary_key=True)
    purged_at: Mapped[_dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    operator: Mapped[str | None] = mapped_column(String(64))
    pending: Mapped[list | None] = mapped_column(JSON(none_as_null=True))
