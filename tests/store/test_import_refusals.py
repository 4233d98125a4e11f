"""Crafted export zips are refused whole, in one line naming the entry, before anything is
written: parent-folder, absolute, backslash and drive-letter paths, symbolic links, overlong
names, and content addresses or result keys that are paths (the attacker computes every
checksum, so only the names can give them away)."""

from __future__ import annotations

import pytest

from bctscan.errors import StoreError
from tests.store.store_helpers import fake_shot
from tests.store.test_hardening import _rewrite

PLY = b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n"


@pytest.fixture
def export_zip(study, profile, tmp_path):
    p = study.find_or_create_patient("IR-1")
    c = study.add_capture(study.add_visit(p, "pre-op", "2026-02-01"), fake_shot(1), profile)
    study.add_reconstruction(c, PLY, params={"k": 1})
    out = tmp_path / "good.zip"
    study.export(out, patients=[p])
    return out


def _tree(root):
    return sorted((str(p.relative_to(root)), p.stat().st_size) for p in root.rglob("*"))


def _refused(other, tmp_path, bad, pattern):
    before = _tree(tmp_path)
    with pytest.raises(StoreError, match=pattern) as err:
        other.import_zip(bad)
    assert "\n" not in str(err.value) and "nothing was imported" in str(err.value)
    after = _tree(tmp_path)
    assert after == before  # nothing written anywhere, the other study included
    assert other.find_patient("IR-1") is None and other.verify().ok
    return str(err.value)


@pytest.mark.parametrize(
    "evil",
    [
        "../evil.pth",
        "files/../../evil.pth",
        "/abs/evil.pth",
        "files\\..\\evil.pth",
        "C:evil.pth",
        "C:/Windows/evil.pth",
        "c:\\evil.pth",
    ],
)
def test_escaping_names_are_refused(export_zip, other, tmp_path, evil):
    bad = _rewrite(export_zip, tmp_path / "bad.zip", extra={evil: b"x"})
    msg = _refused(other, tmp_path, bad, "zip entry")
    assert repr(evil) in msg


def test_symlink_member_is_refused(export_zip, other, tmp_path):
    bad = _rewrite(
        export_zip,
        tmp_path / "bad.zip",
        extra={"files/link.jpg": b"/etc/passwd"},
        symlink="files/link.jpg",
    )
    assert "'files/link.jpg'" in _refused(other, tmp_path, bad, "symbolic link")


def test_overlong_name_is_refused(export_zip, other, tmp_path):
    long = "files/" + "a" * 300 + ".jpg"
    bad = _rewrite(export_zip, tmp_path / "bad.zip", extra={long: b"x"})
    assert "overlong name" in _refused(other, tmp_path, bad, "overlong")


def test_reconstruction_key_with_a_slash_is_refused(export_zip, other, tmp_path):
    def edit(m):
        m["reconstructions"][0]["key"] = "ab/" + "c" * 61

    bad = _rewrite(export_zip, tmp_path / "bad.zip", manifest_edit=edit)
    msg = _refused(other, tmp_path, bad, "invalid key")
    assert "'ab/" in msg and "reconstruction" in msg
