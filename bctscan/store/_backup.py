"""Consistent online backups of a SQLite study, and opening a study read-only.

:func:`backup_study` copies the database with SQLite's online backup API (one read
transaction: a consistent snapshot even while other processes write, the WAL included),
then copies exactly the archive files that snapshot lists, each re-checked against its
SHA-256 while it is copied, fsynced, and made read-only. Everything is written under a
hidden ``.NAME.partial-*`` folder that is renamed to ``NAME`` only when complete, so a
backup folder either holds a whole study or does not exist. The result is a study folder:
``Study.open(dest)`` and ``bctscan store verify --store DEST`` accept it.

PostgreSQL studies are backed up with ``pg_dump``/``pg_restore`` plus a copy of the archive
folder (see ``docs/store.md``).

:func:`open_read_only` opens a study for :meth:`Study.verify` without writing anything: no
migration, no recovery, no audit row, no lock, journal or shared-memory file (SQLite's
``immutable`` mode when no write-ahead log is present, ``mode=ro`` otherwise; a read-only
PostgreSQL session).
"""

from __future__ import annotations

import hashlib
import os
import sqlite3
import stat
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from sqlalchemy import create_engine, event, inspect, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from bctscan.errors import StoreError
from bctscan.rig._capture_folder import _fsync_dir
from bctscan.store._archive import fsync_tree, os_error

if TYPE_CHECKING:
    from bctscan.store._base import StudyBase

CHUNK = 1 << 20


@dataclass(frozen=True)
class BackupSummary:
    """What :func:`backup_study` wrote."""

    path: Path  #: the backup study folder
    files: int  #: archive files copied (each checked)
    bytes: int  #: their total size, bytes
    captures: int
    reconstructions: int
    calibrations: int


def _copy_checked(src: Path, dest: Path, digest: str) -> int:
    """Copy ``src`` to a new ``dest``, checking SHA-256 on the way; fsync; read-only."""
    h = hashlib.sha256()
    n = 0
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        fin = open(src, "rb")  # noqa: SIM115  closed by the with below; only open() may be missing
    except FileNotFoundError:
        raise StoreError(f"cannot back up: {src} is missing; run 'bctscan store verify'") from None
    with fin, open(dest, "xb") as fout:
        for chunk in iter(lambda: fin.read(CHUNK), b""):
            h.update(chunk)
            fout.write(chunk)
            n += len(chunk)
        fout.flush()
        os.fsync(fout.fileno())
    if h.hexdigest() != digest:
        raise StoreError(
            f"cannot back up: {src} is altered (checksum mismatch); run 'bctscan store verify'"
        )
    dest.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    return n


def backup_study(study: StudyBase, dest: Path) -> BackupSummary:
    """Write a consistent copy of ``study`` (database + archive) as the new folder ``dest``.

    Parameters
    ----------
    study : Study
        An open SQLite study.
    dest : Path
        The backup folder; it must not exist or be empty.

    Returns
    -------
    BackupSummary
        The folder written and what it holds.

    Raises
    ------
    StoreError
        PostgreSQL study, ``dest`` exists and is not empty, an archive file is missing or
        altered, a full disk.
    """
    from bctscan.store._common import ARCHIVE_DIR, DB_FILE

    if study._engine.dialect.name != "sqlite":
        raise StoreError(
            f"study {study.location} is on PostgreSQL: back it up with pg_dump -Fc and a copy "
            f"of the archive folder {study.archive.root} (see docs/store.md)"
        )
    dest = Path(dest)
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise StoreError(f"backup folder {dest} already exists and is not empty; give a new folder")
    src_name = make_url(study.url).database
    if not src_name:
        raise StoreError(f"study {study.location} has no database file to back up")
    src_db = Path(src_name)
    tmp = dest.parent / f".{dest.name}.partial-{uuid.uuid4().hex[:8]}"
    try:
        tmp.mkdir(parents=True)
        tmp.chmod(0o700)
        dst = sqlite3.connect(tmp / DB_FILE)
        try:
            src = sqlite3.connect(src_db, timeout=30.0)
            try:
                src.backup(dst)  # all pages in one step: one consistent snapshot
            finally:
                src.close()
            bad = [r[0] for r in dst.execute("PRAGMA integrity_check")]
            if bad != ["ok"]:
                raise StoreError(
                    f"cannot back up {study.location}: the database is damaged ({bad[0]}); "
                    f"run 'bctscan store verify'"
                )
            caps = dst.execute(
                "SELECT c.sha256, f.relpath, f.sha256 FROM capture c "
                "JOIN capture_file f ON f.capture_id = c.id"
            ).fetchall()
            n_caps = dst.execute("SELECT COUNT(*) FROM capture").fetchone()[0]
            recs = dst.execute(
                "SELECT key, mesh_sha256, result_sha256 FROM reconstruction"
            ).fetchall()
            cals = dst.execute("SELECT sha256 FROM calibration").fetchall()
        finally:
            dst.close()
        os.chmod(tmp / DB_FILE, 0o600)
        with open(tmp / DB_FILE, "rb") as fh:
            os.fsync(fh.fileno())
        arch, out = study.archive, tmp / ARCHIVE_DIR
        from bctscan.store._archive import Archive

        copy = Archive(out)
        copy.ensure()
        jobs = [
            (arch.path("captures", sha) / rel, copy.path("captures", sha) / rel, digest)
            for sha, rel, digest in caps
        ]
        for key, mesh, res in recs:
            jobs.append(
                (
                    arch.path("results", key) / "mesh.ply",
                    copy.path("results", key) / "mesh.ply",
                    mesh,
                )
            )
            jobs.append(
                (
                    arch.path("results", key) / "result.json",
                    copy.path("results", key) / "result.json",
                    res,
                )
            )
        for (sha,) in cals:
            jobs.append(
                (
                    arch.path("calibrations", sha) / "calibration.json",
                    copy.path("calibrations", sha) / "calibration.json",
                    sha,
                )
            )
        total = sum(_copy_checked(s, d, digest) for s, d, digest in jobs)
        fsync_tree(tmp)
        if dest.exists():
            dest.rmdir()
        os.rename(tmp, dest)
        _fsync_dir(dest.parent)
    except OSError as exc:
        raise os_error(exc, "the backup", dest) from None
    finally:
        if tmp.exists():
            from bctscan.store._archive import _rmtree

            _rmtree(tmp)

    def audit(s: Session):
        study._audit(s, "backup", "study", study.uuid, folder=str(dest), files=len(jobs))

    study._tx(audit)
    return BackupSummary(dest, len(jobs), total, n_caps, len(recs), len(cals))


def _read_only_sqlite_engine(db: Path):
    wal = db.with_name(db.name + "-wal")
    mode = "mode=ro" if wal.exists() and wal.stat().st_size > 0 else "immutable=1"
    uri = f"file:{quote(str(db.resolve()))}?{mode}"

    def connect():
        con = sqlite3.connect(
            uri, uri=True, check_same_thread=False, isolation_level=None, timeout=30.0
        )
        con.execute("PRAGMA query_only = ON")
        return con

    engine = create_engine("sqlite://", creator=connect)

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN")

    return engine


def open_read_only(cls, location, archive=None):
    """A :class:`Study` that reads and never writes (see the module docstring).

    Parameters
    ----------
    cls : type
        The study class to instantiate (:class:`Study`).
    location : str, Path or None
        A study folder, its database file, or a database URL; None: the default location.
    archive : str or Path, optional
        The archive folder; default: the one beside the SQLite database (none for a
        PostgreSQL URL).

    Returns
    -------
    Study
        Opened read-only.

    Raises
    ------
    StoreError
        If there is no study database at ``location``.
    """
    from bctscan.store import _db
    from bctscan.store._archive import Archive
    from bctscan.store._common import ARCHIVE_DIR, DB_FILE, default_location
    from bctscan.store._models import StudyMeta

    loc = str(location) if location is not None else default_location()
    if "://" in loc and make_url(loc).get_backend_name() != "sqlite":
        url = loc
        engine = create_engine(url, connect_args={"options": "-c default_transaction_read_only=on"})
        root = Path(archive) if archive else None
    else:
        if "://" in loc:
            db = Path(make_url(loc).database)
        else:
            folder = Path(loc).expanduser()
            db = folder if folder.is_file() else folder / DB_FILE
        if not db.is_file():
            raise StoreError(f"no study database at {db}; check the path")
        url = f"sqlite:///{db.resolve()}"
        engine = _read_only_sqlite_engine(db)
        root = Path(archive) if archive else db.parent / ARCHIVE_DIR
    study = cls(url, root if root is not None else Path("."), None)
    study._engine.dispose()
    study._engine = engine
    study._read_only = True
    try:
        with engine.connect() as conn:
            has_version = inspect(conn).has_table("alembic_version")
            rev = (
                conn.execute(text("SELECT version_num FROM alembic_version")).scalar()
                if has_version
                else None
            )
            meta = (
                {r.key: r.value for r in conn.execute(select(StudyMeta.key, StudyMeta.value))}
                if rev
                else {}
            )
            conn.rollback()
    except StoreError:
        raise
    except Exception as exc:  # noqa: BLE001 - not a database, unreadable, refused
        study.close()
        raise StoreError(
            f"cannot read study database {study.location}: "
            f"{str(getattr(exc, 'orig', exc)).strip().splitlines()[0]}"
        ) from None
    if rev != _db.HEAD:
        study.close()
        if rev is None:
            raise StoreError(
                f"{study.location} has no schema version (alembic_version is missing); it is not "
                f"a complete study: restore it from a backup (see docs/store.md)"
            )
        raise StoreError(
            f"study {study.location} has schema {rev}, this bctscan reads {_db.HEAD}: a read-only "
            f"check cannot migrate it; verify it without --read-only (which migrates) or with "
            f"the bctscan that wrote it"
        )
    if root is None:
        if "archive" not in meta:
            study.close()
            raise StoreError(
                f"study {study.location} records no archive folder; give it with --archive DIR"
            )
        study._archive = Archive(meta["archive"])
    study.uuid = meta.get("study_uuid")
    return study
