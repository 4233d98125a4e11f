"""Opening never creates a study; creating is explicit and refuses what is already there.

Real folders, real SQLite files (one made by another program), the real command line.
"""

from __future__ import annotations

import sqlite3

import pytest

from bctscan.cli import main
from bctscan.errors import StoreError, StudyExistsError, StudyNotFoundError
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD


def test_open_does_not_create(tmp_path):
    where = tmp_path / "typo" / "study"
    with pytest.raises(
        StudyNotFoundError, match=r"no study at .*typo.*; create one with 'bctscan store init"
    ) as err:
        Study.open(where)
    assert err.value.path == str(where) and isinstance(err.value, StoreError)
    assert not (tmp_path / "typo").exists()
    with pytest.raises(StudyNotFoundError):
        Study.open(f"sqlite:///{tmp_path / 'nope.sqlite'}")
    assert not (tmp_path / "nope.sqlite").exists()


def test_create_then_open_and_create_refuses_an_existing_study(tmp_path):
    with Study.create(tmp_path / "s") as s:
        s.add_operator("admin", PASSWORD, "admin")
    with Study.open(tmp_path / "s") as s:
        assert s.has_operators()
    with pytest.raises(StudyExistsError, match="a study already exists at .*nothing was changed"):
        Study.create(tmp_path / "s")
    with Study.open(tmp_path / "s", create=True) as s:  # open-or-create opens what is there
        assert s.has_operators()


def _foreign_db(path):
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, amount REAL)")
    conn.execute("INSERT INTO invoices (amount) VALUES (12.5)")
    conn.commit()
    conn.close()


def test_another_programs_database_is_never_taken_over(tmp_path):
    db = tmp_path / "accounts.sqlite"
    _foreign_db(db)
    before = db.read_bytes()
    for call in (
        lambda: Study.create(db),
        lambda: Study.open(db, create=True),
        lambda: Study.open(db),
    ):
        with pytest.raises(
            StoreError, match=r"is not a bctscan study \(it holds other tables: invoices\)"
        ):
            call()
    assert db.read_bytes() == before


def test_init_refuses_foreign_files_and_existing_studies(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    db = tmp_path / "other.sqlite"
    _foreign_db(db)
    text_file = tmp_path / "notes.txt"
    text_file.write_text("shopping list\n" * 20)
    for target in (db, text_file):
        before = target.read_bytes()
        assert main(["store", "init", "--store", str(target)]) != 0
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and "not a bctscan study" in err, err
        assert target.read_bytes() == before
    assert main(["store", "init", "--store", str(tmp_path / "new")]) == 0
    assert "created study" in capsys.readouterr().out
    assert main(["store", "init", "--store", str(tmp_path / "new")]) != 0
    assert "a study already exists" in capsys.readouterr().err
    # every other command opens, never creates
    assert main(["store", "verify", "--store", str(tmp_path / "missing")]) != 0
    err = capsys.readouterr().err
    assert "no study at" in err and "bctscan store init" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "missing").exists()
