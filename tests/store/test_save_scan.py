"""Accepting a scan is one operation: after a failure, saving again completes it.

Real SQLite/PostgreSQL study and real files. The full disk is simulated at the one boundary
that cannot be reached in a test: the archive's file write raises ENOSPC once (a mock of the
operating system's answer, said so here); everything else is real.
"""

from __future__ import annotations

import errno

import numpy as np
import pytest

import bctscan.store._accept as accept_module
import bctscan.store._results as st
from bctscan.errors import StoreError
from bctscan.rig._capture_folder import write_capture
from tests.store.store_helpers import _PROFILE, fake_shot, tiny_calibration

PLY = b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n"


def _calibration_file(tmp_path):

    cal = tiny_calibration()
    path = tmp_path / "cal.json"
    cal.save(path)
    return path


def test_disk_full_at_the_reconstruction_then_save_again_completes(study, tmp_path, monkeypatch):
    study.login("nurse", "correct horse battery")
    visit = study.add_visit(study.find_or_create_patient("BCT-0500"), "post-op")
    src = tmp_path / "shot"
    write_capture(src, fake_shot(1, size=200), _PROFILE)
    cal_path = _calibration_file(tmp_path)
    real_write = st.write_synced
    failures = []

    def disk_full_once(path, data, **kw):  # the operating system's answer on a full disk
        if path.name == "mesh.ply" and not failures:
            failures.append(path)
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_write(path, data, **kw)

    monkeypatch.setattr(st, "write_synced", disk_full_once)
    kwargs = dict(
        params={"sgbm": 5},
        calibration=cal_path,
        capture_qa={"skew_ok": True},
        metrics={"coverage": 0.9},
        timings={"total": 1.5},
        qa={"holes": 0},
    )
    with pytest.raises(StoreError, match="disk .* is full; free some space and save again"):
        study.save_scan(visit, src, PLY, **kwargs)
    assert failures  # the failure really happened at the reconstruction step
    assert study.captures(visit) == [] and study.calibrations() == []  # nothing half-saved

    saved = study.save_scan(visit, src, PLY, **kwargs)  # Accept again: completes, no complaint
    (cap,) = study.captures(visit)
    assert saved.capture.id == cap.id
    assert saved.reconstruction.capture_id == cap.id and saved.calibration is not None
    assert study.mesh_bytes(saved.reconstruction) == PLY
    again = study.save_scan(visit, src, PLY, **kwargs)  # and once more: the same records
    assert again == saved
    assert [c.id for c in study.captures(visit)] == [cap.id]
    assert len(study.reconstructions(cap)) == 1 and len(study.calibrations()) == 1
    report = study.verify()
    assert report.ok, report.format()


def test_same_capture_for_another_visit_is_refused_in_plain_words(study, tmp_path):
    p = study.find_or_create_patient("BCT-0501")
    v1, v2 = study.add_visit(p, "pre-op"), study.add_visit(p, "post-op")
    src = tmp_path / "shot"
    write_capture(src, fake_shot(2, size=200), _PROFILE)
    study.save_scan(v1, src, PLY, params={})
    with pytest.raises(StoreError, match="already in the study as capture .* of another visit"):
        study.save_scan(v2, src, PLY, params={})
    assert study.captures(v2) == []


def test_the_apps_accept_after_a_full_disk_completes_instead_of_saying_already_saved(
    study, tmp_path, monkeypatch
):
    """The app's save path (ui.study, Qt-free): Accept, disk full at the mesh, Accept again."""
    from types import SimpleNamespace

    from bctscan.rig import CaptureFolder
    from bctscan_ui.study import StudyAdapter

    study.login("nurse", "correct horse battery")
    app = StudyAdapter(study)
    patient, _ = app.find_or_create_patient("BCT-0502")
    visit = app.create_visit(patient, "pre-op", "2026-02-03")
    folder = write_capture(tmp_path / "shot", fake_shot(3, size=200), _PROFILE)
    recon = SimpleNamespace(
        vertices=np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]),
        faces=np.array([[0, 1, 2]]),
        params={"period": 12},
        timings={"total": 2.0},
        qa={"holes": 0},
    )
    real_write = st.write_synced
    failed = []

    def disk_full_once(path, data, **kw):  # the operating system's answer on a full disk
        if path.name == "mesh.ply" and not failed:
            failed.append(path)
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_write(path, data, **kw)

    monkeypatch.setattr(st, "write_synced", disk_full_once)
    cal = str(_calibration_file(tmp_path))
    with pytest.raises(StoreError, match="is full"):
        app.save_result(patient, visit, CaptureFolder(folder.path), {"ok": True}, recon, cal)
    saved = app.save_result(patient, visit, CaptureFolder(folder.path), {"ok": True}, recon, cal)
    assert (
        app.save_result(patient, visit, CaptureFolder(folder.path), {"ok": True}, recon, cal)
        == saved
    )
    assert [v.captures for v in app.visits(patient)] == [1]
    assert study.reconstruction(saved.reconstruction_id).capture_id == saved.capture_id
    assert study.verify().ok


class _Result:
    """What accept_result reads of a reconstruction: params, timings, QA, the mesh's size."""

    def __init__(self, n: int = 3):
        self.vertices = np.zeros((n, 3))
        self.faces = np.zeros((1, 3), np.int32)
        self.params = {"gs_bandwidth": 0.5}
        self.timings = {"gabor": 0.25}
        self.qa = {"warnings": []}


def test_accept_result_stores_the_reconstructions_own_params_timings_and_qa(study, tmp_path):
    study.login("nurse", "correct horse battery")
    visit = study.add_visit(study.find_or_create_patient("BCT-0510"), "post-op")
    src = tmp_path / "shot"
    write_capture(src, fake_shot(1, size=200), _PROFILE)
    saved = study.accept_result(visit, src, PLY, _Result(), capture_qa={"ok": True})
    rec = saved.reconstruction
    assert rec.params == {"gs_bandwidth": 0.5} and rec.timings == {"gabor": 0.25}
    assert rec.metrics == {"points": 3, "triangles": 1} and saved.capture.qa == {"ok": True}
    assert (
        study.accept_result(visit, src, PLY, _Result()) == saved
    )  # Accept again: the same records


def test_previous_surface_is_the_newest_result_of_an_earlier_visit(study, tmp_path):
    import datetime as dt

    study.login("nurse", "correct horse battery")
    patient = study.find_or_create_patient("BCT-0511")
    first = study.add_visit(patient, "pre-op", dt.date(2026, 1, 5))
    second = study.add_visit(patient, "post-op", dt.date(2026, 3, 5))
    assert study.previous_surface(patient, second) is None
    for i, visit in ((1, first), (2, first)):
        src = tmp_path / f"shot{i}"
        write_capture(src, fake_shot(i, size=200), _PROFILE)
        newest = study.accept_result(visit, src, PLY, _Result(i + 2)).reconstruction
    found = study.previous_surface(patient, second)
    assert found is not None
    visit, rec = found
    assert visit.id == first.id and rec.id == newest.id
    assert study.previous_surface(patient, first) is None  # a visit is never its own previous one


def _landmark_doc(source: str = "manual") -> dict:
    """A landmark set in the format of bctscan.assess.Landmarks.as_dict (positions in mm)."""
    names = ("sternal_notch", "nipple_left", "nipple_right", "imf_left", "imf_right")
    return {
        "schema": 1,
        "units": "mm",
        "frame": {"up": [0.0, -1.0, 0.0], "anterior": [0.0, 0.0, -1.0]},
        "landmarks": {
            n: {"position_mm": [10.0 * i, -5.0 * i, 800.0 + i], "confidence": 0.5, "source": source}
            for i, n in enumerate(names)
        },
        "midline": {
            "point_mm": [0.0, 0.0, 800.0],
            "normal": [1.0, 0.0, 0.0],
            "confidence": 1.0,
            "source": "auto",
        },
    }


def _tree(folder):
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


@pytest.mark.parametrize("step", ["reconstruction row", "landmarks"])
def test_accept_is_one_transaction_a_failure_inside_it_leaves_nothing(
    study, tmp_path, monkeypatch, step
):
    """The database fails after the calibration and capture rows are written in the Accept's
    transaction (at the result's row, or at the landmarks, its last step): nothing of the
    scan is in the study, the capture folder is as it was, and Accept again saves it all."""
    from sqlalchemy.exc import OperationalError

    from bctscan.store import result_key_for_files

    study.login("nurse", "correct horse battery")
    visit = study.add_visit(study.find_or_create_patient("BCT-0520"), "post-op")
    src = tmp_path / "shot"
    write_capture(src, fake_shot(4, size=200), _PROFILE)
    cal_path = _calibration_file(tmp_path)
    before = _tree(src)
    calls = []

    def fails(*args, **kwargs):  # what the database driver raises when its disk fails
        calls.append(step)
        raise OperationalError("INSERT ...", {}, Exception("disk I/O error"))

    if step == "landmarks":
        monkeypatch.setattr(accept_module, "write_landmarks", fails)
    else:
        monkeypatch.setattr(st.ResultsMixin, "_insert_reconstruction", fails)
    accept = dict(calibration=cal_path, capture_qa={"ok": True}, landmarks=_landmark_doc())
    with pytest.raises(StoreError, match="disk I/O error"):
        study.accept_result(visit, src, PLY, _Result(), **accept)
    assert calls == [step]  # it failed inside the transaction, after the capture's rows

    key = result_key_for_files(src, cal_path, _Result().params)
    assert study.find_reconstruction(key) is None
    assert study.captures(visit, include_trashed=True) == [] and study.calibrations() == []
    assert study.visit_landmarks(visit) is None
    assert not study.archive.path("results", key).exists()  # placed, then taken back
    assert _tree(src) == before  # the capture folder is untouched
    report = study.verify()
    assert report.ok, report.format()

    monkeypatch.undo()
    saved = study.accept_result(visit, src, PLY, _Result(), **accept)
    assert saved.reconstruction.key == key and study.mesh_bytes(saved.reconstruction) == PLY
    assert [c.id for c in study.captures(visit)] == [saved.capture.id]
    assert saved.capture.qa == {"ok": True} and saved.calibration is not None
    stored = study.visit_landmarks(visit)
    assert stored["reconstruction_id"] == saved.reconstruction.id
    assert stored["placed_by"] == "nurse" and stored["landmarks"] == _landmark_doc()
    assert study.accept_result(visit, src, PLY, _Result(), **accept) == saved
    report = study.verify()
    assert report.ok, report.format()


def test_an_archived_result_carries_its_own_schema_version(study, profile, tmp_path):
    import json

    from bctscan.store._results import STORED_RESULT_SCHEMA_VERSION

    v = study.add_visit(study.find_or_create_patient("SV-1"), "pre-op")
    cap = study.add_capture(v, folder=write_capture(tmp_path / "c", fake_shot(), profile).path)
    rec = study.add_reconstruction(cap, PLY, params={"a": 1})
    doc = json.loads((rec.mesh_path.parent / "result.json").read_bytes())
    assert doc["schema_version"] == STORED_RESULT_SCHEMA_VERSION and doc["kind"]
