"""The :class:`Study`: one database + one archive, used through plain records.

The class is assembled from one part per responsibility, each a mixin on
:class:`~bctscan.store._base.StudyBase` (the transactions, login checks, audit and records
every part uses): operators and login (``_auth``), patients and visits (``_patients``),
their identities (``_identities``), calibrations (``_calibrations``), captures
(``_captures``), results (``_results``, keyed by ``_keys``), the Accept of a scan
(``_accept``), landmarks (``_landmarks``), verification (``_verify``) and the trash
(``_trash``). Here: opening and creating a study, its audit trail, export and import.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from sqlalchemy import inspect, select
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import Session

from bctscan.errors import (
    BctscanError,
    StoreError,
    StudyExistsError,
    StudyNotFoundError,
)
from bctscan.store import _db
from bctscan.store import _identity as _idkey
from bctscan.store._accept import AcceptMixin
from bctscan.store._archive import Archive, os_error
from bctscan.store._auth import OperatorsMixin
from bctscan.store._common import (
    ARCHIVE_DIR,
    DB_FILE,
    KNOWN_REVISIONS,
    _new_id,
    default_location,
)
from bctscan.store._exchange import ExportSummary, ImportSummary
from bctscan.store._landmarks import LandmarksMixin
from bctscan.store._models import (
    AuditRow,
    StudyMeta,
)
from bctscan.store._records import (
    AuditEvent,
    Patient,
    aware,
    utc,
)
from bctscan.store._trash import TrashMixin
from bctscan.store._verify import VerifyMixin


def _owner_only(created: list[Path]) -> None:
    """Make a new study readable by its owner only (POSIX).

    The folder 0700, the database and its journal files 0600. Identity and images are not
    for every local account.
    """
    if os.name != "posix":
        return
    for p in created:
        try:
            if p.is_dir():
                p.chmod(0o700)
            else:
                for f in (
                    p,
                    p.with_name(p.name + "-wal"),
                    p.with_name(p.name + "-shm"),
                    p.with_name(p.name + ".lock"),
                ):
                    if f.exists():
                        f.chmod(0o600)
        except OSError:
            pass


def _refuse_foreign(db: Path) -> None:
    """Refuse, without writing a byte to it, an existing file that is not a bctscan study.

    That is, not an SQLite database, or one holding other tables and no schema version.
    """
    try:
        if not db.is_file() or db.stat().st_size == 0:
            return
        with open(db, "rb") as fh:
            header = fh.read(16)
    except OSError as exc:
        raise os_error(exc, "the study", db) from None
    if header != b"SQLite format 3\x00":
        raise StoreError(
            f"{db} is not a bctscan study (not a database file); choose an empty folder or "
            f"a new file name"
        )
    import sqlite3

    try:
        conn = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = sorted(
                r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            )
        finally:
            conn.close()
    except sqlite3.Error:
        return  # e.g. locked or unreadable: the real open says what is wrong
    ours = {"study_meta", "patient", "audit_event"} <= set(tables)  # damaged: _prepare says so
    if tables and "alembic_version" not in tables and not ours:
        raise StoreError(
            f"{db} is not a bctscan study (it holds other tables: {', '.join(tables[:5])}); "
            f"choose an empty folder or a new file name"
        )


class Study(OperatorsMixin, AcceptMixin, VerifyMixin, LandmarksMixin, TrashMixin):
    """A clinical study: database (SQLite or PostgreSQL) + immutable file archive.

    Get one from :meth:`Study.open` or :meth:`Study.create` (the constructor is
    :class:`~bctscan.store._base.StudyBase`'s); see the package docstring for a tour.
    """

    # ------------------------------------------------------------------ open / close --
    @classmethod
    def open(
        cls,
        location: str | os.PathLike | None = None,
        *,
        archive: str | os.PathLike | None = None,
        create: bool = False,
    ) -> Study:
        """Open an existing study, migrating its schema and recovering interrupted saves.

        Opening finishes or undoes saves that a crash interrupted (:attr:`recovery` says
        what was done). A study is never created by accident: that is :meth:`create` (or
        ``create=True``).

        Parameters
        ----------
        location : path or URL, optional
            A folder (SQLite ``study.sqlite`` + ``archive/`` inside), an SQLAlchemy URL
            (``sqlite:///file.sqlite``, ``postgresql+psycopg2://user@host/db``), or None for
            :func:`default_location`.
        archive : path, optional
            The archive folder. Default: beside the SQLite file; for PostgreSQL, the folder
            recorded when the study was created (give it the first time).
        create : bool
            Create the study if there is none yet (default False: a missing study raises
            :class:`~bctscan.errors.StudyNotFoundError`).

        Returns
        -------
        Study
            The open study, nobody logged in yet; close it (or use it as a context
            manager) when done.

        Raises
        ------
        StudyNotFoundError
            No study at ``location`` (``err.path`` names it); create it with :meth:`create`.
        StoreError
            Not a bctscan study, newer schema, unreachable database, ...
        """
        loc = str(location) if location is not None else default_location()
        if "://" in loc:
            try:
                url = make_url(loc)
            except ArgumentError:
                raise StoreError(f"study location {loc!r} is not a valid database URL") from None
            if url.get_backend_name() == "sqlite":
                if not url.database:
                    raise StoreError(
                        "an in-memory SQLite database cannot hold a study; give a file"
                    )
                db = Path(url.database).resolve()
                if not create and not db.is_file():
                    raise StudyNotFoundError(
                        f"no study database at {db}; create one with 'bctscan store init "
                        f"--store {loc}'",
                        path=str(db),
                    )
                try:
                    db.parent.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise os_error(exc, "the study", db.parent) from None
                _refuse_foreign(db)
                new_files = [] if db.exists() else [db]
                root = Path(archive) if archive else db.parent / ARCHIVE_DIR
                study = cls(str(url.set(database=str(db))), root, db.with_name(db.name + ".lock"))
            else:
                new_files = []
                study = cls(loc, Path(archive) if archive else None, None)
        else:
            folder = Path(loc).expanduser()
            db = folder / DB_FILE if not folder.is_file() else folder
            if not create and not db.is_file():
                raise StudyNotFoundError(
                    f"no study at {folder}; create one with 'bctscan store init --store {folder}'",
                    path=str(folder),
                )
            _refuse_foreign(db)
            new_files = [] if db.exists() else [db.parent, db]
            try:
                db.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise os_error(exc, "the study", folder) from None
            root = Path(archive) if archive else db.parent / ARCHIVE_DIR
            study = cls(f"sqlite:///{db.resolve()}", root, db.with_name(db.name + ".lock"))
        study._where = study._display if "://" in loc else loc  # never a password in a message
        try:
            study._prepare(create=create)
        except BaseException:
            study.close()
            raise
        _owner_only(new_files)
        return study

    @classmethod
    def create(
        cls, location: str | os.PathLike | None = None, *, archive: str | os.PathLike | None = None
    ) -> Study:
        """Create a new, empty study and open it.

        Also makes the identity key file if there is none yet (see
        :mod:`bctscan.store._identity`). The first operator added must be an admin.

        Parameters
        ----------
        location : path or URL, optional
            As for :meth:`open`; default :func:`default_location`.
        archive : path, optional
            The archive folder, as for :meth:`open` (needed for PostgreSQL).

        Returns
        -------
        Study
            The new, open study, with no operators yet.

        Raises
        ------
        StudyExistsError
            A study already exists there (open it instead).
        StoreError
            The location holds something that is not a bctscan study (another database, a
            non-empty file), or cannot be written.
        """
        loc = str(location) if location is not None else default_location()
        try:
            existing = cls.open(loc, archive=archive)
        except StudyNotFoundError:
            existing = None
        if existing is not None:
            existing.close()
            raise StudyExistsError(
                f"a study already exists at {existing.location}; nothing was changed "
                f"(open it instead)",
                path=loc,
            )
        study = cls.open(loc, archive=archive, create=True)
        try:
            key = _idkey.load_key() or _idkey.create_key()

            def record(s: Session) -> None:
                if s.get(StudyMeta, _idkey.META_KEY) is None:
                    s.add(StudyMeta(key=_idkey.META_KEY, value=_idkey.key_id(key)))

            study._tx(record, retry_integrity=True)
        except BaseException:
            study.close()
            raise
        return study

    def _prepare(self, *, create: bool) -> None:
        try:
            rev = _db.current_revision(self._engine)
            tables = sorted(inspect(self._engine).get_table_names()) if rev is None else []
        except Exception as exc:  # noqa: BLE001 - connection refused, bad file, ...
            raise StoreError(
                f"cannot open study database {self._display}: "
                f"{str(getattr(exc, 'orig', exc)).strip().splitlines()[0]}; it is not a "
                f"bctscan study"
            ) from None
        if rev is None and {"study_meta", "patient", "audit_event"} <= set(tables):
            raise StoreError(
                f"study database {self._display} has no schema version (its alembic_version "
                f"table is missing: damaged or edited by hand); nothing was changed: restore it "
                f"from a backup (see docs/store.md)"
            )
        if rev is None and tables:
            raise StoreError(
                f"{self._display} is not a bctscan study (it holds other tables: "
                f"{', '.join(tables[:5])}); choose an empty folder or database"
            )
        if rev is None and not create:
            raise StudyNotFoundError(
                f"{self._display} holds no study; create one with 'bctscan store init "
                f"--store {self._where}'",
                path=self._display,
            )
        if rev is not None and rev not in KNOWN_REVISIONS:
            raise StoreError(
                f"study {self._display} was written by a newer bctscan (schema {rev}); "
                f"update bctscan to open it"
            )
        try:
            migrated = _db.upgrade(self._engine, lock_path=self._lock_path)
        except BctscanError:
            raise
        except Exception as exc:  # noqa: BLE001
            first = str(getattr(exc, "orig", exc)).strip().splitlines()[0]
            raise StoreError(f"cannot migrate study database {self._display}: {first}") from None
        if migrated and rev is not None and self._engine.dialect.name == "sqlite":
            # what an upgrade rewrote (identities sealed in 0004) leaves no old copy in the WAL
            with self._engine.connect() as conn:
                conn.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")

        def read_meta(s: Session) -> dict:
            return {r.key: r.value for r in s.scalars(select(StudyMeta))}

        def meta(s: Session) -> dict:
            rows = read_meta(s)
            if "study_uuid" not in rows:
                s.add(StudyMeta(key="study_uuid", value=_new_id()))
                rows["study_uuid"] = "new"
            if (
                self._archive is not None
                and self._engine.dialect.name != "sqlite"
                and "archive" not in rows
            ):
                s.add(StudyMeta(key="archive", value=str(Path(self.archive.root).resolve())))
            return rows

        rows = self._tx(read_meta, write=False)
        pg_needs_archive = (
            self._archive is not None
            and self._engine.dialect.name != "sqlite"
            and "archive" not in rows
        )
        if "study_uuid" not in rows or pg_needs_archive:
            rows = self._tx(meta, retry_integrity=True)
        if self._archive is None:
            if "archive" not in rows:
                raise StoreError(
                    f"study {self._display} has no archive folder yet; give one with "
                    f"--archive DIR (archive=...) the first time"
                )
            self._archive = Archive(rows["archive"], store_lock=self._store_lock)
        self.uuid = self._tx(
            lambda s: s.scalar(select(StudyMeta.value).where(StudyMeta.key == "study_uuid")),
            write=False,
        )
        self.archive.ensure()
        self.recovery = self.archive.recover(self._is_referenced)

    def __enter__(self) -> Study:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ audit --------
    def audit(self, *, entity_id: str | None = None, limit: int = 200) -> list[AuditEvent]:
        """List audit events, newest first (researcher/admin).

        Events imported with an export are history of another study: ``origin_study`` and
        ``imported_at`` say which and when.

        Parameters
        ----------
        entity_id : str, optional
            Only the events about this record's id.
        limit : int, default 200
            The most events to return.

        Returns
        -------
        list of AuditEvent
            The events, newest first.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or the operator may not read the audit log.
        """
        self._require("read the audit log", "audit")

        def fn(s: Session):
            q = select(AuditRow).order_by(AuditRow.at.desc()).limit(limit)
            if entity_id:
                q = q.where(AuditRow.entity_id == entity_id)
            return [
                AuditEvent(
                    r.id,
                    utc(r.at),
                    r.username,
                    r.action,
                    r.entity_type,
                    r.entity_id,
                    dict(r.detail or {}),
                    r.origin_study,
                    aware(r.imported_at),
                )
                for r in s.scalars(q)
            ]

        return self._tx(fn, write=False)

    # ------------------------------------------------------------------ export -------
    def export(
        self,
        dest: str | os.PathLike,
        *,
        patients: Iterable[Patient | str] | None = None,
        identified: bool = False,
        include_trashed: bool = False,
        include_notes: bool = False,
    ) -> ExportSummary:
        """Write a zip of some patients (default: all) with a manifest and checksums.

        De-identified by default (DICOM PS3.15 Annex E, Basic profile with modified dates:
        no identity, no notes unless ``include_notes``, dates shifted per patient, serials
        and operators pseudonymised, image metadata removed). ``identified=True`` writes
        everything as stored and needs an admin. See :mod:`bctscan.store._deid`.

        Parameters
        ----------
        dest : path
            The ``.zip`` to write (replaced atomically, never left half-written).
        patients : iterable of Patient or str, optional
            The patients (records, ids or study IDs); default every patient.
        identified : bool, default False
            Everything as stored, identity included (admins only).
        include_trashed : bool, default False
            Also export items in the trash.
        include_notes : bool, default False
            Keep free-text visit notes in a de-identified export.

        Returns
        -------
        ExportSummary
            The zip written and what it holds.

        Raises
        ------
        bctscan.errors.StoreError
            Not allowed, ``dest`` does not end in ``.zip``, a patient is not in the study,
            or the zip cannot be written.
        """
        from bctscan.store._export import export_study

        return export_study(
            self,
            Path(dest),
            patients=patients,
            identified=identified,
            include_trashed=include_trashed,
            include_notes=include_notes,
        )

    def import_zip(self, src: str | os.PathLike) -> ImportSummary:
        """Import an export made by :meth:`export`, keeping its IDs, and verify it (admin).

        Parameters
        ----------
        src : path
            The export ``.zip``.

        Returns
        -------
        ImportSummary
            The rows added, those already present, and the files verified.

        Raises
        ------
        bctscan.errors.StoreError
            Not allowed, a damaged or unsafe zip, a row that conflicts with one here
            (refused before anything is imported), or a file that did not arrive intact.
        """
        from bctscan.store._import import import_study

        return import_study(self, Path(src))
