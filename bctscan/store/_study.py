"""The :class:`Study`: one database + one archive, used through plain records."""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import sys
import uuid
from pathlib import Path
from typing import Any, Iterable

from sqlalchemy import func, inspect, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import Session

from bctscan._json import jsonable
from bctscan.errors import (
    AccountLockedError, BctscanError, InputError, LoginError, LoginThrottledError, StoreError, StudyExistsError,
    StudyNotFoundError,
)
from bctscan.rig.capture_folder import (
    CAPTURE_META, RIG_PROFILE, CaptureFolder, sha256_bytes, sha256_file, write_capture,
)
from bctscan.store import _db
from bctscan.store import _identity as _idkey
from bctscan.store._archive import Archive, os_error, write_synced
from bctscan.store._keys import result_key as _result_key
from bctscan.store._models import (
    ROLES, VISIT_KINDS, AuditRow, CalibrationRow, CaptureFileRow, CaptureRow, IdentityRow, LoginThrottleRow,
    OperatorRow, PatientRow, ReconstructionRow, StudyMeta, VisitRow, utcnow,
)
from bctscan.store._records import (
    AuditEvent, Calibration, Capture, Identity, Operator, Patient, StoredReconstruction, SavedScan, Visit,
    VerifyReport, aware,
)

DB_FILE = "study.sqlite"


def _owner_only(created: list[Path]) -> None:
    """A new study is readable by its owner only (POSIX): the folder 0700, the database and
    its journal files 0600. Identity and images are not for every local account."""
    if os.name != "posix":
        return
    for p in created:
        try:
            if p.is_dir():
                p.chmod(0o700)
            else:
                for f in (p, p.with_name(p.name + "-wal"), p.with_name(p.name + "-shm"),
                          p.with_name(p.name + ".lock")):
                    if f.exists():
                        f.chmod(0o600)
        except OSError:
            pass
ARCHIVE_DIR = "archive"
KNOWN_REVISIONS = ("0001", "0002", "0003", "0004")
STUDY_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")

#: Roles allowed to do each thing (enforced here, in the API, not only in the GUI).
CAN = {
    "identity": ("nurse", "admin"),
    "create": ("nurse", "researcher", "admin"),
    "trash": ("nurse", "admin"),
    "trash-result": ("nurse", "researcher", "admin"),
    "export": ("nurse", "researcher", "admin"),
    "export-identified": ("admin",),
    "import": ("admin",),
    "operators": ("admin",),
    "audit": ("researcher", "admin"),
}


def default_location() -> str:
    """Where the study lives when none is named: ``$BCTSCAN_STORE``, else the platform's
    user data folder (``$XDG_DATA_HOME/bctscan``, ``~/.local/share/bctscan``; macOS
    ``~/Library/Application Support/bctscan``; Windows ``%LOCALAPPDATA%\\bctscan``)."""
    env = os.environ.get("BCTSCAN_STORE")
    if env:
        return env
    if sys.platform == "win32":  # pragma: no cover
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":  # pragma: no cover
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return str(base / "bctscan")


def _hasher():
    """argon2id with OWASP's recommended minimum (19 MiB, 2 passes, 1 lane): ~50 ms on a
    clinic PC, so logging in stays quick; hashes made with other settings are upgraded at
    the next login."""
    from argon2 import PasswordHasher

    return PasswordHasher(time_cost=2, memory_cost=19456, parallelism=1)


THROTTLE_AFTER = 3     #: failed logins in a row after which each try must wait
LOCKOUT_AFTER = 10     #: failed logins in a row after which an admin must unlock the name
MAX_WAIT_S = 30        #: the longest wait between tries, seconds
_login_clock = utcnow  #: wall clock of the login throttle (UTC)
_DUMMY_HASHES: dict[tuple, str] = {}


def _dummy_hash(hasher) -> str:
    """A hash of a random password made with ``hasher``'s settings: verifying an unknown
    user name against it takes as long as a wrong password for a known one."""
    key = (hasher.time_cost, hasher.memory_cost, hasher.parallelism, hasher.hash_len, hasher.salt_len)
    if key not in _DUMMY_HASHES:
        _DUMMY_HASHES[key] = hasher.hash(uuid.uuid4().hex)
    return _DUMMY_HASHES[key]


def _new_id() -> str:
    return uuid.uuid4().hex


def _refuse_foreign(db: Path) -> None:
    """Refuse, without writing a byte to it, an existing file that is not a bctscan study:
    not an SQLite database, or one holding other tables and no schema version."""
    try:
        if not db.is_file() or db.stat().st_size == 0:
            return
        with open(db, "rb") as fh:
            header = fh.read(16)
    except OSError as exc:
        raise os_error(exc, "the study", db) from None
    if header != b"SQLite format 3\x00":
        raise StoreError(f"{db} is not a bctscan study (not a database file); choose an empty folder or "
                         f"a new file name")
    import sqlite3

    try:
        conn = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = sorted(r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'"))
        finally:
            conn.close()
    except sqlite3.Error:
        return  # e.g. locked or unreadable: the real open says what is wrong
    ours = {"study_meta", "patient", "audit_event"} <= set(tables)  # damaged: _prepare says so
    if tables and "alembic_version" not in tables and not ours:
        raise StoreError(f"{db} is not a bctscan study (it holds other tables: {', '.join(tables[:5])}); "
                         f"choose an empty folder or a new file name")


def _sealed_row(key: bytes, pid: str, ident: Identity) -> IdentityRow:
    """The database row of one patient's identity: only its sealed form is stored."""
    if not isinstance(ident, Identity):
        raise InputError(f"identity must be an Identity(name=..., birth_date=..., hospital_number=...), not {ident!r}")
    return IdentityRow(patient_id=pid, sealed=_idkey.seal(key, pid, ident.name, ident.birth_date, ident.hospital_number),
                       key_id=_idkey.key_id(key), updated_at=utcnow())


def _id_of(item: Any) -> str:
    return item if isinstance(item, str) else item.id


class Study:
    """A clinical study: database (SQLite or PostgreSQL) + immutable file archive.

    Create with :meth:`Study.open`; see the package docstring for a tour.
    """

    def __init__(self, url: str, archive_root: Path, lock_path: Path | None) -> None:
        self.url = url  #: the database URL (may hold a password: print :attr:`location`)
        self._display = make_url(url).render_as_string(hide_password=True)
        self._lock_path = lock_path
        self._where = self._display  #: the location as the user gave it (for advice in messages)
        self._engine = _db.make_engine(url)
        self.archive = Archive(archive_root, store_lock=self._store_lock) if archive_root is not None else None
        self._operator: Operator | None = None
        self.recovery = None

    # ------------------------------------------------------------------ open / close --
    @classmethod
    def open(cls, location: str | os.PathLike | None = None, *, archive: str | os.PathLike | None = None,
             create: bool = False) -> "Study":
        """Open an existing study, migrating its schema to the newest version and finishing
        or undoing saves that a crash interrupted. A study is never created by accident:
        that is :meth:`create` (or ``create=True``).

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
                    raise StoreError("an in-memory SQLite database cannot hold a study; give a file")
                db = Path(url.database).resolve()
                if not create and not db.is_file():
                    raise StudyNotFoundError(f"no study database at {db}; create one with 'bctscan store init "
                                             f"--store {loc}'", path=str(db))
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
                raise StudyNotFoundError(f"no study at {folder}; create one with 'bctscan store init "
                                         f"--store {folder}'", path=str(folder))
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
    def create(cls, location: str | os.PathLike | None = None, *,
               archive: str | os.PathLike | None = None) -> "Study":
        """Create a new, empty study (and its identity key file if there is none yet: see
        :mod:`bctscan.store._identity`) and open it. The first operator added must be an admin.

        Raises
        ------
        StoreError
            A study already exists there (open it instead), or the location holds something
            that is not a bctscan study (another database, a non-empty file).
        """
        loc = str(location) if location is not None else default_location()
        try:
            existing = cls.open(loc, archive=archive)
        except StudyNotFoundError:
            existing = None
        if existing is not None:
            existing.close()
            raise StudyExistsError(f"a study already exists at {existing.location}; nothing was changed "
                                   f"(open it instead)", path=loc)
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
            raise StoreError(f"cannot open study database {self._display}: "
                             f"{str(getattr(exc, 'orig', exc)).strip().splitlines()[0]}; it is not a "
                             f"bctscan study") from None
        if rev is None and {"study_meta", "patient", "audit_event"} <= set(tables):
            raise StoreError(f"study database {self._display} has no schema version (its alembic_version "
                             f"table is missing: damaged or edited by hand); nothing was changed: restore it "
                             f"from a backup (see docs/store.md)")
        if rev is None and tables:
            raise StoreError(f"{self._display} is not a bctscan study (it holds other tables: "
                             f"{', '.join(tables[:5])}); choose an empty folder or database")
        if rev is None and not create:
            raise StudyNotFoundError(f"{self._display} holds no study; create one with 'bctscan store init "
                                     f"--store {self._where}'", path=self._display)
        if rev is not None and rev not in KNOWN_REVISIONS:
            raise StoreError(f"study {self._display} was written by a newer bctscan (schema {rev}); "
                             f"update bctscan to open it")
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
            if self.archive is not None and self._engine.dialect.name != "sqlite":
                if "archive" not in rows:
                    s.add(StudyMeta(key="archive", value=str(Path(self.archive.root).resolve())))
            return rows

        rows = self._tx(read_meta, write=False)
        pg_needs_archive = self.archive is not None and self._engine.dialect.name != "sqlite" and "archive" not in rows
        if "study_uuid" not in rows or pg_needs_archive:
            rows = self._tx(meta, retry_integrity=True)
        if self.archive is None:
            if "archive" not in rows:
                raise StoreError(f"study {self._display} has no archive folder yet; give one with "
                                 f"--archive DIR (archive=...) the first time")
            self.archive = Archive(rows["archive"], store_lock=self._store_lock)
        self.uuid = self._tx(lambda s: s.get(StudyMeta, "study_uuid").value, write=False)
        self.archive.ensure()
        self.recovery = self.archive.recover(self._is_referenced)

    @property
    def location(self) -> str:
        """The database URL with any password hidden (for messages)."""
        return self._display

    def close(self) -> None:
        """Release database connections (the Study cannot be used afterwards)."""
        self._engine.dispose()

    def __enter__(self) -> "Study":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Study({self._display!r}, archive={str(self.archive.root) if self.archive else None!r})"

    # ------------------------------------------------------------------ internals ----
    def _store_lock(self):
        """The study-wide lock (file lock beside the SQLite file, advisory lock for
        PostgreSQL): placing archive folders and recovery's moves take it."""
        return _db._migration_lock(self._engine, self._lock_path)

    def _tx(self, fn, *, write: bool = True, retry_integrity: bool = False):
        if write and getattr(self, "_read_only", False):
            raise StoreError(f"study {self._display} is open read-only (for checking); open it normally to change it")
        return _db.run_tx(self._engine, fn, write=write, url=self._display, retry_integrity=retry_integrity)

    def _is_referenced(self, kind: str, name: str) -> bool:
        col = {"captures": CaptureRow.sha256, "results": ReconstructionRow.key,
               "calibrations": CalibrationRow.sha256}[kind]
        return self._tx(lambda s: s.scalar(select(func.count()).where(col == name)) > 0, write=False)

    def _require(self, what: str, ability: str | None = None) -> Operator:
        op = self._operator
        if op is None:
            raise StoreError(f"cannot {what}: nobody is logged in to this study; log in first")
        if ability and op.role not in CAN[ability]:
            raise StoreError(f"operator {op.username} ({op.role}) may not {what}; ask an admin")
        return op

    def _audit(self, s: Session, action: str, entity_type: str, entity_id: str | None, **detail) -> None:
        from bctscan.store._audit import append

        op = self._operator
        append(s, AuditRow(id=_new_id(), at=utcnow(), operator_id=op.id if op else None,
                           username=op.username if op else None, action=action,
                           entity_type=entity_type, entity_id=entity_id, detail=jsonable(detail)))

    def _username(self, s: Session, op_id: int | None) -> str | None:
        return s.scalar(select(OperatorRow.username).where(OperatorRow.id == op_id)) if op_id else None

    # records -------------------------------------------------------------------------
    @staticmethod
    def _op(r: OperatorRow) -> Operator:
        return Operator(r.id, r.username, r.role, r.full_name, bool(r.active))

    @staticmethod
    def _patient(r: PatientRow) -> Patient:
        return Patient(r.id, r.study_id, aware(r.created_at), aware(r.trashed_at))

    @staticmethod
    def _visit(r: VisitRow) -> Visit:
        return Visit(r.id, r.patient_id, r.kind, r.date, r.notes, aware(r.created_at), aware(r.trashed_at))

    def _calibration(self, r: CalibrationRow) -> Calibration:
        return Calibration(r.id, r.sha256, r.calib_id, r.rms_px, r.label,
                           self.archive.path("calibrations", r.sha256) / "calibration.json",
                           aware(r.created_at), aware(r.trashed_at))

    def _capture(self, s: Session, r: CaptureRow) -> Capture:
        files = {f.relpath: f.sha256 for f in s.scalars(
            select(CaptureFileRow).where(CaptureFileRow.capture_id == r.id).order_by(CaptureFileRow.relpath))}
        return Capture(r.id, r.visit_id, r.sha256, self.archive.path("captures", r.sha256),
                       aware(r.captured_at), aware(r.created_at), self._username(s, r.operator_id),
                       dict(r.qa or {}), r.skew_s, r.rig_name, r.calibration_id, files, aware(r.trashed_at))

    def _recon(self, r: ReconstructionRow) -> StoredReconstruction:
        return StoredReconstruction(r.id, r.capture_id, r.calibration_id, r.key, dict(r.params), r.code_version,
                              r.mesh_sha256, self.archive.path("results", r.key) / "mesh.ply",
                              dict(r.metrics or {}), dict(r.qa or {}),
                              dict(r.timings) if r.timings is not None else None,
                              aware(r.created_at), aware(r.trashed_at))

    def _get(self, s: Session, model, item, what: str, *, for_update: bool = False):
        ident = _id_of(item)
        q = select(model).where(model.id == ident)
        if for_update:
            q = q.with_for_update()
        row = s.scalar(q)
        if row is None:
            raise StoreError(f"{what} {ident} is not in study {self._display}")
        return row

    # ------------------------------------------------------------------ operators ----
    def has_operators(self) -> bool:
        """True once the first operator exists (the GUI shows a first-run form otherwise)."""
        return self._tx(lambda s: s.scalar(select(func.count()).select_from(OperatorRow)) > 0, write=False)

    def add_operator(self, username: str, password: str, role: str, *, full_name: str | None = None) -> Operator:
        """Create a login. Needs an admin, except for the very first operator (who must be
        an admin)."""
        if not re.match(r"^[A-Za-z0-9._@-]{1,64}$", username or ""):
            raise InputError(f"user name {username!r} must be 1-64 letters, digits or . _ @ -")
        if role not in ROLES:
            raise InputError(f"role {role!r} is not one of {', '.join(ROLES)}")
        if not password or len(password) < 8:
            raise InputError("password must have at least 8 characters")
        digest = _hasher().hash(password)

        def fn(s: Session) -> Operator:
            n = s.scalar(select(func.count()).select_from(OperatorRow))
            if n == 0:
                if role != "admin":
                    raise StoreError("the first operator of a study must be an admin")
            else:
                self._require("add operators", "operators")
            if s.scalar(select(OperatorRow).where(OperatorRow.username == username)) is not None:
                raise StoreError(f"operator {username!r} already exists")
            row = OperatorRow(username=username, full_name=full_name, role=role,
                              password_hash=digest, active=True, created_at=utcnow())
            s.add(row)
            s.flush()
            self._audit(s, "create", "operator", str(row.id), username=username, role=role)
            return self._op(row)

        return self._tx(fn)

    def login(self, username: str, password: str) -> Operator:
        """Check the password (argon2) and make this operator the one every action is
        recorded against.

        Failed logins are counted per user name (known or not) and audited (the name
        tried, never the password). From the 3rd failure in a row each further try must
        wait ``min(2**(n-3), 30)`` s; after 10 the name is locked until an admin runs
        :meth:`unlock_operator`. An unknown name costs the same time as a wrong password.

        Raises
        ------
        LoginError
            Wrong user name or password, or account disabled (one message for all three).
        LoginThrottledError
            Too many failures just now: "try again in N s" (``retry_after_s``).
        AccountLockedError
            Locked after 10 failures; an admin must unlock it.
        """
        from argon2.exceptions import InvalidHashError, VerificationError

        self._operator = None
        now = _login_clock()

        def read(s: Session):
            row = s.scalar(select(OperatorRow).where(OperatorRow.username == username))
            thr = s.get(LoginThrottleRow, (username or "")[:64])
            return row, ((aware(thr.locked_until), aware(thr.locked_out_at)) if thr else (None, None))
        row, (until, locked_out) = self._tx(read, write=False)
        if locked_out is not None:
            self._login_failed(username, "locked")
            raise AccountLockedError(
                f"login refused for {username!r}: locked after {LOCKOUT_AFTER} failed logins; an admin must "
                f"unlock it (bctscan store unlock {username})", username=username)
        if until is not None and until > now:
            wait = max(1, math.ceil((until - now).total_seconds()))
            self._login_failed(username, "throttled")
            raise LoginThrottledError(f"too many failed logins for {username!r}: try again in {wait} s",
                                      username=username, retry_after_s=wait)
        hasher = _hasher()
        known = row is not None and bool(row.password_hash)
        try:  # an unknown name is checked against a dummy hash: the same work, the same time
            ok = hasher.verify(row.password_hash if known else _dummy_hash(hasher), password or "")
        except (VerificationError, InvalidHashError):
            ok = False
        if not (ok and known and row.active):
            n = self._login_failed(username, "wrong user name or password", count=True)
            more = (f"; now locked after {LOCKOUT_AFTER} failed logins: an admin must unlock it"
                    if n >= LOCKOUT_AFTER else "")
            raise LoginError(f"login refused for {username!r}: wrong user name or password, or account "
                             f"disabled{more}", username=username)
        self._operator = self._op(row)

        def logged(s: Session) -> None:
            thr = s.get(LoginThrottleRow, username)
            if thr is not None:
                s.delete(thr)
            self._audit(s, "login", "operator", str(row.id))
            if _hasher().check_needs_rehash(row.password_hash):
                s.get(OperatorRow, row.id).password_hash = _hasher().hash(password)
        self._tx(logged)
        return self._operator

    def _login_failed(self, username: str, reason: str, *, count: bool = False) -> int:
        """Audit a refused login (the name tried, never the password); with ``count``,
        add it to the name's failures and set the wait or the lock. Returns the count."""
        now = _login_clock()
        name = (username or "")[:64]

        def fn(s: Session) -> int:
            n = 0
            if count:
                thr = s.scalar(select(LoginThrottleRow).where(LoginThrottleRow.username == name).with_for_update())
                if thr is None:
                    thr = LoginThrottleRow(username=name, failures=0)
                    s.add(thr)
                thr.failures = n = (thr.failures or 0) + 1
                thr.last_failure_at = now
                if n >= LOCKOUT_AFTER:
                    thr.locked_out_at = now
                elif n >= THROTTLE_AFTER:
                    thr.locked_until = now + _dt.timedelta(seconds=min(2 ** (n - THROTTLE_AFTER), MAX_WAIT_S))
            else:
                thr = s.get(LoginThrottleRow, name)
                n = thr.failures if thr else 0
            self._audit(s, "login-failed", "operator", None, username=name, reason=reason, failures=n)
            return n
        return self._tx(fn, retry_integrity=True)

    def _operator_row(self, s: Session, username: str, *, for_update: bool = True) -> OperatorRow:
        q = select(OperatorRow).where(OperatorRow.username == username)
        row = s.scalar(q.with_for_update() if for_update else q)
        if row is None:
            raise StoreError(f"no operator {username!r} in study {self._display}; see 'bctscan store list operators'")
        return row

    def set_password(self, username: str, new_password: str, *, old_password: str | None = None) -> None:
        """Set an operator's password: an admin for anyone, anyone for themselves (with
        ``old_password``). At least 8 characters. Audited (never the password).

        Raises
        ------
        StoreError
            Not allowed, unknown operator, or the old password is wrong.
        """
        from argon2.exceptions import InvalidHashError, VerificationError

        op = self._require("set passwords")
        if not new_password or len(new_password) < 8:
            raise InputError("password must have at least 8 characters")
        own = username == op.username
        if op.role not in CAN["operators"]:
            if not own:
                raise StoreError(f"operator {op.username} ({op.role}) may not set others' passwords; ask an admin")
            row = self._tx(lambda s: self._operator_row(s, username, for_update=False), write=False)
            try:
                ok = bool(old_password) and _hasher().verify(row.password_hash or "", old_password)
            except (VerificationError, InvalidHashError):
                ok = False
            if not ok:
                raise StoreError("your current password is wrong; the password was not changed")
        digest = _hasher().hash(new_password)

        def fn(s: Session) -> None:
            row = self._operator_row(s, username)
            row.password_hash = digest
            self._audit(s, "update", "operator", str(row.id), username=username, changed="password")
        self._tx(fn)

    def disable_operator(self, username: str) -> None:
        """Stop an operator from logging in (admin). Their history stays; an admin cannot
        disable themselves or the last active admin. Audited."""
        self._set_active(username, False)

    def enable_operator(self, username: str) -> None:
        """Let a disabled operator log in again (admin). Audited."""
        self._set_active(username, True)

    def _set_active(self, username: str, active: bool) -> None:
        op = self._require(("enable" if active else "disable") + " operators", "operators")
        if not active and username == op.username:
            raise StoreError("you cannot disable your own account; ask another admin")

        def fn(s: Session) -> None:
            row = self._operator_row(s, username)
            if bool(row.active) == active:
                return
            if not active and row.role == "admin":
                admins = s.scalar(select(func.count()).select_from(OperatorRow).where(
                    OperatorRow.role == "admin", OperatorRow.active.is_(True)))
                if admins <= 1:
                    raise StoreError(f"{username} is the last active admin; make another admin first")
            row.active = active
            self._audit(s, "update", "operator", str(row.id), username=username, active=active)
        self._tx(fn)

    def unlock_operator(self, username: str) -> None:
        """Clear a user name's failed logins, lifting the wait and the lock (admin). Audited.

        Raises
        ------
        StoreError
            Not an admin, or the name has no failed logins to clear.
        """
        self._require("unlock operators", "operators")

        def fn(s: Session) -> None:
            thr = s.get(LoginThrottleRow, username)
            if thr is None:
                raise StoreError(f"{username!r} has no failed logins to clear; nothing changed")
            s.delete(thr)
            self._audit(s, "update", "operator", None, username=username, unlocked=True, failures=thr.failures)
        self._tx(fn)

    def logout(self) -> None:
        self._operator = None

    @property
    def operator(self) -> Operator | None:
        """The logged-in operator, or None."""
        return self._operator

    def operators(self) -> list[Operator]:
        """Every operator by user name, with their failed logins and lock (admin)."""
        self._require("list operators", "operators")

        def fn(s: Session) -> list[Operator]:
            thr = {t.username: t for t in s.scalars(select(LoginThrottleRow))}
            out = []
            for r in s.scalars(select(OperatorRow).order_by(OperatorRow.username)):
                t = thr.get(r.username)
                out.append(Operator(r.id, r.username, r.role, r.full_name, bool(r.active),
                                    t.failures if t else 0, bool(t and t.locked_out_at is not None)))
            return out
        return self._tx(fn, write=False)

    # ------------------------------------------------------------------ patients -----
    def find_patient(self, study_id: str) -> Patient | None:
        """The patient with this pseudonymous study ID (trashed ones too), or None."""
        self._require("look up patients")
        return self._tx(lambda s: (lambda r: self._patient(r) if r else None)(
            s.scalar(select(PatientRow).where(PatientRow.study_id == study_id))), write=False)

    def patient(self, patient_id: str) -> Patient:
        self._require("look up patients")
        return self._tx(lambda s: self._patient(self._get(s, PatientRow, patient_id, "patient")), write=False)

    def find_or_create_patient(self, study_id: str, identity: Identity | None = None) -> Patient:
        """The patient with this study ID, created if new (with ``identity`` if given: needs
        a nurse or admin; for an existing patient ``identity`` is ignored, use
        :meth:`set_identity`). A patient in the trash is returned as it is (``.trashed``):
        restore it before adding visits. Safe against two writers creating one ID at once."""
        op = self._require("add patients", "create")
        if not STUDY_ID_RE.match(study_id or ""):
            raise InputError(f"study ID {study_id!r} must be 1-64 letters, digits or . _ - "
                             f"(a pseudonym, never the patient's name)")
        if identity is not None and op.role not in CAN["identity"]:
            raise StoreError(f"operator {op.username} ({op.role}) may not record identifying fields")

        key = self._identity_key("record identifying fields", create=True) if identity is not None else None

        def fn(s: Session) -> Patient:
            row = s.scalar(select(PatientRow).where(PatientRow.study_id == study_id))
            if row is not None:
                return self._patient(row)
            row = PatientRow(id=_new_id(), study_id=study_id, created_at=utcnow(), created_by=op.id)
            s.add(row)
            s.flush()
            if identity is not None:
                s.add(_sealed_row(key, row.id, identity))
            self._audit(s, "create", "patient", row.id, study_id=study_id)
            return self._patient(row)

        return self._tx(fn, retry_integrity=True)

    def _identity_key(self, what: str, *, create: bool = False) -> bytes:
        """The identity key, for a nurse or admin only (see :mod:`bctscan.store._identity`).

        ``create``: make the key file if this study has never had a key and none exists.

        Raises
        ------
        StoreError
            Not allowed, or "identity locked" (no key here, or not this study's key).
        """
        self._require(what, "identity")
        recorded = self._tx(lambda s: (lambda r: r.value if r else None)(s.get(StudyMeta, _idkey.META_KEY)),
                            write=False)
        key = _idkey.load_key()
        if key is None:
            if recorded is not None or not create:
                raise _idkey.locked_error()
            key = _idkey.create_key()
        kid = _idkey.key_id(key)
        if recorded is None:
            def record(s: Session) -> str:
                row = s.get(StudyMeta, _idkey.META_KEY)
                if row is None:
                    s.add(StudyMeta(key=_idkey.META_KEY, value=kid))
                    return kid
                return row.value
            recorded = self._tx(record, retry_integrity=True)
        if recorded != kid:
            raise StoreError(f"identity locked: the key file {_idkey.key_path()} is not this study's "
                             f"identity key; set ${_idkey.KEY_ENV} to the study's key file")
        return key

    def patients(self, *, include_trashed: bool = False) -> list[Patient]:
        """All patients, by study ID."""
        self._require("list patients")

        def fn(s):
            q = select(PatientRow).order_by(PatientRow.study_id)
            if not include_trashed:
                q = q.where(PatientRow.trashed_at.is_(None))
            return [self._patient(r) for r in s.scalars(q)]
        return self._tx(fn, write=False)

    def identity(self, patient: Patient | str) -> Identity:
        """The identifying fields (nurse/admin only; recorded as a 'view' in the audit log).

        Raises
        ------
        StoreError
            Not a nurse or admin; or "identity locked: the key file ... is not available"
            when the identity key is not on this machine (everything else still works).
        """
        key = self._identity_key("see identifying fields")

        def fn(s):
            pid = self._get(s, PatientRow, patient, "patient").id
            row = s.get(IdentityRow, pid)
            self._audit(s, "view", "identity", pid)
            return (pid, row.sealed) if row else (pid, None)
        pid, sealed = self._tx(fn)
        return Identity(*_idkey.unseal(key, pid, sealed)) if sealed else Identity()

    def set_identity(self, patient: Patient | str, identity: Identity) -> None:
        """Record or replace the identifying fields (nurse/admin only), sealed with the
        identity key (see :meth:`identity` for the errors)."""
        key = self._identity_key("record identifying fields", create=True)

        def fn(s):
            pid = self._get(s, PatientRow, patient, "patient", for_update=True).id
            row = s.get(IdentityRow, pid)
            if row is not None:
                s.delete(row)
                s.flush()
            s.add(_sealed_row(key, pid, identity))
            self._audit(s, "update", "identity", pid)
        self._tx(fn)

    def identities_for_export(self, patients: Iterable[Patient | str]) -> list[dict]:
        """The identifying fields of ``patients`` as plain JSON values, for an identified
        export that another study (with its own identity key) can import (admin only).

        Returns
        -------
        list of dict
            ``{"patient_id", "name", "birth_date" (ISO date or None), "hospital_number",
            "updated_at" (ISO time)}`` for each patient that has an identity.

        Raises
        ------
        StoreError
            Not an admin, or identity locked (no key here).
        """
        self._require("export identifying fields", "export-identified")
        key = self._identity_key("export identifying fields")
        ids = [_id_of(p) for p in patients]
        rows = self._tx(lambda s: [(r.patient_id, r.sealed, r.updated_at) for r in s.scalars(
            select(IdentityRow).where(IdentityRow.patient_id.in_(ids)).order_by(IdentityRow.patient_id))],
            write=False)
        out = []
        for pid, sealed, updated in rows:
            name, birth, mrn = _idkey.unseal(key, pid, sealed)
            out.append({"patient_id": pid, "name": name, "birth_date": birth.isoformat() if birth else None,
                        "hospital_number": mrn, "updated_at": aware(updated).isoformat() if updated else None})
        return out

    def identity_rows_for_import(self, items: Iterable[dict]) -> list[IdentityRow]:
        """Database rows, sealed with this study's identity key, for identities an import
        brings (admin only): the plain form of :meth:`identities_for_export`, or rows
        already sealed with this study's key. The caller adds them in its transaction.

        Raises
        ------
        StoreError
            Not an admin; identity locked; or rows sealed with another study's key.
        """
        self._require("import identifying fields", "import")
        key = self._identity_key("import identifying fields", create=True)
        kid = _idkey.key_id(key)
        out = []
        for d in items:
            pid = d["patient_id"]
            updated = _dt.datetime.fromisoformat(d["updated_at"]) if d.get("updated_at") else utcnow()
            if "sealed" in d:
                if d.get("key_id") != kid:
                    raise StoreError(f"the identity of patient {pid} is sealed with another study's identity "
                                     f"key; export it again as plain identified fields, or give this study "
                                     f"that key; nothing was imported")
                _idkey.unseal(key, pid, d["sealed"])  # refuses an altered one
                out.append(IdentityRow(patient_id=pid, sealed=d["sealed"], key_id=kid, updated_at=updated))
                continue
            birth = d.get("birth_date")
            try:
                birth = _dt.date.fromisoformat(birth) if birth else None
            except (TypeError, ValueError):
                raise StoreError(f"the identity of patient {pid} has a birth date {birth!r} that is not a "
                                 f"date; nothing was imported") from None
            row = _sealed_row(key, pid, Identity(d.get("name"), birth, d.get("hospital_number")))
            row.updated_at = updated
            out.append(row)
        return out

    # ------------------------------------------------------------------ visits -------
    def add_visit(self, patient: Patient | str, kind: str, date: _dt.date | str | None = None,
                  *, notes: str | None = None) -> Visit:
        """A new visit (``kind``: pre-op, post-op or follow-up; ``date`` default today)."""
        op = self._require("add visits", "create")
        if kind not in VISIT_KINDS:
            raise InputError(f"visit kind {kind!r} is not one of {', '.join(VISIT_KINDS)}")
        if date is None:
            date = _dt.date.today()
        elif isinstance(date, str):
            try:
                date = _dt.date.fromisoformat(date)
            except ValueError:
                raise InputError(f"visit date {date!r} is not a date like 2026-03-31") from None

        def fn(s):
            p = self._get(s, PatientRow, patient, "patient")
            if p.trashed_at is not None:
                raise StoreError(f"patient {p.study_id} is in the trash; restore it first")
            row = VisitRow(id=_new_id(), patient_id=p.id, kind=kind, date=date, notes=notes,
                           created_at=utcnow(), created_by=op.id)
            s.add(row)
            self._audit(s, "create", "visit", row.id, patient=p.id, kind=kind)
            return self._visit(row)
        return self._tx(fn)

    def visit(self, visit_id: str) -> Visit:
        self._require("look up visits")
        return self._tx(lambda s: self._visit(self._get(s, VisitRow, visit_id, "visit")), write=False)

    def visits(self, patient: Patient | str, *, include_trashed: bool = False) -> list[Visit]:
        """A patient's visits, oldest first."""
        self._require("list visits")

        def fn(s):
            q = select(VisitRow).where(VisitRow.patient_id == _id_of(patient)).order_by(VisitRow.date, VisitRow.created_at)
            if not include_trashed:
                q = q.where(VisitRow.trashed_at.is_(None))
            return [self._visit(r) for r in s.scalars(q)]
        return self._tx(fn, write=False)

    # ------------------------------------------------------------------ calibrations -
    def add_calibration(self, calibration, *, label: str | None = None) -> Calibration:
        """Archive a stereo calibration (a ``StereoCalibration`` or the path of its JSON).
        The same file added twice gives the same record."""
        from bctscan.calib._format import StereoCalibration

        op = self._require("add calibrations", "create")
        if isinstance(calibration, StereoCalibration):
            cal, data = calibration, json.dumps(calibration.to_dict(), indent=2).encode()
        else:
            path = Path(calibration)
            cal = StereoCalibration.load(path)
            data = path.read_bytes()
        sha = sha256_bytes(data)
        existing = self._tx(lambda s: s.scalar(select(CalibrationRow).where(CalibrationRow.sha256 == sha)), write=False)
        if existing is not None:
            return self._calibration(existing)
        with self.archive.put("calibration") as put:
            put.is_referenced = self._is_referenced
            try:
                write_synced(put.stage / "cal" / "calibration.json", data)
            except OSError as exc:
                raise os_error(exc, "the calibration", self.archive.root) from None
            put.place(put.stage / "cal", "calibrations", sha)

            def fn(s):
                row = s.scalar(select(CalibrationRow).where(CalibrationRow.sha256 == sha))
                if row is None:
                    row = CalibrationRow(id=_new_id(), sha256=sha, calib_id=cal.id, rms_px=float(cal.rms_px),
                                         label=label, created_at=utcnow(), created_by=op.id)
                    s.add(row)
                    self._audit(s, "create", "calibration", row.id, sha256=sha)
                return self._calibration(row)
            rec = self._tx(fn, retry_integrity=True)
            put.done()
        return rec

    def calibrations(self, *, include_trashed: bool = False) -> list[Calibration]:
        self._require("list calibrations")

        def fn(s):
            q = select(CalibrationRow).order_by(CalibrationRow.created_at)
            if not include_trashed:
                q = q.where(CalibrationRow.trashed_at.is_(None))
            return [self._calibration(r) for r in s.scalars(q)]
        return self._tx(fn, write=False)

    def load_calibration(self, calibration: Calibration | str):
        """The ``StereoCalibration``, read after checking its checksum."""
        from bctscan.calib._format import StereoCalibration

        self._require("read calibrations")
        row = self._tx(lambda s: self._get(s, CalibrationRow, calibration, "calibration"), write=False)
        rec = self._calibration(row)
        data = self._read_verified(rec.path, rec.sha256, f"calibration {rec.id}")
        return StereoCalibration.from_dict(json.loads(data), source=f"calibration {rec.id}")

    # ------------------------------------------------------------------ captures -----
    def add_capture(self, visit: Visit | str, shot=None, profile=None, *, folder=None,
                    qa: dict | None = None, calibration: Calibration | str | None = None,
                    extra_files: dict[str, bytes] | None = None, meta: dict | None = None) -> Capture:
        """Archive a capture and record it; returns only once files and row are both safe.

        Give either ``shot`` (a ``StereoShot``) with its ``profile`` (``RigProfile``), or
        ``folder`` (an existing capture folder, copied and checked). ``qa``: QA flags
        (JSON-able dict); ``calibration``: the calibration in force.

        Raises
        ------
        StoreError
            Disk full, damaged source folder, unknown/trashed visit, duplicate capture.
        """
        op = self._require("add captures", "create")
        if (shot is None) == (folder is None):
            raise InputError("add_capture needs either shot= (with profile=) or folder=, not both")
        qa = jsonable(qa or {})

        def check(s):
            v = self._get(s, VisitRow, visit, "visit")
            p = s.get(PatientRow, v.patient_id)
            if v.trashed_at is not None or p.trashed_at is not None:
                raise StoreError(f"visit {v.id} (or its patient) is in the trash; restore it first")
            cal_id = self._get(s, CalibrationRow, calibration, "calibration").id if calibration is not None else None
            return v.id, cal_id
        visit_id, cal_id = self._tx(check, write=False)

        with self.archive.put("capture") as put:
            put.is_referenced = self._is_referenced
            stage = put.stage / "capture"
            try:
                if shot is not None:
                    if profile is None:
                        raise InputError("add_capture(shot=...) needs the rig profile= in force")
                    write_capture(stage, shot, profile, extra_files=extra_files, meta=meta)
                else:
                    self._copy_capture_folder(Path(folder), stage)
            except OSError as exc:
                raise os_error(exc, "the capture", self.archive.root) from None
            cf = CaptureFolder(stage)
            problems = cf.verify()
            if problems:
                raise StoreError(f"capture did not reach the archive intact ({problems[0]}); nothing was saved")
            files = self._listed_files(cf)
            sha = files[CAPTURE_META][1]
            sizes = {rel: (stage / rel).stat().st_size for rel in files}
            dup = self._tx(lambda s: s.scalar(select(CaptureRow.id).where(CaptureRow.sha256 == sha)), write=False)
            if dup is not None:
                raise StoreError(f"this capture is already in the study as capture {dup} "
                                 f"(restore it from the trash if it was deleted)")
            stamps = [e.get("timestamp") for e in cf.frames.values() if e.get("timestamp")]
            captured_at = _dt.datetime.fromtimestamp(min(stamps), _dt.timezone.utc) if stamps else None
            try:
                rig_name = json.loads((stage / RIG_PROFILE).read_text()).get("name")
            except (OSError, ValueError):
                rig_name = None
            put.place(stage, "captures", sha, synced=shot is not None)

            def fn(s):
                dup = s.scalar(select(CaptureRow.id).where(CaptureRow.sha256 == sha))
                if dup is not None:
                    raise StoreError(f"this capture is already in the study as capture {dup}")
                row = CaptureRow(id=_new_id(), visit_id=visit_id, sha256=sha, calibration_id=cal_id,
                                 operator_id=op.id, captured_at=captured_at, skew_s=cf.skew_s,
                                 rig_name=rig_name, qa=qa, created_at=utcnow())
                s.add(row)
                s.flush()
                for rel, (role, digest) in files.items():
                    s.add(CaptureFileRow(capture_id=row.id, relpath=rel, role=role, sha256=digest, size=sizes[rel]))
                self._audit(s, "create", "capture", row.id, visit=visit_id, sha256=sha)
                s.flush()
                return self._capture(s, row)
            rec = self._tx(fn)
            put.done()
        return rec

    @staticmethod
    def _listed_files(cf: CaptureFolder) -> dict[str, tuple[str | None, str]]:
        """``{relpath: (role, sha256)}`` of every file the capture lists, plus capture.json."""
        out: dict[str, tuple[str | None, str]] = {}
        for role, e in cf.frames.items():
            out[e["file"]] = (role, e["sha256"])
        out[RIG_PROFILE] = ("rig", cf.meta["rig_profile"]["sha256"])
        for rel, digest in cf.meta.get("extra_files", {}).items():
            out[rel] = (None, digest)
        out[CAPTURE_META] = ("meta", sha256_file(cf.path / CAPTURE_META))
        return out

    def _copy_capture_folder(self, src: Path, dest: Path) -> None:
        try:
            cf = CaptureFolder(src)
        except InputError as exc:
            raise StoreError(str(exc)) from None
        problems = cf.verify()
        if problems:
            raise StoreError(f"capture folder {src} is damaged ({problems[0]}); it was not added")
        for rel, (_role, digest) in self._listed_files(cf).items():
            rel_path = Path(rel)
            if rel_path.is_absolute() or ".." in rel_path.parts:
                raise StoreError(f"capture folder {src} lists a file outside itself ({rel}); it was not added")
            data = (src / rel_path).read_bytes()
            if sha256_bytes(data) != digest:
                raise StoreError(f"{src / rel_path} changed while it was being copied; add it again")
            write_synced(dest / rel_path, data)

    def capture(self, capture_id: str) -> Capture:
        self._require("look up captures")
        return self._tx(lambda s: self._capture(s, self._get(s, CaptureRow, capture_id, "capture")), write=False)

    def captures(self, visit: Visit | str, *, include_trashed: bool = False) -> list[Capture]:
        """A visit's captures, oldest first."""
        self._require("list captures")

        def fn(s):
            q = select(CaptureRow).where(CaptureRow.visit_id == _id_of(visit)).order_by(CaptureRow.created_at)
            if not include_trashed:
                q = q.where(CaptureRow.trashed_at.is_(None))
            return [self._capture(s, r) for r in s.scalars(q)]
        return self._tx(fn, write=False)

    def capture_folder(self, capture: Capture | str) -> CaptureFolder:
        """The capture's read-only folder, after checking every file's checksum (raises
        StoreError if anything is missing or altered). Recorded as a 'view'."""
        self._require("open captures")
        rec = capture if isinstance(capture, Capture) else self.capture(capture)
        for rel, digest in rec.files.items():
            p = rec.path / rel
            if not p.is_file():
                raise StoreError(f"capture {rec.id}: {p} is missing; run 'bctscan store verify'")
            if sha256_file(p) != digest:
                raise StoreError(f"capture {rec.id}: {p} was altered (checksum mismatch); "
                                 f"run 'bctscan store verify'")
        self._tx(lambda s: self._audit(s, "view", "capture", rec.id))
        return CaptureFolder(rec.path)

    def read_capture_file(self, capture: Capture | str, name: str) -> bytes:
        """Bytes of one capture file (``"left"``, ``"right"``, ``"side"``, or a relative
        path), checked against its checksum."""
        self._require("open captures")
        rec = capture if isinstance(capture, Capture) else self.capture(capture)
        rel = next((r for r in rec.files if Path(r).stem == name and "/" not in r), name)
        if rel not in rec.files:
            raise StoreError(f"capture {rec.id} has no file {name!r}")
        data = self._read_verified(rec.path / rel, rec.files[rel], f"capture {rec.id}")
        self._tx(lambda s: self._audit(s, "view", "capture", rec.id, file=rel))
        return data

    @staticmethod
    def _read_verified(path: Path, digest: str, what: str) -> bytes:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise StoreError(f"{what}: {path} is missing; run 'bctscan store verify'") from None
        if sha256_bytes(data) != digest:
            raise StoreError(f"{what}: {path} was altered (checksum mismatch); run 'bctscan store verify'")
        return data

    # ------------------------------------------------------------------ results ------
    def result_key(self, capture: Capture | str, params: Any, code_version: str | None = None,
                   calibration: Calibration | str | None = None) -> str:
        """The key a result is stored under (:func:`bctscan.store.result_key`): SHA-256 of
        (capture and calibration checksums, params as canonical JSON, code version). Same
        inputs -> same key, here and in batch reprocessing."""
        from bctscan import __version__

        self._require("compute result keys")

        def fn(s):
            c = self._get(s, CaptureRow, capture, "capture")
            cal = self._get(s, CalibrationRow, calibration, "calibration").sha256 if calibration is not None else None
            return c.sha256, cal
        cap_sha, cal_sha = self._tx(fn, write=False)
        return self._key(cap_sha, cal_sha, params, code_version or __version__)

    @staticmethod
    def _key(cap_sha: str, cal_sha: str | None, params: Any, code_version: str) -> str:
        return _result_key(cap_sha, cal_sha, params, code_version)

    def find_reconstruction(self, key: str) -> StoredReconstruction | None:
        """The stored result with this key (see :meth:`result_key`), or None."""
        self._require("look up reconstructions")
        row = self._tx(lambda s: s.scalar(select(ReconstructionRow).where(ReconstructionRow.key == key)), write=False)
        return self._recon(row) if row else None

    def add_reconstruction(self, capture: Capture | str, mesh_ply: bytes, *, params: Any,
                           metrics: dict | None = None, qa: dict | None = None, timings: dict | None = None,
                           code_version: str | None = None,
                           calibration: Calibration | str | None = None) -> StoredReconstruction:
        """Store a result (mesh PLY bytes + metrics + params) under its key.

        Reprocessing with other params or another code version gives a new key and a new
        record beside the old one. Storing the same key again returns the existing record
        when the mesh is identical and refuses (StoreError) when it differs: history is
        never overwritten.
        """
        from bctscan import __version__

        op = self._require("add reconstructions", "create")
        code_version = code_version or __version__
        if not isinstance(mesh_ply, (bytes, bytearray)) or not mesh_ply:
            raise InputError("mesh_ply must be the (non-empty) bytes of a PLY file")
        mesh_ply = bytes(mesh_ply)
        params_j, metrics_j, qa_j = jsonable(params), jsonable(metrics or {}), jsonable(qa or {})
        timings_j = jsonable(timings) if timings is not None else None

        def inputs(s):
            c = self._get(s, CaptureRow, capture, "capture")
            cal = self._get(s, CalibrationRow, calibration, "calibration") if calibration is not None else None
            return c.id, c.sha256, (cal.id if cal else None), (cal.sha256 if cal else None)
        cap_id, cap_sha, cal_id, cal_sha = self._tx(inputs, write=False)
        key = self._key(cap_sha, cal_sha, params_j, code_version)
        mesh_sha = sha256_bytes(mesh_ply)
        existing = self.find_reconstruction(key)
        if existing is not None:
            if existing.mesh_sha256 == mesh_sha:
                return existing
            raise StoreError(f"a result for these inputs, params and code version already exists "
                             f"(reconstruction {existing.id}) with a different mesh; results are never "
                             f"overwritten: change the params or code version")
        doc = {"kind": "bctscan-reconstruction", "key": key,
               "inputs": {"capture_sha256": cap_sha, "calibration_sha256": cal_sha},
               "params": params_j, "code_version": code_version,
               "mesh": {"file": "mesh.ply", "sha256": mesh_sha, "bytes": len(mesh_ply)},
               "metrics": metrics_j, "qa": qa_j, "timings": timings_j,
               "created": utcnow().isoformat()}
        result_json = json.dumps(doc, indent=2, sort_keys=True).encode()
        with self.archive.put("reconstruction") as put:
            put.is_referenced = self._is_referenced
            try:
                write_synced(put.stage / "result" / "mesh.ply", mesh_ply)
                write_synced(put.stage / "result" / "result.json", result_json)
            except OSError as exc:
                raise os_error(exc, "the reconstruction", self.archive.root) from None
            put.place(put.stage / "result", "results", key)

            def fn(s):
                row = ReconstructionRow(id=_new_id(), capture_id=cap_id, calibration_id=cal_id, key=key,
                                        params=params_j, code_version=code_version, mesh_sha256=mesh_sha,
                                        mesh_size=len(mesh_ply), result_sha256=sha256_bytes(result_json),
                                        metrics=metrics_j, qa=qa_j, timings=timings_j,
                                        created_at=utcnow(), created_by=op.id)
                s.add(row)
                self._audit(s, "create", "reconstruction", row.id, capture=cap_id, key=key)
                return self._recon(row)
            rec = self._tx(fn)
            put.done()
        return rec

    def save_scan(self, visit: Visit | str, folder: str | os.PathLike, mesh_ply: bytes, *, params: Any,
                  calibration=None, capture_qa: dict | None = None, metrics: dict | None = None,
                  qa: dict | None = None, timings: dict | None = None,
                  code_version: str | None = None) -> SavedScan:
        """Accept a scan: archive its calibration, its capture folder and the accepted
        reconstruction, as one operation that can simply be repeated.

        Each part that is already stored is reused, so after a failure (a full disk while
        writing the mesh, say) calling it again with the same arguments completes what is
        missing and returns the same records; a scan saved twice is stored once.

        Parameters
        ----------
        visit : Visit or str
            The visit the capture belongs to.
        folder : path
            The capture folder (``capture.json``, images, ``rig.json``); copied and checked.
        mesh_ply : bytes
            The accepted surface as PLY bytes.
        params : dict or pydantic model
            StoredReconstruction parameters (part of the result key).
        calibration : Calibration, StereoCalibration or path, optional
            The calibration in force (a stored record, a calibration, or its JSON file).
        capture_qa : dict, optional
            QA flags of the capture.
        metrics, qa, timings : dict, optional
            The reconstruction's metrics, QA flags and stage timings (seconds).
        code_version : str, optional
            Default: this bctscan's version.

        Returns
        -------
        SavedScan

        Raises
        ------
        StoreError
            Disk full (nothing already stored is touched; save again), damaged capture
            folder, a capture already saved for another visit or in the trash.
        """
        self._require("save scans", "create")
        visit_id = _id_of(visit)
        cal = None
        if calibration is not None:
            cal = calibration if isinstance(calibration, Calibration) else self.add_calibration(calibration)
        src = Path(folder)
        cap = self._capture_in_visit(src, visit_id)
        if cap is None:
            try:
                cap = self.add_capture(visit_id, folder=src, qa=capture_qa, calibration=cal)
            except StoreError:
                cap = self._capture_in_visit(src, visit_id)  # saved meanwhile by another Accept
                if cap is None:
                    raise
        rec = self.add_reconstruction(cap, mesh_ply, params=params, metrics=metrics, qa=qa,
                                      timings=timings, code_version=code_version, calibration=cal)
        return SavedScan(cap, cal, rec)

    def accept_result(self, visit: Visit | str, folder: str | os.PathLike, mesh_ply: bytes, result: Any, *,
                      calibration=None, capture_qa: dict | None = None,
                      metrics: dict | None = None) -> SavedScan:
        """The nurse's Accept: store a capture and its reconstruction as one repeatable operation.

        :meth:`save_scan` with the params, QA flags and stage timings taken from the
        reconstruction itself, so every caller stores the same fields the same way.

        Parameters
        ----------
        visit : Visit or str
        folder : path
            The capture folder.
        mesh_ply : bytes
            The accepted surface as PLY bytes (:func:`bctscan.recon.ply_bytes`).
        result : bctscan.recon.StoredReconstruction
            Read for ``params``, ``timings``, ``qa``, and ``vertices``/``faces`` (counted when
            ``metrics`` is not given).
        calibration : Calibration, StereoCalibration or path, optional
        capture_qa : dict, optional
            The capture checks (:meth:`bctscan.recon.CaptureQA.as_dict`).
        metrics : dict, optional
            Default: ``{"points": V, "triangles": F}``. NaN values are stored as null.

        Returns
        -------
        SavedScan
            Accepting the same scan again (after a full disk, say) completes what is missing
            and returns the same records.
        """
        params = getattr(result, "params", None)
        if metrics is None:
            metrics = {"points": int(len(result.vertices)), "triangles": int(len(result.faces))}
        return self.save_scan(visit, Path(folder), mesh_ply, params=params if params is not None else {},
                              calibration=calibration or None, capture_qa=capture_qa, metrics=metrics,
                              timings=dict(getattr(result, "timings", {}) or {}),
                              qa=dict(getattr(result, "qa", {}) or {}))

    def previous_surface(self, patient: Patient | str, visit: Visit | str) -> tuple[Visit, StoredReconstruction] | None:
        """The newest accepted surface from a visit of ``patient`` before ``visit``.

        Earlier means an earlier (date, creation time); among its captures the newest one with
        a result, and of that the newest result.

        Parameters
        ----------
        patient : Patient or str
        visit : Visit or str
            The current visit (itself never counts).

        Returns
        -------
        (Visit, StoredReconstruction) or None
            The earlier visit and its stored result (:meth:`mesh_bytes` reads the mesh); None
            when no earlier visit has one.
        """
        visits = self.visits(patient)
        current = visit if isinstance(visit, Visit) else next((v for v in visits if v.id == _id_of(visit)), None)
        if current is None:
            current = self.visit(_id_of(visit))
        earlier = [v for v in visits
                   if v.id != current.id and (v.date, v.created_at) <= (current.date, current.created_at)]
        for v in sorted(earlier, key=lambda v: (v.date, v.created_at), reverse=True):
            for c in reversed(self.captures(v)):
                recons = self.reconstructions(c)
                if recons:
                    return v, recons[-1]
        return None

    def _capture_in_visit(self, folder: Path, visit_id: str) -> Capture | None:
        """The stored capture with the same ``capture.json`` as ``folder``, if it belongs
        to ``visit_id`` (StoreError if it belongs elsewhere or is in the trash), else None."""
        try:
            sha = sha256_file(folder / CAPTURE_META)
        except OSError:
            return None  # add_capture says what is wrong with the folder

        def fn(s):
            row = s.scalar(select(CaptureRow).where(CaptureRow.sha256 == sha))
            if row is None:
                return None
            if row.visit_id != visit_id:
                raise StoreError(f"this capture is already in the study as capture {row.id} of "
                                 f"another visit; it was not saved again")
            if row.trashed_at is not None:
                raise StoreError(f"this capture is in the trash as capture {row.id}; restore it "
                                 f"instead of saving it again")
            return self._capture(s, row)
        return self._tx(fn, write=False)

    def reconstruction(self, recon_id: str) -> StoredReconstruction:
        self._require("look up reconstructions")
        return self._recon(self._tx(lambda s: self._get(s, ReconstructionRow, recon_id, "reconstruction"), write=False))

    def reconstructions(self, capture: Capture | str, *, include_trashed: bool = False) -> list[StoredReconstruction]:
        """A capture's results, oldest first."""
        self._require("list reconstructions")

        def fn(s):
            q = (select(ReconstructionRow).where(ReconstructionRow.capture_id == _id_of(capture))
                 .order_by(ReconstructionRow.created_at))
            if not include_trashed:
                q = q.where(ReconstructionRow.trashed_at.is_(None))
            return [self._recon(r) for r in s.scalars(q)]
        return self._tx(fn, write=False)

    def mesh_bytes(self, recon: StoredReconstruction | str) -> bytes:
        """The PLY bytes, checked against their checksum. Recorded as a 'view'."""
        self._require("open reconstructions")
        rec = recon if isinstance(recon, StoredReconstruction) else self.reconstruction(recon)
        data = self._read_verified(rec.mesh_path, rec.mesh_sha256, f"reconstruction {rec.id}")
        self._tx(lambda s: self._audit(s, "view", "reconstruction", rec.id))
        return data

    # ------------------------------------------------------------------ trash --------
    _TRASHABLE = {Patient: (PatientRow, "patient"), Visit: (VisitRow, "visit"), Capture: (CaptureRow, "capture"),
                  StoredReconstruction: (ReconstructionRow, "reconstruction"), Calibration: (CalibrationRow, "calibration")}
    _BY_NAME = {name: model for model, name in _TRASHABLE.values()}

    def _resolve(self, item, kind: str | None):
        if kind is not None:
            if kind not in self._BY_NAME:
                raise InputError(f"cannot trash a {kind!r}; use one of {', '.join(self._BY_NAME)}")
            return self._BY_NAME[kind], kind
        if type(item) not in self._TRASHABLE:
            raise InputError(f"cannot trash {item!r}: give a Patient, Visit, Capture, StoredReconstruction or Calibration")
        return self._TRASHABLE[type(item)]

    def trash(self, item, *, kind: str | None = None) -> None:
        """Move a patient, visit, capture, reconstruction or calibration to the trash: it
        disappears from listings, its files stay, :meth:`restore` brings it back. Recorded
        as 'delete' in the audit log. ``item`` is a record, or an id with ``kind``."""
        self._set_trashed(item, kind, True)

    def restore(self, item, *, kind: str | None = None) -> None:
        """Take an item out of the trash (recorded as 'restore')."""
        self._set_trashed(item, kind, False)

    def _set_trashed(self, item, kind, trashed: bool) -> None:
        model, name = self._resolve(item, kind)
        verb = "delete" if trashed else "restore"
        op = self._require(f"{verb} {name}s", "trash-result" if name == "reconstruction" else "trash")

        def fn(s):
            row = self._get(s, model, item, name, for_update=True)
            if (row.trashed_at is not None) == trashed:
                return
            row.trashed_at = utcnow() if trashed else None
            row.trashed_by = op.id if trashed else None
            self._audit(s, verb, name, row.id)
        self._tx(fn)

    def trashed(self) -> list:
        """Everything in the trash (records of each kind)."""
        self._require("list the trash")

        def fn(s):
            out = [self._patient(r) for r in s.scalars(select(PatientRow).where(PatientRow.trashed_at.is_not(None)))]
            out += [self._visit(r) for r in s.scalars(select(VisitRow).where(VisitRow.trashed_at.is_not(None)))]
            out += [self._capture(s, r) for r in s.scalars(select(CaptureRow).where(CaptureRow.trashed_at.is_not(None)))]
            out += [self._recon(r) for r in
                    s.scalars(select(ReconstructionRow).where(ReconstructionRow.trashed_at.is_not(None)))]
            out += [self._calibration(r) for r in
                    s.scalars(select(CalibrationRow).where(CalibrationRow.trashed_at.is_not(None)))]
            return out
        return self._tx(fn, write=False)

    # ------------------------------------------------------------------ audit --------
    def audit(self, *, entity_id: str | None = None, limit: int = 200) -> list[AuditEvent]:
        """Newest audit events first (researcher/admin). Events imported with an export are
        history of another study: ``origin_study`` and ``imported_at`` say which and when."""
        self._require("read the audit log", "audit")

        def fn(s):
            q = select(AuditRow).order_by(AuditRow.at.desc()).limit(limit)
            if entity_id:
                q = q.where(AuditRow.entity_id == entity_id)
            return [AuditEvent(r.id, aware(r.at), r.username, r.action, r.entity_type, r.entity_id,
                               dict(r.detail or {}), r.origin_study, aware(r.imported_at))
                    for r in s.scalars(q)]
        return self._tx(fn, write=False)

    # ------------------------------------------------------------------ verify -------
    def verify(self, *, read_only: bool = False) -> VerifyReport:
        """Check the whole study: every archived file against the checksum in the database
        (missing, altered), every folder in the archive against the database (extra), the
        audit chain, and the database itself. Needs no login. Recorded in the audit log
        unless ``read_only`` (or the study was opened with :meth:`open_read_only`)."""
        rep = VerifyReport()
        archive = self.archive
        scanned = {kind: archive.items(kind) for kind in ("captures", "results", "calibrations")}
        in_flight = self._in_flight_targets()
        rep.debris = archive.debris()

        def rows(s):
            caps = {r.sha256: r.id for r in s.scalars(select(CaptureRow))}
            files: dict[str, list] = {}
            for f in s.scalars(select(CaptureFileRow)):
                files.setdefault(f.capture_id, []).append((f.relpath, f.sha256))
            recs = [(r.id, r.key, r.mesh_sha256, r.result_sha256) for r in s.scalars(select(ReconstructionRow))]
            cals = [(r.id, r.sha256) for r in s.scalars(select(CalibrationRow))]
            return caps, files, recs, cals
        caps, files, recs, cals = self._tx(rows, write=False)
        rep.problems += self._db_check()
        from bctscan.store._audit import chain_problems

        chain, rep.audit_head, rep.audit_rows = self._tx(chain_problems, write=False)
        rep.problems += chain

        def check_file(p: Path, digest: str, owner: str) -> None:
            rep.files_checked += 1
            if not p.is_file():
                rep.problems.append(f"{owner}: {p} is missing")
            elif sha256_file(p) != digest:
                rep.problems.append(f"{owner}: {p} is altered (checksum mismatch)")

        def check_extra(folder: Path, expected: set[str], owner: str) -> None:
            if folder.is_dir():
                for p in sorted(folder.rglob("*")):
                    if p.is_file() and p.relative_to(folder).as_posix() not in expected:
                        rep.problems.append(f"{owner}: {p} is an extra file the study does not list")

        for sha, cid in caps.items():
            rep.captures += 1
            folder = archive.path("captures", sha)
            listed = files.get(cid, [])
            if not folder.is_dir():
                rep.problems.append(f"capture {cid}: folder {folder} is missing")
                continue
            for rel, digest in listed:
                check_file(folder / rel, digest, f"capture {cid}")
            if not any(rel == CAPTURE_META for rel, _ in listed):
                rep.problems.append(f"capture {cid}: the database lists no {CAPTURE_META}")
            check_extra(folder, {rel for rel, _ in listed}, f"capture {cid}")
        for rid, key, mesh_sha, res_sha in recs:
            rep.reconstructions += 1
            folder = archive.path("results", key)
            check_file(folder / "mesh.ply", mesh_sha, f"reconstruction {rid}")
            check_file(folder / "result.json", res_sha, f"reconstruction {rid}")
            check_extra(folder, {"mesh.ply", "result.json"}, f"reconstruction {rid}")
        for cid, sha in cals:
            rep.calibrations += 1
            folder = archive.path("calibrations", sha)
            check_file(folder / "calibration.json", sha, f"calibration {cid}")
            check_extra(folder, {"calibration.json"}, f"calibration {cid}")
        from bctscan.store._archive import KINDS, LOST, PENDING, STAGING

        if archive.root.is_dir():
            for p in sorted(archive.root.iterdir()):
                if p.name not in (*KINDS, LOST, PENDING, STAGING):
                    rep.problems.append(f"{p} is extra: the archive holds nothing of that name")
        known = {"captures": set(caps), "results": {k for _, k, _, _ in recs},
                 "calibrations": {s for _, s in cals}}
        for kind, entries in scanned.items():
            for name, path in entries:
                if name in known[kind] or (kind, name) in in_flight:
                    continue
                if path.exists():
                    rep.problems.append(f"{path} is extra: the study database does not know it")
        if not (read_only or getattr(self, "_read_only", False)):
            self._tx(lambda s: self._audit(s, "verify", "study", self.uuid, ok=rep.ok, problems=len(rep.problems)))
        return rep

    @classmethod
    def open_read_only(cls, location: str | os.PathLike | None = None, *,
                       archive: str | os.PathLike | None = None) -> "Study":
        """Open a study only to :meth:`verify` it: nothing is written (no migration, no
        recovery, no audit row, no lock or journal file), so it works on a read-only copy.
        Any change raises StoreError. The schema must be this bctscan's newest."""
        from bctscan.store._backup import open_read_only

        return open_read_only(cls, location, archive)

    def backup(self, dest: str | os.PathLike):
        """Write a consistent copy of this SQLite study (database snapshot + every archive
        file it lists, each checksum re-checked, fsynced) as the new study folder ``dest``,
        safe while other processes write. Recorded in the audit log. Returns a
        ``BackupSummary``. PostgreSQL: use ``pg_dump`` (see ``docs/store.md``)."""
        from bctscan.store._backup import backup_study

        return backup_study(self, Path(dest))

    def purge_patient(self, patient: Patient | str, *, reason: str):
        """Consent withdrawn: delete the patient, identity, visits, captures, results and
        their archive folders for good (admin only; unlike :meth:`trash`, not reversible),
        leaving an anonymous tombstone and a redacted, still verifiable audit log. Returns
        a ``PurgeSummary``. See :mod:`bctscan.store._purge`."""
        from bctscan.store._purge import purge_patient

        return purge_patient(self, patient, reason=reason)

    def _in_flight_targets(self) -> set[tuple[str, str]]:
        from bctscan.store._archive import PENDING, _try_lock

        out = set()
        for lock_path in (self.archive.root / PENDING).glob("*.lock"):
            try:
                fd = os.open(lock_path, os.O_RDONLY if getattr(self, "_read_only", False) else os.O_RDWR)
            except OSError:  # gone meanwhile, or unreadable (a read-only copy): not a live save
                continue
            try:
                if _try_lock(fd):
                    continue  # nobody holds it: settled by the next open()
            finally:
                os.close(fd)
            try:
                doc = json.loads(lock_path.with_suffix(".json").read_text())
                out |= {(t["kind"], t["name"]) for t in doc.get("targets", [])}
            except (OSError, ValueError, KeyError, TypeError):
                pass
        return out

    def _db_check(self) -> list[str]:
        if self._engine.dialect.name != "sqlite":
            return []
        with self._engine.connect() as conn:
            res = [r[0] for r in conn.execute(text("PRAGMA integrity_check"))]
            fks = list(conn.execute(text("PRAGMA foreign_key_check")))
            conn.rollback()
        out = [] if res == ["ok"] else [f"database {self._display}: {r}" for r in res]
        out += [f"database {self._display}: row {r[1]} of {r[0]} refers to a missing {r[2]}" for r in fks]
        return out

    # ------------------------------------------------------------------ export -------
    def export(self, dest: str | os.PathLike, *, patients: Iterable[Patient | str] | None = None,
               identified: bool = False, include_trashed: bool = False, include_notes: bool = False):
        """Write a zip of some patients (default: all) with a manifest and checksums.

        De-identified by default (DICOM PS3.15 Annex E, Basic profile with modified dates:
        no identity, no notes unless ``include_notes``, dates shifted per patient, serials
        and operators pseudonymised, image metadata removed). ``identified=True`` writes
        everything as stored and needs an admin. See :mod:`bctscan.store._deid`."""
        from bctscan.store._export import export_study

        return export_study(self, Path(dest), patients=patients, identified=identified,
                            include_trashed=include_trashed, include_notes=include_notes)

    def import_zip(self, src: str | os.PathLike):
        """Import an export made by :meth:`export`, keeping its IDs, and verify it (admin)."""
        from bctscan.store._export import import_study

        return import_study(self, Path(src))
