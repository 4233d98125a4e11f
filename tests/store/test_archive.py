"""The archive's save protocol against a live writer and a dead one (same process, real files)."""

from __future__ import annotations

import contextlib

from bctscan.rig._capture_folder import write_capture
from bctscan.store._archive import LOST, PENDING, STAGING
from tests.store.store_helpers import fake_shot


def test_live_save_is_left_alone_and_dead_one_is_settled(study, profile):
    arch = study.archive
    put = arch.put("capture").__enter__()
    put.is_referenced = study._is_referenced
    cf = write_capture(put.stage / "capture", fake_shot(), profile)
    name = "ab" * 32
    final = put.place(cf.path, "captures", name, synced=True)
    # another process opening the study, or verifying it, meanwhile:
    rec = arch.recover(study._is_referenced)
    assert rec.in_progress == 1 and not rec.moved_to_lost_found
    assert final.is_dir() and (arch.root / STAGING / put.token).is_dir()
    rep = study.verify()
    assert rep.ok, rep.format()  # a placed-but-uncommitted folder of a live writer is not "extra"
    # the writer dies (its lock goes with it) before committing
    put._release()
    rec = arch.recover(study._is_referenced)
    assert rec.moved_to_lost_found == [f"captures/{name}"]
    assert not final.exists()
    assert (
        list((arch.root / PENDING).iterdir()) == [] and list((arch.root / STAGING).iterdir()) == []
    )
    assert len(list((arch.root / LOST).iterdir())) == 1
    rep = study.verify()
    assert rep.ok and any("lost+found" in d for d in rep.debris)


def test_error_before_commit_leaves_nothing_visible(study, profile, monkeypatch):
    import bctscan.store._db as db

    v = study.add_visit(study.find_or_create_patient("E-1"), "pre-op")
    real = db.run_tx

    def failing(engine, fn, *, write, **kw):
        if write and fn.__qualname__.endswith("add_capture.<locals>.fn"):
            raise RuntimeError("simulated crash inside the commit")
        return real(engine, fn, write=write, **kw)

    monkeypatch.setattr(db, "run_tx", failing)
    with contextlib.suppress(RuntimeError):
        study.add_capture(v, fake_shot(), profile)
    monkeypatch.undo()
    assert study.captures(v) == []
    assert list((study.archive.root / "captures").rglob("capture.json")) == []
    assert study.verify().ok
