"""The audit log is a hash chain: an edited, deleted or forged row is reported by verify with
its id; two processes appending at once never fork the chain; imported audit rows are
history of their own study (origin, arrival time), tamper-evident too."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap

from bctscan.store import Study
from tests.store.store_helpers import PASSWORD, fake_shot


def _db(study) -> str:
    return study.url.removeprefix("sqlite:///")


def _activity(study, profile, n=3):
    p = study.find_or_create_patient("AC-1")
    for i in range(n):
        study.add_visit(p, "follow-up", f"2026-0{i + 1}-01")
    study.add_capture(study.visits(p)[0], fake_shot(1), profile)
    return p


def test_untouched_chain_verifies(study, profile):
    _activity(study, profile)
    rep = study.verify()
    assert rep.ok, rep.problems
    assert rep.audit_rows >= 8 and len(rep.audit_head) == 64
    assert f"head {rep.audit_head}" in rep.format()


def test_a_row_edited_behind_the_library_is_named(tmp_path, profile):
    s = Study.open(tmp_path / "s", create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    _activity(s, profile)
    con = sqlite3.connect(_db(s))
    rid = con.execute(
        "SELECT id FROM audit_event WHERE action = 'create' AND entity_type = 'visit' "
        "ORDER BY seq LIMIT 1"
    ).fetchone()[0]
    con.execute("UPDATE audit_event SET username = 'someone.else' WHERE id = ?", (rid,))
    con.commit()
    con.close()
    rep = s.verify()
    assert not rep.ok
    assert any(rid in p and "edited" in p for p in rep.problems), rep.problems
    s.close()


def test_a_deleted_row_and_a_deleted_newest_row_are_named(tmp_path, profile):
    s = Study.open(tmp_path / "s", create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    _activity(s, profile)
    con = sqlite3.connect(_db(s))
    seq, after = con.execute(
        "SELECT seq, (SELECT id FROM audit_event b WHERE b.seq = a.seq + 1) "
        "FROM audit_event a WHERE action = 'login'"
    ).fetchone()
    con.execute("DELETE FROM audit_event WHERE seq = ?", (seq,))
    con.commit()
    rep = s.verify()
    assert any(after in p and "missing" in p for p in rep.problems), rep.problems
    s.close()

    t = Study.open(tmp_path / "t", create=True)
    t.add_operator("admin", PASSWORD, "admin")
    t.login("admin", PASSWORD)
    _activity(t, profile)
    con = sqlite3.connect(_db(t))
    con.execute("DELETE FROM audit_event WHERE seq = (SELECT MAX(seq) FROM audit_event)")
    con.commit()
    con.close()
    rep = t.verify()
    assert any("newest rows were deleted" in p for p in rep.problems), rep.problems
    t.close()


_WRITER = textwrap.dedent("""
    import sys
    from bctscan.store import Study
    s = Study.open(sys.argv[1])
    s.login("admin", sys.argv[2])
    p = s.find_or_create_patient("RACE-" + sys.argv[3])
    for i in range(int(sys.argv[4])):
        s.add_visit(p, "follow-up", "2026-01-01")
    s.close()
""")


def test_two_processes_appending_at_once_keep_one_chain(tmp_path):
    folder = tmp_path / "s"
    s = Study.open(folder, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.close()
    n = 25
    procs = [
        subprocess.Popen([sys.executable, "-c", _WRITER, str(folder), PASSWORD, tag, str(n)])
        for tag in ("A", "B")
    ]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    s = Study.open(folder)
    rep = s.verify()
    assert rep.ok, rep.problems
    con = sqlite3.connect(folder / "study.sqlite")
    seqs = [r[0] for r in con.execute("SELECT seq FROM audit_event ORDER BY seq")]
    con.close()
    assert seqs == list(range(1, len(seqs) + 1)) and len(seqs) >= 2 * n + 2
    s.close()


def test_imported_rows_are_history_of_their_study(study, profile, other, tmp_path):
    p = _activity(study, profile)
    study.export(tmp_path / "x.zip", patients=[p])
    other.import_zip(tmp_path / "x.zip")
    mine = {e.id for e in study.audit(limit=1000)}
    imported = [e for e in other.audit(limit=1000) if e.id in mine]
    assert any(e.entity_id == p.id and e.action == "create" for e in imported)
    assert all(e.origin_study == study.uuid and e.imported_at is not None for e in imported)
    (imp,) = [e for e in other.audit(limit=1000) if e.action == "import"]
    assert imp.origin_study is None and imp.detail["history_rows"] == len(imported)
    rep = other.verify()
    assert rep.ok, rep.problems

    con = sqlite3.connect(_db(other))
    con.execute("UPDATE audit_event SET action = 'view' WHERE id = ?", (imported[0].id,))
    con.commit()
    con.close()
    rep = other.verify()
    assert any(imported[0].id in p and "imported" in p for p in rep.problems), rep.problems


_PG_WRITER = textwrap.dedent("""
    import sys
    from bctscan.store import Study
    s = Study.open(sys.argv[1], archive=sys.argv[5])
    s.login("admin", sys.argv[2])
    p = s.find_or_create_patient("RACE-" + sys.argv[3])
    for i in range(int(sys.argv[4])):
        s.add_visit(p, "follow-up", "2026-01-01")
    s.close()
""")


def test_two_processes_on_postgresql_keep_one_chain(pg_url, tmp_path):
    """PostgreSQL: the head row is locked FOR UPDATE by each append."""
    archive = str(tmp_path / "archive")
    s = Study.open(pg_url, archive=archive, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.close()
    n = 25
    procs = [
        subprocess.Popen([sys.executable, "-c", _PG_WRITER, pg_url, PASSWORD, tag, str(n), archive])
        for tag in ("A", "B")
    ]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    with Study.open(pg_url, archive=archive) as s:
        rep = s.verify()
        assert rep.ok, rep.problems
        assert rep.audit_rows >= 2 * n + 2
