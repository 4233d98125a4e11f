"""The Study API on real SQLite and (when configured) real PostgreSQL."""

from __future__ import annotations

import datetime as dt

import pytest

from bctscan.errors import InputError, StoreError
from bctscan.rig._capture_folder import write_capture
from bctscan.store import Identity, Study
from tests.store.store_helpers import PASSWORD, fake_shot, tiny_calibration


def test_tour(study, profile, tmp_path):
    p = study.find_or_create_patient(
        "BCT-0001", Identity(name="Jane Roe", birth_date=dt.date(1960, 1, 2))
    )
    assert study.find_or_create_patient("BCT-0001").id == p.id
    assert study.find_patient("BCT-0001") == p
    assert study.find_patient("nope") is None
    v1 = study.add_visit(p, "pre-op", "2026-01-05")
    v2 = study.add_visit(p, "post-op", dt.date(2026, 3, 1), notes="6 weeks")
    assert [v.id for v in study.visits(p)] == [v1.id, v2.id]
    c = study.add_capture(
        v1, fake_shot(1, side=True), profile, qa={"skew_ok": True, "saturated": 0.01}
    )
    assert c.qa == {"skew_ok": True, "saturated": 0.01}
    assert c.operator == "admin" and c.rig_name == profile.name
    assert set(c.files) == {"capture.json", "rig.json", "left.jpg", "right.jpg", "side.jpg"}
    assert c.captured_at is not None and c.captured_at.tzinfo is not None
    # from a capture folder
    src = write_capture(
        tmp_path / "cap", fake_shot(2), profile, extra_files={"calib/board.json": b"{}"}
    )
    c2 = study.add_capture(v2, folder=src.path, qa={"ok": 1})
    assert "calib/board.json" in c2.files
    assert [x.id for x in study.captures(v2)] == [c2.id]
    folder = study.capture_folder(c2)
    assert folder.left_path.read_bytes() == src.left_path.read_bytes()
    assert study.read_capture_file(c2, "left") == src.left_path.read_bytes()
    assert not folder.verify()
    # reconstructions
    r = study.add_reconstruction(
        c,
        b"ply\nformat ascii 1.0\nend_header\n",
        params={"sigma": 2.0},
        metrics={"coverage": 0.9},
        timings={"gabor": 0.5},
    )
    assert study.reconstructions(c) == [r]
    assert study.mesh_bytes(r).startswith(b"ply")
    assert r.timings == {"gabor": 0.5}
    assert study.find_reconstruction(study.result_key(c, {"sigma": 2.0})) == r
    assert study.identity(p).name == "Jane Roe"
    assert study.verify().ok


def test_reprocessing_never_overwrites(study, profile):
    p = study.find_or_create_patient("BCT-0002")
    c = study.add_capture(study.add_visit(p, "follow-up"), fake_shot(), profile)
    r1 = study.add_reconstruction(c, b"mesh-1", params={"a": 1}, code_version="1.0")
    r2 = study.add_reconstruction(c, b"mesh-2", params={"a": 2}, code_version="1.0")
    r3 = study.add_reconstruction(c, b"mesh-3", params={"a": 1}, code_version="1.1")
    assert len({r1.key, r2.key, r3.key}) == 3
    assert study.add_reconstruction(c, b"mesh-1", params={"a": 1}, code_version="1.0") == r1
    with pytest.raises(StoreError, match="never overwritten"):
        study.add_reconstruction(c, b"other mesh", params={"a": 1}, code_version="1.0")
    assert study.mesh_bytes(r1) == b"mesh-1"
    assert [r.id for r in study.reconstructions(c)] == [r1.id, r2.id, r3.id]


def test_captures_are_immutable_and_unique(study, profile, tmp_path):
    v = study.add_visit(study.find_or_create_patient("BCT-0003"), "pre-op")
    src = write_capture(tmp_path / "cap", fake_shot(), profile)
    c = study.add_capture(v, folder=src.path)
    with pytest.raises(StoreError, match="already in the study"):
        study.add_capture(v, folder=src.path)
    for rel in c.files:
        assert not ((c.path / rel).stat().st_mode & 0o222), f"{rel} is writable"
    assert c.path.name == c.sha256 == c.files["capture.json"]


def test_reads_verify_checksums(study, profile):
    v = study.add_visit(study.find_or_create_patient("BCT-0004"), "pre-op")
    c = study.add_capture(v, fake_shot(), profile)
    r = study.add_reconstruction(c, b"mesh", params={})
    left = c.path / "left.jpg"
    left.chmod(0o644)
    left.write_bytes(left.read_bytes()[:-1] + b"\x00")
    with pytest.raises(StoreError, match="altered"):
        study.capture_folder(c)
    with pytest.raises(StoreError, match="altered"):
        study.read_capture_file(c, "left")
    r.mesh_path.chmod(0o644)
    r.mesh_path.write_bytes(b"evil")
    with pytest.raises(StoreError, match="altered"):
        study.mesh_bytes(r)


def test_trash_and_restore(study, profile):
    p = study.find_or_create_patient("BCT-0005")
    v = study.add_visit(p, "pre-op")
    c = study.add_capture(v, fake_shot(), profile)
    r = study.add_reconstruction(c, b"m", params={})
    for item, listing in (
        (r, lambda: study.reconstructions(c)),
        (c, lambda: study.captures(v)),
        (v, lambda: study.visits(p)),
        (p, study.patients),
    ):
        assert item.id in [x.id for x in listing()]
        study.trash(item)
        assert item.id not in [x.id for x in listing()]
        assert item.id in [x.id for x in study.trashed()]
        assert c.path.is_dir(), "trash never deletes files"
    with pytest.raises(StoreError, match="trash"):
        study.add_visit(p, "post-op")
    for item in (p, v, c, r):
        study.restore(item)
    assert study.trashed() == []
    assert [x.id for x in study.reconstructions(c)] == [r.id]
    actions = [(e.action, e.entity_type) for e in study.audit()]
    assert ("delete", "capture") in actions and ("restore", "capture") in actions
    study.trash(c.id, kind="capture")
    assert study.captures(v) == []
    assert study.verify().ok


def test_roles(study, location, profile):
    p = study.find_or_create_patient(
        "BCT-0006", Identity(name="Secret Name", hospital_number="H123")
    )
    loc, archive = location
    with Study.open(loc, archive=archive) as other:
        with pytest.raises(StoreError, match="nobody is logged in"):
            other.patients()
        with pytest.raises(StoreError, match="wrong user name or password"):
            other.login("researcher", "wrong password")
        other.login("researcher", PASSWORD)
        assert other.operator.role == "researcher"
        assert [x.study_id for x in other.patients()] == ["BCT-0006"]
        with pytest.raises(StoreError, match="may not see identifying fields"):
            other.identity(p)
        with pytest.raises(StoreError, match="may not record identifying fields"):
            other.find_or_create_patient("BCT-0007", Identity(name="x"))
        with pytest.raises(StoreError, match="may not"):
            other.set_identity(p, Identity(name="x"))
        with pytest.raises(StoreError, match="may not export identifying"):
            other.export(str(archive or loc) + "-x.zip", identified=True)
        with pytest.raises(StoreError, match="may not add operators"):
            other.add_operator("eve", PASSWORD, "admin")
        # the records a researcher gets carry no identity at all
        assert "Secret" not in repr(other.patients()) and "H123" not in repr(other.patients())
        other.login("nurse", PASSWORD)
        assert other.identity(p).hospital_number == "H123"
        with pytest.raises(StoreError, match="may not read the audit"):
            other.audit()
    ev = study.audit(entity_id=p.id)
    assert any(
        e.action == "view" and e.entity_type == "identity" and e.username == "nurse" for e in ev
    )
    fails = [e for e in study.audit() if e.action == "login-failed"]
    assert fails and fails[0].detail["username"] == "researcher"


def test_first_operator_and_validation(tmp_path, profile):
    s = Study.create(tmp_path / "s")
    assert not s.has_operators()
    with pytest.raises(StoreError, match="first operator"):
        s.add_operator("kim", PASSWORD, "nurse")
    with pytest.raises(InputError, match="at least 8"):
        s.add_operator("boss", "short", "admin")
    s.add_operator("boss", PASSWORD, "admin")
    with pytest.raises(StoreError, match="log in"):
        s.find_or_create_patient("X")
    s.login("boss", PASSWORD)
    with pytest.raises(InputError, match="pseudonym"):
        s.find_or_create_patient("Jane Roe")
    p = s.find_or_create_patient("P1")
    with pytest.raises(InputError, match="visit kind"):
        s.add_visit(p, "pre_op")
    with pytest.raises(InputError, match="not a date"):
        s.add_visit(p, "pre-op", "31/12/2026")
    with pytest.raises(StoreError, match="not in study"):
        s.add_visit("0" * 32, "pre-op")
    with pytest.raises(InputError, match="either shot"):
        s.add_capture(s.add_visit(p, "pre-op"))
    s.close()


def test_identity_never_in_file_names(study, profile, tmp_path):
    p = study.find_or_create_patient(
        "BCT-0008", Identity(name="Zyxwvuts", hospital_number="MRN998877")
    )
    c = study.add_capture(study.add_visit(p, "pre-op"), fake_shot(), profile)
    study.add_reconstruction(c, b"m", params={})
    for path in study.archive.root.rglob("*"):
        assert "Zyxwvuts" not in str(path) and "MRN998877" not in str(path)
        if path.is_file():
            data = path.read_bytes()
            assert b"Zyxwvuts" not in data and b"MRN998877" not in data


def test_calibration(study, profile, tmp_path):
    cal = tiny_calibration()
    k = study.add_calibration(cal, label="rig A")
    assert study.add_calibration(cal) == k
    path = tmp_path / "cal.json"
    cal.save(path)
    k2 = study.add_calibration(path)
    assert study.load_calibration(k2).id == cal.id
    assert {x.id for x in study.calibrations()} == {k.id, k2.id}
    c = study.add_capture(
        study.add_visit(study.find_or_create_patient("C1"), "pre-op"),
        fake_shot(),
        profile,
        calibration=k,
    )
    assert c.calibration_id == k.id
    assert study.result_key(c, {}, calibration=k) != study.result_key(c, {})
    r = study.add_reconstruction(c, b"m", params={}, calibration=k)
    assert r.calibration_id == k.id
    assert study.verify().ok


def test_password_hashing(tmp_path, monkeypatch):
    """Production hashing is argon2id at OWASP's minimum; hashes made with other settings
    are upgraded at the next successful login; the plain password is stored nowhere."""
    import bctscan.store._auth as st

    real = st._real_hasher
    h = real().hash("x" * 10)
    assert h.startswith("$argon2id$") and "m=19456,t=2,p=1" in h
    s = Study.create(tmp_path / "s")  # created with the cheap test hasher
    s.add_operator("boss", PASSWORD, "admin")
    monkeypatch.setattr(st, "_hasher", real)
    s.login("boss", PASSWORD)
    from sqlalchemy import select

    from bctscan.store._models import OperatorRow

    stored = s._tx(lambda x: x.scalar(select(OperatorRow.password_hash)), write=False)
    assert "m=19456,t=2,p=1" in stored and PASSWORD not in stored
    s.logout()
    s.login("boss", PASSWORD)
    assert (tmp_path / "s" / "study.sqlite").read_bytes().find(PASSWORD.encode()) == -1
    s.close()


def test_postgres_archive_is_recorded(pg_url, tmp_path, profile):
    with pytest.raises(StoreError, match="no archive folder"):
        Study.open(pg_url, create=True)
    with Study.open(pg_url, archive=tmp_path / "arch", create=True) as s:
        s.add_operator("admin", PASSWORD, "admin")
        assert "postgresql" in s.location
    with Study.open(pg_url) as s:  # a second client: the archive comes from the database
        assert s.archive.root == (tmp_path / "arch").resolve()
        s.login("admin", PASSWORD)
        s.add_capture(s.add_visit(s.find_or_create_patient("PG-1"), "pre-op"), fake_shot(), profile)
        assert s.verify().ok


def test_params_and_metrics_as_json(study, profile):
    import numpy as np
    from pydantic import BaseModel

    class Params(BaseModel):
        sigma: float = 2.0
        levels: tuple[int, int] = (1, 2)

    c = study.add_capture(
        study.add_visit(study.find_or_create_patient("J-1"), "pre-op"), fake_shot(), profile
    )
    r = study.add_reconstruction(
        c,
        b"m",
        params=Params(),
        metrics={
            "mean": np.float64(0.25),
            "nan": float("nan"),
            "arr": np.arange(3),
            "n": np.int32(4),
        },
    )
    got = study.reconstruction(r.id)
    assert got.params == {"sigma": 2.0, "levels": [1, 2]}
    assert got.metrics == {"mean": 0.25, "nan": None, "arr": [0, 1, 2], "n": 4}
    assert (
        study.result_key(c, Params())
        == r.key
        == study.result_key(c, {"levels": [1, 2], "sigma": 2.0})
    )
    with pytest.raises(InputError, match="cannot store value"):
        study.add_reconstruction(c, b"m2", params={"f": object()})
