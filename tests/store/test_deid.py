"""De-identified export (DICOM PS3.15 Annex E, Basic profile, modified dates): not one byte of
the patient's identity, notes, camera serials, EXIF fields or real dates is left anywhere in
the zip (every member decompressed, and the zip itself), while the pixels decode identically,
intervals between visits are kept, and the zip imports and verifies elsewhere."""

from __future__ import annotations

import datetime as dt
import io
import json
import sqlite3
import zipfile

import numpy as np
import pytest
from PIL import Image, PngImagePlugin

from bctscan.calib._format import StereoCalibration
from bctscan.errors import StoreError
from bctscan.rig._devices import Frame
from bctscan.rig._profile import CameraSpec, RigProfile
from bctscan.rig._rig import StereoShot
from bctscan.store import Identity, Study
from bctscan.store._clean import clean_jpeg, clean_png, clean_tiff
from bctscan.store._deid import random_offset
from tests.store.store_helpers import PASSWORD

NAME, PHONE, HOSPITAL_NO = "Mary Smith", "0612345678", "HN-7734521"
BIRTH = dt.date(1961, 5, 2)
SERIAL_L, SERIAL_R, BODY_SERIAL = "CAMSERIAL-0042L", "CAMSERIAL-0042R", "BODY-99887766"
OWNER, RIG = "Dr Jones Clinic", "Room 3 Hospital Xanadu"
# more than 365 days apart (the largest shift), so a shifted date never equals a real one
V1 = dt.datetime(2023, 1, 10, 10, 2, 33, tzinfo=dt.UTC)
V2 = dt.datetime(2024, 6, 20, 14, 45, 1, tzinfo=dt.UTC)


def _jpeg_with_exif(seed: int, when: dt.datetime) -> bytes:
    """A real JPEG with EXIF written by Pillow's EXIF writer, and a COM comment."""
    rng = np.random.default_rng(seed)
    img = Image.fromarray(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
    exif = img.getexif()
    exif[0x013B] = NAME  # Artist
    exif[0x010E] = f"{NAME} {PHONE} left side"  # ImageDescription
    exif[0x0132] = when.strftime("%Y:%m:%d %H:%M:%S")  # DateTime
    sub = exif.get_ifd(0x8769)
    sub[0x9003] = when.strftime("%Y:%m:%d %H:%M:%S")  # DateTimeOriginal
    sub[0xA430] = OWNER  # CameraOwnerName
    sub[0xA431] = BODY_SERIAL  # BodySerialNumber
    buf = io.BytesIO()
    img.save(buf, "JPEG", exif=exif, quality=90, comment=f"{NAME} {when:%d/%m/%Y}".encode())
    return buf.getvalue()


def _shot(seed: int, when: dt.datetime) -> StereoShot:
    t = when.timestamp()
    return StereoShot(
        Frame(_jpeg_with_exif(seed, when), ".jpg", t, SERIAL_L, 0.01, 200, extra={"owner": OWNER}),
        Frame(_jpeg_with_exif(seed + 1, when), ".jpg", t + 0.002, SERIAL_R, 0.01, 200),
        None,
        0.002,
    )


def _calibration() -> StereoCalibration:
    K = np.array([[800.0, 0, 32], [0, 800.0, 24], [0, 0, 1]])
    P1 = np.hstack([K, np.zeros((3, 1))])
    P2 = np.hstack([K, np.array([[-320000.0], [0], [0]])])
    return StereoCalibration(
        (64, 48),
        K,
        np.zeros(5),
        K,
        np.zeros(5),
        np.eye(3),
        np.array([-400.0, 0, 0]),
        np.eye(3),
        np.eye(3),
        P1,
        P2,
        np.eye(4),
        0.31,
        views_used=[f"IMG_{V1:%Y%m%d}_0930.jpg"],
        views_rejected=[f"IMG_{V1:%Y%m%d}_0931.jpg: board not found"],
        created=(V1 - dt.timedelta(hours=1)).isoformat(),
    )


@pytest.fixture
def filled(study, tmp_path):
    profile = RigProfile(
        name=RIG, left=CameraSpec(serial=SERIAL_L), right=CameraSpec(serial=SERIAL_R), side=None
    )
    p = study.find_or_create_patient(
        "BCT-0042", Identity(name=NAME, birth_date=BIRTH, hospital_number=HOSPITAL_NO)
    )
    v1 = study.add_visit(p, "pre-op", V1.date(), notes=f"{NAME}, phone {PHONE}")
    v2 = study.add_visit(p, "post-op", V2.date(), notes="fine")
    cal = study.add_calibration(_calibration(), label=f"{RIG} {V1:%Y-%m-%d}")
    c1 = study.add_capture(v1, _shot(1, V1), profile, calibration=cal, meta={"patient": NAME})
    c2 = study.add_capture(v2, _shot(3, V2), profile, calibration=cal)
    ply = (
        f"ply\nformat ascii 1.0\ncomment {NAME} {V1:%Y-%m-%d}\nelement vertex 1\nproperty float x\n"
        f"property float y\nproperty float z\nend_header\n1 2 3\n"
    ).encode()
    study.add_reconstruction(c1, ply, params={"s": 1}, metrics={"coverage": 0.9}, calibration=cal)
    return p, (v1, v2), (c1, c2)


def _date_forms(d: dt.date) -> list[str]:
    return [
        d.strftime(f)
        for f in (
            "%Y-%m-%d",
            "%Y:%m:%d",
            "%Y%m%d",
            "%d/%m/%Y",
            "%m/%d/%Y",
            "%d.%m.%Y",
            "%d-%m-%Y",
            "%Y/%m/%d",
        )
    ]


def _all_bytes(path) -> list[tuple[str, bytes]]:
    out = [("<zip file>", path.read_bytes())]
    with zipfile.ZipFile(path) as zf:
        out += [(n, zf.read(n)) for n in zf.namelist()]
    return out


def test_deidentified_export_leaves_nothing_identifying(study, filled, tmp_path, other):
    p, (v1, v2), (c1, c2) = filled
    out = tmp_path / "deid.zip"
    study.export(out, patients=[p])

    needles = [
        NAME,
        PHONE,
        HOSPITAL_NO,
        SERIAL_L,
        SERIAL_R,
        "CAMSERIAL",
        BODY_SERIAL,
        OWNER,
        RIG,
        "Xanadu",
        str(int(V1.timestamp())),
        str(int(V2.timestamp())),
    ]
    today = dt.datetime.now(dt.UTC).date()
    for d in (V1.date(), V2.date(), BIRTH, today, (V1 - dt.timedelta(hours=1)).date()):
        needles += _date_forms(d)
    blobs = _all_bytes(out)
    assert len(blobs) > 5
    for name, data in blobs:
        for n in needles:
            for enc in ("utf-8", "utf-16-le", "utf-16-be"):
                assert n.encode(enc) not in data, f"{n!r} ({enc}) found in {name}"

    with zipfile.ZipFile(out) as zf:
        m = json.loads(zf.read("manifest.json"))
        exported = {n: zf.read(n) for n in zf.namelist() if n.endswith("left.jpg")}
    assert m["identified"] is False and m["identities"] == [] and m["exported_at"] is None
    assert all(v["notes"] is None for v in m["visits"])
    rep = m["deidentification"]
    assert "Annex E" in rep["profile"] and rep["options"] == [
        "Retain Longitudinal Temporal Information with Modified Dates Option"
    ]
    assert rep["removed"]["visit notes"] == 2 and rep["removed"]["capture meta fields"] == 1
    assert rep["changed"]["device ids replaced"] >= 4
    assert any(
        "APP1 EXIF" in v and "COM comment" in v for v in rep["image_metadata_removed"].values()
    )

    # pixels bit-identical, all metadata gone
    src = {
        c1.sha256: study.read_capture_file(c1, "left"),
        c2.sha256: study.read_capture_file(c2, "left"),
    }
    src_pixels = sorted(np.asarray(Image.open(io.BytesIO(b))).tobytes() for b in src.values())
    out_pixels = sorted(np.asarray(Image.open(io.BytesIO(b))).tobytes() for b in exported.values())
    assert src_pixels == out_pixels
    for b in exported.values():
        im = Image.open(io.BytesIO(b))
        assert len(im.getexif()) == 0 and not (
            {"exif", "comment", "icc_profile", "jfif"} & set(im.info)
        )

    # intervals kept, dates moved by whole days
    dates = {v["id"]: dt.date.fromisoformat(v["date"]) for v in m["visits"]}
    assert dates[v2.id] - dates[v1.id] == v2.date - v1.date
    shift = (dates[v1.id] - v1.date).days
    assert 1 <= abs(shift) <= 365
    caps = {c["id"]: dt.datetime.fromisoformat(c["captured_at"]) for c in m["captures"]}
    cap1 = caps[c1.id] if caps[c1.id].tzinfo else caps[c1.id].replace(tzinfo=dt.UTC)
    assert cap1 - V1 == dt.timedelta(days=shift)

    # the secret stays in the source study, the same on the next export
    con = (
        sqlite3.connect(study.url.removeprefix("sqlite:///"))
        if study.url.startswith("sqlite")
        else None
    )
    if con is not None:
        key, offset = con.execute(
            "SELECT hmac_key, (SELECT day_offset FROM deid_secret WHERE scope = ?) "
            "FROM deid_secret WHERE scope = 'study'",
            (p.id,),
        ).fetchone()
        con.close()
        assert offset == shift and all(key.encode() not in data for _, data in blobs)
    study.export(tmp_path / "again.zip", patients=[p])
    with zipfile.ZipFile(tmp_path / "again.zip") as zf:
        m2 = json.loads(zf.read("manifest.json"))
    assert {v["id"]: v["date"] for v in m2["visits"]} == {v["id"]: v["date"] for v in m["visits"]}
    assert sorted(c["sha256"] for c in m2["captures"]) == sorted(c["sha256"] for c in m["captures"])

    # imports elsewhere and verifies
    res = other.import_zip(out)
    assert (res.patients, res.visits, res.captures, res.reconstructions, res.calibrations) == (
        1,
        2,
        2,
        1,
        1,
    )
    rep = other.verify()
    assert rep.ok, rep.problems
    q = other.find_patient("BCT-0042")
    w1, w2 = other.visits(q)
    assert w2.date - w1.date == v2.date - v1.date and w1.notes is None
    assert other.identity(q) == Identity()
    (d1,) = other.captures(w1)
    folder = other.capture_folder(d1)
    assert folder.profile().left.serial.startswith("dev-")
    assert np.array_equal(folder.read("left", grey=False).shape, (48, 64, 3))
    other.load_calibration(d1.calibration_id)


def test_notes_only_when_asked_and_identified_only_for_admins(study, filled, tmp_path, location):
    p, (v1, _), _ = filled
    study.export(tmp_path / "notes.zip", patients=[p], include_notes=True)
    with zipfile.ZipFile(tmp_path / "notes.zip") as zf:
        m = json.loads(zf.read("manifest.json"))
    assert f"{NAME}, phone {PHONE}" in [v["notes"] for v in m["visits"]]
    assert m["deidentification"]["notes"].startswith("included")
    assert any(e.action == "export" and e.detail.get("notes") for e in study.audit())
    loc, archive = location
    with Study.open(loc, archive=archive) as s:
        s.login("nurse", PASSWORD)
        with pytest.raises(StoreError, match="may not export identifying"):
            s.export(tmp_path / "id.zip", identified=True)


def test_an_image_that_cannot_be_cleaned_refuses_the_export(study, tmp_path, profile):
    p = study.find_or_create_patient("RAW-1")
    v = study.add_visit(p, "pre-op", "2026-01-01")
    raw = Frame(b"II*\x00 raw sensor data with owner Mary Smith", ".cr2", 1.7e9, "S1")
    study.add_capture(v, StereoShot(raw, raw, None, 0.0), profile)
    with pytest.raises(StoreError, match=r"cannot export capture .* de-identified: left.cr2"):
        study.export(tmp_path / "x.zip", patients=[p])
    assert not (tmp_path / "x.zip").exists()
    study.export(tmp_path / "id.zip", patients=[p], identified=True)  # the admin's own copy works


def test_png_and_tiff_lose_their_text_keep_their_pixels():
    rng = np.random.default_rng(5)
    img = Image.fromarray(rng.integers(0, 256, (20, 30, 3), dtype=np.uint8))
    info = PngImagePlugin.PngInfo()
    info.add_text("Author", NAME)
    info.add_itxt("Comment", f"{PHONE} {V1:%Y-%m-%d}")
    buf = io.BytesIO()
    img.save(buf, "PNG", pnginfo=info)
    new, removed = clean_png(buf.getvalue())
    assert NAME.encode() not in new and PHONE.encode() not in new and "PNG tEXt chunk" in removed
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(new))), np.asarray(img))

    grey = Image.fromarray(rng.integers(0, 65535, (20, 30), dtype=np.uint16))
    buf = io.BytesIO()
    grey.save(
        buf, "TIFF", tiffinfo={270: f"{NAME} {PHONE}", 315: NAME, 306: f"{V1:%Y:%m:%d %H:%M:%S}"}
    )
    assert NAME.encode() in buf.getvalue()
    new, _ = clean_tiff(buf.getvalue())
    assert NAME.encode() not in new and f"{V1:%Y:%m:%d}".encode() not in new
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(new))), np.asarray(grey))


def test_jpeg_rewrite_copies_the_scan_and_drops_trailers():
    data = _jpeg_with_exif(9, V1) + b"trailing maker data " + NAME.encode()
    new, removed = clean_jpeg(data)
    assert NAME.encode() not in new and any("after the end" in r for r in removed)
    a, b = Image.open(io.BytesIO(data)), Image.open(io.BytesIO(new))
    assert np.array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ValueError):
        clean_jpeg(b"\xff\xd8 not segments")


def test_offsets_are_whole_days_never_zero():
    seen = {random_offset() for _ in range(3000)}
    assert 0 not in seen and min(seen) >= -365 and max(seen) <= 365
    assert min(seen) < -300 and max(seen) > 300


def test_cli_export_notes_flag_and_imported_history_marker(tmp_path, capsys, monkeypatch, profile):
    from bctscan.cli import main

    folder, other = tmp_path / "study", tmp_path / "other"
    s = Study.open(folder, create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    s.add_visit(s.find_or_create_patient("CLI-9"), "pre-op", "2026-02-01", notes="call back")
    s.close()
    o = Study.open(other, create=True)
    o.add_operator("admin", PASSWORD, "admin")
    o.close()
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    for flag, notes in (([], None), (["--include-notes"], "call back")):
        out = tmp_path / f"x{len(flag)}.zip"
        assert main(["store", "export", "--store", str(folder), "-o", str(out), *flag]) == 0
        assert "de-identified" in capsys.readouterr().out
        with zipfile.ZipFile(out) as zf:
            assert [v["notes"] for v in json.loads(zf.read("manifest.json"))["visits"]] == [notes]
    assert main(["store", "import", "--store", str(other), str(tmp_path / "x1.zip")]) == 0
    assert main(["store", "list", "audit", "--store", str(other)]) == 0
    assert "imported history of study" in capsys.readouterr().out
