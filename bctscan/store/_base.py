"""What every part of :class:`bctscan.store.Study` stands on: its database, archive and login.

The engine and the archive, one transaction at a time (:meth:`StudyBase._tx`), who is logged
in and what they may do (:meth:`StudyBase._require`), the audit row of each change, and the
conversion of database rows into the plain records the API hands out. The parts (operators,
patients, captures, results, ...) are mixins on this base; :class:`~bctscan.store.Study`
assembles them and adds opening and creating a study.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import func, select
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import Session

from bctscan._json import jsonable
from bctscan.errors import StoreError
from bctscan.rig._capture_folder import sha256_bytes
from bctscan.store import _db
from bctscan.store._archive import Archive, Recovery
from bctscan.store._common import CAN, _id_of, _new_id
from bctscan.store._models import (
    AuditRow,
    CalibrationRow,
    CaptureFileRow,
    CaptureRow,
    OperatorRow,
    PatientRow,
    ReconstructionRow,
    VisitRow,
    utcnow,
)
from bctscan.store._records import (
    Calibration,
    Capture,
    Operator,
    Patient,
    StoredReconstruction,
    Visit,
    aware,
    utc,
)

T = TypeVar("T")
#: The tables whose rows are looked up by id (:meth:`StudyBase._get`).
Row = TypeVar("Row", bound=PatientRow | VisitRow | CaptureRow | CalibrationRow | ReconstructionRow)


class StudyBase:
    """The database, archive and login that every part of a study uses.

    Parameters
    ----------
    url : str
        SQLAlchemy URL of the study database.
    archive_root : pathlib.Path or None
        The archive folder; None for a PostgreSQL study whose folder is recorded in the
        database (read when the study is prepared).
    lock_path : pathlib.Path or None
        The lock file beside a SQLite database; None for PostgreSQL (advisory locks).
    """

    #: Opened by :meth:`bctscan.store.Study.open_read_only`: every write is refused.
    _read_only: bool = False
    #: The study's own uuid (``study_meta``), known once the study is prepared.
    uuid: str | None = None

    def __init__(self, url: str, archive_root: Path | None, lock_path: Path | None) -> None:
        self.url = url  #: the database URL (may hold a password: print :attr:`location`)
        self._display = make_url(url).render_as_string(hide_password=True)
        self._lock_path = lock_path
        self._where = self._display  #: the location as the user gave it (for advice in messages)
        self._engine: Engine = _db.make_engine(url)
        self._archive = (
            Archive(archive_root, store_lock=self._store_lock) if archive_root is not None else None
        )
        self._operator: Operator | None = None
        #: what opening the study did to settle saves a crash interrupted
        self.recovery: Recovery | None = None

    @property
    def archive(self) -> Archive:
        """The study's file archive.

        Returns
        -------
        Archive
            The archive folder tree.

        Raises
        ------
        bctscan.errors.StoreError
            A PostgreSQL study whose archive folder is not known yet (before it is opened).
        """
        if self._archive is None:
            raise StoreError(
                f"study {self._display} has no archive folder yet; give one with "
                f"--archive DIR (archive=...) the first time"
            )
        return self._archive

    @property
    def location(self) -> str:
        """The database URL with any password hidden (for messages).

        Returns
        -------
        str
            The URL as SQLAlchemy renders it with ``hide_password=True``.
        """
        return self._display

    def close(self) -> None:
        """Release database connections (the Study cannot be used afterwards)."""
        self._engine.dispose()

    def __repr__(self) -> str:
        archive = str(self._archive.root) if self._archive else None
        return f"Study({self._display!r}, archive={archive!r})"

    # ------------------------------------------------------------------ internals ----
    def _store_lock(self) -> contextlib.AbstractContextManager[None]:
        """Take the study-wide lock: placing archive folders and recovery's moves take it.

        A file lock beside the SQLite file, an advisory lock for PostgreSQL.
        """
        return _db._migration_lock(self._engine, self._lock_path)

    def _tx(
        self, fn: Callable[[Session], T], *, write: bool = True, retry_integrity: bool = False
    ) -> T:
        if write and self._read_only:
            raise StoreError(
                f"study {self._display} is open read-only (for checking); "
                "open it normally to change it"
            )
        return _db.run_tx(
            self._engine, fn, write=write, url=self._display, retry_integrity=retry_integrity
        )

    def _is_referenced(self, kind: str, name: str) -> bool:
        col = {
            "captures": CaptureRow.sha256,
            "results": ReconstructionRow.key,
            "calibrations": CalibrationRow.sha256,
        }[kind]
        return self._tx(
            lambda s: bool(s.scalar(select(func.count()).where(col == name))), write=False
        )

    def _require(self, what: str, ability: str | None = None) -> Operator:
        op = self._operator
        if op is None:
            raise StoreError(f"cannot {what}: nobody is logged in to this study; log in first")
        if ability and op.role not in CAN[ability]:
            raise StoreError(f"operator {op.username} ({op.role}) may not {what}; ask an admin")
        return op

    def _audit(
        self, s: Session, action: str, entity_type: str, entity_id: str | None, **detail: Any
    ) -> None:
        from bctscan.store._audit import append

        op = self._operator
        append(
            s,
            AuditRow(
                id=_new_id(),
                at=utcnow(),
                operator_id=op.id if op else None,
                username=op.username if op else None,
                action=action,
                entity_type=entity_type,
                entity_id=entity_id,
                detail=jsonable(detail),
            ),
        )

    def _username(self, s: Session, op_id: int | None) -> str | None:
        return (
            s.scalar(select(OperatorRow.username).where(OperatorRow.id == op_id)) if op_id else None
        )

    @staticmethod
    def _read_verified(path: Path, digest: str, what: str) -> bytes:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise StoreError(f"{what}: {path} is missing; run 'bctscan store verify'") from None
        if sha256_bytes(data) != digest:
            raise StoreError(
                f"{what}: {path} was altered (checksum mismatch); run 'bctscan store verify'"
            )
        return data

    # records -------------------------------------------------------------------------
    @staticmethod
    def _op(r: OperatorRow) -> Operator:
        return Operator(r.id, r.username, r.role, r.full_name, bool(r.active))

    @staticmethod
    def _patient(r: PatientRow) -> Patient:
        return Patient(r.id, r.study_id, utc(r.created_at), aware(r.trashed_at))

    @staticmethod
    def _visit(r: VisitRow) -> Visit:
        return Visit(
            r.id,
            r.patient_id,
            r.kind,
            r.date,
            r.notes,
            utc(r.created_at),
            aware(r.trashed_at),
        )

    def _calibration(self, r: CalibrationRow) -> Calibration:
        return Calibration(
            r.id,
            r.sha256,
            r.calib_id,
            r.rms_px,
            r.label,
            self.archive.path("calibrations", r.sha256) / "calibration.json",
            utc(r.created_at),
            aware(r.trashed_at),
        )

    def _capture(self, s: Session, r: CaptureRow) -> Capture:
        files = {
            f.relpath: f.sha256
            for f in s.scalars(
                select(CaptureFileRow)
                .where(CaptureFileRow.capture_id == r.id)
                .order_by(CaptureFileRow.relpath)
            )
        }
        return Capture(
            r.id,
            r.visit_id,
            r.sha256,
            self.archive.path("captures", r.sha256),
            aware(r.captured_at),
            utc(r.created_at),
            self._username(s, r.operator_id),
            dict(r.qa or {}),
            r.skew_s,
            r.rig_name,
            r.calibration_id,
            files,
            aware(r.trashed_at),
        )

    def _recon(self, r: ReconstructionRow) -> StoredReconstruction:
        return StoredReconstruction(
            r.id,
            r.capture_id,
            r.calibration_id,
            r.key,
            dict(r.params),
            r.code_version,
            r.mesh_sha256,
            self.archive.path("results", r.key) / "mesh.ply",
            dict(r.metrics or {}),
            dict(r.qa or {}),
            dict(r.timings) if r.timings is not None else None,
            utc(r.created_at),
            aware(r.trashed_at),
        )

    def _get(
        self, s: Session, model: type[Row], item: object, what: str, *, for_update: bool = False
    ) -> Row:
        ident = _id_of(item)
        q = select(model).where(model.id == ident)
        if for_update:
            q = q.with_for_update()
        row = s.scalar(q)
        if row is None:
            raise StoreError(f"{what} {ident} is not in study {self._display}")
        return row


__all__ = ["StudyBase"]
