"""Alembic migrations: open() upgrades an old study; the migrations build exactly the models."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import create_engine, inspect, text

from bctscan.errors import StoreError
from bctscan.store import Study, _db
from bctscan.store._models import Base
from tests.store.store_helpers import PASSWORD, fake_shot


def _at_revision(url: str, rev: str) -> None:
    """Build the schema of an old revision, as an older bctscan would have left it."""
    from alembic import command

    engine = _db.make_engine(url)
    with engine.begin() as conn:
        command.upgrade(_db._alembic_config(conn), rev)
    engine.dispose()


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request, tmp_path):
    if request.param == "sqlite":
        (tmp_path / "study").mkdir()
        return f"sqlite:///{tmp_path / 'study' / 'study.sqlite'}", None
    return request.getfixturevalue("pg_url"), str(tmp_path / "archive")


def test_head_constant_is_alembic_head():
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    cfg = Config()
    cfg.set_main_option("script_location", str(_db.MIGRATIONS))
    assert ScriptDirectory.from_config(cfg).get_current_head() == _db.HEAD


def test_old_revision_is_migrated_on_open(db_url, profile):
    url, archive = db_url
    _at_revision(url, "0001")
    engine = create_engine(url)
    with engine.begin() as conn:
        cols = {c["name"] for c in inspect(conn).get_columns("visit")}
        assert "notes" not in cols  # really the old schema
        now = dt.datetime.now(dt.UTC)
        conn.execute(
            text("INSERT INTO patient (id, study_id, created_at) VALUES ('p1', 'OLD-1', :t)"),
            {"t": now},
        )
        conn.execute(
            text(
                "INSERT INTO visit (id, patient_id, kind, date, created_at) "
                "VALUES ('v1', 'p1', 'pre-op', :d, :t)"
            ),
            {"d": dt.date(2020, 5, 1), "t": now},
        )
    engine.dispose()
    with Study.open(url, archive=archive) as s:
        assert _db.current_revision(s._engine) == _db.HEAD
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        p = s.find_patient("OLD-1")
        assert p is not None and p.id == "p1"
        (v,) = s.visits(p)
        assert v.date == dt.date(2020, 5, 1) and v.notes is None
        v2 = s.add_visit(p, "post-op", notes="new column works")
        assert s.visit(v2.id).notes == "new column works"
        c = s.add_capture(v, fake_shot(), profile)
        r = s.add_reconstruction(c, b"m", params={}, timings={"t": 1.0})
        assert s.reconstruction(r.id).timings == {"t": 1.0}
        assert s.verify().ok


def test_migrations_match_models(db_url):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    url, archive = db_url
    Study.create(url, archive=archive).close()
    engine = create_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(
            MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata
        )
    engine.dispose()
    assert diff == []


def test_newer_schema_is_refused(tmp_path):
    Study.create(tmp_path / "s").close()
    engine = create_engine(f"sqlite:///{tmp_path / 's' / 'study.sqlite'}")
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = '9999'"))
    engine.dispose()
    with pytest.raises(StoreError, match="newer bctscan"):
        Study.open(tmp_path / "s")


def test_missing_study_not_created_when_asked(tmp_path):
    with pytest.raises(StoreError, match="store init"):
        Study.open(tmp_path / "nothing", create=False)
    assert not (tmp_path / "nothing").exists()
