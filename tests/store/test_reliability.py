"""Reliability: SIGKILL while saving, disk full while saving, two writers at once, tampering.

All on real SQLite files (and real PostgreSQL when ``BCTSCAN_TEST_POSTGRES_URL`` is set); the
database is never mocked.
"""

from __future__ import annotations

import errno
import json
import os
import random
import select
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from bctscan.errors import StoreError
from bctscan.store import Study
from bctscan.store._archive import PENDING, STAGING
from tests.store.store_helpers import _PROFILE, PASSWORD, fake_shot

PLY = b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n"


def _setup(loc, archive) -> None:
    with Study.create(loc, archive=archive) as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        s.add_operator("nurse", PASSWORD, "nurse")


# -- SIGKILL at random points ------------------------------------------------------------
def _child_saves_forever(loc, archive, wfd: int, seed: int) -> None:
    """Runs in the forked child: save captures (and some results) until killed."""
    try:
        s = Study.open(loc, archive=archive)
        s.login("nurse", PASSWORD)
        v = s.add_visit(s.find_or_create_patient(f"K-{seed % 4}"), "follow-up")
        os.write(wfd, b"ready\n")
        i = 0
        while True:
            c = s.add_capture(v, fake_shot(seed * 10000 + i, size=1500), _PROFILE, qa={"i": i})
            os.write(wfd, f"capture {c.id} {c.sha256}\n".encode())  # only after commit
            if i % 2 == 1:
                r = s.add_reconstruction(c, PLY + os.urandom(64), params={"i": i}, metrics={"n": i})
                os.write(wfd, f"recon {r.id} {r.mesh_sha256}\n".encode())
            i += 1
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        os.write(wfd, f"error {exc!r}\n".encode()[:500])
    finally:
        os._exit(0)


def _read_lines(fd: int, *, until: bytes | None, timeout: float) -> tuple[list[str], bool]:
    buf, seen, deadline = b"", False, time.monotonic() + timeout
    while True:
        wait = deadline - time.monotonic() if until else 0.0
        if until and wait <= 0:
            break
        r, _, _ = select.select([fd], [], [], max(wait, 0) if until else 5.0)
        if not r:
            break
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        buf += chunk
        if until and until in buf:
            seen = True
            break
    lines = buf.split(b"\n")
    return [ln.decode() for ln in lines[:-1]], seen  # a torn last line is dropped


EXEC_CHILD = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {helpers!r})
    from store_helpers import _PROFILE, PASSWORD, fake_shot
    from bctscan.store import Study
    loc, archive, seed = sys.argv[1], sys.argv[2] or None, int(sys.argv[3])
    s = Study.open(loc, archive=archive)
    s.login("nurse", PASSWORD)
    v = s.add_visit(s.find_or_create_patient(f"K-{{seed % 4}}"), "follow-up")
    print("ready", flush=True)
    i = 0
    while True:
        c = s.add_capture(v, fake_shot(seed * 10000 + i, size=1500), _PROFILE, qa={{"i": i}})
        print("capture", c.id, c.sha256, flush=True)
        if i % 2 == 1:
            r = s.add_reconstruction(
                c, b"ply" + os.urandom(64), params={{"i": i}}, metrics={{"n": i}}
            )
            print("recon", r.id, r.mesh_sha256, flush=True)
        i += 1
""")


def _start_child(mode: str, loc, archive, seed: int) -> tuple[int, int, subprocess.Popen | None]:
    """Start a saver; returns (pid, read fd, Popen or None)."""
    if mode == "fork":
        rfd, wfd = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - child
            os.close(rfd)
            _child_saves_forever(loc, archive, wfd, seed)
        os.close(wfd)
        return pid, rfd, None
    script = EXEC_CHILD.format(helpers=str(Path(__file__).parent))
    proc = subprocess.Popen(
        [sys.executable, "-c", script, loc, archive or "", str(seed)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    return proc.pid, proc.stdout.fileno(), proc


def _check_saved(s, caps: dict[str, str], recs: dict[str, str]) -> None:
    for cid, sha in caps.items():
        c = s.capture(cid)
        assert c.sha256 == sha
        s.capture_folder(c)  # checks every file's checksum
    for rid, sha in recs.items():
        r = s.reconstruction(rid)
        assert r.mesh_sha256 == sha and s.mesh_bytes(r)


@pytest.mark.slow  # 48 child processes killed: 40-90 s
@pytest.mark.parametrize(
    "backend,kills,mode", [("sqlite", 25, "fork"), ("postgres", 15, "fork"), ("sqlite", 8, "exec")]
)
def test_sigkill_while_saving(backend, kills, mode, tmp_path, request):
    """A child process saves captures in a loop and is SIGKILLed after a random delay, N
    times. Each time the study must open, verify clean, hold every capture the child
    reported saved (it prints the id only after the commit), intact, and show nothing
    half-saved. ``fork`` children are forked from the test process (already imported, so the
    50-kill loop stays fast); ``exec`` children are fresh interpreters (slow to start, so
    only a few). Either way each is a separate OS process killed with SIGKILL. (Forked
    children inherit the cheap test password hashing; exec'd ones use the real one.)
    """
    if mode == "fork" and threading.active_count() != 1:
        mode = "exec"  # forking a threaded process is unsafe; same test, slower children
    if backend == "sqlite":
        loc, archive = str(tmp_path / "study"), None
    else:
        loc, archive = request.getfixturevalue("pg_url"), str(tmp_path / "archive")
    _setup(loc, archive)
    rnd = random.Random(1234)
    saved_caps: dict[str, str] = {}
    saved_recs: dict[str, str] = {}
    stats = {
        "kills": 0,
        "killed_before_ready": 0,
        "reported_saved": 0,
        "lost_found": 0,
        "completed_bookkeeping": 0,
        "staging_removed": 0,
    }
    t0 = time.monotonic()
    for it in range(kills):
        pid, rfd, proc = _start_child(mode, loc, archive, it)
        early = rnd.random() < 0.1
        lines, ready = ([], False) if early else _read_lines(rfd, until=b"ready\n", timeout=60)
        time.sleep(rnd.uniform(0.0, 0.02) if early else rnd.uniform(0.0, 0.45))
        os.kill(pid, signal.SIGKILL)
        if proc is None:
            os.waitpid(pid, 0)
        else:
            proc.wait()
        stats["kills"] += 1
        more, _ = _read_lines(rfd, until=None, timeout=0)
        if proc is None:
            os.close(rfd)
        else:
            proc.stdout.close()
        lines += more
        errors = [ln for ln in lines if ln.startswith("error")]
        assert not errors, errors
        if not early and not ready:
            pytest.fail("child never got ready")
        stats["killed_before_ready"] += "ready" not in lines
        new_caps, new_recs = {}, {}
        for ln in lines:
            kind, *rest = ln.split()
            if kind == "capture":
                new_caps[rest[0]] = rest[1]
            elif kind == "recon":
                new_recs[rest[0]] = rest[1]
        saved_caps.update(new_caps)
        saved_recs.update(new_recs)

        with Study.open(loc, archive=archive) as s:
            rec = s.recovery
            stats["lost_found"] += len(rec.moved_to_lost_found)
            stats["completed_bookkeeping"] += rec.completed
            stats["staging_removed"] += rec.staging_removed
            assert rec.in_progress == 0
            assert list((s.archive.root / STAGING).iterdir()) == []
            assert list((s.archive.root / PENDING).iterdir()) == []
            report = s.verify()
            assert report.ok, report.format()
            assert all("lost+found" in d for d in report.debris), report.debris
            s.login("admin", PASSWORD)
            # this round's reported saves, read back through the checking API (verify above
            # has re-hashed every file of every earlier one; all are read back again at the end)
            _check_saved(s, new_caps, new_recs)
            # nothing half-saved is visible: every capture row is complete (verify), and
            # nothing in lost+found is listed
            visible = {c.sha256 for p in s.patients() for v in s.visits(p) for c in s.captures(v)}
            for lf in rec.moved_to_lost_found:
                assert lf.split("/")[1] not in visible
    stats["reported_saved"] = len(saved_caps)
    stats["reported_results"] = len(saved_recs)
    stats["seconds"] = round(time.monotonic() - t0, 1)
    with Study.open(loc, archive=archive) as s:
        s.login("admin", PASSWORD)
        _check_saved(s, saved_caps, saved_recs)
        assert s.verify().ok
        stats["captures_in_db"] = sum(len(s.captures(v)) for p in s.patients() for v in s.visits(p))
    print(f"\nSIGKILL loop ({backend}, {mode}): {json.dumps(stats)}")
    assert stats["captures_in_db"] >= stats["reported_saved"] > 0


# -- disk full --------------------------------------------------------------------------
def _enospc(*_a, **_k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("fail_at", range(1, 13))
def test_disk_full_during_capture(study, profile, monkeypatch, fail_at):
    """Disk full, as a MOCKED BOUNDARY: the test cannot fill a real disk without root
    mounts, so ``os.fsync`` is patched to raise OSError(ENOSPC) on its N-th call while a
    capture is saved (every fsync of the save: files, folders, bookkeeping; the database's
    own writes go through SQLite's C code and are real). Expected: a clear StoreError, no
    capture row, nothing corrupt, and the study works again once space is back."""
    v = study.add_visit(study.find_or_create_patient("DF-1"), "pre-op")
    real = os.fsync
    calls = {"n": 0}

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] == fail_at:
            _enospc()
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    try:
        c = study.add_capture(v, fake_shot(fail_at), profile)
        succeeded = True
    except StoreError as exc:
        succeeded = False
        msg = str(exc)
        assert "disk" in msg and "full" in msg and "\n" not in msg, msg
    monkeypatch.setattr(os, "fsync", real)
    if fail_at > calls["n"]:
        assert succeeded
    caps = study.captures(v)
    assert len(caps) == (1 if succeeded else 0)
    if succeeded:
        assert caps[0].id == c.id
    rep = study.verify()
    assert rep.ok, rep.format()
    # space is back: the next save works, a fresh open leaves no debris
    study.add_capture(v, fake_shot(1000 + fail_at), profile)
    loc = study.url
    with Study.open(loc, archive=study.archive.root) as again:
        assert list((again.archive.root / STAGING).iterdir()) == []
        assert again.verify().ok


@pytest.mark.parametrize("what", ["shot", "folder", "reconstruction"])
def test_disk_full_while_writing(study, profile, monkeypatch, tmp_path, what):
    """MOCKED BOUNDARY: the file writer of the archive writes half the bytes and raises
    OSError(ENOSPC), like a real write() on a full disk."""
    import bctscan.rig._capture_folder as cf
    import bctscan.store._archive as ar
    import bctscan.store._captures as st
    import bctscan.store._results as results

    v = study.add_visit(study.find_or_create_patient("DF-2"), "pre-op")
    base = study.add_capture(v, fake_shot(0), profile)
    src = cf.write_capture(tmp_path / "src", fake_shot(1), profile)

    def half_then_full(path, data, *a, **k):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            fh.write(data[: len(data) // 2])
        _enospc()

    monkeypatch.setattr(cf, "_write_synced", half_then_full)
    monkeypatch.setattr(ar, "write_synced", half_then_full)
    monkeypatch.setattr(st, "write_synced", half_then_full)
    monkeypatch.setattr(results, "write_synced", half_then_full)
    with pytest.raises(StoreError, match="disk .* is full"):
        if what == "shot":
            study.add_capture(v, fake_shot(2), profile)
        elif what == "folder":
            study.add_capture(v, folder=src.path)
        else:
            study.add_reconstruction(base, PLY, params={})
    monkeypatch.undo()
    assert [c.id for c in study.captures(v)] == [base.id]
    assert study.reconstructions(base) == []
    assert list((study.archive.root / STAGING).iterdir()) == []
    assert study.verify().ok


# -- two writers -------------------------------------------------------------------------
WRITER = textwrap.dedent("""
    import os, sys, time
    sys.path.insert(0, {helpers!r})
    from store_helpers import _PROFILE, PASSWORD, fake_shot
    from bctscan.store import Study
    loc, archive, tag = sys.argv[1], sys.argv[2] or None, sys.argv[3]
    n, go = int(sys.argv[4]), sys.argv[5]
    s = Study.open(loc, archive=archive)
    s.login("nurse", PASSWORD)
    while not os.path.exists(go):
        time.sleep(0.005)
    for i in range(n):
        p = s.find_or_create_patient(f"W-{{i % 5}}")     # both writers race to create these
        v = s.add_visit(p, "follow-up", notes=f"{{tag}}-{{i}}")
        c = s.add_capture(v, fake_shot(i), _PROFILE, qa={{"writer": tag}})
        s.trash(c); s.restore(c)                          # updates, not only inserts
        print("visit", v.id, "capture", c.id, flush=True)
    s.close()
""")


@pytest.mark.parametrize("backend", ["sqlite", "postgres"])
def test_two_writers_at_once(backend, tmp_path, request):
    """Two processes (the GUI and a batch job) add patients, visits and captures to one
    study at the same time: no "database is locked", no lost row, no duplicate patient."""
    if backend == "sqlite":
        loc, archive = str(tmp_path / "study"), ""
    else:
        loc, archive = request.getfixturevalue("pg_url"), str(tmp_path / "archive")
    _setup(loc, archive or None)
    go = tmp_path / "go"
    script = WRITER.format(helpers=str(Path(__file__).parent))
    n = 12
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script, loc, archive, tag, str(n), str(go)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for tag in ("gui", "batch")
    ]
    time.sleep(2.0)  # both imported and logged in
    go.touch()
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-2000:]
        assert "locked" not in err
    lines = [ln.split() for out, _ in outs for ln in out.splitlines()]
    assert len(lines) == 2 * n
    with Study.open(loc, archive=archive or None) as s:
        s.login("admin", PASSWORD)
        pats = s.patients()
        assert sorted(p.study_id for p in pats) == [f"W-{i}" for i in range(5)]
        visits = {v.id: v for p in pats for v in s.visits(p)}
        caps = {c.id for v in visits.values() for c in s.captures(v)}
        for _, vid, _, cid in lines:
            assert vid in visits and cid in caps
        assert len(visits) == len(caps) == 2 * n
        creates = [
            e for e in s.audit(limit=10000) if e.action == "create" and e.entity_type == "capture"
        ]
        assert len(creates) == 2 * n
        assert s.verify().ok


# -- tampering ---------------------------------------------------------------------------
def test_verify_detects_tampering(study, profile):
    v = study.add_visit(study.find_or_create_patient("T-1"), "pre-op")
    c1 = study.add_capture(v, fake_shot(1), profile)
    c2 = study.add_capture(v, fake_shot(2), profile)
    r = study.add_reconstruction(c1, PLY, params={})
    assert study.verify().ok
    # altered: one byte flipped
    f = c1.path / "right.jpg"
    f.chmod(0o644)
    data = bytearray(f.read_bytes())
    data[100] ^= 0x01
    f.write_bytes(bytes(data))
    # missing
    (c2.path / "rig.json").chmod(0o644)
    (c2.path / "rig.json").unlink()
    # extra file in a capture, extra folder in the archive
    (c2.path / "notes.txt").write_text("hello")
    stray = study.archive.root / "captures" / "ab" / ("ab" + "0" * 62)
    stray.mkdir(parents=True)
    (stray / "capture.json").write_text("{}")
    # altered result, and a stray file at the top of the archive
    r.mesh_path.chmod(0o644)
    r.mesh_path.write_bytes(PLY + b"x")
    (study.archive.root / "copy of left.jpg").write_bytes(b"x")
    rep = study.verify()
    assert not rep.ok
    text = "\n".join(rep.problems)
    assert f"{c1.path / 'right.jpg'} is altered" in text
    assert f"{c2.path / 'rig.json'} is missing" in text
    assert "notes.txt is an extra file" in text
    assert f"{stray} is extra" in text
    assert f"{r.mesh_path} is altered" in text
    assert "copy of left.jpg is extra" in text
    assert len(rep.problems) == 6, rep.format()


def test_sigkill_while_creating_the_study(tmp_path):
    """SIGKILL during the very first open (schema creation, migrations): the next open
    finishes the job; the schema is complete, never half-made."""
    if threading.active_count() != 1:
        pytest.skip("fork needs a single-threaded test process")
    from bctscan.store import _db

    rnd = random.Random(7)
    for it in range(10):
        loc = str(tmp_path / f"s{it}")
        pid = os.fork()
        if pid == 0:  # pragma: no cover - child
            try:
                Study.open(loc, create=True).close()
            finally:
                os._exit(0)
        time.sleep(rnd.uniform(0.0, 0.25))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        with Study.open(loc, create=True) as s:
            assert _db.current_revision(s._engine) == _db.HEAD
            s.add_operator("admin", PASSWORD, "admin")
            assert s.verify().ok


def test_threads_share_one_study(study, profile):
    """The GUI's worker threads share one Study: concurrent saves all land."""
    v = study.add_visit(study.find_or_create_patient("TH-1"), "pre-op")
    errors, ids = [], []

    def work(k):
        try:
            for i in range(4):
                ids.append(study.add_capture(v, fake_shot(k * 100 + i), profile).id)
                study.find_or_create_patient(f"TH-{2 + i}")
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert sorted(ids) == sorted(c.id for c in study.captures(v)) and len(ids) == 16
    assert len(study.patients()) == 5
    assert study.verify().ok
