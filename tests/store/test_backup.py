"""Backups (a consistent online copy while another process writes, every file re-checked; the
copy opens and verifies) and the read-only check (writes nothing: no migration, recovery,
audit row, lock or journal file), plus the advice for a database without schema version."""

from __future__ import annotations

import hashlib
import os
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

from bctscan.cli import main
from bctscan.errors import StoreError
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD, fake_shot


def _new(folder, profile, n=2):
    s = Study.open(folder, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    p = s.find_or_create_patient("BK-1")
    for i in range(n):
        c = s.add_capture(s.add_visit(p, "follow-up", f"2026-0{i + 1}-01"), fake_shot(i), profile)
        s.add_reconstruction(c, b"ply\nend_header\n" + os.urandom(32), params={"i": i})
    return s


_WRITER = textwrap.dedent("""
    import sys, time
    from bctscan.store import Study
    s = Study.open(sys.argv[1])
    s.login("admin", sys.argv[2])
    p = s.find_or_create_patient("BUSY-1")
    print("ready", flush=True)
    deadline = time.time() + float(sys.argv[3])
    while time.time() < deadline:
        s.add_visit(p, "follow-up", "2026-01-01")
    s.close()
""")


def test_backup_while_another_process_writes_opens_and_verifies(
    tmp_path, profile, capsys, monkeypatch
):
    folder = tmp_path / "study"
    s = _new(folder, profile)
    writer = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(folder), PASSWORD, "6"],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert writer.stdout.readline().strip() == "ready"
    time.sleep(0.3)
    b = s.backup(tmp_path / "copy")
    assert writer.wait(timeout=120) == 0
    writer.stdout.close()
    assert (b.captures, b.reconstructions) == (2, 2) and b.files >= 2 * 4 + 4
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".copy.partial")]
    with Study.open(tmp_path / "copy") as copy:
        rep = copy.verify()
        assert rep.ok, rep.problems
        copy.login("admin", PASSWORD)
        assert [p.study_id for p in copy.patients()] == ["BK-1", "BUSY-1"]
    assert any(e.action == "backup" for e in s.audit(entity_id=s.uuid))
    s.close()
    # the command line: backup, verify the copy, refuse a folder that is not empty
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    assert main(["store", "backup", "--store", str(folder), "-o", str(tmp_path / "cli-copy")]) == 0
    assert "files" in capsys.readouterr().out
    assert main(["store", "verify", "--store", str(tmp_path / "cli-copy")]) == 0
    assert main(["store", "backup", "--store", str(folder), "-o", str(tmp_path / "cli-copy")]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not empty" in err


def test_backup_refuses_an_altered_archive_file(tmp_path, profile):
    s = _new(tmp_path / "study", profile, n=1)
    (c,) = s.captures(s.visits(s.find_patient("BK-1"))[0])
    (c.path / "left.jpg").chmod(0o644)
    (c.path / "left.jpg").write_bytes(b"tampered")
    with pytest.raises(StoreError, match="altered"):
        s.backup(tmp_path / "copy")
    assert not (tmp_path / "copy").exists() and not any(
        p.name.startswith(".copy") for p in tmp_path.iterdir()
    )
    s.close()


def _snapshot(root):
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        st = os.stat(dirpath)
        out[dirpath] = ("dir", st.st_mtime_ns, tuple(sorted(dirnames + filenames)))
        for f in filenames:
            p = os.path.join(dirpath, f)
            st = os.stat(p)
            with open(p, "rb") as fh:
                out[p] = (hashlib.sha256(fh.read()).hexdigest(), st.st_mtime_ns, st.st_size)
    return out


def test_read_only_verify_writes_nothing(tmp_path, profile, capsys):
    folder = tmp_path / "study"
    s = _new(folder, profile)
    s.close()
    subprocess.run(["chmod", "-R", "a-w", str(folder)], check=True)
    try:
        before = _snapshot(folder)
        with Study.open_read_only(folder) as ro:
            rep = ro.verify()
            assert rep.ok, rep.problems
            assert rep.captures == 2 and rep.audit_rows > 5
            with pytest.raises(StoreError, match="read-only"):
                ro.login("admin", PASSWORD)
        assert main(["store", "verify", "--read-only", "--store", str(folder)]) == 0
        assert capsys.readouterr().out.startswith("OK")
        after = _snapshot(folder)
        assert (
            after == before
        )  # no file added, removed, changed or touched (mtimes), no -wal/-shm/lock
    finally:
        subprocess.run(["chmod", "-R", "u+w", str(folder)], check=True)
    # damage is still found read-only
    con = sqlite3.connect(folder / "study.sqlite")
    con.execute("UPDATE audit_event SET action = 'view' WHERE seq = 3")
    con.commit()
    con.close()
    with Study.open_read_only(folder) as ro:
        assert any("edited" in p for p in ro.verify().problems)


def test_missing_schema_version_gives_advice_that_works(tmp_path, profile, capsys):
    folder = tmp_path / "study"
    _new(folder, profile, n=1).close()
    con = sqlite3.connect(folder / "study.sqlite")
    con.execute("DROP TABLE alembic_version")
    con.commit()
    con.close()
    digest = hashlib.sha256((folder / "study.sqlite").read_bytes()).hexdigest()
    for opener in (
        lambda: Study.open(folder),
        lambda: Study.open(folder, create=True),
        lambda: Study.open_read_only(folder),
    ):
        with pytest.raises(StoreError, match="no schema version.*restore it from a backup"):
            opener()
    assert main(["store", "init", "--store", str(folder)]) != 0
    err = capsys.readouterr().err.strip()
    assert (
        len(err.splitlines()) == 1 and "restore it from a backup" in err and "store init" not in err
    )
    assert hashlib.sha256((folder / "study.sqlite").read_bytes()).hexdigest() == digest


def test_read_only_open_on_postgresql_refuses_writes(pg_url, tmp_path, profile):
    archive = str(tmp_path / "archive")
    s = Study.open(pg_url, archive=archive, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    s.add_capture(s.add_visit(s.find_or_create_patient("PGRO-1"), "pre-op"), fake_shot(1), profile)
    n = len(s.audit(limit=1000))
    with Study.open_read_only(pg_url) as ro:  # the archive recorded in the study
        assert ro.verify().ok
        with pytest.raises(StoreError, match="read-only"):
            ro.login("admin", PASSWORD)
    assert len(s.audit(limit=1000)) == n
    with pytest.raises(StoreError, match="PostgreSQL: back it up with pg_dump"):
        s.backup(tmp_path / "copy")
    s.close()
