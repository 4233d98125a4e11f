"""Both platform paths of directory fsync and lock files, run on Linux.

Windows cannot be reached from the test machines, so its behaviour is simulated at the one
boundary the code branches on: the module flags ``_WINDOWS`` (what ``os.name == "nt"``
sets) are patched, and ``os.open``/``os.close``/``os.rename``/``os.replace``/``os.unlink``
are wrapped to behave as Windows does for files bctscan opens with ``os.open`` (the lock
files):
an open file cannot be renamed or deleted, and a directory cannot be opened at all. A save,
a crashed save's recovery and verify must work under those rules and leave no lock file.
"""

from __future__ import annotations

import os
import stat
import sys

import pytest

import bctscan.rig._capture_folder as cf
import bctscan.store._archive as arch
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD, fake_shot


@pytest.fixture
def windows(monkeypatch):
    """Windows file semantics for os.open'ed files and directories (see module docstring)."""
    open_paths: dict[int, str] = {}
    real_open, real_close = os.open, os.close
    real_rename, real_replace, real_unlink = os.rename, os.replace, os.unlink

    def w_open(path, flags, mode=0o777, *, dir_fd=None):
        if dir_fd is not None or not sys._getframe(1).f_globals.get("__name__", "").startswith(
            "bctscan"
        ):
            return real_open(path, flags, mode, dir_fd=dir_fd)  # the standard library's own use
        p = os.path.abspath(path)
        if os.path.isdir(p):
            raise PermissionError(13, "Access is denied (a directory cannot be opened)", p)
        fd = real_open(path, flags, mode)
        open_paths[fd] = p
        return fd

    def w_close(fd):
        open_paths.pop(fd, None)
        real_close(fd)

    def busy(p):
        return os.path.abspath(p) in open_paths.values()

    def w_rename(src, dst, **kw):
        if busy(src):
            raise PermissionError(
                13, "The process cannot access the file because it is being used", str(src)
            )
        return real_rename(src, dst, **kw)

    def w_replace(src, dst, **kw):
        if busy(src) or busy(dst):
            raise PermissionError(
                13, "The process cannot access the file because it is being used", str(src)
            )
        return real_replace(src, dst, **kw)

    def w_unlink(p, **kw):
        if busy(p):
            raise PermissionError(
                13, "The process cannot access the file because it is being used", str(p)
            )
        return real_unlink(p, **kw)

    monkeypatch.setattr(arch, "_WINDOWS", True)
    monkeypatch.setattr(cf, "_WINDOWS", True)
    monkeypatch.setattr(os, "open", w_open)
    monkeypatch.setattr(os, "close", w_close)
    monkeypatch.setattr(os, "rename", w_rename)
    monkeypatch.setattr(os, "replace", w_replace)
    monkeypatch.setattr(os, "unlink", w_unlink)
    monkeypatch.setattr(os, "remove", w_unlink)
    return open_paths


def test_fsync_dir_posix_opens_the_directory_windows_does_not(tmp_path, monkeypatch):
    calls = []
    real_open = os.open
    monkeypatch.setattr(os, "open", lambda p, *a, **k: calls.append(p) or real_open(p, *a, **k))
    cf._fsync_dir(tmp_path)
    assert calls == [tmp_path]  # POSIX: the directory itself is fsynced
    calls.clear()
    monkeypatch.setattr(cf, "_WINDOWS", True)
    cf._fsync_dir(tmp_path)
    assert calls == []  # Windows: nothing opened (NTFS journals directory metadata)


def test_saves_and_recovery_work_under_windows_rules(tmp_path, profile, windows):
    s = Study.open(tmp_path / "study", create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    v = s.add_visit(s.find_or_create_patient("WIN-1"), "pre-op", "2026-01-01")
    c = s.add_capture(v, fake_shot(1), profile)
    s.add_reconstruction(c, b"ply\nend_header\n", params={})
    pending = s.archive.root / arch.PENDING
    assert [p.name for p in pending.iterdir() if p.suffix in (".lock", ".locking")] == []

    # a writer that died after placing its folder: its lock file stays, unlocked
    put = s.archive.put("capture")
    put.__enter__()
    assert (pending / f"{put.token}.lock").exists() and not (
        pending / f"{put.token}.locking"
    ).exists()
    (put.stage / "x").mkdir()
    (put.stage / "x" / "f.txt").write_bytes(b"orphan")
    put.place(put.stage / "x", "captures", "ab" * 32)
    put._release()  # the process is gone: the kernel closed its handle
    assert not windows or all(not p.endswith(".lock") for p in windows.values())
    s.close()
    s = Study.open(tmp_path / "study")
    assert s.recovery.moved_to_lost_found == [f"captures/{'ab' * 32}"]
    assert [p.name for p in pending.iterdir() if p.suffix == ".lock"] == []
    rep = s.verify()
    assert rep.ok, rep.problems
    assert stat.S_IMODE((c.path / "left.jpg").stat().st_mode) & 0o222 == 0
    s.close()
