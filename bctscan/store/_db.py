"""Engines, migrations and transactions that survive a second writer.

SQLite: WAL journal (readers never block the writer), ``synchronous=FULL`` (a committed row
survives a power cut), a 30 s busy timeout, foreign keys on, and every write transaction
opened with ``BEGIN IMMEDIATE`` so that two writers queue on the busy timeout instead of
failing with "database is locked" when a reader tries to upgrade its lock. Writes are
retried as a whole if the database still reports busy. PostgreSQL: rows to be updated are
locked with ``SELECT ... FOR UPDATE``; serialisation failures and deadlocks are retried.
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from sqlalchemy import create_engine, event, inspect, text
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError
from sqlalchemy.orm import Session

from bctscan.errors import StoreError

log = logging.getLogger(__name__)

#: The newest migration; ``tests/store/test_migrations.py`` checks it is Alembic's head.
HEAD = "0005"
MIGRATIONS = Path(__file__).resolve().parent / "migrations"
BUSY_TIMEOUT_S = 30.0
T = TypeVar("T")


def make_engine(url: str) -> Engine:
    """Create the engine for a study database, with the settings that make writes safe.

    For SQLite, every connection gets WAL journal mode, ``synchronous=FULL``, foreign keys
    and a 30 s busy timeout, and write transactions open with ``BEGIN IMMEDIATE``; other
    back ends get a pre-ping connection pool.

    Parameters
    ----------
    url : str
        SQLAlchemy database URL (``sqlite:///...`` or ``postgresql://...``).

    Returns
    -------
    sqlalchemy.engine.Engine
        The engine; no connection is opened until it is first used.
    """
    u = make_url(url)
    if u.get_backend_name() == "sqlite":
        engine = create_engine(
            u,
            connect_args={
                "timeout": BUSY_TIMEOUT_S,
                "check_same_thread": False,
                "isolation_level": None,
            },
        )

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn, _record):
            cur = dbapi_conn.cursor()
            cur.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            mode = cur.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":  # pragma: no cover - network file systems
                log.warning(
                    "SQLite refused WAL mode (%s); concurrent writers will wait longer", mode
                )
            cur.execute("PRAGMA synchronous = FULL")
            cur.execute("PRAGMA foreign_keys = ON")
            cur.close()

        @event.listens_for(engine, "begin")
        def _begin(conn):
            immediate = conn.get_execution_options().get("bctscan_write", False)
            conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

        return engine
    return create_engine(u, pool_pre_ping=True)


def _is_busy(exc: BaseException) -> bool:
    msg = str(getattr(exc, "orig", exc)).lower()
    if (
        "database is locked" in msg
        or "database is busy" in msg
        or "database table is locked" in msg
    ):
        return True
    code = getattr(getattr(exc, "orig", None), "pgcode", None)
    return code in ("40001", "40P01", "55P03")


def _db_error(exc: BaseException, url) -> StoreError:
    msg = str(getattr(exc, "orig", exc)).strip().splitlines()[0]
    low = msg.lower()
    if "disk is full" in low or "no space" in low:
        return StoreError(
            f"cannot save to the study database {url}: the disk is full; free some space and "
            f"save again (the last change was not saved)"
        )
    if _is_busy(exc):
        return StoreError(
            f"the study database {url} stayed busy for minutes (another program holds a long "
            f"write lock); close it or try again (the last change was not saved)"
        )
    if "readonly" in low or "read-only" in low:
        return StoreError(f"the study database {url} is read-only; check its permissions")
    return StoreError(f"study database {url}: {msg}")


def run_tx(
    engine: Engine,
    fn: Callable[[Session], T],
    *,
    write: bool,
    url=None,
    retry_integrity: bool = False,
    attempts: int = 4,
) -> T:
    """Run ``fn(session)`` in one transaction, committing on success; retry if busy.

    ``fn`` must be safe to run again from scratch (it is, when it only touches the session).
    Each attempt already waits up to the busy timeout (SQLite) before it counts as busy.

    Parameters
    ----------
    engine : sqlalchemy.engine.Engine
        The study database's engine (from `make_engine`).
    fn : callable
        ``fn(session) -> T``, the work of the transaction.
    write : bool
        Whether the transaction writes (SQLite then opens it with ``BEGIN IMMEDIATE``).
    url : str, optional
        The database URL, only for error messages.
    retry_integrity : bool, default False
        Run ``fn`` again (up to two more times) when the commit violates a constraint, for
        work that picks a fresh key on each attempt.
    attempts : int, default 4
        How many times to try while the database reports busy; the waits between attempts
        double from 20 ms up to 1 s.

    Returns
    -------
    T
        What ``fn`` returned, after the commit.

    Raises
    ------
    bctscan.errors.StoreError
        If a constraint is violated (and not retried), the database stays busy after the
        last attempt, the disk is full, the database is read-only, or it fails otherwise;
        nothing of the transaction is saved.
    """
    bind = engine.execution_options(bctscan_write=True) if write else engine
    delay = 0.02
    for attempt in range(attempts):
        try:
            with Session(bind, expire_on_commit=False) as session:
                with session.begin():
                    out = fn(session)
                return out
        except IntegrityError as exc:
            if retry_integrity and attempt < 2:
                continue
            raise _db_error(exc, url) from None
        except (OperationalError, DBAPIError) as exc:
            if _is_busy(exc) and attempt + 1 < attempts:
                time.sleep(delay * (1 + random.random()))
                delay = min(delay * 2, 1.0)
                continue
            raise _db_error(exc, url) from None
    raise StoreError(f"study database {url} stayed busy; try again")  # pragma: no cover


def _alembic_config(connection):
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.attributes["connection"] = connection
    return cfg


def current_revision(engine: Engine) -> str | None:
    """Read the schema revision a database is at.

    Parameters
    ----------
    engine : sqlalchemy.engine.Engine
        The study database's engine.

    Returns
    -------
    str or None
        The Alembic revision (such as ``"0004"``), or None for a database never migrated.
    """
    with engine.connect() as conn:
        if not inspect(conn).has_table("alembic_version"):
            return None
        row = conn.execute(text("SELECT version_num FROM alembic_version")).first()
        return row[0] if row else None


@contextlib.contextmanager
def _migration_lock(engine: Engine, lock_path: Path | None) -> Iterator[None]:
    """Only one process migrates at a time (file lock for SQLite, advisory lock for PostgreSQL)."""
    if engine.dialect.name == "sqlite":
        from bctscan.store._archive import _lock

        assert lock_path is not None
        lock_path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            _lock(fd)
            yield
        finally:
            os.close(fd)
    elif engine.dialect.name == "postgresql":
        with engine.connect() as conn:
            conn.execute(text("SELECT pg_advisory_lock(7274451)"))
            conn.commit()
            try:
                yield
            finally:
                conn.execute(text("SELECT pg_advisory_unlock(7274451)"))
                conn.commit()
    else:  # pragma: no cover
        yield


def upgrade(engine: Engine, *, revision: str = "head", lock_path: Path | None = None) -> bool:
    """Bring the schema to ``revision`` (default: newest), one process at a time.

    Parameters
    ----------
    engine : sqlalchemy.engine.Engine
        The study database's engine.
    revision : str, default "head"
        The Alembic revision to migrate to.
    lock_path : pathlib.Path, optional
        Lock file that keeps two processes from migrating a SQLite database at once
        (required for SQLite; PostgreSQL uses an advisory lock instead).

    Returns
    -------
    bool
        True if migrations ran, False if the schema already was at the newest revision.
    """
    if revision == "head" and current_revision(engine) == HEAD:
        return False
    from alembic import command

    with _migration_lock(engine, lock_path):
        if revision == "head" and current_revision(engine) == HEAD:
            return False
        with engine.begin() as conn:
            command.upgrade(_alembic_config(conn), revision)
    return True
