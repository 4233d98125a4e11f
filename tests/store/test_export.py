"""Export a patient or a study as a zip (manifest + checksums, de-identified by default) and
import it elsewhere with the same IDs."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import zipfile

import pytest

from bctscan.errors import StoreError
from bctscan.store import Identity, Study
from tests.store.store_helpers import PASSWORD, fake_shot

NAME, MRN = "Ottilie Quenby", "MRN-55501"
PLY = b"ply\nformat ascii 1.0\ncomment made at Ottilie's home\nelement vertex 0\nend_header\n"


def _fill(study, profile, tmp_path):
    p1 = study.find_or_create_patient(
        "EX-1", Identity(name=NAME, birth_date=dt.date(1955, 4, 3), hospital_number=MRN)
    )
    p2 = study.find_or_create_patient("EX-2", Identity(name="Other Person"))
    v = study.add_visit(p1, "pre-op", "2026-02-01")
    c = study.add_capture(v, fake_shot(1, side=True), profile, qa={"ok": True})
    r = study.add_reconstruction(c, PLY, params={"s": 1}, metrics={"coverage": 0.9})
    study.add_capture(study.add_visit(p2, "post-op"), fake_shot(2), profile)
    return p1, p2, v, c, r


def test_export_patient_deidentified_and_import(study, profile, tmp_path, other):
    p1, p2, v, c, r = _fill(study, profile, tmp_path)
    out = study.export(tmp_path / "ex1.zip", patients=[p1])
    assert (out.patients, out.visits, out.captures, out.reconstructions) == (1, 1, 1, 1)
    raw = (tmp_path / "ex1.zip").read_bytes()
    with zipfile.ZipFile(tmp_path / "ex1.zip") as zf:
        names = zf.namelist()
        manifest = json.loads(zf.read("manifest.json"))
        sums = dict(
            reversed(line.split("  ")) for line in zf.read("checksums.sha256").decode().splitlines()
        )
        for name in names:
            if name != "checksums.sha256":
                assert hashlib.sha256(zf.read(name)).hexdigest() == sums[name]
        blob = b"".join(zf.read(n) for n in names)
    assert manifest["identified"] is False and manifest["identities"] == []
    assert NAME.encode() not in raw and MRN.encode() not in raw and NAME.encode() not in blob
    assert "EX-2" not in json.dumps(manifest)
    assert not any(NAME in n or MRN in n for n in names)

    res = other.import_zip(tmp_path / "ex1.zip")
    assert (res.patients, res.visits, res.captures, res.reconstructions) == (1, 1, 1, 1)
    q = other.find_patient("EX-1")
    assert q.id == p1.id
    assert other.identity(q) == Identity()  # nothing identifying came along
    (v2,) = other.visits(q)
    assert v2.id == v.id and v2.date != v.date  # de-identified: shifted by whole days
    assert abs((v2.date - v.date).days) <= 365
    (c2,) = other.captures(v2)
    assert c2.id == c.id and c2.qa == {"ok": True} and set(c2.files) == set(c.files)
    assert c2.sha256 != c.sha256  # capture.json rewritten (serials, times): a new content address
    (r2,) = other.reconstructions(c2)
    assert r2.id == r.id and r2.key != r.key and b"Ottilie" not in other.mesh_bytes(r2)
    assert other.verify().ok
    # importing again changes nothing
    again = other.import_zip(tmp_path / "ex1.zip")
    assert again.captures == 0 and again.skipped == 4
    assert any(e.action == "export" and e.entity_id == p1.id for e in study.audit())
    assert any(e.action == "import" for e in other.audit())


def test_identified_export_needs_admin(study, profile, tmp_path, other, location):
    p1, *_ = _fill(study, profile, tmp_path)
    loc, archive = location
    with Study.open(loc, archive=archive) as s:
        s.login("nurse", PASSWORD)
        with pytest.raises(StoreError, match="may not export identifying"):
            s.export(tmp_path / "x.zip", identified=True)
        s.export(tmp_path / "deid.zip")  # a nurse may export de-identified
        with pytest.raises(StoreError, match="may not import"):
            s.import_zip(tmp_path / "deid.zip")
    study.export(tmp_path / "all.zip", identified=True)
    res = other.import_zip(tmp_path / "all.zip")
    assert res.patients == 2
    assert other.identity(other.find_patient("EX-1")).name == NAME
    assert other.verify().ok
    # identified: everything byte for byte, same content addresses and keys
    (c,) = study.captures(study.visits(p1)[0])
    (c2,) = other.captures(other.visits(p1.id)[0])
    assert c2.sha256 == c.sha256 and c2.files == c.files
    assert other.read_capture_file(c2, "side") == study.read_capture_file(c, "side")
    assert other.mesh_bytes(other.reconstructions(c2)[0]) == PLY
    assert any(e.action == "export" and e.detail.get("identified") for e in study.audit())


def test_tampered_or_conflicting_import_is_refused(study, profile, tmp_path, other):
    _fill(study, profile, tmp_path)
    study.export(tmp_path / "all.zip")
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(tmp_path / "all.zip") as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename.endswith("left.jpg"):
                data = data[:-3] + b"xyz"
            dst.writestr(item, data)
    with pytest.raises(StoreError, match="altered"):
        other.import_zip(bad)
    assert other.patients() == []
    other.find_or_create_patient("EX-1")  # same study ID, another patient
    with pytest.raises(StoreError, match="collides"):
        other.import_zip(tmp_path / "all.zip")
    assert [p.study_id for p in other.patients()] == ["EX-1"]
    assert other.verify().ok
    with pytest.raises(StoreError, match="not a readable zip"):
        (tmp_path / "junk.zip").write_bytes(b"junk")
        other.import_zip(tmp_path / "junk.zip")


def test_export_refuses_altered_archive(study, profile, tmp_path):
    _, _, _, c, _ = _fill(study, profile, tmp_path)
    (c.path / "left.jpg").chmod(0o644)
    (c.path / "left.jpg").write_bytes(b"tampered")
    with pytest.raises(StoreError, match="altered"):
        study.export(tmp_path / "x.zip")
    assert not (tmp_path / "x.zip").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".partial")] == []
