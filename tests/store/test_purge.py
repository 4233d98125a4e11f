"""Consent withdrawal: after a purge not one byte of the patient's study ID, identity or image
files is left in study.sqlite (or its WAL) or the archive; what remains is an anonymous
tombstone; verify is ok and the audit chain still verifies. Unlike the trash, it is final,
and only an admin may do it."""

from __future__ import annotations

import datetime as dt
import os
import sqlite3

import pytest

from bctscan.cli import main
from bctscan.errors import StoreError
from bctscan.store import Identity, Study
from tests.store.store_helpers import PASSWORD, fake_shot

STUDY_ID, NAME, HOSP = "WD-7781", "Henrietta Quist", "HOSP-55123"


def _files_bytes(root):
    out = []
    for p in root.rglob("*"):
        if p.is_file():
            out.append((p, p.read_bytes()))
    return out


def test_purge_leaves_no_byte_of_the_patient(tmp_path, profile):
    folder = tmp_path / "study"
    s = Study.open(folder, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    s.add_operator("nurse", PASSWORD, "nurse")
    p = s.find_or_create_patient(
        STUDY_ID, Identity(name=NAME, birth_date=dt.date(1950, 1, 2), hospital_number=HOSP)
    )
    keep = s.find_or_create_patient("KEEP-1")
    v = s.add_visit(p, "pre-op", "2026-01-05", notes=f"{NAME} said yes")
    c = s.add_capture(v, fake_shot(1, side=True), profile)
    r = s.add_reconstruction(c, b"ply\nend_header\n" + os.urandom(64), params={"x": 1})
    s.export(tmp_path / "x.zip", patients=[p])  # audit rows about the patient, too
    kc = s.add_capture(s.add_visit(keep, "pre-op", "2026-01-06"), fake_shot(2), profile)
    image_bytes = [s.read_capture_file(c, role) for role in ("left", "right", "side")]
    secrets = [
        STUDY_ID.encode(),
        NAME.encode(),
        HOSP.encode(),
        p.id.encode(),
        v.id.encode(),
        c.id.encode(),
        c.sha256.encode(),
        r.key.encode(),
    ]
    chunks = [b[len(b) // 2 : len(b) // 2 + 48] for b in image_bytes]  # from the entropy-coded data

    s.login("nurse", PASSWORD)
    with pytest.raises(StoreError, match="may not purge"):
        s.purge_patient(p, reason="consent withdrawn")
    s.login("admin", PASSWORD)
    t = s.purge_patient(STUDY_ID, reason="consent withdrawn")
    assert (t.visits, t.captures, t.reconstructions, t.folders) == (
        1,
        1,
        1,
        2,
    ) and t.audit_redacted >= 5
    assert t.compacted
    assert s.find_patient(STUDY_ID) is None and s.trashed() == []
    assert not c.path.exists() and not r.mesh_path.parent.exists()
    rep = s.verify()
    assert rep.ok, rep.problems
    (ev,) = [e for e in s.audit(limit=1000) if e.action == "purge"]
    assert (
        ev.entity_id == t.id
        and ev.detail["reason"] == "consent withdrawn"
        and ev.username == "admin"
    )
    assert s.read_capture_file(kc, "left")  # the other patient is untouched
    s.close()

    con = sqlite3.connect(folder / "study.sqlite")
    (tomb,) = con.execute("SELECT id, operator, pending FROM purge_tombstone").fetchall()
    con.close()
    assert tomb[0] == t.id and tomb[1] == "admin" and tomb[2] is None
    for path, data in _files_bytes(folder):
        for needle in secrets + chunks:
            assert needle not in data, f"{needle[:20]!r} left in {path}"


def test_purge_from_the_command_line_needs_yes(tmp_path, profile, capsys, monkeypatch):
    folder = tmp_path / "study"
    s = Study.open(folder, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    s.add_capture(s.add_visit(s.find_or_create_patient(STUDY_ID), "pre-op"), fake_shot(3), profile)
    s.close()
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    args = ["store", "purge", "--store", str(folder), "--user", "admin", "--study-id", STUDY_ID]
    assert main(args) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--yes" in err
    assert main(args + ["--yes"]) == 0
    assert "tombstone" in capsys.readouterr().out
    assert main(args + ["--yes"]) == 3
    assert "no patient" in capsys.readouterr().err
    assert main(["store", "verify", "--store", str(folder)]) == 0


def test_purge_on_postgresql_keeps_the_chain_verifiable(pg_url, tmp_path, profile):
    s = Study.open(pg_url, archive=str(tmp_path / "archive"), create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    p = s.find_or_create_patient(STUDY_ID)
    c = s.add_capture(s.add_visit(p, "pre-op", "2026-01-05"), fake_shot(4), profile)
    s.export(tmp_path / "x.zip", patients=[p])
    t = s.purge_patient(p, reason="consent withdrawn")
    assert t.captures == 1 and t.folders == 1 and not c.path.exists()
    assert s.find_patient(STUDY_ID) is None
    rep = s.verify()
    assert rep.ok, rep.problems
    assert not [e for e in s.audit(limit=1000) if STUDY_ID in str(e.detail) or e.entity_id == p.id]
    s.close()
