"""The store against an attacker and a shared computer.

A crafted export cannot write outside the study: every path and name in the zip is checked
before anything is written, and the whole import is refused with one line naming the entry
(the attacker computes the checksums, so they do not help; these zips are valid otherwise).
A new study is readable by its owner only."""

from __future__ import annotations

import hashlib
import json
import zipfile

import pytest

from bctscan.errors import StoreError
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD, fake_shot


@pytest.fixture
def export_zip(study, profile, tmp_path):
    p = study.find_or_create_patient("ZS-1")
    v = study.add_visit(p, "pre-op", "2026-02-01")
    study.add_capture(v, fake_shot(1), profile)
    out = tmp_path / "good.zip"
    study.export(out, patients=[p])
    return out


def _rewrite(src, dest, *, rename=None, extra=None, manifest_edit=None, symlink=None):
    """Copy an export, changing entries; recompute checksums and manifest as an attacker would."""
    with zipfile.ZipFile(src) as zf:
        entries = {n: zf.read(n) for n in zf.namelist() if n != "checksums.sha256"}
    manifest = json.loads(entries.pop("manifest.json"))
    for old, new in (rename or {}).items():
        entries[new] = entries.pop(old)
        manifest["files"][new] = manifest["files"].pop(old)
    for name, data in (extra or {}).items():
        entries[name] = data
        manifest["files"][name] = hashlib.sha256(data).hexdigest()
    if manifest_edit:
        manifest_edit(manifest)
    entries["manifest.json"] = json.dumps(manifest).encode()
    sums = "".join(f"{hashlib.sha256(d).hexdigest()}  {n}\n" for n, d in entries.items())
    with zipfile.ZipFile(dest, "w") as zf:
        for n, d in entries.items():
            info = zipfile.ZipInfo(n)
            if symlink == n:
                info.external_attr = 0o120777 << 16
            zf.writestr(info, d)
        zf.writestr("checksums.sha256", sums)
    return dest


@pytest.mark.parametrize(
    "evil",
    [
        "../../evil.pth",
        "/tmp/evil.pth",
        "files/../../evil.pth",
        "C:/evil.pth",
        "files\\..\\evil.pth",
        "files//x",
        "./files/x",
    ],
)
def test_zip_entry_escaping_the_stage_is_refused(export_zip, other, tmp_path, evil):
    bad = _rewrite(
        export_zip, tmp_path / "bad.zip", extra={evil: b"import os  # would run at start-up\n"}
    )
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with pytest.raises(StoreError, match=r"unsafe path|zip entry"):
        other.import_zip(bad)
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert [p for p in after if p not in before] == []  # nothing written anywhere
    assert not (tmp_path.parent / "evil.pth").exists()
    assert other.find_patient("ZS-1") is None


def test_capture_file_path_in_the_manifest_is_checked(export_zip, other, tmp_path):
    def edit(m):
        m["capture_files"][0]["relpath"] = "../../../evil.pth"

    bad = _rewrite(export_zip, tmp_path / "bad.zip", manifest_edit=edit)
    with pytest.raises(StoreError, match="unsafe path '../../../evil.pth'"):
        other.import_zip(bad)
    assert other.find_patient("ZS-1") is None and other.verify().ok


def test_a_content_address_that_is_a_path_is_refused(export_zip, other, tmp_path):
    def edit(m):
        m["captures"][0]["sha256"] = "../../" + "a" * 58

    bad = _rewrite(export_zip, tmp_path / "bad.zip", manifest_edit=edit)
    with pytest.raises(StoreError, match="invalid sha256"):
        other.import_zip(bad)


def test_symlink_entries_are_refused(export_zip, other, tmp_path):
    bad = _rewrite(
        export_zip, tmp_path / "bad.zip", extra={"files/link": b"/etc/passwd"}, symlink="files/link"
    )
    with pytest.raises(StoreError, match="symbolic link"):
        other.import_zip(bad)


def test_the_untouched_export_still_imports(export_zip, other):
    res = other.import_zip(export_zip)
    assert res.captures == 1 and other.verify().ok


def test_a_new_study_is_for_its_owner_only(tmp_path):
    """POSIX: the study folder 0700 and the database 0600, so other local accounts can read
    neither identities nor images."""
    import os
    import stat as st

    if os.name != "posix":
        pytest.skip("POSIX permissions")
    s = Study.create(tmp_path / "private")
    s.add_operator("boss", PASSWORD, "admin")
    s.close()
    assert st.S_IMODE((tmp_path / "private").stat().st_mode) == 0o700
    assert st.S_IMODE((tmp_path / "private" / "study.sqlite").stat().st_mode) == 0o600
