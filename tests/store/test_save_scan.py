"""Accepting a scan is one operation: after a failure, saving again completes it.

Real SQLite/PostgreSQL study and real files. The full disk is simulated at the one boundary
that cannot be reached in a test: the archive's file write raises ENOSPC once (a mock of the
operating system's answer, said so here); everything else is real.
"""

from __future__ import annotations

import errno

import numpy as np
import pytest

import bctscan.store._results as st
from bctscan.errors import StoreError
from bctscan.rig._capture_folder import write_capture
from tests.store.store_helpers import _PROFILE, fake_shot

PLY = b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n"


def _calibration_file(tmp_path):
    from bctscan.calib._format import StereoCalibration

    eye = np.eye(3)
    cal = StereoCalibration(
        image_size=(640, 480),
        rms_px=0.3,
        K1=eye * 500,
        D1=np.zeros(5),
        K2=eye * 500,
        D2=np.zeros(5),
        R=eye,
        T=np.array([-400.0, 0, 0]),
        R1=eye,
        R2=eye,
        P1=np.zeros((3, 4)),
        P2=np.zeros((3, 4)),
        Q=np.zeros((4, 4)),
    )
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
    (cap,) = study.captures(visit)  # the capture got in before the disk filled up
    assert study.reconstructions(cap) == []

    saved = study.save_scan(visit, src, PLY, **kwargs)  # Accept again: completes, no complaint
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
