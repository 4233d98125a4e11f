"""Identity at rest: sealed with a key kept outside the study; roles guard every way in.

Real SQLite files (real PostgreSQL too where the fixture says so), real key files. The raw
database bytes (and its WAL) are searched for the identifying fields.
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
import stat

import pytest
from sqlalchemy import create_engine, select, text

from bctscan.errors import StoreError
from bctscan.store import Identity, Study, _db
from bctscan.store._models import IdentityRow
from tests.store.store_helpers import PASSWORD

NAME, BIRTH, MRN = "Wilhelmina Quenby", dt.date(1958, 11, 23), "MRN-7741-0032"


def _raw(folder) -> bytes:
    out = b""
    for suffix in ("", "-wal"):
        p = folder / f"study.sqlite{suffix}"
        if p.exists():
            out += p.read_bytes()
    return out


def _assert_no_identity(raw: bytes) -> None:
    for needle in (
        NAME.encode(),
        b"Quenby",
        MRN.encode(),
        BIRTH.isoformat().encode(),
        b"1958-11-23",
    ):
        assert needle not in raw, needle


def test_study_bytes_hold_no_identity_and_a_copy_without_the_key_shows_none(
    tmp_path, monkeypatch, identity_key_file
):
    loc = tmp_path / "study"
    with Study.create(loc) as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        p = s.find_or_create_patient("BCT-0900", Identity(NAME, BIRTH, MRN))
        s.add_operator("nurse", PASSWORD, "nurse")
        assert s.identity(p) == Identity(NAME, BIRTH, MRN)
        _assert_no_identity(_raw(loc))  # while open: database and WAL
    _assert_no_identity(_raw(loc))
    assert stat.S_IMODE(identity_key_file.stat().st_mode) == 0o600
    assert not str(identity_key_file).startswith(str(loc))

    copy = tmp_path / "copied"
    shutil.copytree(loc, copy)
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(tmp_path / "elsewhere" / "identity.key"))
    with Study.open(copy) as c:  # opens and works for everything but identity
        c.login("nurse", PASSWORD)
        (q,) = c.patients()
        assert q.study_id == "BCT-0900"
        c.add_visit(q, "follow-up")
        with pytest.raises(
            StoreError, match=r"identity locked: the key file .*elsewhere.* is not available"
        ):
            c.identity(q)
        with pytest.raises(StoreError, match="identity locked"):
            c.set_identity(q, Identity(name="New Name"))
        assert c.verify().ok
    assert not (tmp_path / "elsewhere").exists()  # no key was made up for a study that has one


def test_wrong_key_is_named_as_such(tmp_path, monkeypatch):
    with Study.create(tmp_path / "s") as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        p = s.find_or_create_patient("BCT-0901", Identity(name=NAME))
    other_key = tmp_path / "other.key"
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(other_key))
    with Study.create(tmp_path / "t"):
        pass  # made another key file
    with Study.open(tmp_path / "s") as s:
        s.login("admin", PASSWORD)
        with pytest.raises(StoreError, match="is not this study's identity key"):
            s.identity(p)


def test_researcher_cannot_reach_identity_by_any_helper(study):
    study.find_or_create_patient("BCT-0902", Identity(NAME, BIRTH, MRN))
    study.login("researcher", PASSWORD)
    for call in (
        lambda: study.identity("BCT-0902"),
        lambda: study._identity_key("x"),
        lambda: study.set_identity("BCT-0902", Identity(name="x")),
    ):
        with pytest.raises(StoreError, match="may not"):
            call()
    assert not hasattr(study, "_identity_row")
    # straight at the database: only the sealed form is there
    rows = study._tx(
        lambda s: [(r.sealed, r.key_id) for r in s.scalars(select(IdentityRow))], write=False
    )
    assert len(rows) == 1 and rows[0][0].startswith("v1.")
    for needle in (NAME, MRN, BIRTH.isoformat()):
        assert needle not in repr(rows)
    assert not any(
        isinstance(v, bytes) and len(v) == 32 for v in vars(study).values()
    )  # no key kept


def test_migration_seals_plaintext_identities(tmp_path, identity_key_file):
    from alembic import command

    folder = tmp_path / "old"
    folder.mkdir()
    url = f"sqlite:///{folder / 'study.sqlite'}"
    engine = _db.make_engine(url)
    with engine.begin() as conn:
        command.upgrade(_db._alembic_config(conn), "0003")
    plain = create_engine(url)
    with plain.begin() as conn:
        now = dt.datetime.now(dt.UTC)
        conn.execute(
            text("INSERT INTO patient (id, study_id, created_at) VALUES ('p1', 'OLD-9', :t)"),
            {"t": now},
        )
        conn.execute(
            text(
                "INSERT INTO patient_identity "
                "(patient_id, name, birth_date, hospital_number, updated_at) "
                "VALUES ('p1', :n, :b, :h, :t)"
            ),
            {"n": NAME, "b": BIRTH, "h": MRN, "t": now},
        )
    plain.dispose()
    engine.dispose()
    assert NAME.encode() in _raw(folder)  # really stored in plain text before
    assert not identity_key_file.exists()
    with Study.open(folder) as s:
        assert _db.current_revision(s._engine) == _db.HEAD
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        assert s.identity("p1") == Identity(NAME, BIRTH, MRN)
    assert identity_key_file.exists()  # the upgrade made the key the admin now keeps
    _assert_no_identity(_raw(folder))
    assert os.stat(identity_key_file).st_mode & 0o077 == 0


def test_downgrade_to_0003_gives_the_identities_back_in_plain_columns(tmp_path):
    from alembic import command

    folder = tmp_path / "s"
    with Study.create(folder) as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        s.find_or_create_patient("BCT-0903", Identity(NAME, BIRTH, MRN))
    engine = _db.make_engine(f"sqlite:///{folder / 'study.sqlite'}")
    with engine.begin() as conn:
        command.downgrade(_db._alembic_config(conn), "0003")
    with engine.connect() as conn:
        row = conn.execute(
            text("SELECT name, birth_date, hospital_number FROM patient_identity")
        ).one()
        tables = {
            r[0] for r in conn.execute(text("SELECT name FROM sqlite_master WHERE type = 'table'"))
        }
    engine.dispose()
    assert tuple(row) == (NAME, BIRTH.isoformat(), MRN) and "login_throttle" not in tables
    with Study.open(folder) as s:  # and up again: sealed once more
        s.login("admin", PASSWORD)
        assert s.identity(s.find_patient("BCT-0903")) == Identity(NAME, BIRTH, MRN)
    _assert_no_identity(_raw(folder))


def test_identities_travel_between_studies_with_different_keys(tmp_path, monkeypatch):
    """The identified-export helpers: plain fields out (admin), sealed with the other
    study's own key on the way in; a row sealed with a foreign key is refused."""
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(tmp_path / "a.key"))
    with Study.create(tmp_path / "a") as a:
        a.add_operator("admin", PASSWORD, "admin")
        a.login("admin", PASSWORD)
        a.add_operator("nurse", PASSWORD, "nurse")
        p = a.find_or_create_patient("BCT-0904", Identity(NAME, BIRTH, MRN))
        plain = a.identities_for_export([p])
        sealed_rows = a._tx(
            lambda s: [
                {"patient_id": r.patient_id, "sealed": r.sealed, "key_id": r.key_id}
                for r in s.scalars(select(IdentityRow))
            ],
            write=False,
        )
        a.login("nurse", PASSWORD)
        with pytest.raises(StoreError, match="may not export identifying"):
            a.identities_for_export([p])
    assert plain == [
        {
            "patient_id": p.id,
            "name": NAME,
            "birth_date": BIRTH.isoformat(),
            "hospital_number": MRN,
            "updated_at": plain[0]["updated_at"],
        }
    ]
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(tmp_path / "b.key"))
    with Study.create(tmp_path / "b") as b:
        b.add_operator("boss", PASSWORD, "admin")
        b.login("boss", PASSWORD)
        with pytest.raises(StoreError, match="sealed with another study's identity key"):
            b.identity_rows_for_import(sealed_rows)
        rows = b.identity_rows_for_import(plain)

        def add(s):
            from bctscan.store._models import PatientRow

            s.add(PatientRow(id=p.id, study_id="BCT-0904", created_at=p.created_at))
            s.flush()
            s.add_all(rows)

        b._tx(add)
        assert b.identity(p.id) == Identity(NAME, BIRTH, MRN)
    _assert_no_identity(_raw(tmp_path / "b"))


def test_identified_export_imports_into_a_study_with_another_key(tmp_path, monkeypatch):
    """The clinic's own identified backup, restored into a study with its own key: the names
    arrive readable there, and the zip holds them only because it is the identified kind."""
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(tmp_path / "a.key"))
    with Study.create(tmp_path / "a") as a:
        a.add_operator("admin", PASSWORD, "admin")
        a.login("admin", PASSWORD)
        p = a.find_or_create_patient("BCT-0905", Identity(NAME, BIRTH, MRN))
        a.export(tmp_path / "all.zip", identified=True)
        a.export(tmp_path / "deid.zip")
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(tmp_path / "b.key"))
    with Study.create(tmp_path / "b") as b:
        b.add_operator("boss", PASSWORD, "admin")
        b.login("boss", PASSWORD)
        b.import_zip(tmp_path / "all.zip")
        assert b.identity(p.id) == Identity(NAME, BIRTH, MRN)
        assert b.verify().ok
    assert NAME.encode() not in (tmp_path / "deid.zip").read_bytes()
    _assert_no_identity(_raw(tmp_path / "b"))
