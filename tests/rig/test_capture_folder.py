"""write_capture / CaptureFolder: atomic, never overwritten, read-only, verifiable."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

import bctscan.rig._capture_folder as cf
from bctscan.errors import InputError
from bctscan.io import encode_image
from bctscan.rig import CaptureFolder, Frame, RigProfile, StereoShot, write_capture


def _frame(value: int, serial: str, suffix: str = ".jpg") -> Frame:
    img = np.full((20, 30), value, np.uint8)
    return Frame(
        data=encode_image(img, suffix),
        suffix=suffix,
        timestamp=1000.0 + value / 1000,
        serial=serial,
        exposure_s=1 / 60,
        iso=200,
        extra={"n": value},
    )


@pytest.fixture
def shot():
    return StereoShot(_frame(10, "L"), _frame(200, "R"), _frame(99, "S", ".png"), skew_s=0.19)


def _listing(d):
    return sorted(p.name for p in d.iterdir())


def test_written_capture_has_the_layout_and_reads_back(tmp_path, shot):
    dest = tmp_path / "caps" / "visit1"
    cap = write_capture(
        dest,
        shot,
        RigProfile(),
        extra_files={"calib/board.json": b"{}"},
        meta={"operator": "nurse-3"},
    )
    assert isinstance(cap, CaptureFolder) and cap.path == dest
    assert _listing(dest) == [
        "calib",
        "capture.json",
        "left.jpg",
        "rig.json",
        "right.jpg",
        "side.png",
    ]
    assert _listing(dest.parent) == ["visit1"], "no temporary folder left behind"
    assert cap.left_path.read_bytes() == shot.left.data, "files exactly as the camera delivered"
    assert cap.side_path == dest / "side.png"
    assert cap.profile() == RigProfile()
    assert cap.skew_s == pytest.approx(0.19)
    assert cap.meta["meta"] == {"operator": "nurse-3"}
    assert cap.frames["left"]["serial"] == "L" and cap.frames["left"]["iso"] == 200
    assert int(cap.read("right")[0, 0]) in range(195, 206)
    assert cap.verify() == []
    again = CaptureFolder(dest)
    assert again.meta == cap.meta


def test_files_are_read_only(tmp_path, shot):
    cap = write_capture(tmp_path / "c", shot, RigProfile(), extra_files={"truth/t.bin": b"1"})
    for p in cap.path.rglob("*"):
        if p.is_file():
            assert p.stat().st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH) == 0, p


def test_refuses_to_overwrite(tmp_path, shot):
    dest = tmp_path / "c"
    write_capture(dest, shot, RigProfile())
    before = (dest / "capture.json").read_bytes()
    with pytest.raises(InputError, match="already exists; captures are never overwritten"):
        write_capture(dest, shot, RigProfile())
    assert (dest / "capture.json").read_bytes() == before
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="already exists"):
        write_capture(empty, shot, RigProfile())


def test_failure_mid_write_leaves_nothing(tmp_path, shot):
    """An extra file path that is refused after the images were written: nothing remains."""
    dest = tmp_path / "c"
    with pytest.raises(InputError, match="must be a relative path inside the capture"):
        write_capture(
            dest, shot, RigProfile(), extra_files={"calib/a.bin": b"a", "../escape.bin": b"x"}
        )
    assert not dest.exists()
    assert _listing(tmp_path) == [], "no .partial folder, no escaped file"


def test_io_error_mid_write_leaves_nothing(tmp_path, shot, monkeypatch):
    real = cf._write_synced
    calls = []

    def flaky(path, data):
        calls.append(path.name)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real(path, data)

    monkeypatch.setattr(cf, "_write_synced", flaky)
    with pytest.raises(OSError, match="No space left"):
        write_capture(tmp_path / "c", shot, RigProfile())
    assert _listing(tmp_path) == []


def test_crash_at_the_final_rename_leaves_nothing(tmp_path, shot, monkeypatch):
    seen = {}

    def rename(src, dst):
        seen["src"] = os.fspath(src)
        # before the rename the capture exists only under a hidden temporary name
        assert os.path.basename(seen["src"]).startswith(".c.") and seen["src"].endswith(".partial")
        assert set(os.listdir(src)) >= {"capture.json", "left.jpg", "right.jpg", "rig.json"}
        raise OSError("power cut")

    monkeypatch.setattr(cf.os, "rename", rename)
    with pytest.raises(OSError, match="power cut"):
        write_capture(tmp_path / "c", shot, RigProfile())
    assert seen and _listing(tmp_path) == []


def test_unserialisable_meta_leaves_nothing(tmp_path, shot):
    with pytest.raises(TypeError):
        write_capture(tmp_path / "c", shot, RigProfile(), meta={"when": object()})
    assert _listing(tmp_path) == []


@pytest.mark.parametrize("name", ["left.jpg", "capture.json", "rig.json", "side.png", "", "."])
def test_extra_file_may_not_replace_the_capture_itself(tmp_path, shot, name):
    with pytest.raises(InputError, match="extra capture file"):
        write_capture(tmp_path / "c", shot, RigProfile(), extra_files={name: b"sneaky"})
    assert _listing(tmp_path) == []


def _writable(p):
    p.chmod(p.stat().st_mode | stat.S_IWUSR)


def test_verify_detects_tampered_and_missing_files(tmp_path, shot):
    cap = write_capture(
        tmp_path / "c", shot, RigProfile(), extra_files={"calib/left_01.jpg": b"board"}
    )
    _writable(cap.right_path)
    cap.right_path.write_bytes(cap.right_path.read_bytes()[:-10] + b"0123456789")
    (cap.path / "calib" / "left_01.jpg").unlink()
    problems = cap.verify()
    assert len(problems) == 2
    assert any("right.jpg: altered (checksum mismatch)" in p for p in problems)
    assert any("calib/left_01.jpg: missing" in p for p in problems)


def test_verify_detects_a_changed_rig_profile(tmp_path, shot):
    cap = write_capture(tmp_path / "c", shot, RigProfile())
    p = cap.path / "rig.json"
    _writable(p)
    p.write_text(RigProfile(name="other").to_json())
    assert cap.verify() == [f"{p}: altered (checksum mismatch)"]


def test_not_a_capture_folder(tmp_path):
    with pytest.raises(InputError, match="is not a capture folder: capture.json is missing"):
        CaptureFolder(tmp_path)
    (tmp_path / "capture.json").write_text("{not json")
    with pytest.raises(InputError, match="capture.json is damaged"):
        CaptureFolder(tmp_path)
    (tmp_path / "capture.json").write_text(json.dumps({"no": "frames"}))
    with pytest.raises(InputError, match="damaged"):
        CaptureFolder(tmp_path)


def test_read_missing_role(tmp_path, shot):
    cap = write_capture(tmp_path / "c", StereoShot(shot.left, shot.right, None, 0.0), RigProfile())
    assert cap.side_path is None
    with pytest.raises(InputError, match="has no side image"):
        cap.read("side")


def test_a_capture_from_a_newer_bctscan_is_refused_with_what_to_do(tmp_path, shot):
    from bctscan.constants import CAPTURE_SCHEMA_VERSION

    folder = write_capture(tmp_path / "cap", shot, RigProfile())
    meta = folder.path / "capture.json"
    doc = json.loads(meta.read_text())
    assert doc["schema_version"] == CAPTURE_SCHEMA_VERSION
    doc["schema_version"] = CAPTURE_SCHEMA_VERSION + 1
    os.chmod(meta, stat.S_IWUSR | stat.S_IRUSR)  # captures are read-only
    meta.write_text(json.dumps(doc))
    with pytest.raises(InputError) as err:
        CaptureFolder(folder.path)
    msg = str(err.value)
    assert str(meta) in msg and "newer bctscan" in msg and "update bctscan" in msg
    doc.pop("schema_version")  # a capture from before versioning reads as version 1
    meta.write_text(json.dumps(doc))
    assert CaptureFolder(folder.path).frames
