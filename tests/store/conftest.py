"""Store fixtures: real SQLite files, and real PostgreSQL when ``BCTSCAN_TEST_POSTGRES_URL``
is set (``.ci/run`` starts a throw-away cluster); each PostgreSQL test gets its own database."""

from __future__ import annotations

import os
import uuid

import pytest

from tests.store.store_helpers import _PROFILE, PASSWORD, PG_ENV


@pytest.fixture(autouse=True)
def cheap_password_hashing(monkeypatch):
    """argon2 at minimum cost inside the test process: hashing cost is irrelevant to what
    these tests check and dominates their run time on a busy machine. The production
    settings are tested in test_study.py::test_password_hashing (and by every subprocess)."""
    import argon2

    import bctscan.store._auth as st

    monkeypatch.setattr(st, "_real_hasher", st._hasher, raising=False)
    monkeypatch.setattr(
        st, "_hasher", lambda: argon2.PasswordHasher(time_cost=1, memory_cost=64, parallelism=1)
    )


@pytest.fixture(autouse=True)
def identity_key_file(monkeypatch, tmp_path_factory):
    """Each test's identity key file lives in its own temporary folder (never the user's
    ~/.config); subprocesses inherit it through the environment."""
    path = tmp_path_factory.mktemp("identity-key") / "identity.key"
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(path))
    return path


@pytest.fixture
def profile():
    return _PROFILE


def _pg_admin_url() -> str | None:
    return os.environ.get(PG_ENV) or None


@pytest.fixture
def pg_url():
    """URL of a fresh, empty PostgreSQL database (dropped afterwards); skips when unset."""
    base = _pg_admin_url()
    if not base:
        pytest.skip(f"{PG_ENV} is not set (run via .ci/run, which starts a local PostgreSQL)")
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    name = f"bctscan_t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:  # noqa: BLE001
        admin.dispose()
        pytest.fail(f"cannot create a test database on {base}: {exc}")
    url = make_url(base).set(database=name).render_as_string(hide_password=False)
    yield url
    with admin.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgres"])
def location(request, tmp_path):
    """``(location, archive)`` for Study.open: a SQLite study folder, or a PostgreSQL URL."""
    if request.param == "sqlite":
        return str(tmp_path / "study"), None
    return request.getfixturevalue("pg_url"), str(tmp_path / "archive")


@pytest.fixture
def study(location):
    """An open study with an admin, a nurse and a researcher; logged in as the admin."""
    from bctscan.store import Study

    loc, archive = location
    s = Study.create(loc, archive=archive)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    s.add_operator("nurse", PASSWORD, "nurse")
    s.add_operator("researcher", PASSWORD, "researcher")
    yield s
    s.close()


@pytest.fixture
def other(tmp_path):
    """A second SQLite study, its admin logged in: where exports are imported."""
    from bctscan.store import Study

    s = Study.create(tmp_path / "elsewhere")
    s.add_operator("boss", PASSWORD, "admin")
    s.login("boss", PASSWORD)
    yield s
    s.close()
