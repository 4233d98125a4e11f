"""Two writers saving the same capture while a third process recovers: no save is lost.

Real processes (``multiprocessing``, fork), a real SQLite study and real files. One writer
crashes right after it has placed the capture folder (``os._exit`` after ``Put.place``: a
simulated power cut at the worst moment, not a mock); the other saves the same content
normally; a third process opens the study, which settles the crashed save. Every save that
reported success must still have all its files, checked against their checksums.
"""

from __future__ import annotations

import multiprocessing
import os
import random
import sys
import time

import pytest

from bctscan.rig._capture_folder import write_capture
from bctscan.store import Study
from bctscan.store._archive import Put
from tests.store.store_helpers import _PROFILE, PASSWORD, fake_shot

ROUNDS = 200

POSIX_ONLY = pytest.mark.skipif(sys.platform == "win32", reason="fork start method (POSIX)")


def _forked(study: Study) -> None:
    """In a forked child: never touch the parent's database connections."""
    study._engine.dispose(close=False)


def _crashing_writer(study, visit_id, src, barrier) -> None:
    _forked(study)
    real_place = Put.place

    def place_then_die(self, *a, **k):
        real_place(self, *a, **k)
        os._exit(3)  # the folder is in place, the row is not committed: a crash

    Put.place = place_then_die
    try:
        barrier.wait(10)
        time.sleep(random.random() * 0.004)
        study.add_capture(visit_id, folder=src)
    finally:
        os._exit(4)


def _writer(study, visit_id, src, barrier, results) -> None:
    _forked(study)
    try:
        barrier.wait(10)
        time.sleep(random.random() * 0.004)
        c = study.add_capture(visit_id, folder=src)
        results.send(("done", c.id))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        results.send(("error", str(exc)))
    finally:
        os._exit(0)


def _recoverer(loc, barrier, results) -> None:
    try:
        barrier.wait(10)
        time.sleep(random.random() * 0.006)
        with Study.open(loc) as s:
            results.send(("recovered", len(s.recovery.moved_to_lost_found)))
    except BaseException as exc:  # noqa: BLE001
        results.send(("error", f"recovery: {exc}"))
    finally:
        os._exit(0)


@POSIX_ONLY
@pytest.mark.slow  # about 200 x 3 processes: 30-60 s on a busy 2-core machine
def test_same_capture_two_writers_and_recovery_lose_nothing(tmp_path):
    ctx = multiprocessing.get_context("fork")
    loc = tmp_path / "study"
    study = Study.open(loc, create=True)
    study.add_operator("admin", PASSWORD, "admin")
    study.login("admin", PASSWORD)
    visit = study.add_visit(study.find_or_create_patient("RACE-1"), "pre-op")
    done, moved, crashed_after_place = [], 0, 0
    t0 = time.monotonic()
    for i in range(ROUNDS):
        src = tmp_path / "src" / f"c{i}"
        write_capture(src, fake_shot(i, size=64), _PROFILE)
        barrier = ctx.Barrier(3)
        (w_in, w_out), (r_in, r_out) = ctx.Pipe(duplex=False), ctx.Pipe(duplex=False)
        procs = [
            ctx.Process(target=_crashing_writer, args=(study, visit.id, src, barrier)),
            ctx.Process(target=_writer, args=(study, visit.id, src, barrier, w_out)),
            ctx.Process(target=_recoverer, args=(loc, barrier, r_out)),
        ]
        for p in procs:
            p.start()
        got = []
        for conn in (w_in, r_in):
            assert conn.poll(60), "a process of the race hung"
            got.append(conn.recv())
        for p in procs:
            p.join(60)
        # 3: crashed after placing; 4: refused before placing (the other save had committed)
        assert procs[0].exitcode in (3, 4), procs[0].exitcode
        crashed_after_place += procs[0].exitcode == 3
        for kind, value in got:
            if kind == "done":
                done.append(value)
            elif kind == "recovered":
                moved += value
            else:
                raise AssertionError(value)
    elapsed = time.monotonic() - t0
    assert crashed_after_place > ROUNDS // 2  # the dangerous case really was exercised
    assert len(done) == ROUNDS  # nothing else saved this content: every save must succeed
    # every save reported as done: its folder is there and every file matches its checksum
    for cid in done:
        study.capture_folder(cid)
    report = study.verify()
    assert report.ok, report.format()
    assert len(study.captures(visit)) == len(done)
    study.close()
    print(
        f"{ROUNDS} rounds in {elapsed:.1f} s: {len(done)} saves done, {crashed_after_place} "
        f"crashes after placing, {moved} folders moved to lost+found"
    )


def test_reused_folder_of_a_dead_writer_is_not_moved_while_the_reuser_is_saving(study, tmp_path):
    """The exact interleaving, step by step in one process: writer A places a capture folder
    and dies; writer B saving the same content reuses that folder; a recovery runs before
    B commits. The folder stays, B's save completes and verifies."""
    src = tmp_path / "shot"
    write_capture(src, fake_shot(7, size=64), _PROFILE)
    visit = study.add_visit(study.find_or_create_patient("RACE-2"), "pre-op")
    arch = study.archive
    a = arch.put("capture").__enter__()
    a.is_referenced = study._is_referenced
    study._copy_capture_folder(src, a.stage / "capture")
    from bctscan.rig._capture_folder import CAPTURE_META, sha256_file

    name = sha256_file(src / CAPTURE_META)
    final = a.place(a.stage / "capture", "captures", name)
    a._release()  # A dies: the kernel drops its lock; its intent and folder remain
    b = arch.put("capture").__enter__()
    b.is_referenced = study._is_referenced
    study._copy_capture_folder(src, b.stage / "capture")
    assert b.place(b.stage / "capture", "captures", name) == final  # reused, intent recorded
    rec = arch.recover(study._is_referenced)  # another program opens the study now
    assert rec.moved_to_lost_found == [] and final.is_dir()
    b._release()
    # B's commit happens through the public API: the same content, the same folder
    c = study.add_capture(visit, folder=src)
    assert c.path == final
    study.capture_folder(c)  # every checksum
    assert study.verify().ok
