"""One result key: batch reprocessing and the study store key the same capture the same way."""

from __future__ import annotations

from bctscan.rig._capture_folder import write_capture
from tests.store.store_helpers import _PROFILE, PASSWORD, fake_shot, tiny_calibration


def _calibration_file(tmp_path):

    cal = tiny_calibration()
    path = tmp_path / "cal.json"
    cal.save(path)
    return path


def test_batch_and_study_compute_the_same_key_for_the_same_capture(tmp_path, monkeypatch):
    import argon2

    import bctscan.store._auth as st
    from bctscan.batch import find_jobs, result_key
    from bctscan.recon import ReconstructionParams
    from bctscan.store import Study

    # argon2 at minimum cost: hashing cost is irrelevant to the key
    cheap = argon2.PasswordHasher(time_cost=1, memory_cost=64, parallelism=1)
    monkeypatch.setattr(st, "_hasher", lambda: cheap)
    monkeypatch.setenv("BCTSCAN_IDENTITY_KEY", str(tmp_path / "identity.key"))
    folder = tmp_path / "captures" / "BCT-0600-postop"
    write_capture(folder, fake_shot(3, size=200), _PROFILE)
    cal_path = _calibration_file(tmp_path)
    params = ReconstructionParams(gs_bandwidth=0.5)
    params_path = tmp_path / "params.json"
    params.save(params_path)

    study = Study.create(tmp_path / "study")
    try:
        study.add_operator("admin", PASSWORD, "admin")
        study.login("admin", PASSWORD)
        visit = study.add_visit(study.find_or_create_patient("BCT-0600"), "post-op")
        cal = study.add_calibration(cal_path)
        capture = study.add_capture(visit, folder=folder, calibration=cal)
        in_study = study.result_key(capture, params, calibration=cal)
    finally:
        study.close()

    (job,) = find_jobs(tmp_path / "captures", cal_path, params_path)
    assert result_key(job) == in_study
    # and a change of params changes both the same way
    (default_job,) = find_jobs(tmp_path / "captures", cal_path)
    assert result_key(default_job) != in_study
