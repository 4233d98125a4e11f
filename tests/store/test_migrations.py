"""Alembic migrations: open() upgrades an old study; the migrations build exactly the models."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import create_engine, inspect, text

from bctscan.errors import StoreError
from bctscan.store import Study, _auth, _db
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


def _old_landmark_record(rid: str | None) -> dict:
    """A visit's landmarks as revision 0004 kept them: one JSON document in study_meta."""
    names = ("imf_left", "imf_right", "nipple_left", "nipple_right", "sternal_notch")
    return {
        "landmarks": {
            "schema": 1,
            "units": "mm",
            "frame": {"up": [0.0, -1.0, 0.0], "anterior": [0.0, 0.0, -1.0]},
            "landmarks": {
                n: {
                    "position_mm": [-80.5 + 40 * i, 120.25 - i, 812.125 + i / 3],
                    "confidence": 0.25 * (i % 4),
                    "source": "manual" if n == "nipple_left" else "auto",
                }
                for i, n in enumerate(names)
            },
            "midline": {
                "point_mm": [1.5, 100.0, 810.0],
                "normal": [0.9998, 0.02, 0.0],
                "confidence": 0.9,
                "source": "auto",
            },
        },
        "placed_by": "kim",
        "placed_at": "2026-05-04T09:30:12.345678+00:00",
        "reconstruction_id": rid,
    }


def test_landmarks_of_an_r0004_store_move_to_their_tables(db_url):
    """A store left at revision 0004 with landmarks in study_meta: opening it moves them into
    landmark_set / landmark rows, the API returns the same record, and downgrading gives the
    key/value document back."""
    import json

    from alembic import command

    url, archive = db_url
    _at_revision(url, "0004")
    engine = create_engine(url)
    now = dt.datetime.now(dt.UTC)
    record = _old_landmark_record("r1")
    with engine.begin() as conn:

        def insert(table: str, **row) -> None:
            cols = ", ".join(row)
            conn.execute(
                text(f"INSERT INTO {table} ({cols}) VALUES ({', '.join(':' + c for c in row)})"),
                row,
            )

        digest = _auth._hasher().hash(PASSWORD)
        insert(
            "operator", id=7, username="kim", role="admin", password_hash=digest, active=True,
            created_at=now,
        )  # fmt: skip
        insert("patient", id="p1", study_id="OLD-LM", created_at=now)
        for vid in ("v1", "v2", "v3"):
            insert(
                "visit", id=vid, patient_id="p1", kind="post-op", date=now.date(), created_at=now
            )
        insert("capture", id="c1", visit_id="v1", sha256="a" * 64, qa="{}", created_at=now)
        insert(
            "reconstruction",
            id="r1",
            capture_id="c1",
            key="b" * 64,
            params="{}",
            code_version="0.1.0",
            mesh_sha256="c" * 64,
            mesh_size=1,
            result_sha256="d" * 64,
            metrics="{}",
            qa="{}",
            created_at=now,
        )
        meta = {
            "landmarks:v1": json.dumps(record, sort_keys=True),
            "landmarks:v2": json.dumps(_old_landmark_record(None), sort_keys=True),
            "landmarks:gone": json.dumps(record),  # its visit was purged
            "landmarks:v3": "{not json",  # unreadable: left as it is
        }
        for key, value in meta.items():
            insert("study_meta", key=key, value=value)
    engine.dispose()

    with Study.open(url, archive=archive) as s:
        assert _db.current_revision(s._engine) == _db.HEAD
        s.login("kim", PASSWORD)
        assert s.visit_landmarks("v1") == record  # the API is unchanged
        assert s.visit_landmarks("v2") == _old_landmark_record(None)
        assert s.visit_landmarks("v3") is None
    engine = create_engine(url)
    with engine.connect() as conn:
        left = dict(
            conn.execute(text("SELECT key, value FROM study_meta WHERE key LIKE 'landm%'")).all()
        )
        rows = conn.execute(
            text(
                "SELECT name, x_mm, y_mm, z_mm, normal_x, method, confidence, placed_by "
                "FROM landmark WHERE visit_id = 'v1' ORDER BY name"
            )
        ).fetchall()
        sets = conn.execute(
            text("SELECT visit_id, reconstruction_id, placed_by FROM landmark_set ORDER BY 1")
        ).fetchall()
    assert left == {"landmarks:v3": "{not json"}
    assert [tuple(r) for r in sets] == [("v1", "r1", 7), ("v2", None, 7)]
    assert [r.name for r in rows] == [
        "imf_left", "imf_right", "midline", "nipple_left", "nipple_right", "sternal_notch"
    ]  # fmt: skip
    notch = rows[-1]
    assert (notch.x_mm, notch.y_mm, notch.z_mm) == (79.5, 116.25, 812.125 + 4 / 3)
    assert (notch.normal_x, notch.method, notch.confidence, notch.placed_by) == (
        None, "auto", 0.0, 7
    )  # fmt: skip
    assert [r.method for r in rows].count("manual") == 1 and rows[2].normal_x == 0.9998

    with engine.begin() as conn:
        command.downgrade(_db._alembic_config(conn), "0004")
    with engine.connect() as conn:
        back = dict(
            conn.execute(text("SELECT key, value FROM study_meta WHERE key LIKE 'landm%'")).all()
        )
        assert not inspect(conn).has_table("landmark")
    engine.dispose()
    assert json.loads(back["landmarks:v1"]) == record and back["landmarks:v3"] == "{not json"
